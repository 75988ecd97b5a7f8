//! The OpenAPI 3.1 document: paths from the route table the router is
//! built from, schemas derived from the protocol types (utoipa), so the
//! document describes exactly the bodies the handlers send and take.

use crate::auth::Access;
use crate::http::{Body, Reply, Route, SchemaOf, ROUTES};
use std::sync::OnceLock;
use utoipa::openapi::content::ContentBuilder;
use utoipa::openapi::path::{HttpMethod, OperationBuilder, ParameterBuilder, ParameterIn};
use utoipa::openapi::request_body::RequestBodyBuilder;
use utoipa::openapi::response::ResponseBuilder;
use utoipa::openapi::schema::{ComponentsBuilder, ObjectBuilder, Schema, Type};
use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityRequirement, SecurityScheme};
use utoipa::openapi::{InfoBuilder, OpenApi, OpenApiBuilder, Paths, RefOr, Required};

const WORKER_TOKEN: &str = "workerToken";
const API_KEY: &str = "apiKey";

/// The document, built once.
pub fn document() -> &'static OpenApi {
    static DOCUMENT: OnceLock<OpenApi> = OnceLock::new();
    DOCUMENT.get_or_init(build)
}

fn build() -> OpenApi {
    let mut schemas: Vec<(String, RefOr<Schema>)> = Vec::new();
    let mut paths = Paths::new();
    for route in ROUTES {
        let operation = operation(route, &mut schemas);
        paths.add_path_operation(route.path, vec![http_method(route.method)], operation);
    }
    let components = ComponentsBuilder::new()
        .schemas_from_iter(schemas)
        .security_scheme(
            WORKER_TOKEN,
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        )
        .security_scheme(
            API_KEY,
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        )
        .build();
    OpenApiBuilder::new()
        .info(
            InfoBuilder::new()
                .title("Ignition reachability service")
                .version(env!("CARGO_PKG_VERSION"))
                .description(Some(
                    "Submit ignition-point reachability jobs, follow their progress, download hulls, points and certificates; workers pull tasks over the work protocol.",
                ))
                .build(),
        )
        .paths(paths)
        .components(Some(components))
        .build()
}

fn http_method(method: &str) -> HttpMethod {
    match method {
        "get" => HttpMethod::Get,
        "post" => HttpMethod::Post,
        "delete" => HttpMethod::Delete,
        other => unreachable!("route method {other}"),
    }
}

fn operation(
    route: &Route,
    schemas: &mut Vec<(String, RefOr<Schema>)>,
) -> utoipa::openapi::path::Operation {
    let mut op = OperationBuilder::new()
        .summary(Some(route.summary))
        .operation_id(Some(operation_id(route.method, route.path)));
    for name in route
        .path
        .split('/')
        .filter_map(|seg| seg.strip_prefix('{').and_then(|s| s.strip_suffix('}')))
    {
        op = op.parameter(
            ParameterBuilder::new()
                .name(name)
                .parameter_in(ParameterIn::Path)
                .required(Required::True)
                .schema(Some(ObjectBuilder::new().schema_type(Type::String))),
        );
    }
    if let Some(params) = route.query {
        op = op.parameters(Some(params()));
    }
    if let Some(schema_of) = route.request {
        let mut body = RequestBodyBuilder::new()
            .required(Some(Required::True))
            .content("application/json", json_content(schema_of, schemas));
        if let Some(form_of) = route.form {
            body = body.content("multipart/form-data", json_content(form_of, schemas));
        }
        op = op.request_body(Some(body.build()));
    }
    for reply in route.replies {
        op = op.response(reply.status.to_string(), response(reply, schemas));
    }
    let schemes: &[&str] = match route.access {
        Access::Public => &[],
        Access::Worker => &[WORKER_TOKEN],
        Access::Client(_) => &[API_KEY],
        Access::ClientOrWorker => &[API_KEY, WORKER_TOKEN],
    };
    for scheme in schemes {
        op = op.security(SecurityRequirement::new::<_, _, &str>(*scheme, []));
    }
    // Every route answers a declared body over the limit before routing
    // (`refuse_declared_oversize`); every guarded route answers 401 and
    // 403. The table lists only the route's own answers.
    let mut answers = vec![(
        413,
        "declared Content-Length over the body limit (answered before authorization)",
    )];
    if route.access != Access::Public {
        answers.push((401, "missing, unknown or revoked key or token"));
        answers.push((403, "the key's role does not allow this route"));
    }
    if matches!(route.access, Access::Client(_) | Access::ClientOrWorker) {
        answers.push((
            429,
            "over the key's rate limit (or, for a submission, a quota); see Retry-After",
        ));
    }
    for (status, why) in answers {
        if !route.replies.iter().any(|r| r.status == status) {
            let common = Reply {
                status,
                description: why,
                body: Body::Json(crate::http::schema_of::<ignition_shared::protocol::ErrorBody>),
            };
            op = op.response(status.to_string(), response(&common, schemas));
        }
    }
    op.build()
}

fn json_content(
    schema_of: SchemaOf,
    schemas: &mut Vec<(String, RefOr<Schema>)>,
) -> utoipa::openapi::Content {
    ContentBuilder::new()
        .schema(Some(schema_of(schemas)))
        .build()
}

fn text_content() -> utoipa::openapi::Content {
    ContentBuilder::new()
        .schema(Some(ObjectBuilder::new().schema_type(Type::String)))
        .build()
}

fn response(
    reply: &Reply,
    schemas: &mut Vec<(String, RefOr<Schema>)>,
) -> utoipa::openapi::Response {
    let builder = ResponseBuilder::new().description(reply.description);
    match reply.body {
        Body::Empty => builder,
        Body::Json(schema_of) => {
            builder.content("application/json", json_content(schema_of, schemas))
        }
        Body::Text(media) => builder.content(media, text_content()),
        Body::Binary(media) => builder.content(
            media,
            ContentBuilder::new()
                .schema(Some(
                    ObjectBuilder::new()
                        .schema_type(Type::String)
                        .content_media_type(media),
                ))
                .build(),
        ),
        Body::Events(data) => {
            // OpenAPI 3.1 has no way to type the events of a stream: the
            // content is text, and its events' data schemas are listed
            // under an extension (and kept among the components).
            let refs: Vec<serde_json::Value> = data
                .iter()
                .map(|schema_of| serde_json::to_value(schema_of(schemas)).unwrap_or_default())
                .collect();
            let mut content = text_content();
            content.extensions = Some(
                utoipa::openapi::extensions::ExtensionsBuilder::new()
                    .add("x-event-data", serde_json::Value::Array(refs))
                    .build(),
            );
            builder.content("text/event-stream", content)
        }
        Body::JsonOrText(schema_of, media) => builder
            .content("application/json", json_content(schema_of, schemas))
            .content(media, text_content()),
        Body::AnyJson => builder.content(
            "application/json",
            ContentBuilder::new()
                .schema(Some(ObjectBuilder::new().schema_type(Type::Object)))
                .build(),
        ),
    }
    .build()
}

fn operation_id(method: &str, path: &str) -> String {
    let mut id = method.to_string();
    for seg in path.split('/').filter(|s| !s.is_empty() && *s != "v1") {
        let seg = seg.trim_start_matches('{').trim_end_matches('}');
        id.push('_');
        id.push_str(&seg.replace(['-', '.'], "_"));
    }
    id
}
