//! Result bundles: one reachability result as a set of files a reviewer can
//! check without the server that made it ([`check`]).
//!
//! A bundle is the report's files ([`ReachReport::files`]), the scenario
//! with its tables, and `manifest.json`: what the result is (job, scenario,
//! settings, the builds involved, counts, hull and volume history) and the
//! size and SHA-256 of every other file. `ignition reach --out DIR` writes
//! one as a directory; the service serves one as a gzipped tar
//! (`GET /v1/jobs/{id}/bundle`). The archive is written and read with the
//! `tar` and `flate2` crates; digests come from `sha2`.

pub mod check;
mod read;

pub use read::{read_manifest, read_report};

use crate::protocol::BuildInfo;
use crate::reach::report::{write_files, ReachReport, ReportError};
use crate::scenario::{Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The value of `manifest.format`.
pub const FORMAT: &str = "ignition-bundle/1";
pub const MANIFEST_FILE: &str = "manifest.json";
/// The scenario, its tables (if any) under [`TABLES_DIR`] beside it.
pub const SCENARIO_FILE: &str = "scenario/scenario.toml";
pub const TABLES_DIR: &str = "scenario/tables";
/// `Content-Type` of the archive.
pub const ARCHIVE_MEDIA_TYPE: &str = "application/gzip";

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// When the bundle was written, RFC 3339.
    pub created_at: String,
    /// The build that wrote the bundle.
    pub producer: BuildInfo,
    /// The builds that solved its points (labels as in `points.csv`).
    pub point_builds: Vec<String>,
    /// The service job (absent for `ignition reach`).
    pub job: Option<ManifestJob>,
    pub scenario: ManifestScenario,
    pub settings: ManifestSettings,
    pub counts: ManifestCounts,
    pub hull: ManifestHull,
    pub volume_history: ManifestVolumeHistory,
    /// Every file of the bundle but the manifest, by path.
    pub files: Vec<ManifestFile>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestJob {
    pub id: String,
    pub status: String,
    pub created_at: String,
    pub finished_at: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestScenario {
    pub name: String,
    pub model: String,
    /// The content hash of the scenario as the run used it (its tables
    /// named where the run found them); the bundled copy names its own.
    pub hash: String,
    /// [`SCENARIO_FILE`].
    pub file: String,
    /// The table files, in the bundle.
    pub tables: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestSettings {
    /// Tasks after the initial solve (`reach`) or in all (service).
    pub iterations: u64,
    pub sampler: String,
    pub seed: u64,
    /// Local threads (`reach`).
    pub threads: Option<u64>,
    /// Tasks planned ahead of the oldest unmerged result (`reach`): with
    /// the seed, what makes a local run reproducible.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lookahead: Option<u64>,
    /// Claims a task may have (service).
    pub max_attempts: Option<u32>,
    /// The early stop the run was given, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_gap: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestCounts {
    /// Results recorded, the initial solve included.
    pub tasks_finished: u64,
    pub accepted: u64,
    /// Rejected results by cause.
    pub rejected: BTreeMap<String, u64>,
    /// Tasks given up after their last attempt (service).
    pub dead: u64,
    /// Rows of `points.csv`.
    pub points: u64,
    pub hull_vertices: u64,
    pub certificates: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestHull {
    pub volume_m3: f64,
    pub gap: Option<f64>,
    pub json: String,
    pub obj: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestVolumeHistory {
    pub file: String,
    pub records: u64,
    /// The volume of the last record, m^3.
    pub final_volume_m3: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManifestFile {
    /// Relative, `/`-separated.
    pub path: String,
    pub bytes: u64,
    /// Lower-case hex.
    pub sha256: String,
}

/// What a bundle is made from.
pub struct BundleInput<'a> {
    pub report: &'a ReachReport,
    /// The scenario as the run used it, and its content hash then (a
    /// stored scenario is read back by this build, whose defaults may
    /// differ from the build that stored it).
    pub scenario: &'a Scenario,
    pub scenario_hash: String,
    pub job: Option<ManifestJob>,
    pub settings: ManifestSettings,
    /// `tasks_finished`, `accepted`, `rejected` and `dead`; the rest is
    /// counted from the report.
    pub counts: ManifestCounts,
    pub producer: BuildInfo,
}

/// A bundle in memory: its manifest and its other files.
#[derive(Debug, Clone)]
pub struct Bundle {
    pub manifest: Manifest,
    /// By relative path, the manifest excluded.
    pub files: Vec<(String, Vec<u8>)>,
}

/// Why a bundle cannot be made, written or read.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    #[error(transparent)]
    Report(#[from] ReportError),
    #[error("the scenario's tables: {0}")]
    Scenario(#[from] ScenarioError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Malformed { path: String, message: String },
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> BundleError + '_ {
    move |source| BundleError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// The scenario's files in a bundle: the scenario, naming the bundled
/// tables, and the tables' text (the embedded ones where it names none).
pub fn scenario_files(scenario: &Scenario) -> Result<Vec<(String, Vec<u8>)>, BundleError> {
    let mut copy = scenario.clone();
    let mut files = Vec::new();
    if let Scenario::Booster(b) = &mut copy {
        for (name, text) in b.table_texts()? {
            files.push((format!("{TABLES_DIR}/{name}"), text.into_bytes()));
        }
        // Relative to the scenario file, which `Scenario::load` resolves.
        b.tables.inline = None;
        b.tables.dir = Some(
            Path::new(TABLES_DIR)
                .strip_prefix("scenario")
                .expect("the tables lie under the scenario's directory")
                .display()
                .to_string(),
        );
    }
    files.insert(
        0,
        (
            SCENARIO_FILE.to_string(),
            copy.to_toml_string().into_bytes(),
        ),
    );
    Ok(files)
}

impl Bundle {
    /// The bundle of a finished (or running) reachability result.
    pub fn assemble(input: BundleInput<'_>) -> Result<Bundle, BundleError> {
        let report = input.report;
        let mut files = report.files()?;
        let scenario = scenario_files(input.scenario)?;
        let tables = scenario
            .iter()
            .map(|(p, _)| p.clone())
            .filter(|p| p != SCENARIO_FILE)
            .collect();
        files.extend(scenario);
        let mut point_builds: Vec<String> = Vec::new();
        for p in &report.points {
            if let Some(v) = &p.provenance {
                if !point_builds.contains(&v.build) {
                    point_builds.push(v.build.clone());
                }
            }
        }
        let listed = files
            .iter()
            .map(|(path, body)| ManifestFile {
                path: path.clone(),
                bytes: body.len() as u64,
                sha256: sha256_hex(body),
            })
            .collect();
        let manifest = Manifest {
            format: FORMAT.to_string(),
            created_at: humantime::format_rfc3339_millis(std::time::SystemTime::now()).to_string(),
            producer: input.producer,
            point_builds,
            job: input.job,
            scenario: ManifestScenario {
                name: input.scenario.name().to_string(),
                model: input.scenario.model().to_string(),
                hash: input.scenario_hash,
                file: SCENARIO_FILE.to_string(),
                tables,
            },
            settings: input.settings,
            counts: ManifestCounts {
                points: report.points.len() as u64,
                hull_vertices: report.hull.vertices.len() as u64,
                certificates: report.certificates.len() as u64,
                ..input.counts
            },
            hull: ManifestHull {
                volume_m3: report.hull.volume_m3,
                gap: report.hull.gap,
                json: crate::reach::report::HULL_JSON_FILE.to_string(),
                obj: crate::reach::report::HULL_OBJ_FILE.to_string(),
            },
            volume_history: ManifestVolumeHistory {
                file: crate::reach::report::VOLUME_FILE.to_string(),
                records: report.volume_history.len() as u64,
                final_volume_m3: report.volume_history.last().map(|v| v.volume_m3),
            },
            files: listed,
        };
        Ok(Bundle { manifest, files })
    }

    /// The manifest as it is written.
    pub fn manifest_json(&self) -> Vec<u8> {
        serde_json::to_vec_pretty(&self.manifest).expect("plain data serializes")
    }

    /// Writes every file and the manifest into `dir`; returns the paths.
    pub fn write_dir(&self, dir: &Path) -> Result<Vec<PathBuf>, BundleError> {
        let mut written = write_files(dir, &self.files)?;
        written.extend(write_files(
            dir,
            &[(MANIFEST_FILE.to_string(), self.manifest_json())],
        )?);
        Ok(written)
    }

    /// The bundle as a gzipped tar: the manifest first, then the files
    /// in the manifest's order, all under `prefix/`.
    pub fn to_tar_gz(&self, prefix: &str) -> Result<Vec<u8>, BundleError> {
        let gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        let mut tar = tar::Builder::new(gz);
        let manifest = self.manifest_json();
        let entries = std::iter::once((MANIFEST_FILE, manifest.as_slice()))
            .chain(self.files.iter().map(|(p, b)| (p.as_str(), b.as_slice())));
        let archive = Path::new("bundle.tar.gz");
        for (path, body) in entries {
            let mut header = tar::Header::new_gnu();
            header.set_size(body.len() as u64);
            header.set_mode(0o644);
            header.set_mtime(0);
            header.set_cksum();
            tar.append_data(&mut header, format!("{prefix}/{path}"), body)
                .map_err(io_error(archive))?;
        }
        let gz = tar.into_inner().map_err(io_error(archive))?;
        gz.finish().map_err(io_error(archive))
    }
}

/// Unpacks a gzipped tar bundle into `dir`. The archive's single top
/// directory (if it has one) is dropped, so that `dir` holds the manifest.
/// Entries that would land outside `dir` are refused.
pub fn unpack_tar_gz(archive: &Path, dir: &Path) -> Result<(), BundleError> {
    let file = std::fs::File::open(archive).map_err(io_error(archive))?;
    unpack(file, archive, dir)
}

/// [`unpack_tar_gz`] of an archive in memory (as fetched from a server).
pub fn unpack_tar_gz_bytes(archive: &[u8], dir: &Path) -> Result<(), BundleError> {
    unpack(archive, Path::new("bundle.tar.gz"), dir)
}

/// Unpacks the gzipped tar read from `source`; `archive` names it in errors.
fn unpack(source: impl std::io::Read, archive: &Path, dir: &Path) -> Result<(), BundleError> {
    let mut tar = tar::Archive::new(flate2::read::GzDecoder::new(source));
    let malformed = |message: String| BundleError::Malformed {
        path: archive.display().to_string(),
        message,
    };
    for entry in tar.entries().map_err(io_error(archive))? {
        let mut entry = entry.map_err(io_error(archive))?;
        if !entry.header().entry_type().is_file() {
            continue;
        }
        let path = entry.path().map_err(io_error(archive))?.into_owned();
        let mut parts = path.components().collect::<Vec<_>>();
        if parts.len() > 1 {
            parts.remove(0);
        }
        let rel: PathBuf = parts.iter().collect();
        if rel
            .components()
            .any(|c| !matches!(c, std::path::Component::Normal(_)))
        {
            return Err(malformed(format!(
                "entry `{}` leaves the bundle",
                path.display()
            )));
        }
        let target = dir.join(&rel);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent).map_err(io_error(parent))?;
        }
        entry.unpack(&target).map_err(io_error(&target))?;
    }
    Ok(())
}

/// The counts of a local run: every record, by outcome.
pub fn counts_of_run(run: &crate::reach::engine::ReachRun) -> ManifestCounts {
    let by_outcome = run.outcome_counts();
    let accepted = by_outcome
        .get(crate::wire::Outcome::Accepted.as_str())
        .copied()
        .unwrap_or(0) as u64;
    ManifestCounts {
        tasks_finished: run.records.len() as u64,
        accepted,
        rejected: by_outcome
            .into_iter()
            .filter(|(k, _)| *k != crate::wire::Outcome::Accepted.as_str())
            .map(|(k, v)| (k.to_string(), v as u64))
            .collect(),
        dead: 0,
        points: 0,
        hull_vertices: 0,
        certificates: 0,
    }
}
