//! Precedents (the experience base): list, read, delete; export and import the base.

use super::extract::body;
use super::{ApiError, AppState};
use crate::store::{ExperienceDoc, ListQuery};
use axum::extract::{Path, Query, Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;
use std::collections::HashMap;

/// `domain` (a fingerprint or a domain name), `limit` (1–500, 50), `cursor`.
pub async fn list(State(s): State<AppState>, Query(q): Query<HashMap<String, String>>) -> Result<Response, ApiError> {
    let limit = match q.get("limit") {
        None => 50,
        Some(v) => v
            .parse::<u32>()
            .ok()
            .filter(|n| (1..=500).contains(n))
            .ok_or_else(|| ApiError::InvalidJson {
                path: "query.limit".into(),
                message: format!("'{v}' is not a number from 1 to 500"),
            })?,
    };
    let page = s
        .service
        .store()
        .list_precedents(&ListQuery {
            domain: q.get("domain").filter(|v| !v.is_empty()).cloned(),
            limit,
            cursor: q.get("cursor").filter(|v| !v.is_empty()).cloned(),
        })
        .await?;
    Ok(axum::Json(json!({ "precedents": page.precedents, "next_cursor": page.next_cursor })).into_response())
}

/// A precedent: its conditions, effects, columns and counters, and the plans that used it.
pub async fn get_one(State(s): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    let d = s
        .service
        .store()
        .precedent(&id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no precedent '{id}'")))?;
    let mut v = d.stored.to_json();
    v["used_by"] = json!(d.used_by);
    Ok(axum::Json(v).into_response())
}

pub async fn delete(State(s): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    if s.service.store().delete_precedent(&id).await? {
        Ok(StatusCode::NO_CONTENT.into_response())
    } else {
        Err(ApiError::NotFound(format!("no precedent '{id}'")))
    }
}

/// The whole base in the export format (docs/experience-format.md); `plans=false` leaves the
/// plans out.
pub async fn export(State(s): State<AppState>, Query(q): Query<HashMap<String, String>>) -> Result<Response, ApiError> {
    let with_plans = !matches!(q.get("plans").map(String::as_str), Some("false" | "0"));
    let doc = s.service.store().export(with_plans).await?;
    Ok(axum::Json(doc.to_json()).into_response())
}

/// Adds an exported base to this one: new precedents inserted, known ones' counters added.
pub async fn import(State(s): State<AppState>, req: Request) -> Result<Response, ApiError> {
    let bytes = body(req, &s).await?;
    let text = std::str::from_utf8(&bytes).map_err(|_| ApiError::MalformedJson("the body is not UTF-8".into()))?;
    serde_json::from_str::<serde_json::Value>(text).map_err(|e| ApiError::MalformedJson(e.to_string()))?;
    let doc = ExperienceDoc::parse(text).map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let r = s.service.store().import(&doc).await?;
    Ok(axum::Json(json!({
        "imported": r.imported,
        "merged": r.merged,
        "plans_added": r.plans_added,
        "plans_present": r.plans_present,
        "rekeyed": doc.rekeyed.len(),
    }))
    .into_response())
}
