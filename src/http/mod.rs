//! The HTTP JSON API (axum): `app(state)` builds the router, `serve` runs it on a listener
//! until a shutdown signal. Handlers are thin: the service plans, the store keeps.

mod cache;
mod error;
mod extract;
mod feedback;
mod guard;
mod meta;
pub mod openapi;
mod plans;
mod precedents;
pub mod schema;
pub mod server;
mod tasks;
mod validate;
mod views;
mod web;

pub use error::ApiError;
pub use guard::HostPolicy;
pub use server::ConnLimits;

use crate::service::Service;
use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::http::{HeaderName, HeaderValue, Method, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use rustc_hash::FxHashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::request_id::{MakeRequestId, PropagateRequestIdLayer, RequestId, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

/// Settings of the HTTP layer.
#[derive(Clone, Debug)]
pub struct HttpConfig {
    /// Largest request body, in bytes.
    pub body_limit: usize,
    /// Write routes need `Authorization: Bearer <token>` when set.
    pub api_token: Option<String>,
    /// Time limit of the routes that do not plan (and of reading any request body).
    pub request_timeout: Duration,
    /// The `Host` names served (others: 421).
    pub allowed_hosts: HostPolicy,
    /// Header-read timeout and connection cap.
    pub conns: ConnLimits,
}

impl Default for HttpConfig {
    fn default() -> Self {
        HttpConfig {
            body_limit: 2 * 1024 * 1024,
            api_token: None,
            request_timeout: Duration::from_secs(10),
            allowed_hosts: HostPolicy::Any,
            conns: ConnLimits::default(),
        }
    }
}

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    pub service: Service,
    pub cfg: Arc<HttpConfig>,
    pub(crate) inner: Arc<Shared>,
}

pub(crate) struct Shared {
    pub started: Option<Instant>,
    /// Requests by (method, route, status).
    pub requests: Mutex<FxHashMap<(Method, String, u16), u64>>,
    pub next_request_id: AtomicU64,
    /// Finished plans' response bodies by id: a finished plan never changes (it can only be
    /// deleted, which removes it here).
    pub finished: Mutex<cache::BodyCache>,
    /// Built `GET /api/plans/{id}/map` bodies by id: a plan's task never changes.
    pub maps: Mutex<cache::BodyCache>,
    /// Map builds running at once, at most (each parses a whole task on a blocking thread).
    pub map_builds: tokio::sync::Semaphore,
    /// Exports running at once, at most: each holds a read transaction and one of the
    /// store's few pooled connections while its client reads it.
    pub exports: std::sync::Arc<tokio::sync::Semaphore>,
}

/// Map bodies kept, at most (and their bytes).
pub(crate) const MAP_CACHE: usize = 256;
pub(crate) const MAP_CACHE_BYTES: usize = 128 << 20;
/// Map builds at once, at most.
pub(crate) const MAP_BUILDS: usize = 2;

/// Finished plans kept in memory for `GET /api/plans/{id}`, at most.
pub(crate) const FINISHED_CACHE: usize = 4096;

impl Default for Shared {
    fn default() -> Self {
        Shared {
            started: None,
            requests: Default::default(),
            next_request_id: Default::default(),
            finished: Mutex::new(cache::BodyCache::new(FINISHED_CACHE)),
            maps: Mutex::new(cache::BodyCache::with_bytes(MAP_CACHE, MAP_CACHE_BYTES)),
            map_builds: tokio::sync::Semaphore::new(MAP_BUILDS),
            exports: std::sync::Arc::new(tokio::sync::Semaphore::new(1)),
        }
    }
}

impl AppState {
    pub fn new(service: Service, cfg: HttpConfig) -> Self {
        AppState {
            service,
            cfg: Arc::new(cfg),
            inner: Arc::new(Shared {
                started: Some(Instant::now()),
                ..Default::default()
            }),
        }
    }
}

/// The router of the whole API, with its limits and logging.
pub fn app(state: AppState) -> Router {
    let timed = Router::new()
        .route("/api/plans", get(plans::list))
        .route("/api/plans/{id}", get(plans::get_plan).delete(plans::delete))
        .route("/api/plans/{id}/cancel", post(plans::cancel))
        .route("/api/plans/{id}/feedback", post(feedback::create))
        .route("/api/plans/{id}/map", get(views::map))
        .route("/api/plans/{id}/precedents", get(views::left_precedents))
        .route("/api/precedents", get(precedents::list))
        .route(
            "/api/precedents/{id}",
            get(precedents::get_one).delete(precedents::delete),
        )
        .route("/api/experience/export", get(precedents::export))
        .route("/api/experience/import", post(precedents::import))
        .route("/api/validate", post(validate::validate))
        .route("/api/health", get(meta::health))
        .route("/metrics", get(meta::metrics))
        .route("/api/openapi.json", get(meta::openapi))
        .merge(web::routes())
        .layer(middleware::from_fn_with_state(state.clone(), time_limit));
    // Planning routes wait on their own bounds (`wait_ms`, the event stream's life).
    let planning = Router::new()
        .route("/api/tasks", post(tasks::create))
        .route("/api/plans/{id}/events", get(plans::events));
    let routes = Router::new()
        .merge(timed)
        .merge(planning)
        .fallback(meta::not_found)
        .method_not_allowed_fallback(meta::method_not_allowed)
        .layer(middleware::from_fn_with_state(state.clone(), authorize))
        .layer(middleware::from_fn_with_state(state.clone(), guard::check))
        .layer(DefaultBodyLimit::max(state.cfg.body_limit));
    observed(routes, &state).with_state(state)
}

/// Request ids, the request log and panics, from tower-http. Outermost first: the id is
/// set before the log's span reads it; a panic in a handler becomes the API's JSON 500
/// inside the request counter, so `/metrics` counts it.
fn observed(router: Router<AppState>, state: &AppState) -> Router<AppState> {
    let ids = RequestIds(state.inner.clone());
    router
        .layer(CatchPanicLayer::custom(panicked))
        .layer(middleware::from_fn_with_state(state.clone(), count))
        .layer(PropagateRequestIdLayer::new(REQUEST_ID))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_request(())
                .on_response(log_response)
                .on_failure(()),
        )
        .layer(SetRequestIdLayer::new(REQUEST_ID, ids))
        .layer(middleware::map_request(drop_unusable_request_id))
}

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// A client's `x-request-id` is kept when it is 1 to 128 bytes of visible text; otherwise the
/// server makes one (a request id ends up in every log line of its request).
async fn drop_unusable_request_id(mut req: Request) -> Request {
    let usable = req
        .headers()
        .get(&REQUEST_ID)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| !v.is_empty() && v.len() <= 128);
    if !usable {
        req.headers_mut().remove(&REQUEST_ID);
    }
    req
}

/// New request ids: a counter, in hex.
#[derive(Clone)]
struct RequestIds(Arc<Shared>);

impl MakeRequestId for RequestIds {
    fn make_request_id<B>(&mut self, _: &axum::http::Request<B>) -> Option<RequestId> {
        let n = self.0.next_request_id.fetch_add(1, Ordering::Relaxed);
        HeaderValue::from_str(&format!("{n:x}")).ok().map(RequestId::new)
    }
}

fn request_span(req: &Request) -> tracing::Span {
    let id = req
        .headers()
        .get(&REQUEST_ID)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    tracing::info_span!("request", request_id = %id, method = %req.method(), path = %req.uri().path())
}

fn log_response(res: &Response, latency: Duration, _: &tracing::Span) {
    let ms = latency.as_secs_f64() * 1000.0;
    tracing::info!(
        status = res.status().as_u16(),
        latency_ms = format_args!("{ms:.2}"),
        "answered"
    );
}

/// A handler's panic is a bug: the client gets the API's 500 with an error id, the log the
/// panic's message.
fn panicked(err: Box<dyn std::any::Any + Send + 'static>) -> Response {
    let message = err
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| err.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string());
    ApiError::Internal(format!("a handler panicked: {message}")).into_response()
}

/// Counts each request by method, route and status for `/metrics`.
async fn count(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let method = req.method().clone();
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_string(), |m| m.as_str().to_string());
    let res = next.run(req).await;
    let status = res.status().as_u16();
    *s.inner
        .requests
        .lock()
        .expect("request counts")
        .entry((method, route, status))
        .or_default() += 1;
    res
}

/// With an API token, every route that writes (any method but GET, HEAD and OPTIONS) needs
/// `Authorization: Bearer <token>`.
async fn authorize(State(s): State<AppState>, req: Request, next: Next) -> Response {
    if let Some(token) = &s.cfg.api_token
        && !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS)
    {
        let given = req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(str::trim);
        if !given.is_some_and(|g| constant_time_eq(g.as_bytes(), token.as_bytes())) {
            return ApiError::Unauthorized.into_response();
        }
    }
    next.run(req).await
}

/// Compares without stopping at the first difference (the token's length is not secret).
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The request time limit of the routes that do not plan. Not tower-http's `TimeoutLayer`:
/// that one answers with an empty body, and every error here is the API's JSON error.
async fn time_limit(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let limit = s.cfg.request_timeout;
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(r) => r,
        Err(_) => ApiError::Timeout(limit.as_millis() as u64).into_response(),
    }
}

/// Serves `app` on `listener` until `shutdown` resolves, then lets the service finish or
/// cancel its running plans (within its grace period).
pub async fn serve(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let service = state.service.clone();
    let limits = state.cfg.conns;
    let router = app(state);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let stopping = service.clone();
    tokio::spawn(async move {
        shutdown.await;
        tracing::info!("shutting down: no new tasks; running plans get the grace period");
        let _ = stop_tx.send(true);
        stopping.shutdown().await;
    });
    // Open connections get the grace period and a little more to finish their requests.
    let drain = service.config().grace + Duration::from_secs(5);
    server::run(listener, router, limits, stop_rx, drain).await;
    // Open event streams end when their plans do; make sure the service is done too.
    service.shutdown().await;
    Ok(())
}

/// Resolves on SIGINT or SIGTERM.
pub fn shutdown_signal() -> impl std::future::Future<Output = ()> + Send + 'static {
    // The handlers are installed now, before the server answers anything: a signal that
    // comes while it starts stops it cleanly instead of killing it.
    #[cfg(unix)]
    {
        use tokio::signal::unix::{Signal, SignalKind, signal};
        let term = signal(SignalKind::terminate()).ok();
        let int = signal(SignalKind::interrupt()).ok();
        async move {
            async fn wait(s: Option<Signal>) {
                match s {
                    Some(mut s) => {
                        s.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            }
            tokio::select! {
                _ = wait(term) => {},
                _ = wait(int) => {},
            }
        }
    }
    #[cfg(not(unix))]
    async {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::Config;
    use crate::store::Store;
    use axum::body::Body;
    use serde_json::Value;
    use tower::ServiceExt;

    async fn state(dir: &tempfile::TempDir) -> AppState {
        let url = format!("sqlite://{}", dir.path().join("h.db").display());
        let store = Store::open(&url).await.expect("store");
        let service = Service::start(store, tokio::runtime::Handle::current(), Config::default())
            .await
            .expect("service");
        AppState::new(service, HttpConfig::default())
    }

    async fn call(router: Router, req: axum::http::Request<Body>) -> (Response, Value) {
        let res = router.oneshot(req).await.expect("infallible");
        let (parts, body) = res.into_parts();
        let bytes = axum::body::to_bytes(body, 1 << 20).await.expect("body");
        let json = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        (Response::from_parts(parts, Body::empty()), json)
    }

    /// A panicking handler answers the API's 500 with an error id, keeps the request id, and
    /// is counted; the server goes on.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_panicking_handler_answers_the_json_500() {
        let dir = tempfile::tempdir().unwrap();
        let state = state(&dir).await;
        async fn boom() -> &'static str {
            panic!("boom")
        }
        let boom = Router::new().route("/boom", get(boom));
        let router = observed(boom, &state).with_state(state.clone());
        let req = axum::http::Request::get("/boom")
            .header("x-request-id", "ask-7")
            .body(Body::empty())
            .unwrap();
        let (res, body) = call(router.clone(), req).await;
        assert_eq!(res.status(), 500);
        assert_eq!(res.headers()["x-request-id"], "ask-7");
        assert_eq!(body["error"]["code"], "internal");
        assert!(body["error"]["details"]["error_id"].is_string(), "{body}");
        assert!(
            !body.to_string().contains("boom"),
            "the panic's message is logged, not sent"
        );
        let counted = state.inner.requests.lock().unwrap().clone();
        assert_eq!(counted.get(&(Method::GET, "/boom".to_string(), 500)), Some(&1));
    }

    /// A client's request id is echoed when usable; an empty or over-long one is replaced.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn request_ids_are_echoed_or_made() {
        let dir = tempfile::tempdir().unwrap();
        let state = state(&dir).await;
        let router = app(state);
        let long = "x".repeat(129);
        for (given, echoed) in [
            (Some("abc"), true),
            (Some(""), false),
            (Some(long.as_str()), false),
            (None, false),
        ] {
            let mut req = axum::http::Request::get("/api/health");
            if let Some(g) = given {
                req = req.header("x-request-id", g);
            }
            let (res, _) = call(router.clone(), req.body(Body::empty()).unwrap()).await;
            assert_eq!(res.status(), 200);
            let id = res.headers()["x-request-id"].to_str().unwrap().to_string();
            assert!(!id.is_empty() && id.len() <= 128, "{given:?} -> {id}");
            assert_eq!(given == Some(id.as_str()), echoed, "{given:?} -> {id}");
        }
    }
}
