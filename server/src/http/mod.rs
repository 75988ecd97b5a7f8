//! The HTTP API. Every route is declared once in [`ROUTES`], with the
//! protocol types of its bodies; the table builds both the router and the
//! OpenAPI document (whose schemas the types derive), so the two cannot
//! drift apart.

pub mod dashboard;
pub mod error;
pub mod jobs;
pub mod keys;
pub mod ops;
pub mod scenarios;
pub mod tasks;

use crate::auth::{authorize, Access};
use crate::config::ServerConfig;
use crate::metrics::Metrics;
use crate::store::Store;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, StatusCode};
use axum::middleware;
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use error::{ApiError, FieldError};
use ignition_shared::bundle;
use ignition_shared::protocol::{
    ApiKey, AttemptRequest, BuildInfo, ClaimRequest, ClaimResponse, CreateJob, CreateKey,
    ErrorBody, FlightProfile, Health, HeartbeatResponse, Hull, HullEvent, HullQuery, Job,
    JobCancelled, JobCreated, JobListQuery, JobPage, KeyCreated, KeyList, KeyRole, PointPage,
    PointsQuery, ReleaseResponse, ResultRequest, ResultResponse, ScenarioDocument, ScenarioStored,
    Trajectory, VolumeHistory,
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
    /// Requests per second of each client key (`rate_limit_*`).
    pub rate_limits: crate::auth::KeyRateLimiter,
    /// Client and worker keys found recently.
    pub key_cache: crate::auth::KeyCache,
    /// The live feeds of watched jobs (event streams).
    pub feeds: crate::events::JobFeeds,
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
            rate_limits: crate::auth::rate_limiter(&config),
            key_cache: crate::auth::KeyCache::new(config.key_cache_ms),
            feeds: Default::default(),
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
    /// A `text/event-stream`; the schemas of its events' data.
    Events(&'static [SchemaOf]),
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
    /// What the caller must present ([`Access`]).
    pub access: Access,
    pub query: Option<ParamsOf>,
    /// Schema of the JSON body, if it takes one.
    pub request: Option<SchemaOf>,
    /// Schema of the `multipart/form-data` body it also takes, if any.
    pub form: Option<SchemaOf>,
    pub replies: &'static [Reply],
    pub handler: fn() -> MethodRouter<ApiContext>,
}

pub const ROUTES: &[Route] = &[
    Route {
        method: "post",
        path: "/v1/jobs",
        summary: "Submit a reachability job: a scenario (inline or bundled) and settings",
        access: Access::Client(KeyRole::Submit),
        query: None,
        request: Some(schema_of::<CreateJob>),
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: Some(params_of::<JobListQuery>),
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Submit),
        query: None,
        request: None,
        form: None,
        replies: &[reply(204, "deleted", Body::Empty), UNKNOWN_JOB],
        handler: || delete(jobs::remove),
    },
    Route {
        method: "post",
        path: "/v1/jobs/{id}/cancel",
        summary: "Cancel a queued or running job (its points stay)",
        access: Access::Client(KeyRole::Submit),
        query: None,
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: Some(params_of::<HullQuery>),
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: Some(params_of::<PointsQuery>),
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
        replies: &[
            reply(200, "the trajectory", Body::Json(schema_of::<Trajectory>)),
            error(404, "unknown job or point"),
        ],
        handler: || get(jobs::trajectory),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/points/{pid}/profile",
        summary: "The certificate of one point flown again from the scenario's initial state, sampled for charts: position, speed and every path quantity against its limit",
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
        replies: &[
            reply(200, "the flight", Body::Json(schema_of::<FlightProfile>)),
            error(404, "unknown job or point"),
            error(409, "the stored certificate does not fit the job's scenario (reason `unusable_certificate`)"),
        ],
        handler: || get(jobs::profile),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/events",
        summary: "Live updates as server-sent events: `job` (data: the Job, as GET /v1/jobs/{id}; on connect and on every change), `hull` (data: a HullEvent with the vertices new to this stream; on connect and when the hull changes), `end` (data: the final Job; the stream then closes), `gone` (the job was deleted). Event ids count finished tasks; a reconnecting client gets the current state",
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
        replies: &[
            reply(200, "the event stream", Body::Events(&[schema_of::<Job>, schema_of::<HullEvent>])),
            UNKNOWN_JOB,
        ],
        handler: || get(jobs::events),
    },
    Route {
        method: "get",
        path: "/v1/jobs/{id}/volume-history",
        summary: "Hull volume after each accepted point",
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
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
        access: Access::Client(KeyRole::Read),
        query: None,
        request: None,
        form: None,
        replies: &[
            reply(200, "the bundle", Body::Binary(bundle::ARCHIVE_MEDIA_TYPE)),
            UNKNOWN_JOB,
        ],
        handler: || get(jobs::bundle),
    },
    Route {
        method: "post",
        path: "/v1/scenarios",
        summary: "Store a scenario with its vehicle's four tables: JSON with the tables inline (`tables.inline`), or a multipart upload of the TOML file and the CSV tables; a job names it by the returned hash",
        access: Access::Client(KeyRole::Submit),
        query: None,
        request: Some(schema_of::<ScenarioDocument>),
        form: Some(schema_of::<scenarios::ScenarioUpload>),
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
        access: Access::ClientOrWorker,
        query: None,
        request: None,
        form: None,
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
        access: Access::Worker,
        query: None,
        request: Some(schema_of::<ClaimRequest>),
        form: None,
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
        access: Access::Worker,
        query: None,
        request: Some(schema_of::<AttemptRequest>),
        form: None,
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
        access: Access::Worker,
        query: None,
        request: Some(schema_of::<ResultRequest>),
        form: None,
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
        access: Access::Worker,
        query: None,
        request: Some(schema_of::<AttemptRequest>),
        form: None,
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
        method: "post",
        path: "/v1/keys",
        summary: "Create an API key (admin); the answer is the only time its secret is shown",
        access: Access::Client(KeyRole::Admin),
        query: None,
        request: Some(schema_of::<CreateKey>),
        form: None,
        replies: &[
            reply(201, "created", Body::Json(schema_of::<KeyCreated>)),
            MALFORMED,
            TOO_LARGE,
            error(422, "invalid name or role"),
        ],
        handler: || post(keys::create),
    },
    Route {
        method: "get",
        path: "/v1/keys",
        summary: "Every API key, without secrets (admin)",
        access: Access::Client(KeyRole::Admin),
        query: None,
        request: None,
        form: None,
        replies: &[reply(200, "the keys", Body::Json(schema_of::<KeyList>))],
        handler: || get(keys::list),
    },
    Route {
        method: "delete",
        path: "/v1/keys/{id}",
        summary: "Revoke an API key at once (admin)",
        access: Access::Client(KeyRole::Admin),
        query: None,
        request: None,
        form: None,
        replies: &[
            reply(200, "revoked", Body::Json(schema_of::<ApiKey>)),
            error(404, "unknown key"),
        ],
        handler: || delete(keys::revoke),
    },
    Route {
        method: "get",
        path: "/healthz",
        summary: "Liveness: the process answers",
        access: Access::Public,
        query: None,
        request: None,
        form: None,
        replies: &[reply(200, "alive", Body::Json(schema_of::<Health>))],
        handler: || get(ops::healthz),
    },
    Route {
        method: "get",
        path: "/readyz",
        summary: "Readiness: the database answers",
        access: Access::Public,
        query: None,
        request: None,
        form: None,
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
        access: Access::Public,
        query: None,
        request: None,
        form: None,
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
        access: Access::Public,
        query: None,
        request: None,
        form: None,
        replies: &[reply(200, "the build", Body::Json(schema_of::<BuildInfo>))],
        handler: || get(ops::version),
    },
    Route {
        method: "get",
        path: "/v1/openapi.json",
        summary: "This API's OpenAPI 3.1 document",
        access: Access::Public,
        query: None,
        request: None,
        form: None,
        replies: &[reply(200, "the document", Body::AnyJson)],
        handler: || get(ops::openapi),
    },
];

/// The whole API with its body limit, per-route authorization, panic
/// guard and fallback.
pub fn router(ctx: ApiContext) -> Router {
    let mut paths: BTreeMap<&str, MethodRouter<ApiContext>> = BTreeMap::new();
    for route in ROUTES {
        let mut handler = (route.handler)();
        if route.access != Access::Public {
            handler = handler.route_layer(middleware::from_fn_with_state(
                (ctx.clone(), route.access),
                authorize,
            ));
        }
        let merged = match paths.remove(route.path) {
            Some(existing) => existing.merge(handler),
            None => handler,
        };
        paths.insert(route.path, merged);
    }
    // The dashboard's page and files: public, and not part of the API
    // (so not in its document).
    let mut router = Router::new()
        .route("/", get(dashboard::index))
        .route("/assets/{*path}", get(dashboard::asset));
    for (path, handler) in paths {
        router = router.route(path, handler);
    }
    let limit = usize::try_from(ctx.config.body_limit_bytes).unwrap_or(usize::MAX);
    router
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .layer(middleware::from_fn_with_state(
            ctx.config.body_limit_bytes,
            refuse_declared_oversize,
        ))
        .layer(tower_http::catch_panic::CatchPanicLayer::custom(
            panic_response,
        ))
        .with_state(ctx)
}

/// Largest declared body that [`refuse_declared_oversize`] reads to its end
/// before answering 413.
const OVERSIZE_DRAIN_BYTES: u64 = 64 * 1024 * 1024;
/// Longest it reads such a body before answering anyway.
const OVERSIZE_DRAIN_TIME: std::time::Duration = std::time::Duration::from_secs(10);

/// Answers a request whose `Content-Length` is over the body limit with 413
/// before routing or authorization, after reading and discarding its body
/// (up to [`OVERSIZE_DRAIN_BYTES`] within [`OVERSIZE_DRAIN_TIME`]). A server
/// that answers and closes while the client is still writing resets the
/// connection, and the client sees a broken pipe instead of the 413; Apache
/// and nginx read on for a while ("lingering close"), hyper does not. A
/// client that sent `Expect: 100-continue` is answered at once: it waits
/// for the answer before it sends the body. Bodies without a declared
/// length are still cut at the limit by the extractors.
async fn refuse_declared_oversize(
    axum::extract::State(limit): axum::extract::State<u64>,
    request: Request,
    next: middleware::Next,
) -> Response {
    let declared = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    let Some(length) = declared.filter(|&n| n > limit) else {
        return next.run(request).await;
    };
    let expects_continue = request
        .headers()
        .get(header::EXPECT)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"100-continue"));
    if !expects_continue && length <= OVERSIZE_DRAIN_BYTES {
        use futures_util::StreamExt;
        let mut body = request.into_body().into_data_stream();
        let drain = async { while let Some(Ok(_)) = body.next().await {} };
        // Out of time, the 413 goes out anyway.
        let _ = tokio::time::timeout(OVERSIZE_DRAIN_TIME, drain).await;
    }
    let mut response = ApiError::TooLarge { limit }.into_response();
    response.headers_mut().insert(
        header::CONNECTION,
        header::HeaderValue::from_static("close"),
    );
    response
}

async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("route {}", uri.path()))
}

fn panic_response(_: Box<dyn std::any::Any + Send + 'static>) -> Response {
    tracing::error!("a request handler panicked");
    ApiError::Internal(anyhow::anyhow!("handler panicked")).into_response()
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
