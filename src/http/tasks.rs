//! `POST /api/tasks`: a task in, its plan out (201) when it is done within `wait_ms`, else
//! its id to follow (202).

use super::extract::ApiJson;
use super::plans::{finished_body, live_json};
use super::{ApiError, AppState};
use crate::service::TaskOptions;
use crate::service::task;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};
use std::time::Duration;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    /// PDDL domain text, or a spatial domain object.
    pub domain: Value,
    /// PDDL problem text, or a spatial task object.
    pub problem: Value,
    pub name: Option<String>,
    pub options: Option<OptionsRequest>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct OptionsRequest {
    pub time_limit_ms: Option<u64>,
    pub use_experience: Option<bool>,
    pub save_experience: Option<bool>,
    pub wait_ms: Option<u64>,
}

/// Tasks posted in at most this many bytes are parsed on the async thread.
const PARSE_INLINE: usize = 16 * 1024;

/// Longest task name kept.
const NAME_LIMIT: usize = 200;

pub async fn create(State(s): State<AppState>, ApiJson(req, raw): ApiJson<TaskRequest>) -> Result<Response, ApiError> {
    let cfg = s.service.config().clone();
    let o = req.options.unwrap_or_default();
    let max_ms = cfg.max_time_limit.as_millis() as u64;
    let time_limit = match o.time_limit_ms {
        None => cfg.default_time_limit,
        Some(ms) if (1..=max_ms).contains(&ms) => Duration::from_millis(ms),
        Some(ms) => {
            return Err(ApiError::InvalidJson {
                path: "$.options.time_limit_ms".into(),
                message: format!("{ms} is out of range: 1 to {max_ms} ms"),
            });
        }
    };
    let max_wait = cfg.max_wait.as_millis() as u64;
    let wait = match o.wait_ms {
        None => cfg.default_wait,
        Some(ms) if ms <= max_wait => Duration::from_millis(ms),
        Some(ms) => {
            return Err(ApiError::InvalidJson {
                path: "$.options.wait_ms".into(),
                message: format!("{ms} is out of range: 0 to {max_wait} ms"),
            });
        }
    };
    let name = req.name.unwrap_or_default();
    if name.chars().count() > NAME_LIMIT {
        return Err(ApiError::InvalidJson {
            path: "$.name".into(),
            message: format!("longer than {NAME_LIMIT} characters"),
        });
    }
    // Parsing a large PDDL text is CPU work: off the async threads. A small task parses in
    // microseconds, less than the trip to a blocking thread and back costs.
    let (domain, problem) = (req.domain, req.problem);
    let parsed = if raw.len() <= PARSE_INLINE {
        task::parse(&domain, &problem)
    } else {
        tokio::task::spawn_blocking(move || task::parse(&domain, &problem))
            .await
            .map_err(|e| ApiError::Internal(format!("parsing a task: {e}")))?
    }
    .map_err(ApiError::InvalidTask)?;
    let name = if name.is_empty() { parsed.names().1 } else { name };
    let opts = TaskOptions {
        time_limit,
        use_experience: o.use_experience.unwrap_or(true),
        save_experience: o.save_experience.unwrap_or(true),
    };
    let request = std::str::from_utf8(&raw).unwrap_or_default();
    let job = s.service.submit(parsed, name, opts, request).await?;
    let location = HeaderValue::from_str(&format!("/api/plans/{}", job.id)).expect("a path is a header value");
    let mut rx = job.subscribe();
    let done = tokio::time::timeout(wait, rx.wait_for(|x| x.status.is_final())).await;
    let snapshot = match done {
        Ok(Ok(x)) => x.clone(),
        _ => job.snapshot(),
    };
    if snapshot.status.is_final() {
        let body = finished_body(&s, &job, &snapshot);
        return Ok((
            StatusCode::CREATED,
            [
                (header::LOCATION, location),
                (header::CONTENT_TYPE, HeaderValue::from_static("application/json")),
            ],
            body,
        )
            .into_response());
    }
    let mut v = live_json(&job, &snapshot);
    v["id"] = json!(job.id);
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], axum::Json(v)).into_response())
}
