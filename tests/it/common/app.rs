//! The API in-process: `hiermap::http::app(state)` on a service over a temporary SQLite
//! file, called through `tower::ServiceExt::oneshot` — no process, no socket. The same
//! [`Api`] as the real server's, so a test reads the same either way; what needs the real
//! binary (its flags, signals, restarts, the socket's limits) uses [`super::server::Server`].

use super::server::{Api, Response};
use axum::body::Body;
use hiermap::http::{AppState, HttpConfig};
use hiermap::service::{Config, Service};
use hiermap::store::Store;
use tower::ServiceExt;

/// Bodies read, at most (the largest answer a test reads is an export).
const BODY_LIMIT: usize = 256 << 20;

pub struct App {
    rt: tokio::runtime::Runtime,
    router: axum::Router,
    pub state: AppState,
    _dir: tempfile::TempDir,
}

impl App {
    /// The API with the service's and the HTTP layer's defaults.
    pub fn new() -> App {
        App::with(Config::default(), HttpConfig::default())
    }

    /// The API with the defaults as `set` changes them.
    pub fn configured(set: impl FnOnce(&mut Config, &mut HttpConfig)) -> App {
        let (mut cfg, mut http) = (Config::default(), HttpConfig::default());
        set(&mut cfg, &mut http);
        App::with(cfg, http)
    }

    /// The API with these settings.
    pub fn with(cfg: Config, http: HttpConfig) -> App {
        let dir = tempfile::tempdir().expect("a temporary directory");
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("a runtime");
        let url = super::base_url(&dir.path().join("hiermap.db"));
        let state = rt.block_on(async {
            let store = Store::open(&url).await.expect("the store opens");
            let service = Service::start(store, tokio::runtime::Handle::current(), cfg)
                .await
                .expect("the service starts");
            AppState::new(service, http)
        });
        App {
            router: hiermap::http::app(state.clone()),
            rt,
            state,
            _dir: dir,
        }
    }
}

impl Api for App {
    fn request(&self, method: &str, path: &str, headers: &[(&str, &str)], body: Option<&[u8]>) -> Response {
        let mut req = axum::http::Request::builder().method(method).uri(path);
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        let req = req
            .body(body.map_or_else(Body::empty, |b| Body::from(b.to_vec())))
            .unwrap_or_else(|e| panic!("{method} {path}: {e}"));
        self.rt.block_on(async {
            let res = self.router.clone().oneshot(req).await.expect("the router answers");
            let status = res.status().as_u16();
            let headers = res
                .headers()
                .iter()
                .map(|(k, v)| {
                    (
                        k.as_str().to_string(),
                        String::from_utf8_lossy(v.as_bytes()).into_owned(),
                    )
                })
                .collect();
            let body = axum::body::to_bytes(res.into_body(), BODY_LIMIT)
                .await
                .unwrap_or_else(|e| panic!("{method} {path}: reading the body: {e}"))
                .to_vec();
            Response { status, headers, body }
        })
    }
}

impl Drop for App {
    fn drop(&mut self) {
        // Running plans are cancelled and the store closed before the runtime goes.
        let service = self.state.service.clone();
        self.rt.block_on(service.shutdown());
    }
}
