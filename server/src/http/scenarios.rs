//! Scenario documents by content hash: workers fetch each once and cache it.

use super::error::{ApiError, ApiResult};
use super::ApiContext;
use axum::extract::{Path, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};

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
