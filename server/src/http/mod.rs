//! The HTTP API. Every route is declared once in [`ROUTES`], which both
//! builds the router and generates the OpenAPI document, so the two cannot
//! drift apart.

pub mod error;
pub mod jobs;
pub mod ops;
pub mod scenarios;
pub mod tasks;

use crate::config::ServerConfig;
use crate::metrics::Metrics;
use crate::store::Store;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{header, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use error::{ApiError, FieldError};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::sync::Arc;

/// What every handler sees: the store, the settings and the metrics.
#[derive(Clone)]
pub struct ApiContext(Arc<ContextInner>);

pub struct ContextInner {
    pub store: Store,
    pub config: ServerConfig,
    pub metrics: Metrics,
}

impl std::ops::Deref for ApiContext {
    type Target = ContextInner;
    fn deref(&self) -> &ContextInner {
        &self.0
    }
}

impl ApiContext {
    pub fn new(store: Store, config: ServerConfig) -> Self {
        ApiContext(Arc::new(ContextInner {
            store,
            config,
            metrics: Metrics::default(),
        }))
    }
}

/// One route of the API, as the router and the OpenAPI document see it.
pub struct Route {
    pub method: &'static str,
    /// axum path syntax, which is also OpenAPI's: `/v1/jobs/{id}`.
    pub path: &'static str,
    pub summary: &'static str,
    /// Needs the worker bearer token.
    pub auth: bool,
    /// Query parameters: (name, description).
    pub query: &'static [(&'static str, &'static str)],
    /// Component schema of the JSON body, if it takes one.
    pub request: Option<&'static str>,
    /// (status, description, schema or content type).
    pub responses: &'static [(u16, &'static str, &'static str)],
    pub handler: fn() -> MethodRouter<ApiContext>,
}

pub const ROUTES: &[Route] = &[
    Route {
        method: "post",
        path: "/v1/jobs",
        summary: "Submit a reachability job: a scenario (inline or bundled) and settings",
        auth: false,
        query: &[],
        request: Some("CreateJob"),
        responses: &[
            (201, "job created", "Created"),
            (400, "malformed JSON", "Error"),
            (413, "body over the size limit", "Error"),
            (422, "invalid scenario or settings, every bad field listed", "Error"),
        ],
        handler: || post(jobs::create),
    },
    Route {
        method: "get",
        path: "/v1/jobs",
        summary: "List jobs, newest first",
        auth: false,
        query: &[
            ("offset", "rows to skip (default 0)"),
            ("limit", "rows to return (default 100, at most max_page_size)"),
            ("status", "only jobs with this status"),
        ],
        request: None,
        responses: &[(200, "a page of jobs", "JobPage"), (422, "bad query", "Error")],
        handler: || get(jobs::list),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}",
        summary: "Status and progress of a job",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "the job", "Job"), (404, "unknown job", "Error")],
        handler: || get(jobs::show),
    },
    Route {
        method: "delete",
        path: "/v1/jobs/{id}",
        summary: "Delete a job and everything it produced",
        auth: false,
        query: &[],
        request: None,
        responses: &[(204, "deleted", ""), (404, "unknown job", "Error")],
        handler: || delete(jobs::remove),
    },
    Route {
        method: "post",
        path: "/v1/jobs/{id}/cancel",
        summary: "Cancel a queued or running job (its points stay)",
        auth: false,
        query: &[],
        request: None,
        responses: &[
            (200, "cancelled", "Status"),
            (404, "unknown job", "Error"),
            (409, "the job already finished", "Error"),
        ],
        handler: || post(jobs::cancel),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/hull",
        summary: "Current hull: JSON (default) or Wavefront OBJ (?format=obj or Accept: text/plain)",
        auth: false,
        query: &[("format", "json (default) or obj")],
        request: None,
        responses: &[
            (200, "the hull", "Hull"),
            (404, "unknown job", "Error"),
            (422, "bad query", "Error"),
        ],
        handler: || get(jobs::hull),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/points",
        summary: "Accepted ignition points: JSON (default) or CSV (?format=csv or Accept: text/csv)",
        auth: false,
        query: &[
            ("offset", "rows to skip (default 0)"),
            ("limit", "rows to return (default 100, at most max_page_size)"),
            ("format", "json (default) or csv"),
        ],
        request: None,
        responses: &[
            (200, "a page of points", "PointPage"),
            (404, "unknown job", "Error"),
            (422, "bad query", "Error"),
        ],
        handler: || get(jobs::points),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/points/{pid}/trajectory",
        summary: "Certificate of one point (ignition-trajectory/1)",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "the trajectory", "Trajectory"), (404, "unknown job or point", "Error")],
        handler: || get(jobs::trajectory),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/volume-history",
        summary: "Hull volume after each accepted point",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "the history", "VolumeHistory"), (404, "unknown job", "Error")],
        handler: || get(jobs::volume_history),
    },
    Route {
        method: "get",
        path: "/v1/scenarios/{hash}",
        summary: "A stored scenario by content hash (workers fetch and cache it)",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "the scenario document", "Scenario"), (404, "unknown hash", "Error")],
        handler: || get(scenarios::show),
    },
    Route {
        method: "post",
        path: "/v1/tasks/claim",
        summary: "Lease up to `capacity` tasks (long-polls up to `wait_ms` when none is queued)",
        auth: true,
        query: &[],
        request: Some("ClaimRequest"),
        responses: &[
            (200, "the leased tasks (possibly none)", "ClaimResponse"),
            (401, "missing or wrong token", "Error"),
            (422, "invalid request", "Error"),
        ],
        handler: || post(tasks::claim),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/heartbeat",
        summary: "Extend a lease; answers cancelled = true when the job was cancelled",
        auth: true,
        query: &[],
        request: Some("AttemptRequest"),
        responses: &[
            (200, "lease extended, or cancelled", "HeartbeatResponse"),
            (401, "missing or wrong token", "Error"),
            (404, "unknown task", "Error"),
            (409, "stale attempt token or expired lease", "Error"),
        ],
        handler: || post(tasks::heartbeat),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/result",
        summary: "Post a result once; a repeat or a stale attempt changes nothing and says so",
        auth: true,
        query: &[],
        request: Some("ResultRequest"),
        responses: &[
            (200, "applied, or already recorded (applied = false)", "ResultResponse"),
            (401, "missing or wrong token", "Error"),
            (404, "unknown task", "Error"),
            (409, "stale attempt token, expired lease or finished job (applied = false)", "Error"),
            (422, "result fails validation", "Error"),
        ],
        handler: || post(tasks::result),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/release",
        summary: "Give a lease back without using up an attempt",
        auth: true,
        query: &[],
        request: Some("AttemptRequest"),
        responses: &[
            (200, "released", "Status"),
            (401, "missing or wrong token", "Error"),
            (404, "unknown task", "Error"),
            (409, "stale attempt token or expired lease", "Error"),
        ],
        handler: || post(tasks::release),
    },
    Route {
        method: "get",
        path: "/healthz",
        summary: "Liveness: the process answers",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "alive", "Status")],
        handler: || get(ops::healthz),
    },
    Route {
        method: "get",
        path: "/readyz",
        summary: "Readiness: the database answers",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "ready", "Status"), (503, "database unreachable", "Error")],
        handler: || get(ops::readyz),
    },
    Route {
        method: "get",
        path: "/metrics",
        summary: "Prometheus metrics: queue depth, leases out, rescued leases, task latency, results by outcome",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "Prometheus text exposition", "text/plain")],
        handler: || get(ops::metrics),
    },
    Route {
        method: "get",
        path: "/v1/openapi.json",
        summary: "This API's OpenAPI 3.1 document",
        auth: false,
        query: &[],
        request: None,
        responses: &[(200, "the document", "application/json")],
        handler: || get(ops::openapi),
    },
];

/// The whole API with its body limit, token check, panic guard and fallback.
pub fn router(ctx: ApiContext) -> Router {
    let mut public: BTreeMap<&str, MethodRouter<ApiContext>> = BTreeMap::new();
    let mut worker: BTreeMap<&str, MethodRouter<ApiContext>> = BTreeMap::new();
    for route in ROUTES {
        let map = if route.auth { &mut worker } else { &mut public };
        let handler = (route.handler)();
        let merged = match map.remove(route.path) {
            Some(existing) => existing.merge(handler),
            None => handler,
        };
        map.insert(route.path, merged);
    }
    let mut public_router = Router::new();
    for (path, handler) in public {
        public_router = public_router.route(path, handler);
    }
    let mut worker_router = Router::new();
    for (path, handler) in worker {
        worker_router = worker_router.route(path, handler);
    }
    let worker_router =
        worker_router.route_layer(middleware::from_fn_with_state(ctx.clone(), require_token));
    let limit = usize::try_from(ctx.config.body_limit_bytes).unwrap_or(usize::MAX);
    public_router
        .merge(worker_router)
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            panic_response,
        ))
        .with_state(ctx)
}

async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("route {}", uri.path()))
}

fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    tracing::error!("a request handler panicked");
    ApiError::Internal(anyhow::anyhow!("handler panicked")).into_response()
}

/// Compares in time independent of where the strings differ.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

async fn require_token(State(ctx): State<ApiContext>, request: Request, next: Next) -> Response {
    let presented = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::trim);
    match presented {
        Some(token) if same_secret(token.as_bytes(), ctx.config.worker_token.as_bytes()) => {
            next.run(request).await
        }
        _ => ApiError::Unauthorized.into_response(),
    }
}

/// A JSON body: malformed JSON is 400, JSON of the wrong shape (unknown
/// fields included) 422, a body over the limit 413.
pub struct ApiJson<T>(pub T);

impl<T: DeserializeOwned> FromRequest<ApiContext> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, ctx: &ApiContext) -> Result<Self, ApiError> {
        let bytes = Bytes::from_request(req, ctx).await.map_err(|e| {
            if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::TooLarge {
                    limit: ctx.config.body_limit_bytes,
                }
            } else {
                ApiError::Malformed(e.body_text())
            }
        })?;
        parse_json(&bytes).map(ApiJson)
    }
}

pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    serde_json::from_slice(bytes).map_err(|e| match e.classify() {
        serde_json::error::Category::Data => {
            let text = e.to_string();
            let field = text
                .strip_prefix("unknown field `")
                .and_then(|rest| rest.split('`').next())
                .map_or_else(|| "body".to_string(), str::to_string);
            ApiError::Invalid(vec![FieldError::new(field, "", text)])
        }
        _ => ApiError::Malformed(format!("body is not valid JSON: {e}")),
    })
}

/// Query parameters: a bad value or an unknown parameter is 422.
pub struct ApiQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        axum::extract::Query::<T>::try_from_uri(&parts.uri)
            .map(|q| ApiQuery(q.0))
            .map_err(|e| {
                ApiError::Invalid(vec![FieldError::new(
                    "query",
                    parts.uri.query().unwrap_or(""),
                    e.body_text(),
                )])
            })
    }
}

pub const DEFAULT_PAGE: u64 = 100;

/// The page size a request asked for, checked against the configured maximum.
pub fn page_limit(ctx: &ApiContext, limit: Option<u64>) -> Result<u64, ApiError> {
    let limit = limit.unwrap_or(DEFAULT_PAGE.min(ctx.config.max_page_size));
    if limit == 0 || limit > ctx.config.max_page_size {
        return Err(ApiError::invalid(
            "limit",
            limit,
            format!("must be from 1 to {}", ctx.config.max_page_size),
        ));
    }
    Ok(limit)
}

/// Whether the client asked for `mime` over JSON in its Accept header.
pub fn accepts(headers: &axum::http::HeaderMap, mime: &str) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|m| m.trim().starts_with(mime)))
}
