//! `POST /api/validate`: a plan checked against a task by the independent validators.

use super::extract::ApiJson;
use super::{ApiError, AppState};
use crate::engine::plan::Plan;
use crate::engine::validate::read_plan_steps;
use crate::engine::validate::spatial::validate_spatial;
use crate::service::task::{self, Parsed};
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValidateRequest {
    pub domain: Value,
    pub problem: Value,
    /// Plan JSON (an object with `steps`), or IPC text (one `(action args…)` per line).
    pub plan: Value,
}

pub async fn validate(
    State(_): State<AppState>,
    ApiJson(req, _): ApiJson<ValidateRequest>,
) -> Result<Response, ApiError> {
    let out = tokio::task::spawn_blocking(move || -> Result<Value, ApiError> {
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
                let r = crate::engine::validate::validate(&domain, &problem, &steps);
                let f = r.failure.as_ref();
                Ok(json!({
                    "valid": r.valid,
                    "steps": r.steps,
                    "failed_step": f.and_then(|f| f.step),
                    "reason": f.map(|f| f.reason.clone()),
                    "unsatisfied": f.map(|f| f.unsatisfied.clone()).unwrap_or_default(),
                }))
            }
            Parsed::Spatial(t) => {
                let plan: Plan =
                    serde_path_to_error::deserialize(req.plan.clone()).map_err(|e| ApiError::InvalidJson {
                        path: format!("$.plan.{}", e.path()),
                        message: e.into_inner().to_string(),
                    })?;
                let r = validate_spatial(&t, &plan);
                Ok(json!({
                    "valid": r.is_ok(),
                    "steps": plan.steps.len(),
                    "failed_step": Value::Null,
                    "reason": r.err(),
                    "unsatisfied": [],
                }))
            }
        }
    })
    .await
    .map_err(|e| ApiError::Internal(format!("validating: {e}")))??;
    Ok(axum::Json(out).into_response())
}
