//! Job routes: submission, listing, status, cancellation, deletion and the
//! result views.

use super::error::{ApiError, ApiResult};
use super::{accepts, page_limit, ApiBody, ApiContext, ApiQuery};
use crate::auth::Caller;
use crate::jobs;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Extension;
use axum::Json;
use ignition_shared::bundle;
use ignition_shared::protocol::FlightProfile;
use ignition_shared::protocol::{
    HullFormat, HullQuery, Job, JobCancelled, JobCreated, JobListQuery, JobPage, PointPage,
    PointsFormat, PointsQuery, SelfLink, VolumeHistory,
};

/// Takes the raw body: the submission check reports every bad field, not
/// only the first one serde meets.
pub async fn create(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    ApiBody(body): ApiBody,
) -> ApiResult<Response> {
    let id = jobs::create(&ctx, &body, &caller).await?;
    let location = format!("/v1/jobs/{id}");
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location.clone())],
        Json(JobCreated {
            id,
            links: SelfLink { self_: location },
        }),
    )
        .into_response())
}

pub async fn list(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    ApiQuery(q): ApiQuery<JobListQuery>,
) -> ApiResult<Json<JobPage>> {
    let limit = page_limit(&ctx, q.limit)?;
    // A non-admin key lists its own jobs only.
    let owner = (!caller.sees_all()).then(|| caller.owner().unwrap_or_default());
    Ok(Json(
        jobs::list(
            &ctx.store.reader,
            q.offset.unwrap_or(0),
            limit,
            q.status,
            owner,
        )
        .await?,
    ))
}

pub async fn show(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Json<Job>> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    Ok(Json(jobs::view(&ctx.store.reader, &id).await?))
}

pub async fn cancel(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Json<JobCancelled>> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let status = jobs::cancel(&ctx, &id).await?;
    Ok(Json(JobCancelled { id, status }))
}

pub async fn remove(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<StatusCode> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    jobs::delete(&ctx, &id).await?;
    Ok(StatusCode::NO_CONTENT)
}

pub async fn hull(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<HullQuery>,
) -> ApiResult<Response> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let format = q.format.unwrap_or(
        if accepts(&headers, "text/plain") || accepts(&headers, "model/obj") {
            HullFormat::Obj
        } else {
            HullFormat::Json
        },
    );
    match format {
        HullFormat::Obj => {
            let text = jobs::hull_obj(&ctx, &id).await?;
            Ok(([(header::CONTENT_TYPE, "text/plain; charset=utf-8")], text).into_response())
        }
        HullFormat::Json => {
            let body = jobs::hull_json(&ctx, &id).await?;
            Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
        }
    }
}

pub async fn points(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ApiQuery(q): ApiQuery<PointsQuery>,
) -> ApiResult<Response> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let limit = page_limit(&ctx, q.limit)?;
    let offset = q.offset.unwrap_or(0);
    let format = q.format.unwrap_or(if accepts(&headers, "text/csv") {
        PointsFormat::Csv
    } else {
        PointsFormat::Json
    });
    let (items, total) = jobs::points(&ctx, &id, offset, limit).await?;
    match format {
        PointsFormat::Csv => Ok((
            [
                (header::CONTENT_TYPE, "text/csv; charset=utf-8".to_string()),
                (
                    header::HeaderName::from_static("x-total-count"),
                    total.to_string(),
                ),
            ],
            jobs::points_csv(&items),
        )
            .into_response()),
        PointsFormat::Json => Ok(Json(PointPage {
            items,
            total,
            offset,
            limit,
        })
        .into_response()),
    }
}

pub async fn volume_history(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Json<VolumeHistory>> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    Ok(Json(jobs::volume_history(&ctx.store.reader, &id).await?))
}

pub async fn trajectory(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path((id, pid)): Path<(String, String)>,
) -> ApiResult<Response> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let pid: i64 = pid
        .parse()
        .map_err(|_| ApiError::NotFound(format!("point {pid} of job {id}")))?;
    let text = jobs::trajectory(&ctx.store.reader, &id, pid).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], text).into_response())
}

/// The flight profile of one point's certificate.
pub async fn profile(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path((id, pid)): Path<(String, String)>,
) -> ApiResult<Json<FlightProfile>> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let pid: i64 = pid
        .parse()
        .map_err(|_| ApiError::NotFound(format!("point {pid} of job {id}")))?;
    Ok(Json(jobs::profile(&ctx, &id, pid).await?))
}

/// The job's live updates, as server-sent events.
pub async fn events(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    Ok(crate::events::stream(&ctx, &id).await?.into_response())
}

/// The result bundle, a gzipped tar named for the job.
pub async fn bundle(
    State(ctx): State<ApiContext>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    jobs::ensure_reachable(&ctx, &caller, &id).await?;
    let body = jobs::bundle(&ctx, &id).await?;
    Ok((
        [
            (header::CONTENT_TYPE, bundle::ARCHIVE_MEDIA_TYPE.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"ignition-job-{id}.tar.gz\""),
            ),
        ],
        body,
    )
        .into_response())
}
