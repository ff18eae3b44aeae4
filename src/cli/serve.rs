//! `hiermap serve`: the HTTP API on an experience base (also what `hiermap` alone runs).

use crate::http::{self, AppState, ConnLimits, HostPolicy, HttpConfig};
use crate::service::{Config, Service};
use crate::store::{Retention, Store};
use clap::Args;
use std::time::Duration;

#[derive(Args, Clone, Debug)]
pub struct ServeArgs {
    /// Address to listen on (loopback unless told otherwise).
    #[arg(long, env = "HIERMAP_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// The experience base: a SQLite URL (the file is created if missing) or a PostgreSQL
    /// one, `postgres://USER[:PASS]@HOST[:PORT]/DB` (the database must exist; its schema is
    /// built when it is empty). Servers on one PostgreSQL database share their experience.
    #[arg(long, env = "HIERMAP_DB", hide_env_values = true, default_value = crate::store::DEFAULT_URL)]
    pub db: String,
    /// Planning threads (default: one per core; 1 to 1024).
    #[arg(long, env = "HIERMAP_WORKERS", value_parser = clap::value_parser!(u64).range(1..=1024))]
    pub workers: Option<u64>,
    /// Write routes need `Authorization: Bearer <token>` (an empty token is refused).
    #[arg(long, env = "HIERMAP_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,
    /// Tasks waiting for a planning thread, at most (then 503 with Retry-After; 1 to 1000000).
    #[arg(long, env = "HIERMAP_QUEUE", default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub queue: u64,
    /// Largest request body, in bytes (1 KiB to 1 GiB).
    #[arg(long, env = "HIERMAP_BODY_LIMIT", default_value_t = 2 * 1024 * 1024,
          value_parser = clap::value_parser!(u64).range(1024..=1 << 30))]
    pub body_limit: u64,
    /// Largest `time_limit_ms` a task may ask for (1 to 86400000, a day).
    #[arg(long, env = "HIERMAP_MAX_TIME_LIMIT_MS", default_value_t = 120_000,
          value_parser = clap::value_parser!(u64).range(1..=86_400_000))]
    pub max_time_limit_ms: u64,
    /// Seconds running plans get to finish when the server stops (0 to 3600).
    #[arg(long, env = "HIERMAP_GRACE_S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(0..=3600))]
    pub grace_s: u64,
    /// Memory, in MB, for tasks: half for those being read, queued and running (estimated
    /// from their size; past it 503 with Retry-After), half for the planning runs (each
    /// thread's share, at most 512 MB a run). Default a quarter of the machine's memory, at
    /// most 768; 16 to 1048576.
    #[arg(long, env = "HIERMAP_MEMORY_BUDGET_MB", value_parser = clap::value_parser!(u64).range(16..=1 << 20))]
    pub memory_budget_mb: Option<u64>,
    /// Host names served besides the loopback ones (comma-separated; `name` for any port or
    /// `name:port`). A server bound to a loopback address answers only to localhost,
    /// 127.0.0.1 and [::1] with its port, and these; one bound to another address (0.0.0.0)
    /// answers to any name unless these are given. Other names: 421.
    #[arg(long, env = "HIERMAP_ALLOWED_HOSTS", value_delimiter = ',')]
    pub allowed_hosts: Vec<String>,
    /// Seconds a client has to send a request's head (from connecting, or from the end of its
    /// previous answer on a kept-alive connection) before it is closed (1 to 3600).
    #[arg(long, env = "HIERMAP_HEADER_TIMEOUT_S", default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=3600))]
    pub header_timeout_s: u64,
    /// Open connections at most (the oldest idle one is closed to make room; default 4096,
    /// and at most half the open-file limit; 16 to 1000000).
    #[arg(long, env = "HIERMAP_MAX_CONNECTIONS", value_parser = clap::value_parser!(u64).range(16..=1_000_000))]
    pub max_connections: Option<u64>,
    /// Seconds a server's heartbeat holds in the base: a server silent for longer counts as
    /// dead and a live one marks its unfinished plans interrupted (2 to 3600).
    #[arg(long, env = "HIERMAP_LEASE_S", default_value_t = 20, value_parser = clap::value_parser!(u64).range(2..=3600))]
    pub lease_s: u64,
    /// Finished plans are removed once posted this many days ago (1 to 36500; default: kept).
    /// Precedents stay (see `hiermap experience prune`), and so do plans with feedback.
    #[arg(long, env = "HIERMAP_RETAIN_DAYS", value_parser = clap::value_parser!(u32).range(1..=36_500))]
    pub retain_days: Option<u32>,
    /// Only the newest this many plans are kept; older finished ones are removed (1 to
    /// 10^12; default: all). Precedents and plans with feedback stay.
    #[arg(long, env = "HIERMAP_MAX_PLANS", value_parser = clap::value_parser!(u64).range(1..=1_000_000_000_000))]
    pub max_plans: Option<u64>,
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

/// Raises the soft open-file limit to the hard one (a server holds a descriptor per
/// connection); returns the soft limit now.
fn raise_fd_limit() -> Option<u64> {
    #[cfg(unix)]
    {
        let mut l = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: getrlimit/setrlimit on a valid, owned struct.
        unsafe {
            if libc::getrlimit(libc::RLIMIT_NOFILE, &mut l) != 0 {
                return None;
            }
            if l.rlim_cur < l.rlim_max {
                let raised = libc::rlimit {
                    rlim_cur: l.rlim_max,
                    rlim_max: l.rlim_max,
                };
                if libc::setrlimit(libc::RLIMIT_NOFILE, &raised) == 0 {
                    l = raised;
                }
            }
        }
        // `rlim_t` is u64 on Linux but not everywhere.
        #[allow(clippy::unnecessary_cast)]
        Some(l.rlim_cur as u64)
    }
    #[cfg(not(unix))]
    None
}

/// Colour codes in the log only on a terminal, and not when `NO_COLOR` is set (no-color.org):
/// container logs and files get plain text.
fn colour_logs() -> bool {
    use std::io::IsTerminal;
    std::io::stdout().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

pub fn run(args: ServeArgs) -> i32 {
    if args.api_token.as_deref().is_some_and(|t| t.trim().is_empty()) {
        eprintln!(
            "hiermap serve: the API token is empty (--api-token / HIERMAP_API_TOKEN): give a token, or leave it unset to serve without one"
        );
        return 2;
    }
    let _ = tracing_subscriber::fmt()
        .with_ansi(colour_logs())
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
    let fd_limit = raise_fd_limit();
    let store = Store::open(&args.db).await.map_err(|e| e.to_string())?;
    let mut cfg = Config {
        queue: args.queue as usize,
        max_time_limit: Duration::from_millis(args.max_time_limit_ms),
        grace: Duration::from_secs(args.grace_s),
        lease: Duration::from_secs(args.lease_s),
        retention: Retention {
            days: args.retain_days,
            max_plans: args.max_plans,
        },
        ..Config::default()
    };
    if let Some(mb) = args.memory_budget_mb {
        cfg.memory_budget = (mb as usize) << 20;
    }
    if let Some(w) = args.workers {
        cfg.workers = w as usize;
    }
    cfg.default_time_limit = cfg.default_time_limit.min(cfg.max_time_limit);
    let service = Service::start(store, tokio::runtime::Handle::current(), cfg)
        .await
        .map_err(|e| e.to_string())?;
    let listener = tokio::net::TcpListener::bind(&args.addr)
        .await
        .map_err(|e| format!("cannot listen on {}: {e}", args.addr))?;
    let local = listener.local_addr().map_err(|e| e.to_string())?;
    // Well under the open-file limit: the base, the log and the planning threads need some.
    let fd_cap = fd_limit.map_or(usize::MAX, |n| (n / 2) as usize).max(16);
    let max_connections = args
        .max_connections
        .map_or(ConnLimits::default().max_connections, |n| n as usize)
        .min(fd_cap);
    tracing::info!(
        addr = %local,
        db = %crate::store::postgres::redacted(&args.db),
        workers = service.config().workers,
        memory_budget_mb = service.config().memory_budget >> 20,
        max_connections,
        "hiermap serving"
    );
    // The address on stdout, for scripts and tests that bind port 0.
    println!("hiermap listening on http://{local}");
    let state = AppState::new(
        service,
        HttpConfig {
            body_limit: args.body_limit as usize,
            api_token: args.api_token.map(|t| t.trim().to_string()),
            allowed_hosts: HostPolicy::for_bind(local, &args.allowed_hosts),
            conns: ConnLimits {
                header_timeout: Duration::from_secs(args.header_timeout_s),
                max_connections,
            },
            ..HttpConfig::default()
        },
    );
    http::serve(listener, state, http::shutdown_signal())
        .await
        .map_err(|e| e.to_string())
}
