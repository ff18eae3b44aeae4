//! `cargo bench --bench http`: the HTTP API under load, measured from outside the router the way
//! clients see it. It starts the real server in this process (the router of [`http::app`]
//! served by [`http::serve`] on 127.0.0.1:0, a [`Service`] on a temporary SQLite file), or
//! loads one already running (`--addr`); warms the experience base by posting each small
//! spatial task once (the five tasks of examples/fig2, and with `--shared` the spatial
//! benchmark sets' tasks); then
//!
//! 1. `POST /api/tasks`: N clients (default 64), each on one keep-alive HTTP/1.1 connection,
//!    post the tasks round-robin for D seconds (default 30): requests per second, latency
//!    p50/p90/p99/max, errors (a status other than 201, or a plan not solved);
//! 2. `GET /api/plans/{id}`: the same clients read the plans just made, for a few seconds.
//!
//! The clients are a minimal HTTP/1.1 client over tokio's `TcpStream`, on a thread of their
//! own (a current-thread runtime): they share the machine's cores with the server.
//!
//! Figures, not a verdict: each target is reported as met or missed and the exit code is 0,
//! unless `--strict` is given (then 1 when any target is missed).

use clap::Parser;
use hiermap::http::{self, AppState, HttpConfig};
use hiermap::service::{Config, Service};
use hiermap::store::Store;
use program::{FIG2, FIG2_DOMAIN, Target};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;

#[path = "../support/conn.rs"]
mod conn;
use conn::{Conn, Reply};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use std::{env, fs, process};

#[derive(Parser)]
#[command(
    name = "cargo bench --bench http --",
    about = "The HTTP API under load: concurrent clients posting small spatial tasks to a warm base, then reading plans"
)]
pub struct HttpBenchArgs {
    /// Concurrent clients, each on its own keep-alive connection.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    clients: u64,
    /// Seconds of posting tasks.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    duration_s: u64,
    /// Seconds of reading plans.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    get_duration_s: u64,
    /// A few seconds of each phase: a check that the program runs, not figures.
    #[arg(long)]
    quick: bool,
    /// Also post the tasks of SHARED/benchmarks/spatial/{cellsigns,simple} (read at run time).
    #[arg(long, value_name = "SHARED")]
    shared: Option<PathBuf>,
    /// Load the server at this address (host:port) instead of starting one in this process.
    #[arg(long)]
    addr: Option<String>,
    /// The base of the server started here (default: a temporary SQLite file); a
    /// `postgres://…` URL (an existing database, best an empty one) benches PostgreSQL.
    #[arg(long, value_name = "URL")]
    db: Option<String>,
    /// Planning threads of the server started here (default: the service's default).
    #[arg(long)]
    workers: Option<usize>,
    /// Async (tokio) worker threads of the server started here (default: one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write every figure to this JSON file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Exit 1 when any target is missed.
    #[arg(long)]
    strict: bool,
}

/// The targets: posts per second and their p99, reads per second.
const POST_RPS_TARGET: f64 = 1_000.0;
const POST_P99_TARGET_MS: f64 = 50.0;
const GET_RPS_TARGET: f64 = 10_000.0;
/// The base's growth per post of a task it has planned before (bytes), at most: a tenth of
/// what a full copy of each plan cost (318 MB for 47,000 posts).
const BYTES_PER_POST_TARGET: f64 = 31.8e6 / 50_000.0;
/// The WAL file, at most: the store starts it over once it holds 16 MiB (checked every
/// 50 ms) and cuts a file over 48 MiB back to that.
const WAL_TARGET_MB: f64 = 64.0;

const SHARED_SETS: [&str; 2] = ["cellsigns", "simple"];

pub fn run(args: HttpBenchArgs) -> i32 {
    program::exit_code("http", bench(&args).map_err(program::BenchError::Io), args.strict)
}

/// A task to post: its name and the whole HTTP request, ready to write.
struct Posted {
    name: String,
    request: Vec<u8>,
}

fn task_body(domain: &str, problem: &str, name: &str) -> Result<String, String> {
    let d: serde_json::Value = serde_json::from_str(domain).map_err(|e| format!("{name}: domain: {e}"))?;
    let p: serde_json::Value = serde_json::from_str(problem).map_err(|e| format!("{name}: task: {e}"))?;
    Ok(serde_json::json!({ "domain": d, "problem": p, "name": name }).to_string())
}

fn post_request(host: &str, path: &str, body: &str) -> Vec<u8> {
    format!(
        "POST {path} HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .into_bytes()
}

fn get_request(host: &str, path: &str) -> Vec<u8> {
    format!("GET {path} HTTP/1.1\r\nHost: {host}\r\n\r\n").into_bytes()
}

fn read(path: &Path) -> Result<String, String> {
    fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The tasks: Fig. 2's five, and the shared spatial sets' when asked.
fn tasks(args: &HttpBenchArgs, host: &str) -> Result<Vec<Posted>, String> {
    let mut out = vec![];
    for (name, _, text) in FIG2 {
        out.push(Posted {
            name: name.to_string(),
            request: post_request(host, "/api/tasks", &task_body(FIG2_DOMAIN, text, name)?),
        });
    }
    if let Some(shared) = &args.shared {
        for set in SHARED_SETS {
            let dir = shared.join("benchmarks/spatial").join(set);
            let domain = read(&dir.join("domain.json"))?;
            let mut files: Vec<PathBuf> = fs::read_dir(&dir)
                .map_err(|e| format!("{}: {e}", dir.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.extension().is_some_and(|x| x == "json")
                        && p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("task"))
                })
                .collect();
            files.sort();
            for f in files {
                let name = format!("{set}/{}", f.file_stem().unwrap_or_default().to_string_lossy());
                out.push(Posted {
                    request: post_request(host, "/api/tasks", &task_body(&domain, &read(&f)?, &name)?),
                    name,
                });
            }
        }
    }
    Ok(out)
}

/// The fields of a plan response the benchmark checks.
#[derive(Deserialize)]
struct PlanReply {
    id: i64,
    status: String,
    #[serde(default)]
    stats: Option<StatsReply>,
}

#[derive(Deserialize)]
struct StatsReply {
    #[serde(default)]
    reused: bool,
}

/// What one client saw in a phase.
#[derive(Default)]
struct Tally {
    /// Latencies of the requests of the phase, in microseconds.
    latencies_us: Vec<u32>,
    errors: u64,
    reused: u64,
    ids: Vec<i64>,
    first_error: Option<String>,
}

impl Tally {
    /// Keeps the latency of a request sent at `started`.
    fn took(&mut self, started: Instant) {
        let us = started.elapsed().as_micros().min(u32::MAX as u128) as u32;
        self.latencies_us.push(us);
    }

    fn error(&mut self, e: String) {
        self.errors += 1;
        if self.first_error.is_none() {
            self.first_error = Some(e);
        }
    }

    fn merge(&mut self, o: Tally) {
        self.latencies_us.extend(o.latencies_us);
        self.errors += o.errors;
        self.reused += o.reused;
        self.ids.extend(o.ids);
        if self.first_error.is_none() {
            self.first_error = o.first_error;
        }
    }
}

/// Checks a `POST /api/tasks` reply: 201 with a solved plan.
fn check_post(r: &Reply, t: &mut Tally, name: &str) {
    if r.status != 201 {
        return t.error(format!(
            "{name}: status {}: {}",
            r.status,
            String::from_utf8_lossy(&r.body[..r.body.len().min(300)])
        ));
    }
    match serde_json::from_slice::<PlanReply>(&r.body) {
        Ok(p) if p.status == "solved" => {
            t.ids.push(p.id);
            if p.stats.is_some_and(|s| s.reused) {
                t.reused += 1;
            }
        }
        Ok(p) => t.error(format!("{name}: plan {} is {}", p.id, p.status)),
        Err(e) => t.error(format!("{name}: a reply that is not a plan: {e}")),
    }
}

/// `n` clients made by `client(k, end)` on one thread until `secs` have passed: their
/// tallies merged, and the seconds they took.
fn run_clients<F: std::future::Future<Output = Tally> + 'static>(
    rt: &tokio::runtime::Runtime,
    n: usize,
    secs: u64,
    client: impl Fn(usize, Instant) -> F,
) -> (Tally, f64) {
    rt.block_on(async {
        let local_set = tokio::task::LocalSet::new();
        let started = Instant::now();
        let end = started + Duration::from_secs(secs);
        let handles: Vec<_> = (0..n).map(|k| local_set.spawn_local(client(k, end))).collect();
        let mut all = Tally::default();
        local_set
            .run_until(async {
                for h in handles {
                    if let Ok(t) = h.await {
                        all.merge(t);
                    }
                }
            })
            .await;
        (all, started.elapsed().as_secs_f64())
    })
}

/// One client on its own connection: sends `items`' requests round-robin (client `k`
/// starting at item `k`) until `end`, each answer judged by `check`.
async fn client<T>(
    addr: SocketAddr,
    items: std::rc::Rc<Vec<T>>,
    (k, end): (usize, Instant),
    request: fn(&T) -> &[u8],
    check: fn(&mut Tally, &T, Result<Reply, String>),
) -> Tally {
    let mut c = Conn::new(addr);
    let mut t = Tally::default();
    let mut i = k;
    while Instant::now() < end {
        let item = &items[i % items.len()];
        i += 1;
        let started = Instant::now();
        let r = c.call(request(item)).await;
        t.took(started);
        let failed = r.is_err();
        check(&mut t, item, r);
        if failed {
            // A refused connection would otherwise spin.
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
    t
}

/// Posts tasks round-robin until `end`.
async fn post_client(addr: SocketAddr, tasks: std::rc::Rc<Vec<Posted>>, k: usize, end: Instant) -> Tally {
    let check = |t: &mut Tally, task: &Posted, r: Result<Reply, String>| match r {
        Ok(r) => check_post(&r, t, &task.name),
        Err(e) => t.error(format!("{}: {e}", task.name)),
    };
    client(addr, tasks, (k, end), |task| &task.request, check).await
}

/// Reads plans round-robin until `end`.
async fn get_client(addr: SocketAddr, requests: std::rc::Rc<Vec<Vec<u8>>>, k: usize, end: Instant) -> Tally {
    let check = |t: &mut Tally, _: &Vec<u8>, r: Result<Reply, String>| match r {
        Ok(r) if r.status == 200 => {}
        Ok(r) => t.error(format!("GET: status {}", r.status)),
        Err(e) => t.error(format!("GET: {e}")),
    };
    client(addr, requests, (k, end), |req| req, check).await
}

// ---------------------------------------------------------------- figures

#[derive(Serialize)]
struct Phase {
    route: &'static str,
    clients: u64,
    seconds: f64,
    requests: u64,
    errors: u64,
    requests_per_s: f64,
    p50_ms: f64,
    p90_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    reused: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    first_error: Option<String>,
}

fn percentile_ms(sorted: &[u32], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((q / 100.0) * sorted.len() as f64).ceil().max(1.0) as usize;
    sorted[rank.min(sorted.len()) - 1] as f64 / 1000.0
}

fn phase(route: &'static str, clients: u64, seconds: f64, mut t: Tally, reused: bool) -> Phase {
    t.latencies_us.sort_unstable();
    let l = &t.latencies_us;
    Phase {
        route,
        clients,
        seconds,
        requests: l.len() as u64,
        errors: t.errors,
        requests_per_s: l.len() as f64 / seconds,
        p50_ms: percentile_ms(l, 50.0),
        p90_ms: percentile_ms(l, 90.0),
        p99_ms: percentile_ms(l, 99.0),
        max_ms: l.last().map_or(f64::NAN, |&x| x as f64 / 1000.0),
        reused: reused.then_some(t.reused),
        first_error: t.first_error,
    }
}

#[derive(Serialize)]
struct Figures {
    cores: usize,
    load_before: String,
    load_after: String,
    tasks: Vec<String>,
    server: String,
    planning_threads: Option<usize>,
    async_threads: Option<usize>,
    warm_ms: Vec<f64>,
    post: Phase,
    get: Phase,
    /// The in-process server's base: its growth per post and its WAL's largest size.
    storage: Option<Storage>,
    targets: Vec<Target>,
}

#[derive(Serialize, Clone, Copy, Debug)]
struct Storage {
    base_mb_before: f64,
    base_mb_after: f64,
    bytes_per_post: f64,
    wal_peak_mb: f64,
}

/// The sizes of a SQLite base's file and its WAL, in bytes.
fn base_bytes(db: &Path) -> (u64, u64) {
    let size = |p: &Path| fs::metadata(p).map_or(0, |m| m.len());
    (size(db), size(&PathBuf::from(format!("{}-wal", db.display()))))
}

/// Samples the WAL's size every 20 ms until dropped; gives the largest seen.
struct WalWatch {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<u64>>,
}

impl WalWatch {
    fn start(db: PathBuf) -> WalWatch {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut peak = 0;
            while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                peak = peak.max(base_bytes(&db).1);
                std::thread::sleep(Duration::from_millis(20));
            }
            peak
        });
        WalWatch {
            stop,
            thread: Some(thread),
        }
    }

    fn peak(mut self) -> u64 {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread.take().map_or(0, |t| t.join().unwrap_or(0))
    }
}

/// The load averages of the machine (`/proc/loadavg`), for the record.
fn loadavg() -> String {
    fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The server started in this process: its runtime, address, stop signal and folder.
struct Local {
    rt: tokio::runtime::Runtime,
    addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    done: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
    dir: PathBuf,
}

impl Local {
    fn start(args: &HttpBenchArgs) -> Result<Local, String> {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.enable_all();
        if let Some(n) = args.threads {
            b.worker_threads(n.max(1));
        }
        let rt = b.build().map_err(|e| format!("cannot start a runtime: {e}"))?;
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or_default();
        let dir = env::temp_dir().join(format!("hiermap-bench-http-{}-{nanos}", process::id()));
        fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let url = args
            .db
            .clone()
            .unwrap_or_else(|| format!("sqlite://{}", dir.join("bench.db").display()));
        let workers = args.workers;
        let (addr, stop, done) = rt.block_on(async move {
            let store = Store::open(&url).await.map_err(|e| e.to_string())?;
            let mut cfg = Config::default();
            if let Some(w) = workers {
                cfg.workers = w.max(1);
            }
            let service = Service::start(store, tokio::runtime::Handle::current(), cfg)
                .await
                .map_err(|e| e.to_string())?;
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .map_err(|e| format!("cannot listen: {e}"))?;
            let addr = listener.local_addr().map_err(|e| e.to_string())?;
            let state = AppState::new(service, HttpConfig::default());
            let (tx, rx) = tokio::sync::oneshot::channel::<()>();
            let done = tokio::spawn(http::serve(listener, state, async move {
                let _ = rx.await;
            }));
            Ok::<_, String>((addr, tx, done))
        })?;
        Ok(Local {
            rt,
            addr,
            stop: Some(stop),
            done: Some(done),
            dir,
        })
    }
}

impl Drop for Local {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(d) = self.done.take() {
            let _ = self
                .rt
                .block_on(async { tokio::time::timeout(Duration::from_secs(15), d).await });
        }
        let _ = fs::remove_dir_all(&self.dir);
    }
}

fn flush() {
    use std::io::Write;
    let _ = std::io::stdout().flush();
}

fn bench(args: &HttpBenchArgs) -> Result<usize, String> {
    let load_before = loadavg();
    let (post_s, get_s) = if args.quick {
        (args.duration_s.min(3), args.get_duration_s.min(2))
    } else {
        (args.duration_s, args.get_duration_s)
    };
    let local = match &args.addr {
        Some(_) => None,
        None => Some(Local::start(args)?),
    };
    let addr: SocketAddr = match (&args.addr, &local) {
        (Some(a), _) => {
            use std::net::ToSocketAddrs;
            a.to_socket_addrs()
                .map_err(|e| format!("--addr {a}: {e}"))?
                .next()
                .ok_or_else(|| format!("--addr {a}: no address"))?
        }
        (None, Some(l)) => l.addr,
        (None, None) => unreachable!("a server is started when no address is given"),
    };
    let host = addr.to_string();
    let tasks = tasks(args, &host)?;
    let server = match &args.addr {
        Some(a) => format!("external at {a}"),
        None => match &args.db {
            Some(url) => format!("in-process at {addr}, base {}", hiermap::store::postgres::redacted(url)),
            None => format!("in-process at {addr}, temporary SQLite file"),
        },
    };
    println!("bench http: {server}; {} cores, load average {load_before}", cores());
    println!(
        "  {} tasks, {} clients, POST {post_s} s, GET {get_s} s",
        tasks.len(),
        args.clients
    );
    flush();
    let clients = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the clients' runtime: {e}"))?;
    // Warm the base: each task once, then once more (its plan reused).
    let mut warm_ms = vec![];
    clients.block_on(async {
        let mut c = Conn::new(addr);
        for round in 0..2 {
            for t in &tasks {
                let started = Instant::now();
                let r = c
                    .call(&t.request)
                    .await
                    .map_err(|e| format!("warming {}: {e}", t.name))?;
                let mut tally = Tally::default();
                check_post(&r, &mut tally, &t.name);
                if let Some(e) = tally.first_error {
                    return Err(format!("warming: {e}"));
                }
                if round == 1 {
                    warm_ms.push(started.elapsed().as_secs_f64() * 1000.0);
                }
            }
        }
        Ok::<(), String>(())
    })?;
    let fmt_list = |v: &[f64]| v.iter().map(|x| format!("{x:.2}")).collect::<Vec<_>>().join(" ");
    println!(
        "  warm: each task posted twice; second post latency (ms): {}",
        fmt_list(&warm_ms)
    );
    flush();
    let n = args.clients as usize;
    let db = local
        .as_ref()
        .filter(|_| args.db.is_none())
        .map(|l| l.dir.join("bench.db"));
    let pg = args.db.as_deref().filter(|u| hiermap::store::postgres::is_postgres(u));
    let pg_before = match pg {
        Some(url) => Some(clients.block_on(pg_size(url))?),
        None => None,
    };
    let before = db.as_deref().map(base_bytes);
    let wal = db.clone().map(WalWatch::start);
    let tasks = std::rc::Rc::new(tasks);
    let post = run_clients(&clients, n, post_s, |k, end| post_client(addr, tasks.clone(), k, end));
    let (post_tally, post_secs) = post;
    let mut ids = post_tally.ids.clone();
    ids.sort_unstable();
    ids.dedup();
    let post = phase("POST /api/tasks", args.clients, post_secs, post_tally, true);
    print_phase(&post);
    if ids.is_empty() {
        return Err("no plan was made: nothing to read".into());
    }
    // Read at most the last 1000 plans made (the server keeps a few thousand finished bodies).
    let reads: Vec<Vec<u8>> = ids
        .iter()
        .rev()
        .take(1000)
        .map(|id| get_request(&host, &format!("/api/plans/{id}")))
        .collect();
    let reads = std::rc::Rc::new(reads);
    let get = run_clients(&clients, n, get_s, |k, end| get_client(addr, reads.clone(), k, end));
    let get = phase("GET /api/plans/{id}", args.clients, get.1, get.0, false);
    print_phase(&get);
    let storage = match (db.as_deref(), before, wal) {
        (Some(db), Some((db_before, wal_before)), Some(wal)) => {
            let (db_after, wal_after) = base_bytes(db);
            let mb = |b: u64| b as f64 / 1e6;
            let s = Storage {
                base_mb_before: mb(db_before + wal_before),
                base_mb_after: mb(db_after),
                // The WAL's pages are the base's once checkpointed: the file's growth counts.
                bytes_per_post: db_after.saturating_sub(db_before) as f64 / (post.requests.max(1) as f64),
                wal_peak_mb: mb(wal.peak().max(wal_after)),
            };
            println!(
                "  base: {:.1} MB before the posts, {:.1} MB after ({:.0} bytes a post); WAL at most {:.1} MB",
                s.base_mb_before, s.base_mb_after, s.bytes_per_post, s.wal_peak_mb
            );
            Some(s)
        }
        _ => match (pg, pg_before) {
            (Some(url), Some(size_before)) => {
                let size_after = clients.block_on(pg_size(url))?;
                let mb = |b: u64| b as f64 / 1e6;
                let s = Storage {
                    base_mb_before: mb(size_before),
                    base_mb_after: mb(size_after),
                    bytes_per_post: size_after.saturating_sub(size_before) as f64 / (post.requests.max(1) as f64),
                    // PostgreSQL's WAL is the cluster's, recycled by its own checkpoints.
                    wal_peak_mb: 0.0,
                };
                println!(
                    "  database: {:.1} MB before the posts, {:.1} MB after ({:.0} bytes a post)",
                    s.base_mb_before, s.base_mb_after, s.bytes_per_post
                );
                Some(s)
            }
            _ => None,
        },
    };
    drop(local);
    let load_after = loadavg();
    let targets = vec![
        Target::new("POST errors", "0", post.errors, post.errors == 0),
        Target::at_least("POST requests/s", POST_RPS_TARGET, post.requests_per_s, 0),
        Target::at_most("POST p99 latency (ms)", POST_P99_TARGET_MS, post.p99_ms, 2),
        Target::new("GET errors", "0", get.errors, get.errors == 0),
        Target::at_least("GET requests/s", GET_RPS_TARGET, get.requests_per_s, 0),
    ];
    let mut targets = targets;
    if let Some(st) = storage {
        targets.push(Target::at_most(
            "base bytes a post",
            BYTES_PER_POST_TARGET,
            st.bytes_per_post,
            0,
        ));
        if db.is_some() {
            targets.push(Target::at_most("WAL peak (MB)", WAL_TARGET_MB, st.wal_peak_mb, 1));
        }
    }
    println!();
    println!("  {:<24} {:>12} {:>12}  verdict", "target", "wanted", "measured");
    for t in &targets {
        println!(
            "  {:<24} {:>12} {:>12}  {}",
            t.what,
            t.target,
            t.measured,
            if t.met { "pass" } else { "FAIL" }
        );
    }
    println!("  load average before {load_before}, after {load_after}");
    let missed = targets.iter().filter(|t| !t.met).count();
    if let Some(path) = &args.json {
        let figures = Figures {
            cores: cores(),
            load_before,
            load_after,
            tasks: tasks.iter().map(|t| t.name.clone()).collect(),
            server,
            planning_threads: args.workers,
            async_threads: args.threads,
            warm_ms,
            post,
            get,
            storage,
            targets,
        };
        let text = serde_json::to_string_pretty(&figures).expect("figures serialise");
        fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))?;
        println!("  figures written to {}", path.display());
    }
    Ok(missed)
}

/// The size of the PostgreSQL database at `url` (its tables, indexes and TOAST), in bytes.
async fn pg_size(url: &str) -> Result<u64, String> {
    use sqlx::Connection;
    let mut c = sqlx::PgConnection::connect(url)
        .await
        .map_err(|e| format!("--db: {e}"))?;
    let size: i64 = sqlx::query_scalar("SELECT pg_database_size(current_database())")
        .fetch_one(&mut c)
        .await
        .map_err(|e| format!("--db: {e}"))?;
    Ok(size.max(0) as u64)
}

fn print_phase(p: &Phase) {
    println!();
    println!(
        "  {}: {} clients, {:.1} s: {} requests, {} errors, {:.0} requests/s",
        p.route, p.clients, p.seconds, p.requests, p.errors, p.requests_per_s
    );
    println!(
        "    latency ms: p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}",
        p.p50_ms, p.p90_ms, p.p99_ms, p.max_ms
    );
    if let Some(r) = p.reused {
        println!("    plans that reused a precedent: {r}");
    }
    if let Some(e) = &p.first_error {
        println!("    first error: {e}");
    }
    flush();
}

#[path = "../support/program.rs"]
mod program;

fn main() {
    std::process::exit(run(HttpBenchArgs::parse_from(program::args())));
}
