//! `hiermap serve`: the HTTP API on an experience base (also what `hiermap` alone runs).

use crate::http::{self, AppState, HttpConfig};
use crate::service::{Config, Service};
use crate::store::Store;
use clap::Args;
use std::time::Duration;

#[derive(Args, Clone, Debug)]
pub struct ServeArgs {
    /// Address to listen on (loopback unless told otherwise).
    #[arg(long, env = "HIERMAP_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// The experience base (SQLite URL; the file is created if missing).
    #[arg(long, env = "HIERMAP_DB", default_value = crate::store::DEFAULT_URL)]
    pub db: String,
    /// Planning threads (default: one per core).
    #[arg(long, env = "HIERMAP_WORKERS")]
    pub workers: Option<usize>,
    /// Write routes need `Authorization: Bearer <token>`.
    #[arg(long, env = "HIERMAP_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,
    /// Tasks waiting for a planning thread, at most (then 503 with Retry-After).
    #[arg(long, env = "HIERMAP_QUEUE", default_value_t = 1024)]
    pub queue: usize,
    /// Largest request body, in bytes.
    #[arg(long, env = "HIERMAP_BODY_LIMIT", default_value_t = 2 * 1024 * 1024)]
    pub body_limit: usize,
    /// Largest `time_limit_ms` a task may ask for.
    #[arg(long, env = "HIERMAP_MAX_TIME_LIMIT_MS", default_value_t = 120_000)]
    pub max_time_limit_ms: u64,
    /// Seconds running plans get to finish when the server stops.
    #[arg(long, env = "HIERMAP_GRACE_S", default_value_t = 10)]
    pub grace_s: u64,
}

impl Default for ServeArgs {
    fn default() -> Self {
        use clap::Parser;
        #[derive(Parser)]
        struct Only {
            #[command(flatten)]
            args: ServeArgs,
        }
        Only::parse_from(["hiermap"]).args
    }
}

pub fn run(args: ServeArgs) -> i32 {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("HIERMAP_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
    let rt = match tokio::runtime::Builder::new_multi_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("hiermap serve: cannot start the runtime: {e}");
            return 1;
        }
    };
    match rt.block_on(serve(args)) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("hiermap serve: {e}");
            1
        }
    }
}

async fn serve(args: ServeArgs) -> Result<(), String> {
    let store = Store::open(&args.db).await.map_err(|e| e.to_string())?;
    let mut cfg = Config {
        queue: args.queue.max(1),
        max_time_limit: Duration::from_millis(args.max_time_limit_ms.max(1)),
        grace: Duration::from_secs(args.grace_s),
        ..Config::default()
    };
    if let Some(w) = args.workers {
        cfg.workers = w.max(1);
    }
    cfg.default_time_limit = cfg.default_time_limit.min(cfg.max_time_limit);
    let service = Service::start(store, tokio::runtime::Handle::current(), cfg)
        .await
        .map_err(|e| e.to_string())?;
    let listener = tokio::net::TcpListener::bind(&args.addr)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.addr))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    tracing::info!(addr = %local, db = %args.db, workers = service.config().workers, "hiermap serving");
    // The address on stdout, for scripts and tests that bind port 0.
    println!("hiermap listening on http://{local}");
    let state = AppState::new(
        service,
        HttpConfig {
            body_limit: args.body_limit,
            api_token: args.api_token.filter(|t| !t.is_empty()),
            ..HttpConfig::default()
        },
    );
    http::serve(listener, state, http::shutdown_signal())
        .await
        .map_err(|e| e.to_string())
}
