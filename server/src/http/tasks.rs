//! The work protocol: claim, heartbeat, result, release (bearer token).

use super::error::{ApiError, ApiResult, FieldError};
use super::{ApiContext, ApiJson};
use crate::queue;
use axum::extract::{Path, State};
use axum::Json;
use ignition_shared::protocol::{
    AttemptRequest, BuildInfo, ClaimRequest, ClaimResponse, ConflictReason, HeartbeatResponse,
    ReleaseResponse, ResultRequest, ResultResponse,
};
use ignition_shared::reach::report::build_label;
use std::time::Duration;

const MAX_CAPACITY: u32 = 1024;
const MAX_WORKER_ID: usize = 200;

fn task_id(id: &str) -> ApiResult<i64> {
    id.parse()
        .map_err(|_| ApiError::NotFound(format!("task {id}")))
}

fn check_claim(req: &ClaimRequest) -> ApiResult<()> {
    let mut errors = Vec::new();
    if req.worker_id.is_empty() || req.worker_id.len() > MAX_WORKER_ID {
        errors.push(FieldError::new(
            "worker_id",
            &req.worker_id,
            format!("must be 1 to {MAX_WORKER_ID} characters"),
        ));
    }
    if req.capacity == 0 || req.capacity > MAX_CAPACITY {
        errors.push(FieldError::new(
            "capacity",
            req.capacity,
            format!("must be from 1 to {MAX_CAPACITY}"),
        ));
    }
    if let Some(t) = req.threads.filter(|t| *t == 0 || *t > MAX_CAPACITY) {
        errors.push(FieldError::new(
            "threads",
            t,
            format!("must be from 1 to {MAX_CAPACITY}"),
        ));
    }
    if errors.is_empty() {
        Ok(())
    } else {
        Err(ApiError::Invalid(errors))
    }
}

/// Refuses a worker whose build may not work for this server, before it
/// leases anything or has anything recorded (it is not even counted as
/// connected).
fn check_build(ctx: &ApiContext, worker: Option<&BuildInfo>) -> ApiResult<()> {
    match ctx.config.build.refuses(worker) {
        None => Ok(()),
        Some(why) => {
            tracing::warn!(reason = %why, "incompatible worker refused");
            Err(ApiError::conflict(ConflictReason::IncompatibleWorker, why))
        }
    }
}

pub async fn claim(
    State(ctx): State<ApiContext>,
    ApiJson(req): ApiJson<ClaimRequest>,
) -> ApiResult<Json<ClaimResponse>> {
    check_claim(&req)?;
    check_build(&ctx, req.build.as_ref())?;
    let wait = Duration::from_millis(req.wait_ms.min(ctx.config.max_claim_wait_ms));
    let tasks = queue::claim(&ctx, &req.worker_id, req.capacity, req.threads, wait).await?;
    Ok(Json(ClaimResponse {
        tasks,
        lease_seconds: ctx.config.lease_seconds,
    }))
}

pub async fn heartbeat(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<AttemptRequest>,
) -> ApiResult<Json<HeartbeatResponse>> {
    Ok(Json(
        queue::heartbeat(&ctx, task_id(&id)?, &req.attempt_token).await?,
    ))
}

pub async fn result(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<ResultRequest>,
) -> ApiResult<Json<ResultResponse>> {
    check_build(&ctx, req.build.as_ref())?;
    // check_build refuses a result without a build.
    let build = req.build.as_ref().map(build_label).unwrap_or_default();
    Ok(Json(
        queue::submit_result(&ctx, task_id(&id)?, &req.attempt_token, req.result, &build).await?,
    ))
}

pub async fn release(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<AttemptRequest>,
) -> ApiResult<Json<ReleaseResponse>> {
    queue::release(&ctx, task_id(&id)?, &req.attempt_token).await?;
    Ok(Json(ReleaseResponse { released: true }))
}
