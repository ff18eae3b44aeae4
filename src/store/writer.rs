//! The one writer of the server's plan rows: a thread owning a connection of its own that
//! takes the writes of every request (plans created, started, finished) from a channel and
//! commits whatever has gathered in one immediate transaction (group commit).
//!
//! Writers of one process never wait for each other in SQLite's busy handler (which sleeps,
//! and under load is what made the tail latency), and many plans share one commit. Another
//! process writing the same file is waited for as before (busy timeout). When a batch fails,
//! it is rolled back and each write is made again in a transaction of its own, so that one
//! bad write fails alone.
//!
//! The connection is rusqlite's (the same bundled SQLite as sqlx's, through the one
//! `libsqlite3-sys`), driven on the writer's own thread: each statement is prepared once
//! and bound, with no hand-off to another thread per statement and no SQL text to parse per
//! write (a plan's body and request are kilobytes).

use super::contents::{self, PlanHalves, Text};
use super::{
    BUMP_USED_SQL, INSERT_KEY_SQL, INSERT_KEYSET_SQL, INSERT_ORIGIN_SQL, INSERT_PRECEDENT_SQL, NOW, StoreError,
};
use crate::engine::experience::{Precedent, precedent_id};
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, LazyLock, Mutex, OnceLock};
use tokio::sync::{mpsc, oneshot};

/// The id of a plan whose row may not be committed yet: the writer fills it in when the
/// create commits. Writes queued after the create name the plan by it, so a planning thread
/// can start on a task before its row is committed (the writer takes writes in order).
#[derive(Clone, Debug, Default)]
pub struct PlanSlot(pub(super) Arc<OnceLock<i64>>);

impl PlanSlot {
    /// The id, once the row is committed.
    pub fn get(&self) -> Option<i64> {
        self.0.get().copied()
    }
}

/// The plan a write is about: a known id, or the row a create queued before makes.
#[derive(Clone, Debug)]
pub enum PlanRef {
    Id(i64),
    Slot(PlanSlot),
}

/// Writes gathered into one transaction, at most.
pub(super) const BATCH: usize = 256;

/// A new plan row, owned (it crosses to the writer thread).
pub(crate) struct Create {
    pub kind: String,
    pub name: String,
    pub domain: Text,
    pub problem: Text,
    pub request: Text,
    pub owner: String,
    /// Until when the row may wait for its finish (see `NewPlan::hold`).
    pub hold_until: Option<std::time::Instant>,
    /// Filled in with the row's id once committed.
    pub slot: Option<PlanSlot>,
}

/// What a plan's row keeps of its plan beside the text: the steps, the time it took, and
/// whether it came from experience (zeros without a plan).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Figures {
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
}

impl Figures {
    pub fn of(plan: Option<&crate::engine::Plan>) -> Figures {
        plan.map_or_else(Figures::default, |p| Figures {
            length: p.steps.len() as i64,
            planning_ms: p.stats.planning_ms,
            reused: p.stats.reused,
        })
    }
}

/// The end of a plan, owned, its plan JSON already serialised by the caller.
pub(crate) struct Finish {
    pub id: PlanRef,
    pub status: super::Status,
    pub figures: Figures,
    /// The plan, if the run made one.
    pub plan: Option<PlanHalves>,
    pub error: Option<String>,
    /// Precedents whose `used` counter is raised.
    pub used: Vec<String>,
    pub precedents: Vec<Precedent>,
}

pub(crate) enum Op {
    Create(Box<Create>, oneshot::Sender<Result<(i64, String), StoreError>>),
    Start(PlanRef, oneshot::Sender<Result<(), StoreError>>),
    Finish(Box<Finish>, oneshot::Sender<Result<bool, StoreError>>),
    /// Stop after the writes before this one, closing the connection.
    Close(oneshot::Sender<()>),
}

static CREATE_SQL: LazyLock<String> = LazyLock::new(|| {
    format!(
        "INSERT INTO plans (task_id, status, length, planning_ms, reused, body, name, kind, created_at, request, request_hash, owner)
         VALUES (?1, 'queued', 0, 0, 0, '', ?2, ?3, {NOW}, '', ?4, ?5) RETURNING id, created_at"
    )
});

static FINISH_SQL: LazyLock<String> = LazyLock::new(|| {
    format!(
        "UPDATE plans SET status = ?2, length = ?3, planning_ms = ?4, reused = ?5, body_hash = ?6, stats = ?7,
                          error = ?8, finished_at = {NOW}, owner = NULL
         WHERE id = ?1"
    )
});

/// A planning time a row can hold (a NaN or an infinity is kept as 0).
pub(super) fn finite_ms(ms: f64) -> f64 {
    if ms.is_finite() { ms } else { 0.0 }
}

/// What a write gave back.
pub(super) enum Done {
    Created((i64, String)),
    Started,
    Finished(bool),
}

/// Starts the writer on a thread of its own; it runs until [`Op::Close`] or until every
/// sender is gone. With `checkpoint` (a connection to a file base), the writer's commits
/// leave the WAL file to a checkpointing thread of their own (see [`checkpoints`]).
pub(crate) fn spawn(conn: Connection, checkpoint: Option<Connection>) -> std::io::Result<mpsc::UnboundedSender<Op>> {
    let checkpointer = match checkpoint {
        Some(c) => {
            conn.pragma_update(None, "wal_autocheckpoint", 0)
                .map_err(std::io::Error::other)?;
            let stop = Arc::new(AtomicBool::new(false));
            let gate = Arc::new(Mutex::new(()));
            let (stop_, gate_) = (stop.clone(), gate.clone());
            let handle = std::thread::Builder::new()
                .name("store-checkpoint".into())
                .spawn(move || checkpoints(c, &stop_, &gate_))?;
            Some(Checkpointer { handle, stop, gate })
        }
        None => None,
    };
    let (tx, rx) = mpsc::unbounded_channel();
    std::thread::Builder::new()
        .name("store-writer".into())
        .spawn(move || run(conn, rx, checkpointer))?;
    Ok(tx)
}

/// How often the checkpointing thread copies committed pages from the WAL into the base.
const CHECKPOINT_EVERY: std::time::Duration = std::time::Duration::from_millis(50);

/// Checkpoints the base every [`CHECKPOINT_EVERY`] until `stop`. SQLite's own checkpoint
/// runs inside the commit that crosses 1000 WAL pages: under load that commit, and every
/// write gathered behind it, waits for megabytes to be copied and synced (the tail of the
/// latency). A passive checkpoint here copies what no reader still needs, without blocking
/// the writer or the readers.
///
/// A passive checkpoint never starts the WAL over: under continuous reads and writes the
/// file only grows. So once it is over [`WAL_CAP`], the round follows its passive checkpoint
/// with a restarting one while it holds the writer back (`gate`): it has only the pages
/// written meanwhile to copy, waits (in the busy handler) for the readers of older pages to
/// finish, and starts the WAL over; the writer's next commit writes it again from its start
/// (and cuts a file over `journal_size_limit` back to it). What counts is what the WAL holds (the
/// frames the checkpoint reports), not the file's size.
fn checkpoints(conn: Connection, stop: &AtomicBool, gate: &Mutex<()>) {
    let page = conn
        .query_row("PRAGMA page_size", [], |r| r.get::<_, i64>(0))
        .unwrap_or(4096)
        .max(512) as u64;
    // The frames the WAL holds (its file keeps its size when it is started over).
    let checkpoint =
        |mode: &str| match conn.query_row(&format!("PRAGMA wal_checkpoint({mode})"), [], |r| r.get::<_, i64>(1)) {
            Ok(frames) => frames.max(0) as u64,
            Err(e) => {
                tracing::debug!(error = %e, mode, "a checkpoint failed (the next one retries)");
                0
            }
        };
    while !stop.load(Ordering::Acquire) {
        std::thread::park_timeout(CHECKPOINT_EVERY);
        if checkpoint("PASSIVE") * page > WAL_CAP {
            let _held = gate.lock().unwrap_or_else(|e| e.into_inner());
            checkpoint("RESTART");
        }
    }
}

/// The size past which the WAL is started over.
pub(crate) const WAL_CAP: u64 = 16 << 20;

/// The size SQLite cuts the WAL file back to when it starts it over: above the cap, so
/// that a file the cap keeps is written again rather than cut (freeing and growing it again
/// costs the writer's commit tens of milliseconds), and only an overshoot is cut.
const WAL_KEPT: u64 = 48 << 20;

/// The checkpointing thread, as the writer sees it.
struct Checkpointer {
    handle: std::thread::JoinHandle<()>,
    stop: Arc<AtomicBool>,
    /// Held by the writer around each transaction, and by the checkpointing thread for a
    /// checkpoint that no write may interleave with (see [`checkpoints`]).
    gate: Arc<Mutex<()>>,
}

/// Gathers into `batch` the write `first` and those queued behind it, at most [`BATCH`];
/// gives the reply of a close met among them (the writes after it are not taken).
pub(super) fn gather(
    first: Op,
    rx: &mut mpsc::UnboundedReceiver<Op>,
    batch: &mut Vec<Op>,
) -> Option<oneshot::Sender<()>> {
    let mut next = Some(first);
    while let Some(op) = next.take() {
        match op {
            Op::Close(reply) => return Some(reply),
            op => batch.push(op),
        }
        if batch.len() < BATCH {
            next = rx.try_recv().ok();
        }
    }
    None
}

fn run(mut conn: Connection, mut rx: mpsc::UnboundedReceiver<Op>, checkpointer: Option<Checkpointer>) {
    let mut batch = Vec::with_capacity(BATCH);
    let mut closing = None;
    while closing.is_none() {
        let Some(op) = rx.blocking_recv() else { break };
        closing = gather(op, &mut rx, &mut batch);
        if !batch.is_empty() {
            let _gate = checkpointer
                .as_ref()
                .map(|c| c.gate.lock().unwrap_or_else(|e| e.into_inner()));
            write(&mut conn, std::mem::take(&mut batch));
        }
    }
    drop(conn);
    if let Some(c) = checkpointer {
        c.stop.store(true, Ordering::Release);
        c.handle.thread().unpark();
        let _ = c.handle.join();
    }
    if let Some(reply) = closing {
        let _ = reply.send(());
    }
}

/// Answers the writes of a batch that committed together, or gives the batch back when its
/// commit failed (it is written again one by one).
pub(super) fn answered<E: std::fmt::Display>(batch: Vec<Op>, committed: Result<Vec<Done>, E>) -> Option<Vec<Op>> {
    match committed {
        Ok(done) => {
            for (op, d) in batch.into_iter().zip(done) {
                answer(op, Ok(d));
            }
            None
        }
        Err(e) => {
            tracing::debug!(error = %e, writes = batch.len(), "a group commit failed; writing one by one");
            Some(batch)
        }
    }
}

fn write(conn: &mut Connection, mut batch: Vec<Op>) {
    if batch.len() > 1 {
        let committed = all(conn, &batch);
        match answered(batch, committed) {
            None => return,
            Some(again) => batch = again,
        }
    }
    for op in batch {
        let r = all(conn, std::slice::from_ref(&op)).map(|mut d| d.remove(0));
        answer(op, r.map_err(StoreError::from));
    }
}

/// Makes `ops` in one immediate transaction (rolled back, if any fails, when it is dropped).
fn all(conn: &mut Connection, ops: &[Op]) -> rusqlite::Result<Vec<Done>> {
    let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
    // Rows created in this transaction: their slots are filled in only once it commits
    // (a batch rolled back is written again one by one).
    let mut made: Vec<(PlanSlot, i64)> = vec![];
    let done = ops
        .iter()
        .map(|op| one(&tx, op, &mut made))
        .collect::<rusqlite::Result<Vec<Done>>>()?;
    tx.commit()?;
    for (slot, id) in made {
        let _ = slot.0.set(id);
    }
    Ok(done)
}

/// The id `r` names: known, committed before, or made earlier in this transaction; `None`
/// when its create failed.
pub(super) fn resolve(r: &PlanRef, made: &[(PlanSlot, i64)]) -> Option<i64> {
    match r {
        PlanRef::Id(id) => Some(*id),
        PlanRef::Slot(s) => s
            .get()
            .or_else(|| made.iter().find(|(x, _)| Arc::ptr_eq(&x.0, &s.0)).map(|&(_, id)| id)),
    }
}

fn one(conn: &Connection, op: &Op, made: &mut Vec<(PlanSlot, i64)>) -> rusqlite::Result<Done> {
    match op {
        Op::Create(p, _) => {
            let mut put = conn.prepare_cached(contents::PUT_SQL)?;
            for t in [&p.domain, &p.problem, &p.request] {
                put.execute(params![t.hash, t.text])?;
            }
            let task = params![p.kind, p.domain.hash, p.problem.hash];
            let found: Option<i64> = conn
                .prepare_cached(contents::FIND_TASK_SQL)?
                .query_row(task, |r| r.get(0))
                .optional()?;
            let task_id = match found {
                Some(id) => id,
                None => conn
                    .prepare_cached(contents::NEW_TASK_SQL)?
                    .query_row(task, |r| r.get(0))?,
            };
            let row: (i64, String) = conn
                .prepare_cached(&CREATE_SQL)?
                .query_row(params![task_id, p.name, p.kind, p.request.hash, p.owner], |r| {
                    Ok((r.get(0)?, r.get(1)?))
                })?;
            if let Some(slot) = &p.slot {
                made.push((slot.clone(), row.0));
            }
            Ok(Done::Created(row))
        }
        Op::Start(r, _) => {
            if let Some(id) = resolve(r, made) {
                conn.prepare_cached("UPDATE plans SET status = 'running' WHERE id = ?1 AND status = 'queued'")?
                    .execute([id])?;
            }
            Ok(Done::Started)
        }
        Op::Finish(f, _) => {
            let ms = finite_ms(f.figures.planning_ms);
            let Some(id) = resolve(&f.id, made) else {
                return Ok(Done::Finished(false));
            };
            if let Some(plan) = &f.plan {
                conn.prepare_cached(contents::PUT_SQL)?
                    .execute(params![plan.body.hash, plan.body.text])?;
            }
            let (body_hash, stats) = match &f.plan {
                Some(p) => (Some(&p.body.hash), Some(&p.stats)),
                None => (None, None),
            };
            let done = conn.prepare_cached(&FINISH_SQL)?.execute(params![
                id,
                f.status.name(),
                f.figures.length,
                ms,
                f.figures.reused,
                body_hash,
                stats,
                f.error
            ])? == 1;
            if done {
                let mut bump = conn.prepare_cached(BUMP_USED_SQL)?;
                for used in &f.used {
                    bump.execute([used])?;
                }
                let mut origin = conn.prepare_cached(INSERT_ORIGIN_SQL)?;
                for p in &f.precedents {
                    origin.execute(params![id, insert_precedent(conn, p)?])?;
                }
            }
            Ok(Done::Finished(done))
        }
        Op::Close(_) => unreachable!("a close is not written"),
    }
}

/// [`super::insert_precedent`] on the writer's connection: the same statements. Returns
/// the precedent's id.
fn insert_precedent(conn: &Connection, p: &Precedent) -> rusqlite::Result<String> {
    let id = precedent_id(p);
    let j = |v: &dyn super::erased::Json| v.json();
    let keys = p.keys();
    conn.prepare_cached(INSERT_PRECEDENT_SQL)?.query_row(
        params![
            id,
            p.domain,
            j(&p.roles),
            j(&p.conditions),
            j(&p.effects),
            j(&p.columns),
            p.goal_key(),
            p.label,
            p.words.as_ref().map(|w| j(w)).unwrap_or_default(),
            j(&keys),
            p.start_key(),
        ],
        |_| Ok(()),
    )?;
    let mut key = conn.prepare_cached(INSERT_KEY_SQL)?;
    for k in &keys {
        key.execute(params![id, p.domain, k])?;
    }
    if p.is_part() {
        conn.prepare_cached(INSERT_KEYSET_SQL)?
            .execute(params![p.domain, serde_json::to_string(&keys).expect("keys serialise")])?;
    }
    Ok(id)
}

pub(super) fn answer(op: Op, r: Result<Done, StoreError>) {
    match (op, r) {
        (Op::Create(_, reply), Ok(Done::Created(x))) => drop(reply.send(Ok(x))),
        (Op::Start(_, reply), Ok(Done::Started)) => drop(reply.send(Ok(()))),
        (Op::Finish(_, reply), Ok(Done::Finished(x))) => drop(reply.send(Ok(x))),
        (Op::Create(_, reply), Err(e)) => drop(reply.send(Err(e))),
        (Op::Start(_, reply), Err(e)) => drop(reply.send(Err(e))),
        (Op::Finish(_, reply), Err(e)) => drop(reply.send(Err(e))),
        _ => unreachable!("each write gives back its own kind"),
    }
}

/// The error of a write sent to a writer that has stopped (the store was closed).
pub(crate) fn gone() -> StoreError {
    StoreError::Closed
}

/// Opens the writer's connection to the base sqlx's `opts` open (the same file, or the same
/// shared in-memory database), set as sqlx sets its own.
pub(crate) fn connect(opts: &sqlx::sqlite::SqliteConnectOptions, in_memory: bool) -> rusqlite::Result<Connection> {
    use rusqlite::OpenFlags as F;
    let mut flags = F::SQLITE_OPEN_READ_WRITE | F::SQLITE_OPEN_CREATE | F::SQLITE_OPEN_URI | F::SQLITE_OPEN_NO_MUTEX;
    if in_memory {
        flags |= F::SQLITE_OPEN_MEMORY | F::SQLITE_OPEN_SHARED_CACHE;
    }
    let conn = Connection::open_with_flags(opts.get_filename(), flags)?;
    conn.busy_timeout(super::BUSY_TIMEOUT)?;
    conn.pragma_update(None, "foreign_keys", "ON")?;
    conn.pragma_update(None, "synchronous", "NORMAL")?;
    conn.pragma_update(None, "journal_size_limit", WAL_KEPT as i64)?;
    Ok(conn)
}

#[cfg(test)]
mod tests {
    use crate::store::{Finished, NewPlan, PlanRef, PlanSlot, Store};

    fn new_plan<'a>(name: &'a str, request: &'a str) -> NewPlan<'a> {
        NewPlan {
            kind: "spatial",
            name,
            domain: "spatial",
            problem: name,
            request,
            owner: "me",
            hold: std::time::Duration::ZERO,
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn batched_writes_keep_every_text() {
        crate::store::fixture::on_every_store("w", |store, _| async move {
            // Quotes, a NUL, a backslash, non-ASCII and SQL-looking text come back as written
            // (PostgreSQL's text cannot hold a NUL: U+FFFD stands in its place there).
            let pg = store.dialect() == crate::store::backend::Dialect::Postgres;
            let kept = |s: &str| if pg { s.replace('\0', "\u{FFFD}") } else { s.to_string() };
            let names = [
                "it's".to_string(),
                "a\0b".to_string(),
                "'); DROP TABLE plans; --".to_string(),
                "\\ é ✓ \"x\"".to_string(),
            ];
            let mut set = tokio::task::JoinSet::new();
            for k in 0..200 {
                let (store, name) = (store.clone(), names[k % names.len()].clone());
                set.spawn(async move {
                    let request = format!("{{\"name\": \"{}\"}}", name.replace('"', "\\\""));
                    let (id, _) = store.create_plan(&new_plan(&name, &request)).await.unwrap();
                    if k % 3 == 0 {
                        store.start_plan(id).await.unwrap();
                    }
                    let error = format!("why {name}");
                    let done = store
                        .finish_plan(
                            id,
                            &Finished {
                                status: super::super::Status::Failed,
                                plan: None,
                                error: Some(&error),
                                precedents: &[],
                                count_uses: false,
                            },
                        )
                        .await
                        .unwrap();
                    assert!(done);
                    (id, name, request)
                });
            }
            let mut ids = vec![];
            while let Some(r) = set.join_next().await {
                let (id, name, request) = r.unwrap();
                let row = store.plan_row(id).await.unwrap().unwrap();
                assert_eq!(row.name, kept(&name));
                // (A request the API took is JSON, which holds no raw NUL; this one does.)
                assert_eq!(row.request, kept(&request));
                assert_eq!(row.status, super::super::Status::Failed);
                assert_eq!(row.error.as_deref(), Some(kept(&format!("why {name}")).as_str()));
                assert!(row.finished_at.is_some());
                ids.push(id);
            }
            ids.sort_unstable();
            ids.dedup();
            assert_eq!(ids.len(), 200);
            // A finish of a row deleted meanwhile writes nothing and says so.
            let (id, _) = store.create_plan(&new_plan("gone", "{}")).await.unwrap();
            assert!(store.delete_plan(id).await.unwrap());
            let f = Finished {
                count_uses: true,
                ..Finished::bare(super::super::Status::Solved)
            };
            assert!(!store.finish_plan(id, &f).await.unwrap());
            assert!(store.plan_row(id).await.unwrap().is_none());
            // A start after the finish leaves the finished row alone.
            let (id, _) = store.create_plan(&new_plan("late start", "{}")).await.unwrap();
            assert!(store.finish_plan(id, &f).await.unwrap());
            store.start_plan(id).await.unwrap();
            assert_eq!(
                store.plan_row(id).await.unwrap().unwrap().status,
                super::super::Status::Solved
            );
            store.close().await;
            // Closed: writes fail instead of waiting for ever.
            assert!(store.create_plan(&new_plan("after", "{}")).await.is_err());
        })
        .await;
    }

    /// A create that may wait for its finish (`NewPlan::hold`) is committed with it as soon
    /// as the finish comes (PostgreSQL: written once, finished), by its deadline without
    /// one, and at once when the store closes.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn held_creates_are_committed_with_their_finish_or_by_their_deadline() {
        crate::store::fixture::on_every_store("h", |store, url| async move {
            let url = url.as_str();
            use std::time::{Duration, Instant};
            let pg = store.dialect() == crate::store::backend::Dialect::Postgres;
            let held = |name: &'static str, hold: Duration| NewPlan {
                hold,
                ..new_plan(name, "{}")
            };
            let f = |error: &'static str| Finished {
                status: super::super::Status::Failed,
                plan: None,
                error: Some(error),
                precedents: &[],
                count_uses: false,
            };
            // Finishes that come: the creates do not wait out their (long) hold.
            let t0 = Instant::now();
            let mut pending = vec![];
            for k in 0..20 {
                let slot = PlanSlot::default();
                let created = store
                    .send_create(&held("finished", Duration::from_secs(60)), Some(slot.clone()))
                    .unwrap();
                if k % 3 == 0 {
                    // A start queued behind a held create waits with it.
                    let start = store.start(PlanRef::Slot(slot.clone()));
                    drop(tokio::time::timeout(Duration::from_millis(1), start).await);
                }
                let finished = store.send_finish(PlanRef::Slot(slot.clone()), &f("done")).unwrap();
                pending.push((created, finished));
            }
            for (created, finished) in pending {
                let (id, _) = created.await.unwrap();
                assert!(finished.await.unwrap());
                let row = store.plan_row(id).await.unwrap().unwrap();
                assert_eq!(row.status, super::super::Status::Failed);
                assert_eq!(row.error.as_deref(), Some("done"));
                if pg {
                    // Written once: created and finished by the same statement.
                    assert_eq!(row.finished_at.as_deref(), Some(row.created_at.as_str()), "{url}");
                }
            }
            assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
            // No finish: committed, queued, once its hold is over.
            let slot = PlanSlot::default();
            let t0 = Instant::now();
            let created = store
                .send_create(&held("alone", Duration::from_millis(300)), Some(slot.clone()))
                .unwrap();
            let (id, _) = tokio::time::timeout(Duration::from_secs(20), created)
                .await
                .expect("committed by its deadline")
                .unwrap();
            if pg {
                assert!(t0.elapsed() >= Duration::from_millis(300), "{:?}", t0.elapsed());
            }
            assert_eq!(
                store.plan_row(id).await.unwrap().unwrap().status,
                super::super::Status::Queued
            );
            assert!(
                store
                    .send_finish(PlanRef::Slot(slot), &f("later"))
                    .unwrap()
                    .await
                    .unwrap()
            );
            assert_eq!(
                store.plan_row(id).await.unwrap().unwrap().error.as_deref(),
                Some("later")
            );
            // Held when the store closes: committed before the close returns.
            let created = store
                .send_create(&held("closing", Duration::from_secs(60)), Some(PlanSlot::default()))
                .unwrap();
            let t0 = Instant::now();
            store.close().await;
            assert!(t0.elapsed() < Duration::from_secs(30));
            assert!(created.await.is_ok());
        })
        .await;
    }

    /// More creates held at once than a batch takes: the oldest are committed (queued) at
    /// once, not kept, and every one is finished once its finish comes.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn creates_held_beyond_a_batch_are_committed_at_once() {
        use std::time::Duration;
        let dir = tempfile::tempdir().unwrap();
        for url in crate::store::fixture::bases(&dir, "hb").await {
            let store = Store::open(&url).await.unwrap();
            let n = 2 * super::BATCH + 50;
            let mut pending = vec![];
            for _ in 0..n {
                let slot = PlanSlot::default();
                let p = NewPlan {
                    hold: Duration::from_secs(120),
                    ..new_plan("many", "{}")
                };
                let created = tokio::spawn(store.send_create(&p, Some(slot.clone())).unwrap());
                pending.push((slot, created));
            }
            // All but a batch's worth commit without waiting out their hold.
            let t0 = std::time::Instant::now();
            while pending.iter().filter(|(s, _)| s.get().is_some()).count() < n - super::BATCH {
                assert!(t0.elapsed() < Duration::from_secs(30), "{url}: held beyond a batch");
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            let f = Finished::bare(super::super::Status::Solved);
            let finishes: Vec<_> = pending
                .iter()
                .map(|(s, _)| store.send_finish(PlanRef::Slot(s.clone()), &f).unwrap())
                .collect();
            for ((_, created), finished) in pending.into_iter().zip(finishes) {
                let (id, _) = created.await.unwrap().unwrap();
                assert!(finished.await.unwrap());
                assert_eq!(
                    store.plan_row(id).await.unwrap().unwrap().status,
                    super::super::Status::Solved
                );
            }
            store.close().await;
        }
    }

    /// Two stores on one base create the same new tasks at the same moment: each plan has
    /// its row, under one task (on PostgreSQL, the statement that does not see the other's
    /// task makes its rows again one at a time).
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn two_stores_creating_the_same_new_tasks_at_once_make_every_row() {
        let dir = tempfile::tempdir().unwrap();
        for url in crate::store::fixture::bases(&dir, "tw").await {
            let (a, b) = (Store::open(&url).await.unwrap(), Store::open(&url).await.unwrap());
            for round in 0..20 {
                let name = format!("task {round}");
                let mut set = tokio::task::JoinSet::new();
                for k in 0..8 {
                    let (store, name) = (if k % 2 == 0 { a.clone() } else { b.clone() }, name.clone());
                    set.spawn(async move { store.create_plan(&new_plan(&name, "{}")).await.unwrap().0 });
                }
                let mut ids = vec![];
                while let Some(id) = set.join_next().await {
                    ids.push(id.unwrap());
                }
                ids.sort_unstable();
                ids.dedup();
                assert_eq!(ids.len(), 8, "{url}: round {round}");
                for id in ids {
                    let row = b.plan_row(id).await.unwrap().unwrap();
                    assert_eq!(row.name, name);
                }
            }
            let tasks = crate::store::backend::on_pool!(&a.pool, |pool, d| sqlx::query_scalar::<_, i64>(
                "SELECT COUNT(*) FROM tasks"
            )
            .fetch_one(pool)
            .await
            .unwrap());
            assert_eq!(tasks, 20, "{url}");
            a.close().await;
            b.close().await;
        }
    }

    /// Writes queued after a create name its row by slot before it commits: in the same
    /// batch or a later one, the start and the finish land on the right row.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn writes_by_slot_follow_their_create() {
        crate::store::fixture::on_every_store("s", |store, _| async move {
            let mut pending = vec![];
            for k in 0..100 {
                let name = format!("plan {k}");
                let slot = PlanSlot::default();
                let created = store.send_create(&new_plan(&name, "{}"), Some(slot.clone())).unwrap();
                let error = format!("end of {k}");
                let f = Finished {
                    status: super::super::Status::Failed,
                    plan: None,
                    error: Some(&error),
                    precedents: &[],
                    count_uses: false,
                };
                if k % 2 == 0 {
                    store.start(PlanRef::Slot(slot.clone())).await.unwrap();
                }
                let finished = store.send_finish(PlanRef::Slot(slot.clone()), &f).unwrap();
                pending.push((name, slot, created, finished));
            }
            for (name, slot, created, finished) in pending {
                let (id, _) = created.await.unwrap();
                assert!(finished.await.unwrap(), "{name}: finished");
                assert_eq!(slot.get(), Some(id));
                let row = store.plan_row(id).await.unwrap().unwrap();
                assert_eq!(row.name, name);
                assert_eq!(row.status, super::super::Status::Failed);
                assert_eq!(row.error.unwrap(), name.replace("plan", "end of"));
            }
            // A slot no create fills names no row: its writes change nothing.
            let f = Finished::bare(super::super::Status::Solved);
            let orphan = store.send_finish(PlanRef::Slot(PlanSlot::default()), &f).unwrap();
            assert!(!orphan.await.unwrap());
            store.close().await;
        })
        .await;
    }
}
