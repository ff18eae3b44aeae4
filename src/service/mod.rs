//! The planning service behind the HTTP API: a bounded queue of posted tasks, a pool of
//! planning threads (CPU-bound work never runs on the async threads), the state of each
//! live plan for waiting clients and event streams, and the plan rows in the store.

pub mod task;

use crate::engine::plan::Plan;
use crate::engine::{Hooks, PlanOptions};
use crate::planning::{self, Experience, Learned};
pub use crate::store::Status;
use crate::store::{Finished, NewPlan, PlanRef, PlanSlot, Retention, Store, StoreError};
use rustc_hash::FxHashMap;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use task::Parsed;
use tokio::sync::watch;

/// Limits and defaults of the service.
#[derive(Clone, Debug)]
pub struct Config {
    /// Planning threads.
    pub workers: usize,
    /// Tasks waiting for a planning thread, at most (then 503).
    pub queue: usize,
    pub default_time_limit: Duration,
    pub max_time_limit: Duration,
    /// How long `POST /api/tasks` waits for the plan by default, and at most.
    pub default_wait: Duration,
    pub max_wait: Duration,
    /// How long a stopping server lets running plans finish before cancelling them.
    pub grace: Duration,
    /// Estimated memory of the tasks queued and running, at most (then 503).
    pub memory_budget: usize,
    /// How long this server's heartbeat holds: a server silent for longer is dead, and a
    /// live one marks its unfinished plans interrupted. Renewed every quarter of it.
    pub lease: Duration,
    /// Which finished plans the base keeps (applied every [`RETAIN_EVERY`]).
    pub retention: Retention,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            workers: std::thread::available_parallelism().map_or(2, |n| n.get()),
            queue: 1024,
            default_time_limit: Duration::from_secs(10),
            max_time_limit: Duration::from_secs(120),
            default_wait: Duration::from_millis(2000),
            max_wait: Duration::from_secs(60),
            grace: Duration::from_secs(10),
            memory_budget: default_memory_budget(),
            lease: Duration::from_secs(20),
            retention: Retention::default(),
        }
    }
}

/// A quarter of the machine's memory (from /proc/meminfo), at most 768 MiB; 384 MiB when it
/// cannot be read. Half is for the tasks queued and running, half for the planning runs
/// themselves ([`Service::run_allowance`]); with the server's caches beside them the process
/// stays under 1 GB.
pub fn default_memory_budget() -> usize {
    const CAP: usize = 768 << 20;
    match machine_memory() {
        Some(total) => (total / 4).min(CAP),
        None => CAP / 2,
    }
}

/// The machine's memory in bytes (Linux's /proc/meminfo), if it can be read.
pub fn machine_memory() -> Option<usize> {
    std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<usize>().ok())
            .map(|kb| kb.saturating_mul(1024))
    })
}

/// The memory a task is estimated to cost while queued, from the size of its posted JSON: the
/// posted text, its parsed form and the row's request grow with it. What a run allocates on
/// top is the engine's own budget to bound.
pub fn task_cost(posted_bytes: usize) -> usize {
    posted_bytes
        .saturating_mul(TASK_BYTES_PER_POSTED_BYTE)
        .saturating_add(TASK_BASE_BYTES)
}

/// See [`task_cost`]. Large enough for the worst shape of task known, many small goal
/// conjuncts.
pub const TASK_BYTES_PER_POSTED_BYTE: usize = 80;
pub const TASK_BASE_BYTES: usize = 256 * 1024;

/// An id for an internal error: the log line that has its details and the client's answer
/// carry it (the client never sees the details).
pub fn error_id() -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    format!(
        "{secs:x}-{:x}-{:x}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    )
}

/// Search progress of a running plan: the engine's, its time counted from the plan's start.
pub use crate::engine::search::Progress;

/// What is known of a live plan now.
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub status: Status,
    pub progress: Option<Progress>,
    pub plan: Option<Arc<Plan>>,
    pub error: Option<String>,
}

/// The options a client may give with a task.
#[derive(Clone, Debug)]
pub struct TaskOptions {
    pub time_limit: Duration,
    /// Whether the run reuses the base's precedents, and saves its own.
    pub experience: planning::Use,
    /// Multi-agent tasks: the seed of the coalition vote's tie-breaks.
    pub seed: u64,
    /// The client's memory limit for the run, in bytes; never above the server's own share
    /// for one run ([`Service::run_allowance`]).
    pub memory_limit: Option<usize>,
    /// Time to look for cheaper plans after the first (`None`: the engine's default).
    pub improve_ms: Option<u64>,
}

/// A task accepted by the service, while it is queued or running.
pub struct Job {
    /// The row's id, filled in when its create commits: known to everyone who gets the job
    /// from the service, though the planning thread may start before (see [`Service::submit`]).
    slot: PlanSlot,
    created_at: std::sync::OnceLock<String>,
    pub name: String,
    pub kind: &'static str,
    cancel: AtomicBool,
    /// Deleted while live: no longer to be found, nor kept once finished.
    forgotten: AtomicBool,
    state: watch::Sender<Snapshot>,
    work: Mutex<Option<(Parsed, TaskOptions)>>,
    /// [`OPEN`], [`CANCEL_ACCEPTED`] or [`DECIDED`]: a cancel is accepted (202) only while
    /// the outcome is open, and an outcome decided after an accepted cancel is `cancelled`,
    /// so a 202 is never followed by another final status.
    phase: AtomicU8,
    /// The memory charged to the server's budget while the task is queued or running.
    cost: usize,
}

const OPEN: u8 = 0;
const CANCEL_ACCEPTED: u8 = 1;
const DECIDED: u8 = 2;

/// What asking a plan to stop did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cancel {
    /// The plan will end `cancelled` (asked now or before).
    Accepted,
    /// Its outcome was already decided: it ends as it ended.
    Finished,
    /// No such live plan.
    NotLive,
}

impl Job {
    /// The plan's id (set before [`Service::submit`] hands the job out).
    pub fn id(&self) -> i64 {
        self.slot.get().expect("a submitted plan has its id")
    }

    /// When the plan was posted (the row's creation time).
    pub fn created_at(&self) -> &str {
        self.created_at.get().map_or("", String::as_str)
    }

    /// The plan's row, by id once known, else by the slot its create fills in.
    fn row(&self) -> PlanRef {
        match self.slot.get() {
            Some(id) => PlanRef::Id(id),
            None => PlanRef::Slot(self.slot.clone()),
        }
    }

    pub fn snapshot(&self) -> Snapshot {
        self.state.borrow().clone()
    }

    pub fn subscribe(&self) -> watch::Receiver<Snapshot> {
        self.state.subscribe()
    }

    /// Whether the plan was deleted while live.
    pub fn is_forgotten(&self) -> bool {
        self.forgotten.load(Ordering::SeqCst)
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("the planning queue is full ({0} tasks waiting); retry later")]
    QueueFull(usize),
    #[error(
        "the server's memory budget for tasks is taken ({used_mb} of {budget_mb} MB; this task needs about {need_mb} MB); retry later"
    )]
    OverBudget {
        need_mb: usize,
        used_mb: usize,
        budget_mb: usize,
    },
    #[error("the server is shutting down")]
    ShuttingDown,
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Planning figures for `/metrics`.
#[derive(Default)]
pub struct Metrics {
    pub finished: [AtomicU64; Status::ALL.len()],
    pub reused: AtomicU64,
    /// Planning time histogram: counts of plans at or under each bound (ms), and the sum.
    pub planning_ms_buckets: [AtomicU64; PLANNING_BUCKETS.len()],
    pub planning_ms_count: AtomicU64,
    pub planning_us_sum: AtomicU64,
}

/// Bounds of the planning time histogram, in milliseconds.
pub const PLANNING_BUCKETS: [f64; 12] = [
    0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 25.0, 100.0, 1000.0, 10_000.0, 60_000.0,
];

impl Metrics {
    fn observe(&self, status: Status, plan: Option<&Plan>) {
        let i = Status::ALL.iter().position(|&s| s == status).expect("a status");
        self.finished[i].fetch_add(1, Ordering::Relaxed);
        if let Some(p) = plan {
            if p.stats.reused {
                self.reused.fetch_add(1, Ordering::Relaxed);
            }
            let ms = p.stats.planning_ms;
            for (k, b) in PLANNING_BUCKETS.iter().enumerate() {
                if ms <= *b {
                    self.planning_ms_buckets[k].fetch_add(1, Ordering::Relaxed);
                }
            }
            self.planning_ms_count.fetch_add(1, Ordering::Relaxed);
            self.planning_us_sum.fetch_add((ms * 1000.0) as u64, Ordering::Relaxed);
        }
    }
}

struct Inner {
    store: Store,
    rt: tokio::runtime::Handle,
    cfg: Config,
    instance: String,
    /// This host's identity (see `host_id`), when known.
    host: Option<String>,
    /// Set once the service has stopped (`shutdown` runs once; later calls wait for it).
    stopped: tokio::sync::OnceCell<()>,
    queue: Mutex<VecDeque<Arc<Job>>>,
    ready: Condvar,
    /// Tasks accepted and not yet picked up (the queue bound).
    waiting: AtomicUsize,
    running: AtomicUsize,
    /// Finished plans whose write is queued and not yet committed.
    finishing: AtomicUsize,
    /// Memory charged by the tasks queued and running (see [`task_cost`]).
    charged: AtomicUsize,
    /// Parsing slots (see [`Service::parse_slot`]).
    parsing: tokio::sync::Semaphore,
    live: Mutex<FxHashMap<i64, Arc<Job>>>,
    stopping: AtomicBool,
    metrics: Metrics,
    threads: Mutex<Vec<std::thread::JoinHandle<()>>>,
}

/// A posted task's share of the memory budget, taken before it is parsed; given back when
/// dropped unless [`Service::submit`] took it over for the queued task.
pub struct Admission {
    service: Service,
    cost: usize,
}

impl Admission {
    fn hand_over(mut self) -> usize {
        std::mem::take(&mut self.cost)
    }
}

impl Drop for Admission {
    fn drop(&mut self) {
        if self.cost > 0 {
            self.service.0.charged.fetch_sub(self.cost, Ordering::SeqCst);
        }
    }
}

/// The planning service: cheap to clone, shared by every request.
#[derive(Clone)]
pub struct Service(Arc<Inner>);

impl Service {
    /// Starts the planning threads on `store`; `rt` is the multi-thread runtime the store's
    /// connections live on. Marks interrupted the unfinished plans of servers no longer alive.
    pub async fn start(store: Store, rt: tokio::runtime::Handle, cfg: Config) -> Result<Service, StoreError> {
        let instance = format!(
            "{:x}-{:x}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        );
        let host = host_id();
        let lease = cfg.lease.max(MIN_LEASE);
        store
            .heartbeat_lease(&instance, std::process::id(), host.as_deref(), lease.as_secs_f64())
            .await?;
        sweep(&store, &instance, host.as_deref(), lease).await?;
        let workers = cfg.workers.max(1);
        let s = Service(Arc::new(Inner {
            store,
            rt,
            cfg,
            instance,
            host,
            stopped: tokio::sync::OnceCell::new(),
            queue: Mutex::new(VecDeque::new()),
            ready: Condvar::new(),
            waiting: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
            finishing: AtomicUsize::new(0),
            charged: AtomicUsize::new(0),
            parsing: tokio::sync::Semaphore::new(workers),
            live: Mutex::new(FxHashMap::default()),
            stopping: AtomicBool::new(false),
            metrics: Metrics::default(),
            threads: Mutex::new(vec![]),
        }));
        for k in 0..workers {
            let me = s.clone();
            let t = std::thread::Builder::new()
                .name(format!("planner-{k}"))
                .spawn(move || me.work())
                .expect("a planning thread starts");
            s.0.threads.lock().expect("threads").push(t);
        }
        // The lease: renewed every quarter of it; each renewal also looks for peers whose
        // lease expired (or whose process on this host is gone) and marks their unfinished
        // plans interrupted, so a live server does not wait for a restart to do it.
        let me = s.clone();
        s.0.rt.spawn(async move {
            let mut tick = tokio::time::interval(lease / 4);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                if me.0.stopping.load(Ordering::Relaxed) {
                    break;
                }
                let (store, host) = (&me.0.store, me.0.host.as_deref());
                let beat = store.heartbeat_lease(&me.0.instance, std::process::id(), host, lease.as_secs_f64());
                if let Err(e) = beat.await {
                    tracing::warn!(error = %e, "heartbeat");
                    continue;
                }
                if let Err(e) = sweep(store, &me.0.instance, host, lease).await {
                    tracing::warn!(error = %e, "marking a dead server's plans interrupted");
                }
            }
        });
        s.spawn_retention();
        Ok(s)
    }

    /// Applies the retention now and every [`RETAIN_EVERY`], and sweeps the texts deleted
    /// plans left (deleting through the API leaves them to this).
    fn spawn_retention(&self) {
        let me = self.clone();
        self.0.rt.spawn(async move {
            let mut tick = tokio::time::interval(RETAIN_EVERY);
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            loop {
                tick.tick().await;
                if me.0.stopping.load(Ordering::Relaxed) {
                    break;
                }
                match me.0.store.retain(&me.0.cfg.retention).await {
                    Ok(0) => {}
                    Ok(n) => tracing::info!(removed = n, "retention removed finished plans"),
                    Err(e) => tracing::warn!(error = %e, "retention"),
                }
            }
        });
    }

    pub fn store(&self) -> &Store {
        &self.0.store
    }

    pub fn config(&self) -> &Config {
        &self.0.cfg
    }

    pub fn metrics(&self) -> &Metrics {
        &self.0.metrics
    }

    /// Tasks waiting for a planning thread, and plans running.
    pub fn load(&self) -> (usize, usize) {
        (
            self.0.waiting.load(Ordering::Relaxed),
            self.0.running.load(Ordering::Relaxed),
        )
    }

    pub fn is_stopping(&self) -> bool {
        self.0.stopping.load(Ordering::Relaxed)
    }

    /// The live (queued or running) plan `id`, if any.
    pub fn live(&self, id: i64) -> Option<Arc<Job>> {
        self.0.live.lock().expect("live").get(&id).cloned()
    }

    /// Takes a posted task's share of the memory budget before it is parsed (reading a task
    /// costs about what keeping it does, see [`task_cost`]): a burst of large posts is
    /// answered 503 instead of being parsed all at once. The share is the queued task's once
    /// it is submitted, and is given back if it never is.
    pub fn admit(&self, posted_bytes: usize) -> Result<Admission, ServiceError> {
        if self.is_stopping() {
            return Err(ServiceError::ShuttingDown);
        }
        let cost = task_cost(posted_bytes);
        self.charge(cost)?;
        Ok(Admission {
            service: self.clone(),
            cost,
        })
    }

    /// Waits for one of the parsing slots: as many as planning threads, since parsing is CPU
    /// work and more at once only adds their peaks of memory.
    pub async fn parse_slot(&self) -> tokio::sync::SemaphorePermit<'_> {
        self.0
            .parsing
            .acquire()
            .await
            .expect("the parsing gate is never closed")
    }

    /// The memory one planning run may use: the half of the budget that queued tasks do not
    /// take, shared by the planning threads, and never more than the engine's own default.
    pub fn run_allowance(&self) -> usize {
        let workers = self.0.cfg.workers.max(1);
        (self.0.cfg.memory_budget / 2 / workers).clamp(16 << 20, crate::engine::planner::PLAN_MEMORY_BYTES)
    }

    /// Accepts a task: its row in the store (queued) and a place in the queue. `admission`
    /// is the share of the memory budget taken for it ([`Service::admit`]); `wait`, how long
    /// the client waits for the plan (the row's commit may then wait a part of that for
    /// the plan's finish, to write both at once: [`HOLD_MAX`]).
    pub async fn submit(
        &self,
        parsed: Parsed,
        name: String,
        opts: TaskOptions,
        request: &str,
        admission: Admission,
        wait: Duration,
    ) -> Result<Arc<Job>, ServiceError> {
        if self.is_stopping() {
            return Err(ServiceError::ShuttingDown);
        }
        let cap = self.0.cfg.queue;
        if self.0.waiting.fetch_add(1, Ordering::SeqCst) >= cap {
            self.0.waiting.fetch_sub(1, Ordering::SeqCst);
            return Err(ServiceError::QueueFull(cap));
        }
        let cost = admission.hand_over();
        let kind = parsed.kind();
        let (domain, problem) = parsed.names();
        // The row's create is queued, and the task with it: planning starts while the row
        // commits (the plan's later writes name it by its slot, and the writer takes writes
        // in order). Most plans finish within that commit; their create and finish then
        // share one transaction.
        let slot = PlanSlot::default();
        let created = self.0.store.send_create(
            &NewPlan {
                kind,
                name: &name,
                domain: &domain,
                problem: &problem,
                request,
                owner: &self.0.instance,
                hold: wait.div_f64(2.0).min(HOLD_MAX),
            },
            Some(slot.clone()),
        );
        let created = match created {
            Ok(x) => x,
            Err(e) => {
                self.0.waiting.fetch_sub(1, Ordering::SeqCst);
                self.0.charged.fetch_sub(cost, Ordering::SeqCst);
                return Err(e.into());
            }
        };
        let (state, _) = watch::channel(Snapshot {
            status: Status::Queued,
            progress: None,
            plan: None,
            error: None,
        });
        let job = Arc::new(Job {
            slot,
            created_at: Default::default(),
            name,
            kind,
            cancel: AtomicBool::new(false),
            forgotten: AtomicBool::new(false),
            state,
            work: Mutex::new(Some((parsed, opts))),
            phase: AtomicU8::new(OPEN),
            cost,
        });
        self.0.queue.lock().expect("queue").push_back(job.clone());
        self.0.ready.notify_one();
        // Once the row commits the plan is live: on a task of its own, so that a client
        // leaving meanwhile (this future dropped) does not leave a running plan unknown.
        let (me, j) = (self.clone(), job.clone());
        let registered = tokio::spawn(async move {
            let (id, created_at) = match created.await {
                Ok(x) => x,
                Err(e) => {
                    // Its planning thread finds it cancelled; its writes find no row.
                    j.cancel.store(true, Ordering::SeqCst);
                    return Err(e);
                }
            };
            let _ = j.created_at.set(created_at);
            // Live until finished; a plan that finished meanwhile has already left (checked
            // under the lock its finish takes to leave).
            let mut live = me.0.live.lock().expect("live");
            if !j.snapshot().status.is_final() {
                live.insert(id, j.clone());
            }
            Ok(())
        });
        match registered.await {
            Ok(r) => r?,
            Err(e) if e.is_panic() => std::panic::resume_unwind(e.into_panic()),
            // Cancelled: the runtime is stopping.
            Err(_) => return Err(ServiceError::ShuttingDown),
        }
        Ok(job)
    }

    /// Asks the live plan `id` to stop; a queued one is finished as cancelled at once. Once
    /// accepted, the plan ends `cancelled` whatever its search returns; a plan whose outcome
    /// was decided first is not cancelled ([`Cancel::Finished`]).
    pub async fn cancel(&self, id: i64) -> Result<Cancel, StoreError> {
        let Some(job) = self.live(id) else {
            return Ok(Cancel::NotLive);
        };
        match job
            .phase
            .compare_exchange(OPEN, CANCEL_ACCEPTED, Ordering::SeqCst, Ordering::SeqCst)
        {
            Ok(_) => {}
            Err(CANCEL_ACCEPTED) => return Ok(Cancel::Accepted),
            Err(_) => return Ok(Cancel::Finished),
        }
        job.cancel.store(true, Ordering::SeqCst);
        let queued = {
            let mut q = self.0.queue.lock().expect("queue");
            let before = q.len();
            q.retain(|j| j.slot.get() != Some(id));
            before != q.len()
        };
        if queued {
            self.0.waiting.fetch_sub(1, Ordering::SeqCst);
            self.finish(
                &job,
                Status::Cancelled,
                None,
                Some("cancelled before it started".into()),
                vec![],
                false,
            )
            .await?;
        }
        Ok(Cancel::Accepted)
    }

    /// Takes `cost` bytes of the memory budget for queued and running tasks (half of the
    /// whole: the other half is the planning runs', [`Service::run_allowance`]), or says how
    /// full it is.
    fn charge(&self, cost: usize) -> Result<(), ServiceError> {
        let budget = self.0.cfg.memory_budget / 2;
        let mut used = self.0.charged.load(Ordering::SeqCst);
        loop {
            // The first task always fits an empty budget (a budget smaller than one task
            // would otherwise refuse it for ever).
            if used > 0 && used.saturating_add(cost) > budget {
                return Err(ServiceError::OverBudget {
                    need_mb: cost.div_ceil(1 << 20),
                    used_mb: used >> 20,
                    budget_mb: budget >> 20,
                });
            }
            match self
                .0
                .charged
                .compare_exchange(used, used + cost, Ordering::SeqCst, Ordering::SeqCst)
            {
                Ok(_) => return Ok(()),
                Err(now) => used = now,
            }
        }
    }

    /// Memory charged now by the tasks queued and running, and the budget they share.
    pub fn memory(&self) -> (usize, usize) {
        (self.0.charged.load(Ordering::SeqCst), self.0.cfg.memory_budget / 2)
    }

    /// Forgets the live plan `id` (it is being deleted): it is cancelled and leaves the live
    /// set at once, though its planning thread may take a moment to stop.
    pub async fn forget(&self, id: i64) -> Result<(), StoreError> {
        if let Some(job) = self.live(id) {
            job.forgotten.store(true, Ordering::SeqCst);
            self.cancel(id).await?;
            self.0.live.lock().expect("live").remove(&id);
        }
        Ok(())
    }

    /// Stops taking work: queued tasks are marked interrupted, running plans get `grace` to
    /// finish and are then cancelled; returns when every planning thread has stopped and the
    /// plans left are marked. Runs once: a second call waits for the first to be done.
    pub async fn shutdown(&self) {
        self.0.stopped.get_or_init(|| self.stop()).await;
    }

    async fn stop(&self) {
        self.0.stopping.store(true, Ordering::SeqCst);
        let queued: Vec<Arc<Job>> = self.0.queue.lock().expect("queue").drain(..).collect();
        for job in queued {
            self.0.waiting.fetch_sub(1, Ordering::SeqCst);
            let why = "the server stopped before the plan started".to_string();
            if let Err(e) = self
                .finish(&job, Status::Interrupted, None, Some(why), vec![], false)
                .await
            {
                tracing::warn!(error = %e, plan = ?job.slot.get(), "marking a queued plan interrupted");
            }
        }
        self.0.ready.notify_all();
        let deadline = Instant::now() + self.0.cfg.grace;
        while self.0.running.load(Ordering::SeqCst) > 0 && Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        for job in self.0.live.lock().expect("live").values() {
            job.cancel.store(true, Ordering::SeqCst);
        }
        let threads: Vec<_> = self.0.threads.lock().expect("threads").drain(..).collect();
        let _ = tokio::task::spawn_blocking(move || {
            for t in threads {
                let _ = t.join();
            }
        })
        .await;
        // Plans finished by the threads just stopped may still be waiting for their commit.
        while self.0.finishing.load(Ordering::SeqCst) > 0 && Instant::now() < deadline + FINISH_WAIT {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let left = self
            .0
            .store
            .mark_interrupted(
                Some(&self.0.instance),
                self.0.cfg.lease.max(MIN_LEASE).as_secs_f64(),
                "the server stopped before the plan was done",
            )
            .await;
        if let Err(e) = left {
            tracing::warn!(error = %e, "marking unfinished plans interrupted");
        }
    }

    /// A planning thread: takes tasks until the service stops.
    fn work(&self) {
        loop {
            let job = {
                let mut q = self.0.queue.lock().expect("queue");
                loop {
                    if let Some(j) = q.pop_front() {
                        break Some(j);
                    }
                    if self.is_stopping() {
                        break None;
                    }
                    q = self.0.ready.wait(q).expect("queue");
                }
            };
            let Some(job) = job else { return };
            self.0.waiting.fetch_sub(1, Ordering::SeqCst);
            self.0.running.fetch_add(1, Ordering::SeqCst);
            self.run(&job);
            self.0.running.fetch_sub(1, Ordering::SeqCst);
        }
    }

    fn run(&self, job: &Arc<Job>) {
        let Some((parsed, opts)) = job.work.lock().expect("work").take() else {
            return;
        };
        let rt = self.0.rt.clone();
        job.state.send_modify(|s| s.status = Status::Running);
        // Most plans are done in well under a millisecond: their row goes from queued to
        // finished in one write. Only a plan still running after a while is recorded as
        // running (for other servers on the file; this one reports the live status).
        let (store, row, mut done) = (self.0.store.clone(), job.row(), job.subscribe());
        rt.spawn(async move {
            let late = tokio::time::timeout(RECORD_RUNNING_AFTER, done.wait_for(|s| s.status.is_final()))
                .await
                .is_err();
            if late && let Err(e) = store.start(row).await {
                tracing::warn!(error = %e, "recording a plan as running");
            }
        });
        let experience = Experience {
            store: self.0.store.clone(),
            rt: rt.clone(),
        };
        let started = Instant::now();
        let mut last = Instant::now();
        let mut on_progress = |p: &Progress| {
            // Waiting clients and event streams need a few updates a second, not one per node.
            if last.elapsed() >= PROGRESS_EVERY {
                last = Instant::now();
                job.state.send_modify(|s| {
                    s.progress = Some(Progress {
                        elapsed_ms: started.elapsed().as_secs_f64() * 1000.0,
                        ..*p
                    })
                });
            }
        };
        let plan_opts = PlanOptions {
            time_limit: Some(opts.time_limit),
            improve_ms: opts.improve_ms,
            seed: opts.seed,
            memory_limit: Some(
                opts.memory_limit
                    .map_or(self.run_allowance(), |m| m.min(self.run_allowance())),
            ),
            ..PlanOptions::default()
        };
        let hooks = Hooks {
            cancel: Some(&job.cancel),
            progress: Some(&mut on_progress),
        };
        let base = opts.experience.reuse.then_some(&experience);
        let task = match &parsed {
            Parsed::Pddl { domain, problem } => planning::Task::Pddl { domain, problem },
            Parsed::Spatial(t) => planning::Task::Spatial(t),
        };
        // A panic in the engine is a bug; it fails this plan, not the planning thread.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            planning::plan_learning(base, task, plan_opts, hooks)
        }));
        let (status, plan, error, precedents) = match outcome {
            Ok(Ok(Learned { plan, precedents })) => (Status::of_plan(plan.status), Some(plan), None, precedents),
            Ok(Err(planning::PlanningError::Store(e))) => {
                // The base's error text (SQL, the file's path) is for the log, not the plan.
                let id = error_id();
                tracing::error!(error_id = %id, error = %e, plan = ?job.slot.get(), "planning");
                (
                    Status::Failed,
                    None,
                    Some(format!("internal error (id {id}); the server's log has the details")),
                    vec![],
                )
            }
            Ok(Err(planning::PlanningError::Engine(crate::engine::EngineError::Pddl(e)))) => {
                // Grounding meets both fields' places: say which one holds the fault.
                let field = e.file().map_or("", |f| f.name());
                (
                    Status::Failed,
                    None,
                    Some(format!("{field} {e}").trim_start().to_string()),
                    vec![],
                )
            }
            Ok(Err(e)) => (Status::Failed, None, Some(e.to_string()), vec![]),
            Err(_) => (
                Status::Failed,
                None,
                Some("internal error: the planner panicked".into()),
                vec![],
            ),
        };
        // A cancel accepted before the outcome was decided wins over it (its 202 promised
        // `cancelled`); one asked after it is refused.
        let (status, plan, error, precedents) =
            match job
                .phase
                .compare_exchange(OPEN, DECIDED, Ordering::SeqCst, Ordering::SeqCst)
            {
                Ok(_) => (status, plan, error, precedents),
                Err(_) => (
                    Status::Cancelled,
                    None,
                    Some("cancelled while it was planning".into()),
                    vec![],
                ),
            };
        let save = opts.experience.save;
        let precedents = if save { precedents } else { vec![] };
        // The write is queued here, in order; its commit is waited for on the runtime, so
        // this thread takes the next task meanwhile (a commit gathers the writes of many
        // plans, and waiting for it idled the planning threads).
        let finishing = self.finish(job, status, plan, error, precedents, save);
        let job = job.clone();
        rt.spawn(async move {
            if let Err(e) = finishing.await {
                tracing::error!(error = %e, plan = ?job.slot.get(), "saving a finished plan");
            }
        });
    }

    /// Writes the end of a plan and tells its watchers; the plan leaves the live set. The
    /// write is queued at once (in call order); the future waits for its commit, then tells
    /// the watchers, so a plan reported done is in the store.
    fn finish(
        &self,
        job: &Arc<Job>,
        status: Status,
        plan: Option<Plan>,
        error: Option<String>,
        precedents: Vec<crate::engine::experience::Precedent>,
        learn: bool,
    ) -> impl std::future::Future<Output = Result<(), StoreError>> + Send + 'static {
        let sent = self.0.store.send_finish(
            job.row(),
            &Finished {
                status,
                plan: plan.as_ref(),
                error: error.as_deref(),
                precedents: &precedents,
                count_uses: learn,
            },
        );
        self.0.finishing.fetch_add(1, Ordering::SeqCst);
        let (me, job) = (self.clone(), job.clone());
        async move {
            let result = match sent {
                Ok(committed) => committed.await,
                Err(e) => Err(e),
            };
            me.0.metrics.observe(status, plan.as_ref());
            let plan = plan.map(Arc::new);
            job.state.send_modify(|s| {
                s.status = status;
                s.plan = plan;
                s.error = error;
            });
            if let Some(id) = job.slot.get() {
                me.0.live.lock().expect("live").remove(&id);
            }
            me.0.charged.fetch_sub(job.cost, Ordering::SeqCst);
            me.0.finishing.fetch_sub(1, Ordering::SeqCst);
            result.map(|_| ())
        }
    }
}

/// Who can tell whether a process id is alive: the same boot of the same host, in the same
/// process namespace (Linux); `None` elsewhere (staleness alone then tells).
fn host_id() -> Option<String> {
    #[cfg(target_os = "linux")]
    {
        let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").ok()?;
        let ns = std::fs::read_link("/proc/self/ns/pid").ok()?;
        Some(format!("{}/{}", boot.trim(), ns.display()))
    }
    #[cfg(not(target_os = "linux"))]
    None
}

/// Whether process `pid` of this host (see `host_id`) runs: it exists and is no zombie.
#[cfg_attr(not(target_os = "linux"), allow(dead_code))]
fn process_alive(pid: i64) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the command name in parentheses.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_none_or(|state| !matches!(state, 'Z' | 'X')),
        Err(_) => false,
    }
}

/// Marks interrupted the unfinished plans of the servers that are dead: those on this host
/// whose process is gone (at once), and any whose lease expired.
async fn sweep(store: &Store, me: &str, host: Option<&str>, lease: Duration) -> Result<(), StoreError> {
    if let Some(h) = host {
        for (id, pid) in store.instances_on(h).await? {
            if id != me && (pid == i64::from(std::process::id()) || !process_alive(pid)) {
                store.forget_instance(&id).await?;
            }
        }
    }
    let n = store
        .mark_interrupted(None, lease.as_secs_f64(), "the server stopped before the plan was done")
        .await?;
    if n > 0 {
        tracing::info!(plans = n, "marked plans of a stopped server interrupted");
    }
    Ok(())
}

/// The shortest lease: renewing it (a write) every quarter of it must stay cheap.
const MIN_LEASE: Duration = Duration::from_secs(1);

/// How often a server applies the retention (the first time as it starts).
pub const RETAIN_EVERY: Duration = Duration::from_secs(60);
/// How long a stopping server waits, after the grace period, for finished plans' commits.
const FINISH_WAIT: Duration = Duration::from_secs(5);
/// How long a posted task's row may wait, at most, for the plan's finish to be committed
/// with it (half the client's wait, if less): long enough to cover the wait for a planning
/// thread under load, short enough to be lost in a client's wait.
pub const HOLD_MAX: Duration = Duration::from_millis(50);
/// A plan still running after this long is recorded as running in the store.
const RECORD_RUNNING_AFTER: Duration = Duration::from_millis(50);
/// Progress updates of a running plan, at most one per this long.
const PROGRESS_EVERY: Duration = Duration::from_millis(100);
