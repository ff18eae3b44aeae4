//! Request extractors whose failures are API errors: a JSON body (400 when it is not JSON,
//! 422 with the JSON path when it has the wrong shape, 413 over the limit) and a path id.

use super::{ApiError, AppState};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request};
use axum::http::header;
use axum::http::request::Parts;
use serde::de::DeserializeOwned;
use std::collections::HashMap;

/// A JSON body of type `T`.
pub struct ApiJson<T>(pub T, pub Bytes);

impl<T: DeserializeOwned> FromRequest<AppState> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, ApiError> {
        let bytes = body(req, state).await?;
        Ok(ApiJson(parse_json(&bytes)?, bytes))
    }
}

/// The request body, within the limit: JSON only (`Content-Type: application/json`, so a
/// page of another site cannot post it as a form or `text/plain`, which browsers send
/// without asking), and read within the request timeout (a body trickled in byte by byte
/// does not hold the connection for ever).
pub async fn body(req: Request, state: &AppState) -> Result<Bytes, ApiError> {
    let ct = req
        .headers()
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap_or("?"));
    if !ct.is_some_and(is_json) {
        return Err(ApiError::UnsupportedMediaType(format!(
            "this route takes a JSON body (Content-Type: application/json), not {}",
            ct.map_or("a body without a Content-Type".to_string(), |c| format!("'{c}'"))
        )));
    }
    let limit = state.cfg.request_timeout;
    match tokio::time::timeout(limit, Bytes::from_request(req, state)).await {
        Err(_) => Err(ApiError::Timeout(limit.as_millis() as u64)),
        Ok(read) => read.map_err(|e| match e {
            BytesRejection::FailedToBufferBody(_) if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE => {
                ApiError::TooLarge(state.cfg.body_limit)
            }
            other => ApiError::BadRequest(other.body_text()),
        }),
    }
}

/// `application/json`, with parameters (`; charset=utf-8`) or not, in any case.
fn is_json(content_type: &str) -> bool {
    content_type
        .split(';')
        .next()
        .is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json"))
}

/// Parses JSON text into `T`: syntax faults are 400 with line:column, shape faults 422 with
/// the JSON path.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    // One pass from the text into `T` (no JSON tree in between: a task's map is large).
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let read = serde_path_to_error::deserialize(&mut de);
    let malformed = |e: &serde_json::Error| ApiError::MalformedJson(format!("{e}"));
    match read {
        Ok(v) => {
            de.end().map_err(|e| malformed(&e))?;
            Ok(v)
        }
        Err(e) if !e.inner().is_data() => Err(malformed(e.inner())),
        Err(e) => {
            // A shape fault before a syntax fault later in the text: the text is not JSON (400).
            if let Err(syntax) = serde_json::from_slice::<serde::de::IgnoredAny>(bytes) {
                return Err(malformed(&syntax));
            }
            let path = e.path().to_string();
            let inner = e.into_inner();
            // The message without serde_json's " at line L column C" (the path says where).
            let message = inner.to_string();
            let message = match message.rsplit_once(" at line ") {
                Some((m, _)) if inner.line() > 0 => m.to_string(),
                _ => message,
            };
            Err(ApiError::InvalidJson {
                path: if path == "." { "$".into() } else { format!("$.{path}") },
                message,
            })
        }
    }
}

/// The query string's parameters (400 in the API's shape when it cannot be read).
pub struct Params(pub HashMap<String, String>);

impl<S: Send + Sync> FromRequestParts<S> for Params {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, ApiError> {
        Query::<HashMap<String, String>>::try_from_uri(&parts.uri)
            .map(|Query(q)| Params(q))
            .map_err(|e| ApiError::BadRequest(e.body_text()))
    }
}

/// A precedent's id in the path (400 in the API's shape when it is not UTF-8).
#[derive(utoipa::IntoParams)]
#[into_params(names("id"), parameter_in = Path)]
pub struct PrecedentId(
    /// The precedent's id
    pub String,
);

impl<S: Send + Sync> FromRequestParts<S> for PrecedentId {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        Path::<String>::from_request_parts(parts, state)
            .await
            .map(|Path(p)| PrecedentId(p))
            .map_err(|e| ApiError::BadRequest(e.body_text()))
    }
}

/// A plan's numeric id in the path (404 when it is not one: no such resource).
#[derive(utoipa::IntoParams)]
#[into_params(names("id"), parameter_in = Path)]
pub struct PlanId(
    /// The plan's id
    #[param(minimum = 1, example = 1)]
    pub i64,
);

impl<S: Send + Sync> FromRequestParts<S> for PlanId {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, ApiError> {
        let Path(raw) = Path::<String>::from_request_parts(parts, state)
            .await
            .map_err(|e| ApiError::BadRequest(e.body_text()))?;
        raw.parse::<i64>()
            .ok()
            .filter(|&n| n > 0)
            .map(PlanId)
            .ok_or_else(|| ApiError::NotFound(format!("no plan '{raw}'")))
    }
}
