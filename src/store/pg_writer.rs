//! The writer of a PostgreSQL base's plan rows: a task on the store's runtime that takes the
//! same writes as SQLite's writer thread (see `writer`), in the order they were sent, and
//! commits whatever has gathered in one transaction. A batch that fails is rolled back and
//! each write made again alone; a write that another transaction aborted (a deadlock, a
//! serialization failure) or whose task or text another removed meanwhile is made again, a
//! few times.

use super::backend::{Conn, pg_text};
use super::contents::{self, Text};
use super::writer::{BATCH, Done, Finish, Op, PlanSlot, answer, answered, gather, resolve};
use super::{INSERT_ORIGIN_SQL, StoreError, insert_precedent};
use crate::engine::experience::precedent_id;
use sqlx::{PgConnection, PgPool};
use tokio::sync::mpsc;

/// The plan row of a posted task, without its texts (in contents).
const CREATE_SQL: &str = concat!(
    "INSERT INTO plans (task_id, status, length, planning_ms, reused, name, kind, created_at, request_hash, owner)
     VALUES ($1, 'queued', 0, 0, FALSE, $2, $3, ",
    super::backend::pg_time!("clock_timestamp()"),
    ", $4, $5) RETURNING id, created_at"
);

/// A posted task's row in one round trip: its texts into contents ($1…$6: domain, problem and
/// request as (hash, text)), its task found or made (kind $7), its plan row (name $8, owner
/// $9). No row when another transaction made the same task meanwhile (this statement's
/// snapshot does not see it): [`one`] then takes the steps one at a time.
const CREATE_ONE_SQL: &str = concat!(
    "WITH put AS (
         INSERT INTO contents (hash, text) VALUES ($1, $2), ($3, $4), ($5, $6) ON CONFLICT (hash) DO NOTHING
     ), found AS (
         SELECT id FROM tasks WHERE kind = $7 AND domain_hash = $1 AND problem_hash = $3
     ), made AS (
         INSERT INTO tasks (kind, domain_hash, problem_hash)
         SELECT $7, $1, $3 WHERE NOT EXISTS (SELECT 1 FROM found)
         ON CONFLICT (kind, domain_hash, problem_hash) DO NOTHING RETURNING id
     )
     INSERT INTO plans (task_id, status, length, planning_ms, reused, name, kind, created_at, request_hash, owner)
     SELECT t.id, 'queued', 0, 0, FALSE, $8, $7, ",
    super::backend::pg_time!("clock_timestamp()"),
    ", $5, $9
     FROM (SELECT id FROM found UNION ALL SELECT id FROM made) AS t LIMIT 1
     RETURNING id, created_at"
);

/// A plan's end in one round trip: its body into contents ($9, $10; NULL: none) and its row
/// (id $1, status $2, length $3, planning_ms $4, reused $5, body hash $6, stats $7, error
/// $8). Gives the rows finished (0 or 1).
const FINISH_ONE_SQL: &str = concat!(
    "WITH put AS (
         INSERT INTO contents (hash, text) SELECT $9, $10 WHERE $9 IS NOT NULL ON CONFLICT (hash) DO NOTHING
     ), done AS (
         UPDATE plans SET status = $2, length = $3, planning_ms = $4, reused = $5, body_hash = $6, stats = $7,
                          error = $8, finished_at = ",
    super::backend::pg_time!("clock_timestamp()"),
    ", owner = NULL
         WHERE id = $1 RETURNING id
     )
     SELECT count(*) FROM done"
);

/// More uses of precedents: ids $1, how many more each $2. A transaction's finishes raise
/// their counters in this one statement: a precedent row changes once a commit, not once a
/// plan (each change of an indexed counter is a new row version and new index entries, which
/// a popular precedent would pile up faster than vacuum clears them).
const USES_SQL: &str = "UPDATE precedents p
     SET used = CASE WHEN p.used > 9223372036854775807 - u.n THEN 9223372036854775807 ELSE p.used + u.n END
     FROM unnest($1::TEXT[], $2::BIGINT[]) AS u(id, n)
     WHERE p.id = u.id";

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
        closing = gather(op, &mut rx, &mut batch);
        if !batch.is_empty() {
            write(&pool, std::mem::take(&mut batch)).await;
        }
    }
    if let Some(reply) = closing {
        let _ = reply.send(());
    }
}

async fn write(pool: &PgPool, mut batch: Vec<Op>) {
    if batch.len() > 1 {
        let committed = all(pool, &batch).await;
        match answered(batch, committed) {
            None => return,
            Some(again) => batch = again,
        }
    }
    for op in batch {
        let mut tries = 0;
        let r = loop {
            match all(pool, std::slice::from_ref(&op)).await {
                Err(e)
                    if (super::backend::is_retryable(&e) || super::backend::is_gone_reference(&e))
                        && tries < super::backend::RETRIES =>
                {
                    tries += 1
                }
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
    let mut uses = std::collections::BTreeMap::<&str, i64>::new();
    let mut done = Vec::with_capacity(ops.len());
    for op in ops {
        done.push(one(&mut tx, op, &mut made, &mut uses).await?);
    }
    if !uses.is_empty() {
        // In id order (a deadlock with another server's commit is still possible, through the
        // precedents the batch's plans left, and is retried).
        let (ids, counts): (Vec<&str>, Vec<i64>) = uses.into_iter().unzip();
        sqlx::query(USES_SQL).bind(ids).bind(counts).execute(&mut *tx).await?;
    }
    tx.commit().await?;
    for (slot, id) in made {
        let _ = slot.0.set(id);
    }
    Ok(done)
}

/// Makes `op`; the uses of precedents a finish counts are added to `uses`.
async fn one<'o>(
    conn: &mut PgConnection,
    op: &'o Op,
    made: &mut Vec<(PlanSlot, i64)>,
    uses: &mut std::collections::BTreeMap<&'o str, i64>,
) -> Result<Done, sqlx::Error> {
    match op {
        Op::Create(p, _) => {
            let row: Option<(i64, String)> = sqlx::query_as(CREATE_ONE_SQL)
                .bind(&p.domain.hash)
                .bind(pg_text(&p.domain.text))
                .bind(&p.problem.hash)
                .bind(pg_text(&p.problem.text))
                .bind(&p.request.hash)
                .bind(pg_text(&p.request.text))
                .bind(&p.kind)
                .bind(pg_text(&p.name))
                .bind(&p.owner)
                .fetch_optional(&mut *conn)
                .await?;
            if let Some(row) = row {
                if let Some(slot) = &p.slot {
                    made.push((slot.clone(), row.0));
                }
                return Ok(Done::Created(row));
            }
            put(conn, &[&p.domain, &p.problem, &p.request]).await?;
            let task_id = contents::task_id(Conn::from(&mut *conn), &p.kind, &p.domain, &p.problem).await?;
            let row: (i64, String) = sqlx::query_as(CREATE_SQL)
                .bind(task_id)
                .bind(pg_text(&p.name))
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
        Op::Finish(f, _) => {
            let done = finish(conn, f, made).await?;
            if matches!(done, Done::Finished(true)) {
                for id in &f.used {
                    *uses.entry(id.as_str()).or_default() += 1;
                }
            }
            Ok(done)
        }
        Op::Close(_) => unreachable!("a close is not written"),
    }
}

async fn finish(conn: &mut PgConnection, f: &Finish, made: &[(PlanSlot, i64)]) -> Result<Done, sqlx::Error> {
    let ms = if f.planning_ms.is_finite() { f.planning_ms } else { 0.0 };
    let Some(id) = resolve(&f.id, made) else {
        return Ok(Done::Finished(false));
    };
    let (body_hash, stats, body) = match &f.plan {
        Some(p) => (Some(&p.body.hash), Some(&p.stats), Some(&p.body.text)),
        None => (None, None, None),
    };
    let finished: i64 = sqlx::query_scalar(FINISH_ONE_SQL)
        .bind(id)
        .bind(&f.status)
        .bind(f.length)
        .bind(ms)
        .bind(f.reused)
        .bind(body_hash)
        .bind(stats)
        .bind(f.error.as_deref().map(pg_text))
        .bind(body_hash)
        .bind(body.map(|b| pg_text(b)))
        .fetch_one(&mut *conn)
        .await?;
    let done = finished == 1;
    if done {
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

/// Keeps `texts` in contents in one statement.
async fn put(conn: &mut PgConnection, texts: &[&Text]) -> Result<(), sqlx::Error> {
    let sql = put_many_sql(texts.len());
    let mut q = sqlx::query(&sql);
    for t in texts {
        q = q.bind(&t.hash).bind(pg_text(&t.text));
    }
    q.execute(conn).await?;
    Ok(())
}
