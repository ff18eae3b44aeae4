//! `cargo bench --bench soak`: the real server, as a separate process on a temporary SQLite file,
//! under a mixed load for a long time (30 minutes by default), watched from outside:
//!
//! - N clients (default 64), each on its own keep-alive connection, draw from a mix of valid
//!   tasks (Fig. 2's spatial tasks and generated blocks worlds), input bombs (deep nesting,
//!   huge groundings, quantifier blow-ups, duplicate goals, walls by the hundred thousand,
//!   oversized and non-JSON bodies), cancels of running plans, experience imports (clean and
//!   poisoned), deletes and reads;
//! - a watcher samples the server's resident memory (`/proc/PID/status`) every second and
//!   asks `/api/health` every 250 ms on a connection of its own.
//!
//! The figures: every answer by kind and status; 5xx other than the documented 503s (the
//! target is none); connections the server dropped; peak RSS (target under 1 GB) and its
//! trend over the last two thirds of the run (target flat: a rise of at most 10 % and 64 MB
//! between the highest point of the first third and that of the rest); health latency
//! (target: every answer within 2 s). Figures, not a verdict, unless `--strict` is given.

#[path = "../support/conn.rs"]
mod conn;
use clap::Parser;
use conn::{Conn, Reply};
use hiermap::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
use program::{FIG2, FIG2_DOMAIN, Target};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::BufRead;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use std::{env, fs};

#[derive(Parser)]
#[command(
    name = "cargo bench --bench soak --",
    about = "A long mixed soak of the real server (valid tasks, input bombs, cancels, imports, reads) at 64 clients"
)]
pub struct SoakArgs {
    /// Concurrent clients, each on its own keep-alive connection.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u64).range(1..=4096))]
    clients: u64,
    /// Seconds of load.
    #[arg(long, default_value_t = 1800, value_parser = clap::value_parser!(u64).range(10..=86_400))]
    duration_s: u64,
    /// The server binary to run (default: the one Cargo built beside this benchmark).
    #[arg(long)]
    server: Option<PathBuf>,
    /// Also write every figure to this JSON file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Exit 1 when any target is missed.
    #[arg(long)]
    strict: bool,
    /// Only these kinds of request (comma-separated, e.g. `fig2,blocks`): to find which
    /// part of the mix a figure comes from.
    #[arg(long, value_delimiter = ',', value_enum)]
    only: Vec<Kind>,
}

const RSS_LIMIT_MB: f64 = 1024.0;
const HEALTH_LIMIT_MS: f64 = 2000.0;

pub fn run(args: SoakArgs) -> i32 {
    program::exit_code("soak", soak(&args).map_err(program::BenchError::Io), args.strict)
}

// ---------------------------------------------------------------- the server

struct Server {
    child: Child,
    addr: SocketAddr,
    dir: PathBuf,
}

impl Server {
    fn start(args: &SoakArgs) -> Result<Server, String> {
        let bin = match &args.server {
            Some(p) => p.clone(),
            None => PathBuf::from(env!("CARGO_BIN_EXE_hiermap")),
        };
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or_default();
        let dir = env::temp_dir().join(format!("hiermap-soak-{}-{nanos}", std::process::id()));
        fs::create_dir_all(&dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let mut child = Command::new(&bin)
            .args(["serve", "--addr", "127.0.0.1:0", "--db"])
            .arg(format!("sqlite://{}", dir.join("soak.db").display()))
            .env("HIERMAP_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", bin.display()))?;
        let out = child.stdout.take().ok_or("no stdout")?;
        let mut line = String::new();
        let mut reader = std::io::BufReader::new(out);
        reader
            .read_line(&mut line)
            .map_err(|e| format!("the server's first line: {e}"))?;
        // The server logs to stdout: keep reading it, or its writes would fail on a closed pipe.
        let mut rest = reader;
        std::thread::spawn(move || std::io::copy(&mut rest, &mut std::io::sink()));
        let addr = line
            .trim()
            .strip_prefix("hiermap listening on http://")
            .and_then(|a| a.parse().ok())
            .ok_or_else(|| format!("the server did not say where it listens: {line:?}"))?;
        Ok(Server { child, addr, dir })
    }

    fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = fs::remove_dir_all(&self.dir);
    }
}

// ---------------------------------------------------------------- the mix

/// One kind of request of the mix, and its share (out of the sum of shares).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    Fig2,
    Blocks,
    DeepNesting,
    WideAction,
    ForallBlowUp,
    DuplicateGoals,
    ManyBlocks,
    ManyWalls,
    Oversized,
    PlainText,
    Cancel,
    Import,
    PoisonedImport,
    Delete,
    Read,
}

const MIX: [(Kind, u32); 15] = [
    (Kind::Fig2, 30),
    (Kind::Blocks, 20),
    (Kind::DeepNesting, 3),
    (Kind::WideAction, 2),
    (Kind::ForallBlowUp, 2),
    (Kind::DuplicateGoals, 2),
    (Kind::ManyBlocks, 2),
    (Kind::ManyWalls, 2),
    (Kind::Oversized, 2),
    (Kind::PlainText, 3),
    (Kind::Cancel, 6),
    (Kind::Import, 1),
    (Kind::PoisonedImport, 2),
    (Kind::Delete, 8),
    (Kind::Read, 15),
];

fn draw(rng: &mut Rng, only: &[Kind]) -> Kind {
    let share = |k: Kind, w: u32| if only.is_empty() || only.contains(&k) { w } else { 0 };
    let total: u32 = MIX.iter().map(|&(k, w)| share(k, w)).sum();
    let mut x = rng.below(total.max(1) as usize) as u32;
    for (k, w) in MIX {
        let w = share(k, w);
        if x < w {
            return k;
        }
        x -= w;
    }
    Kind::Read
}

fn request(method: &str, host: &str, path: &str, content_type: Option<&str>, body: &str) -> Vec<u8> {
    let mut r = format!("{method} {path} HTTP/1.1\r\nHost: {host}\r\n");
    if let Some(ct) = content_type {
        r.push_str(&format!("Content-Type: {ct}\r\n"));
    }
    if method != "GET" {
        r.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    r.push_str("\r\n");
    r.push_str(body);
    r.into_bytes()
}

fn task(domain: serde_json::Value, problem: serde_json::Value, options: serde_json::Value) -> String {
    serde_json::json!({"domain": domain, "problem": problem, "name": "soak", "options": options}).to_string()
}

fn pddl(domain: &str, problem: &str, options: serde_json::Value) -> String {
    task(domain.into(), problem.into(), options)
}

/// A blocks goal nested `depth` times in `(and …)`.
fn deep_nesting(depth: usize) -> String {
    let mut goal = "(on b1 b2)".to_string();
    for _ in 0..depth {
        goal = format!("(and {goal})");
    }
    format!(
        "(define (problem deep) (:domain blocks) (:objects b1 b2 - block)\n (:init (ontable b1) (ontable b2) (clear b1) (clear b2) (handempty))\n (:goal {goal}))"
    )
}

/// A domain whose one action has `params` parameters over `objects` objects.
fn wide_action(params: usize, objects: usize) -> (String, String) {
    let ps: String = (0..params).map(|i| format!("?x{i} ")).collect();
    let pre: String = (0..params).map(|i| format!("(p ?x{i}) ")).collect();
    let domain = format!(
        "(define (domain wide) (:requirements :strips :typing) (:types obj)\n (:predicates (p ?x - obj) (done))\n (:action go :parameters ({ps}- obj) :precondition (and {pre}) :effect (done)))"
    );
    let objs: String = (0..objects).map(|i| format!("o{i} ")).collect();
    let init: String = (0..objects).map(|i| format!("(p o{i}) ")).collect();
    let problem =
        format!("(define (problem wide) (:domain wide) (:objects {objs}- obj) (:init {init}) (:goal (done)))");
    (domain, problem)
}

/// A goal quantified over four variables of `objects` objects.
fn forall_blow_up(objects: usize) -> (String, String) {
    let domain = "(define (domain q) (:requirements :adl :typing) (:types obj)\n (:predicates (r ?a ?b ?c ?d - obj) (p ?a - obj))\n (:action mark :parameters (?a - obj) :precondition (p ?a) :effect (not (p ?a))))".to_string();
    let objs: String = (0..objects).map(|i| format!("o{i} ")).collect();
    let problem = format!(
        "(define (problem q) (:domain q) (:objects {objs}- obj) (:init (p o0)) (:goal (forall (?a ?b ?c ?d - obj) (or (r ?a ?b ?c ?d) (not (p ?a))))))"
    );
    (domain, problem)
}

fn duplicate_goals(n: usize) -> String {
    let goal: String = std::iter::repeat_n("(on b1 b2) ", n).collect();
    format!(
        "(define (problem dup) (:domain blocks) (:objects b1 b2 - block)\n (:init (ontable b1) (ontable b2) (clear b1) (clear b2) (handempty))\n (:goal (and {goal})))"
    )
}

/// Fig. 2's first map with `n` more short walls along its bottom edge.
fn many_walls(n: usize) -> Option<serde_json::Value> {
    let mut t: serde_json::Value = serde_json::from_str(FIG2[0].2).ok()?;
    let walls = t.pointer_mut("/map/wall")?.as_array_mut()?;
    for i in 0..n {
        let x = (i % 500) as f64;
        walls.push(serde_json::json!([x, 0.0, x + 0.5, 0.5]));
    }
    Some(t)
}

/// What a client keeps between requests: plans it may cancel, delete or read, and an
/// exported base to import.
#[derive(Default)]
struct Memory {
    ids: Vec<i64>,
    export: Option<String>,
}

#[derive(Default, Serialize)]
struct Counts {
    /// Answers by kind, then status ("dropped": the connection failed).
    by_kind: BTreeMap<String, BTreeMap<String, u64>>,
    /// 5xx answers other than 503, and the first of them.
    server_errors: u64,
    first_server_error: Option<String>,
    dropped: u64,
    requests: u64,
}

impl Counts {
    fn count(&mut self, kind: Kind, r: &Result<Reply, String>) {
        self.requests += 1;
        let status = match r {
            Ok(r) => r.status.to_string(),
            Err(_) => "dropped".into(),
        };
        let name = serde_json::to_value(kind)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default();
        *self.by_kind.entry(name).or_default().entry(status).or_default() += 1;
        match r {
            Ok(r) if r.status >= 500 && r.status != 503 => {
                self.server_errors += 1;
                if self.first_server_error.is_none() {
                    self.first_server_error = Some(format!(
                        "{kind:?}: {} {}",
                        r.status,
                        String::from_utf8_lossy(&r.body[..r.body.len().min(300)])
                    ));
                }
            }
            Err(_) => self.dropped += 1,
            _ => {}
        }
    }

    fn merge(&mut self, o: Counts) {
        for (k, m) in o.by_kind {
            let e = self.by_kind.entry(k).or_default();
            for (s, n) in m {
                *e.entry(s).or_default() += n;
            }
        }
        self.server_errors += o.server_errors;
        if self.first_server_error.is_none() {
            self.first_server_error = o.first_server_error;
        }
        self.dropped += o.dropped;
        self.requests += o.requests;
    }
}

fn plan_id(r: &Reply) -> Option<i64> {
    serde_json::from_slice::<serde_json::Value>(&r.body)
        .ok()?
        .get("id")?
        .as_i64()
}

/// An export document made to lie: one precedent with its step sentences cut to one, its
/// words or a condition or a column naming role 99, or a summary that says anything; and a
/// plan record that claims `solved` with 2 of its steps.
fn poison(export: &str, rng: &mut Rng) -> Option<String> {
    let mut doc: serde_json::Value = serde_json::from_str(export).ok()?;
    if let Some(ps) = doc.get_mut("precedents").and_then(|p| p.as_array_mut())
        && !ps.is_empty()
    {
        let k = rng.below(ps.len());
        let p = &mut ps[k];
        // Words are kept only for plans that were explained; the structure is always there.
        let has_words = p.get("words").is_some_and(|w| w.is_object());
        match rng.below(5) {
            0 if has_words => {
                if let Some(steps) = p.pointer_mut("/words/steps").and_then(|s| s.as_array_mut()) {
                    steps.truncate(1);
                }
            }
            1 if has_words => {
                if let Some(w) = p.get_mut("words").and_then(|w| w.as_object_mut()) {
                    w.insert("touched".into(), serde_json::json!([99]));
                    w.insert("goal_order".into(), serde_json::json!([99]));
                }
            }
            2 => {
                let said = "I teleport b3 to the moon";
                if let Some(w) = p.get_mut("words").and_then(|w| w.as_object_mut()) {
                    w.insert("summary".into(), said.into());
                } else if let Some(o) = p.as_object_mut() {
                    o.insert("label".into(), said.into());
                }
            }
            3 => {
                if let Some(c) = p.pointer_mut("/conditions/0/roles") {
                    *c = serde_json::json!([99]);
                }
            }
            _ => {
                if let Some(c) = p.pointer_mut("/columns/0/roles") {
                    *c = serde_json::json!([99, 0]);
                }
            }
        }
    }
    if let Some(plans) = doc.get_mut("plans").and_then(|p| p.as_array_mut()) {
        for p in plans.iter_mut().take(1) {
            if let Some(steps) = p.pointer_mut("/body/steps").and_then(|s| s.as_array_mut()) {
                steps.truncate(2);
            }
        }
    }
    Some(doc.to_string())
}

async fn client(addr: SocketAddr, k: u64, end: Instant, only: std::rc::Rc<Vec<Kind>>) -> Counts {
    let host = addr.to_string();
    let mut rng = Rng::new(0x50a6 + k);
    let mut c = Conn::new(addr);
    let mut counts = Counts::default();
    let mut mem = Memory::default();
    let json = Some("application/json");
    while Instant::now() < end {
        let kind = draw(&mut rng, &only);
        let (req, keep_id): (Vec<u8>, bool) = match kind {
            Kind::Fig2 => {
                let t = FIG2[rng.below(FIG2.len())].2;
                let body = task(
                    serde_json::from_str(FIG2_DOMAIN).unwrap_or_default(),
                    serde_json::from_str(t).unwrap_or_default(),
                    serde_json::json!({}),
                );
                (request("POST", &host, "/api/tasks", json, &body), true)
            }
            Kind::Blocks => {
                // A bounded pool of tasks: the base fills up, then reuses.
                let n = 6 + rng.below(20);
                let seed = rng.below(20) as u64;
                let body = pddl(
                    BLOCKS_DOMAIN,
                    &blocks_problem(n, seed),
                    serde_json::json!({"time_limit_ms": 5000}),
                );
                (request("POST", &host, "/api/tasks", json, &body), true)
            }
            Kind::DeepNesting => {
                let depth = [300, 2_000, 20_000][rng.below(3)];
                let body = pddl(BLOCKS_DOMAIN, &deep_nesting(depth), serde_json::json!({}));
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::WideAction => {
                let (d, p) = wide_action(6, 200);
                let body = pddl(&d, &p, serde_json::json!({"time_limit_ms": 2000}));
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::ForallBlowUp => {
                let (d, p) = forall_blow_up(200);
                let body = pddl(&d, &p, serde_json::json!({"time_limit_ms": 2000}));
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::DuplicateGoals => {
                let body = pddl(
                    BLOCKS_DOMAIN,
                    &duplicate_goals(30_000),
                    serde_json::json!({"time_limit_ms": 2000}),
                );
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::ManyBlocks => {
                let body = pddl(
                    BLOCKS_DOMAIN,
                    &blocks_problem(400, k),
                    serde_json::json!({"time_limit_ms": 500}),
                );
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::ManyWalls => {
                let Some(t) = many_walls(20_000) else { continue };
                let body = task(
                    serde_json::from_str(FIG2_DOMAIN).unwrap_or_default(),
                    t,
                    serde_json::json!({"time_limit_ms": 100}),
                );
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::Oversized => {
                let body = pddl(BLOCKS_DOMAIN, &" ".repeat(3 << 20), serde_json::json!({}));
                (request("POST", &host, "/api/tasks", json, &body), false)
            }
            Kind::PlainText => {
                let body = pddl(BLOCKS_DOMAIN, &blocks_problem(5, 1), serde_json::json!({}));
                (request("POST", &host, "/api/tasks", Some("text/plain"), &body), false)
            }
            Kind::Cancel => {
                let body = pddl(
                    BLOCKS_DOMAIN,
                    &blocks_problem(60 + rng.below(40), rng.next_u64()),
                    serde_json::json!({"wait_ms": 0, "time_limit_ms": 3000, "save_experience": false}),
                );
                let r = c.call(&request("POST", &host, "/api/tasks", json, &body)).await;
                counts.count(kind, &r);
                let Some(id) = r.ok().and_then(|r| plan_id(&r)) else {
                    continue;
                };
                let path = format!("/api/plans/{id}/cancel");
                (request("POST", &host, &path, json, ""), false)
            }
            Kind::Import | Kind::PoisonedImport => {
                if mem.export.is_none() || rng.below(20) == 0 {
                    let r = c
                        .call(&request("GET", &host, "/api/experience/export?plans=true", None, ""))
                        .await;
                    counts.count(Kind::Read, &r);
                    // Big bases make big documents: keep small ones to post back.
                    mem.export = r
                        .ok()
                        .filter(|r| r.status == 200 && r.body.len() < (1 << 20))
                        .map(|r| String::from_utf8_lossy(&r.body).into_owned());
                }
                let Some(doc) = mem.export.clone() else { continue };
                let body = if kind == Kind::Import {
                    doc
                } else {
                    match poison(&doc, &mut rng) {
                        Some(d) => d,
                        None => continue,
                    }
                };
                (request("POST", &host, "/api/experience/import", json, &body), false)
            }
            Kind::Delete => {
                if mem.ids.is_empty() {
                    continue;
                }
                let id = mem.ids.swap_remove(rng.below(mem.ids.len()));
                (request("DELETE", &host, &format!("/api/plans/{id}"), None, ""), false)
            }
            Kind::Read => {
                let path = match (rng.below(4), mem.ids.last()) {
                    (0, Some(id)) => format!("/api/plans/{id}"),
                    (1, Some(id)) => format!("/api/plans/{id}/map"),
                    (2, _) => "/api/plans?limit=20".to_string(),
                    _ => "/api/precedents?limit=10".to_string(),
                };
                (request("GET", &host, &path, None, ""), false)
            }
        };
        let r = c.call(&req).await;
        counts.count(kind, &r);
        match &r {
            Ok(r) if keep_id && (r.status == 201 || r.status == 202) => {
                if let Some(id) = plan_id(r) {
                    mem.ids.push(id);
                    // A client deletes what it no longer needs, so the base stays bounded.
                    if mem.ids.len() > 200 {
                        mem.ids.remove(0);
                    }
                }
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
            _ => {}
        }
    }
    counts
}

// ---------------------------------------------------------------- the watcher

#[derive(Default, Serialize)]
struct Watch {
    /// (seconds since start, RSS in MB), one a second.
    rss: Vec<(f64, f64)>,
    health_ms: Vec<f64>,
    health_failures: u64,
}

async fn health(addr: SocketAddr, end: Instant) -> Watch {
    let mut w = Watch::default();
    let req = request("GET", &addr.to_string(), "/api/health", None, "");
    let mut c = Conn::new(addr);
    while Instant::now() < end {
        let t = Instant::now();
        match tokio::time::timeout(Duration::from_secs(10), c.call(&req)).await {
            Ok(Ok(r)) if r.status == 200 => w.health_ms.push(t.elapsed().as_secs_f64() * 1000.0),
            _ => {
                w.health_failures += 1;
                w.health_ms.push(t.elapsed().as_secs_f64() * 1000.0);
                c = Conn::new(addr);
            }
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    w
}

// ---------------------------------------------------------------- figures

#[derive(Serialize)]
struct Figures {
    clients: u64,
    seconds: f64,
    requests: u64,
    requests_per_s: f64,
    counts: Counts,
    rss_peak_mb: f64,
    rss_first_third_peak_mb: f64,
    rss_rest_peak_mb: f64,
    rss_end_mb: f64,
    rss_slope_mb_per_min: f64,
    health_p99_ms: f64,
    health_max_ms: f64,
    health_failures: u64,
    server_alive: bool,
    targets: Vec<Target>,
}

/// Least-squares slope of (t, y), in y per unit of t.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if n < 2.0 {
        return 0.0;
    }
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (num, den) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    if den == 0.0 { 0.0 } else { num / den }
}

fn soak(args: &SoakArgs) -> Result<usize, String> {
    let mut server = Server::start(args)?;
    let addr = server.addr;
    println!(
        "bench soak: {} clients for {} s against the server at {addr} (pid {})",
        args.clients,
        args.duration_s,
        server.child.id()
    );
    let started = Instant::now();
    let end = started + Duration::from_secs(args.duration_s);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    // The clients run on this thread. The health probe has a thread of its own, so the time
    // the clients spend building bombs is never counted as the server's latency; RSS is
    // sampled on a third.
    let prober = std::thread::spawn(move || {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map(|rt| rt.block_on(health(addr, end)))
            .unwrap_or_default()
    });
    let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
    let pid = server.child.id();
    let sampler = std::thread::spawn(move || {
        let probe = Server::rss_of(pid);
        let mut out = vec![];
        let t0 = Instant::now();
        let mut last_print = Instant::now();
        loop {
            if let Some(mb) = probe() {
                out.push((t0.elapsed().as_secs_f64(), mb));
                if last_print.elapsed() >= Duration::from_secs(60) {
                    println!("  {:>5.0} s: server RSS {mb:.0} MB", t0.elapsed().as_secs_f64());
                    last_print = Instant::now();
                }
            }
            if stop_rx.recv_timeout(Duration::from_secs(1)).is_ok() {
                return out;
            }
        }
    });
    let counts = rt.block_on(async {
        let local = tokio::task::LocalSet::new();
        local
            .run_until(async {
                let only = std::rc::Rc::new(args.only.clone());
                let clients: Vec<_> = (0..args.clients)
                    .map(|k| tokio::task::spawn_local(client(addr, k, end, only.clone())))
                    .collect();
                let mut all = Counts::default();
                for c in clients {
                    if let Ok(c) = c.await {
                        all.merge(c);
                    }
                }
                all
            })
            .await
    });
    let watch = prober.join().unwrap_or_default();
    let _ = stop_tx.send(());
    let rss = sampler.join().unwrap_or_default();
    let seconds = started.elapsed().as_secs_f64();
    let alive = server.alive();
    let third = seconds / 3.0;
    let peak = |pts: &mut dyn Iterator<Item = &(f64, f64)>| pts.map(|p| p.1).fold(0.0_f64, f64::max);
    let rss_peak = peak(&mut rss.iter());
    let first = peak(&mut rss.iter().filter(|p| p.0 <= third));
    let rest_points: Vec<(f64, f64)> = rss.iter().filter(|p| p.0 > third).copied().collect();
    let rest = peak(&mut rest_points.iter());
    let slope_per_min = slope(&rest_points) * 60.0;
    let mut h = watch.health_ms.clone();
    h.sort_by(f64::total_cmp);
    let p99 = h
        .get(((h.len() as f64 * 0.99).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(f64::NAN);
    let hmax = h.last().copied().unwrap_or(f64::NAN);
    let growth_ok = rest <= first * 1.10 || rest - first <= 64.0;
    let targets = vec![
        Target::new(
            "server alive at the end",
            "yes",
            if alive { "yes" } else { "no" },
            alive,
        ),
        Target::new(
            "5xx answers other than 503",
            "0",
            counts.server_errors,
            counts.server_errors == 0,
        ),
        Target::new(
            "server RSS peak",
            format!("< {RSS_LIMIT_MB:.0} MB"),
            format!("{rss_peak:.0} MB"),
            rss_peak < RSS_LIMIT_MB,
        ),
        Target::new(
            "server RSS flat in the last two thirds",
            "peak after the first third ≤ its peak + 10 % (or + 64 MB)",
            format!("{first:.0} MB → {rest:.0} MB (slope {slope_per_min:+.2} MB/min)"),
            growth_ok,
        ),
        Target::new(
            "/api/health answers",
            format!("every one within {HEALTH_LIMIT_MS:.0} ms"),
            format!("max {hmax:.1} ms, p99 {p99:.1} ms, {} failed", watch.health_failures),
            watch.health_failures == 0 && hmax <= HEALTH_LIMIT_MS,
        ),
    ];
    println!(
        "\nanswers by kind ({} requests, {:.0}/s):",
        counts.requests,
        counts.requests as f64 / seconds
    );
    for (kind, statuses) in &counts.by_kind {
        let s: Vec<String> = statuses.iter().map(|(k, n)| format!("{k}: {n}")).collect();
        println!("  {kind:<16} {}", s.join(", "));
    }
    if let Some(e) = &counts.first_server_error {
        println!("first 5xx: {e}");
    }
    println!("connections dropped: {}", counts.dropped);
    println!("\ntargets:");
    let mut missed = 0;
    for t in &targets {
        if !t.met {
            missed += 1;
        }
        println!(
            "  {:<44} {:<60} {:<50} {}",
            t.what,
            t.target,
            t.measured,
            if t.met { "met" } else { "MISSED" }
        );
    }
    let figures = Figures {
        clients: args.clients,
        seconds,
        requests: counts.requests,
        requests_per_s: counts.requests as f64 / seconds,
        rss_peak_mb: rss_peak,
        rss_first_third_peak_mb: first,
        rss_rest_peak_mb: rest,
        rss_end_mb: rss.last().map_or(f64::NAN, |p| p.1),
        rss_slope_mb_per_min: slope_per_min,
        health_p99_ms: p99,
        health_max_ms: hmax,
        health_failures: watch.health_failures,
        server_alive: alive,
        counts,
        targets,
    };
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&figures).map_err(|e| e.to_string())?;
        fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    println!(
        "bench soak: {} of {} targets met",
        figures.targets.len() - missed,
        figures.targets.len()
    );
    Ok(missed)
}

impl Server {
    /// A probe of the RSS of process `pid` that another thread can own.
    fn rss_of(pid: u32) -> impl Fn() -> Option<f64> {
        move || {
            let s = fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
            let kb: f64 = s
                .lines()
                .find(|l| l.starts_with("VmRSS:"))?
                .split_whitespace()
                .nth(1)?
                .parse()
                .ok()?;
            Some(kb / 1024.0)
        }
    }
}

#[path = "../support/program.rs"]
mod program;

fn main() {
    std::process::exit(run(SoakArgs::parse_from(program::args())));
}

// These run in the integration tests, which build this file as a module; the bench target
// itself is built without the test harness, so it sees none of them.
#[cfg(test)]
#[allow(dead_code, unused_imports)]
mod tests {
    use super::*;

    #[test]
    fn the_mix_draws_every_kind() {
        let mut rng = Rng::new(1);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..10_000 {
            seen.insert(draw(&mut rng, &[]));
        }
        assert_eq!(seen.len(), MIX.len());
        assert!((0..100).all(|_| draw(&mut rng, &[Kind::Read, Kind::Fig2]) <= Kind::Read));
        assert!((0..100).all(|_| draw(&mut rng, &[Kind::Cancel]) == Kind::Cancel));
    }

    #[test]
    fn the_slope_of_a_line_is_its_slope() {
        let pts: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 3.0 * i as f64 + 1.0)).collect();
        assert!((slope(&pts) - 3.0).abs() < 1e-9);
        assert_eq!(slope(&[(0.0, 1.0)]), 0.0);
    }

    #[test]
    fn the_bombs_are_what_they_say() {
        let d = deep_nesting(2000);
        assert_eq!(d.matches("(and").count(), 2000);
        let (dom, _) = wide_action(6, 200);
        assert!(dom.contains("?x5"));
        assert!(many_walls(10).is_some());
        assert_eq!(duplicate_goals(3).matches("(on b1 b2)").count(), 3);
    }
}
