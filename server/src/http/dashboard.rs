//! The web dashboard: its page at `/` and its files under `/assets/`,
//! compiled into the binary from `server/assets/` (rust-embed), so a server
//! without network access serves it whole. Debug builds read the folder at
//! run time instead, so the page can be edited without a rebuild; release
//! builds embed it. The page carries no data: it calls the API with the
//! key its user enters, so the files are public.

use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

#[derive(rust_embed::Embed)]
#[folder = "assets/"]
struct Assets;

/// `GET /`: the dashboard's page.
pub async fn index(headers: HeaderMap) -> Response {
    serve("dashboard/index.html", &headers)
}

/// `GET /assets/{*path}`: one of its files.
pub async fn asset(Path(path): Path<String>, headers: HeaderMap) -> Response {
    serve(&path, &headers)
}

fn serve(path: &str, headers: &HeaderMap) -> Response {
    let Some(file) = Assets::get(path) else {
        return crate::http::error::ApiError::NotFound(format!("asset {path}")).into_response();
    };
    let etag = format!("\"{}\"", hex::encode(&file.metadata.sha256_hash()[..16]));
    if headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag))
    {
        return (StatusCode::NOT_MODIFIED, [(header::ETAG, etag)]).into_response();
    }
    let mime = file.metadata.mimetype().to_string();
    let mut response = (
        [
            (header::CONTENT_TYPE, mime),
            // Revalidated on every load (cheap with the ETag), so a new
            // server version's files are never mixed with an old cache.
            (header::CACHE_CONTROL, "no-cache".to_string()),
            (header::ETAG, etag),
        ],
        file.data.into_owned(),
    )
        .into_response();
    response.headers_mut().insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

/// Names of every file served, for tests and the OpenAPI check.
pub fn files() -> Vec<String> {
    Assets::iter().map(|f| f.into_owned()).collect()
}
