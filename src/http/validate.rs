//! `POST /api/validate`: a plan checked against a task by the independent validators.

use super::extract::ApiJson;
use super::schema::{self, ErrorBody, ValidateResult};
use super::{ApiError, AppState};
use crate::engine::Budget;
use crate::engine::plan::Plan;
use crate::engine::validate::read_plan_steps;
use crate::engine::validate::spatial::validate_spatial;
use crate::service::task::{self, Parsed};
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use utoipa::ToSchema;

/// Sets its flag when dropped.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// A plan to check against a task.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = schema::validate_example)]
pub struct ValidateRequest {
    #[schema(schema_with = schema::task_text_or_object)]
    pub domain: Value,
    #[schema(schema_with = schema::task_text_or_object)]
    pub problem: Value,
    /// Plan JSON (an object with `steps`), or IPC text (one `(action args…)` per line).
    #[schema(schema_with = schema::plan_json_or_ipc)]
    pub plan: Value,
}

/// Checks a plan against a task with the independent validators.
#[utoipa::path(
    post, path = "/api/validate", operation_id = "validate_plan", tag = "tasks",
    request_body = ValidateRequest,
    security((), ("bearer" = [])),
    responses(
        (status = 200, description = "The verdict", body = ValidateResult),
        (status = 422, description = "JSON of the wrong shape, a task the engine cannot read, or a plan that cannot be read", body = ErrorBody),
    )
)]
pub async fn validate(
    State(state): State<AppState>,
    ApiJson(req, _raw): ApiJson<ValidateRequest>,
) -> Result<Response, ApiError> {
    // Set when this handler's future ends, answered or dropped (the 408 of the request
    // timeout drops it): the blocking check then stops instead of burning a core.
    let cancel = Arc::new(AtomicBool::new(false));
    let _guard = CancelOnDrop(cancel.clone());
    let limit = state.cfg.request_timeout;
    let out = tokio::task::spawn_blocking(move || -> Result<ValidateResult, ApiError> {
        let budget = Budget::new(Some(limit), Some(&cancel), None);
        let parsed = task::parse(&req.domain, &req.problem).map_err(ApiError::InvalidTask)?;
        match parsed {
            Parsed::Pddl { domain, problem } => {
                let text = match &req.plan {
                    Value::String(s) => s.clone(),
                    Value::Object(_) => req.plan.to_string(),
                    _ => {
                        return Err(ApiError::InvalidJson {
                            path: "$.plan".into(),
                            message: "expected plan JSON (an object with steps) or IPC text (a string)".into(),
                        });
                    }
                };
                let steps = read_plan_steps(&text).map_err(|m| ApiError::InvalidJson {
                    path: "$.plan".into(),
                    message: m,
                })?;
                let r = crate::engine::validate::validate_in(&domain, &problem, &steps, &budget)
                    .map_err(|_| ApiError::Timeout(limit.as_millis() as u64))?;
                let f = r.failure.as_ref();
                Ok(ValidateResult {
                    valid: r.valid,
                    steps: r.steps as u64,
                    failed_step: f.and_then(|f| f.step).map(|n| n as u64),
                    reason: f.map(|f| f.reason.clone()),
                    unsatisfied: f.map(|f| f.unsatisfied.clone()).unwrap_or_default(),
                })
            }
            Parsed::Spatial(t) => {
                let plan: Plan =
                    serde_path_to_error::deserialize(req.plan.clone()).map_err(|e| ApiError::InvalidJson {
                        path: format!("$.plan.{}", e.path()),
                        message: e.into_inner().to_string(),
                    })?;
                let r = validate_spatial(&t, &plan);
                Ok(ValidateResult {
                    valid: r.is_ok(),
                    steps: plan.steps.len() as u64,
                    failed_step: None,
                    reason: r.err(),
                    unsatisfied: vec![],
                })
            }
        }
    })
    .await
    .map_err(|e| ApiError::Internal(format!("validating: {e}")))??;
    Ok(axum::Json(out).into_response())
}
