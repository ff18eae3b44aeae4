//! `POST /api/plans/{id}/feedback`: how a plan went when it was carried out. A failure at a
//! step (or of an agent) is remembered for that agent at that action, and later plans of the
//! same domain give the role to another agent able to do it.

use super::extract::{ApiJson, PlanId};
use super::schema::{ErrorBody, FeedbackRecord, FeedbackRequest};
use super::{ApiError, AppState};
use crate::engine::plan::Plan;
use crate::feedback::{FeedbackError, Report, interactions};
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// Records how a plan went.
#[utoipa::path(
    post, path = "/api/plans/{id}/feedback", operation_id = "plan_feedback", tag = "plans",
    params(PlanId),
    request_body(content = FeedbackRequest, content_type = "application/json"),
    security((), ("bearer" = [])),
    responses(
        (status = 201, description = "The report and the interactions it records", body = FeedbackRecord),
        (status = 404, description = "No such plan", body = ErrorBody),
        (status = 409, description = "The plan is not finished, or not solved", body = ErrorBody),
        (status = 415, description = "The body is not JSON", body = ErrorBody),
        (status = 422, description = "The report does not fit the plan (its step or agent), or has the wrong shape", body = ErrorBody),
    )
)]
pub async fn create(
    State(s): State<AppState>,
    PlanId(id): PlanId,
    ApiJson(report, _): ApiJson<Report>,
) -> Result<Response, ApiError> {
    let row = super::plans::stored_plan(&s, id).await?;
    let Some(body) = row.body else {
        return Err(ApiError::Conflict(format!(
            "plan {id} is {}: report on it once it is solved",
            row.status
        )));
    };
    let plan: Plan =
        serde_json::from_str(&body).map_err(|e| ApiError::Internal(format!("plan {id}'s stored JSON: {e}")))?;
    let found = interactions(&plan, &report).map_err(|e| match e {
        FeedbackError::NotSolved => ApiError::Conflict(format!("plan {id} is {}: {e}", row.status)),
        other => ApiError::Unprocessable(other.to_string()),
    })?;
    let record = s
        .service
        .store()
        .add_feedback(id, &plan.domain, &report, &found)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no plan {id}")))?;
    Ok((StatusCode::CREATED, axum::Json(record)).into_response())
}
