//! Health, Prometheus metrics, the OpenAPI document, and the JSON answers of unknown routes.

use super::{ApiError, AppState};
use crate::service::{PLANNING_BUCKETS, Status};
use axum::extract::State;
use axum::http::{StatusCode, Uri, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use std::fmt::Write;
use std::sync::atomic::Ordering;
use utoipa::ToSchema;

#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum HealthStatus {
    Ok,
    Stopping,
}

/// What `GET /api/health` answers.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Health {
    pub status: HealthStatus,
    pub version: String,
    pub uptime_s: f64,
    pub queue: QueueLoad,
    pub workers: u64,
}

#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct QueueLoad {
    pub waiting: u64,
    pub running: u64,
    pub capacity: u64,
}

#[utoipa::path(
    get, path = "/api/health", operation_id = "health", tag = "meta",
    responses(
        (status = 200, description = "Serving", body = Health),
        (status = 503, description = "Stopping (the body still says how)", body = Health),
    )
)]
pub async fn health(State(s): State<AppState>) -> Response {
    let (waiting, running) = s.service.load();
    let stopping = s.service.is_stopping();
    let body = Health {
        status: if stopping {
            HealthStatus::Stopping
        } else {
            HealthStatus::Ok
        },
        version: env!("CARGO_PKG_VERSION").to_string(),
        uptime_s: s.inner.started.map_or(0.0, |t| t.elapsed().as_secs_f64()),
        queue: QueueLoad {
            waiting: waiting as u64,
            running: running as u64,
            capacity: s.service.config().queue as u64,
        },
        workers: s.service.config().workers as u64,
    };
    let code = if stopping {
        StatusCode::SERVICE_UNAVAILABLE
    } else {
        StatusCode::OK
    };
    (code, axum::Json(body)).into_response()
}

#[utoipa::path(
    get, path = "/metrics", operation_id = "metrics", tag = "meta",
    responses(
        (status = 200, description = "Prometheus text exposition (version 0.0.4)", content_type = "text/plain", body = String),
    )
)]
/// Prometheus text: requests by route and status, planning time, precedent reuse, queue.
pub async fn metrics(State(s): State<AppState>) -> Response {
    let mut out = String::new();
    /// A metric's HELP and TYPE lines.
    fn head(out: &mut String, name: &str, kind: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}");
        let _ = writeln!(out, "# TYPE {name} {kind}");
    }
    head(
        &mut out,
        "hiermap_http_requests_total",
        "counter",
        "HTTP requests by method, route and status.",
    );
    let mut rows: Vec<_> = s
        .inner
        .requests
        .lock()
        .expect("request counts")
        .iter()
        .map(|((m, r, c), n)| (m.to_string(), r.clone(), *c, *n))
        .collect();
    rows.sort();
    for (m, r, c, n) in rows {
        let _ = writeln!(
            out,
            "hiermap_http_requests_total{{method=\"{m}\",route=\"{}\",status=\"{c}\"}} {n}",
            r.replace('\\', "\\\\").replace('"', "\\\"")
        );
    }
    let m = s.service.metrics();
    head(&mut out, "hiermap_plans_total", "counter", "Plans finished, by status.");
    for (k, st) in Status::ALL.iter().enumerate() {
        let n = m.finished[k].load(Ordering::Relaxed);
        let _ = writeln!(out, "hiermap_plans_total{{status=\"{}\"}} {n}", st.name());
    }
    head(
        &mut out,
        "hiermap_precedent_hits_total",
        "counter",
        "Plans that reused a precedent.",
    );
    let _ = writeln!(out, "hiermap_precedent_hits_total {}", m.reused.load(Ordering::Relaxed));
    head(
        &mut out,
        "hiermap_planning_ms",
        "histogram",
        "Planning time of finished plans (stats.planning_ms).",
    );
    for (k, b) in PLANNING_BUCKETS.iter().enumerate() {
        let n = m.planning_ms_buckets[k].load(Ordering::Relaxed);
        let _ = writeln!(out, "hiermap_planning_ms_bucket{{le=\"{b}\"}} {n}");
    }
    let count = m.planning_ms_count.load(Ordering::Relaxed);
    let _ = writeln!(out, "hiermap_planning_ms_bucket{{le=\"+Inf\"}} {count}");
    let sum = m.planning_us_sum.load(Ordering::Relaxed) as f64 / 1000.0;
    let _ = writeln!(out, "hiermap_planning_ms_sum {sum}");
    let _ = writeln!(out, "hiermap_planning_ms_count {count}");
    let (waiting, running) = s.service.load();
    head(
        &mut out,
        "hiermap_queue_depth",
        "gauge",
        "Tasks waiting for a planning thread.",
    );
    let _ = writeln!(out, "hiermap_queue_depth {waiting}");
    head(&mut out, "hiermap_plans_running", "gauge", "Plans being planned now.");
    let _ = writeln!(out, "hiermap_plans_running {running}");
    (
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4; charset=utf-8")],
        out,
    )
        .into_response()
}

#[utoipa::path(
    get, path = "/api/openapi.json", operation_id = "openapi", tag = "meta",
    responses(
        (status = 200, description = "This document (OpenAPI 3.1)", body = Object),
    )
)]
pub async fn openapi() -> Response {
    (
        [(header::CONTENT_TYPE, "application/json")],
        super::openapi::document_bytes(),
    )
        .into_response()
}

pub async fn not_found(uri: Uri) -> ApiError {
    ApiError::NotFound(format!("no route {}", uri.path()))
}

pub async fn method_not_allowed(uri: Uri) -> ApiError {
    ApiError::MethodNotAllowed(uri.path().to_string())
}
