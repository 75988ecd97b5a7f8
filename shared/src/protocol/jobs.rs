//! Bodies of the job routes: submission, status, listing, cancellation and
//! the result views (hull, points, volume history).

use super::state::{HullFormat, JobStatus, PointsFormat};
use crate::reach::hull::HullSummary;
use crate::reach::report::{PointProvenance, ReportPoint};
use crate::reach::sampler::SamplerKind;
use crate::wire::Outcome;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Body of `POST /v1/jobs`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateJob {
    pub scenario: ScenarioInput,
    #[serde(default)]
    pub settings: JobSettingsRequest,
}

impl CreateJob {
    /// A job on a bundled scenario.
    pub fn bundled(name: &str, settings: JobSettingsRequest) -> CreateJob {
        CreateJob {
            scenario: ScenarioInput::Bundled(BundledScenario {
                bundled: name.to_string(),
            }),
            settings,
        }
    }
}

/// The scenario of a submission: a bundled one by name, or a whole
/// scenario document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum ScenarioInput {
    Bundled(BundledScenario),
    Stored(StoredScenario),
    Inline(ScenarioDocument),
}

/// A scenario stored on the server (`POST /v1/scenarios`), by its hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StoredScenario {
    pub hash: String,
}

/// Answer to `POST /v1/scenarios`: where the scenario is stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScenarioStored {
    /// Its content hash (the tables included); name it in a job as
    /// `{"scenario": {"hash": HASH}}`.
    pub hash: String,
    pub name: String,
    /// False when the same scenario was stored already.
    pub created: bool,
}

/// A scenario shipped with the server, by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BundledScenario {
    #[schema(example = "lander-3dof")]
    pub bundled: String,
}

/// A scenario document, as `Scenario::to_json_value` writes it. Its
/// fields are the scenario format's (see `configs/`), checked one by one
/// by the scenario parser, which reports every bad field.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(transparent)]
#[schema(value_type = Object)]
pub struct ScenarioDocument(pub serde_json::Map<String, serde_json::Value>);

/// Settings of a submission; every one has a default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct JobSettingsRequest {
    /// Tasks the job runs, the initial min-fuel solve included (default
    /// 100, at most the server's `max_iterations`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1)]
    pub iterations: Option<u64>,
    /// How expansion directions are chosen (default dual).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampler: Option<SamplerKind>,
    /// Seed of the sampler (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 9223372036854775807.0)]
    pub seed: Option<u64>,
    /// Claims of one task before it is declared dead (default: the
    /// server's `max_attempts`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 100)]
    pub max_attempts: Option<u32>,
    /// Done early once the sampler's gap (the largest facet gap over the
    /// hull diameter) is at or below this; a number above 0 (default:
    /// none, run every task).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0)]
    pub target_gap: Option<f64>,
}

/// The settings a job runs with, defaults filled in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobSettings {
    /// Tasks the job runs, the initial min-fuel solve included.
    pub iterations: u64,
    pub sampler: SamplerKind,
    pub seed: u64,
    pub max_attempts: u32,
    /// The early stop, if one was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_gap: Option<f64>,
}

/// Answer to `POST /v1/jobs` (201, with a `Location` header).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobCreated {
    pub id: String,
    pub links: SelfLink,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct SelfLink {
    #[serde(rename = "self")]
    pub self_: String,
}

/// Status and progress of a job, `GET /v1/jobs/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Job {
    pub id: String,
    pub status: JobStatus,
    /// Why the job failed.
    #[schema(required = true)]
    pub message: Option<String>,
    pub scenario: ScenarioRef,
    pub settings: JobSettings,
    pub progress: JobProgress,
    /// Volume of the hull of the accepted points, m^3.
    pub volume: f64,
    /// The sampler's convergence measure: its largest facet gap over the
    /// hull's diameter (dimensionless); null while it is unbounded.
    #[schema(required = true)]
    pub gap: Option<f64>,
    #[schema(format = DateTime)]
    pub created_at: String,
    #[schema(required = true, format = DateTime)]
    pub started_at: Option<String>,
    #[schema(required = true, format = DateTime)]
    pub finished_at: Option<String>,
    #[schema(format = DateTime)]
    pub updated_at: String,
    /// Seconds left at the pace so far (running jobs only).
    #[schema(required = true)]
    pub eta_seconds: Option<f64>,
    #[schema(required = true, format = DateTime)]
    pub eta: Option<String>,
    pub links: JobLinks,
}

/// The scenario a job runs, by content hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScenarioRef {
    pub hash: String,
    pub name: String,
}

/// Counts of a job's tasks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobProgress {
    /// Tasks the job runs (its `iterations`).
    pub target: u64,
    /// Finished tasks: accepted, rejected and dead.
    pub done: u64,
    /// Tasks made so far.
    pub created: u64,
    pub accepted: u64,
    pub rejected: RejectedCounts,
    pub rejected_total: u64,
    pub dead: u64,
    pub queued: u64,
    pub in_flight: u64,
    /// done / target.
    pub fraction: f64,
}

/// Finished tasks by rejecting outcome.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RejectedCounts {
    pub not_converged: u64,
    pub defect_too_large: u64,
    pub landing_miss: u64,
    pub path_violation: u64,
    pub numerical_failure: u64,
}

impl RejectedCounts {
    /// The count of a rejecting outcome; `None` for `accepted`.
    pub fn slot_mut(&mut self, outcome: Outcome) -> Option<&mut u64> {
        match outcome {
            Outcome::NotConverged => Some(&mut self.not_converged),
            Outcome::DefectTooLarge => Some(&mut self.defect_too_large),
            Outcome::LandingMiss => Some(&mut self.landing_miss),
            Outcome::PathViolation => Some(&mut self.path_violation),
            Outcome::NumericalFailure => Some(&mut self.numerical_failure),
            Outcome::Accepted => None,
        }
    }

    /// Each rejecting outcome with its count, in [`Outcome::ALL`] order.
    pub fn by_outcome(&self) -> Vec<(Outcome, u64)> {
        let mut copy = self.clone();
        Outcome::ALL
            .iter()
            .filter_map(|&o| copy.slot_mut(o).map(|n| (o, *n)))
            .collect()
    }

    pub fn total(&self) -> u64 {
        self.by_outcome().iter().map(|(_, n)| n).sum()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobLinks {
    #[serde(rename = "self")]
    pub self_: String,
    pub hull: String,
    pub points: String,
    pub volume_history: String,
}

impl JobLinks {
    pub fn of(id: &str) -> JobLinks {
        JobLinks {
            self_: format!("/v1/jobs/{id}"),
            hull: format!("/v1/jobs/{id}/hull"),
            points: format!("/v1/jobs/{id}/points"),
            volume_history: format!("/v1/jobs/{id}/volume-history"),
        }
    }
}

/// Query of `GET /v1/jobs`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct JobListQuery {
    /// Rows to skip (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<u64>,
    /// Rows to return (default 100, at most the server's `max_page_size`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[param(minimum = 1)]
    pub limit: Option<u64>,
    /// Only jobs with this status.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[param(inline)]
    pub status: Option<JobStatus>,
}

/// A page of jobs, newest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobPage {
    pub items: Vec<Job>,
    /// Jobs matching the query, over all pages.
    pub total: u64,
    pub offset: u64,
    pub limit: u64,
}

/// Answer to `POST /v1/jobs/{id}/cancel`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JobCancelled {
    pub id: String,
    pub status: JobStatus,
}

/// Query of `GET /v1/jobs/{id}/hull`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct HullQuery {
    /// json (default), or obj (also chosen by `Accept: text/plain`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[param(inline)]
    pub format: Option<HullFormat>,
}

/// The current hull of a job's accepted points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Hull {
    pub job_id: String,
    /// Accepted points.
    pub points: u64,
    pub volume: f64,
    #[schema(required = true)]
    pub gap: Option<f64>,
    /// Hull vertices with the pids of the points certifying them.
    pub vertices: Vec<HullVertex>,
    /// Triangles as pids, counter-clockwise from outside.
    pub facets: Vec<[u64; 3]>,
    pub summary: HullGeometry,
    /// What the hull is, and is not: an estimate of the reachable set.
    pub estimate_note: String,
}

pub const HULL_ESTIMATE_NOTE: &str = "the hull of certified points: an estimate of the reachable set, neither an inner nor an outer bound";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HullVertex {
    pub pid: u64,
    pub point: [f64; 3],
}

/// The hull as plain geometry (the library's `HullSummary`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HullGeometry {
    /// Affine dimension of the points (0 for no or one point).
    pub dimension: u64,
    pub volume: f64,
    /// Sum of facet areas; 0 while the hull is not full-dimensional.
    pub surface_area: f64,
    pub vertices: Vec<[f64; 3]>,
    /// For each vertex, the pid of the point certifying it.
    pub point_ids: Vec<u64>,
    /// Triangles as indices into `vertices`, counter-clockwise from outside.
    pub faces: Vec<[u64; 3]>,
}

impl From<HullSummary> for HullGeometry {
    fn from(s: HullSummary) -> HullGeometry {
        HullGeometry {
            dimension: s.dimension as u64,
            volume: s.volume,
            surface_area: s.surface_area,
            vertices: s.vertices,
            point_ids: s.point_ids.into_iter().map(|i| i as u64).collect(),
            faces: s.faces.into_iter().map(|f| f.map(|i| i as u64)).collect(),
        }
    }
}

/// Query of `GET /v1/jobs/{id}/points`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct PointsQuery {
    /// Rows to skip (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<u64>,
    /// Rows to return (default 100, at most the server's `max_page_size`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[param(minimum = 1)]
    pub limit: Option<u64>,
    /// json (default), or csv (also chosen by `Accept: text/csv`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[param(inline)]
    pub format: Option<PointsFormat>,
}

/// An accepted ignition point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Point {
    /// 0, 1, 2... within the job, in acceptance order.
    pub pid: u64,
    pub task_id: i64,
    pub point: [f64; 3],
    pub on_hull: bool,
    /// pid of the point whose trajectory warm-started the solve.
    #[schema(required = true)]
    pub warm_point: Option<u64>,
    #[schema(format = DateTime)]
    pub created_at: String,
    /// Who solved it and what its check measured; null for a point stored
    /// by a server before it kept provenance.
    #[schema(required = true)]
    pub provenance: Option<PointProvenance>,
}

impl From<&Point> for ReportPoint {
    fn from(p: &Point) -> ReportPoint {
        ReportPoint {
            pid: p.pid as usize,
            point: p.point,
            on_hull: p.on_hull,
            warm_pid: p.warm_point.map(|w| w as usize),
            provenance: p.provenance.clone(),
        }
    }
}

/// A page of points, by pid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PointPage {
    pub items: Vec<Point>,
    pub total: u64,
    pub offset: u64,
    pub limit: u64,
}

/// Hull volume after each accepted point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct VolumeHistory {
    pub job_id: String,
    pub items: Vec<VolumeRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct VolumeRecord {
    /// The point whose acceptance this records.
    pub pid: u64,
    /// Tasks the job had finished then, this one included.
    pub tasks_finished: u64,
    pub volume: f64,
    #[schema(required = true)]
    pub gap: Option<f64>,
    #[schema(format = DateTime)]
    pub at: String,
}

/// A certificate flown again: its controls re-integrated from the
/// scenario's initial state, sampled densely, with the path quantities the
/// model reports against their limits (`GET
/// /v1/jobs/{id}/points/{pid}/profile`, the dashboard's charts).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FlightProfile {
    /// `booster` or `lander3dof`.
    pub model: String,
    /// Time of each sample, s.
    pub t: Vec<f64>,
    /// Phase of each sample: `aero` or `powered`.
    pub phase: Vec<String>,
    /// Position of each sample: north, west, up, m.
    pub position: Vec<[f64; 3]>,
    /// Speed of each sample, m/s.
    pub speed: Vec<f64>,
    /// Each path quantity along the flight.
    pub channels: Vec<ProfileChannel>,
    /// Where the re-integrated flight ends, m from the pad.
    pub landing_miss_m: f64,
}

/// One path quantity along a flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ProfileChannel {
    pub name: String,
    pub unit: String,
    pub limit: f64,
    /// `upper` (must stay below the limit) or `lower`.
    pub bound: String,
    /// At each sample; null where the quantity is not defined there (the
    /// throttle in the aerodynamic phase, say).
    #[schema(value_type = Vec<Option<f64>>)]
    pub values: Vec<Option<f64>>,
}

/// Data of a `hull` event of a job's event stream: the hull now, with the
/// vertices this stream has not sent before (all of them on its first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HullEvent {
    /// Accepted points.
    pub points: u64,
    pub volume: f64,
    /// Vertices of the hull now.
    pub vertices: u64,
    /// Vertices new to this stream.
    pub added: Vec<HullVertex>,
}
