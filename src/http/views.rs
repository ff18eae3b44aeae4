//! What the web page needs of a plan besides its JSON: the map of a spatial task (to draw
//! the agent moving) and the precedents the plan left (to link to them).

use super::extract::PlanId;
use super::schema::{ErrorBody, LeftPrecedent, MapView, PlanPrecedents};
use super::tasks::TaskRequest;
use super::{ApiError, AppState};
use crate::engine::spatial::map::map_view;
use crate::service::task::{Parsed, parse_raw};
use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::response::{IntoResponse, Response};

/// Requests up to this size are read on the async thread (as `POST /api/tasks` does).
const READ_INLINE: usize = 32 * 1024;

/// The map of a spatial plan's task: walls, objects, regions, named locations, the agent's
/// start and the goal (the plan's steps carry the agent's situation after each).
#[utoipa::path(
    get, path = "/api/plans/{id}/map", operation_id = "plan_map", tag = "plans",
    params(PlanId),
    responses(
        (status = 200, description = "The map of the plan's task", body = MapView),
        (status = 404, description = "No such plan, or not a spatial one", body = ErrorBody),
    )
)]
pub async fn map(State(s): State<AppState>, PlanId(id): PlanId) -> Result<Response, ApiError> {
    if let Some(b) = cached_map(&s, id) {
        return Ok(super::plans::json_response(b));
    }
    // Builds are bounded (each parses a whole task); one waiting for its turn may find the
    // body another build of the same plan has just kept.
    let _turn = s
        .inner
        .map_builds
        .acquire()
        .await
        .map_err(|_| ApiError::Internal("the map builds' semaphore is closed".into()))?;
    if let Some(b) = cached_map(&s, id) {
        return Ok(super::plans::json_response(b));
    }
    let row = super::plans::stored_plan(&s, id).await?;
    // A spatial coalition's plan is listed as multi-agent: its task says which it is.
    if row.kind == crate::store::PlanKind::Pddl {
        return Err(ApiError::NotFound(format!(
            "plan {id} is not a spatial plan: it has no map"
        )));
    }
    let request = row.request;
    let small = request.len() <= READ_INLINE;
    let read = move || -> Result<Bytes, ApiError> {
        let gone = || ApiError::NotFound(format!("plan {id}: its task is not kept"));
        let posted: TaskRequest = serde_json::from_str(&request).map_err(|_| gone())?;
        match parse_raw(&posted.domain, &posted.problem) {
            Ok(Parsed::Spatial(t)) => Ok(Bytes::from(serde_json::to_vec(&map_view(&t)).expect("maps serialise"))),
            Ok(_) => Err(ApiError::NotFound(format!(
                "plan {id} is not a spatial plan: it has no map"
            ))),
            Err(_) => Err(gone()),
        }
    };
    let body = if small {
        read()?
    } else {
        tokio::task::spawn_blocking(read)
            .await
            .map_err(|e| ApiError::Internal(format!("reading a map: {e}")))??
    };
    // A plan deleted meanwhile is not kept (its delete may have cleared the entry already).
    if s.service.store().plan_row(id).await?.is_some() {
        s.inner.maps.lock().expect("map cache").put(id, body.clone());
    }
    Ok(super::plans::json_response(body))
}

fn cached_map(s: &AppState, id: i64) -> Option<Bytes> {
    s.inner.maps.lock().expect("map cache").get(id).cloned()
}

/// The precedents a plan left: its whole plan and its parts (none for a plan replayed
/// whole from a precedent, whose counters it raised instead).
#[utoipa::path(
    get, path = "/api/plans/{id}/precedents", operation_id = "plan_precedents", tag = "plans",
    params(PlanId),
    responses(
        (status = 200, description = "The precedents the plan left", body = PlanPrecedents),
        (status = 404, description = "No such plan", body = ErrorBody),
    )
)]
pub async fn left_precedents(State(s): State<AppState>, PlanId(id): PlanId) -> Result<Response, ApiError> {
    let left = s
        .service
        .store()
        .precedents_left_by(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no plan {id}")))?;
    Ok(Json(PlanPrecedents {
        precedents: left
            .into_iter()
            .map(|(id, label)| LeftPrecedent { id, label })
            .collect(),
    })
    .into_response())
}
