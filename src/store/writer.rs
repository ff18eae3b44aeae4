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
use sqlx::{Connection, SqliteConnection};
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

/// Makes `ops` in one immediate transaction.
async fn all(conn: &mut SqliteConnection, ops: &[Op]) -> Result<Vec<Done>, StoreError> {
    // A transaction object rolls back if it is dropped (an error).
    let mut tx = conn.begin_with("BEGIN IMMEDIATE").await?;
    let mut done = Vec::with_capacity(ops.len());
    for op in ops {
        done.push(one(&mut tx, op).await?);
    }
    tx.commit().await?;
    Ok(done)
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
                    sqlx::query("UPDATE precedents SET used = used + 1 WHERE id = ?1")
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
