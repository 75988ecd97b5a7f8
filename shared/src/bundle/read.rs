//! Reading a report back from a bundle's files: the inverse of
//! [`ReachReport::files`] (without `tasks.csv`, which no check needs).

use super::{BundleError, Manifest};
use crate::reach::report::{
    PointProvenance, ReachReport, ReportHull, ReportPoint, ReportVolume, HULL_JSON_FILE,
    POINTS_FILE, VOLUME_FILE,
};
use crate::trajectory::Trajectory;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

fn malformed(path: &str, message: impl Into<String>) -> BundleError {
    BundleError::Malformed {
        path: path.to_string(),
        message: message.into(),
    }
}

fn read_text(dir: &Path, rel: &str) -> Result<String, BundleError> {
    let path = dir.join(rel);
    std::fs::read_to_string(&path).map_err(|source| BundleError::Io { path, source })
}

/// One CSV file as rows of named fields.
struct Csv {
    file: &'static str,
    columns: HashMap<String, usize>,
    rows: Vec<csv::StringRecord>,
}

impl Csv {
    fn parse(file: &'static str, text: &str) -> Result<Csv, BundleError> {
        let mut reader = csv::Reader::from_reader(text.as_bytes());
        let header = reader
            .headers()
            .map_err(|e| malformed(file, e.to_string()))?
            .clone();
        let columns = header
            .iter()
            .enumerate()
            .map(|(i, h)| (h.to_string(), i))
            .collect();
        let rows = reader
            .records()
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| malformed(file, e.to_string()))?;
        Ok(Csv {
            file,
            columns,
            rows,
        })
    }

    /// Field `column` of row `row` (0-based, after the header); empty when
    /// the column is absent.
    fn text<'a>(&self, row: &'a csv::StringRecord, column: &str) -> &'a str {
        self.columns
            .get(column)
            .and_then(|&i| row.get(i))
            .unwrap_or("")
    }

    fn value<T: std::str::FromStr>(
        &self,
        row: &csv::StringRecord,
        k: usize,
        column: &str,
    ) -> Result<Option<T>, BundleError> {
        let text = self.text(row, column);
        if text.is_empty() {
            return Ok(None);
        }
        text.parse().map(Some).map_err(|_| {
            malformed(
                self.file,
                format!("row {}, column {column}: `{text}` is not a number", k + 2),
            )
        })
    }

    fn required<T: std::str::FromStr>(
        &self,
        row: &csv::StringRecord,
        k: usize,
        column: &str,
    ) -> Result<T, BundleError> {
        self.value(row, k, column)?.ok_or_else(|| {
            malformed(
                self.file,
                format!("row {}, column {column}: missing", k + 2),
            )
        })
    }
}

fn points(text: &str) -> Result<Vec<ReportPoint>, BundleError> {
    let csv = Csv::parse(POINTS_FILE, text)?;
    csv.rows
        .iter()
        .enumerate()
        .map(|(k, row)| {
            let worker = csv.text(row, "worker_id");
            let provenance = if worker.is_empty() {
                None
            } else {
                Some(PointProvenance {
                    worker_id: worker.to_string(),
                    build: csv.text(row, "build").to_string(),
                    attempt: csv.required(row, k, "attempt")?,
                    scp_iterations: csv.required(row, k, "scp_iterations")?,
                    solve_s: csv.required(row, k, "solve_s")?,
                    landing_miss_m: csv.value(row, k, "landing_miss_m")?,
                    worst_path: Some(csv.text(row, "worst_path").to_string())
                        .filter(|s| !s.is_empty()),
                    worst_path_relative: csv.value(row, k, "worst_path_relative")?,
                })
            };
            let on_hull = match csv.text(row, "on_hull") {
                "true" => true,
                "false" => false,
                other => {
                    return Err(malformed(
                        POINTS_FILE,
                        format!(
                            "row {}, column on_hull: `{other}` is not true or false",
                            k + 2
                        ),
                    ))
                }
            };
            Ok(ReportPoint {
                pid: csv.required(row, k, "pid")?,
                point: [
                    csv.required(row, k, "x_m")?,
                    csv.required(row, k, "y_m")?,
                    csv.required(row, k, "z_m")?,
                ],
                on_hull,
                warm_pid: csv.value(row, k, "warm_pid")?,
                provenance,
            })
        })
        .collect()
}

fn volume_history(text: &str) -> Result<Vec<ReportVolume>, BundleError> {
    let csv = Csv::parse(VOLUME_FILE, text)?;
    csv.rows
        .iter()
        .enumerate()
        .map(|(k, row)| {
            Ok(ReportVolume {
                tasks_finished: csv.required(row, k, "tasks_finished")?,
                points: csv.required(row, k, "points")?,
                volume_m3: csv.required(row, k, "volume_m3")?,
                gap: csv.value(row, k, "gap")?,
                wall_s: csv.required(row, k, "wall_s")?,
            })
        })
        .collect()
}

/// `hull.json` as [`ReachReport::hull_json`] writes it.
#[derive(Deserialize)]
pub(crate) struct HullFile {
    pub volume_m3: f64,
    pub gap: Option<f64>,
    pub points: usize,
    pub vertices: Vec<HullFileVertex>,
    pub facets: Vec<[usize; 3]>,
}

#[derive(Deserialize)]
pub(crate) struct HullFileVertex {
    pub pid: usize,
    pub point: [f64; 3],
}

pub(crate) fn hull_file(dir: &Path) -> Result<HullFile, BundleError> {
    serde_json::from_str(&read_text(dir, HULL_JSON_FILE)?)
        .map_err(|e| malformed(HULL_JSON_FILE, e.to_string()))
}

/// Point id of a certificate path (`trajectories/point-00012.json`).
pub(crate) fn certificate_pid(path: &str) -> Option<usize> {
    path.strip_prefix("trajectories/point-")?
        .strip_suffix(".json")?
        .parse()
        .ok()
}

pub(crate) fn certificate(dir: &Path, rel: &str) -> Result<Trajectory, BundleError> {
    serde_json::from_str(&read_text(dir, rel)?).map_err(|e| malformed(rel, e.to_string()))
}

/// The report a bundle directory holds: points, hull, volume history and
/// every certificate the manifest lists.
pub fn read_report(dir: &Path, manifest: &Manifest) -> Result<ReachReport, BundleError> {
    let hull = hull_file(dir)?;
    let mut certificates = BTreeMap::new();
    for f in &manifest.files {
        if let Some(pid) = certificate_pid(&f.path) {
            certificates.insert(pid, certificate(dir, &f.path)?);
        }
    }
    let report = ReachReport {
        points: points(&read_text(dir, POINTS_FILE)?)?,
        hull: ReportHull {
            volume_m3: hull.volume_m3,
            gap: hull.gap,
            vertices: hull.vertices.iter().map(|v| v.pid).collect(),
            facets: hull.facets,
        },
        volume_history: volume_history(&read_text(dir, VOLUME_FILE)?)?,
        tasks: Vec::new(),
        certificates,
    };
    report
        .validated()
        .map_err(|e| malformed(POINTS_FILE, e.to_string()))
}

/// Reads `manifest.json` of a bundle directory.
pub fn read_manifest(dir: &Path) -> Result<Manifest, BundleError> {
    let text = read_text(dir, super::MANIFEST_FILE)?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| malformed(super::MANIFEST_FILE, e.to_string()))?;
    if manifest.format != super::FORMAT {
        return Err(malformed(
            super::MANIFEST_FILE,
            format!(
                "format `{}` is not {}, the one this build reads",
                manifest.format,
                super::FORMAT
            ),
        ));
    }
    Ok(manifest)
}

/// The points of `points.csv` in a bundle directory.
pub(crate) fn points_file(dir: &Path) -> Result<Vec<ReportPoint>, BundleError> {
    points(&read_text(dir, POINTS_FILE)?)
}

/// The records of `volume_history.csv` in a bundle directory.
pub(crate) fn volume_file(dir: &Path) -> Result<Vec<ReportVolume>, BundleError> {
    volume_history(&read_text(dir, VOLUME_FILE)?)
}
