//! The web page, embedded in the binary (no build step, nothing fetched at run time): one
//! HTML document for every page (the script reads the path), its modules and style, and the
//! example tasks of `api/examples/` for the submit form.

use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;

const INDEX: &str = include_str!("../../web/index.html");
const APP_JS: &str = include_str!("../../web/app.js");
const MAP_JS: &str = include_str!("../../web/map.js");
const STYLE: &str = include_str!("../../web/style.css");
const EXAMPLES: [(&str, &str); 3] = [
    ("blocks", include_str!("../../api/examples/blocks.json")),
    ("spatial", include_str!("../../api/examples/spatial.json")),
    ("multi-agent", include_str!("../../api/examples/multi-agent.json")),
];

/// Scripts, styles and data from this server only; no inline script, no framing.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                   connect-src 'self'; object-src 'none'; base-uri 'none'; frame-ancestors 'none'";

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, HeaderValue::from_static(content_type)),
            // Embedded in this binary: a client revalidates, so a new server's page is seen.
            (header::CACHE_CONTROL, HeaderValue::from_static("no-cache")),
            (header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff")),
        ],
        body,
    )
        .into_response()
}

async fn page() -> Response {
    let mut r = asset("text/html; charset=utf-8", INDEX);
    r.headers_mut()
        .insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CSP));
    r
}

async fn example(Path(file): Path<String>) -> Response {
    let name = file.strip_suffix(".json").unwrap_or("");
    match EXAMPLES.iter().find(|(n, _)| *n == name) {
        Some((_, body)) => asset("application/json", body),
        None => super::ApiError::NotFound(format!("no example {file}")).into_response(),
    }
}

/// The page's routes (merged into the API's router, outside its `/api` paths).
pub(super) fn routes<S: Clone + Send + Sync + 'static>() -> Router<S> {
    Router::new()
        .route("/", get(page))
        .route("/plans/{id}", get(page))
        .route("/precedents", get(page))
        .route("/precedents/{id}", get(page))
        .route("/submit", get(page))
        .route(
            "/assets/app.js",
            get(|| async { asset("text/javascript; charset=utf-8", APP_JS) }),
        )
        .route(
            "/assets/map.js",
            get(|| async { asset("text/javascript; charset=utf-8", MAP_JS) }),
        )
        .route(
            "/assets/style.css",
            get(|| async { asset("text/css; charset=utf-8", STYLE) }),
        )
        .route("/assets/examples/{file}", get(example))
}
