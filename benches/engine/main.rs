//! `cargo bench --bench engine`: runs hiermap's `plan` command over the benchmark sets (and over
//! generated random blocks-world problems) the way a user would, one process per task, and
//! prints figures per set. Where `SHARED/reference/baselines.md` exists, the recorded Fast
//! Downward figures are printed next to ours; with `--fd`, Fast Downward is also run side by side.
//!
//! The figures are figures, not a verdict: the exit code is 0 whenever the run completed,
//! 2 on bad arguments and 1 when the run itself could not be carried out (I/O).

use clap::Parser;
use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use program::{BenchError, io_error};
use serde::Serialize;
use serde_json::Value;
use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use std::{env, fs, process};

#[derive(Parser)]
#[command(
    name = "cargo bench --bench engine --",
    about = "Runs hiermap's `plan` command over the benchmark sets (one process per task) and prints figures per set"
)]
pub struct BenchArgs {
    /// The hiermap binary to run (default: the one Cargo built beside this benchmark).
    #[arg(long, value_name = "PATH")]
    bin: Option<PathBuf>,
    /// The shared folder holding benchmarks/ and reference/.
    #[arg(long, default_value = "../shared")]
    shared: PathBuf,
    /// Benchmark sets: folders SHARED/benchmarks/pddl/NAME with domain.pddl and task*.pddl;
    /// `ipc` for the IPC domains of SHARED/benchmarks/ipc (one set each), `ipc/NAME` for one
    /// (give none to run only the random blocks-world problems).
    #[arg(long, num_args = 0.., value_name = "NAME", default_values = ["blocks", "gripper", "logistics", "miconic", "depot"])]
    suite: Vec<String>,
    /// Time limit per task, in milliseconds.
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..=hiermap::cli::MAX_TIME_LIMIT_MS))]
    time_limit_ms: u64,
    /// Sizes of random blocks-world problems, comma-separated (give none to skip them).
    #[arg(long, num_args = 0.., value_delimiter = ',', value_name = "N,N", value_parser = positive, default_values_t = [20, 40, 60])]
    random_blocks: Vec<usize>,
    /// Seeds of the random blocks-world problems, comma-separated.
    #[arg(long, num_args = 1.., value_delimiter = ',', value_name = "S,S", default_values_t = [1, 2, 3])]
    seeds: Vec<u64>,
    /// Also run Fast Downward (`--alias lama-first`, PyPI package `up-fast-downward`) on every task.
    #[arg(long)]
    fd: bool,
    /// Run only the first N tasks of each set (in name order).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    tasks: Option<u64>,
    /// Write every row (ours and Fast Downward's) to this JSON file.
    #[arg(long, value_name = "OUT")]
    json: Option<PathBuf>,
}

fn positive(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n > 0 && n as u64 <= hiermap::cli::MAX_GENERATED_BLOCKS => Ok(n),
        _ => Err(format!(
            "'{s}' is not a number of blocks from 1 to {}",
            hiermap::cli::MAX_GENERATED_BLOCKS
        )),
    }
}

/// Extra time a child process gets past the time limit before it counts as hung and is killed.
const HUNG_GRACE: Duration = Duration::from_secs(30);
const OURS: &str = "hiermap";
const FD: &str = "fast-downward";

pub fn run(args: BenchArgs) -> i32 {
    program::exit_code("engine", bench(&args).map(|()| 0), false)
}

/// One planning task: a domain and a problem file.
struct Task {
    name: String,
    domain: PathBuf,
    problem: PathBuf,
}

/// A named list of tasks, reported together.
struct TaskSet {
    name: String,
    tasks: Vec<Task>,
}

/// One planner's result on one task.
#[derive(Clone, Debug, Serialize)]
struct Row {
    set: String,
    task: String,
    planner: &'static str,
    status: String,
    /// Plan length in actions (communication steps not counted), when solved.
    length: Option<usize>,
    /// Plan cost (the metric's total-cost, else the length), when solved.
    cost: Option<u64>,
    /// Whole-process wall time.
    wall_ms: f64,
    planning_ms: Option<f64>,
    expanded: Option<u64>,
    peak_rss_kb: Option<u64>,
    #[serde(skip_serializing_if = "String::is_empty")]
    note: String,
}

impl Row {
    fn new(set: &str, task: &str, planner: &'static str, status: impl Into<String>, wall_ms: f64) -> Row {
        Row {
            set: set.to_string(),
            task: task.to_string(),
            planner,
            status: status.into(),
            length: None,
            cost: None,
            wall_ms,
            planning_ms: None,
            expanded: None,
            peak_rss_kb: None,
            note: String::new(),
        }
    }

    fn solved(&self) -> bool {
        self.status == "solved"
    }
}

fn bench(args: &BenchArgs) -> Result<(), BenchError> {
    let exe = args
        .bin
        .clone()
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_hiermap")));
    // Opened first, so that a bad path is told before the run rather than after it.
    let json_out = args.json.as_deref().map(create_json).transpose()?;
    let shared = Shared::locate(&args.shared);
    let mut sets = shared.suites(&args.suite)?;
    if let Some(n) = args.tasks {
        for set in &mut sets {
            set.tasks.truncate(n as usize);
        }
    }
    println!(
        "bench engine: each task runs as `{} plan DOMAIN PROBLEM --format json --time-limit-ms {} --no-experience`",
        exe.display(),
        args.time_limit_ms
    );
    if shared.root.is_none() {
        println!(
            "note: no benchmark data at {} (no benchmarks/pddl there): running only the generated random blocks-world sets",
            args.shared.display()
        );
    }
    let baselines = shared.baselines();
    let scratch = Scratch::new()?;
    sets.extend(random_sets(&scratch, &args.random_blocks, &args.seeds)?);
    let fd = if args.fd { FastDownward::find(&scratch) } else { None };

    let mut rows = vec![];
    let mut summaries = vec![];
    for set in &sets {
        let (ours, theirs) = run_set(set, &exe, fd.as_ref(), args.time_limit_ms);
        summaries.push((set.name.clone(), Summary::of(&ours)));
        print_set_summary(&set.name, &ours, &theirs, baselines.get(&set.name));
        rows.extend(ours);
        rows.extend(theirs);
    }
    print_summary_table(&summaries);
    if fd.is_some() {
        let (ours, theirs): (Vec<Row>, Vec<Row>) = rows.iter().cloned().partition(|r| r.planner == OURS);
        print_fd_totals(&ours, &theirs);
    }
    if let Some((out, file)) = json_out {
        write_json(&out, file, &rows)?;
        println!("\nrows written to {}", out.display());
    }
    Ok(())
}

/// Our figures for a set, then Fast Downward's (recorded, and measured now with `--fd`) beside them.
fn print_set_summary(set: &str, ours: &[Row], theirs: &[Row], recorded: Option<&HashMap<String, Baseline>>) {
    println!("{set}: {}", Summary::of(ours).line());
    if let Some(recorded) = recorded {
        print_comparison("recorded in baselines.md", ours, recorded);
    }
    if !theirs.is_empty() {
        print_comparison("measured now", ours, &baseline_of(theirs));
    }
}

/// Where the benchmark data and the reference figures live, if they are there at all.
struct Shared {
    root: Option<PathBuf>,
}

impl Shared {
    /// The root is made absolute: Fast Downward runs in a folder of its own.
    fn locate(root: &Path) -> Shared {
        let root = Some(root)
            .filter(|r| r.join("benchmarks/pddl").is_dir())
            .and_then(|r| fs::canonicalize(r).ok());
        Shared { root }
    }

    fn suites(&self, names: &[String]) -> Result<Vec<TaskSet>, BenchError> {
        let Some(root) = &self.root else {
            return Ok(vec![]);
        };
        let mut out = vec![];
        for name in names {
            if name == "ipc" {
                let dir = root.join("benchmarks/ipc");
                let mut domains: Vec<String> = fs::read_dir(&dir)
                    .map_err(io_error("benchmarks/ipc"))?
                    .filter_map(|e| e.ok())
                    .filter(|e| e.path().is_dir())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect();
                domains.sort();
                for d in domains {
                    out.push(ipc_suite(&dir.join(&d), &format!("ipc/{d}"))?);
                }
            } else if let Some(d) = name.strip_prefix("ipc/") {
                out.push(ipc_suite(&root.join("benchmarks/ipc").join(d), name)?);
            } else {
                out.push(suite(&root.join("benchmarks/pddl").join(name), name)?);
            }
        }
        Ok(out)
    }

    /// Fast Downward's recorded figures per set and task (empty if there is no baselines.md).
    fn baselines(&self) -> HashMap<String, HashMap<String, Baseline>> {
        let Some(root) = &self.root else {
            return HashMap::new();
        };
        let path = root.join("reference/baselines.md");
        match fs::read_to_string(&path) {
            Ok(text) => parse_baselines(&text),
            Err(_) => {
                println!(
                    "note: no {}: no recorded Fast Downward figures to compare with",
                    path.display()
                );
                HashMap::new()
            }
        }
    }
}

/// A benchmark folder: `domain.pddl` and every `task*.pddl`, in name order.
fn suite(dir: &Path, name: &str) -> Result<TaskSet, BenchError> {
    let domain = dir.join("domain.pddl");
    if !domain.is_file() {
        return Err(BenchError::Usage(format!("--suite {name}: no {}", domain.display())));
    }
    let entries = fs::read_dir(dir).map_err(io_error(name))?;
    let mut problems: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let file = p.file_name().and_then(|f| f.to_str()).unwrap_or_default();
            file.starts_with("task") && file.ends_with(".pddl")
        })
        .collect();
    problems.sort();
    let tasks = problems
        .into_iter()
        .map(|problem| Task {
            name: file_stem(&problem),
            domain: domain.clone(),
            problem,
        })
        .collect();
    Ok(TaskSet {
        name: name.to_string(),
        tasks,
    })
}

/// An IPC domain folder: every problem file (a `.pddl` without "domain" in its name), each
/// with `domain.pddl` or a domain file of its own (`p01-domain.pddl`, `domain_p01.pddl`,
/// `domain-p01.pddl`), in name order.
fn ipc_suite(dir: &Path, name: &str) -> Result<TaskSet, BenchError> {
    let entries = fs::read_dir(dir).map_err(|e| BenchError::Usage(format!("--suite {name}: {e}")))?;
    let mut problems: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let file = p.file_name().and_then(|f| f.to_str()).unwrap_or_default();
            file.ends_with(".pddl") && !file.contains("domain")
        })
        .collect();
    problems.sort();
    let mut tasks = vec![];
    for problem in problems {
        let file = problem.file_name().and_then(|f| f.to_str()).unwrap_or_default();
        let stem = file_stem(&problem);
        let domain = [
            format!("{stem}-domain.pddl"),
            format!("domain_{file}"),
            format!("domain-{file}"),
            "domain.pddl".to_string(),
        ]
        .into_iter()
        .map(|c| dir.join(c))
        .find(|c| c.is_file())
        .ok_or_else(|| BenchError::Usage(format!("--suite {name}: no domain file for {file}")))?;
        tasks.push(Task {
            name: stem,
            domain,
            problem,
        });
    }
    Ok(TaskSet {
        name: name.to_string(),
        tasks,
    })
}

fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// One set per size, `random-blocks-N`, with one task per seed, written to the scratch folder.
fn random_sets(scratch: &Scratch, sizes: &[usize], seeds: &[u64]) -> Result<Vec<TaskSet>, BenchError> {
    if sizes.is_empty() {
        return Ok(vec![]);
    }
    let domain = scratch.write("blocks-domain.pddl", BLOCKS_DOMAIN)?;
    let mut sets = vec![];
    for &n in sizes {
        let mut tasks = vec![];
        for &seed in seeds {
            let problem = scratch.write(&format!("blocks-{n}-seed{seed}.pddl"), &blocks_problem(n, seed))?;
            tasks.push(Task {
                name: format!("seed{seed}"),
                domain: domain.clone(),
                problem,
            });
        }
        sets.push(TaskSet {
            name: format!("random-blocks-{n}"),
            tasks,
        });
    }
    Ok(sets)
}

/// A temporary folder of this run, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new() -> Result<Scratch, BenchError> {
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or_default();
        let dir = env::temp_dir().join(format!("hiermap-bench-{}-{nanos}", process::id()));
        fs::create_dir_all(&dir).map_err(io_error("cannot create a temporary folder"))?;
        Ok(Scratch(dir))
    }

    fn write(&self, file: &str, text: &str) -> Result<PathBuf, BenchError> {
        let path = self.0.join(file);
        fs::write(&path, text).map_err(io_error(file))?;
        Ok(path)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Runs every task of a set with our planner (and Fast Downward, if given), printing a row each.
fn run_set(set: &TaskSet, exe: &Path, fd: Option<&FastDownward>, limit_ms: u64) -> (Vec<Row>, Vec<Row>) {
    let n = set.tasks.len();
    println!("\n== {} ({n} task{}) ==", set.name, if n == 1 { "" } else { "s" });
    print_row_header(fd.is_some());
    let mut ours = vec![];
    let mut theirs = vec![];
    for task in &set.tasks {
        let row = run_hiermap(exe, &set.name, task, limit_ms);
        let fd_row = fd.map(|fd| fd.run(&set.name, task, limit_ms));
        print_row(&row, fd_row.as_ref());
        ours.push(row);
        theirs.extend(fd_row);
    }
    (ours, theirs)
}

/// A finished child process.
struct Finished {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    wall_ms: f64,
    /// Killed for running past its deadline.
    hung: bool,
}

impl Finished {
    fn last_stderr_line(&self) -> String {
        self.stderr
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or_default()
            .trim()
            .to_string()
    }
}

/// Runs a command to its end (or kills it at the deadline), timing the whole process.
fn run_timed(cmd: &mut Command, deadline: Duration) -> io::Result<Finished> {
    let start = Instant::now();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let stdout = drain(child.stdout.take());
    let stderr = drain(child.stderr.take());
    let mut hung = false;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if start.elapsed() >= deadline {
            hung = true;
            let _ = child.kill();
            break child.wait()?;
        }
        thread::sleep(Duration::from_millis(1));
    };
    let wall_ms = start.elapsed().as_secs_f64() * 1000.0;
    let text = |h: JoinHandle<String>| h.join().unwrap_or_default();
    Ok(Finished {
        code: status.code(),
        stdout: text(stdout),
        stderr: text(stderr),
        wall_ms,
        hung,
    })
}

/// Reads a pipe to its end on a thread of its own, so that a chatty child never blocks.
fn drain<R: Read + Send + 'static>(pipe: Option<R>) -> JoinHandle<String> {
    thread::spawn(move || {
        let mut text = String::new();
        if let Some(mut pipe) = pipe {
            let _ = pipe.read_to_string(&mut text);
        }
        text
    })
}

/// A process's exit code, or `signal` when a signal ended it.
fn exit_label(code: Option<i32>) -> String {
    code.map_or("signal".to_string(), |c| c.to_string())
}

fn deadline(limit_ms: u64) -> Duration {
    Duration::from_millis(limit_ms) + HUNG_GRACE
}

fn run_hiermap(exe: &Path, set: &str, task: &Task, limit_ms: u64) -> Row {
    let mut cmd = Command::new(exe);
    cmd.arg("plan").arg(&task.domain).arg(&task.problem);
    cmd.args([
        "--format",
        "json",
        "--time-limit-ms",
        &limit_ms.to_string(),
        "--no-experience",
    ]);
    match run_timed(&mut cmd, deadline(limit_ms)) {
        Ok(done) if done.hung => Row::new(set, &task.name, OURS, "hung", done.wall_ms),
        Ok(done) => hiermap_row(set, &task.name, &done),
        Err(e) => Row {
            note: e.to_string(),
            ..Row::new(set, &task.name, OURS, "spawn-error", 0.0)
        },
    }
}

fn hiermap_row(set: &str, task: &str, done: &Finished) -> Row {
    let Ok(plan) = serde_json::from_str::<Value>(&done.stdout) else {
        let status = format!("no-json(rc={})", exit_label(done.code));
        return Row {
            note: done.last_stderr_line(),
            ..Row::new(set, task, OURS, status, done.wall_ms)
        };
    };
    let status = plan["status"].as_str().unwrap_or("unknown");
    let stats = &plan["stats"];
    let mut row = Row::new(set, task, OURS, status, done.wall_ms);
    row.length = row.solved().then(|| action_count(&plan));
    row.cost = if row.solved() {
        stats["cost"].as_u64().or(row.length.map(|l| l as u64))
    } else {
        None
    };
    row.planning_ms = stats["planning_ms"].as_f64();
    row.expanded = stats["expanded"].as_u64();
    row.peak_rss_kb = stats["peak_rss_kb"].as_u64();
    row
}

/// The plan's steps, communication between agents not counted.
fn action_count(plan: &Value) -> usize {
    let steps = plan["steps"].as_array().map(Vec::as_slice).unwrap_or_default();
    steps
        .iter()
        .filter(|s| s["kind"].as_str() != Some("communicate"))
        .count()
}

/// Fast Downward's driver script from the `up-fast-downward` wheel.
struct FastDownward {
    driver: PathBuf,
    /// Working folder: the driver writes its intermediate `output.sas` to the current folder.
    work: PathBuf,
}

/// Prints where the package's driver is; `find_spec` locates it without importing the package,
/// whose `__init__` needs the `unified-planning` package as well.
const FIND_FD: &str = "import importlib.util, os\n\
spec = importlib.util.find_spec('up_fast_downward')\n\
print(os.path.join(list(spec.submodule_search_locations)[0], 'downward', 'fast-downward.py') if spec else '')";

impl FastDownward {
    fn find(scratch: &Scratch) -> Option<FastDownward> {
        let found = Command::new("python3")
            .args(["-c", FIND_FD])
            .stderr(Stdio::null())
            .output();
        let driver = found
            .ok()
            .filter(|o| o.status.success())
            .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
        let work = scratch.0.join("fast-downward");
        match driver.filter(|d| d.is_file()) {
            Some(driver) if fs::create_dir_all(&work).is_ok() => {
                println!("Fast Downward: python3 {} --alias lama-first", driver.display());
                Some(FastDownward { driver, work })
            }
            _ => {
                println!(
                    "note: --fd: Fast Downward is not available (python3 finds no up_fast_downward package; \
                     `pip install up-fast-downward` brings it): continuing without it"
                );
                None
            }
        }
    }

    fn run(&self, set: &str, task: &Task, limit_ms: u64) -> Row {
        let plan_file = self.work.join("plan.txt");
        let _ = fs::remove_file(&plan_file);
        let mut cmd = Command::new("python3");
        cmd.current_dir(&self.work).arg(&self.driver);
        cmd.args(["--overall-time-limit", &format!("{}s", limit_ms.div_ceil(1000))]);
        cmd.arg("--plan-file").arg(&plan_file).args(["--alias", "lama-first"]);
        cmd.arg(&task.domain).arg(&task.problem);
        match run_timed(&mut cmd, deadline(limit_ms)) {
            Ok(done) => fd_row(set, &task.name, &done, fs::read_to_string(&plan_file).ok()),
            Err(e) => Row {
                note: e.to_string(),
                ..Row::new(set, &task.name, FD, "spawn-error", 0.0)
            },
        }
    }
}

fn fd_row(set: &str, task: &str, done: &Finished, plan: Option<String>) -> Row {
    let status = match (done.hung, done.code) {
        (true, _) => "hung".to_string(),
        (false, Some(0)) if plan.is_some() => "solved".to_string(),
        (false, Some(11)) => "unsolvable".to_string(),
        (false, Some(12)) => "unsolved".to_string(),
        (false, Some(21 | 23)) => "timeout".to_string(),
        (false, Some(20 | 22)) => "out-of-memory".to_string(),
        (false, code) => format!("error(rc={})", exit_label(code)),
    };
    let mut row = Row::new(set, task, FD, status, done.wall_ms);
    if row.status.starts_with("error") {
        row.note = done.last_stderr_line();
    }
    if row.solved() {
        row.length = plan.map(|p| p.lines().filter(|l| l.trim_start().starts_with('(')).count());
        row.cost = done
            .stdout
            .lines()
            .find_map(fd_plan_cost)
            .or(row.length.map(|l| l as u64));
    }
    row.peak_rss_kb = done.stdout.lines().filter_map(fd_peak_memory_kb).max();
    row
}

/// Fast Downward's `[t=…] Plan cost: 42` line.
fn fd_plan_cost(line: &str) -> Option<u64> {
    line.split_once("Plan cost: ")?.1.trim().parse().ok()
}

/// Over every set run with `--fd`: coverage side by side, and on the tasks both solved, the
/// summed wall time and plan cost of each.
fn print_fd_totals(ours: &[Row], theirs: &[Row]) {
    let fd: HashMap<(&str, &str), &Row> = theirs.iter().map(|r| ((r.set.as_str(), r.task.as_str()), r)).collect();
    let (mut both, mut ours_s, mut fd_s, mut ours_cost, mut fd_cost) = (0, 0.0, 0.0, 0u64, 0u64);
    let mut worse = vec![];
    let mut sets: Vec<&str> = ours.iter().map(|r| r.set.as_str()).collect();
    sets.dedup();
    for set in &sets {
        let mine: Vec<&Row> = ours.iter().filter(|r| r.set == *set).collect();
        let a = mine.iter().filter(|r| r.solved()).count();
        let b = mine
            .iter()
            .filter(|r| fd.get(&(r.set.as_str(), r.task.as_str())).is_some_and(|f| f.solved()))
            .count();
        if a < b {
            worse.push(format!("{set} {a}/{b}"));
        }
    }
    for r in ours {
        let Some(f) = fd.get(&(r.set.as_str(), r.task.as_str())) else {
            continue;
        };
        if r.solved() && f.solved() {
            both += 1;
            ours_s += r.wall_ms / 1000.0;
            fd_s += f.wall_ms / 1000.0;
            ours_cost += r.cost.unwrap_or_default();
            fd_cost += f.cost.unwrap_or_default();
        }
    }
    println!("\n== against Fast Downward lama-first, run side by side ==");
    println!(
        "coverage: ours {}/{}, Fast Downward {}/{}",
        ours.iter().filter(|r| r.solved()).count(),
        ours.len(),
        theirs.iter().filter(|r| r.solved()).count(),
        theirs.len()
    );
    if both > 0 {
        println!(
            "on the {both} tasks both solved: wall {ours_s:.2} s vs {fd_s:.2} s ({:.3} of FD's), cost {ours_cost} vs {fd_cost} ({:.3} of FD's)",
            ours_s / fd_s.max(1e-9),
            ours_cost as f64 / (fd_cost as f64).max(1.0)
        );
    }
    if worse.is_empty() {
        println!("no set where Fast Downward solved more");
    } else {
        println!("sets where Fast Downward solved more (ours/FD): {}", worse.join(", "));
    }
}

/// Fast Downward's `Peak memory: 10544 KB` line.
fn fd_peak_memory_kb(line: &str) -> Option<u64> {
    line.trim()
        .strip_prefix("Peak memory: ")?
        .strip_suffix(" KB")?
        .parse()
        .ok()
}

/// One task's figures as recorded for (or measured of) Fast Downward.
#[derive(Clone, Debug, PartialEq)]
struct Baseline {
    solved: bool,
    length: Option<usize>,
    wall_s: f64,
}

/// Reads the per-set tables of baselines.md: a section `## NAME — N/M solved, …` followed by
/// rows `| task01 | yes | 10 | 0.17 |` (unsolved: `| task20 | no (60 s) | - | 60.01 |`).
/// Sections of another shape, and rows that are not task rows, are passed over.
fn parse_baselines(text: &str) -> HashMap<String, HashMap<String, Baseline>> {
    let mut sets: HashMap<String, HashMap<String, Baseline>> = HashMap::new();
    let mut current: Option<String> = None;
    for line in text.lines().map(str::trim) {
        if let Some(heading) = line.strip_prefix("## ") {
            current = heading
                .split_once(" — ")
                .filter(|(_, rest)| rest.contains("solved"))
                .map(|(name, _)| name.trim().to_string());
        } else if let (Some(set), Some((task, baseline))) = (&current, parse_baseline_row(line)) {
            sets.entry(set.clone()).or_default().insert(task, baseline);
        }
    }
    sets
}

fn parse_baseline_row(line: &str) -> Option<(String, Baseline)> {
    let cells: Vec<&str> = line
        .strip_prefix('|')?
        .strip_suffix('|')?
        .split('|')
        .map(str::trim)
        .collect();
    let [task, solved, length, wall] = cells[..] else {
        return None;
    };
    let solved = match solved.split_whitespace().next()? {
        "yes" => true,
        "no" => false,
        _ => return None,
    };
    Some((
        task.to_string(),
        Baseline {
            solved,
            length: length.parse().ok(),
            wall_s: wall.parse().ok()?,
        },
    ))
}

fn baseline_of(rows: &[Row]) -> HashMap<String, Baseline> {
    rows.iter()
        .map(|r| {
            (
                r.task.clone(),
                Baseline {
                    solved: r.solved(),
                    length: r.length,
                    wall_s: r.wall_ms / 1000.0,
                },
            )
        })
        .collect()
}

/// Our figures for one set.
struct Summary {
    solved: usize,
    total: usize,
    length: usize,
    wall_ms: f64,
    max_wall_ms: f64,
    max_peak_kb: Option<u64>,
}

impl Summary {
    fn of(rows: &[Row]) -> Summary {
        Summary {
            solved: rows.iter().filter(|r| r.solved()).count(),
            total: rows.len(),
            length: rows.iter().filter_map(|r| r.length).sum(),
            wall_ms: rows.iter().map(|r| r.wall_ms).sum(),
            max_wall_ms: rows.iter().map(|r| r.wall_ms).fold(0.0, f64::max),
            max_peak_kb: rows.iter().filter_map(|r| r.peak_rss_kb).max(),
        }
    }

    fn line(&self) -> String {
        format!(
            "{}/{} solved, total length {}, total wall {:.2} s, max wall {:.1} ms, max peak {} MB",
            self.solved,
            self.total,
            self.length,
            self.wall_ms / 1000.0,
            self.max_wall_ms,
            mb(self.max_peak_kb)
        )
    }
}

fn mb(kb: Option<u64>) -> String {
    kb.map_or("-".to_string(), |kb| format!("{:.1}", kb as f64 / 1024.0))
}

/// Ours against Fast Downward's figures on the tasks both lists have.
#[derive(Default)]
struct Comparison {
    common: usize,
    fd_solved: usize,
    fd_length: usize,
    ours_s: f64,
    fd_s: f64,
    /// Tasks both solved, and the summed lengths over them.
    both_solved: usize,
    both_ours_length: usize,
    both_fd_length: usize,
    fd_only: Vec<String>,
    ours_only: Vec<String>,
}

fn compare(ours: &[Row], fd: &HashMap<String, Baseline>) -> Comparison {
    let mut c = Comparison::default();
    for row in ours {
        let Some(b) = fd.get(&row.task) else { continue };
        c.common += 1;
        c.ours_s += row.wall_ms / 1000.0;
        c.fd_s += b.wall_s;
        if b.solved {
            c.fd_solved += 1;
            c.fd_length += b.length.unwrap_or_default();
        }
        match (row.solved(), b.solved) {
            (true, true) => {
                c.both_solved += 1;
                c.both_ours_length += row.length.unwrap_or_default();
                c.both_fd_length += b.length.unwrap_or_default();
            }
            (false, true) => c.fd_only.push(row.task.clone()),
            (true, false) => c.ours_only.push(row.task.clone()),
            (false, false) => {}
        }
    }
    c
}

fn print_comparison(source: &str, ours: &[Row], fd: &HashMap<String, Baseline>) {
    let c = compare(ours, fd);
    if c.common == 0 {
        println!("  Fast Downward ({source}): no task in common");
        return;
    }
    println!(
        "  Fast Downward lama-first ({source}): {}/{} solved, total length {}, total wall {:.2} s",
        c.fd_solved, c.common, c.fd_length, c.fd_s
    );
    let speedup = if c.ours_s > 0.0 {
        format!("{:.2}x", c.fd_s / c.ours_s)
    } else {
        "-".to_string()
    };
    let ratio = if c.both_fd_length > 0 {
        format!("{:.3}", c.both_ours_length as f64 / c.both_fd_length as f64)
    } else {
        "-".to_string()
    };
    println!(
        "    speedup (FD total time / ours, {} tasks): {speedup}; length ours/FD over {} tasks both solved: {ratio} ({} vs {})",
        c.common, c.both_solved, c.both_ours_length, c.both_fd_length
    );
    if !c.fd_only.is_empty() {
        println!("    FD solved, we did not: {}", c.fd_only.join(" "));
    }
    if !c.ours_only.is_empty() {
        println!("    we solved, FD did not: {}", c.ours_only.join(" "));
    }
}

fn print_row_header(with_fd: bool) {
    let fd = if with_fd {
        format!("  | {:<12} {:>6} {:>9}", "FD status", "length", "wall ms")
    } else {
        String::new()
    };
    println!(
        "{:<28} {:<12} {:<12} {:>6} {:>9} {:>8}{fd}",
        "set", "task", "status", "length", "wall ms", "peak MB"
    );
}

fn print_row(row: &Row, fd: Option<&Row>) {
    let length = |r: &Row| r.length.map_or("-".to_string(), |l| l.to_string());
    let note = |r: &Row| {
        if r.note.is_empty() {
            String::new()
        } else {
            format!("  ({})", r.note)
        }
    };
    let fd = fd.map_or(String::new(), |f| {
        let (status, length, note) = (&f.status, length(f), note(f));
        format!("  | {status:<12} {length:>6} {:>9.1}{note}", f.wall_ms)
    });
    let note = note(row);
    println!(
        "{:<28} {:<12} {:<12} {:>6} {:>9.1} {:>8}{fd}{note}",
        row.set,
        row.task,
        row.status,
        length(row),
        row.wall_ms,
        mb(row.peak_rss_kb)
    );
    let _ = io::stdout().flush();
}

fn print_summary_table(summaries: &[(String, Summary)]) {
    if summaries.is_empty() {
        println!("\nno benchmark set to run");
        return;
    }
    println!("\n== summary ==");
    println!(
        "{:<28} {:>9} {:>8} {:>9} {:>12} {:>8}",
        "set", "solved", "length", "wall s", "max wall ms", "peak MB"
    );
    for (set, s) in summaries {
        let solved = format!("{}/{}", s.solved, s.total);
        println!(
            "{set:<28} {solved:>9} {:>8} {:>9.2} {:>12.1} {:>8}",
            s.length,
            s.wall_ms / 1000.0,
            s.max_wall_ms,
            mb(s.max_peak_kb)
        );
    }
}

fn create_json(out: &Path) -> Result<(PathBuf, fs::File), BenchError> {
    let file = fs::File::create(out).map_err(|e| BenchError::Usage(format!("--json {}: {e}", out.display())))?;
    Ok((out.to_path_buf(), file))
}

fn write_json(out: &Path, file: fs::File, rows: &[Row]) -> Result<(), BenchError> {
    let mut writer = io::BufWriter::new(file);
    serde_json::to_writer_pretty(&mut writer, rows)
        .map_err(io::Error::from)
        .and_then(|()| writeln!(writer))
        .and_then(|()| writer.flush())
        .map_err(io_error(&out.display().to_string()))
}

#[path = "../support/program.rs"]
mod program;

fn main() {
    std::process::exit(run(BenchArgs::parse_from(program::args())));
}

// These run in the integration tests, which build this file as a module; the bench target
// itself is built without the test harness, so it sees none of them.
#[cfg(test)]
#[allow(dead_code, unused_imports)]
mod tests {
    use super::*;

    const BASELINES: &str = "# Figures\n\n\
        ## alpha — 1/2 solved, total 7 actions, total 1.5 s\n\n\
        | task | solved | length | wall s |\n\
        |---|---|---|---|\n\
        | t1 | yes | 7 | 0.50 |\n\
        | t2 | no (9 s) | - | 1.00 |\n\n\
        ## Another table\n\n\
        | t1 | yes | 99 | 9.0 |\n";

    #[test]
    fn reads_only_the_per_set_tables_of_baselines() {
        let sets = parse_baselines(BASELINES);
        assert_eq!(sets.len(), 1);
        let alpha = &sets["alpha"];
        assert_eq!(
            alpha["t1"],
            Baseline {
                solved: true,
                length: Some(7),
                wall_s: 0.5
            }
        );
        assert_eq!(
            alpha["t2"],
            Baseline {
                solved: false,
                length: None,
                wall_s: 1.0
            }
        );
    }

    #[test]
    fn compares_on_common_tasks() {
        let fd = parse_baselines(BASELINES).remove("alpha").unwrap();
        let mut t1 = Row::new("alpha", "t1", OURS, "solved", 250.0);
        t1.length = Some(5);
        let t2 = Row::new("alpha", "t2", OURS, "timeout", 250.0);
        let extra = Row::new("alpha", "t3", OURS, "solved", 9999.0);
        let c = compare(&[t1, t2, extra], &fd);
        assert_eq!((c.common, c.fd_solved, c.both_solved), (2, 1, 1));
        assert_eq!((c.both_ours_length, c.both_fd_length), (5, 7));
        assert!((c.fd_s / c.ours_s - 3.0).abs() < 1e-9);
        assert!(c.fd_only.is_empty() && c.ours_only.is_empty());
    }

    #[test]
    fn counts_actions_but_not_communication() {
        let done = Finished {
            code: Some(0),
            stdout: r#"{"status":"solved","steps":[{"kind":"action"},{"kind":"communicate"},{"kind":"action"}],
                "stats":{"planning_ms":1.5,"expanded":4,"peak_rss_kb":2048}}"#
                .to_string(),
            stderr: String::new(),
            wall_ms: 3.0,
            hung: false,
        };
        let row = hiermap_row("s", "t", &done);
        assert_eq!(
            (row.status.as_str(), row.length, row.expanded, row.peak_rss_kb),
            ("solved", Some(2), Some(4), Some(2048))
        );
    }

    #[test]
    fn reports_output_that_is_not_json() {
        let done = Finished {
            code: Some(3),
            stdout: String::new(),
            stderr: "hiermap: boom\n".into(),
            wall_ms: 1.0,
            hung: false,
        };
        let row = hiermap_row("s", "t", &done);
        assert_eq!(
            (row.status.as_str(), row.note.as_str(), row.length),
            ("no-json(rc=3)", "hiermap: boom", None)
        );
    }

    #[test]
    fn reads_fast_downward_results() {
        let done = Finished {
            code: Some(0),
            stdout: "Peak memory: 10544 KB\n".into(),
            stderr: String::new(),
            wall_ms: 1.0,
            hung: false,
        };
        let row = fd_row(
            "s",
            "t",
            &done,
            Some("(pick-up a)\n(stack a b)\n; cost = 2 (unit cost)\n".into()),
        );
        assert_eq!(
            (row.status.as_str(), row.length, row.peak_rss_kb),
            ("solved", Some(2), Some(10544))
        );
        let timeout = Finished { code: Some(23), ..done };
        assert_eq!(fd_row("s", "t", &timeout, None).status, "timeout");
    }
}
