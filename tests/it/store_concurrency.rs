//! The experience base under concurrent writers and crashes, on real SQLite files: threads of
//! this process and `hiermap plan --db` processes planning the same and overlapping tasks
//! against one fresh file lose and duplicate nothing; writers killed with SIGKILL — some of
//! them while they hold SQLite's WAL write lock, i.e. inside their save transaction — leave a
//! database that passes `PRAGMA integrity_check` and keeps every committed precedent.
//!
//! Accounting, used by both tests: every committed plan row contributes to the precedents'
//! counters exactly as `Store::save` was asked to — a plan made from scratch `saved + 1` to the
//! precedent `precedent_of` derives from it, a reused plan `used + 1` to each precedent it
//! names. The stored counters must equal the sum over the runs known to have committed, and
//! also the sum over the plan rows actually in the file (a plan row without its counter update,
//! or the reverse, is a torn transaction).

#![cfg(unix)]

use crate::common::server::temp_db;
use hiermap::engine::Plan;
use hiermap::engine::experience::precedent_id;
use hiermap::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
use hiermap::engine::pddl::{Domain, Problem, parse_domain, parse_problem};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::planner::precedents_of;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};
use hiermap::planning::{Experience, Task, Use, plan_task};
use hiermap::store::Store;
use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqlitePoolOptions};
use std::collections::{BTreeMap, BTreeSet};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Barrier, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// `(saved, used)` per precedent id.
type Counters = BTreeMap<String, (i64, i64)>;

/// A set of random blocks tasks, written as PDDL files next to the domain.
struct Tasks {
    dir: PathBuf,
    domain: Domain,
    domain_path: PathBuf,
    /// By problem name: the parsed problem and its file.
    by_name: BTreeMap<String, (Problem, PathBuf)>,
    names: Vec<String>,
}

impl Tasks {
    fn new(dir: &Path) -> Self {
        let domain_path = dir.join("blocks-domain.pddl");
        std::fs::write(&domain_path, BLOCKS_DOMAIN).unwrap();
        Tasks {
            dir: dir.to_path_buf(),
            domain: parse_domain(BLOCKS_DOMAIN).unwrap(),
            domain_path,
            by_name: BTreeMap::new(),
            names: vec![],
        }
    }

    /// Adds `blocks_problem(n, seed)`; returns its index.
    fn add(&mut self, n: usize, seed: u64) -> usize {
        let text = blocks_problem(n, seed);
        let problem = parse_problem(&text, &self.domain).unwrap();
        let path = self.dir.join(format!("{}.pddl", problem.name));
        std::fs::write(&path, &text).unwrap();
        let name = problem.name.clone();
        assert!(
            self.by_name.insert(name.clone(), (problem, path)).is_none(),
            "{name} twice"
        );
        self.names.push(name);
        self.names.len() - 1
    }

    fn problem(&self, i: usize) -> &Problem {
        &self.by_name[&self.names[i]].0
    }

    fn path(&self, i: usize) -> &Path {
        &self.by_name[&self.names[i]].1
    }
}

/// The precedents a committed plan left: none for a plan replayed whole from a precedent,
/// else its whole plan's and its parts' (as the planning flow saves them).
fn saved_ids(tasks: &Tasks, plan: &Plan) -> Vec<String> {
    if plan.stats.reused && plan.steps.iter().all(|s| s.precedent.is_some()) {
        return vec![];
    }
    let (problem, _) = &tasks.by_name[&plan.problem];
    precedents_of(&tasks.domain, problem, plan)
        .unwrap()
        .iter()
        .map(precedent_id)
        .collect()
}

/// The counters a set of committed plans must have produced.
fn counters_of<'a>(tasks: &Tasks, plans: impl IntoIterator<Item = &'a Plan>) -> Counters {
    let mut c = Counters::new();
    for plan in plans {
        for id in saved_ids(tasks, plan) {
            c.entry(id).or_default().0 += 1;
        }
        for id in &plan.stats.precedents_used {
            c.entry(id.clone()).or_default().1 += 1;
        }
    }
    c
}

/// What identifies a run's plan row: its task, how it was made, and its steps.
type RunKey = (String, bool, Vec<String>, Vec<(String, Vec<String>)>);

fn run_key(p: &Plan) -> RunKey {
    (
        p.problem.clone(),
        p.stats.reused,
        p.stats.precedents_used.clone(),
        p.steps.iter().map(|s| (s.action.clone(), s.args.clone())).collect(),
    )
}

/// The stored plans left once each committed run has taken its own row (panics on a
/// committed run without one).
fn beyond<'a>(what: &str, committed: &[Plan], stored: &'a [Plan]) -> Vec<&'a Plan> {
    let mut rest: Vec<&Plan> = stored.iter().collect();
    for p in committed {
        let k = rest
            .iter()
            .position(|q| run_key(q) == run_key(p))
            .unwrap_or_else(|| panic!("{what}: the committed run on {} is lost", p.problem));
        rest.remove(k);
    }
    rest
}

fn run_cli(tasks: &Tasks, i: usize, url: &str) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_hiermap"));
    cmd.arg("plan")
        .arg(&tasks.domain_path)
        .arg(tasks.path(i))
        .args(["--db", url, "--format", "json"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// A finished `hiermap plan --db` run: exit 0, nothing on stderr, a solved plan on stdout.
fn committed_plan(what: &str, o: &Output) -> Plan {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && stderr.trim().is_empty() && !stderr.contains("locked"),
        "{what}: {} (stderr: {stderr})",
        o.status
    );
    let plan: Plan = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{what}: stdout is not a plan: {e}"));
    assert_eq!(plan.status, PlanStatus::Solved, "{what}");
    plan
}

/// What the file holds, read through a connection of its own.
struct Snapshot {
    counters: Counters,
    /// Every plan row, with its task's problem name.
    plans: Vec<Plan>,
    tasks: i64,
    /// Key rows whose precedent is missing, and precedents without any key row.
    orphan_keys: i64,
    keyless: i64,
}

async fn raw_pool(path: &Path) -> SqlitePool {
    // No create_if_missing: the file must be there. A busy timeout, as the store has.
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .busy_timeout(Duration::from_secs(30));
    SqlitePoolOptions::new()
        .max_connections(1)
        .connect_with(opts)
        .await
        .unwrap()
}

/// Plans of the same task share its row.
fn distinct_problems(plans: &[Plan]) -> usize {
    plans
        .iter()
        .map(|p| &p.problem)
        .collect::<std::collections::HashSet<_>>()
        .len()
}

async fn integrity(pool: &SqlitePool) -> Vec<String> {
    sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_all(pool)
        .await
        .unwrap()
}

async fn snapshot(pool: &SqlitePool) -> Snapshot {
    let rows: Vec<(String, i64, i64)> = sqlx::query_as("SELECT id, saved, used FROM precedents")
        .fetch_all(pool)
        .await
        .unwrap();
    // A plan's body is stored once by content, its stats in its row.
    let bodies: Vec<(String, String, String)> = sqlx::query_as(
        "SELECT pt.text, b.text, p.stats FROM plans p JOIN tasks t ON t.id = p.task_id
         JOIN contents pt ON pt.hash = t.problem_hash JOIN contents b ON b.hash = p.body_hash ORDER BY p.id",
    )
    .fetch_all(pool)
    .await
    .unwrap();
    let plans = bodies
        .iter()
        .map(|(problem, body, stats)| {
            let mut plan: serde_json::Value = serde_json::from_str(body).expect("a stored plan body is JSON");
            // The row keeps only the stats' fields that differ from a default's.
            let mut whole = serde_json::to_value(hiermap::engine::plan::PlanStats::default()).unwrap();
            let stored: serde_json::Map<String, serde_json::Value> =
                serde_json::from_str(stats).expect("stored stats are a JSON object");
            for (k, v) in stored {
                whole[k] = v;
            }
            plan["stats"] = whole;
            let plan: Plan = serde_json::from_value(plan).expect("a stored plan body is plan JSON");
            assert_eq!(&plan.problem, problem);
            plan
        })
        .collect();
    let scalar = |q: &'static str| async move { sqlx::query_scalar::<_, i64>(q).fetch_one(pool).await.unwrap() };
    Snapshot {
        counters: rows.into_iter().map(|(id, s, u)| (id, (s, u))).collect(),
        plans,
        tasks: scalar("SELECT COUNT(*) FROM tasks").await,
        orphan_keys: scalar(
            "SELECT COUNT(*) FROM precedent_keys k WHERE NOT EXISTS (SELECT 1 FROM precedents p WHERE p.id = k.precedent_id)",
        )
        .await,
        keyless: scalar(
            "SELECT COUNT(*) FROM precedents p WHERE NOT EXISTS (SELECT 1 FROM precedent_keys k WHERE k.precedent_id = p.id)",
        )
        .await,
    }
}

/// Plans task `i` with the library's planning flow — the one the CLI runs: retrieve, plan,
/// derive, save — on `store`.
fn library_run(rt: &tokio::runtime::Handle, store: &Store, tasks: &Tasks, i: usize) -> Result<Plan, String> {
    let base = Experience {
        store: store.clone(),
        rt: rt.clone(),
    };
    let task = Task::Pddl {
        domain: &tasks.domain,
        problem: tasks.problem(i),
    };
    let plan = plan_task(
        Some(&base),
        task,
        PlanOptions::default(),
        Use::default(),
        Hooks::default(),
    )
    .map_err(|e| e.to_string())?;
    if plan.status != PlanStatus::Solved {
        return Err(format!("{}: {:?}", plan.problem, plan.status));
    }
    Ok(plan)
}

const THREADS: usize = 8;
const CLI_LOOPS: usize = 2;
/// Runs of each process loop (each a `hiermap plan --db` process).
const CLI_RUNS: usize = 20;
/// Runs of each thread at least (they go on while any process loop does).
const MIN_THREAD_RUNS: usize = 8;
const DISTINCT_TASKS: usize = 12;

#[test]
fn threads_and_processes_on_one_fresh_file_lose_and_duplicate_nothing() {
    let t0 = Instant::now();
    let (dir, db) = temp_db();
    let url = format!("sqlite://{}", db.display());
    let mut tasks = Tasks::new(dir.path());
    for k in 0..DISTINCT_TASKS {
        tasks.add(7 + k % 5, 7000 + k as u64);
    }
    // The precedents task 0 leaves when planned from scratch (deterministic search), computed
    // here without any store: every worker starts on task 0, so the file must hold them.
    let cold: BTreeSet<String> = {
        let plan = plan_pddl(
            &tasks.domain,
            tasks.problem(0),
            &PlanOptions::default(),
            Hooks::default(),
        )
        .unwrap();
        saved_ids(&tasks, &plan).into_iter().collect()
    };
    assert!(!cold.is_empty());
    // Seeded schedules with repeats; every worker starts on task 0, so the first runs collide.
    // The process loops run their schedules; the threads keep planning (their schedules go on)
    // until the last process has exited, so every process runs while all threads write.
    let workers = THREADS + CLI_LOOPS;
    let schedule = |w: usize| {
        let mut rng = Rng::new(42 + w as u64);
        std::iter::once(0).chain(std::iter::repeat_with(move || rng.below(DISTINCT_TASKS)))
    };
    let processes_running = AtomicUsize::new(CLI_LOOPS);
    let saves_beside_processes = AtomicUsize::new(0);

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let handle = rt.handle().clone();
    // Threads 0..4 share one store (one pool, opened by whichever comes first); threads 4..8
    // open a store each — all of it racing the processes to create and migrate the file.
    let shared: OnceLock<Result<Store, String>> = OnceLock::new();
    let start = Barrier::new(workers);
    let library_plans: Mutex<Vec<Plan>> = Mutex::new(vec![]);
    let cli_outputs: Mutex<Vec<(String, Output)>> = Mutex::new(vec![]);
    std::thread::scope(|s| {
        for w in 0..workers {
            let (tasks, url, handle, shared, start) = (&tasks, &url, &handle, &shared, &start);
            let (library_plans, cli_outputs) = (&library_plans, &cli_outputs);
            let (processes_running, saves_beside_processes) = (&processes_running, &saves_beside_processes);
            s.spawn(move || {
                start.wait();
                if w >= THREADS {
                    // A loop of `hiermap plan --db` processes, one after another.
                    for (r, i) in schedule(w).take(CLI_RUNS).enumerate() {
                        let o = run_cli(tasks, i, url).output().unwrap();
                        cli_outputs
                            .lock()
                            .unwrap()
                            .push((format!("process loop {w}, run {r}, {}", tasks.names[i]), o));
                    }
                    processes_running.fetch_sub(1, Ordering::SeqCst);
                    return;
                }
                let own;
                let store = if w < 4 {
                    shared
                        .get_or_init(|| handle.block_on(Store::open(url)).map_err(|e| e.to_string()))
                        .as_ref()
                        .unwrap_or_else(|e| panic!("thread {w}: open: {e}"))
                } else {
                    own = handle
                        .block_on(Store::open(url))
                        .unwrap_or_else(|e| panic!("thread {w}: open: {e}"));
                    &own
                };
                for (r, i) in schedule(w).enumerate() {
                    let beside = processes_running.load(Ordering::SeqCst) > 0;
                    if !beside && r >= MIN_THREAD_RUNS {
                        break;
                    }
                    let plan = library_run(handle, store, tasks, i)
                        .unwrap_or_else(|e| panic!("thread {w}, run {r}, {}: {e}", tasks.names[i]));
                    library_plans.lock().unwrap().push(plan);
                    if beside && processes_running.load(Ordering::SeqCst) > 0 {
                        saves_beside_processes.fetch_add(1, Ordering::SeqCst);
                    }
                }
            });
        }
    });
    let mut plans = library_plans.into_inner().unwrap();
    let cli_outputs = cli_outputs.into_inner().unwrap();
    for (what, o) in &cli_outputs {
        plans.push(committed_plan(what, o));
    }
    let runs = plans.len();
    assert_eq!(cli_outputs.len(), CLI_LOOPS * CLI_RUNS);
    assert!(runs >= CLI_LOOPS * CLI_RUNS + THREADS * MIN_THREAD_RUNS);

    let expected = counters_of(&tasks, &plans);
    let saved_ids: BTreeSet<String> = expected
        .iter()
        .filter(|(_, c)| c.0 > 0)
        .map(|(id, _)| id.clone())
        .collect();
    assert!(
        cold.is_subset(&saved_ids),
        "task 0's precedents from scratch are missing: {cold:?} vs {saved_ids:?}"
    );
    assert!(
        expected.values().all(|&(saved, _)| saved > 0),
        "a run used a precedent no run saved: {expected:?}"
    );
    let (snap, check) = rt.block_on(async {
        let pool = raw_pool(&db).await;
        let r = (snapshot(&pool).await, integrity(&pool).await);
        pool.close().await;
        r
    });
    assert_eq!(check, vec!["ok".to_string()]);
    assert_eq!(
        snap.tasks as usize,
        distinct_problems(&snap.plans),
        "one task row per task planned"
    );
    assert_eq!(snap.plans.len(), runs, "one plan row per run");
    assert!(
        beyond("the concurrent runs", &plans, &snap.plans).is_empty(),
        "the plan rows are exactly the runs' plans"
    );
    // Exactly the expected precedents, each once (the id is the primary key), with counters
    // that add up to the saves that produced and used them: no lost update.
    assert_eq!(snap.counters, expected);
    assert_eq!(
        counters_of(&tasks, &snap.plans),
        expected,
        "the stored plans account for the counters"
    );
    assert_eq!((snap.orphan_keys, snap.keyless), (0, 0));

    let from_scratch = plans.iter().filter(|p| !p.stats.reused).count();
    let reused = runs - from_scratch;
    let collided = expected.values().filter(|c| c.0 > 1).count();
    assert!(reused > 0, "repeated tasks reuse their precedents");
    eprintln!(
        "store_concurrency: {THREADS} threads + {CLI_LOOPS} process loops ({} hiermap processes), {runs} saves \
         ({} by threads while processes ran): {from_scratch} from scratch, {reused} reused; {} precedents \
         ({collided} saved by more than one run, max saved {}); {:.1} s",
        cli_outputs.len(),
        saves_beside_processes.load(Ordering::SeqCst),
        expected.len(),
        expected.values().map(|c| c.0).max().unwrap_or(0),
        t0.elapsed().as_secs_f64()
    );
}

// ---- SIGKILL ------------------------------------------------------------------------------

/// Whether process `pid` is inside a write transaction on the database whose `-shm` file is
/// `shm`: it holds SQLite's WAL write lock — an exclusive POSIX lock on byte 120 of the `-shm`
/// file, taken by `BEGIN IMMEDIATE` and released when the transaction ends — and not the lock
/// on byte 121 that WAL-index recovery (at open) holds together with it. (The database file
/// itself is only ever locked at offsets from 2^30 on.) Read from /proc/locks.
fn in_write_transaction(pid: u32, shm: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    let Ok(meta) = std::fs::metadata(shm) else {
        return false;
    };
    let (pid, ino) = (pid.to_string(), meta.ino().to_string());
    let locks = std::fs::read_to_string("/proc/locks").expect("/proc/locks");
    // "1: POSIX  ADVISORY  WRITE 4242 fe:00:123456 120 120" (waiters, "->", have 9 fields)
    let held: Vec<(bool, u64, u64)> = locks
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .filter(|f| f.len() == 8 && f[1] == "POSIX" && f[4] == pid && f[5].rsplit(':').next() == Some(&ino))
        .filter_map(|f| Some((f[3] == "WRITE", f[6].parse().ok()?, f[7].parse().ok()?)))
        .collect();
    held.contains(&(true, 120, 120)) && !held.iter().any(|&(_, a, b)| a <= 121 && 121 <= b)
}

/// The state letter of a /proc `stat` line (`R`, `S`, `T`, `Z`, …).
fn state(stat: &str) -> Option<char> {
    stat.rsplit(')').next()?.trim_start().chars().next()
}

/// Stops `pid` and waits until all its threads are stopped; false if it has already exited
/// (a zombie, which SIGSTOP does not stop).
fn stop(pid: u32) -> bool {
    assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGSTOP) }, 0);
    loop {
        let main = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        if matches!(state(&main), Some('Z' | 'X')) {
            return false;
        }
        // Threads that have ended (Z, X, or gone) do not matter.
        let all = std::fs::read_dir(format!("/proc/{pid}/task")).unwrap().all(|t| {
            std::fs::read_to_string(t.unwrap().path().join("stat"))
                .map_or(true, |s| matches!(state(&s), Some('T' | 'Z' | 'X')))
        });
        if all {
            return true;
        }
        std::thread::sleep(Duration::from_micros(50));
    }
}

/// How a victim ended.
#[derive(Debug, PartialEq)]
enum Kill {
    /// Killed inside a write transaction (holding the WAL write lock): on a migrated file the
    /// only one a `hiermap plan --db` run opens is its save.
    InTransaction,
    /// Killed elsewhere (starting, opening, planning, printing).
    Elsewhere,
    /// It finished before the kill came.
    Finished(Output),
}

/// Kills `child` with SIGKILL after `delay`; with `hunt`, keeps watching it after the delay and
/// kills it the moment it is seen inside a write transaction (confirmed once it is stopped).
fn kill_victim(mut child: Child, shm: &Path, delay: Duration, hunt: bool) -> Kill {
    let pid = child.id();
    // Drain the pipes meanwhile, so a victim never blocks on a full one.
    let drain = |mut r: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            let mut v = vec![];
            r.read_to_end(&mut v).unwrap();
            v
        })
    };
    let stdout = drain(Box::new(child.stdout.take().unwrap()));
    let stderr = drain(Box::new(child.stderr.take().unwrap()));
    let finished = |mut child: Child| {
        let status = child.wait().unwrap();
        Kill::Finished(Output {
            status,
            stdout: stdout.join().unwrap(),
            stderr: stderr.join().unwrap(),
        })
    };
    std::thread::sleep(delay);
    let kind = loop {
        if child.try_wait().unwrap().is_some() {
            return finished(child);
        }
        if !hunt || in_write_transaction(pid, shm) {
            if !stop(pid) {
                return finished(child);
            }
            if in_write_transaction(pid, shm) {
                break Kill::InTransaction;
            }
            if !hunt {
                break Kill::Elsewhere;
            }
            assert_eq!(unsafe { libc::kill(pid as i32, libc::SIGCONT) }, 0);
        }
        std::thread::yield_now();
    };
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert_eq!(status.signal(), Some(libc::SIGKILL), "{status}");
    kind
}

const KILLS: usize = 20;

#[test]
fn writers_killed_mid_transaction_leave_an_intact_file_with_every_committed_precedent() {
    let t0 = Instant::now();
    let (dir, db) = temp_db();
    let shm = db.with_extension("db-shm");
    let url = format!("sqlite://{}", db.display());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    drop(rt.block_on(Store::open(&url)).unwrap());
    let mut tasks = Tasks::new(dir.path());
    let mut rng = Rng::new(2024);
    // Plans known to be committed: runs that exited 0 after saving.
    let mut committed: Vec<Plan> = vec![];
    // Calibration: how long one process lives (the fastest of three runs, the first from
    // scratch and the others reusing its precedent, as load on the machine only slows runs down).
    let first = tasks.add(10, 9000);
    let life = (0..3)
        .map(|k| {
            let t = Instant::now();
            let o = run_cli(&tasks, first, &url).output().unwrap();
            committed.push(committed_plan(&format!("calibration {k}"), &o));
            t.elapsed()
        })
        .min()
        .unwrap();
    let (mut in_tx, mut elsewhere, mut finished, mut rolled_back) = (0, 0, 0, 0);
    let mut kills = 0;
    let mut seed = 9001;
    while kills < KILLS {
        // (Only a guard against looping forever: a hunt can miss a short transaction.)
        assert!(finished < 10 * KILLS, "victims keep finishing before the kill");
        // Between kills, a run that completes (sometimes a task met before, so reuse is tried).
        let i = if rng.below(3) == 0 {
            rng.below(tasks.names.len())
        } else {
            seed += 1;
            tasks.add(8 + rng.below(5), seed)
        };
        let what = format!("completed run on {}", tasks.names[i]);
        committed.push(committed_plan(&what, &run_cli(&tasks, i, &url).output().unwrap()));
        // The victim: a fresh task, killed after a seeded delay within its expected life;
        // every other kill hunts for the save transaction after its delay.
        seed += 1;
        let v = tasks.add(8 + rng.below(5), seed);
        let hunt = kills % 2 == 0;
        let delay = life.mul_f64(rng.below(1000) as f64 / 1000.0 * if hunt { 0.3 } else { 0.9 });
        let child = run_cli(&tasks, v, &url).spawn().unwrap();
        let kind = kill_victim(child, &shm, delay, hunt);
        match &kind {
            Kill::Finished(o) => {
                finished += 1;
                committed.push(committed_plan(&format!("victim {}", tasks.names[v]), o));
                continue;
            }
            Kill::InTransaction => in_tx += 1,
            Kill::Elsewhere => elsewhere += 1,
        }
        kills += 1;
        // After each kill: the file is intact, every committed plan is there, and whatever is
        // there is whole (the counters are those of the plan rows present).
        let (snap, check) = rt.block_on(async {
            let pool = raw_pool(&db).await;
            let r = (snapshot(&pool).await, integrity(&pool).await);
            pool.close().await;
            r
        });
        assert_eq!(check, vec!["ok".to_string()], "after kill {kills}");
        beyond(&format!("after kill {kills}"), &committed, &snap.plans);
        assert_eq!(snap.counters, counters_of(&tasks, &snap.plans), "after kill {kills}");
        assert_eq!(
            snap.tasks as usize,
            distinct_problems(&snap.plans),
            "after kill {kills}"
        );
        if kind == Kill::InTransaction && !snap.plans.iter().any(|p| p.problem == tasks.names[v]) {
            rolled_back += 1;
        }
    }

    // At the end: integrity, every committed precedent with exactly its committed counters
    // (plus those of victims whose commit completed before the kill), and a store that opens,
    // migrates and plans on.
    let pool = rt.block_on(raw_pool(&db));
    assert_eq!(rt.block_on(integrity(&pool)), vec!["ok".to_string()]);
    let fk: Vec<(String, i64, String, i64)> = rt
        .block_on(sqlx::query_as("PRAGMA foreign_key_check").fetch_all(&pool))
        .unwrap();
    assert!(fk.is_empty(), "{fk:?}");
    let snap = rt.block_on(snapshot(&pool));
    rt.block_on(pool.close());
    let known = counters_of(&tasks, &committed);
    for (id, &(saved, used)) in &known {
        let (s, u) = snap
            .counters
            .get(id)
            .copied()
            .unwrap_or_else(|| panic!("precedent {id} lost"));
        assert!(
            s >= saved && u >= used,
            "{id}: stored ({s}, {u}), committed ({saved}, {used})"
        );
    }
    // Rows beyond the committed runs: victims whose commit completed just before the kill.
    let victims_committed = beyond("at the end", &committed, &snap.plans).len();
    assert_eq!(snap.counters, counters_of(&tasks, &snap.plans));
    assert_eq!((snap.orphan_keys, snap.keyless), (0, 0));
    let store = rt
        .block_on(Store::open(&url))
        .expect("the store reopens after the kills");
    assert_eq!(
        rt.block_on(store.precedent_count()).unwrap(),
        snap.counters.len() as i64
    );
    drop(store);
    let again = committed_plan("after the kills", &run_cli(&tasks, first, &url).output().unwrap());
    assert!(again.stats.reused, "a committed precedent is found and reused");
    assert!(in_tx > 0, "no kill landed inside a save transaction");
    eprintln!(
        "store_concurrency: {kills} SIGKILLs ({in_tx} inside the save transaction, {rolled_back} of them \
         rolled back; {elsewhere} elsewhere; \
         {finished} victims finished first), {} committed runs, {victims_committed} victims' saves committed \
         before the kill; process life {:.0} ms; {:.1} s",
        committed.len(),
        life.as_secs_f64() * 1000.0,
        t0.elapsed().as_secs_f64()
    );
}
