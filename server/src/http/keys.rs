//! Key routes (admin keys only): create, list, revoke. The same operations
//! are `ignition keys create|list|revoke` against the database.

use super::error::ApiResult;
use super::{ApiContext, ApiJson};
use crate::auth;
use crate::queue::write_tx;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use ignition_shared::protocol::{ApiKey, CreateKey, KeyList};

pub async fn create(
    State(ctx): State<ApiContext>,
    ApiJson(req): ApiJson<CreateKey>,
) -> ApiResult<Response> {
    auth::check_name(&req.name)?;
    let created = write_tx!(ctx, |tx, _runtimes| {
        auth::create_key(tx, &req.name, req.role).await?
    })?;
    tracing::info!(key = %created.info.id, role = %created.info.role, "key created");
    let location = format!("/v1/keys/{}", created.info.id);
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        Json(created),
    )
        .into_response())
}

pub async fn list(State(ctx): State<ApiContext>) -> ApiResult<Json<KeyList>> {
    let mut conn = ctx.store.reader.acquire().await?;
    Ok(Json(KeyList {
        items: auth::list_keys(&mut conn).await?,
    }))
}

pub async fn revoke(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
) -> ApiResult<Json<ApiKey>> {
    let key = write_tx!(ctx, |tx, _runtimes| { auth::revoke_key(tx, &id).await? })?;
    ctx.key_cache.forget(&key.id);
    tracing::info!(key = %key.id, "key revoked");
    Ok(Json(key))
}
