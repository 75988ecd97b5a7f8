//! The HTTP API. Every route is declared once in [`ROUTES`], with the
//! protocol types of its bodies; the table builds both the router and the
//! OpenAPI document (whose schemas the types derive), so the two cannot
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
use ignition_shared::bundle;
use ignition_shared::config_layer::ExposeSecret;
use ignition_shared::protocol::{
    AttemptRequest, BuildInfo, ClaimRequest, ClaimResponse, CreateJob, ErrorBody, Health,
    HeartbeatResponse, Hull, HullQuery, Job, JobCancelled, JobCreated, JobListQuery, JobPage,
    PointPage, PointsQuery, ReleaseResponse, ResultRequest, ResultResponse, ScenarioDocument,
    ScenarioStored, Trajectory, VolumeHistory,
};
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::sync::Arc;
use utoipa::openapi::path::{Parameter, ParameterIn};
use utoipa::openapi::schema::Schema;
use utoipa::openapi::{Ref, RefOr};
use utoipa::{IntoParams, ToSchema};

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

/// Adds the schema of a body type, and every schema it refers to, to the
/// document's components; returns the reference to it.
pub type SchemaOf = fn(&mut Vec<(String, RefOr<Schema>)>) -> RefOr<Schema>;

/// [`SchemaOf`] of the protocol type `T`.
pub fn schema_of<T: ToSchema>(components: &mut Vec<(String, RefOr<Schema>)>) -> RefOr<Schema> {
    components.push((T::name().into_owned(), T::schema()));
    T::schemas(components);
    RefOr::Ref(Ref::from_schema_name(T::name()))
}

/// Query parameters of a protocol query type.
pub type ParamsOf = fn() -> Vec<Parameter>;

fn params_of<T: IntoParams>() -> Vec<Parameter> {
    T::into_params(|| Some(ParameterIn::Query))
}

/// What a reply carries.
pub enum Body {
    /// Nothing (204).
    Empty,
    Json(SchemaOf),
    /// Text of a media type.
    Text(&'static str),
    /// JSON by default, text of the media type when the client asks for it.
    JsonOrText(SchemaOf, &'static str),
    /// A JSON object of no fixed shape (the OpenAPI document itself).
    AnyJson,
    /// Bytes of a media type (an archive).
    Binary(&'static str),
}

/// One documented answer of a route.
pub struct Reply {
    pub status: u16,
    pub description: &'static str,
    pub body: Body,
}

const fn reply(status: u16, description: &'static str, body: Body) -> Reply {
    Reply {
        status,
        description,
        body,
    }
}

const fn error(status: u16, description: &'static str) -> Reply {
    reply(status, description, Body::Json(schema_of::<ErrorBody>))
}

const MALFORMED: Reply = error(400, "malformed JSON");
const TOO_LARGE: Reply = error(413, "body over the size limit");
const BAD_QUERY: Reply = error(422, "bad query parameter");
const UNAUTHORIZED: Reply = error(401, "missing or wrong token");
const UNKNOWN_TASK: Reply = error(404, "unknown task");
const UNKNOWN_JOB: Reply = error(404, "unknown job");

/// One route of the API, as the router and the OpenAPI document see it.
pub struct Route {
    pub method: &'static str,
    /// axum path syntax, which is also OpenAPI's: `/v1/jobs/{id}`.
    pub path: &'static str,
    pub summary: &'static str,
    /// Needs the worker bearer token.
    pub auth: bool,
    pub query: Option<ParamsOf>,
    /// Schema of the JSON body, if it takes one.
    pub request: Option<SchemaOf>,
    pub replies: &'static [Reply],
    pub handler: fn() -> MethodRouter<ApiContext>,
}

pub const ROUTES: &[Route] = &[
    Route {
        method: "post",
        path: "/v1/jobs",
        summary: "Submit a reachability job: a scenario (inline or bundled) and settings",
        auth: false,
        query: None,
        request: Some(schema_of::<CreateJob>),
        replies: &[
            reply(201, "job created", Body::Json(schema_of::<JobCreated>)),
            MALFORMED,
            TOO_LARGE,
            error(422, "invalid scenario or settings, every bad field listed"),
        ],
        handler: || post(jobs::create),
    },
    Route {
        method: "get",
        path: "/v1/jobs",
        summary: "List jobs, newest first",
        auth: false,
        query: Some(params_of::<JobListQuery>),
        request: None,
        replies: &[
            reply(200, "a page of jobs", Body::Json(schema_of::<JobPage>)),
            BAD_QUERY,
        ],
        handler: || get(jobs::list),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}",
        summary: "Status and progress of a job",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "the job", Body::Json(schema_of::<Job>)),
            UNKNOWN_JOB,
        ],
        handler: || get(jobs::show),
    },
    Route {
        method: "delete",
        path: "/v1/jobs/{id}",
        summary: "Delete a job and everything it produced",
        auth: false,
        query: None,
        request: None,
        replies: &[reply(204, "deleted", Body::Empty), UNKNOWN_JOB],
        handler: || delete(jobs::remove),
    },
    Route {
        method: "post",
        path: "/v1/jobs/{id}/cancel",
        summary: "Cancel a queued or running job (its points stay)",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "cancelled", Body::Json(schema_of::<JobCancelled>)),
            UNKNOWN_JOB,
            error(409, "the job already finished (reason job_finished)"),
        ],
        handler: || post(jobs::cancel),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/hull",
        summary: "Current hull: JSON (default) or Wavefront OBJ (?format=obj or Accept: text/plain)",
        auth: false,
        query: Some(params_of::<HullQuery>),
        request: None,
        replies: &[
            reply(
                200,
                "the hull",
                Body::JsonOrText(schema_of::<Hull>, "text/plain"),
            ),
            UNKNOWN_JOB,
            BAD_QUERY,
        ],
        handler: || get(jobs::hull),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/points",
        summary: "Accepted ignition points: JSON (default) or CSV (?format=csv or Accept: text/csv)",
        auth: false,
        query: Some(params_of::<PointsQuery>),
        request: None,
        replies: &[
            reply(
                200,
                "a page of points",
                Body::JsonOrText(schema_of::<PointPage>, "text/csv"),
            ),
            UNKNOWN_JOB,
            BAD_QUERY,
        ],
        handler: || get(jobs::points),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/points/{pid}/trajectory",
        summary: "Certificate of one point (ignition-trajectory/1)",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "the trajectory", Body::Json(schema_of::<Trajectory>)),
            error(404, "unknown job or point"),
        ],
        handler: || get(jobs::trajectory),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/volume-history",
        summary: "Hull volume after each accepted point",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "the history", Body::Json(schema_of::<VolumeHistory>)),
            UNKNOWN_JOB,
        ],
        handler: || get(jobs::volume_history),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/bundle",
        summary: "Result bundle (gzipped tar): manifest with SHA-256 of every file, scenario and tables, hull, points with provenance, volume history, the certificate of every hull vertex; check it with `ignition verify`",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "the bundle", Body::Binary(bundle::ARCHIVE_MEDIA_TYPE)),
            UNKNOWN_JOB,
        ],
        handler: || get(jobs::bundle),
    },
    Route {
        method: "post",
        path: "/v1/scenarios",
        summary: "Store a scenario, its vehicle's four tables inline (`tables.inline`); a job names it by the returned hash",
        auth: false,
        query: None,
        request: Some(schema_of::<ScenarioDocument>),
        replies: &[
            reply(201, "stored", Body::Json(schema_of::<ScenarioStored>)),
            reply(200, "stored already (same content)", Body::Json(schema_of::<ScenarioStored>)),
            MALFORMED,
            TOO_LARGE,
            error(422, "invalid scenario: every bad field, or the table, row and column of a broken table"),
        ],
        handler: || post(scenarios::create),
    },
    Route {
        method: "get",
        path: "/v1/scenarios/{hash}",
        summary: "A stored scenario by content hash (workers fetch and cache it)",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(
                200,
                "the scenario document",
                Body::Json(schema_of::<ScenarioDocument>),
            ),
            error(404, "unknown hash"),
        ],
        handler: || get(scenarios::show),
    },
    Route {
        method: "post",
        path: "/v1/tasks/claim",
        summary: "Lease up to `capacity` tasks (long-polls up to `wait_ms` when none is queued)",
        auth: true,
        query: None,
        request: Some(schema_of::<ClaimRequest>),
        replies: &[
            reply(
                200,
                "the leased tasks (possibly none)",
                Body::Json(schema_of::<ClaimResponse>),
            ),
            MALFORMED,
            UNAUTHORIZED,
            error(
                409,
                "incompatible worker: its work protocol or results model differs (nothing leased)",
            ),
            TOO_LARGE,
            error(422, "invalid request"),
        ],
        handler: || post(tasks::claim),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/heartbeat",
        summary: "Extend a lease; answers cancelled = true when the job was cancelled",
        auth: true,
        query: None,
        request: Some(schema_of::<AttemptRequest>),
        replies: &[
            reply(
                200,
                "lease extended, or cancelled",
                Body::Json(schema_of::<HeartbeatResponse>),
            ),
            MALFORMED,
            UNAUTHORIZED,
            UNKNOWN_TASK,
            error(409, "stale attempt token, expired lease or finished task"),
            TOO_LARGE,
            error(422, "invalid request"),
        ],
        handler: || post(tasks::heartbeat),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/result",
        summary: "Post a result once; a repeat or a stale attempt changes nothing and says so",
        auth: true,
        query: None,
        request: Some(schema_of::<ResultRequest>),
        replies: &[
            reply(
                200,
                "applied, or already recorded (applied = false)",
                Body::Json(schema_of::<ResultResponse>),
            ),
            MALFORMED,
            UNAUTHORIZED,
            UNKNOWN_TASK,
            error(
                409,
                "stale attempt token, expired lease, finished job or incompatible worker (nothing recorded)",
            ),
            TOO_LARGE,
            error(422, "result fails validation"),
        ],
        handler: || post(tasks::result),
    },
    Route {
        method: "post",
        path: "/v1/tasks/{id}/release",
        summary: "Give a lease back without using up an attempt",
        auth: true,
        query: None,
        request: Some(schema_of::<AttemptRequest>),
        replies: &[
            reply(200, "released", Body::Json(schema_of::<ReleaseResponse>)),
            MALFORMED,
            UNAUTHORIZED,
            UNKNOWN_TASK,
            error(409, "stale attempt token, expired lease or finished task"),
            TOO_LARGE,
            error(422, "invalid request"),
        ],
        handler: || post(tasks::release),
    },
    Route {
        method: "get",
        path: "/healthz",
        summary: "Liveness: the process answers",
        auth: false,
        query: None,
        request: None,
        replies: &[reply(200, "alive", Body::Json(schema_of::<Health>))],
        handler: || get(ops::healthz),
    },
    Route {
        method: "get",
        path: "/readyz",
        summary: "Readiness: the database answers",
        auth: false,
        query: None,
        request: None,
        replies: &[
            reply(200, "ready", Body::Json(schema_of::<Health>)),
            error(503, "database unreachable"),
        ],
        handler: || get(ops::readyz),
    },
    Route {
        method: "get",
        path: "/metrics",
        summary: "Prometheus metrics: queue depth, leases out, rescued leases, task latency, results by outcome",
        auth: false,
        query: None,
        request: None,
        replies: &[reply(
            200,
            "Prometheus text exposition",
            Body::Text("text/plain"),
        )],
        handler: || get(ops::metrics),
    },
    Route {
        method: "get",
        path: "/v1/version",
        summary: "The server's build: version, source commit, work protocol and results model",
        auth: false,
        query: None,
        request: None,
        replies: &[reply(200, "the build", Body::Json(schema_of::<BuildInfo>))],
        handler: || get(ops::version),
    },
    Route {
        method: "get",
        path: "/v1/openapi.json",
        summary: "This API's OpenAPI 3.1 document",
        auth: false,
        query: None,
        request: None,
        replies: &[reply(200, "the document", Body::AnyJson)],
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
        Some(token)
            if same_secret(
                token.as_bytes(),
                ctx.config.worker_token.expose_secret().as_bytes(),
            ) =>
        {
            next.run(request).await
        }
        _ => ApiError::Unauthorized.into_response(),
    }
}

/// The raw body: a body over the limit is 413.
pub struct ApiBody(pub Bytes);

impl FromRequest<ApiContext> for ApiBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, ctx: &ApiContext) -> Result<Self, ApiError> {
        Bytes::from_request(req, ctx)
            .await
            .map(ApiBody)
            .map_err(|e| {
                if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
                    ApiError::TooLarge {
                        limit: ctx.config.body_limit_bytes,
                    }
                } else {
                    ApiError::Malformed(e.body_text())
                }
            })
    }
}

/// A JSON body: malformed JSON is 400, JSON of the wrong shape (unknown
/// fields included) 422, a body over the limit 413.
pub struct ApiJson<T>(pub T);

impl<T: DeserializeOwned> FromRequest<ApiContext> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, ctx: &ApiContext) -> Result<Self, ApiError> {
        let ApiBody(bytes) = ApiBody::from_request(req, ctx).await?;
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
