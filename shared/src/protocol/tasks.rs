//! Bodies of the work protocol (bearer token): claim, heartbeat, result,
//! release.

use super::state::{ConflictReason, JobStatus};
use super::version::BuildInfo;
use crate::wire::{ExpansionTask, TaskResult};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Body of `POST /v1/tasks/claim`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ClaimRequest {
    /// 1 to 200 characters.
    pub worker_id: String,
    /// Tasks the worker can start now (1 to 1024).
    #[schema(minimum = 1, maximum = 1024)]
    pub capacity: u32,
    /// All threads of the worker (default: capacity); sizes the queue.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 1024)]
    pub threads: Option<u32>,
    /// Longest wait for work when none is queued, ms (default 0; capped
    /// by the server's `max_claim_wait_ms`).
    #[serde(default)]
    pub wait_ms: u64,
    /// The worker's build; a server refuses a worker without one, or one
    /// whose work protocol or results model differs (409
    /// `incompatible_worker`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<BuildInfo>,
}

/// Answer to a claim: the leased tasks, possibly none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ClaimResponse {
    pub tasks: Vec<ClaimedTask>,
    pub lease_seconds: u64,
}

/// A leased task as a worker receives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ClaimedTask {
    pub task_id: i64,
    pub job_id: String,
    /// 1 for the first claim of the task, 2 after one expired lease, ...
    pub attempt: u32,
    /// Names this claim in the heartbeats, the result and the release.
    pub attempt_token: String,
    #[schema(format = DateTime)]
    pub lease_deadline: String,
    pub lease_seconds: u64,
    /// Fetch the scenario at `/v1/scenarios/{scenario_hash}` (immutable).
    pub scenario_hash: String,
    pub task: ExpansionTask,
}

/// Body of heartbeat and release: the claim they are about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AttemptRequest {
    pub attempt_token: String,
}

/// Answer to a heartbeat: the new deadline, or that the task should stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HeartbeatResponse {
    /// The job was cancelled or finished: stop the task, drop its result.
    pub cancelled: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(format = DateTime)]
    pub lease_deadline: Option<String>,
}

/// Body of `POST /v1/tasks/{id}/result`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ResultRequest {
    pub attempt_token: String,
    pub result: TaskResult,
    /// The build that computed the result; checked as in a claim, so a
    /// result from another solver is never recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub build: Option<BuildInfo>,
}

/// Answer to a posted result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ResultResponse {
    /// The result was stored now; false for a repeat.
    pub applied: bool,
    /// Why it was not applied (`already_recorded`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<ConflictReason>,
    /// pid of the stored point, for an applied accepted result.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point_id: Option<u64>,
    pub job_status: JobStatus,
}

/// Answer to a release.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ReleaseResponse {
    pub released: bool,
}
