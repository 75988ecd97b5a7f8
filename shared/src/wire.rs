//! Values that cross process boundaries: reachability tasks and their
//! results, shipped from the server to workers and back, and run in-process
//! by the local engine. Each is self-contained (the scenario travels by
//! content hash beside it).

use crate::trajectory::Trajectory;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

// The optimizer owns it; tasks carry it.
pub use crate::optim::Objective;

/// The optimization problem one task solves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TaskSpec {
    /// P1 from the zero-control guess: the first point of the set.
    Initial { objective: Objective },
    /// The paper's P2: maximize mu with r(1/2) = origin + mu * direction.
    Ray {
        origin: [f64; 3],
        direction: [f64; 3],
    },
    /// Support variant: maximize direction . r(1/2).
    Support { direction: [f64; 3] },
}

/// One unit of reachability work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ExpansionTask {
    pub spec: TaskSpec,
    /// Where the task starts (none for Initial): the certificate of a hull
    /// point, or for a ray the blend of the certificates of the facet it
    /// crosses (`reach::state`).
    pub warm_start: Option<Trajectory>,
    /// Id of that hull point (of a blend, the heaviest part), for the
    /// expansion-route record.
    pub warm_point: Option<u64>,
}

impl ExpansionTask {
    /// The initial solve of a job (P1 with `objective`, from the
    /// zero-control guess).
    pub fn initial(objective: Objective) -> Self {
        ExpansionTask {
            spec: TaskSpec::Initial { objective },
            warm_start: None,
            warm_point: None,
        }
    }
}

/// How a task ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Feasible, verified by re-integration: the point joins the hull.
    Accepted,
    /// SCP hit its iteration budget.
    NotConverged,
    /// Converged, but a dynamics defect exceeds the acceptance bound.
    DefectTooLarge,
    /// Re-integrated landing farther from the pad than the tolerance.
    LandingMiss,
    /// A path constraint of the re-integrated flight is exceeded by more
    /// than the scenario's `acceptance.max_path_violation`.
    PathViolation,
    /// Solver failure, non-finite values.
    NumericalFailure,
}

impl Outcome {
    pub const ALL: [Outcome; 6] = [
        Outcome::Accepted,
        Outcome::NotConverged,
        Outcome::DefectTooLarge,
        Outcome::LandingMiss,
        Outcome::PathViolation,
        Outcome::NumericalFailure,
    ];
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Accepted => "accepted",
            Outcome::NotConverged => "not_converged",
            Outcome::DefectTooLarge => "defect_too_large",
            Outcome::LandingMiss => "landing_miss",
            Outcome::PathViolation => "path_violation",
            Outcome::NumericalFailure => "numerical_failure",
        }
    }
}

/// Numbers about one solve.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct SolveStats {
    pub scp_iterations: usize,
    pub wall_s: f64,
    /// The SCP's time by step, summed over its iterations, s: linearizing
    /// and propagating the dynamics, building the conic subproblems, and
    /// Clarabel. The rest of `wall_s` is mostly the re-integration check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linearize_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assemble_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conic_s: Option<f64>,
    /// Largest dynamics defect, in scaled units.
    pub max_defect_scaled: f64,
    /// Distance from the pad of the re-integrated landing, m.
    pub landing_miss_m: Option<f64>,
    /// Speed at the end of the re-integrated trajectory, m/s.
    pub final_speed_m_s: Option<f64>,
    /// The path constraint of the re-integrated flight nearest its limit
    /// (or furthest beyond it), by name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_path: Option<String>,
    /// Its relative violation, (value - limit) / |limit| (<= 0: satisfied).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_path_relative: Option<f64>,
    /// Objective value of the converged solution.
    pub objective: Option<f64>,
}

/// What a worker posts back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TaskResult {
    pub outcome: Outcome,
    /// r(1/2) of the solution (present for every outcome that produced one).
    pub ignition_point: Option<[f64; 3]>,
    /// The certificate (present when accepted).
    pub trajectory: Option<Trajectory>,
    /// direction . r(1/2) for Support tasks (what the facet sampler records).
    pub support_value: Option<f64>,
    /// Ray tasks: the unit outward normal of the reachable set at the
    /// ignition point, from the multipliers of the point constraint (what
    /// the dual sampler records as a supporting plane). Optional: a worker
    /// that does not send it gives the sampler less to work with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub support_normal: Option<[f64; 3]>,
    pub stats: SolveStats,
    pub message: Option<String>,
}
