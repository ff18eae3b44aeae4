//! Precedents (the experience base): list, read, delete; export and import the base.

use super::extract::{Params, PrecedentId, body};
use super::schema::{
    ErrorBody, ExperienceDocument, ImportPrecedent, ImportResult, Precedent, PrecedentDetail, PrecedentList,
};
use super::{ApiError, AppState};
use crate::engine::budget::Budget;
use crate::store::{ExperienceDoc, ExportSink, ListQuery, StoreError};
use axum::extract::{Request, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde_json::json;
use std::time::Duration;

/// `domain` (a fingerprint or a domain name), `limit` (1–500, 50), `cursor`.
#[utoipa::path(
    get, path = "/api/precedents", operation_id = "list_precedents", tag = "experience",
    params(
        ("domain" = Option<String>, Query, description = "A domain fingerprint, or a domain name"),
        ("limit" = Option<u32>, Query, minimum = 1, maximum = 500, description = "Page size (default 50)"),
        ("cursor" = Option<String>, Query, description = "The `next_cursor` of the page before"),
    ),
    responses(
        (status = 200, description = "A page of precedents in id order", body = PrecedentList,
            links(
                ("first" = (operation_id = "get_precedent", parameters(("id" = "$response.body#/precedents/0/id")))),
                ("delete_first" = (operation_id = "delete_precedent", parameters(("id" = "$response.body#/precedents/0/id")))),
            )),
        (status = 422, description = "A parameter is out of range (`details.path` names it)", body = ErrorBody),
    )
)]
pub async fn list(State(s): State<AppState>, Params(q): Params) -> Result<Response, ApiError> {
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
    Ok(axum::Json(page).into_response())
}

/// A precedent: its conditions, effects, columns and counters, and the plans that used it.
#[utoipa::path(
    get, path = "/api/precedents/{id}", operation_id = "get_precedent", tag = "experience",
    params(PrecedentId),
    responses(
        (status = 200, description = "The precedent", body = PrecedentDetail),
        (status = 404, description = "No such precedent", body = ErrorBody),
    )
)]
pub async fn get_one(State(s): State<AppState>, PrecedentId(id): PrecedentId) -> Result<Response, ApiError> {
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

/// Removes a precedent from the experience base.
#[utoipa::path(
    delete, path = "/api/precedents/{id}", operation_id = "delete_precedent", tag = "experience",
    params(PrecedentId),
    security((), ("bearer" = [])),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such precedent", body = ErrorBody),
    )
)]
pub async fn delete(State(s): State<AppState>, PrecedentId(id): PrecedentId) -> Result<Response, ApiError> {
    if s.service.store().delete_precedent(&id).await? {
        Ok(StatusCode::NO_CONTENT.into_response())
    } else {
        Err(ApiError::NotFound(format!("no precedent '{id}'")))
    }
}

/// The whole base in the export format (docs/experience-format.md); `plans=false` leaves the
/// plans out.
#[utoipa::path(
    get, path = "/api/experience/export", operation_id = "export_experience", tag = "experience",
    params(
        ("plans" = Option<String>, Query, description = "`false` or `0` leaves the plans out"),
    ),
    responses(
        (status = 200, description = "The experience base in the export format", body = ExperienceDocument<Precedent>),
    )
)]
pub async fn export(State(s): State<AppState>, Params(q): Params) -> Result<Response, ApiError> {
    let with_plans = !matches!(q.get("plans").map(String::as_str), Some("false" | "0"));
    // One export at a time: each holds a read transaction and a pooled connection while its
    // reader drains it.
    let permit = s
        .inner
        .exports
        .clone()
        .acquire_owned()
        .await
        .expect("the export gate is never closed");
    let (tx, mut rx) = tokio::sync::mpsc::channel::<std::io::Result<Vec<u8>>>(EXPORT_QUEUE);
    let store = s.service.store().clone();
    tokio::spawn(async move {
        let _one = permit;
        let mut sink = ResponseSink {
            tx: tx.clone(),
            deadline: tokio::time::Instant::now() + EXPORT_LIMIT,
        };
        if let Err(e) = store.export_to(with_plans, &mut sink).await {
            match e {
                StoreError::Export(why) => tracing::info!(error = %why, "export stopped"),
                e => {
                    let id = crate::service::error_id();
                    tracing::error!(error_id = %id, error = %e, "export failed");
                    // An error instead of the end of the body: the client sees a cut-off
                    // answer, never a short document that reads as whole.
                    let _ = tx
                        .send(Err(std::io::Error::other(format!("export failed (error {id})"))))
                        .await;
                }
            }
        }
    });
    // The first chunk decides the status: a base that cannot be read is an error answer.
    let first = match rx.recv().await {
        Some(Ok(chunk)) => chunk,
        Some(Err(e)) => return Err(ApiError::Internal(e.to_string())),
        None => return Err(ApiError::Internal("the export ended before its first byte".into())),
    };
    let rest = tokio_stream::wrappers::ReceiverStream::new(rx);
    let stream = futures_util::StreamExt::chain(futures_util::stream::iter([Ok(first)]), rest);
    Ok((
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        axum::body::Body::from_stream(stream),
    )
        .into_response())
}

/// Chunks of an export waiting for the client, at most.
const EXPORT_QUEUE: usize = 4;
/// How long the client may leave a chunk unread before the export is dropped.
const EXPORT_IDLE: Duration = Duration::from_secs(30);
/// How long one export may take, at most: its read transaction is open all that time.
const EXPORT_LIMIT: Duration = Duration::from_secs(600);

/// Hands an export's chunks to the response body, and stops the export when the client
/// reads too slowly or has gone.
struct ResponseSink {
    tx: tokio::sync::mpsc::Sender<std::io::Result<Vec<u8>>>,
    deadline: tokio::time::Instant,
}

impl ExportSink for ResponseSink {
    async fn send(&mut self, chunk: Vec<u8>) -> std::io::Result<()> {
        let by = self.deadline.min(tokio::time::Instant::now() + EXPORT_IDLE);
        match tokio::time::timeout_at(by, self.tx.send(Ok(chunk))).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(_)) => Err(std::io::Error::new(
                std::io::ErrorKind::BrokenPipe,
                "the client has gone",
            )),
            Err(_) => Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                "the client did not read the export in time",
            )),
        }
    }
}

/// Adds an exported base to this one: new precedents inserted, known ones' counters added.
#[utoipa::path(
    post, path = "/api/experience/import", operation_id = "import_experience", tag = "experience",
    request_body = ExperienceDocument<ImportPrecedent>,
    security((), ("bearer" = [])),
    responses(
        (status = 200, description = "What the import did", body = ImportResult),
        (status = 422, description = "Not an export document (the message starts with the JSON path of the fault)", body = ErrorBody),
        (status = 503, description = "The memory budget cannot take the document now, or the server is stopping", body = ErrorBody,
            headers(("Retry-After" = u64, description = "Seconds to wait before trying again"))),
    )
)]
pub async fn import(State(s): State<AppState>, req: Request) -> Result<Response, ApiError> {
    let bytes = body(req, &s).await?;
    // Read like a posted task: its share of the memory budget first (503 when it does not
    // fit), then on a parsing slot off the async threads. Checking the imported plans runs
    // the validator, bounded by most of the request's time (a plan not checked in time is
    // kept `unverified`).
    let _admission = s.service.admit(bytes.len())?;
    // Three quarters of the request's time for reading and checking, the rest for the store.
    let limit = s.cfg.request_timeout - s.cfg.request_timeout / 4;
    let doc = {
        let _slot = s.service.parse_slot().await;
        tokio::task::spawn_blocking(move || -> Result<ExperienceDoc, ApiError> {
            let text =
                std::str::from_utf8(&bytes).map_err(|_| ApiError::MalformedJson("the body is not UTF-8".into()))?;
            serde_json::from_str::<serde::de::IgnoredAny>(text).map_err(|e| ApiError::MalformedJson(e.to_string()))?;
            let budget = Budget::new(Some(limit), None, None);
            ExperienceDoc::parse_in(text, &budget).map_err(|e| ApiError::Unprocessable(e.to_string()))
        })
        .await
        .map_err(|e| ApiError::Internal(format!("reading an import: {e}")))??
    };
    let r = s.service.store().import(&doc).await?;
    Ok(axum::Json(ImportResult {
        imported: r.imported as u64,
        merged: r.merged as u64,
        plans_added: r.plans_added as u64,
        plans_present: r.plans_present as u64,
        rekeyed: doc.rekeyed.len() as u64,
    })
    .into_response())
}
