//! Operations routes: liveness, readiness, metrics, the OpenAPI document.

use super::error::{ApiError, ApiResult};
use super::ApiContext;
use crate::metrics::Gauges;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::Json;
use const_format::concatcp;
use ignition_shared::protocol::{BuildInfo, Health, HealthStatus, JobStatus, TaskState};
use ignition_shared::wire::Outcome;
use std::collections::BTreeMap;

pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: HealthStatus::Ok,
    })
}

pub async fn version(State(ctx): State<ApiContext>) -> Json<BuildInfo> {
    Json(ctx.config.build.clone())
}

pub async fn readyz(State(ctx): State<ApiContext>) -> ApiResult<Json<Health>> {
    ctx.store.ping().await.map_err(|e| {
        tracing::warn!(error = %e, "readiness check failed");
        ApiError::Unavailable
    })?;
    Ok(Json(Health {
        status: HealthStatus::Ready,
    }))
}

#[derive(sqlx::FromRow)]
struct StateCount {
    state: TaskState,
    n: i64,
}

#[derive(sqlx::FromRow)]
struct StatusCount {
    status: JobStatus,
    n: i64,
}

#[derive(sqlx::FromRow)]
struct FinishedCount {
    state: TaskState,
    outcome: Option<Outcome>,
    n: i64,
}

const OUTSTANDING_SQL: &str = concatcp!(
    "SELECT state, COUNT(*) AS n FROM tasks WHERE state IN (",
    TaskState::Queued.sql(),
    ", ",
    TaskState::Leased.sql(),
    ") GROUP BY state"
);
const FINISHED_SQL: &str = concatcp!(
    "SELECT state, outcome, COUNT(*) AS n FROM tasks WHERE state IN (",
    TaskState::Done.sql(),
    ", ",
    TaskState::Dead.sql(),
    ") GROUP BY state, outcome"
);

pub async fn metrics(State(ctx): State<ApiContext>) -> ApiResult<Response> {
    let pool = &ctx.store.reader;
    let (mut queued, mut leased) = (0, 0);
    for StateCount { state, n } in sqlx::query_as(OUTSTANDING_SQL).fetch_all(pool).await? {
        match state {
            TaskState::Queued => queued = n,
            TaskState::Leased => leased = n,
            _ => {}
        }
    }
    let jobs_by_status = sqlx::query_as::<_, StatusCount>(
        "SELECT status, COUNT(*) AS n FROM jobs GROUP BY status ORDER BY status",
    )
    .fetch_all(pool)
    .await?
    .into_iter()
    .map(|c| (c.status.as_str().to_string(), c.n))
    .collect();
    // Finished tasks by outcome, dead ones (which have none) as `dead`.
    let mut outcomes: BTreeMap<&str, i64> = BTreeMap::new();
    for FinishedCount { state, outcome, n } in sqlx::query_as(FINISHED_SQL).fetch_all(pool).await? {
        let label = match (state, outcome) {
            (TaskState::Dead, _) => TaskState::Dead.as_str(),
            (_, Some(outcome)) => outcome.as_str(),
            (_, None) => "",
        };
        *outcomes.entry(label).or_default() += n;
    }
    let outcomes = outcomes
        .into_iter()
        .map(|(label, n)| (label.to_string(), n))
        .collect();
    let (connected_workers, connected_threads) = ctx.store.connected();
    let gauges = Gauges {
        queued,
        leased,
        jobs_by_status,
        outcomes,
        connected_workers,
        connected_threads,
    };
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        ctx.metrics.render(&gauges),
    )
        .into_response())
}

pub async fn openapi() -> Json<&'static utoipa::openapi::OpenApi> {
    Json(crate::openapi::document())
}
