//! Plans: read one (the CLI's plan JSON plus id, name, created_at, status), list them,
//! follow one's events, cancel or delete it.

use super::extract::{Params, PlanId};
use super::schema::{CancelAccepted, ErrorBody, JobKind, PlanList, PlanResult, SseEvent};
use super::{ApiError, AppState};
use crate::service::{Cancel, Job, Snapshot, Status};
use crate::store::{PlanFilter, PlanRow};
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use futures_util::Stream;
use serde_json::{Value, json};
use std::convert::Infallible;
use std::sync::Arc;

/// A plan's JSON with the fields the API adds.
fn with_fields(mut plan: Value, id: i64, name: &str, created_at: &str, status: Status, error: Option<&str>) -> Value {
    if !plan.is_object() {
        plan = json!({});
    }
    plan["id"] = json!(id);
    plan["name"] = json!(name);
    plan["created_at"] = json!(created_at);
    plan["status"] = json!(status);
    if let Some(e) = error {
        plan["error"] = json!(e);
    }
    plan
}

/// A live (queued or running) plan: its state so far.
pub(super) fn live_json(job: &Job, s: &Snapshot) -> Value {
    snapshot_json(job.id(), &job.name, job.created_at(), job.kind, s)
}

/// The JSON of plan `id` (of task `kind`) in state `s`.
pub(super) fn snapshot_json(id: i64, name: &str, created_at: &str, kind: &str, s: &Snapshot) -> Value {
    let mut v = match &s.plan {
        Some(p) => serde_json::to_value(&**p).expect("plans serialise"),
        None => json!({ "kind": kind }),
    };
    if let Some(p) = &s.progress {
        v["progress"] = json!(p);
    }
    with_fields(v, id, name, created_at, s.status, s.error.as_deref())
}

fn cache_put(s: &AppState, id: i64, body: &Bytes, job: Option<&Job>) {
    let mut c = s.inner.finished.lock().expect("plan cache");
    // Checked under the lock: `delete` forgets the job before it clears the entry.
    if job.is_some_and(Job::is_forgotten) {
        return;
    }
    c.put(id, body.clone());
}

/// [`snapshot_json`] of a plan with its engine JSON, written straight to text: the same
/// fields in the same order (the API's status in the plan's own place, first), without
/// building a JSON tree of the plan (a test holds the two to the same text).
struct PlanBody<'a> {
    id: i64,
    name: &'a str,
    created_at: &'a str,
    plan: &'a crate::engine::plan::Plan,
    snap: &'a Snapshot,
}

impl serde::Serialize for PlanBody<'_> {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let p = self.plan;
        let mut m = ser.serialize_map(None)?;
        m.serialize_entry("status", &self.snap.status)?;
        m.serialize_entry("kind", &p.kind)?;
        m.serialize_entry("domain", &p.domain)?;
        m.serialize_entry("problem", &p.problem)?;
        m.serialize_entry("steps", &p.steps)?;
        m.serialize_entry("subplans", &p.subplans)?;
        m.serialize_entry("explanation", &p.explanation)?;
        m.serialize_entry("stats", &p.stats)?;
        if let Some(c) = &p.coalition {
            m.serialize_entry("coalition", c)?;
        }
        if let Some(pr) = &self.snap.progress {
            m.serialize_entry("progress", pr)?;
        }
        m.serialize_entry("id", &self.id)?;
        m.serialize_entry("name", self.name)?;
        m.serialize_entry("created_at", self.created_at)?;
        if let Some(e) = &self.snap.error {
            m.serialize_entry("error", e)?;
        }
        m.end()
    }
}

/// The JSON text of [`snapshot_json`].
pub(super) fn snapshot_bytes(id: i64, name: &str, created_at: &str, kind: &str, snap: &Snapshot) -> Vec<u8> {
    match &snap.plan {
        Some(plan) => serde_json::to_vec(&PlanBody {
            id,
            name,
            created_at,
            plan,
            snap,
        }),
        None => serde_json::to_vec(&snapshot_json(id, name, created_at, kind, snap)),
    }
    .expect("JSON serialises")
}

/// The response body of a plan that has just finished (kept for later reads).
pub(super) fn finished_body(s: &AppState, job: &Job, snap: &Snapshot) -> Bytes {
    let body = Bytes::from(snapshot_bytes(job.id(), &job.name, job.created_at(), job.kind, snap));
    cache_put(s, job.id(), &body, Some(job));
    body
}

pub(super) fn row_json(r: &PlanRow) -> Result<Value, ApiError> {
    let status = r.status;
    let plan = match &r.body {
        Some(b) => serde_json::from_str(b).map_err(|e| ApiError::Internal(format!("stored plan {}: {e}", r.id)))?,
        None => json!({ "kind": r.kind }),
    };
    let mut v = with_fields(plan, r.id, &r.name, &r.created_at, status, r.error.as_deref());
    if let Some(f) = &r.finished_at {
        v["finished_at"] = json!(f);
    }
    Ok(v)
}

/// Plan `id`'s row, or the API's 404.
pub(super) async fn stored_plan(s: &AppState, id: i64) -> Result<PlanRow, ApiError> {
    s.service
        .store()
        .plan_row(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no plan {id}")))
}

/// A JSON body already serialised.
pub(super) fn json_response(body: Bytes) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], body).into_response()
}

/// A plan: its engine JSON with `id`, `name`, `created_at`, `status` (and `finished_at`,
/// `error`, `progress` when known); a plan still planning has no engine JSON yet.
#[utoipa::path(
    get, path = "/api/plans/{id}", operation_id = "get_plan", tag = "plans",
    params(PlanId),
    responses(
        (status = 200, description = "The plan", body = PlanResult),
        (status = 404, description = "No such plan", body = ErrorBody),
    )
)]
pub async fn get_plan(State(s): State<AppState>, PlanId(id): PlanId) -> Result<Response, ApiError> {
    if let Some(b) = s.inner.finished.lock().expect("plan cache").get(id) {
        return Ok(json_response(b.clone()));
    }
    if let Some(job) = s.service.live(id) {
        let snap = job.snapshot();
        if !snap.status.is_final() {
            return Ok(axum::Json(live_json(&job, &snap)).into_response());
        }
    }
    let row = stored_plan(&s, id).await?;
    let status = row.status;
    let body = Bytes::from(serde_json::to_vec(&row_json(&row)?).expect("JSON serialises"));
    if status.is_final() {
        cache_put(&s, id, &body, None);
    }
    Ok(json_response(body))
}

fn query_error(param: &str, message: String) -> ApiError {
    ApiError::InvalidJson {
        path: format!("query.{param}"),
        message,
    }
}

/// Plans newest first: `status`, `kind` (pddl, spatial, multi-agent), `q` (part of the
/// name), `limit` (1–100, 20), `cursor` (the `next_cursor` of the page before).
#[utoipa::path(
    get, path = "/api/plans", operation_id = "list_plans", tag = "plans",
    params(
        ("status" = Option<Status>, Query, description = "Only plans of this status"),
        ("kind" = Option<JobKind>, Query, description = "Only tasks of this kind"),
        ("q" = Option<String>, Query, description = "Part of the name (case-insensitive)"),
        ("limit" = Option<u32>, Query, minimum = 1, maximum = 100, description = "Page size (default 20)"),
        ("cursor" = Option<String>, Query, description = "The `next_cursor` of the page before"),
    ),
    responses(
        (status = 200, description = "A page of plan summaries, newest first", body = PlanList,
            links(
                ("first" = (operation_id = "get_plan", parameters(("id" = "$response.body#/plans/0/id")))),
                ("cancel_first" = (operation_id = "cancel_plan", parameters(("id" = "$response.body#/plans/0/id")))),
            )),
        (status = 422, description = "A parameter is out of range (`details.path` names it)", body = ErrorBody),
    )
)]
pub async fn list(State(s): State<AppState>, Params(q): Params) -> Result<Response, ApiError> {
    let status = match q.get("status").filter(|v| !v.is_empty()) {
        None => None,
        Some(v) => Some(Status::parse(v).ok_or_else(|| query_error("status", format!("unknown status '{v}'")))?),
    };
    let kind = match q.get("kind").filter(|v| !v.is_empty()) {
        None => None,
        Some(k) => Some(
            JobKind::parse(k)
                .ok_or_else(|| query_error("kind", format!("unknown kind '{k}' (pddl, spatial or multi-agent)")))?,
        ),
    };
    let limit = match q.get("limit") {
        None => 20,
        Some(v) => v
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=100).contains(n))
            .ok_or_else(|| query_error("limit", format!("'{v}' is not a number from 1 to 100")))?,
    };
    let before = match q.get("cursor").filter(|v| !v.is_empty()) {
        None => None,
        Some(v) => Some(
            v.parse::<i64>()
                .ok()
                .filter(|n| *n > 0)
                .ok_or_else(|| query_error("cursor", format!("'{v}' is not a cursor this API gave")))?,
        ),
    };
    let filter = PlanFilter {
        status,
        kind,
        q: q.get("q").filter(|v| !v.is_empty()).cloned(),
        limit,
        before,
    };
    let (mut plans, next) = s.service.store().list_plans(&filter).await?;
    // A plan of this server still live has its status here (a short plan's row stays
    // `queued` until it is finished).
    for p in plans.iter_mut().filter(|p| p.status == Status::Queued) {
        if let Some(job) = s.service.live(p.id) {
            p.status = job.snapshot().status;
        }
    }
    let page = PlanList {
        plans,
        next_cursor: next.map(|n| n.to_string()),
    };
    Ok(axum::Json(page).into_response())
}

/// Asks a queued or running plan to stop.
#[utoipa::path(
    post, path = "/api/plans/{id}/cancel", operation_id = "cancel_plan", tag = "plans",
    params(PlanId),
    security((), ("bearer" = [])),
    responses(
        (status = 202, description = "Cancellation asked; the plan ends `cancelled`", body = CancelAccepted),
        (status = 404, description = "No such plan", body = ErrorBody),
        (status = 409, description = "The plan has already finished", body = ErrorBody),
    )
)]
pub async fn cancel(State(s): State<AppState>, PlanId(id): PlanId) -> Result<Response, ApiError> {
    // 202 only when the plan will end `cancelled` (the service decides it under the same
    // atomic step as the plan's own outcome); a plan already decided is 409.
    if let Some(job) = s.service.live(id) {
        match s.service.cancel(id).await? {
            Cancel::Accepted => {
                let snap = job.snapshot();
                return Ok((
                    StatusCode::ACCEPTED,
                    axum::Json(CancelAccepted {
                        id,
                        status: snap.status,
                    }),
                )
                    .into_response());
            }
            Cancel::Finished => return Err(ApiError::Conflict(format!("plan {id} has already finished"))),
            Cancel::NotLive => {}
        }
    }
    match s.service.store().plan_row(id).await? {
        None => Err(ApiError::NotFound(format!("no plan {id}"))),
        Some(r) => Err(ApiError::Conflict(format!("plan {id} is already {}", r.status))),
    }
}

/// Deletes a plan (cancelling it first if it is live).
#[utoipa::path(
    delete, path = "/api/plans/{id}", operation_id = "delete_plan", tag = "plans",
    params(PlanId),
    security((), ("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such plan", body = ErrorBody),
    )
)]
pub async fn delete(State(s): State<AppState>, PlanId(id): PlanId) -> Result<Response, ApiError> {
    s.service.forget(id).await?;
    let existed = s.service.store().delete_plan(id).await?;
    s.inner.finished.lock().expect("plan cache").remove(id);
    s.inner.maps.lock().expect("map cache").remove(id);
    if existed {
        Ok(StatusCode::NO_CONTENT.into_response())
    } else {
        Err(ApiError::NotFound(format!("no plan {id}")))
    }
}

fn event_of(kind: &str, v: &Value) -> Event {
    Event::default().event(kind).data(v.to_string())
}

fn state_json(id: i64, s: &Snapshot) -> Value {
    let mut v = json!({ "id": id, "status": s.status });
    if let Some(p) = &s.progress {
        v["progress"] = json!(p);
    }
    v
}

fn done_json(id: i64, status: Status, plan: Option<&Value>, error: Option<&str>) -> Value {
    let mut v = json!({ "id": id, "status": status });
    if let Some(p) = plan {
        v["length"] = json!(p["steps"].as_array().map_or(0, Vec::len));
        v["planning_ms"] = p["stats"]["planning_ms"].clone();
        v["reused"] = p["stats"]["reused"].clone();
    }
    if let Some(e) = error {
        v["error"] = json!(e);
    }
    v
}

/// Server-sent events of a plan: `state` first (the status and progress now), `progress`
/// while it plans, `done` with the final status; a finished plan sends `state` and `done`.
#[utoipa::path(
    get, path = "/api/plans/{id}/events", operation_id = "plan_events", tag = "plans",
    params(PlanId),
    responses(
        (status = 200, description = "Server-sent events: `state` first, `progress` while planning, `done` last",
            content_type = "text/event-stream", body = SseEvent),
        (status = 404, description = "No such plan", body = ErrorBody),
    )
)]
pub async fn events(
    State(s): State<AppState>,
    PlanId(id): PlanId,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    enum Source {
        Live(Arc<Job>, tokio::sync::watch::Receiver<Snapshot>),
        Done(Vec<Event>),
    }
    let source = match s.service.live(id) {
        Some(job) => {
            let rx = job.subscribe();
            Source::Live(job, rx)
        }
        None => {
            let row = stored_plan(&s, id).await?;
            let status = row.status;
            let plan = row.body.as_deref().and_then(|b| serde_json::from_str::<Value>(b).ok());
            let state = json!({ "id": id, "status": status });
            let mut evs = vec![event_of("state", &state)];
            if status.is_final() {
                evs.push(event_of(
                    "done",
                    &done_json(id, status, plan.as_ref(), row.error.as_deref()),
                ));
            }
            Source::Done(evs)
        }
    };
    let stream = futures_util::stream::unfold((source, true, false), move |(source, first, over)| async move {
        if over {
            return None;
        }
        match source {
            Source::Done(mut evs) => {
                if evs.is_empty() {
                    return None;
                }
                let e = evs.remove(0);
                Some((Ok(e), (Source::Done(evs), false, false)))
            }
            Source::Live(job, mut rx) => {
                if !first && rx.changed().await.is_err() {
                    return None;
                }
                let snap = rx.borrow_and_update().clone();
                let ev = if snap.status.is_final() {
                    let plan = snap
                        .plan
                        .as_ref()
                        .map(|p| serde_json::to_value(&**p).expect("plans serialise"));
                    if first {
                        // A late client still gets the state first.
                        let st = event_of("state", &state_json(id, &snap));
                        let done = event_of(
                            "done",
                            &done_json(id, snap.status, plan.as_ref(), snap.error.as_deref()),
                        );
                        return Some((Ok(st), (Source::Done(vec![done]), false, false)));
                    }
                    event_of(
                        "done",
                        &done_json(id, snap.status, plan.as_ref(), snap.error.as_deref()),
                    )
                } else if first {
                    event_of("state", &state_json(id, &snap))
                } else {
                    event_of("progress", &state_json(id, &snap))
                };
                let over = snap.status.is_final();
                Some((Ok(ev), (Source::Live(job, rx), false, over)))
            }
        }
    });
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}
