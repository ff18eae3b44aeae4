//! The command line: `hiermap plan`, `hiermap validate`, `hiermap generate`,
//! `hiermap experience`, `hiermap serve`, `hiermap openapi` (the benchmark programs are
//! `benches/`, run by `cargo bench`).

mod experience;
mod health;
mod progress;
mod serve;

use crate::engine::pddl::{self, Domain, PddlError, Problem};
use crate::engine::plan::PlanStatus;
use crate::engine::search::Strategy;
use crate::engine::spatial;
use crate::engine::validate;
use crate::engine::{Budget, EngineError, Exhausted, Hooks, PlanOptions, generate};
use crate::planning::{self, PlanningError, Use};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "hiermap",
    version,
    about = "HierMAP: hierarchical, case-based, multi-agent planning with a sign-based world model"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum Format {
    Json,
    Text,
    Ipc,
    /// A picture of a spatial plan (map, path, focus).
    Svg,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a task: a PDDL domain and problem.
    Plan {
        domain: PathBuf,
        problem: PathBuf,
        #[arg(long, value_enum, default_value = "text")]
        format: Format,
        /// Time limit for the whole planning run, in milliseconds (at most a day; 0 stops at
        /// once, a timeout).
        #[arg(long, default_value_t = 60_000, value_parser = clap::value_parser!(u64).range(0..=MAX_TIME_LIMIT_MS))]
        time_limit_ms: u64,
        /// Stop after expanding this many situations.
        #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
        node_limit: Option<u64>,
        /// Plan from scratch, without the experience base.
        #[arg(long, conflicts_with = "db")]
        no_experience: bool,
        /// Use and feed the experience base at this URL: a SQLite file (`sqlite://FILE`;
        /// `--db` alone: sqlite://hiermap.db) or a PostgreSQL database
        /// (`postgres://USER[:PASS]@HOST[:PORT]/DB`). Without it, plans are made from scratch
        /// and not kept (HIERMAP_DB is not read here, so that a plain run stays one).
        #[arg(long, num_args = 0..=1, default_missing_value = crate::store::DEFAULT_URL)]
        db: Option<String>,
        /// Keep the plan exactly as the search found it (no redundant-step removal, no
        /// search for cheaper plans near it).
        #[arg(long)]
        no_improve: bool,
        /// Time to look for cheaper plans near the first one, in milliseconds, at most a
        /// quarter of the time limit (default: five times the first plan's search, at most
        /// 200 ms; 0: none).
        #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u64).range(0..=MAX_TIME_LIMIT_MS))]
        improve_ms: Option<u64>,
        /// Search strategy switches, comma-separated, each optionally prefixed with `no-`:
        /// lazy, explore, newest-first, disturbance, climb, agenda, landmarks (e.g.
        /// `no-explore,climb`; unnamed switches are the lead's: lazy, newest-first,
        /// disturbance, landmarks).
        /// A strategy given alone searches alone; several joined by `+` search in turns, the
        /// first leading (e.g. `lazy+no-lazy,no-newest-first`). Default: the lead strategy
        /// with its companions.
        #[arg(long, default_value = "")]
        strategy: String,
        /// Multi-agent tasks: the seed of the plan selection's tie-breaks.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Memory the planning run may use, in MB (default: a quarter of the machine's
        /// memory, at most 4096). A run that needs more stops with status `timeout` and
        /// `stopped_by: memory`.
        #[arg(long, value_parser = clap::value_parser!(u64).range(16..=1 << 20))]
        memory_limit_mb: Option<u64>,
        /// No live progress on stderr (shown on a terminal for runs over a second).
        #[arg(long, short)]
        quiet: bool,
    },
    /// Check a plan (plan JSON or IPC text, `-` for stdin) against a PDDL task.
    Validate {
        domain: PathBuf,
        problem: PathBuf,
        plan: PathBuf,
        #[arg(long)]
        json: bool,
        /// Time limit for reading the task and checking the plan, in milliseconds.
        #[arg(long, default_value_t = 60_000)]
        time_limit_ms: u64,
        /// Longest plan checked (in steps); a longer one is refused as bad input.
        #[arg(long, default_value_t = MAX_PLAN_STEPS)]
        max_steps: usize,
    },
    /// Print a generated task.
    Generate {
        #[command(subcommand)]
        what: Generated,
    },
    /// Look after the experience base: list, show, export, import, prune or delete precedents.
    Experience(experience::ExperienceArgs),
    /// Report how a kept plan went (its coalition's later plans give a failed role to
    /// another agent able to do it).
    Feedback {
        /// The plan's id (as `hiermap plan --db` and the API give it).
        plan: i64,
        #[arg(long, value_enum)]
        outcome: Outcome,
        /// The step (1-based) the report is about.
        #[arg(long)]
        step: Option<usize>,
        /// The agent the report is about.
        #[arg(long)]
        agent: Option<String>,
        #[arg(long)]
        note: Option<String>,
        /// The experience base: a SQLite URL or a PostgreSQL one (postgres://…).
        #[arg(long, env = "HIERMAP_DB", hide_env_values = true, default_value = crate::store::DEFAULT_URL)]
        db: String,
    },
    /// Serve the HTTP API and the web page (what `hiermap` with no command does).
    Serve(serve::ServeArgs),
    /// Print the API's OpenAPI document (`hiermap openapi > api/openapi.json`).
    Openapi,
    /// Ask a running server whether it is serving (exit 0), as a container health check.
    Health(health::HealthArgs),
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Outcome {
    Success,
    Failure,
}

#[derive(Subcommand)]
enum Generated {
    /// A random blocks-world problem (or, with --domain, hiermap's blocks domain).
    Blocks {
        /// How many blocks (1 to 100,000).
        #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=MAX_GENERATED_BLOCKS))]
        blocks: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        domain: bool,
    },
}

/// The longest time limit a command takes, in milliseconds (a day): every time flag is checked
/// against it, so no deadline arithmetic can overflow.
pub const MAX_TIME_LIMIT_MS: u64 = 86_400_000;

/// The most blocks `hiermap generate blocks` writes (a 100,000-block task is ~4 MB of PDDL).
pub const MAX_GENERATED_BLOCKS: u64 = 100_000;

/// Exit codes: 0 solved / valid, 1 not solved / invalid, 2 bad input.
pub fn main() -> i32 {
    let cli = Cli::parse();
    if !matches!(cli.command, None | Some(Command::Serve(_))) {
        quiet_broken_pipe();
    }
    match cli.command {
        // `cargo run --release` with no arguments: the server with its defaults (and the
        // HIERMAP_* environment).
        None => serve::run(serve::ServeArgs::default()),
        Some(Command::Serve(args)) => serve::run(args),
        Some(Command::Openapi) => {
            print!("{}", crate::http::openapi::document_text());
            0
        }
        Some(Command::Plan {
            domain,
            problem,
            format,
            time_limit_ms,
            node_limit,
            no_experience: _,
            db,
            no_improve,
            improve_ms,
            strategy,
            seed,
            memory_limit_mb,
            quiet,
        }) => {
            let (strategy, companions) = match parse_portfolio(&strategy) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("hiermap: --strategy: {e}");
                    return 2;
                }
            };
            let opts = PlanOptions {
                time_limit: Some(Duration::from_millis(time_limit_ms)),
                node_limit,
                improve: !no_improve,
                improve_ms,
                strategy,
                companions,
                seed,
                memory_limit: Some(memory_limit_mb.map_or_else(default_plan_memory, |mb| (mb as usize) << 20)),
                ..PlanOptions::default()
            };
            run_plan(&domain, &problem, format, &opts, db.as_deref(), quiet)
        }
        Some(Command::Validate {
            domain,
            problem,
            plan,
            json,
            time_limit_ms,
            max_steps,
        }) => run_validate(
            &domain,
            &problem,
            &plan,
            json,
            Duration::from_millis(time_limit_ms),
            max_steps,
        ),
        Some(Command::Generate {
            what: Generated::Blocks { blocks, seed, domain },
        }) => {
            if domain {
                print!("{}", generate::BLOCKS_DOMAIN);
            } else {
                // In range: clap checked it against MAX_GENERATED_BLOCKS.
                print!("{}", generate::blocks_problem(blocks as usize, seed));
            }
            0
        }
        Some(Command::Experience(args)) => experience::run(args),
        Some(Command::Health(args)) => health::run(args),
        Some(Command::Feedback {
            plan,
            outcome,
            step,
            agent,
            note,
            db,
        }) => {
            let report = crate::feedback::Report {
                outcome: match outcome {
                    Outcome::Success => crate::feedback::Verdict::Success,
                    Outcome::Failure => crate::feedback::Verdict::Failure,
                },
                step,
                agent,
                note,
            };
            run_feedback(plan, &report, &db)
        }
    }
}

/// A command whose output goes to a pipe that closes early (`hiermap plan … | head`) ends
/// as a Unix filter does, killed quietly by SIGPIPE (the shell's 141), instead of panicking in
/// `print!`. Rust ignores SIGPIPE by default; the server keeps that (its sockets report
/// EPIPE as errors), so this is only for the one-shot commands.
fn quiet_broken_pipe() {
    #[cfg(unix)]
    // SAFETY: called once at start, before any thread is spawned; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// `hiermap feedback`: 0 kept, 1 no such plan or a report that does not fit it, 2 a base
/// that cannot be read.
fn run_feedback(id: i64, report: &crate::feedback::Report, db: &str) -> i32 {
    let x = match Experience::open(db) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
    };
    let row = match x.rt.block_on(x.store.plan_row(id)) {
        Ok(Some(r)) => r,
        Ok(None) => {
            eprintln!("hiermap: no plan {id} in {}", crate::store::postgres::redacted(db));
            return 1;
        }
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
    };
    let Some(plan) = row
        .body
        .as_deref()
        .and_then(|b| serde_json::from_str::<crate::engine::Plan>(b).ok())
    else {
        eprintln!("hiermap: plan {id} is {}: report on it once it is solved", row.status);
        return 1;
    };
    let found = match crate::feedback::interactions(&plan, report) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("hiermap: plan {id}: {e}");
            return 1;
        }
    };
    match x.rt.block_on(x.store.add_feedback(id, &plan.domain, report, &found)) {
        Ok(Some(rec)) => {
            println!("{}", serde_json::to_string_pretty(&rec).expect("a report serialises"));
            0
        }
        Ok(None) => {
            eprintln!("hiermap: no plan {id} in {}", crate::store::postgres::redacted(db));
            1
        }
        Err(e) => {
            eprintln!("hiermap: {e}");
            2
        }
    }
}

/// Default of the longest plan `hiermap validate` checks.
const MAX_PLAN_STEPS: usize = 1_000_000;

/// Default of the largest input file `plan` and `validate` read (`HIERMAP_MAX_INPUT_BYTES`).
const MAX_INPUT_BYTES: u64 = 64 << 20;

/// The input size cap: `HIERMAP_MAX_INPUT_BYTES`, else [`MAX_INPUT_BYTES`].
fn input_cap() -> Result<u64, String> {
    match std::env::var("HIERMAP_MAX_INPUT_BYTES") {
        Err(_) => Ok(MAX_INPUT_BYTES),
        Ok(v) => v
            .trim()
            .parse::<u64>()
            .ok()
            .filter(|&n| n > 0)
            .ok_or_else(|| format!("HIERMAP_MAX_INPUT_BYTES={v}: expected a positive number of bytes")),
    }
}

/// Reads an input file (`-`: stdin) of at most the input cap; text that is not UTF-8 is
/// refused with the line:column of its first bad byte.
fn read(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let cap = input_cap()?;
    let mut buf = Vec::new();
    let got = if path == Path::new("-") {
        std::io::stdin().take(cap + 1).read_to_end(&mut buf)
    } else {
        std::fs::File::open(path).and_then(|f| f.take(cap + 1).read_to_end(&mut buf))
    };
    let name = if path == Path::new("-") {
        "stdin".to_string()
    } else {
        path.display().to_string()
    };
    got.map_err(|e| format!("{name}: {e}"))?;
    if buf.len() as u64 > cap {
        return Err(format!(
            "{name}: larger than the input limit of {cap} bytes (set HIERMAP_MAX_INPUT_BYTES to change it)"
        ));
    }
    pddl::text_of(&buf).map_err(|e| format!("{name}:{e}"))?;
    String::from_utf8(buf).map_err(|e| format!("{name}: {e}"))
}

/// Why a task could not be read: bad input (exit 2), or the budget ran out first.
enum LoadError {
    Input(String),
    Stopped(Exhausted),
}

impl From<String> for LoadError {
    fn from(s: String) -> Self {
        LoadError::Input(s)
    }
}

fn at(path: &Path, e: &PddlError) -> String {
    format!("{}:{e}", path.display())
}

fn is_spatial(domain: &Path) -> bool {
    domain.extension().is_some_and(|e| e == "json")
}

fn load(domain: &Path, problem: &Path, budget: &Budget) -> Result<(Domain, Problem), LoadError> {
    if is_spatial(domain) {
        return Err(LoadError::Input(format!(
            "{}: a spatial (JSON) task: `hiermap validate` checks PDDL plans only",
            domain.display()
        )));
    }
    let fault = |path: &Path, e: PddlError| match e {
        PddlError::Stopped(x) => LoadError::Stopped(x),
        e => LoadError::Input(at(path, &e)),
    };
    let d = pddl::parse_domain_in(&read(domain)?, budget).map_err(|e| fault(domain, e))?;
    let p = pddl::parse_problem_in(&read(problem)?, &d, budget).map_err(|e| fault(problem, e))?;
    Ok((d, p))
}

/// Peak resident memory of this process (Linux), in KiB.
fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// The lead strategy and its companions: the default portfolio for an empty text, else the
/// `+`-separated strategies given (one alone searches alone).
fn parse_portfolio(text: &str) -> Result<(Strategy, Vec<Strategy>), String> {
    if text.trim().is_empty() {
        return Ok((Strategy::default(), Strategy::companions()));
    }
    let mut all = text.split('+').map(parse_strategy);
    let lead = all.next().unwrap_or(Ok(Strategy::default()))?;
    Ok((lead, all.collect::<Result<_, _>>()?))
}

fn parse_strategy(text: &str) -> Result<Strategy, String> {
    let mut s = Strategy::default();
    for item in text.split(',').map(str::trim).filter(|x| !x.is_empty()) {
        let (on, name) = match item.strip_prefix("no-") {
            Some(n) => (false, n),
            None => (true, item),
        };
        match name {
            "lazy" => s.lazy = on,
            "explore" => s.explore = on,
            "newest-first" => s.newest_first = on,
            "disturbance" => s.disturbance = on,
            "climb" => s.climb_first = on,
            "agenda" => s.agenda = on,
            "landmarks" => s.landmarks = on,
            other => {
                return Err(format!(
                    "unknown switch '{other}' (lazy, explore, newest-first, disturbance, climb, agenda, landmarks)"
                ));
            }
        }
    }
    Ok(s)
}

fn run_spatial(
    domain: &Path,
    problem: &Path,
    format: Format,
    opts: &PlanOptions,
    experience: Option<&Experience>,
    hooks: Hooks,
) -> i32 {
    let task = match read(domain)
        .and_then(|d| read(problem).map(|p| (d, p)))
        .and_then(|(d, p)| {
            spatial::load(&d, &p).map_err(|e| {
                let file = if e.message.starts_with("domain:") {
                    domain
                } else {
                    problem
                };
                format!("{}: {e}", file.display())
            })
        }) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
    };
    let base = experience.map(|x| &x.base);
    let mut plan = match planning::plan_and_keep(
        base,
        planning::Task::Spatial(&task),
        opts.clone(),
        Use::default(),
        hooks,
    ) {
        Ok((p, id)) => {
            tell_saved(id);
            p
        }
        Err(PlanningError::Engine(e @ EngineError::Unsupported(_))) => {
            eprintln!("hiermap: {}: {e}", problem.display());
            return 2;
        }
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 3;
        }
    };
    print_plan(&mut plan, format, Some(&task))
}

/// Tells a person at a terminal (on stderr: stdout holds the plan) under which id the base
/// keeps the plan; scripts read stderr for errors only.
fn tell_saved(id: Option<i64>) {
    use std::io::IsTerminal;
    if let Some(id) = id
        && std::io::stderr().is_terminal()
    {
        eprintln!("hiermap: the plan is kept as plan {id} (report how it went: hiermap feedback {id} --outcome …)");
    }
}

/// The experience base of one CLI run: a store on a small runtime of its own.
struct Experience {
    rt: tokio::runtime::Runtime,
    store: crate::store::Store,
    /// The same store and runtime, for the planning flow.
    base: planning::Experience,
}

impl Experience {
    fn open(url: &str) -> Result<Self, String> {
        // A worker thread drives the store's I/O: `Handle::block_on` (the planning flow's
        // way in) cannot drive a current-thread runtime, and would wait for ever.
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| e.to_string())?;
        let store = rt.block_on(crate::store::Store::open(url)).map_err(|e| e.to_string())?;
        let base = planning::Experience {
            store: store.clone(),
            rt: rt.handle().clone(),
        };
        Ok(Experience { rt, store, base })
    }
}

/// Prints a plan in the chosen format (SVG needs the spatial task) and gives the exit code.
fn print_plan(plan: &mut crate::engine::Plan, format: Format, task: Option<&spatial::SpatialTask>) -> i32 {
    plan.stats.peak_rss_kb = peak_rss_kb();
    match (format, task) {
        (Format::Json, _) => println!("{}", serde_json::to_string_pretty(plan).expect("plan serialises")),
        (Format::Text, _) => print!("{}", plan.to_text()),
        (Format::Ipc, _) => print!("{}", plan.to_ipc()),
        (Format::Svg, Some(t)) => print!("{}", spatial::svg::draw(t, plan)),
        (Format::Svg, None) => unreachable!("svg of a PDDL plan is refused before planning"),
    }
    if plan.status == PlanStatus::Solved { 0 } else { 1 }
}

/// A command-line run's memory when none is asked: a quarter of the machine's, at most 4 GB
/// (512 MB when the machine's is not known).
fn default_plan_memory() -> usize {
    crate::service::machine_memory().map_or(crate::engine::planner::PLAN_MEMORY_BYTES, |m| (m / 4).min(4 << 30))
}

fn run_plan(domain: &Path, problem: &Path, format: Format, opts: &PlanOptions, db: Option<&str>, quiet: bool) -> i32 {
    let mut live = progress::LiveProgress::new(quiet);
    let mut tell = |p: &crate::engine::search::Progress| live.tell(p);
    let hooks = Hooks {
        cancel: None,
        progress: Some(&mut tell),
    };
    // The time limit holds from the first byte read: reading is charged to it too.
    let budget = Budget::new(opts.time_limit, None, None);
    if let Some(Err(why)) = db.map(crate::store::check_url) {
        eprintln!("hiermap: --db {why}");
        return 2;
    }
    let experience = match db.map(Experience::open).transpose() {
        Ok(x) => x,
        Err(e) => {
            eprintln!("hiermap: --db: {e}");
            return 2;
        }
    };
    match (is_spatial(domain), is_spatial(problem)) {
        (true, true) => return run_spatial(domain, problem, format, opts, experience.as_ref(), hooks),
        (false, false) => {}
        _ => {
            eprintln!(
                "hiermap: {} and {}: one is a spatial (JSON) file and the other PDDL; give two of a kind",
                domain.display(),
                problem.display()
            );
            return 2;
        }
    }
    if format == Format::Svg {
        eprintln!("hiermap: --format svg draws spatial tasks only");
        return 2;
    }
    let (d, p) = match load(domain, problem, &budget) {
        Ok(x) => x,
        Err(LoadError::Input(e)) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
        Err(LoadError::Stopped(x)) => {
            // The task was not read to the end: its names are not known.
            let mut plan = crate::engine::planner::stopped_plan("", "", x, &budget);
            return print_plan(&mut plan, format, None);
        }
    };
    let opts = &PlanOptions {
        time_limit: budget.remaining(),
        ..opts.clone()
    };
    let base = experience.as_ref().map(|x| &x.base);
    let task = planning::Task::Pddl {
        domain: &d,
        problem: &p,
    };
    let planned = planning::plan_and_keep(base, task, opts.clone(), Use::default(), hooks);
    drop(live);
    let mut plan = match planned {
        Ok((plan, id)) => {
            tell_saved(id);
            plan
        }
        Err(PlanningError::Engine(EngineError::Pddl(e))) => {
            // Grounding meets both files: the error's place says which holds the fault.
            let file = if e.file() == Some(pddl::PddlFile::Domain) {
                domain
            } else {
                problem
            };
            eprintln!("hiermap: {}", at(file, &e));
            return 2;
        }
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 3;
        }
    };
    print_plan(&mut plan, format, None)
}

pub use crate::engine::validate::read_plan_steps;

/// `hiermap validate`: 0 valid, 1 invalid (or not checked within the time limit: `TIMEOUT`),
/// 2 bad input.
fn run_validate(domain: &Path, problem: &Path, plan: &Path, json: bool, limit: Duration, max_steps: usize) -> i32 {
    let budget = Budget::new(Some(limit), None, None);
    let timeout = |x: Exhausted| {
        if json {
            let v = serde_json::json!({"valid": false, "timeout": true, "reason": x.to_string()});
            println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
        } else {
            println!("TIMEOUT: {x} before the plan was checked to the end");
        }
        1
    };
    let (d, p) = match load(domain, problem, &budget) {
        Ok(x) => x,
        Err(LoadError::Input(e)) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
        Err(LoadError::Stopped(x)) => return timeout(x),
    };
    let steps = match read(plan).and_then(|t| read_plan_steps(&t).map_err(|e| format!("{}: {e}", plan.display()))) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("hiermap: {e}");
            return 2;
        }
    };
    if steps.len() > max_steps {
        eprintln!(
            "hiermap: {}: {} steps, more than the {max_steps} checked (--max-steps)",
            plan.display(),
            steps.len()
        );
        return 2;
    }
    let report = match validate::validate_in(&d, &p, &steps, &budget) {
        Ok(r) => r,
        Err(x) => return timeout(x),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report).expect("report serialises"));
    } else if let Some(f) = &report.failure {
        match f.step {
            Some(n) => println!(
                "INVALID step {n}: {}{}",
                f.reason,
                if f.unsatisfied.is_empty() {
                    String::new()
                } else {
                    format!(": {}", f.unsatisfied.join(" "))
                }
            ),
            None => println!("INVALID: {}: missing {}", f.reason, f.unsatisfied.join(" ")),
        }
    } else {
        println!("VALID {} steps", report.steps);
    }
    if report.valid { 0 } else { 1 }
}
