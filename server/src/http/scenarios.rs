//! Scenario documents by content hash: clients store their own vehicle's
//! (its tables inline) and name it in jobs; workers fetch each once and
//! cache it.

use super::error::{ApiError, ApiResult};
use super::{ApiBody, ApiContext};
use crate::jobs;
use axum::extract::{Path, State};
use axum::http::header;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;

pub async fn show(State(ctx): State<ApiContext>, Path(hash): Path<String>) -> ApiResult<Response> {
    let document: String = sqlx::query_scalar("SELECT document FROM scenarios WHERE hash = ?")
        .bind(&hash)
        .fetch_optional(&ctx.store.reader)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("scenario {hash}")))?;
    Ok((
        [
            (header::CONTENT_TYPE, "application/json"),
            // The hash names the content: it never changes.
            (header::CACHE_CONTROL, "public, max-age=31536000, immutable"),
        ],
        document,
    )
        .into_response())
}

/// Stores a scenario document (validated as a file is: every bad field,
/// and table, row and column of a broken table); 201 when new, 200 when the
/// same scenario was stored already.
pub async fn create(State(ctx): State<ApiContext>, ApiBody(body): ApiBody) -> ApiResult<Response> {
    let stored = jobs::store_scenario(&ctx, &body).await?;
    let status = if stored.created {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    };
    let location = format!("/v1/scenarios/{}", stored.hash);
    Ok((status, [(header::LOCATION, location)], Json(stored)).into_response())
}
