//! Job routes: submission, listing, status, cancellation, deletion and the
//! result views.

use super::error::{ApiError, ApiResult};
use super::{accepts, page_limit, ApiContext, ApiJson, ApiQuery};
use crate::jobs::{self, CreateJob};
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Deserialize;
use serde_json::{json, Value};

pub async fn create(
    State(ctx): State<ApiContext>,
    ApiJson(body): ApiJson<CreateJob>,
) -> ApiResult<Response> {
    let id = jobs::create(&ctx, body).await?;
    let location = format!("/v1/jobs/{id}");
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location.clone())],
        Json(json!({ "id": id, "links": { "self": location } })),
    )
        .into_response())
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ListQuery {
    #[serde(default)]
    offset: u64,
    limit: Option<u64>,
    status: Option<String>,
}

const STATUSES: [&str; 5] = ["queued", "running", "done", "failed", "cancelled"];

pub async fn list(
    State(ctx): State<ApiContext>,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> ApiResult<Json<Value>> {
    let limit = page_limit(&ctx, q.limit)?;
    if let Some(s) = q.status.as_deref().filter(|s| !STATUSES.contains(s)) {
        return Err(ApiError::invalid(
            "status",
            s,
            format!("must be one of {}", STATUSES.join(", ")),
        ));
    }
    Ok(Json(
        jobs::list(&ctx.store.reader, q.offset, limit, q.status.as_deref()).await?,
    ))
}

pub async fn show(State(ctx): State<ApiContext>, Path(id): Path<String>) -> ApiResult<Json<Value>> {
    Ok(Json(jobs::view(&ctx.store.reader, &id).await?))
}

pub async fn cancel(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
) -> ApiResult<Json<Value>> {
    let status = jobs::cancel(&ctx, &id).await?;
    Ok(Json(json!({ "id": id, "status": status })))
}

pub async fn remove(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    jobs::delete(&ctx, &id).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormatQuery {
    format: Option<String>,
}

pub async fn hull(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<FormatQuery>,
) -> ApiResult<Response> {
    let obj = match q.format.as_deref() {
        Some("obj") => true,
        Some("json") => false,
        Some(other) => return Err(ApiError::invalid("format", other, "must be json or obj")),
        None => accepts(&headers, "text/plain") || accepts(&headers, "model/obj"),
    };
    if obj {
        let text = jobs::hull_obj(&ctx, &id).await?;
        Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], text).into_response())
    } else {
        Ok(Json(jobs::hull_json(&ctx, &id).await?).into_response())
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsQuery {
    #[serde(default)]
    offset: u64,
    limit: Option<u64>,
    format: Option<String>,
}

pub async fn points(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<PointsQuery>,
) -> ApiResult<Response> {
    let limit = page_limit(&ctx, q.limit)?;
    let csv = match q.format.as_deref() {
        Some("csv") => true,
        Some("json") => false,
        Some(other) => return Err(ApiError::invalid("format", other, "must be json or csv")),
        None => accepts(&headers, "text/csv"),
    };
    let (rows, total) = jobs::points(&ctx, &id, q.offset, limit).await?;
    if csv {
        Ok((
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                (
                    header::HeaderName::from_static("x-total-count"),
                    total.to_string(),
                ),
            ],
            jobs::points_csv(&rows),
        )
            .into_response())
    } else {
        Ok(
            Json(json!({ "items": rows, "total": total, "offset": q.offset, "limit": limit }))
                .into_response(),
        )
    }
}

pub async fn volume_history(
    State(ctx): State<ApiContext>,
    Path(id): Path<String>,
) -> ApiResult<Json<Value>> {
    Ok(Json(jobs::volume_history(&ctx.store.reader, &id).await?))
}

pub async fn trajectory(
    State(ctx): State<ApiContext>,
    Path((id, pid)): Path<(String, String)>,
) -> ApiResult<Response> {
    let pid: i64 = pid
        .parse()
        .map_err(|_| ApiError::NotFound(format!("point {pid} of job {id}")))?;
    let text = jobs::trajectory(&ctx.store.reader, &id, pid).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], text).into_response())
}
