//! The one error type of the API: every failure a handler can meet, mapped to
//! a status code and a JSON body `{"error": CODE, "message": TEXT, ...}`.
//! Internal failures are logged and answered with a generic message, so no
//! database or file detail leaks to clients.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
pub use ignition_shared::protocol::FieldError;
use ignition_shared::protocol::{ConflictReason, ErrorBody};

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("malformed request: {0}")]
    Malformed(String),
    #[error("invalid request: {}", summarize(.0))]
    Invalid(Vec<FieldError>),
    #[error("request body larger than the limit of {limit} bytes")]
    TooLarge { limit: u64 },
    #[error("missing, unknown or revoked bearer token")]
    Unauthorized,
    #[error("{0}")]
    Forbidden(String),
    /// A rate limit or quota of the caller's key; retry after the delay.
    #[error("{message}")]
    TooMany { message: String, retry_after_s: u64 },
    #[error("{0} not found")]
    NotFound(String),
    #[error("{reason}")]
    Conflict {
        reason: ConflictReason,
        message: String,
    },
    #[error("database unavailable")]
    Unavailable,
    #[error("internal error")]
    Internal(#[source] anyhow::Error),
}

fn summarize(fields: &[FieldError]) -> String {
    fields
        .iter()
        .map(|f| format!("{} = `{}`: {}", f.field, f.value, f.reason))
        .collect::<Vec<_>>()
        .join("; ")
}

impl ApiError {
    pub fn invalid(
        field: impl Into<String>,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        ApiError::Invalid(vec![FieldError::new(field, value, reason)])
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::Malformed(_) => StatusCode::BAD_REQUEST,
            ApiError::Invalid(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::TooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::TooMany { .. } => StatusCode::TOO_MANY_REQUESTS,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict { .. } => StatusCode::CONFLICT,
            ApiError::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn conflict(reason: ConflictReason, message: impl Into<String>) -> Self {
        ApiError::Conflict {
            reason,
            message: message.into(),
        }
    }

    fn code(&self) -> &'static str {
        match self {
            ApiError::Malformed(_) => "malformed",
            ApiError::Invalid(_) => "invalid",
            ApiError::TooLarge { .. } => "too_large",
            ApiError::Unauthorized => "unauthorized",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::TooMany { .. } => "too_many_requests",
            ApiError::NotFound(_) => "not_found",
            ApiError::Conflict { reason, .. } => reason.as_str(),
            ApiError::Unavailable => "unavailable",
            ApiError::Internal(_) => "internal",
        }
    }
}

impl From<sqlx::Error> for ApiError {
    fn from(e: sqlx::Error) -> Self {
        match e {
            sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed => ApiError::Unavailable,
            other => ApiError::Internal(other.into()),
        }
    }
}

impl From<serde_json::Error> for ApiError {
    fn from(e: serde_json::Error) -> Self {
        ApiError::Internal(e.into())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        if let ApiError::Internal(e) = &self {
            tracing::error!(error = format!("{e:#}"), "request failed");
        }
        let mut body = ErrorBody {
            error: self.code().to_string(),
            message: self.to_string(),
            fields: None,
            applied: None,
            reason: None,
        };
        let retry_after = match &self {
            ApiError::TooMany { retry_after_s, .. } => Some(*retry_after_s),
            _ => None,
        };
        match self {
            ApiError::Invalid(fields) => body.fields = Some(fields),
            ApiError::Conflict { reason, message } => {
                body.applied = Some(false);
                body.reason = Some(reason);
                body.message = message;
            }
            _ => {}
        }
        let mut response = (status, Json(body)).into_response();
        if let Some(seconds) = retry_after {
            response.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from(seconds.max(1)),
            );
        }
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                "www-authenticate",
                axum::http::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
