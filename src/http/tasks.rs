//! `POST /api/tasks`: a task in, its plan out (201) when it is done within `wait_ms`, else
//! its id to follow (202).

use super::extract::ApiJson;
use super::plans::{finished_body, live_json};
use super::schema::{self, ErrorBody, PlanPending, PlanResult};
use super::{ApiError, AppState};
use crate::service::TaskOptions;
use crate::service::task;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::json;
use serde_json::value::RawValue;
use std::time::Duration;
use utoipa::ToSchema;

/// A task to plan: two PDDL texts, or a spatial domain and task (two JSON objects).
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = schema::task_example)]
pub struct TaskRequest {
    /// PDDL domain text, or a spatial domain object.
    #[schema(schema_with = schema::task_text_or_object)]
    pub domain: Box<RawValue>,
    /// PDDL problem text, or a spatial task object.
    #[schema(schema_with = schema::task_text_or_object)]
    pub problem: Box<RawValue>,
    /// A name for the plan (default: the problem's name).
    #[schema(max_length = 200)]
    pub name: Option<String>,
    pub options: Option<OptionsRequest>,
}

#[derive(Deserialize, Default, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OptionsRequest {
    /// Time limit of the planning run, in ms (default 10000; at most the server's
    /// `--max-time-limit-ms`, 120000 by default).
    #[schema(minimum = 1)]
    pub time_limit_ms: Option<u64>,
    /// Reuse precedents of the experience base (default true).
    pub use_experience: Option<bool>,
    /// Keep the plan's precedents in the base (default true).
    pub save_experience: Option<bool>,
    /// How long to wait for the plan before answering 202 (default 2000, at most 60000).
    #[schema(maximum = 60000)]
    pub wait_ms: Option<u64>,
    /// Multi-agent tasks: the seed of the tie-breaks when a coalition picks its plan (default
    /// 0); the plan's `coalition.seed` says which was used.
    pub seed: Option<u64>,
    /// Memory the planning run may use, in MB (default and most: the server's share for one
    /// run; a larger value is lowered to it). A run that needs more ends `timeout` with
    /// `stats.stopped_by` `memory`.
    #[schema(minimum = 16, maximum = 1048576)]
    pub memory_limit_mb: Option<u64>,
    /// Time to look for cheaper plans near the first one found, in ms (default: five times
    /// the first plan's search, at most 200 ms; 0: none; at most the time limit, and a
    /// quarter of it is used at most). `stats.first_solution_ms` and `stats.improvements`
    /// say what it came to.
    pub improve_ms: Option<u64>,
}

/// Tasks posted in at most this many bytes are parsed on the async thread: a task this small
/// parses faster than the trip to a blocking thread and back costs under load, where each
/// hand-off also adds a thread to the cores' run queues.
const PARSE_INLINE: usize = 32 * 1024;

/// Longest task name kept.
const NAME_LIMIT: usize = 200;

/// Posts a task: it is read at once (422 with the place of a fault), then planned on the
/// worker pool. Done within `wait_ms` → 201 with the plan; else 202 with its id to follow.
#[utoipa::path(
    post, path = "/api/tasks", operation_id = "create_task", tag = "tasks",
    request_body = TaskRequest,
    security((), ("bearer" = [])),
    responses(
        (status = 201, description = "Planned within `wait_ms`: the plan (any final status)", body = PlanResult,
            headers(("Location" = String, description = "The plan's URL"))),
        (status = 202, description = "Accepted, still queued or running: follow it at `Location`", body = PlanPending,
            headers(("Location" = String, description = "The plan's URL"))),
        (status = 422, description = "JSON of the wrong shape, or a task the engine cannot read (its place in `details`)", body = ErrorBody),
        (status = 503, description = "The queue is full, or the server is stopping", body = ErrorBody,
            headers(("Retry-After" = u32, description = "Seconds to wait"))),
    )
)]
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
    let memory_limit = match o.memory_limit_mb {
        None => None,
        Some(mb) if (16..=1 << 20).contains(&mb) => Some((mb as usize) << 20),
        Some(mb) => {
            return Err(ApiError::InvalidJson {
                path: "$.options.memory_limit_mb".into(),
                message: format!("{mb} is out of range: 16 to 1048576 MB"),
            });
        }
    };
    let improve_ms = match o.improve_ms {
        Some(ms) if ms > time_limit.as_millis() as u64 => {
            return Err(ApiError::InvalidJson {
                path: "$.options.improve_ms".into(),
                message: format!(
                    "{ms} is out of range: 0 to the time limit, {} ms",
                    time_limit.as_millis()
                ),
            });
        }
        ms => ms,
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
    // The task's share of the memory budget is taken before it is read, and large ones are
    // read a few at a time: a burst of big posts is answered 503, never parsed all at once.
    let admission = s.service.admit(raw.len())?;
    let (domain, problem) = (req.domain, req.problem);
    let parsed = if raw.len() <= PARSE_INLINE {
        task::parse_raw(&domain, &problem)
    } else {
        let _slot = s.service.parse_slot().await;
        tokio::task::spawn_blocking(move || task::parse_raw(&domain, &problem))
            .await
            .map_err(|e| ApiError::Internal(format!("parsing a task: {e}")))?
    }
    .map_err(ApiError::InvalidTask)?;
    let (name, name_path) = if name.is_empty() {
        (parsed.names().1, "$.problem")
    } else {
        (name, "$.name")
    };
    // A NUL is no character of a name, and PostgreSQL's text cannot hold one.
    if name.contains('\0') {
        return Err(ApiError::InvalidJson {
            path: name_path.into(),
            message: "the plan's name holds a NUL character (U+0000)".into(),
        });
    }
    let opts = TaskOptions {
        time_limit,
        experience: crate::planning::Use {
            reuse: o.use_experience.unwrap_or(true),
            save: o.save_experience.unwrap_or(true),
        },
        seed: o.seed.unwrap_or(0),
        memory_limit,
        improve_ms,
    };
    let request = std::str::from_utf8(&raw).unwrap_or_default();
    let submitted = std::time::Instant::now();
    let job = s.service.submit(parsed, name, opts, request, admission, wait).await?;
    let location = HeaderValue::from_str(&format!("/api/plans/{}", job.id())).expect("a path is a header value");
    let mut rx = job.subscribe();
    // The wait counts from the submission (the row's commit may have waited for the plan).
    let done = tokio::time::timeout(
        wait.saturating_sub(submitted.elapsed()),
        rx.wait_for(|x| x.status.is_final()),
    )
    .await;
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
    v["id"] = json!(job.id());
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], axum::Json(v)).into_response())
}
