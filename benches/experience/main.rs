//! `cargo bench --bench experience`: what the experience base buys, measured in one process
//! through the planning flow the CLI and the server use ([`planning::plan_task`]: retrieve
//! candidate precedents by goal shape, plan, save), against real SQLite files in a
//! temporary folder of this run.
//!
//! 1. The same task twice, each pair on a fresh base: cold (plan and save), then warm.
//! 2. Similar tasks: a variant planned warm on a base that holds its original, against the
//!    variant planned cold on an empty base.
//! 3. Retrieval at scale: a base of N precedents (real ones from planning random blocks
//!    tasks, and many derived from them), the retrieval time per planning call, and an
//!    unrelated task's planning time with that base against an empty one.
//! 4. Fig. 2 of the paper: five spatial tasks of rising difficulty (examples/fig2), cold
//!    against warm, drawn as an SVG bar chart.
//!
//! Figures, not a verdict: each target is reported as met or missed and the exit code is 0,
//! unless `--strict` is given (then 1 when any target is missed). The run needs the benchmark
//! data (SHARED/benchmarks) and stops with exit 1, saying so, where it is not there.

use clap::Parser;
use hiermap::engine::experience::{self, Precedent};
use hiermap::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
use hiermap::engine::pddl::{self, Domain, Problem};
use hiermap::engine::plan::{Plan, PlanStatus, StepKind};
use hiermap::engine::spatial::geometry::point_segment_distance;
use hiermap::engine::spatial::search::Space;
use hiermap::engine::spatial::task::{Kind, Object};
use hiermap::engine::spatial::{self, SpatialTask};
use hiermap::engine::{Hooks, PlanOptions, planner};
use hiermap::planning::{self, Experience, Use};
use hiermap::store::{Store, Wanted};
use nalgebra::{Point2, Vector2};
use program::{BenchError, FIG2, FIG2_DOMAIN};
use serde::Serialize;
use std::collections::HashSet;
use std::fmt::Write as _;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use std::{env, fs, process};

#[derive(Parser)]
#[command(
    name = "cargo bench --bench experience --",
    about = "The experience base's benchmark: same task twice, similar tasks, retrieval at scale and the paper's Fig. 2, in one process on temporary SQLite bases (or PostgreSQL databases, --postgres)"
)]
pub struct ExperienceBenchArgs {
    /// The shared folder holding benchmarks/ (spatial/{cellsigns,simple,medium}, pddl/blocks).
    #[arg(long, default_value = "../shared")]
    shared: PathBuf,
    /// Cold/warm pairs per task (each pair on a fresh, empty base); figures are their medians.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pairs: u64,
    /// Precedents in the base of the retrieval-at-scale section.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    precedents: u64,
    /// Where to write the Fig. 2 bar chart.
    #[arg(long, value_name = "FILE", default_value = "target/experience-fig2.svg")]
    svg: PathBuf,
    /// Also write every figure to this JSON file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Exit 1 when any target is missed (without it the exit code is 0 whenever the run completed).
    #[arg(long)]
    strict: bool,
    /// Short task lists and fewer retrieval calls: a check that the program runs, not figures.
    #[arg(long)]
    quick: bool,
    /// Every base on a fresh database of this PostgreSQL server (`postgres://USER@HOST:PORT/DB`,
    /// DB an existing one to connect to; each base is made beside it and dropped after)
    /// instead of a temporary SQLite file.
    #[arg(long, value_name = "URL")]
    postgres: Option<String>,
    /// Time limit per planning run, in milliseconds.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=hiermap::cli::MAX_TIME_LIMIT_MS))]
    time_limit_ms: u64,
}

/// Targets: warm at least this many times faster than cold on the same task…
const SAME_TARGET: f64 = 20.0;
/// …and on a similar task.
const SIMILAR_TARGET: f64 = 3.0;
/// Retrieval time per call, 99th percentile, at most (ms): in process on SQLite, one round
/// trip on PostgreSQL.
const RETRIEVAL_P99_TARGET_MS: f64 = 1.0;
const RETRIEVAL_P99_TARGET_PG_MS: f64 = 2.0;
/// An unrelated task with the big base takes at most this much longer than with an empty one.
const UNRELATED_TOLERANCE: f64 = 0.10;

pub fn run(args: ExperienceBenchArgs) -> i32 {
    program::exit_code("experience", bench(&args), args.strict)
}

/// A task of either kind, parsed once.
#[derive(Clone)]
enum Job {
    Pddl { domain: Rc<Domain>, problem: Problem },
    Spatial(SpatialTask),
}

impl Job {
    fn kind(&self) -> &'static str {
        match self {
            Job::Pddl { .. } => "pddl",
            Job::Spatial(_) => "spatial",
        }
    }
}

/// A task with the set and name it is reported under.
#[derive(Clone)]
struct Named {
    set: String,
    name: String,
    job: Job,
}

/// One planning run's figures.
#[derive(Clone, Debug, Serialize)]
struct Run {
    status: String,
    planning_ms: f64,
    retrieval_ms: f64,
    /// Actions (communication steps not counted).
    length: usize,
    reused: bool,
    precedents_used: usize,
    precedents_offered: usize,
}

impl Run {
    fn solved(&self) -> bool {
        self.status == "solved"
    }

    fn of(plan: &Plan) -> Run {
        Run {
            status: status_name(plan.status).to_string(),
            planning_ms: plan.stats.planning_ms,
            retrieval_ms: plan.stats.retrieval_ms,
            length: plan.steps.iter().filter(|s| s.kind == StepKind::Action).count(),
            reused: plan.stats.reused,
            precedents_used: plan.stats.precedents_used.len(),
            precedents_offered: plan.stats.precedents_offered,
        }
    }
}

fn status_name(s: PlanStatus) -> &'static str {
    match s {
        PlanStatus::Solved => "solved",
        PlanStatus::Unsolvable => "unsolvable",
        PlanStatus::Timeout => "timeout",
        PlanStatus::Cancelled => "cancelled",
    }
}

/// An experience base in a SQLite file of this run.
struct Base {
    x: Experience,
    /// The SQLite file, or the PostgreSQL database's name.
    file: PathBuf,
}

/// The run's runtime, temporary folder and planning options.
struct Lab {
    rt: tokio::runtime::Runtime,
    dir: PathBuf,
    next: usize,
    opts: PlanOptions,
    /// The PostgreSQL server the bases are made on, if not SQLite files.
    postgres: Option<String>,
}

impl Lab {
    fn new(time_limit_ms: u64, postgres: Option<String>) -> Result<Lab, BenchError> {
        // A worker thread of its own: the pool returns a connection by spawning a task, which
        // a current-thread runtime would only run inside `Runtime::block_on`, never while
        // `planning::Experience` blocks on its handle.
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| BenchError::Io(format!("cannot start a runtime: {e}")))?;
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or_default();
        let dir = env::temp_dir().join(format!("hiermap-bench-experience-{}-{nanos}", process::id()));
        fs::create_dir_all(&dir).map_err(|e| BenchError::Io(format!("cannot create {}: {e}", dir.display())))?;
        let opts = PlanOptions {
            time_limit: Some(Duration::from_millis(time_limit_ms)),
            ..PlanOptions::default()
        };
        Ok(Lab {
            rt,
            dir,
            next: 0,
            opts,
            postgres,
        })
    }

    /// The retrieval target of the bases' backend.
    fn retrieval_target_ms(&self) -> f64 {
        if self.postgres.is_some() {
            RETRIEVAL_P99_TARGET_PG_MS
        } else {
            RETRIEVAL_P99_TARGET_MS
        }
    }

    /// A new, empty base in a file of its own.
    fn fresh(&mut self, label: &str) -> Result<Base, BenchError> {
        self.next += 1;
        let (file, url) = match &self.postgres {
            Some(server) => {
                let name = format!("bench_{}_{}_{}", label.replace('-', "_"), process::id(), self.next);
                let url = self
                    .rt
                    .block_on(hiermap::store::postgres::create_database(server, &name))
                    .map_err(|e| BenchError::Io(e.to_string()))?;
                (PathBuf::from(name), url)
            }
            None => {
                let file = self.dir.join(format!("{label}-{}.db", self.next));
                let url = format!("sqlite://{}", file.display());
                (file, url)
            }
        };
        let store = self
            .rt
            .block_on(Store::open(&url))
            .map_err(|e| BenchError::Io(e.to_string()))?;
        Ok(Base {
            x: Experience {
                store,
                rt: self.rt.handle().clone(),
            },
            file,
        })
    }

    /// Closes a base and removes its files.
    fn discard(&self, base: Base) {
        self.rt.block_on(base.x.store.close());
        if let Some(server) = &self.postgres {
            let name = base.file.display().to_string();
            let dropped = self.rt.block_on(async {
                use sqlx::Connection;
                let mut c = sqlx::PgConnection::connect(server).await?;
                // FORCE: a connection the store's pool closes on its way out may not be gone yet.
                sqlx::query(&format!("DROP DATABASE IF EXISTS \"{name}\" WITH (FORCE)"))
                    .execute(&mut c)
                    .await
            });
            if let Err(e) = dropped {
                eprintln!("note: database {name} was not dropped: {e}");
            }
            return;
        }
        for suffix in ["", "-wal", "-shm"] {
            let _ = fs::remove_file(format!("{}{suffix}", base.file.display()));
        }
    }

    /// Plans a task through the planning flow; an engine or store error is a run of its own status.
    fn plan(&self, base: Option<&Base>, job: &Job, usage: Use) -> Run {
        let task = match job {
            Job::Pddl { domain, problem } => planning::Task::Pddl { domain, problem },
            Job::Spatial(t) => planning::Task::Spatial(t),
        };
        match planning::plan_task(base.map(|b| &b.x), task, self.opts.clone(), usage, Hooks::default()) {
            Ok(plan) => Run::of(&plan),
            Err(e) => Run {
                status: format!("error: {e}"),
                planning_ms: f64::NAN,
                retrieval_ms: f64::NAN,
                length: 0,
                reused: false,
                precedents_used: 0,
                precedents_offered: 0,
            },
        }
    }

    /// The plan itself (for a spatial task's path), from scratch and without a base.
    fn plan_spatial(&self, t: &SpatialTask) -> Option<Plan> {
        spatial::plan_spatial(t, self.opts.time_limit, None, None)
            .ok()
            .filter(|p| p.status == PlanStatus::Solved)
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.dir);
    }
}

/// Where the benchmark data is.
struct Data {
    spatial: PathBuf,
    blocks: PathBuf,
}

const SPATIAL_SETS: [&str; 3] = ["cellsigns", "simple", "medium"];

impl Data {
    fn locate(shared: &Path) -> Result<Data, BenchError> {
        let bench = shared.join("benchmarks");
        let spatial = bench.join("spatial");
        let blocks = bench.join("pddl/blocks");
        let mut needed: Vec<PathBuf> = SPATIAL_SETS
            .iter()
            .map(|s| spatial.join(s).join("domain.json"))
            .collect();
        needed.push(blocks.join("domain.pddl"));
        let missing: Vec<String> = needed
            .iter()
            .filter(|p| !p.is_file())
            .map(|p| p.display().to_string())
            .collect();
        if !missing.is_empty() {
            return Err(BenchError::Data(format!(
                "no benchmark data at {}: {} not found. This benchmark plans the spatial sets {} and the \
                 blocks tasks of SHARED/benchmarks; run it from the repository's root with ../shared beside \
                 it, or give --shared DIR",
                bench.display(),
                missing.join(", "),
                SPATIAL_SETS.join(", ")
            )));
        }
        Ok(Data { spatial, blocks })
    }
}

fn read(path: &Path) -> Result<String, BenchError> {
    fs::read_to_string(path).map_err(|e| BenchError::Io(format!("{}: {e}", path.display())))
}

fn load_spatial(domain: &Path, task: &Path) -> Result<SpatialTask, BenchError> {
    spatial::load(&read(domain)?, &read(task)?).map_err(|e| BenchError::Data(format!("{}: {e}", task.display())))
}

fn parse_problem(text: &str, domain: &Domain, what: &str) -> Result<Problem, BenchError> {
    pddl::parse_problem(text, domain).map_err(|e| BenchError::Data(format!("{what}: {e}")))
}

/// Files `taskN.json` / `taskNN.pddl` of a folder (no variants like task01_1), by number.
fn numbered_tasks(dir: &Path, ext: &str) -> Result<Vec<(u32, PathBuf)>, BenchError> {
    let entries = fs::read_dir(dir).map_err(|e| BenchError::Io(format!("{}: {e}", dir.display())))?;
    let mut out: Vec<(u32, PathBuf)> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let file = p.file_name()?.to_str()?;
            let n = file.strip_prefix("task")?.strip_suffix(ext)?;
            (!n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
                .then(|| n.parse().ok())
                .flatten()
                .map(|n| (n, p.clone()))
        })
        .collect();
    out.sort();
    Ok(out)
}

fn file_stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The tasks of section 1 (and the pool section 2 draws from).
struct Tasks {
    spatial: Vec<Named>,
    blocks: Vec<Named>,
    blocks_domain: Rc<Domain>,
    /// The problem texts of `blocks`, in order.
    blocks_texts: Vec<String>,
}

fn load_tasks(data: &Data, quick: bool) -> Result<Tasks, BenchError> {
    let mut spatial_tasks = vec![];
    for set in SPATIAL_SETS {
        let dir = data.spatial.join(set);
        let files = numbered_tasks(&dir, ".json")?;
        let keep = if quick { 1 } else { usize::MAX };
        for (_, f) in files.into_iter().take(keep) {
            spatial_tasks.push(Named {
                set: set.to_string(),
                name: file_stem(&f),
                job: Job::Spatial(load_spatial(&dir.join("domain.json"), &f)?),
            });
        }
    }
    let domain_file = data.blocks.join("domain.pddl");
    let blocks_domain_text = read(&domain_file)?;
    let blocks_domain = Rc::new(
        pddl::parse_domain(&blocks_domain_text)
            .map_err(|e| BenchError::Data(format!("{}: {e}", domain_file.display())))?,
    );
    let last = if quick { 11 } else { 35 };
    let mut blocks = vec![];
    let mut blocks_texts = vec![];
    for (n, f) in numbered_tasks(&data.blocks, ".pddl")? {
        if !(10..=last).contains(&n) {
            continue;
        }
        let text = read(&f)?;
        let problem = parse_problem(&text, &blocks_domain, &f.display().to_string())?;
        blocks.push(Named {
            set: "blocks".into(),
            name: file_stem(&f),
            job: Job::Pddl {
                domain: blocks_domain.clone(),
                problem,
            },
        });
        blocks_texts.push(text);
    }
    if blocks.is_empty() {
        return Err(BenchError::Data(format!(
            "{}: no task10.pddl … task35.pddl",
            data.blocks.display()
        )));
    }
    Ok(Tasks {
        spatial: spatial_tasks,
        blocks,
        blocks_domain,
        blocks_texts,
    })
}

// ---------------------------------------------------------------- figures

fn median(v: &[f64]) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Nearest-rank percentile (`q` in 0..=100).
fn percentile(v: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q / 100.0) * v.len() as f64).ceil().max(1.0) as usize;
    v[rank.min(v.len()) - 1]
}

fn ratio(cold: f64, warm: f64) -> f64 {
    if warm > 0.0 { cold / warm } else { f64::NAN }
}

fn fmt_ratio(r: f64) -> String {
    if r.is_finite() { format!("{r:.1}x") } else { "-".into() }
}

fn fmt_ms(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v < 10.0 {
        format!("{v:.3}")
    } else {
        format!("{v:.1}")
    }
}

fn verdict(ok: bool) -> &'static str {
    if ok { "pass" } else { "FAIL" }
}

fn flush() {
    let _ = io::stdout().flush();
}

/// Cold and warm figures of one task or variant over its pairs.
#[derive(Clone, Debug, Default, Serialize)]
struct Pairs {
    cold: Vec<Run>,
    warm: Vec<Run>,
}

impl Pairs {
    fn cold_ms(&self) -> f64 {
        median(&self.cold.iter().map(|r| r.planning_ms).collect::<Vec<_>>())
    }
    fn warm_ms(&self) -> f64 {
        median(&self.warm.iter().map(|r| r.planning_ms).collect::<Vec<_>>())
    }
    fn ratio(&self) -> f64 {
        ratio(self.cold_ms(), self.warm_ms())
    }
    fn reused(&self) -> usize {
        self.warm.iter().filter(|r| r.reused).count()
    }
    fn used(&self) -> usize {
        self.warm.iter().filter(|r| r.precedents_used > 0).count()
    }
    /// A status that is not `solved`, if any run had one.
    fn failure(&self) -> Option<String> {
        self.cold
            .iter()
            .map(|r| ("cold", r))
            .chain(self.warm.iter().map(|r| ("warm", r)))
            .find(|(_, r)| !r.solved())
            .map(|(which, r)| format!("{which} {}", r.status))
    }
    fn lengths(&self) -> (usize, usize) {
        let max = |v: &[Run]| v.iter().map(|r| r.length).max().unwrap_or(0);
        (max(&self.cold), max(&self.warm))
    }
    /// Warm no longer than cold, pair by pair.
    fn length_ok(&self) -> bool {
        self.cold.iter().zip(&self.warm).all(|(c, w)| w.length <= c.length)
    }
}

// ---------------------------------------------------------------- 1. same task twice

#[derive(Debug, Serialize)]
struct SameRow {
    set: String,
    task: String,
    kind: &'static str,
    cold_ms: f64,
    warm_ms: f64,
    ratio: f64,
    cold_length: usize,
    warm_length: usize,
    warm_not_longer: bool,
    reused: usize,
    retrieval_cold_ms: f64,
    retrieval_warm_ms: f64,
    pass: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    failure: Option<String>,
    runs: Pairs,
}

fn same_task(lab: &mut Lab, tasks: &[Named], pairs: u64) -> Result<Vec<SameRow>, BenchError> {
    println!(
        "\n== 1. same task twice: {pairs} pair(s) per task, each on a fresh empty base: cold (plan + save), then warm (reuse) =="
    );
    println!(
        "planning_ms medians; retrieval_ms (outside planning_ms) separately; target warm >= {SAME_TARGET}x faster"
    );
    println!(
        "{:<10} {:<7} {:>9} {:>9} {:>8} {:>8} {:>7} {:>9} {:>9}  {:<5}",
        "set", "task", "cold ms", "warm ms", "ratio", "len c/w", "reused", "retr c ms", "retr w ms", "20x"
    );
    let mut rows = vec![];
    for t in tasks {
        let mut p = Pairs::default();
        for _ in 0..pairs {
            let base = lab.fresh("same")?;
            p.cold.push(lab.plan(Some(&base), &t.job, Use::default()));
            p.warm.push(lab.plan(Some(&base), &t.job, Use::default()));
            lab.discard(base);
        }
        let (lc, lw) = p.lengths();
        let r = p.ratio();
        let failure = p.failure();
        let pass = failure.is_none() && p.length_ok() && r >= SAME_TARGET;
        let retr = |v: &[Run]| median(&v.iter().map(|r| r.retrieval_ms).collect::<Vec<_>>());
        let row = SameRow {
            set: t.set.clone(),
            task: t.name.clone(),
            kind: t.job.kind(),
            cold_ms: p.cold_ms(),
            warm_ms: p.warm_ms(),
            ratio: r,
            cold_length: lc,
            warm_length: lw,
            warm_not_longer: p.length_ok(),
            reused: p.reused(),
            retrieval_cold_ms: retr(&p.cold),
            retrieval_warm_ms: retr(&p.warm),
            pass,
            failure,
            runs: p,
        };
        println!(
            "{:<10} {:<7} {:>9} {:>9} {:>8} {:>8} {:>7} {:>9} {:>9}  {:<5}{}",
            row.set,
            row.task,
            fmt_ms(row.cold_ms),
            fmt_ms(row.warm_ms),
            fmt_ratio(row.ratio),
            format!("{lc}/{lw}{}", if row.warm_not_longer { "" } else { "!" }),
            format!("{}/{pairs}", row.reused),
            fmt_ms(row.retrieval_cold_ms),
            fmt_ms(row.retrieval_warm_ms),
            verdict(row.pass),
            row.failure.as_ref().map_or(String::new(), |f| format!("  ({f})"))
        );
        flush();
        rows.push(row);
    }
    for kind in ["pddl", "spatial"] {
        let of_kind: Vec<&SameRow> = rows.iter().filter(|r| r.kind == kind).collect();
        if of_kind.is_empty() {
            continue;
        }
        let ratios: Vec<f64> = of_kind.iter().map(|r| r.ratio).collect();
        let reused: usize = of_kind.iter().map(|r| r.reused).sum();
        println!(
            "  {kind}: {}/{} tasks meet {SAME_TARGET}x; median ratio {}, min {}; warm runs reused {reused}/{}; warm longer than cold: {}",
            of_kind.iter().filter(|r| r.pass).count(),
            of_kind.len(),
            fmt_ratio(median(&ratios)),
            fmt_ratio(
                ratios
                    .iter()
                    .copied()
                    .filter(|x| x.is_finite())
                    .fold(f64::INFINITY, f64::min)
            ),
            of_kind.len() as u64 * pairs,
            of_kind.iter().filter(|r| !r.warm_not_longer).count()
        );
        if kind == "spatial" && of_kind.iter().all(|r| r.retrieval_warm_ms == 0.0) {
            println!("  note: plan_task recorded no retrieval for spatial tasks (retrieval_ms 0)");
        }
        if kind == "spatial" && reused == 0 {
            println!(
                "  note: no spatial warm run reused a precedent (stats.reused = false on every one): the spatial rows \
                 compare two plans made from scratch"
            );
        }
    }
    let passed = rows.iter().filter(|r| r.pass).count();
    println!(
        "same task twice: {passed}/{} tasks meet the {SAME_TARGET}x target ({} missed)",
        rows.len(),
        rows.len() - passed
    );
    Ok(rows)
}

// ---------------------------------------------------------------- 2. similar tasks

/// Renames the tokens of a PDDL text that `rename` maps (case-insensitively); comments stay.
fn rename_tokens(text: &str, rename: &std::collections::HashMap<String, String>) -> String {
    let mut out = String::with_capacity(text.len() + 64);
    let mut token = String::new();
    let mut comment = false;
    let put = |out: &mut String, token: &mut String| {
        match rename.get(&token.to_ascii_lowercase()) {
            Some(n) => out.push_str(n),
            None => out.push_str(token),
        }
        token.clear();
    };
    for c in text.chars() {
        if comment {
            out.push(c);
            comment = c != '\n';
        } else if c == ';' {
            put(&mut out, &mut token);
            out.push(c);
            comment = true;
        } else if c.is_whitespace() || c == '(' || c == ')' {
            put(&mut out, &mut token);
            out.push(c);
        } else {
            token.push(c);
        }
    }
    put(&mut out, &mut token);
    out
}

/// A random permutation of `0..n`.
fn shuffled(n: usize, rng: &mut Rng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        v.swap(i, rng.below(i + 1));
    }
    v
}

/// (a) Every object of a PDDL problem renamed, consistently, to names in a shuffled order.
fn pddl_renamed(text: &str, problem: &Problem, seed: u64) -> String {
    let mut rng = Rng::new(seed);
    let order = shuffled(problem.objects.len(), &mut rng);
    let rename = problem
        .objects
        .iter()
        .zip(order)
        .map(|(o, k)| (o.name.to_ascii_lowercase(), format!("obj{}", k + 1)))
        .collect();
    rename_tokens(text, &rename)
}

/// Inserts `extra` right after the first `(:section` of a PDDL text (case-insensitively).
fn insert_after(text: &str, section: &str, extra: &str) -> Option<String> {
    let at = text.to_ascii_lowercase().find(section)? + section.len();
    Some(format!("{}{extra}{}", &text[..at], &text[at..]))
}

const EXTRA_BLOCK: &str = "extra-block";

/// (b) One more block, on the table and clear, that the goal does not mention.
fn pddl_extra_block(text: &str) -> Option<String> {
    let t = insert_after(text, "(:objects", &format!(" {EXTRA_BLOCK}"))?;
    insert_after(&t, "(:init", &format!(" (ontable {EXTRA_BLOCK}) (clear {EXTRA_BLOCK})"))
}

/// (c) Every object but the agent renamed (kinds kept; names keep their kind's prefix).
fn spatial_renamed(t: &SpatialTask, seed: u64) -> Option<SpatialTask> {
    let others: Vec<usize> = (1..t.objects.len()).collect();
    if others.is_empty() {
        return None;
    }
    let mut rng = Rng::new(seed);
    let order = shuffled(others.len(), &mut rng);
    let mut v = t.clone();
    for (&i, k) in others.iter().zip(order) {
        let prefix = match t.objects[i].kind {
            Kind::Table => "table",
            Kind::Block => "block",
            Kind::Agent => "agent",
            Kind::Obstacle => "thing",
        };
        v.objects[i].name = format!("{prefix}-r{}", k + 1);
    }
    v.name = format!("{} (renamed)", t.name);
    Some(v)
}

/// Is the agent's disc free at `p` (inside the map, off walls, tables and blocks)?
fn free_at(t: &SpatialTask, p: &Point2<f64>) -> bool {
    let r = t.agent().r;
    if p.x < r || p.y < r || p.x > t.size.x - r || p.y > t.size.y - r {
        return false;
    }
    Space::new(t).is_ok_and(|space| space.free_move(&space.start(), p, p))
}

/// (d) Start and goal point moved by the same small offset, both still in free space, and
/// the engine able to solve the variant from scratch. Returns the offset too.
fn spatial_moved(lab: &Lab, t: &SpatialTask) -> Option<(SpatialTask, Vector2<f64>)> {
    let s = (t.size.x.max(t.size.y) / 25.0).round().max(4.0);
    let dirs = [
        (1.0, 0.0),
        (0.0, 1.0),
        (-1.0, 0.0),
        (0.0, -1.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (1.0, -1.0),
        (-1.0, 1.0),
    ];
    for k in [1.0, 2.0, 0.5] {
        for (dx, dy) in dirs {
            let d = Vector2::new(dx * s * k, dy * s * k);
            let mut v = t.clone();
            v.objects[0].pos += d;
            v.goal_point = t.goal_point.map(|g| g + d);
            if !free_at(&v, &v.objects[0].pos) || v.goal_point.is_some_and(|g| !free_at(&v, &g)) {
                continue;
            }
            if lab.plan_spatial(&v).is_some() {
                v.name = format!("{} (moved by {:+.0}, {:+.0})", t.name, d.x, d.y);
                return Some((v, d));
            }
        }
    }
    None
}

/// (e) One more block that the goal does not mention, on the floor in free space, as far
/// from the original plan's path as the map allows. Returns where it was put.
fn spatial_extra_block(lab: &Lab, t: &SpatialTask) -> Option<(SpatialTask, Point2<f64>)> {
    let plan = lab.plan_spatial(t)?;
    let mut path = vec![t.agent().pos];
    path.extend(
        plan.steps
            .iter()
            .filter_map(|s| s.state.as_ref())
            .map(|s| Point2::new(s.x, s.y)),
    );
    let ra = t.agent().r;
    let rb = 0.8 * ra;
    let from_path = |p: &Point2<f64>| {
        path.windows(2)
            .map(|w| point_segment_distance(p, &w[0], &w[1]))
            .fold((path[0] - p).norm(), f64::min)
    };
    let step = t.size.x.max(t.size.y) / 40.0;
    let mut best: Option<(f64, Point2<f64>)> = None;
    let (nx, ny) = ((t.size.x / step) as usize, (t.size.y / step) as usize);
    for i in 1..nx {
        for j in 1..ny {
            let p = Point2::new(i as f64 * step, j as f64 * step);
            // Room around it for the agent to pass, off every wall and object, and off the goal point.
            let clear = rb + 2.0 * ra;
            let off_walls = t.walls.iter().all(|w| w.point_distance(&p) >= clear);
            let off_objects = t.objects.iter().all(|o| (o.pos - p).norm() >= o.r + clear);
            let off_goal = t.goal_point.is_none_or(|g| (g - p).norm() >= t.tolerance + clear);
            let inside = p.x >= clear && p.y >= clear && p.x <= t.size.x - clear && p.y <= t.size.y - clear;
            if !(off_walls && off_objects && off_goal && inside) {
                continue;
            }
            let d = from_path(&p);
            if d >= rb + 3.0 * ra && best.is_none_or(|(bd, _)| d > bd) {
                best = Some((d, p));
            }
        }
    }
    let (_, p) = best?;
    let mut v = t.clone();
    v.objects.push(Object {
        name: "block-extra".into(),
        kind: Kind::Block,
        pos: p,
        r: rb,
    });
    v.name = format!("{} (+ block-extra)", t.name);
    Some((v, p))
}

/// An original task and a variant of it.
struct Variant {
    label: &'static str,
    base: String,
    detail: String,
    original: Job,
    variant: Job,
}

impl Variant {
    fn of(label: &'static str, base: &str, detail: String, task: &Named, variant: Job) -> Variant {
        Variant {
            label,
            base: base.to_string(),
            detail,
            original: task.job.clone(),
            variant,
        }
    }
}

fn variants(lab: &Lab, tasks: &Tasks, quick: bool) -> Result<(Vec<Variant>, Vec<String>), BenchError> {
    let mut out = vec![];
    let mut skipped = vec![];
    let blocks_base: &[&str] = if quick {
        &["task10"]
    } else {
        &["task10", "task15", "task20", "task25", "task30", "task35"]
    };
    let d = &tasks.blocks_domain;
    for (k, (t, text)) in tasks.blocks.iter().zip(&tasks.blocks_texts).enumerate() {
        if !blocks_base.contains(&t.name.as_str()) {
            continue;
        }
        let Job::Pddl { problem, .. } = &t.job else { continue };
        let base = format!("blocks/{}", t.name);
        let of = |label, detail, text: &str, what: &str| -> Result<Variant, BenchError> {
            let problem = parse_problem(text, d, &format!("{base} {what}"))?;
            let variant = Job::Pddl {
                domain: d.clone(),
                problem,
            };
            Ok(Variant::of(label, &base, detail, t, variant))
        };
        let renamed = pddl_renamed(text, problem, 17 + k as u64);
        let detail = format!("{} objects renamed", problem.objects.len());
        out.push(of("(a) blocks: renamed", detail, &renamed, "renamed")?);
        match pddl_extra_block(text) {
            Some(extra) => {
                let detail = format!("+ {EXTRA_BLOCK} on the table");
                out.push(of("(b) blocks: +1 block", detail, &extra, &format!("+ {EXTRA_BLOCK}"))?)
            }
            None => skipped.push(format!("(b) {base}: no (:objects or (:init section to extend")),
        }
    }
    let spatial_base: &[(&str, &str)] = if quick {
        &[("simple", "task2"), ("medium", "task1")]
    } else {
        &[
            ("simple", "task1"),
            ("simple", "task2"),
            ("simple", "task3"),
            ("simple", "task4"),
            ("simple", "task5"),
            ("simple", "task6"),
            ("simple", "task7"),
            ("simple", "task8"),
            ("medium", "task1"),
            ("medium", "task2"),
        ]
    };
    for (k, t) in tasks.spatial.iter().enumerate() {
        if !spatial_base.contains(&(t.set.as_str(), t.name.as_str())) {
            continue;
        }
        let Job::Spatial(st) = &t.job else { continue };
        let base = format!("{}/{}", t.set, t.name);
        let of = |label, detail, v| Variant::of(label, &base, detail, t, Job::Spatial(v));
        match spatial_renamed(st, 31 + k as u64) {
            Some(v) => {
                let detail = match st.objects.len() - 1 {
                    1 => "1 object renamed".to_string(),
                    n => format!("{n} objects renamed"),
                };
                out.push(of("(c) spatial: renamed", detail, v))
            }
            None => skipped.push(format!("(c) {base}: no object besides the agent to rename")),
        }
        match spatial_moved(lab, st) {
            Some((v, d)) => out.push(of(
                "(d) spatial: moved",
                format!("start and goal {:+.0},{:+.0}", d.x, d.y),
                v,
            )),
            None => skipped.push(format!(
                "(d) {base}: no small offset keeps start and goal free and the task solvable"
            )),
        }
        match spatial_extra_block(lab, st) {
            Some((v, p)) => out.push(of(
                "(e) spatial: +1 block",
                format!("block-extra at {:.0},{:.0}", p.x, p.y),
                v,
            )),
            None => skipped.push(format!("(e) {base}: no free place away from the path")),
        }
    }
    Ok((out, skipped))
}

#[derive(Debug, Serialize)]
struct SimilarRow {
    variant: &'static str,
    base: String,
    detail: String,
    cold_ms: f64,
    warm_ms: f64,
    ratio: f64,
    reused: usize,
    precedents_used_nonempty: usize,
    pass: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    failure: Option<String>,
    runs: Pairs,
}

fn similar(lab: &mut Lab, tasks: &Tasks, pairs: u64, quick: bool) -> Result<Vec<SimilarRow>, BenchError> {
    println!(
        "\n== 2. similar tasks: the original planned cold (saved), then the variant warm on that base; \
         against the variant cold on an empty base ({pairs} pair(s)) =="
    );
    let (list, skipped) = variants(lab, tasks, quick)?;
    println!("target warm >= {SIMILAR_TARGET}x faster than cold, with precedents_used non-empty");
    println!(
        "{:<22} {:<14} {:<26} {:>9} {:>9} {:>8} {:>7} {:>6}  {:<5}",
        "variant", "of", "detail", "cold ms", "warm ms", "ratio", "reused", "used", "3x"
    );
    let mut rows = vec![];
    for v in list {
        let mut p = Pairs::default();
        for _ in 0..pairs {
            let with = lab.fresh("similar")?;
            let original = lab.plan(Some(&with), &v.original, Use::default());
            let mut warm = lab.plan(Some(&with), &v.variant, Use::default());
            if !original.solved() {
                warm.status = format!("{} (original {})", warm.status, original.status);
            }
            lab.discard(with);
            let empty = lab.fresh("similar")?;
            p.cold.push(lab.plan(Some(&empty), &v.variant, Use::default()));
            lab.discard(empty);
            p.warm.push(warm);
        }
        let r = p.ratio();
        let failure = p.failure();
        let pass = failure.is_none() && r >= SIMILAR_TARGET && p.used() == p.warm.len();
        let row = SimilarRow {
            variant: v.label,
            base: v.base,
            detail: v.detail,
            cold_ms: p.cold_ms(),
            warm_ms: p.warm_ms(),
            ratio: r,
            reused: p.reused(),
            precedents_used_nonempty: p.used(),
            pass,
            failure,
            runs: p,
        };
        println!(
            "{:<22} {:<14} {:<26} {:>9} {:>9} {:>8} {:>7} {:>6}  {:<5}{}",
            row.variant,
            row.base,
            row.detail,
            fmt_ms(row.cold_ms),
            fmt_ms(row.warm_ms),
            fmt_ratio(row.ratio),
            format!("{}/{pairs}", row.reused),
            format!("{}/{pairs}", row.precedents_used_nonempty),
            verdict(row.pass),
            row.failure.as_ref().map_or(String::new(), |f| format!("  ({f})"))
        );
        flush();
        rows.push(row);
    }
    for s in &skipped {
        println!("  not generated: {s}");
    }
    for prefix in ["(a)", "(b)", "(c)", "(d)", "(e)"] {
        let of: Vec<&SimilarRow> = rows.iter().filter(|r| r.variant.starts_with(prefix)).collect();
        if let Some(first) = of.first() {
            println!(
                "  {}: {}/{} meet {SIMILAR_TARGET}x; median ratio {}; warm runs reused {}/{}",
                first.variant,
                of.iter().filter(|r| r.pass).count(),
                of.len(),
                fmt_ratio(median(&of.iter().map(|r| r.ratio).collect::<Vec<_>>())),
                of.iter().map(|r| r.reused).sum::<usize>(),
                of.len() as u64 * pairs
            );
        }
    }
    let passed = rows.iter().filter(|r| r.pass).count();
    println!(
        "similar tasks: {passed}/{} variants meet the {SIMILAR_TARGET}x target ({} missed)",
        rows.len(),
        rows.len() - passed
    );
    Ok(rows)
}

// ---------------------------------------------------------------- 3. retrieval at scale

/// The precedent with its roles renumbered by `perm` (atoms kept in sorted order).
fn permuted(p: &Precedent, rng: &mut Rng) -> Precedent {
    let perm = shuffled(p.roles.len(), rng);
    let mut roles = p.roles.clone();
    for (i, &k) in perm.iter().enumerate() {
        roles[k] = p.roles[i].clone();
    }
    let map = |atoms: &[experience::RoleAtom]| {
        let mut v: Vec<experience::RoleAtom> = atoms
            .iter()
            .map(|a| experience::RoleAtom {
                pred: a.pred.clone(),
                roles: a.roles.iter().map(|&r| perm[r as usize] as u32).collect(),
            })
            .collect();
        v.sort();
        v
    };
    Precedent {
        domain: p.domain.clone(),
        roles,
        conditions: map(&p.conditions),
        effects: map(&p.effects),
        columns: p
            .columns
            .iter()
            .map(|c| experience::Column {
                action: c.action.clone(),
                roles: c.roles.iter().map(|&r| perm[r as usize] as u32).collect(),
                agent: c.agent.map(|a| perm[a as usize] as u32),
                params: c.params.clone(),
                communicate: c.communicate,
            })
            .collect(),
        label: p.label.clone(),
        // Its words name roles by the old numbering: a renumbered precedent explains afresh.
        words: None,
        known_id: Default::default(),
    }
}

/// The precedent for a smaller goal: a few of its effects left out (another goal shape).
fn reduced(p: &Precedent, rng: &mut Rng) -> Option<Precedent> {
    if p.effects.len() < 2 {
        return None;
    }
    let mut q = p.clone();
    let drop = 1 + rng.below((p.effects.len() - 1).min(3));
    for _ in 0..drop {
        q.effects.remove(rng.below(q.effects.len()));
    }
    Some(q)
}

/// The same structure under another (made-up) domain fingerprint.
fn foreign(p: &Precedent, k: usize) -> Precedent {
    const NAMES: [&str; 6] = ["depot", "logistics", "kitchen", "warehouse", "gripper", "rovers"];
    let tail = p.domain.find('[').map_or("[]", |i| &p.domain[i..]);
    Precedent {
        domain: format!("{}-{}{tail}", NAMES[k % NAMES.len()], k / NAMES.len()),
        // Another structure: another id.
        known_id: Default::default(),
        ..p.clone()
    }
}

#[derive(Debug, Serialize)]
struct RetrievalFigures {
    calls: usize,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    reused: usize,
    mean_offered: f64,
}

impl RetrievalFigures {
    fn of(runs: &[Run]) -> RetrievalFigures {
        let ms: Vec<f64> = runs.iter().map(|r| r.retrieval_ms).collect();
        RetrievalFigures {
            calls: runs.len(),
            p50_ms: percentile(&ms, 50.0),
            p99_ms: percentile(&ms, 99.0),
            max_ms: percentile(&ms, 100.0),
            reused: runs.iter().filter(|r| r.reused).count(),
            mean_offered: runs.iter().map(|r| r.precedents_offered as f64).sum::<f64>() / runs.len().max(1) as f64,
        }
    }
}

#[derive(Debug, Serialize)]
struct QueryFigures {
    calls: usize,
    p50_ms: f64,
    p99_ms: f64,
}

#[derive(Debug, Serialize)]
struct Unrelated {
    task: String,
    runs: usize,
    /// Medians of retrieval + planning, and of each part.
    big_total_ms: f64,
    empty_total_ms: f64,
    big_planning_ms: f64,
    empty_planning_ms: f64,
    big_retrieval_ms: f64,
    empty_retrieval_ms: f64,
    /// big / empty, of the totals.
    ratio: f64,
    pass: bool,
}

#[derive(Debug, Serialize)]
struct Scale {
    precedents: i64,
    real: usize,
    permuted: usize,
    reduced: usize,
    foreign: usize,
    fill_ms: f64,
    file_mb: f64,
    /// Calls that were offered precedents (their goal's shape is in the base), and the others.
    in_base: RetrievalFigures,
    not_in_base: RetrievalFigures,
    all: RetrievalFigures,
    /// The store query alone, on shapes in the base.
    query: QueryFigures,
    retrieval_pass: bool,
    unrelated: Unrelated,
}

fn blocks_job(domain: &Rc<Domain>, n: usize, seed: u64) -> Result<Named, BenchError> {
    let text = blocks_problem(n, seed);
    Ok(Named {
        set: "random-blocks".into(),
        name: format!("{n}-seed{seed}"),
        job: Job::Pddl {
            domain: domain.clone(),
            problem: parse_problem(&text, domain, &format!("random blocks {n} seed {seed}"))?,
        },
    })
}

fn scale(lab: &mut Lab, n: usize, quick: bool) -> Result<Scale, BenchError> {
    println!("\n== 3. retrieval at scale: a base of {n} precedents ==");
    let domain = Rc::new(
        pddl::parse_domain(BLOCKS_DOMAIN).map_err(|e| BenchError::Data(format!("hiermap's blocks domain: {e}")))?,
    );
    const SIZES: [usize; 8] = [6, 8, 10, 12, 14, 16, 18, 20];
    let real_tasks = (if quick { 4 } else { 24 }).min(n);
    let big = lab.fresh("scale")?;
    let t0 = Instant::now();
    // Real precedents: random blocks tasks planned and saved through the planning flow.
    let mut in_base = vec![];
    let mut reals: Vec<Precedent> = vec![];
    for k in 0..real_tasks {
        let t = blocks_job(&domain, SIZES[k % SIZES.len()], 1 + k as u64)?;
        let Job::Pddl { problem, .. } = &t.job else {
            unreachable!()
        };
        let task = planning::Task::Pddl {
            domain: &domain,
            problem,
        };
        let plan = planning::plan_task(Some(&big.x), task, lab.opts.clone(), Use::default(), Hooks::default())
            .map_err(|e| BenchError::Io(format!("{}: {e}", t.name)))?;
        if let Ok(Some(p)) = planner::precedent_of(&domain, problem, &plan) {
            reals.push(p);
            in_base.push(t);
        }
    }
    if reals.is_empty() {
        return Err(BenchError::Io("no random blocks task left a precedent".into()));
    }
    // Derived ones: roles renumbered (same goal shape, another id), goals reduced (another
    // shape), and structures under made-up domain fingerprints.
    let mut seen: HashSet<String> = reals.iter().map(experience::precedent_id).collect();
    let mut rng = Rng::new(2024);
    let (mut n_perm, mut n_red, mut n_for) = (0, 0, 0);
    let mut batch: Vec<Precedent> = vec![];
    // The real plans also left the precedents of their parts: the base is filled up to n.
    let stored = lab
        .rt
        .block_on(big.x.store.precedent_count())
        .map_err(|e| BenchError::Io(e.to_string()))?;
    let need = n.saturating_sub(stored.max(0) as usize);
    let mut made = 0;
    let mut attempts = 0;
    while made < need && attempts < need * 50 + 1000 {
        attempts += 1;
        let p = &reals[rng.below(reals.len())];
        let (q, kind) = match attempts % 3 {
            0 => (permuted(p, &mut rng), 0),
            1 => match reduced(p, &mut rng) {
                Some(r) => (permuted(&r, &mut rng), 1),
                None => continue,
            },
            _ => {
                let base = if rng.below(2) == 0 {
                    reduced(p, &mut rng).unwrap_or_else(|| p.clone())
                } else {
                    p.clone()
                };
                (foreign(&permuted(&base, &mut rng), rng.below(60)), 2)
            }
        };
        if !seen.insert(experience::precedent_id(&q)) {
            continue;
        }
        match kind {
            0 => n_perm += 1,
            1 => n_red += 1,
            _ => n_for += 1,
        }
        made += 1;
        batch.push(q);
        if batch.len() == 1000 {
            lab.rt
                .block_on(big.x.store.save_precedents(&batch))
                .map_err(|e| BenchError::Io(e.to_string()))?;
            batch.clear();
        }
    }
    lab.rt
        .block_on(big.x.store.save_precedents(&batch))
        .map_err(|e| BenchError::Io(e.to_string()))?;
    let fill_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let count = lab
        .rt
        .block_on(big.x.store.precedent_count())
        .map_err(|e| BenchError::Io(e.to_string()))?;
    let file_mb = ["", "-wal"]
        .iter()
        .filter_map(|s| fs::metadata(format!("{}{s}", big.file.display())).ok())
        .map(|m| m.len() as f64)
        .sum::<f64>()
        / 1e6;
    println!(
        "base: {count} precedents ({} real from planning random blocks tasks through plan_task and {} of their parts, \
         {n_perm} with roles renumbered, {n_red} with reduced goals, {n_for} under {} made-up domain fingerprints); filled in {:.2} s, {:.1} MB",
        reals.len(),
        stored as usize - reals.len().min(stored as usize),
        60.min(n_for),
        fill_ms / 1000.0,
        file_mb
    );
    // Retrieval per planning call: tasks whose goal shape is in the base and tasks whose is not.
    // Enough calls that the p99 is the tenth slowest, not the second: one preempted call
    // must not decide it.
    let calls = if quick { 40 } else { 1000 };
    let mut others = vec![];
    for k in 0..in_base.len() {
        others.push(blocks_job(&domain, SIZES[k % SIZES.len()], 10_000 + k as u64)?);
    }
    let probe = Use {
        reuse: true,
        save: false,
    };
    let (mut hits, mut misses) = (vec![], vec![]);
    for i in 0..calls {
        if i % 2 == 0 {
            hits.push(lab.plan(Some(&big), &in_base[(i / 2) % in_base.len()].job, probe));
        } else {
            misses.push(lab.plan(Some(&big), &others[(i / 2) % others.len()].job, probe));
        }
    }
    // Whether a goal shape is in the base is what retrieval found: a new random task's goal may
    // have the shape of a stored (reduced) precedent too.
    let all: Vec<Run> = hits.iter().chain(&misses).cloned().collect();
    let (found, none): (Vec<Run>, Vec<Run>) = all.iter().cloned().partition(|r| r.precedents_offered > 0);
    let (fh, fm, fa) = (
        RetrievalFigures::of(&found),
        RetrievalFigures::of(&none),
        RetrievalFigures::of(&all),
    );
    println!(
        "retrieval_ms over {calls} planning calls, alternating the {} tasks just planned and {} new random blocks tasks \
         (reuse on, nothing saved); target p99 <= {} ms",
        in_base.len(),
        others.len(),
        lab.retrieval_target_ms()
    );
    println!(
        "{:<24} {:>6} {:>9} {:>9} {:>9} {:>8} {:>8}",
        "tasks", "calls", "p50 ms", "p99 ms", "max ms", "offered", "reused"
    );
    for (label, f) in [
        ("shape in base (offered)", &fh),
        ("shape not in base", &fm),
        ("all", &fa),
    ] {
        println!(
            "{:<24} {:>6} {:>9.3} {:>9.3} {:>9.3} {:>8.1} {:>8}",
            label,
            f.calls,
            f.p50_ms,
            f.p99_ms,
            f.max_ms,
            f.mean_offered,
            format!("{}/{}", f.reused, f.calls)
        );
    }
    // The store's part of it: the indexed query and the decoding of its rows, alone.
    let mut query_ms = vec![];
    for i in 0..calls / 2 {
        let Job::Pddl { problem, .. } = &in_base[i % in_base.len()].job else {
            continue;
        };
        let types = experience::object_types(&domain, problem);
        let Some(atoms) = experience::TaskAtoms::of_problem(problem, &types) else {
            continue;
        };
        let (fingerprint, key) = (experience::domain_fingerprint(&domain), atoms.goal_key());
        let t = Instant::now();
        let got = big.x.store.candidates(Wanted {
            domain: &fingerprint,
            goal_key: &key,
            start_key: None,
            goal_keys: &[],
            limit: planning::CANDIDATES,
        });
        query_ms.push(t.elapsed().as_secs_f64() * 1000.0);
        got.map_err(|e| BenchError::Io(e.to_string()))?;
    }
    let query = QueryFigures {
        calls: query_ms.len(),
        p50_ms: percentile(&query_ms, 50.0),
        p99_ms: percentile(&query_ms, 99.0),
    };
    println!(
        "of which the store query alone (whole plans of the goal's shape, up to {} decoded), {} calls on shapes in the base: \
         p50 {:.3} ms, p99 {:.3} ms",
        planning::CANDIDATES,
        query.calls,
        query.p50_ms,
        query.p99_ms
    );
    let retrieval_pass = fa.p99_ms <= lab.retrieval_target_ms();
    println!("retrieval p99 {:.3} ms: {}", fa.p99_ms, verdict(retrieval_pass));
    // An unrelated task (no whole plan of its goal's shape in either base): with the big base
    // and with an empty one.
    let empty = lab.fresh("scale-empty")?;
    let mut unrelated = None;
    for s in 0..50u64 {
        let t = blocks_job(&domain, 24, 777_000 + s)?;
        let Job::Pddl { problem, .. } = &t.job else {
            unreachable!()
        };
        // No whole plan of its goal's shape in the base (parts of plans of the domain may
        // still be offered: the base holds blocks plans).
        if big
            .x
            .candidates(&domain, problem)
            .is_ok_and(|c| c.iter().all(|p| p.is_part()))
        {
            unrelated = Some(t);
            break;
        }
    }
    let unrelated = unrelated.ok_or_else(|| BenchError::Io("no unrelated random blocks task found".into()))?;
    let runs = if quick { 5 } else { 21 };
    let (mut with_big, mut with_empty) = (vec![], vec![]);
    for i in 0..runs * 2 {
        if i % 2 == 0 {
            with_big.push(lab.plan(Some(&big), &unrelated.job, probe));
        } else {
            with_empty.push(lab.plan(Some(&empty), &unrelated.job, probe));
        }
    }
    let med = |v: &[Run], f: fn(&Run) -> f64| median(&v.iter().map(f).collect::<Vec<_>>());
    let total = |r: &Run| r.retrieval_ms + r.planning_ms;
    let (bt, et) = (med(&with_big, total), med(&with_empty, total));
    let u = Unrelated {
        task: format!("random blocks {}", unrelated.name),
        runs,
        big_total_ms: bt,
        empty_total_ms: et,
        big_planning_ms: med(&with_big, |r| r.planning_ms),
        empty_planning_ms: med(&with_empty, |r| r.planning_ms),
        big_retrieval_ms: med(&with_big, |r| r.retrieval_ms),
        empty_retrieval_ms: med(&with_empty, |r| r.retrieval_ms),
        ratio: bt / et,
        pass: bt <= et * (1.0 + UNRELATED_TOLERANCE) && with_big.iter().chain(&with_empty).all(Run::solved),
    };
    println!(
        "unrelated task ({}, {} run(s) each, interleaved; medians; target within {:.0} %):",
        u.task,
        runs,
        UNRELATED_TOLERANCE * 100.0
    );
    println!(
        "{:<18} {:>12} {:>12} {:>10}",
        "base", "retrieval ms", "planning ms", "total ms"
    );
    println!(
        "{:<18} {:>12.3} {:>12} {:>10}",
        format!("{count} precedents"),
        u.big_retrieval_ms,
        fmt_ms(u.big_planning_ms),
        fmt_ms(u.big_total_ms)
    );
    println!(
        "{:<18} {:>12.3} {:>12} {:>10}",
        "empty",
        u.empty_retrieval_ms,
        fmt_ms(u.empty_planning_ms),
        fmt_ms(u.empty_total_ms)
    );
    println!(
        "with the big base / with the empty one: {:.3} ({:+.1} %): {}",
        u.ratio,
        (u.ratio - 1.0) * 100.0,
        verdict(u.pass)
    );
    lab.discard(empty);
    lab.discard(big);
    Ok(Scale {
        precedents: count,
        real: reals.len(),
        permuted: n_perm,
        reduced: n_red,
        foreign: n_for,
        fill_ms,
        file_mb,
        in_base: fh,
        not_in_base: fm,
        all: fa,
        query,
        retrieval_pass,
        unrelated: u,
    })
}

// ---------------------------------------------------------------- 4. Fig. 2

#[derive(Debug, Serialize)]
struct Fig2Row {
    task: usize,
    title: &'static str,
    cold_ms: f64,
    warm_ms: f64,
    ratio: f64,
    cold_length: usize,
    warm_length: usize,
    reused: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    failure: Option<String>,
    runs: Pairs,
}

#[derive(Debug, Serialize)]
struct Fig2 {
    svg: String,
    rows: Vec<Fig2Row>,
}

fn fig2(lab: &mut Lab, pairs: u64, svg_out: &Path) -> Result<Fig2, BenchError> {
    println!(
        "\n== 4. Fig. 2 of the paper: five spatial tasks of rising difficulty (examples/fig2), {pairs} pair(s) =="
    );
    println!(
        "{:<5} {:<38} {:>9} {:>9} {:>8} {:>8} {:>7}",
        "task", "", "cold ms", "warm ms", "ratio", "len c/w", "reused"
    );
    let mut rows = vec![];
    for (k, (_, title, text)) in FIG2.iter().enumerate() {
        let t = spatial::load(FIG2_DOMAIN, text)
            .map_err(|e| BenchError::Data(format!("examples/fig2/task{}.json: {e}", k + 1)))?;
        let job = Job::Spatial(t);
        let mut p = Pairs::default();
        for _ in 0..pairs {
            let base = lab.fresh("fig2")?;
            p.cold.push(lab.plan(Some(&base), &job, Use::default()));
            p.warm.push(lab.plan(Some(&base), &job, Use::default()));
            lab.discard(base);
        }
        let (lc, lw) = p.lengths();
        let row = Fig2Row {
            task: k + 1,
            title,
            cold_ms: p.cold_ms(),
            warm_ms: p.warm_ms(),
            ratio: p.ratio(),
            cold_length: lc,
            warm_length: lw,
            reused: p.reused(),
            failure: p.failure(),
            runs: p,
        };
        println!(
            "{:<5} {:<38} {:>9} {:>9} {:>8} {:>8} {:>7}{}",
            row.task,
            row.title,
            fmt_ms(row.cold_ms),
            fmt_ms(row.warm_ms),
            fmt_ratio(row.ratio),
            format!("{lc}/{lw}"),
            format!("{}/{pairs}", row.reused),
            row.failure.as_ref().map_or(String::new(), |f| format!("  ({f})"))
        );
        flush();
        rows.push(row);
    }
    let svg = fig2_svg(&rows, pairs);
    if let Some(dir) = svg_out.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(|e| BenchError::Io(format!("--svg {}: {e}", svg_out.display())))?;
    }
    fs::write(svg_out, &svg).map_err(|e| BenchError::Io(format!("--svg {}: {e}", svg_out.display())))?;
    println!("figure written to {}", svg_out.display());
    Ok(Fig2 {
        svg: svg_out.display().to_string(),
        rows,
    })
}

/// A tick's label: 0.01, 0.2, 5, 100.
fn fmt_tick(v: f64) -> String {
    let text = format!("{v:.3}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A label cut at the space nearest its middle, when it is long.
fn two_lines(text: &str) -> Vec<&str> {
    if text.len() <= 18 {
        return vec![text];
    }
    let mid = text.len() / 2;
    match text.match_indices(' ').map(|(i, _)| i).min_by_key(|&i| i.abs_diff(mid)) {
        Some(i) => vec![&text[..i], &text[i + 1..]],
        None => vec![text],
    }
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Grouped bars (cold black, warm grey, as in the paper's figure), log-scale time axis, values on the bars.
fn fig2_svg(rows: &[Fig2Row], pairs: u64) -> String {
    let (w, h) = (860.0, 490.0);
    let (left, right, top, bottom) = (80.0, 20.0, 90.0, 90.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let values: Vec<f64> = rows
        .iter()
        .flat_map(|r| [r.cold_ms, r.warm_ms])
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let lo_v = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi_v = values.iter().copied().fold(0.0, f64::max);
    let (mut lo, mut hi) = if values.is_empty() {
        (0.0, 1.0)
    } else {
        // Half a decade of room below the shortest bar, so that it shows.
        ((lo_v / 3.0).log10().floor(), hi_v.log10().ceil())
    };
    if hi <= lo {
        hi = lo + 1.0;
    }
    lo = lo.min(hi - 1.0);
    let y = |v: f64| top + ph * (1.0 - (v.log10() - lo) / (hi - lo));
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif">"#
    );
    let _ = writeln!(s, r##"<rect x="0" y="0" width="{w}" height="{h}" fill="#ffffff"/>"##);
    let _ = writeln!(
        s,
        r##"<text x="{}" y="28" font-size="20" text-anchor="middle" font-weight="bold">HierMAP Fig. 2 reproduced</text>"##,
        w / 2.0
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="48" font-size="12" text-anchor="middle" fill="#555">planning time (stats.planning_ms, median of {pairs} pair(s)): cold on an empty base, warm on the base the cold run fed</text>"##,
        w / 2.0
    );
    // Axis, grid and ticks at each power of ten.
    let mut e = lo;
    while e <= hi + 1e-9 {
        let v = 10f64.powf(e);
        let yy = y(v);
        let label = fmt_tick(v);
        let _ = writeln!(
            s,
            r##"<line x1="{left}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" stroke="#e3e3e3"/><text x="{}" y="{:.1}" font-size="12" text-anchor="end">{label}</text>"##,
            left + pw,
            left - 6.0,
            yy + 4.0
        );
        // Minor lines at 2 and 5 where the axis spans few decades.
        if hi - lo <= 3.0 && e < hi {
            for m in [2.0, 5.0] {
                let ym = y(m * v);
                let _ = writeln!(
                    s,
                    r##"<line x1="{left}" y1="{ym:.1}" x2="{}" y2="{ym:.1}" stroke="#f1f1f1"/><text x="{}" y="{:.1}" font-size="10" fill="#777" text-anchor="end">{}</text>"##,
                    left + pw,
                    left - 6.0,
                    ym + 3.0,
                    fmt_tick(m * v)
                );
            }
        }
        e += 1.0;
    }
    let _ = writeln!(
        s,
        r##"<line x1="{left}" y1="{top}" x2="{left}" y2="{}" stroke="#333"/><line x1="{left}" y1="{}" x2="{}" y2="{}" stroke="#333"/>"##,
        top + ph,
        top + ph,
        left + pw,
        top + ph
    );
    let _ = writeln!(
        s,
        r##"<text x="20" y="{}" font-size="13" text-anchor="middle" transform="rotate(-90 20 {})">planning time, ms (log scale)</text>"##,
        top + ph / 2.0,
        top + ph / 2.0
    );
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" font-size="13" text-anchor="middle">task (Fig. 2 of the paper)</text>"##,
        left + pw / 2.0,
        h - 18.0
    );
    let group = pw / rows.len().max(1) as f64;
    let bar = group * 0.3;
    for (i, r) in rows.iter().enumerate() {
        let gx = left + group * i as f64;
        for (k, (v, fill)) in [(r.cold_ms, "#222222"), (r.warm_ms, "#9a9a9a")].into_iter().enumerate() {
            let x = gx + group * 0.18 + k as f64 * (bar + 4.0);
            if !(v.is_finite() && v > 0.0) {
                let _ = writeln!(
                    s,
                    r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">n/a</text>"##,
                    x + bar / 2.0,
                    top + ph - 4.0
                );
                continue;
            }
            let yy = y(v.max(10f64.powf(lo)));
            let _ = writeln!(
                s,
                r##"<rect x="{x:.1}" y="{yy:.1}" width="{bar:.1}" height="{:.1}" fill="{fill}"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
                (top + ph - yy).max(0.5),
                x + bar / 2.0,
                yy - 4.0,
                fmt_ms(v)
            );
        }
        let cx = gx + group / 2.0;
        let _ = writeln!(
            s,
            r##"<text x="{cx:.1}" y="{:.1}" font-size="13" text-anchor="middle">{}</text>"##,
            top + ph + 18.0,
            r.task
        );
        for (k, line) in two_lines(r.title).iter().enumerate() {
            let _ = writeln!(
                s,
                r##"<text x="{cx:.1}" y="{:.1}" font-size="10" text-anchor="middle" fill="#555">{}</text>"##,
                top + ph + 33.0 + 12.0 * k as f64,
                xml(line)
            );
        }
    }
    // The legend, between the subtitle and the plot.
    let (lx, ly) = (w / 2.0 - 150.0, 62.0);
    let _ = writeln!(
        s,
        r##"<rect x="{lx}" y="{ly}" width="12" height="12" fill="#222222"/><text x="{}" y="{}" font-size="12">cold (no experience)</text>"##,
        lx + 18.0,
        ly + 10.0
    );
    let _ = writeln!(
        s,
        r##"<rect x="{}" y="{ly}" width="12" height="12" fill="#9a9a9a"/><text x="{}" y="{}" font-size="12">warm (with experience)</text>"##,
        lx + 160.0,
        lx + 178.0,
        ly + 10.0
    );
    s.push_str("</svg>\n");
    s
}

// ---------------------------------------------------------------- the run

#[derive(Serialize)]
struct Report<'a> {
    pairs: u64,
    precedents: u64,
    quick: bool,
    release_build: bool,
    same_task: &'a [SameRow],
    similar: &'a [SimilarRow],
    scale: &'a Scale,
    fig2: &'a Fig2,
    missed: &'a [String],
    seconds: f64,
}

fn bench(args: &ExperienceBenchArgs) -> Result<usize, BenchError> {
    let started = Instant::now();
    let json_out = args
        .json
        .as_deref()
        .map(|p| fs::File::create(p).map(|f| (p, f)))
        .transpose()
        .map_err(|e| BenchError::Usage(format!("--json: {e}")))?;
    let data = Data::locate(&args.shared)?;
    let tasks = load_tasks(&data, args.quick)?;
    let mut lab = Lab::new(args.time_limit_ms, args.postgres.clone())?;
    println!(
        "bench experience: one process, {}, planning through planning::plan_task",
        match &lab.postgres {
            Some(server) => format!(
                "a fresh PostgreSQL database per base beside {}",
                hiermap::store::postgres::redacted(server)
            ),
            None => format!("real SQLite files under {}", lab.dir.display()),
        }
    );
    if cfg!(debug_assertions) {
        println!("note: this binary is not a release build: the figures say little (use target/release/hiermap)");
    }
    if args.quick {
        println!("note: --quick: short task lists and fewer calls; a check that the program runs, not figures");
    }
    // One untimed run of each kind first, so that one-time costs do not land on the first row.
    let warmup = lab.fresh("warmup")?;
    for t in tasks.blocks.iter().take(1).chain(tasks.spatial.iter().take(1)) {
        lab.plan(Some(&warmup), &t.job, Use::default());
    }
    lab.discard(warmup);

    let all: Vec<Named> = tasks.spatial.iter().chain(&tasks.blocks).cloned().collect();
    let same = same_task(&mut lab, &all, args.pairs)?;
    let similar_rows = similar(&mut lab, &tasks, args.pairs, args.quick)?;
    let scale_fig = scale(&mut lab, args.precedents as usize, args.quick)?;
    let fig = fig2(&mut lab, args.pairs, &args.svg)?;

    let mut missed: Vec<String> = vec![];
    for r in same.iter().filter(|r| !r.pass) {
        missed.push(format!("same task {}/{}: ratio {}", r.set, r.task, fmt_ratio(r.ratio)));
    }
    for r in similar_rows.iter().filter(|r| !r.pass) {
        missed.push(format!(
            "similar {} {}: ratio {}",
            r.variant,
            r.base,
            fmt_ratio(r.ratio)
        ));
    }
    if !scale_fig.retrieval_pass {
        missed.push(format!("retrieval p99 {:.3} ms", scale_fig.all.p99_ms));
    }
    if !scale_fig.unrelated.pass {
        missed.push(format!(
            "unrelated task: {:.3} of the empty base's time",
            scale_fig.unrelated.ratio
        ));
    }
    let targets = same.len() + similar_rows.len() + 2;
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "\nsummary: {} of {targets} targets met, {} missed (same task {}/{} at {SAME_TARGET}x, similar {}/{} at {SIMILAR_TARGET}x, \
         retrieval p99 {}, unrelated task {}); {:.1} s{}",
        targets - missed.len(),
        missed.len(),
        same.iter().filter(|r| r.pass).count(),
        same.len(),
        similar_rows.iter().filter(|r| r.pass).count(),
        similar_rows.len(),
        verdict(scale_fig.retrieval_pass),
        verdict(scale_fig.unrelated.pass),
        seconds,
        if args.strict {
            ""
        } else {
            " (informational: exit 0; --strict exits 1 on a miss)"
        }
    );
    if let Some((path, file)) = json_out {
        let report = Report {
            pairs: args.pairs,
            precedents: args.precedents,
            quick: args.quick,
            release_build: !cfg!(debug_assertions),
            same_task: &same,
            similar: &similar_rows,
            scale: &scale_fig,
            fig2: &fig,
            missed: &missed,
            seconds,
        };
        let mut w = io::BufWriter::new(file);
        serde_json::to_writer_pretty(&mut w, &report)
            .map_err(io::Error::from)
            .and_then(|()| writeln!(w))
            .and_then(|()| w.flush())
            .map_err(|e| BenchError::Io(format!("--json {}: {e}", path.display())))?;
        println!("figures written to {}", path.display());
    }
    Ok(missed.len())
}

#[path = "../support/program.rs"]
mod program;

fn main() {
    std::process::exit(run(ExperienceBenchArgs::parse_from(program::args())));
}

// These run in the integration tests, which build this file as a module; the bench target
// itself is built without the test harness, so it sees none of them.
#[cfg(test)]
#[allow(dead_code, unused_imports)]
mod tests {
    use super::*;

    #[test]
    fn renames_whole_tokens_only_and_keeps_comments() {
        let rename = [
            ("a".to_string(), "obj2".to_string()),
            ("b".to_string(), "obj1".to_string()),
        ]
        .into_iter()
        .collect();
        let text = "; a b\n(:objects A B - block)\n(:init (ON A B) (clear ab))";
        assert_eq!(
            rename_tokens(text, &rename),
            "; a b\n(:objects obj2 obj1 - block)\n(:init (ON obj2 obj1) (clear ab))"
        );
    }

    #[test]
    fn the_extra_block_is_declared_and_on_the_table() {
        let t =
            pddl_extra_block("(define (problem p) (:OBJECTS a - block) (:INIT (clear a)) (:goal (clear a)))").unwrap();
        assert_eq!(
            t,
            "(define (problem p) (:OBJECTS extra-block a - block) (:INIT (ontable extra-block) (clear extra-block) (clear a)) (:goal (clear a)))"
        );
    }

    #[test]
    fn permuted_precedents_keep_their_goal_shape_but_not_their_id() {
        let domain = pddl::parse_domain(BLOCKS_DOMAIN).unwrap();
        let problem = pddl::parse_problem(&blocks_problem(6, 3), &domain).unwrap();
        let plan = planner::plan_pddl(&domain, &problem, &PlanOptions::default(), Hooks::default()).unwrap();
        let p = planner::precedent_of(&domain, &problem, &plan).unwrap().unwrap();
        let mut rng = Rng::new(1);
        let q = (0..10).map(|_| permuted(&p, &mut rng)).find(|q| q != &p).unwrap();
        assert_eq!(q.goal_key(), p.goal_key());
        assert_ne!(experience::precedent_id(&q), experience::precedent_id(&p));
        assert_eq!(q.columns.len(), p.columns.len());
    }

    #[test]
    fn percentiles_and_medians() {
        let v: Vec<f64> = (1..=200).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 100.0);
        assert_eq!(percentile(&v, 99.0), 198.0);
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn the_chart_is_one_svg_element() {
        let row = |task, cold, warm| Fig2Row {
            task,
            title: "a & b",
            cold_ms: cold,
            warm_ms: warm,
            ratio: cold / warm,
            cold_length: 1,
            warm_length: 1,
            reused: 0,
            failure: None,
            runs: Pairs::default(),
        };
        let s = fig2_svg(&[row(1, 12.0, 0.4), row(2, f64::NAN, 3.0)], 3);
        assert_eq!(fmt_tick(0.01), "0.01");
        assert_eq!(fmt_tick(100.0), "100");
        assert_eq!(
            two_lines("out of a corridor into a large room"),
            ["out of a corridor", "into a large room"]
        );
        assert!(s.starts_with("<svg") && s.trim_end().ends_with("</svg>"));
        assert!(s.contains("HierMAP Fig. 2 reproduced") && s.contains("a &amp; b") && s.contains("n/a"));
    }
}
