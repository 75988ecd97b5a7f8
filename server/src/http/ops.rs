//! Operations routes: liveness, readiness, metrics, the OpenAPI document.

use super::error::{ApiError, ApiResult};
use super::ApiContext;
use crate::metrics::Gauges;
use axum::extract::State;
use axum::http::header;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde_json::{json, Value};
use sqlx::Row;

pub async fn healthz() -> Json<Value> {
    Json(json!({ "status": "ok" }))
}

pub async fn readyz(State(ctx): State<ApiContext>) -> ApiResult<Json<Value>> {
    ctx.store.ping().await.map_err(|e| {
        tracing::warn!(error = %e, "readiness check failed");
        ApiError::Unavailable
    })?;
    Ok(Json(json!({ "status": "ready" })))
}

pub async fn metrics(State(ctx): State<ApiContext>) -> ApiResult<Response> {
    let pool = &ctx.store.reader;
    let states = sqlx::query(
        "SELECT state, COUNT(*) FROM tasks WHERE state IN ('queued', 'leased') GROUP BY state",
    )
    .fetch_all(pool)
    .await?;
    let (mut queued, mut leased) = (0, 0);
    for row in states {
        let state: String = row.get(0);
        if state == "queued" {
            queued = row.get(1);
        } else {
            leased = row.get(1);
        }
    }
    let jobs_by_status =
        sqlx::query("SELECT status, COUNT(*) FROM jobs GROUP BY status ORDER BY status")
            .fetch_all(pool)
            .await?
            .into_iter()
            .map(|r| (r.get(0), r.get(1)))
            .collect();
    let outcomes = sqlx::query(
        "SELECT CASE WHEN state = 'dead' THEN 'dead' ELSE outcome END AS o, COUNT(*) FROM tasks
         WHERE state IN ('done', 'dead') GROUP BY o ORDER BY o",
    )
    .fetch_all(pool)
    .await?
    .into_iter()
    .map(|r| (r.get::<Option<String>, _>(0).unwrap_or_default(), r.get(1)))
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

pub async fn openapi() -> Json<Value> {
    Json(crate::openapi::document())
}
