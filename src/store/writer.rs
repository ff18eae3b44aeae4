//! The one writer of the server's plan rows: a task owning a connection of its own that
//! takes the writes of every request (plans created, started, finished) from a channel and
//! commits whatever has gathered in one immediate transaction (group commit).
//!
//! Writers of one process never wait for each other in SQLite's busy handler (which sleeps,
//! and under load is what made the tail latency), and many plans share one commit. Another
//! process writing the same file is waited for as before (busy timeout). When a batch fails,
//! it is rolled back and each write is made again in a transaction of its own, so that one
//! bad write fails alone.

use super::{NOW, StoreError, insert_precedent};
use crate::engine::experience::Precedent;
use sqlx::{Connection, Row, SqliteConnection};
use std::fmt::Write as _;
use std::sync::LazyLock;
use tokio::sync::{mpsc, oneshot};

/// Writes gathered into one transaction, at most.
const BATCH: usize = 256;

/// A new plan row, owned (it crosses to the writer task).
pub(crate) struct Create {
    pub kind: String,
    pub name: String,
    pub domain: String,
    pub problem: String,
    pub request: String,
    pub owner: String,
}

/// The end of a plan, owned, its plan JSON already serialised by the caller.
pub(crate) struct Finish {
    pub id: i64,
    pub status: String,
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
    pub body: String,
    pub error: Option<String>,
    /// Precedents whose `used` counter is raised.
    pub used: Vec<String>,
    pub precedents: Vec<Precedent>,
}

pub(crate) enum Op {
    Create(Create, oneshot::Sender<Result<(i64, String), StoreError>>),
    Start(i64, oneshot::Sender<Result<(), StoreError>>),
    Finish(Box<Finish>, oneshot::Sender<Result<bool, StoreError>>),
    /// Stop after the writes before this one, closing the connection.
    Close(oneshot::Sender<()>),
}

static CREATE_SQL: LazyLock<String> = LazyLock::new(|| {
    format!(
        "INSERT INTO plans (task_id, status, length, planning_ms, reused, body, name, kind, created_at, request, owner)
         VALUES (?1, 'queued', 0, 0, 0, '', ?2, ?3, {NOW}, ?4, ?5) RETURNING id, created_at"
    )
});

static FINISH_SQL: LazyLock<String> = LazyLock::new(|| {
    format!(
        "UPDATE plans SET status = ?2, length = ?3, planning_ms = ?4, reused = ?5, body = ?6, error = ?7,
                          finished_at = {NOW}, owner = NULL
         WHERE id = ?1"
    )
});

/// What a write gave back.
enum Done {
    Created((i64, String)),
    Started,
    Finished(bool),
}

/// Starts the writer on the current runtime; it runs until [`Op::Close`] or until every
/// sender is gone.
pub(crate) fn spawn(conn: SqliteConnection) -> mpsc::UnboundedSender<Op> {
    let (tx, rx) = mpsc::unbounded_channel();
    tokio::spawn(run(conn, rx));
    tx
}

async fn run(mut conn: SqliteConnection, mut rx: mpsc::UnboundedReceiver<Op>) {
    let mut batch = Vec::with_capacity(BATCH);
    let mut closing = None;
    while closing.is_none() {
        let Some(op) = rx.recv().await else { break };
        let mut next = Some(op);
        while let Some(op) = next.take() {
            match op {
                Op::Close(reply) => {
                    closing = Some(reply);
                    break;
                }
                op => batch.push(op),
            }
            if batch.len() < BATCH {
                next = rx.try_recv().ok();
            }
        }
        if !batch.is_empty() {
            write(&mut conn, std::mem::take(&mut batch)).await;
        }
    }
    let _ = conn.close().await;
    if let Some(reply) = closing {
        let _ = reply.send(());
    }
}

async fn write(conn: &mut SqliteConnection, batch: Vec<Op>) {
    if batch.len() > 1 {
        match all(conn, &batch).await {
            Ok(done) => {
                for (op, d) in batch.into_iter().zip(done) {
                    answer(op, Ok(d));
                }
                return;
            }
            Err(e) => tracing::debug!(error = %e, writes = batch.len(), "a group commit failed; writing one by one"),
        }
    }
    for op in batch {
        let r = all(conn, std::slice::from_ref(&op)).await.map(|mut d| d.remove(0));
        answer(op, r);
    }
}

/// Makes `ops` in one immediate transaction. The plan rows' writes go to SQLite as one
/// text of many statements, their values written as SQL literals ([`literal`]): one trip to
/// the connection's thread for the whole batch, where each bound statement costs a trip
/// there and back (two thread switches). A finish that leaves precedents is written with
/// bound statements, in its place.
async fn all(conn: &mut SqliteConnection, ops: &[Op]) -> Result<Vec<Done>, StoreError> {
    // A transaction object rolls back if it is dropped (an error).
    let mut tx = conn.begin_with("BEGIN IMMEDIATE").await?;
    let mut done: Vec<Option<Done>> = (0..ops.len()).map(|_| None).collect();
    let mut text = Text::default();
    for (i, op) in ops.iter().enumerate() {
        match op {
            Op::Finish(f, _) if !f.precedents.is_empty() => {
                text.run(&mut tx, ops, &mut done).await?;
                done[i] = Some(one(&mut tx, op).await?);
            }
            Op::Start(..) => {
                text.add(op);
                done[i] = Some(Done::Started);
            }
            op => {
                text.add(op);
                text.rows.push(i);
            }
        }
    }
    text.run(&mut tx, ops, &mut done).await?;
    tx.commit().await?;
    Ok(done.into_iter().map(|d| d.expect("every write done")).collect())
}

/// Writes gathered as one SQL text, and the writes that give a row back (in order).
#[derive(Default)]
struct Text {
    sql: String,
    rows: Vec<usize>,
}

impl Text {
    fn add(&mut self, op: &Op) {
        let q = &mut self.sql;
        match op {
            Op::Create(p, _) => {
                q.push_str("INSERT INTO tasks (kind, domain, problem) VALUES (");
                literal(q, &p.kind);
                q.push(',');
                literal(q, &p.domain);
                q.push(',');
                literal(q, &p.problem);
                q.push_str(");\nINSERT INTO plans (task_id, status, length, planning_ms, reused, body, name, kind, created_at, request, owner) VALUES (last_insert_rowid(), 'queued', 0, 0, 0, '', ");
                literal(q, &p.name);
                q.push(',');
                literal(q, &p.kind);
                q.push(',');
                q.push_str(NOW);
                q.push(',');
                literal(q, &p.request);
                q.push(',');
                literal(q, &p.owner);
                q.push_str(") RETURNING id, created_at;\n");
            }
            Op::Start(id, _) => {
                let _ = writeln!(
                    q,
                    "UPDATE plans SET status = 'running' WHERE id = {id} AND status = 'queued';"
                );
            }
            Op::Finish(f, _) => {
                q.push_str("UPDATE plans SET status = ");
                literal(q, &f.status);
                let ms = if f.planning_ms.is_finite() { f.planning_ms } else { 0.0 };
                let _ = write!(
                    q,
                    ", length = {}, planning_ms = {ms:?}, reused = {}, body = ",
                    f.length, f.reused as i64
                );
                literal(q, &f.body);
                q.push_str(", error = ");
                match &f.error {
                    Some(e) => literal(q, e),
                    None => q.push_str("NULL"),
                }
                let _ = writeln!(q, ", finished_at = {NOW}, owner = NULL WHERE id = {};", f.id);
                q.push_str("SELECT changes();\n");
                for used in &f.used {
                    q.push_str("UPDATE precedents SET used = used + 1 WHERE id = ");
                    literal(q, used);
                    let _ = writeln!(
                        q,
                        " AND used < 9223372036854775807 AND EXISTS (SELECT 1 FROM plans WHERE id = {});",
                        f.id
                    );
                }
            }
            Op::Close(_) => unreachable!("a close is not written"),
        }
    }

    /// Runs the text gathered so far, and empties it.
    async fn run(
        &mut self,
        conn: &mut SqliteConnection,
        ops: &[Op],
        done: &mut [Option<Done>],
    ) -> Result<(), StoreError> {
        if self.sql.is_empty() {
            return Ok(());
        }
        let rows = fetch_text(conn, &self.sql).await?;
        if rows.len() != self.rows.len() {
            return Err(StoreError::Corrupt(format!(
                "a batch of writes gave {} rows for {}",
                rows.len(),
                self.rows.len()
            )));
        }
        for (&i, r) in self.rows.iter().zip(&rows) {
            done[i] = Some(match &ops[i] {
                Op::Create(..) => Done::Created((r.try_get(0)?, r.try_get(1)?)),
                Op::Finish(..) => Done::Finished(r.try_get::<i64, _>(0)? == 1),
                _ => unreachable!("only creates and finishes give rows"),
            });
        }
        self.sql.clear();
        self.rows.clear();
        Ok(())
    }
}

/// Runs a text of statements, giving the rows of all. (Through `Executor`, whose future is
/// boxed: the raw query's own async method, borrowed across the writer's awaits, is not seen
/// to be `Send` for every lifetime.)
fn fetch_text<'c>(
    conn: &'c mut SqliteConnection,
    sql: &'c str,
) -> futures_util::future::BoxFuture<'c, Result<Vec<sqlx::sqlite::SqliteRow>, sqlx::Error>> {
    sqlx::Executor::fetch_all(conn, sqlx::raw_sql(sql))
}

/// `s` as an SQL string literal: quoted, quotes doubled; a text holding NUL (which would end
/// SQLite's reading of a quoted literal) as the cast of its bytes in hex.
fn literal(out: &mut String, s: &str) {
    if s.contains('\0') {
        out.push_str("CAST(X'");
        for b in s.bytes() {
            let _ = write!(out, "{b:02X}");
        }
        out.push_str("' AS TEXT)");
        return;
    }
    out.reserve(s.len() + 2);
    out.push('\'');
    for (k, part) in s.split('\'').enumerate() {
        if k > 0 {
            out.push_str("''");
        }
        out.push_str(part);
    }
    out.push('\'');
}

async fn one(conn: &mut SqliteConnection, op: &Op) -> Result<Done, sqlx::Error> {
    match op {
        Op::Create(p, _) => {
            let task_id: i64 =
                sqlx::query_scalar("INSERT INTO tasks (kind, domain, problem) VALUES (?1, ?2, ?3) RETURNING id")
                    .bind(&p.kind)
                    .bind(&p.domain)
                    .bind(&p.problem)
                    .fetch_one(&mut *conn)
                    .await?;
            let row: (i64, String) = sqlx::query_as(&CREATE_SQL)
                .bind(task_id)
                .bind(&p.name)
                .bind(&p.kind)
                .bind(&p.request)
                .bind(&p.owner)
                .fetch_one(&mut *conn)
                .await?;
            Ok(Done::Created(row))
        }
        Op::Start(id, _) => {
            sqlx::query("UPDATE plans SET status = 'running' WHERE id = ?1 AND status = 'queued'")
                .bind(id)
                .execute(&mut *conn)
                .await?;
            Ok(Done::Started)
        }
        Op::Finish(f, _) => {
            let done = sqlx::query(&FINISH_SQL)
                .bind(f.id)
                .bind(&f.status)
                .bind(f.length)
                .bind(f.planning_ms)
                .bind(f.reused)
                .bind(&f.body)
                .bind(&f.error)
                .execute(&mut *conn)
                .await?
                .rows_affected()
                == 1;
            if done {
                for used in &f.used {
                    sqlx::query("UPDATE precedents SET used = used + 1 WHERE id = ?1 AND used < 9223372036854775807")
                        .bind(used)
                        .execute(&mut *conn)
                        .await?;
                }
                for p in &f.precedents {
                    insert_precedent(conn, p).await?;
                }
            }
            Ok(Done::Finished(done))
        }
        Op::Close(_) => unreachable!("a close is not written"),
    }
}

fn answer(op: Op, r: Result<Done, StoreError>) {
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
    StoreError::Sql(sqlx::Error::PoolClosed)
}

#[cfg(test)]
mod tests {
    use crate::store::{Finished, NewPlan, Store};

    fn new_plan<'a>(name: &'a str, request: &'a str) -> NewPlan<'a> {
        NewPlan {
            kind: "spatial",
            name,
            domain: "spatial",
            problem: name,
            request,
            owner: "me",
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn batched_writes_keep_every_text() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&format!("sqlite://{}", dir.path().join("w.db").display()))
            .await
            .unwrap();
        // Quotes, a NUL, a backslash, non-ASCII and SQL-looking text come back as written.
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
                            status: "failed",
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
            assert_eq!(row.name, name);
            assert_eq!(row.request, request);
            assert_eq!(row.status, "failed");
            assert_eq!(row.error.as_deref(), Some(format!("why {name}").as_str()));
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
            status: "solved",
            plan: None,
            error: None,
            precedents: &[],
            count_uses: true,
        };
        assert!(!store.finish_plan(id, &f).await.unwrap());
        assert!(store.plan_row(id).await.unwrap().is_none());
        // A start after the finish leaves the finished row alone.
        let (id, _) = store.create_plan(&new_plan("late start", "{}")).await.unwrap();
        assert!(store.finish_plan(id, &f).await.unwrap());
        store.start_plan(id).await.unwrap();
        assert_eq!(store.plan_row(id).await.unwrap().unwrap().status, "solved");
        store.close().await;
        // Closed: writes fail instead of waiting for ever.
        assert!(store.create_plan(&new_plan("after", "{}")).await.is_err());
    }
}
