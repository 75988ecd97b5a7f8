//! `ignition verify`: everything a reviewer needs to trust a bundle,
//! recomputed from its files alone.
//!
//! 1. **Checksums**: every file the manifest lists has its size and SHA-256;
//!    files it does not list are named and never read.
//! 2. **Scenario**: the bundled scenario and its tables load and validate.
//! 3. **Certificates**: each hull vertex has one; its controls, re-integrated
//!    from the scenario's initial state with the tight adaptive integrator
//!    (not the optimizer's shooting map), land within the scenario's
//!    `acceptance.landing_tolerance_m`, keep every path constraint within
//!    `acceptance.max_path_violation`, and pass the ignition point at the
//!    vertex: the certificate's ignition node is the vertex, and the
//!    re-integrated flight passes within the landing tolerance of it.
//!    Certificates are checked in parallel (rayon).
//! 4. **Hull**: rebuilt from `points.csv` in point-id order, it has the
//!    stored vertices, volume and `on_hull` flags.
//! 5. **Counts**: the manifest's counts, hull and volume history agree with
//!    the files.
//!
//! Nodal constraints (thrust bounds, glideslope) are imposed at the nodes
//! only by the transcription; between nodes the re-integration reports them
//! in each certificate's `verification` but this check does not hold them
//! to a bound (the landing and the defect bound cover the nodes' states).

use super::read::{self, certificate_pid, hull_file, points_file, read_manifest, volume_file};
use super::{sha256_hex, unpack_tar_gz, BundleError, Manifest, MANIFEST_FILE};
use crate::mission::Mission;
use crate::optim::solution::trajectory_to_iterate;
use crate::reach::report::{certificate_file, ReportPoint};
use crate::reach::state::CertifiedHull;
use crate::scenario::Scenario;
use crate::verify::verify_default;
use crate::with_model;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeSet, HashSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A certificate's ignition node and the vertex it certifies agree to
/// this distance, m (both are written in shortest round-trip form, so they
/// are equal unless a file was changed).
pub const VERTEX_MATCH_M: f64 = 1e-6;
/// The rebuilt hull's volume agrees with the stored one to this relative
/// difference (the same points in the same order give the same hull).
pub const VOLUME_RELATIVE: f64 = 1e-9;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Pass,
    Fail,
    /// Said for the reader; not a failure.
    Note,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
            Verdict::Note => "note",
        }
    }
}

/// One line of the verification table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckRow {
    /// `checksums`, `scenario`, `certificate`, `hull` or `counts`.
    pub check: &'static str,
    /// What was checked (a file, a point, a count).
    pub subject: String,
    pub verdict: Verdict,
    pub detail: String,
}

/// Everything [`check_bundle`] found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BundleCheck {
    pub rows: Vec<CheckRow>,
}

impl BundleCheck {
    fn push(&mut self, check: &'static str, subject: impl Into<String>, ok: bool, detail: String) {
        self.rows.push(CheckRow {
            check,
            subject: subject.into(),
            verdict: if ok { Verdict::Pass } else { Verdict::Fail },
            detail,
        });
    }

    fn fail(&mut self, check: &'static str, subject: impl Into<String>, detail: String) {
        self.push(check, subject, false, detail);
    }

    pub fn failures(&self) -> Vec<&CheckRow> {
        self.rows
            .iter()
            .filter(|r| r.verdict == Verdict::Fail)
            .collect()
    }

    pub fn passed(&self) -> bool {
        self.failures().is_empty()
    }

    /// The rows as an aligned text table.
    pub fn table(&self) -> String {
        let w_check = self.rows.iter().map(|r| r.check.len()).max().unwrap_or(5);
        let w_subject = self
            .rows
            .iter()
            .map(|r| r.subject.len())
            .max()
            .unwrap_or(7)
            .max(7);
        let mut out = format!(
            "{:<w_check$}  {:<w_subject$}  {:<6}  detail\n",
            "check", "subject", "result"
        );
        for r in &self.rows {
            out.push_str(&format!(
                "{:<w_check$}  {:<w_subject$}  {:<6}  {}\n",
                r.check,
                r.subject,
                r.verdict.as_str(),
                r.detail
            ));
        }
        out
    }
}

/// Checks the bundle at `path`: a directory, or a gzipped tar (unpacked
/// into a scratch directory that is removed afterwards). `progress` hears
/// (certificates checked, certificates) as the certificates are checked.
/// An `Err` means the bundle could not be read at all (no manifest).
pub fn check_bundle(
    path: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<BundleCheck, BundleError> {
    if path.is_dir() {
        return check_dir(path, progress);
    }
    let scratch = Scratch::new()?;
    unpack_tar_gz(path, &scratch.0)?;
    check_dir(&scratch.0, progress)
}

/// A directory removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> Result<Scratch, BundleError> {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let dir = std::env::temp_dir().join(format!(
            "ignition-verify-{}-{}",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|source| BundleError::Io {
            path: dir.clone(),
            source,
        })?;
        Ok(Scratch(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Checks a bundle directory (see the module documentation).
pub fn check_dir(
    dir: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<BundleCheck, BundleError> {
    let manifest = read_manifest(dir)?;
    let mut out = BundleCheck::default();
    checksums(dir, &manifest, &mut out);
    let mission =
        match Scenario::load(dir.join(&manifest.scenario.file)).and_then(|s| Mission::new(&s)) {
            Ok(m) => {
                out.push(
                    "scenario",
                    &manifest.scenario.file,
                    true,
                    format!(
                        "{} ({}), {} table files",
                        m.scenario.name(),
                        m.scenario.model(),
                        manifest.scenario.tables.len()
                    ),
                );
                Some(m)
            }
            Err(e) => {
                out.fail("scenario", &manifest.scenario.file, e.to_string());
                None
            }
        };
    let points = match points_file(dir) {
        Ok(p) => p,
        Err(e) => {
            out.fail("hull", "points.csv", e.to_string());
            return Ok(out);
        }
    };
    let hull = match hull_file(dir) {
        Ok(h) => h,
        Err(e) => {
            out.fail("hull", "hull.json", e.to_string());
            return Ok(out);
        }
    };
    match &mission {
        Some(m) => certificates(dir, &manifest, m, &points, &hull, progress, &mut out),
        None => out.fail(
            "certificate",
            "all",
            "not checked: the scenario does not load".into(),
        ),
    }
    hull_rebuilt(&points, &hull, &mut out);
    counts(dir, &manifest, &points, &hull, &mut out);
    Ok(out)
}

/// A manifest path that stays inside the bundle.
fn is_inside(rel: &str) -> bool {
    !rel.is_empty()
        && Path::new(rel)
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)))
}

fn checksums(dir: &Path, manifest: &Manifest, out: &mut BundleCheck) {
    let mut good = 0usize;
    let mut listed = HashSet::new();
    for f in &manifest.files {
        listed.insert(f.path.clone());
        if !is_inside(&f.path) {
            out.fail(
                "checksums",
                &f.path,
                "the manifest names a path outside the bundle".into(),
            );
            continue;
        }
        match std::fs::read(dir.join(&f.path)) {
            Err(e) => out.fail("checksums", &f.path, format!("cannot read: {e}")),
            Ok(body) => {
                let sha = sha256_hex(&body);
                if sha != f.sha256 || body.len() as u64 != f.bytes {
                    out.fail(
                        "checksums",
                        &f.path,
                        format!(
                            "{} bytes, sha256 {sha}; the manifest says {} bytes, sha256 {}",
                            body.len(),
                            f.bytes,
                            f.sha256
                        ),
                    );
                } else {
                    good += 1;
                }
            }
        }
    }
    for t in &manifest.scenario.tables {
        if !listed.contains(t) {
            out.fail(
                "checksums",
                t,
                "a table of the scenario without a checksum".into(),
            );
        }
    }
    out.push(
        "checksums",
        format!("{} files", manifest.files.len()),
        good == manifest.files.len(),
        format!("{good} of {} match the manifest", manifest.files.len()),
    );
    let mut found = Vec::new();
    walk(dir, dir, &mut found);
    for rel in found {
        if rel != MANIFEST_FILE && !listed.contains(&rel) {
            out.rows.push(CheckRow {
                check: "checksums",
                subject: rel,
                verdict: Verdict::Note,
                detail: "not in the manifest; no check reads it".into(),
            });
        }
    }
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            walk(root, &p, out);
        } else if let Ok(rel) = p.strip_prefix(root) {
            let parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            out.push(parts.join("/"));
        }
    }
}

/// `value <= limit`, false for a NaN: a figure that is not a number fails.
fn within(value: f64, limit: f64) -> bool {
    value <= limit
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// What one certificate's check found: pass or fail, and why.
fn certificate_verdict(
    dir: &Path,
    rel: &str,
    vertex: [f64; 3],
    mission: &Mission,
) -> Result<String, String> {
    let traj = read::certificate(dir, rel).map_err(|e| e.to_string())?;
    with_model!(&mission.vehicle, m => {
        mission
            .certificate_shape()
            .check(&traj)
            .map_err(|e| e.to_string())?;
        let it = trajectory_to_iterate(&traj);
        let node = it.ignition_point(m);
        let off = distance(node, vertex);
        if !within(off, VERTEX_MATCH_M) {
            return Err(format!(
                "its ignition node {node:?} is {off:.3e} m from the vertex {vertex:?}"
            ));
        }
        let acceptance = &mission.acceptance;
        let (v, _) = verify_default(m, &it, acceptance.verify_rtol)
            .map_err(|e| format!("re-integration: {e}"))?;
        let mut broken = Vec::new();
        if !within(v.landing_miss_m, acceptance.landing_tolerance_m) {
            broken.push(format!(
                "lands {:.3} m from the pad (tolerance {} m)",
                v.landing_miss_m, acceptance.landing_tolerance_m
            ));
        }
        let worst = v.worst_path();
        if let Some(w) = worst.filter(|w| !within(w.relative_violation, acceptance.max_path_violation)) {
            broken.push(w.beyond(acceptance.max_path_violation));
        }
        let ignition_off = distance(v.ignition_point, vertex);
        if !within(ignition_off, acceptance.landing_tolerance_m) {
            broken.push(format!(
                "the re-integrated flight passes {ignition_off:.3} m from the vertex at ignition (tolerance {} m)",
                acceptance.landing_tolerance_m
            ));
        }
        let worst_text = worst
            .map(|w| format!(", worst path {} {:+.2}%", w.name, 100.0 * w.relative_violation))
            .unwrap_or_default();
        let summary = format!(
            "lands {:.3} m from the pad{worst_text}, ignition {:.3e} m from the vertex",
            v.landing_miss_m, ignition_off
        );
        if broken.is_empty() {
            Ok(summary)
        } else {
            Err(broken.join("; "))
        }
    })
}

fn certificates(
    dir: &Path,
    manifest: &Manifest,
    mission: &Mission,
    points: &[ReportPoint],
    hull: &read::HullFile,
    progress: &(dyn Fn(usize, usize) + Sync),
    out: &mut BundleCheck,
) {
    let listed: BTreeSet<usize> = manifest
        .files
        .iter()
        .filter_map(|f| certificate_pid(&f.path))
        .collect();
    let mut work = Vec::new();
    for v in &hull.vertices {
        let rel = certificate_file(v.pid);
        if !listed.contains(&v.pid) {
            out.fail(
                "certificate",
                format!("point {}", v.pid),
                format!("hull vertex without a certificate ({rel} is not in the manifest)"),
            );
            continue;
        }
        match points.get(v.pid) {
            Some(p) if distance(p.point, v.point) <= VERTEX_MATCH_M => {}
            Some(p) => out.fail(
                "hull",
                format!("point {}", v.pid),
                format!(
                    "hull.json puts the vertex at {:?}, points.csv at {:?}",
                    v.point, p.point
                ),
            ),
            None => out.fail(
                "hull",
                format!("point {}", v.pid),
                "a hull vertex that points.csv does not have".into(),
            ),
        }
        work.push((v.pid, rel, v.point));
    }
    let total = work.len();
    let done = AtomicUsize::new(0);
    progress(0, total);
    let verdicts: Vec<(usize, String, Result<String, String>)> = work
        .par_iter()
        .map(|(pid, rel, vertex)| {
            let verdict = certificate_verdict(dir, rel, *vertex, mission);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            (*pid, rel.clone(), verdict)
        })
        .collect();
    for (pid, rel, verdict) in verdicts {
        let subject = format!("point {pid} ({rel})");
        match verdict {
            Ok(detail) => out.push("certificate", subject, true, detail),
            Err(detail) => out.fail("certificate", subject, detail),
        }
    }
}

fn hull_rebuilt(points: &[ReportPoint], hull: &read::HullFile, out: &mut BundleCheck) {
    let coords: Vec<[f64; 3]> = points.iter().map(|p| p.point).collect();
    for (k, p) in points.iter().enumerate() {
        if p.pid != k {
            out.fail(
                "hull",
                "points.csv",
                format!("row {} has pid {}; pids run 0, 1, 2, ...", k + 2, p.pid),
            );
            return;
        }
    }
    let rebuilt = CertifiedHull::of_points(&coords);
    let volume = rebuilt.volume();
    let scale = volume.abs().max(hull.volume_m3.abs()).max(1.0);
    out.push(
        "hull",
        "volume",
        (volume - hull.volume_m3).abs() <= VOLUME_RELATIVE * scale,
        format!(
            "rebuilt from {} points: {volume:.9e} m^3; hull.json: {:.9e} m^3",
            points.len(),
            hull.volume_m3
        ),
    );
    let stored: BTreeSet<usize> = hull.vertices.iter().map(|v| v.pid).collect();
    if rebuilt.hull().dimension() == 3 {
        let vertices: BTreeSet<usize> = rebuilt.vertex_pids().into_iter().collect();
        let missing: Vec<_> = vertices.difference(&stored).collect();
        let extra: Vec<_> = stored.difference(&vertices).collect();
        out.push(
            "hull",
            "vertices",
            missing.is_empty() && extra.is_empty(),
            if missing.is_empty() && extra.is_empty() {
                format!("{} vertices, as stored", vertices.len())
            } else {
                format!("the rebuilt hull also has {missing:?}; hull.json also has {extra:?}")
            },
        );
    }
    let flagged: BTreeSet<usize> = points.iter().filter(|p| p.on_hull).map(|p| p.pid).collect();
    out.push(
        "hull",
        "on_hull",
        flagged == stored,
        format!(
            "{} points flagged on_hull in points.csv, {} vertices in hull.json",
            flagged.len(),
            stored.len()
        ),
    );
}

fn counts(
    dir: &Path,
    manifest: &Manifest,
    points: &[ReportPoint],
    hull: &read::HullFile,
    out: &mut BundleCheck,
) {
    let c = &manifest.counts;
    let certificates = manifest
        .files
        .iter()
        .filter(|f| certificate_pid(&f.path).is_some())
        .count() as u64;
    let mut same = |subject: &str, manifest_says: u64, files_say: u64| {
        out.push(
            "counts",
            subject,
            manifest_says == files_say,
            format!("manifest {manifest_says}, files {files_say}"),
        );
    };
    same("points", c.points, points.len() as u64);
    same("accepted", c.accepted, points.len() as u64);
    same("hull vertices", c.hull_vertices, hull.vertices.len() as u64);
    same("hull.json points", hull.points as u64, points.len() as u64);
    same("certificates", c.certificates, certificates);
    let scale = hull.volume_m3.abs().max(1.0);
    out.push(
        "counts",
        "hull volume",
        (manifest.hull.volume_m3 - hull.volume_m3).abs() <= VOLUME_RELATIVE * scale,
        format!(
            "manifest {:.9e} m^3, hull.json {:.9e} m^3",
            manifest.hull.volume_m3, hull.volume_m3
        ),
    );
    match volume_file(dir) {
        Err(e) => out.fail("counts", "volume history", e.to_string()),
        Ok(history) => {
            let last = history.last().map(|v| v.volume_m3);
            let agrees = history.len() as u64 == manifest.volume_history.records
                && last == manifest.volume_history.final_volume_m3
                && last.is_none_or(|v| (v - hull.volume_m3).abs() <= VOLUME_RELATIVE * scale);
            out.push(
                "counts",
                "volume history",
                agrees,
                format!(
                    "{} records ending at {}; manifest {} records ending at {}; hull {:.9e} m^3",
                    history.len(),
                    last.map(|v| format!("{v:.9e} m^3")).unwrap_or("-".into()),
                    manifest.volume_history.records,
                    manifest
                        .volume_history
                        .final_volume_m3
                        .map(|v| format!("{v:.9e} m^3"))
                        .unwrap_or("-".into()),
                    hull.volume_m3
                ),
            );
        }
    }
}
