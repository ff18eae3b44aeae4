//! The writer of a PostgreSQL base's plan rows: a task on the store's runtime that takes the
//! same writes as SQLite's writer thread (see `writer`), in the order they were sent, and
//! commits whatever has gathered in one transaction. A batch that fails is rolled back and
//! each write made again alone; a write that another server's transaction aborted (a
//! deadlock, a serialization failure) is made again, a few times.

use super::backend::Conn;
use super::contents::{self, Text};
use super::writer::{BATCH, Done, Finish, Op, PlanSlot, answer, resolve};
use super::{BUMP_USED_SQL, INSERT_ORIGIN_SQL, StoreError, insert_precedent};
use crate::engine::experience::precedent_id;
use sqlx::{PgConnection, PgPool};
use tokio::sync::mpsc;

/// How many times a write aborted by a conflict with another server is made again.
const RETRIES: usize = 5;

/// The plan row of a posted task, without its texts (in contents).
const CREATE_SQL: &str = concat!(
    "INSERT INTO plans (task_id, status, length, planning_ms, reused, name, kind, created_at, request_hash, owner)
     VALUES ($1, 'queued', 0, 0, FALSE, $2, $3, ",
    super::backend::pg_time!("clock_timestamp()"),
    ", $4, $5) RETURNING id, created_at"
);

const FINISH_SQL: &str = concat!(
    "UPDATE plans SET status = $2, length = $3, planning_ms = $4, reused = $5, body_hash = $6, stats = $7,
                      error = $8, finished_at = ",
    super::backend::pg_time!("clock_timestamp()"),
    ", owner = NULL
     WHERE id = $1"
);

/// Several texts into contents in one statement: (hash, text) pairs.
fn put_many_sql(n: usize) -> String {
    let values: Vec<String> = (0..n).map(|k| format!("(${}, ${})", 2 * k + 1, 2 * k + 2)).collect();
    format!(
        "INSERT INTO contents (hash, text) VALUES {} ON CONFLICT (hash) DO NOTHING",
        values.join(", ")
    )
}

/// Starts the writer on the current runtime; it runs until [`Op::Close`] or until every
/// sender is gone.
pub(crate) fn spawn(pool: PgPool) -> mpsc::UnboundedSender<Op> {
    let (tx, rx) = mpsc::unbounded_channel();
    tokio::spawn(run(pool, rx));
    tx
}

async fn run(pool: PgPool, mut rx: mpsc::UnboundedReceiver<Op>) {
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
            write(&pool, std::mem::take(&mut batch)).await;
        }
    }
    if let Some(reply) = closing {
        let _ = reply.send(());
    }
}

async fn write(pool: &PgPool, batch: Vec<Op>) {
    if batch.len() > 1 {
        match all(pool, &batch).await {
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
        let mut tries = 0;
        let r = loop {
            match all(pool, std::slice::from_ref(&op)).await {
                Err(e) if super::backend::is_retryable(&e) && tries < RETRIES => tries += 1,
                r => break r.map(|mut d| d.remove(0)),
            }
        };
        answer(op, r.map_err(StoreError::from));
    }
}

/// Makes `ops` in one transaction (rolled back, if any fails, when it is dropped).
async fn all(pool: &PgPool, ops: &[Op]) -> Result<Vec<Done>, sqlx::Error> {
    let mut tx = pool.begin().await?;
    // Rows created in this transaction: their slots are filled in only once it commits.
    let mut made: Vec<(PlanSlot, i64)> = vec![];
    let mut done = Vec::with_capacity(ops.len());
    for op in ops {
        done.push(one(&mut tx, op, &mut made).await?);
    }
    tx.commit().await?;
    for (slot, id) in made {
        let _ = slot.0.set(id);
    }
    Ok(done)
}

async fn one(conn: &mut PgConnection, op: &Op, made: &mut Vec<(PlanSlot, i64)>) -> Result<Done, sqlx::Error> {
    match op {
        Op::Create(p, _) => {
            put(conn, &[&p.domain, &p.problem, &p.request]).await?;
            let task_id = contents::task_id(Conn::from(&mut *conn), &p.kind, &p.domain, &p.problem).await?;
            let row: (i64, String) = sqlx::query_as(CREATE_SQL)
                .bind(task_id)
                .bind(without_nul(&p.name))
                .bind(&p.kind)
                .bind(&p.request.hash)
                .bind(&p.owner)
                .fetch_one(&mut *conn)
                .await?;
            if let Some(slot) = &p.slot {
                made.push((slot.clone(), row.0));
            }
            Ok(Done::Created(row))
        }
        Op::Start(r, _) => {
            if let Some(id) = resolve(r, made) {
                sqlx::query("UPDATE plans SET status = 'running' WHERE id = $1 AND status = 'queued'")
                    .bind(id)
                    .execute(&mut *conn)
                    .await?;
            }
            Ok(Done::Started)
        }
        Op::Finish(f, _) => finish(conn, f, made).await,
        Op::Close(_) => unreachable!("a close is not written"),
    }
}

async fn finish(conn: &mut PgConnection, f: &Finish, made: &[(PlanSlot, i64)]) -> Result<Done, sqlx::Error> {
    let ms = if f.planning_ms.is_finite() { f.planning_ms } else { 0.0 };
    let Some(id) = resolve(&f.id, made) else {
        return Ok(Done::Finished(false));
    };
    if let Some(plan) = &f.plan {
        put(conn, &[&plan.body]).await?;
    }
    let (body_hash, stats) = match &f.plan {
        Some(p) => (Some(&p.body.hash), Some(&p.stats)),
        None => (None, None),
    };
    let done = sqlx::query(FINISH_SQL)
        .bind(id)
        .bind(&f.status)
        .bind(f.length)
        .bind(ms)
        .bind(f.reused)
        .bind(body_hash)
        .bind(stats)
        .bind(f.error.as_deref().map(without_nul))
        .execute(&mut *conn)
        .await?
        .rows_affected()
        == 1;
    if done {
        for used in &f.used {
            sqlx::query(BUMP_USED_SQL).bind(used).execute(&mut *conn).await?;
        }
        for p in &f.precedents {
            insert_precedent(Conn::from(&mut *conn), p).await?;
            sqlx::query(INSERT_ORIGIN_SQL)
                .bind(id)
                .bind(precedent_id(p))
                .execute(&mut *conn)
                .await?;
        }
    }
    Ok(Done::Finished(done))
}

/// A name or a message as PostgreSQL's text can hold it: a NUL (which the API refuses in
/// names, but a message may quote) becomes U+FFFD.
fn without_nul(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains('\0') {
        std::borrow::Cow::Owned(s.replace('\0', "\u{FFFD}"))
    } else {
        std::borrow::Cow::Borrowed(s)
    }
}

/// Keeps `texts` in contents in one statement.
async fn put(conn: &mut PgConnection, texts: &[&Text]) -> Result<(), sqlx::Error> {
    let sql = put_many_sql(texts.len());
    let mut q = sqlx::query(&sql);
    for t in texts {
        q = q.bind(&t.hash).bind(&t.text);
    }
    q.execute(conn).await?;
    Ok(())
}
