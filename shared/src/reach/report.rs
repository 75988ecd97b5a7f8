//! One reachability report: what a reachability job produced, in the one
//! form every output takes. `ignition reach` builds it from its local run,
//! `ignition demo` (and any client) from the service's replies, and the
//! figures read it. It is the single home of:
//! - the columns of `points.csv`, `volume_history.csv` and `tasks.csv`;
//! - the expansion route of a point (the chain of warm starts back to the
//!   first point);
//! - the extremal points (the six axis-extreme hull vertices);
//! - the file set a report writes.

use super::engine::ReachRun;
use crate::protocol::BuildInfo;
use crate::trajectory::Trajectory;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use utoipa::ToSchema;

/// Header of `points.csv`: one row per certified (accepted) point, with
/// its provenance ([`PointProvenance`]; empty where unknown).
pub const POINTS_COLUMNS: &str = "pid,x_m,y_m,z_m,on_hull,warm_pid,worker_id,build,attempt,scp_iterations,solve_s,landing_miss_m,worst_path,worst_path_relative";
/// Header of `volume_history.csv`: one row per result the history records
/// (every result locally, every accepted result in the service).
pub const VOLUME_COLUMNS: &str = "tasks_finished,points,volume_m3,gap,wall_s";
/// Header of `tasks.csv`: one row per solved task, accepted or not (only
/// where the driver saw every task: the local engine). `scp_iterations`
/// counts every convex subproblem solved, rejected steps included;
/// `linearize_s`, `assemble_s` and `conic_s` split the SCP's time by step
/// (summed over its iterations), and what they leave of `wall_s` is
/// mostly the re-integration check.
pub const TASKS_COLUMNS: &str = "task,kind,outcome,pid,warm_pid,dir_x,dir_y,dir_z,x_m,y_m,z_m,scp_iterations,wall_s,linearize_s,assemble_s,conic_s,message";

/// A certified ignition point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportPoint {
    pub pid: usize,
    pub point: [f64; 3],
    /// A vertex of the hull.
    pub on_hull: bool,
    /// Point whose certificate warm-started the solve (None for the first).
    pub warm_pid: Option<usize>,
    /// Who computed it and what its check measured (None for points the
    /// service stored before it kept provenance).
    pub provenance: Option<PointProvenance>,
}

/// Where a certified point comes from: the worker and build that solved
/// it, on which attempt, how the solve went and what the re-integration of
/// its certificate measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PointProvenance {
    /// The worker's id (`local` for `ignition reach`).
    pub worker_id: String,
    /// The build that solved it: version, `+commit` where known.
    pub build: String,
    /// 1 for the task's first claim, 2 after one expired lease, ...
    pub attempt: u32,
    pub scp_iterations: u64,
    /// Wall time of the solve and its check, s.
    pub solve_s: f64,
    /// Distance of the re-integrated landing from the pad, m.
    #[schema(required = true)]
    pub landing_miss_m: Option<f64>,
    /// The path constraint nearest (or furthest beyond) its limit in the
    /// re-integration; None for a model without path constraints.
    #[schema(required = true)]
    pub worst_path: Option<String>,
    /// Its relative violation, (value - limit) / |limit| (<= 0: held).
    #[schema(required = true)]
    pub worst_path_relative: Option<f64>,
}

/// The build label points record: `0.1.0+1f248fe`, or `0.1.0` without a
/// known commit.
pub fn build_label(build: &BuildInfo) -> String {
    match &build.commit {
        Some(c) => format!("{}+{c}", build.version),
        None => build.version.clone(),
    }
}

/// The hull of the certified points, in point ids.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct ReportHull {
    pub volume_m3: f64,
    /// The sampler's inner/outer gap (None while unbounded or unknown).
    pub gap: Option<f64>,
    /// Vertex point ids, ascending.
    pub vertices: Vec<usize>,
    /// Triangles as point ids, outward by the right-hand rule.
    pub facets: Vec<[usize; 3]>,
}

/// One step of the volume history.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReportVolume {
    /// Results applied, this one included.
    pub tasks_finished: usize,
    /// Certified points so far.
    pub points: usize,
    pub volume_m3: f64,
    pub gap: Option<f64>,
    /// Seconds since the first recorded result.
    pub wall_s: f64,
}

/// One solved task.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReportTask {
    /// 0 for the initial solve, then in the order results were applied.
    pub task: usize,
    /// `initial`, `ray` or `support`.
    pub kind: String,
    pub outcome: String,
    pub pid: Option<usize>,
    pub warm_pid: Option<usize>,
    pub direction: Option<[f64; 3]>,
    pub point: Option<[f64; 3]>,
    pub scp_iterations: usize,
    pub wall_s: f64,
    /// The SCP's time by step, s (see [`crate::wire::SolveStats`]).
    pub linearize_s: f64,
    pub assemble_s: f64,
    pub conic_s: f64,
    pub message: Option<String>,
}

/// An axis-extreme hull vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct Extremal {
    /// `max north`, `min north`, `max west`, `min west`, `max up`, `min up`.
    pub name: &'static str,
    pub pid: usize,
}

/// See the module documentation.
#[derive(Debug, Clone, Default)]
pub struct ReachReport {
    /// By point id (`points[k].pid == k`).
    pub points: Vec<ReportPoint>,
    pub hull: ReportHull,
    pub volume_history: Vec<ReportVolume>,
    /// Empty where the driver did not see every task.
    pub tasks: Vec<ReportTask>,
    /// Certificates of (at least) the hull vertices, by point id.
    pub certificates: BTreeMap<usize, Trajectory>,
}

/// Why a report cannot be built or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("point ids must be 0, 1, 2, ... in order: found {found} at position {position}")]
    PointIds { position: usize, found: usize },
    #[error("{what} names point {pid}, which is not among the {points} points")]
    UnknownPoint {
        what: &'static str,
        pid: usize,
        points: usize,
    },
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("writing {path}: {source}")]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
}

/// The axis names of the extremal points, in the order of [`ReachReport::extremal`].
const EXTREMAL_NAMES: [&str; 6] = [
    "max north",
    "min north",
    "max west",
    "min west",
    "max up",
    "min up",
];

impl ReachReport {
    /// Checks the report's own consistency: ids in order, every reference
    /// to a point names one that exists. Builders call it.
    pub fn validated(self) -> Result<Self, ReportError> {
        for (k, p) in self.points.iter().enumerate() {
            if p.pid != k {
                return Err(ReportError::PointIds {
                    position: k,
                    found: p.pid,
                });
            }
        }
        let n = self.points.len();
        let check = |what: &'static str, pid: usize| {
            if pid < n {
                Ok(())
            } else {
                Err(ReportError::UnknownPoint {
                    what,
                    pid,
                    points: n,
                })
            }
        };
        for p in &self.points {
            if let Some(w) = p.warm_pid {
                check("a warm start", w)?;
            }
        }
        for &v in &self.hull.vertices {
            check("a hull vertex", v)?;
        }
        for f in &self.hull.facets {
            for &v in f {
                check("a hull facet", v)?;
            }
        }
        for &pid in self.certificates.keys() {
            check("a certificate", pid)?;
        }
        Ok(self)
    }

    /// The report of a local run by `build`: every task, the certificates
    /// of the hull vertices.
    pub fn from_run(run: &ReachRun, build: &BuildInfo) -> Result<Self, ReportError> {
        let vertices = if run.hull().dimension() == 3 {
            run.reach.vertex_pids()
        } else {
            // Below full dimension every point is on the (flat) hull.
            (0..run.reach.points().len()).collect()
        };
        let on_hull: std::collections::HashSet<usize> = vertices.iter().copied().collect();
        let label = build_label(build);
        let mut record_of = vec![None; run.reach.points().len()];
        for r in &run.records {
            if let Some(pid) = r.hull_id {
                record_of[pid] = Some(r);
            }
        }
        let points = run
            .reach
            .points()
            .iter()
            .enumerate()
            .map(|(pid, &point)| ReportPoint {
                pid,
                point,
                on_hull: on_hull.contains(&pid),
                warm_pid: record_of[pid].and_then(|r| r.origin_point),
                provenance: record_of[pid].map(|r| PointProvenance {
                    worker_id: LOCAL_WORKER.into(),
                    build: label.clone(),
                    attempt: 1,
                    scp_iterations: r.scp_iterations as u64,
                    solve_s: r.wall_s,
                    landing_miss_m: r.landing_miss_m,
                    worst_path: r.worst_path.clone(),
                    worst_path_relative: r.worst_path_relative,
                }),
            })
            .collect();
        let t0 = run.volume_history.first().map(|v| v.wall_s).unwrap_or(0.0);
        let mut accepted = 0;
        let volume_history = run
            .volume_history
            .iter()
            .zip(&run.records)
            .map(|(v, r)| {
                accepted += usize::from(r.hull_id.is_some());
                ReportVolume {
                    tasks_finished: v.iteration + 1,
                    points: accepted,
                    volume_m3: v.volume_m3,
                    gap: v.gap.is_finite().then_some(v.gap),
                    wall_s: v.wall_s - t0,
                }
            })
            .collect();
        let tasks = run
            .records
            .iter()
            .map(|r| ReportTask {
                task: r.iteration,
                kind: r.kind.to_string(),
                outcome: r.outcome.as_str().to_string(),
                pid: r.hull_id,
                warm_pid: r.origin_point,
                direction: r.direction,
                point: r.point,
                scp_iterations: r.scp_iterations,
                wall_s: r.wall_s,
                linearize_s: r.linearize_s,
                assemble_s: r.assemble_s,
                conic_s: r.conic_s,
                message: r.message.clone(),
            })
            .collect();
        let certificates = vertices
            .iter()
            .filter_map(|&pid| run.certificates.get(pid).map(|t| (pid, t.clone())))
            .collect();
        let mut reach = run.reach.clone();
        let gap = reach.gap();
        ReachReport {
            points,
            hull: ReportHull {
                volume_m3: run.reach.volume(),
                gap: gap.is_finite().then_some(gap),
                vertices,
                facets: run.reach.facet_pids(),
            },
            volume_history,
            tasks,
            certificates,
        }
        .validated()
    }

    /// The six axis-extreme hull vertices (north, west, up; max and min),
    /// each named once: a vertex extreme along two axes keeps its first name.
    pub fn extremal(&self) -> Vec<Extremal> {
        let mut out: Vec<Extremal> = Vec::new();
        for (k, name) in EXTREMAL_NAMES.iter().enumerate() {
            let axis = k / 2;
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            let best = self
                .hull
                .vertices
                .iter()
                .map(|&pid| &self.points[pid])
                .max_by(|a, b| (sign * a.point[axis]).total_cmp(&(sign * b.point[axis])));
            if let Some(p) = best {
                if !out.iter().any(|e| e.pid == p.pid) {
                    out.push(Extremal { name, pid: p.pid });
                }
            }
        }
        out
    }

    /// The expansion route to point `pid`: the points whose certificates
    /// warm-started each other, from the first point to `pid`.
    pub fn route(&self, pid: usize) -> Vec<usize> {
        let mut chain = Vec::new();
        let mut cur = Some(pid).filter(|&p| p < self.points.len());
        while let Some(p) = cur {
            chain.push(p);
            // Ids only point backwards (a warm start is an earlier point),
            // but a bound guards against a malformed report anyway.
            cur = self.points[p]
                .warm_pid
                .filter(|&w| w < p && chain.len() <= self.points.len());
        }
        chain.reverse();
        chain
    }

    /// `points.csv` (see [`POINTS_COLUMNS`]).
    pub fn points_csv(&self) -> String {
        points_csv(&self.points)
    }

    /// `volume_history.csv` (see [`VOLUME_COLUMNS`]).
    pub fn volume_history_csv(&self) -> String {
        let mut out = format!("{VOLUME_COLUMNS}\n");
        for v in &self.volume_history {
            let _ = writeln!(
                out,
                "{},{},{:e},{},{:.4}",
                v.tasks_finished,
                v.points,
                v.volume_m3,
                v.gap.map(|g| format!("{g:e}")).unwrap_or_default(),
                v.wall_s
            );
        }
        out
    }

    /// `tasks.csv` (see [`TASKS_COLUMNS`]).
    pub fn tasks_csv(&self) -> String {
        let mut out = format!("{TASKS_COLUMNS}\n");
        let opt = |v: Option<usize>| v.map(|v| v.to_string()).unwrap_or_default();
        let xyz = |v: Option<[f64; 3]>| {
            v.map(|v| v.map(|c| format!("{c:e}")))
                .unwrap_or_else(|| [String::new(), String::new(), String::new()])
        };
        for t in &self.tasks {
            let d = xyz(t.direction);
            let p = xyz(t.point);
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{:.6},{:.6},{:.6},{}",
                t.task,
                t.kind,
                t.outcome,
                opt(t.pid),
                opt(t.warm_pid),
                d[0],
                d[1],
                d[2],
                p[0],
                p[1],
                p[2],
                t.scp_iterations,
                t.wall_s,
                t.linearize_s,
                t.assemble_s,
                t.conic_s,
                csv_text(t.message.as_deref().unwrap_or(""))
            );
        }
        out
    }

    /// The hull as a Wavefront OBJ: its vertices (in point-id order) and
    /// triangles.
    pub fn hull_obj(&self) -> String {
        let mut out = format!(
            "# convex hull of certified ignition points: {} vertices, volume {:e} m^3\n",
            self.hull.vertices.len(),
            self.hull.volume_m3
        );
        let index: BTreeMap<usize, usize> = self
            .hull
            .vertices
            .iter()
            .enumerate()
            .map(|(k, &pid)| (pid, k + 1))
            .collect();
        for &pid in &self.hull.vertices {
            let p = self.points[pid].point;
            let _ = writeln!(out, "v {:e} {:e} {:e}", p[0], p[1], p[2]);
        }
        for f in &self.hull.facets {
            if let (Some(a), Some(b), Some(c)) =
                (index.get(&f[0]), index.get(&f[1]), index.get(&f[2]))
            {
                let _ = writeln!(out, "f {a} {b} {c}");
            }
        }
        out
    }

    /// `hull.json`: volume, gap, vertices with their points, facets.
    pub fn hull_json(&self) -> serde_json::Value {
        #[derive(Serialize)]
        struct Vertex {
            pid: usize,
            point: [f64; 3],
        }
        #[derive(Serialize)]
        struct HullFile<'a> {
            volume_m3: f64,
            gap: Option<f64>,
            points: usize,
            vertices: Vec<Vertex>,
            facets: &'a [[usize; 3]],
            note: &'static str,
        }
        serde_json::to_value(HullFile {
            volume_m3: self.hull.volume_m3,
            gap: self.hull.gap,
            points: self.points.len(),
            vertices: self
                .hull
                .vertices
                .iter()
                .map(|&pid| Vertex {
                    pid,
                    point: self.points[pid].point,
                })
                .collect(),
            facets: &self.hull.facets,
            note: ESTIMATE_NOTE,
        })
        .expect("plain data serializes")
    }

    /// The report's file set, by path relative to its directory:
    /// `points.csv`, `volume_history.csv`, `tasks.csv` (where tasks are
    /// known), `hull.json`, `hull.obj` and `trajectories/point-NNNNN.json`
    /// for each certificate.
    pub fn files(&self) -> Result<Vec<(String, Vec<u8>)>, ReportError> {
        let mut files = vec![
            (POINTS_FILE.to_string(), self.points_csv().into_bytes()),
            (
                VOLUME_FILE.to_string(),
                self.volume_history_csv().into_bytes(),
            ),
        ];
        if !self.tasks.is_empty() {
            files.push((TASKS_FILE.to_string(), self.tasks_csv().into_bytes()));
        }
        files.push((HULL_OBJ_FILE.to_string(), self.hull_obj().into_bytes()));
        files.push(json(HULL_JSON_FILE.to_string(), &self.hull_json())?);
        for (pid, t) in &self.certificates {
            files.push(json(certificate_file(*pid), t)?);
        }
        Ok(files)
    }

    /// Writes [`ReachReport::files`] into `dir`; returns the paths written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
        write_files(dir, &self.files()?)
    }
}

/// Writes `files` (paths relative to `dir`, `/`-separated) into `dir`,
/// making the directories they need; returns the paths written.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::with_capacity(files.len());
    for (rel, body) in files {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|source| ReportError::Io {
                path: parent.to_path_buf(),
                source,
            })?;
        }
        std::fs::write(&path, body).map_err(|source| ReportError::Io {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

/// The worker id of points `ignition reach` solved on its own threads.
pub const LOCAL_WORKER: &str = "local";
pub const POINTS_FILE: &str = "points.csv";
pub const VOLUME_FILE: &str = "volume_history.csv";
pub const TASKS_FILE: &str = "tasks.csv";
pub const HULL_JSON_FILE: &str = "hull.json";
pub const HULL_OBJ_FILE: &str = "hull.obj";

/// Path of point `pid`'s certificate within a report.
pub fn certificate_file(pid: usize) -> String {
    format!("trajectories/point-{pid:05}.json")
}

/// A file of pretty JSON.
fn json<T: Serialize>(path: String, value: &T) -> Result<(String, Vec<u8>), ReportError> {
    match serde_json::to_string_pretty(value) {
        Ok(body) => Ok((path, body.into_bytes())),
        Err(source) => Err(ReportError::Json {
            path: PathBuf::from(path),
            source,
        }),
    }
}

/// What `hull.json` and the service say of the hull's meaning.
pub const ESTIMATE_NOTE: &str = "the hull of certified points: an estimate of the reachable set, neither an inner nor an outer bound";

/// `points.csv` of any list of points (see [`POINTS_COLUMNS`]); the
/// service's CSV download uses it too.
pub fn points_csv(points: &[ReportPoint]) -> String {
    let mut out = format!("{POINTS_COLUMNS}\n");
    let num = |v: Option<f64>| v.map(|v| format!("{v:e}")).unwrap_or_default();
    for p in points {
        let _ = write!(
            out,
            "{},{:e},{:e},{:e},{},{}",
            p.pid,
            p.point[0],
            p.point[1],
            p.point[2],
            p.on_hull,
            p.warm_pid.map(|w| w.to_string()).unwrap_or_default()
        );
        match &p.provenance {
            Some(v) => {
                let _ = writeln!(
                    out,
                    ",{},{},{},{},{:.4},{},{},{}",
                    csv_text(&v.worker_id),
                    csv_text(&v.build),
                    v.attempt,
                    v.scp_iterations,
                    v.solve_s,
                    num(v.landing_miss_m),
                    csv_text(v.worst_path.as_deref().unwrap_or("")),
                    num(v.worst_path_relative)
                );
            }
            None => out.push_str(",,,,,,,,\n"),
        }
    }
    out
}

/// A CSV field: quoted when it holds a comma, quote or line break.
fn csv_text(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}
