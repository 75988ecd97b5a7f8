//! The work protocol: claim, heartbeat, result, release (bearer token).

use super::error::{ApiError, ApiResult};
use super::{ApiContext, ApiJson};
use crate::queue;
use axum::extract::{Path, State};
use axum::Json;
use ignition_shared::wire::TaskResult;
use serde::Deserialize;
use serde_json::{json, Value};
use std::time::Duration;

/// Body of `POST /v1/tasks/claim`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimRequest {
    pub worker_id: String,
    /// Tasks the worker can start now.
    pub capacity: u32,
    /// All threads of the worker (default: capacity); sizes the queue.
    pub threads: Option<u32>,
    /// Longest wait for work when none is queued, ms (default 0).
    #[serde(default)]
    pub wait_ms: u64,
}

/// Body of heartbeat and release.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttemptRequest {
    pub attempt_token: String,
}

/// Body of `POST /v1/tasks/{id}/result`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultRequest {
    pub attempt_token: String,
    pub result: TaskResult,
}

const MAX_CAPACITY: u32 = 1024;

fn task_id(id: &str) -> ApiResult<i64> {
    id.parse()
        .map_err(|_| ApiError::NotFound(format!("task {id}")))
}

pub async fn claim(
    State(ctx): State<ApiContext>,
    ApiJson(req): ApiJson<ClaimRequest>,
) -> ApiResult<Json<Value>> {
    let mut errors = Vec::new();
    if req.worker_id.is_empty() || req.worker_id.len() > 200 {
        errors.push(super::error::FieldError::new(
            "worker_id",
            &req.worker_id,
            "must be 1 to 200 characters",
        ));
    }
    if req.capacity == 0 || req.capacity > MAX_CAPACITY {
        errors.push(super::error::FieldError::new(
            "capacity",
            req.capacity,
            format!("must be from 1 to {MAX_CAPACITY}"),
        ));
    }
    if let Some(t) = req.threads.filter(|t| *t == 0 || *t > MAX_CAPACITY) {
        errors.push(super::error::FieldError::new(
            "threads",
            t,
            format!("must be from 1 to {MAX_CAPACITY}"),
        ));
    }
    if !errors.is_empty() {
        return Err(ApiError::Invalid(errors));
    }
    let wait = Duration::from_millis(req.wait_ms.min(ctx.config.max_claim_wait_ms));
    let tasks = queue::claim(&ctx, &req.worker_id, req.capacity, req.threads, wait).await?;
    Ok(Json(
        json!({ "tasks": tasks, "lease_seconds": ctx.config.lease_seconds }),
    ))
}

pub async fn heartbeat(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<AttemptRequest>,
) -> ApiResult<Json<queue::HeartbeatAck>> {
    Ok(Json(
        queue::heartbeat(&ctx, task_id(&id)?, &req.attempt_token).await?,
    ))
}

pub async fn result(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<ResultRequest>,
) -> ApiResult<Json<queue::ResultAck>> {
    Ok(Json(
        queue::submit_result(&ctx, task_id(&id)?, &req.attempt_token, req.result).await?,
    ))
}

pub async fn release(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    ApiJson(req): ApiJson<AttemptRequest>,
) -> ApiResult<Json<Value>> {
    queue::release(&ctx, task_id(&id)?, &req.attempt_token).await?;
    Ok(Json(json!({ "released": true })))
}
