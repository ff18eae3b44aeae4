//! The HTTP layer's errors: every failure is `{"error": {"code", "message", "details"?}}`
//! with its status.

use super::schema::{ErrorBody, ErrorCode, ErrorDetail};
use crate::service::ServiceError;
use crate::service::task::TaskError;
use crate::store::StoreError;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::{Value, json};

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON at all (or not UTF-8).
    #[error("malformed JSON: {0}")]
    MalformedJson(String),
    /// JSON of the wrong shape: the path of the fault.
    #[error("{path}: {message}")]
    InvalidJson { path: String, message: String },
    /// A task the engine cannot read: the place of the fault (line:column, or a JSON path).
    #[error("{0}")]
    InvalidTask(TaskError),
    #[error("{0}")]
    BadRequest(String),
    #[error("{0}")]
    Unprocessable(String),
    #[error("the request body is larger than the limit of {0} bytes")]
    TooLarge(usize),
    #[error("{0}")]
    NotFound(String),
    #[error("{0} does not take this method")]
    MethodNotAllowed(String),
    #[error("{0}")]
    Conflict(String),
    #[error("a bearer token is needed for this route (Authorization: Bearer …)")]
    Unauthorized,
    #[error("{0}")]
    UnsupportedMediaType(String),
    #[error("{message}")]
    Unavailable { message: String, retry_after_s: u32 },
    #[error("the request took longer than {0} ms")]
    Timeout(u64),
    /// The request's `Host` is not a name this server answers to (DNS rebinding).
    #[error("{0}")]
    MisdirectedHost(String),
    /// A write from another site's page (cross-site request forgery).
    #[error("{0}")]
    Forbidden(String),
    /// The details are for the log only: the client gets a generic message and the id the
    /// log line carries (SQL text or the database's URL are not for clients).
    #[error("internal error")]
    Internal(String),
}

impl ApiError {
    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::MalformedJson(_) | ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::InvalidJson { .. } | ApiError::InvalidTask(_) | ApiError::Unprocessable(_) => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            ApiError::TooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed(_) => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unavailable { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Timeout(_) => StatusCode::REQUEST_TIMEOUT,
            ApiError::MisdirectedHost(_) => StatusCode::MISDIRECTED_REQUEST,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn code(&self) -> ErrorCode {
        match self {
            ApiError::MalformedJson(_) => ErrorCode::MalformedJson,
            ApiError::InvalidJson { .. } => ErrorCode::InvalidJson,
            ApiError::InvalidTask(_) => ErrorCode::InvalidTask,
            ApiError::BadRequest(_) => ErrorCode::BadRequest,
            ApiError::Unprocessable(_) => ErrorCode::Unprocessable,
            ApiError::TooLarge(_) => ErrorCode::PayloadTooLarge,
            ApiError::NotFound(_) => ErrorCode::NotFound,
            ApiError::MethodNotAllowed(_) => ErrorCode::MethodNotAllowed,
            ApiError::Conflict(_) => ErrorCode::Conflict,
            ApiError::Unauthorized => ErrorCode::Unauthorized,
            ApiError::UnsupportedMediaType(_) => ErrorCode::UnsupportedMediaType,
            ApiError::Unavailable { .. } => ErrorCode::Unavailable,
            ApiError::Timeout(_) => ErrorCode::Timeout,
            ApiError::MisdirectedHost(_) => ErrorCode::MisdirectedRequest,
            ApiError::Forbidden(_) => ErrorCode::Forbidden,
            ApiError::Internal(_) => ErrorCode::Internal,
        }
    }

    /// The response body: `{"error": {"code", "message", "details"?}}`.
    pub fn body(&self) -> Value {
        serde_json::to_value(ErrorBody {
            error: ErrorDetail {
                code: self.code(),
                message: self.to_string(),
                details: self.details(),
            },
        })
        .expect("error bodies serialise")
    }

    fn details(&self) -> Option<Value> {
        match self {
            ApiError::InvalidJson { path, .. } => Some(json!({ "path": path })),
            ApiError::InvalidTask(t) => Some(serde_json::to_value(t).expect("task errors serialise")),
            ApiError::Unavailable { retry_after_s, .. } => Some(json!({ "retry_after_s": retry_after_s })),
            _ => None,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = match &self {
            ApiError::Internal(m) => {
                let id = crate::service::error_id();
                tracing::error!(error_id = %id, error = %m, "internal error");
                internal_body(&id)
            }
            _ => self.body(),
        };
        let mut r = (self.status(), axum::Json(body)).into_response();
        if let ApiError::Unavailable { retry_after_s, .. } = self {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_s));
        }
        if let ApiError::Unauthorized = self {
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        r
    }
}

/// The body of a 500: a generic message and the id of the log line with the details.
fn internal_body(id: &str) -> Value {
    serde_json::to_value(ErrorBody {
        error: ErrorDetail {
            code: ErrorCode::Internal,
            message: format!("internal error (id {id}); the server's log has the details"),
            details: Some(json!({ "error_id": id })),
        },
    })
    .expect("error bodies serialise")
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        ApiError::Internal(e.to_string())
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::QueueFull(_) => ApiError::Unavailable {
                message: e.to_string(),
                retry_after_s: 1,
            },
            ServiceError::OverBudget { .. } => ApiError::Unavailable {
                message: e.to_string(),
                retry_after_s: 2,
            },
            ServiceError::ShuttingDown => ApiError::Unavailable {
                message: e.to_string(),
                retry_after_s: 5,
            },
            ServiceError::Store(s) => s.into(),
        }
    }
}
