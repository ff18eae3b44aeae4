//! The writer of a PostgreSQL base's plan rows: a task on the store's runtime that takes the
//! same writes as SQLite's writer thread (see `writer`), in the order they were sent, and
//! commits whatever has gathered in one transaction. A batch that fails is rolled back and
//! each write made again alone; a write that another transaction aborted (a deadlock, a
//! serialization failure) or whose task or text another removed meanwhile is made again, a
//! few times.

use super::backend::{Conn, pg_text};
use super::contents::{self, Text};
use super::writer::{BATCH, Create, Done, Finish, Op, PlanRef, PlanSlot, answer, answered, finite_ms, gather, resolve};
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

/// The plan rows of a batch's posted tasks in one round trip, whatever their number: their
/// texts into contents, their tasks found or made, their rows. Arrays, one element a row:
/// domain $1/$2, problem $3/$4 and request $5/$6 as (hash, text), kind $7, name $8, owner $9.
/// A plan whose finish is in the same batch (most of them: planning starts while the create
/// waits for its commit) is written finished: status $10, length $11, planning_ms $12, reused
/// $13, body $14/$15 (NULL: none), stats $16, error $17, finished $18 (else `queued` and
/// zeros). A row is then written once: no dead version of it is left to vacuum and its
/// indexes get one entry, not two. Gives (element number from 1, id, created_at) in order; a
/// row whose task another transaction made meanwhile (this statement's snapshot does not see
/// it) is missing, and [`create_alone`] makes it.
const CREATE_MANY_SQL: &str = concat!(
    "WITH i AS (
         SELECT * FROM unnest($1::BYTEA[], $2::TEXT[], $3::BYTEA[], $4::TEXT[], $5::BYTEA[], $6::TEXT[],
                              $7::TEXT[], $8::TEXT[], $9::TEXT[], $10::TEXT[], $11::BIGINT[],
                              $12::DOUBLE PRECISION[], $13::BOOLEAN[], $14::BYTEA[], $15::TEXT[], $16::TEXT[],
                              $17::TEXT[], $18::BOOLEAN[])
             WITH ORDINALITY AS i(dh, dt, ph, pt, rh, rt, kind, name, owner, status, length, ms, reused,
                                  bh, bt, stats, err, fin, n)
     ), put AS (
         INSERT INTO contents (hash, text)
         SELECT DISTINCT ON (h) h, t
         FROM (SELECT dh, dt FROM i UNION ALL SELECT ph, pt FROM i UNION ALL SELECT rh, rt FROM i
               UNION ALL SELECT bh, bt FROM i WHERE bh IS NOT NULL) AS v(h, t)
         -- A text already kept is not offered again: an insert that conflicts still builds
         -- (and compresses) its row first, and these are kilobytes, the same on every post.
         WHERE NOT EXISTS (SELECT 1 FROM contents c WHERE c.hash = v.h)
         ON CONFLICT (hash) DO NOTHING
     ), want AS (
         SELECT DISTINCT kind, dh, ph FROM i
     ), found AS (
         SELECT t.id, t.kind, t.domain_hash AS dh, t.problem_hash AS ph
         FROM tasks t JOIN want w ON t.kind = w.kind AND t.domain_hash = w.dh AND t.problem_hash = w.ph
     ), made AS (
         INSERT INTO tasks (kind, domain_hash, problem_hash)
         SELECT kind, dh, ph FROM want w
         WHERE NOT EXISTS (SELECT 1 FROM found f WHERE f.kind = w.kind AND f.dh = w.dh AND f.ph = w.ph)
         ON CONFLICT (kind, domain_hash, problem_hash) DO NOTHING
         RETURNING id, kind, domain_hash AS dh, problem_hash AS ph
     ), task AS (
         SELECT * FROM found UNION ALL SELECT * FROM made
     ), r AS (
         SELECT nextval(pg_get_serial_sequence('plans', 'id')) AS id, t.id AS task_id, i.*,
                ",
    super::backend::pg_time!("clock_timestamp()"),
    " AS now
         FROM i JOIN task t ON t.kind = i.kind AND t.dh = i.dh AND t.ph = i.ph
     ), ins AS (
         INSERT INTO plans (id, task_id, status, length, planning_ms, reused, name, kind, created_at, request_hash,
                            owner, body_hash, stats, error, finished_at)
         OVERRIDING SYSTEM VALUE
         SELECT id, task_id, status, length, ms, reused, name, kind, now, rh, owner, bh, stats, err,
                CASE WHEN fin THEN now END
         FROM r
         RETURNING id, created_at
     )
     SELECT r.n, ins.id, ins.created_at FROM ins JOIN r ON r.id = ins.id ORDER BY r.n"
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
    // Creates waiting for their plan's finish (`Create::hold_until`), and the writes after
    // them that name them: they go first into the next batch.
    let mut held: Vec<Op> = vec![];
    let mut closing = None;
    let mut senders_gone = false;
    while closing.is_none() && !senders_gone {
        let first = match held_until(&held) {
            None => match rx.recv().await {
                Some(op) => Some(op),
                None => break,
            },
            Some(at) => match tokio::time::timeout_at(at.into(), rx.recv()).await {
                Ok(Some(op)) => Some(op),
                Ok(None) => {
                    senders_gone = true;
                    None
                }
                Err(_) => None,
            },
        };
        // The new writes, as many as a batch takes, behind the held ones.
        let mut fresh = Vec::with_capacity(BATCH);
        if let Some(op) = first {
            closing = gather(op, &mut rx, &mut fresh);
        }
        let mut batch = std::mem::take(&mut held);
        batch.append(&mut fresh);
        if closing.is_none() && !senders_gone {
            (batch, held) = hold(batch, std::time::Instant::now());
        }
        if !batch.is_empty() {
            write(&pool, batch).await;
        }
    }
    if let Some(reply) = closing {
        let _ = reply.send(());
    }
}

/// The earliest time a held create is due.
fn held_until(held: &[Op]) -> Option<std::time::Instant> {
    held.iter()
        .filter_map(|op| match op {
            Op::Create(p, _) => p.hold_until,
            _ => None,
        })
        .min()
}

/// Splits `batch` into the writes to make now and those to hold: the creates that may still
/// wait (at `now`) and whose finish is not in the batch, the newest [`BATCH`] of them at most
/// (so that held creates never crowd out a batch), and every later write naming them.
fn hold(batch: Vec<Op>, now: std::time::Instant) -> (Vec<Op>, Vec<Op>) {
    let finishes = finishes_of_creates(&batch);
    let waiting = |k: usize, op: &Op| match op {
        Op::Create(p, _) => p.slot.is_some() && finishes[k].is_none() && p.hold_until.is_some_and(|t| t > now),
        _ => false,
    };
    let mut skip = batch
        .iter()
        .enumerate()
        .filter(|&(k, op)| waiting(k, op))
        .count()
        .saturating_sub(BATCH);
    let mut slots = rustc_hash::FxHashSet::default();
    let mut keep = vec![false; batch.len()];
    for (k, op) in batch.iter().enumerate() {
        keep[k] = match op {
            Op::Create(p, _) if waiting(k, op) => {
                if skip > 0 {
                    skip -= 1;
                    false
                } else {
                    slots.insert(slot_key(p.slot.as_ref().expect("a held create has a slot")));
                    true
                }
            }
            Op::Start(PlanRef::Slot(s), _) => slots.contains(&slot_key(s)),
            Op::Finish(f, _) => match &f.id {
                PlanRef::Slot(s) => slots.contains(&slot_key(s)),
                PlanRef::Id(_) => false,
            },
            _ => false,
        };
    }
    if slots.is_empty() {
        return (batch, vec![]);
    }
    let (mut now_, mut later) = (vec![], vec![]);
    for (op, k) in batch.into_iter().zip(keep) {
        if k { later.push(op) } else { now_.push(op) }
    }
    (now_, later)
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

/// Makes `ops` in one transaction (rolled back, if any fails, when it is dropped): the
/// creates first, in one statement, then the other writes in order (each names a plan
/// created before it, in an earlier batch or in this one).
async fn all(pool: &PgPool, ops: &[Op]) -> Result<Vec<Done>, sqlx::Error> {
    let mut tx = pool.begin().await?;
    // Rows created in this transaction: their slots are filled in only once it commits.
    let mut made: Vec<(PlanSlot, i64)> = vec![];
    let mut uses = std::collections::BTreeMap::<&str, i64>::new();
    let finishes = finishes_of_creates(ops);
    let mut done: Vec<Option<Done>> = create_many(&mut tx, ops, &finishes, &mut made).await?;
    // The finishes already written with their create.
    let mut written = vec![false; ops.len()];
    for (k, d) in done.iter().enumerate() {
        if let (Some(_), Some(j)) = (d, finishes[k]) {
            written[j] = true;
        }
    }
    for (k, op) in ops.iter().enumerate() {
        if done[k].is_some() {
            continue;
        }
        done[k] = Some(match op {
            Op::Create(p, _) => create_alone(&mut tx, p, &mut made).await?,
            Op::Start(r, _) => {
                if let Some(id) = resolve(r, &made) {
                    sqlx::query("UPDATE plans SET status = 'running' WHERE id = $1 AND status = 'queued'")
                        .bind(id)
                        .execute(&mut *tx)
                        .await?;
                }
                Done::Started
            }
            Op::Finish(f, _) => {
                let d = finish(&mut tx, f, &made, !written[k]).await?;
                if matches!(d, Done::Finished(true)) {
                    count_uses(f, &mut uses);
                }
                d
            }
            Op::Close(_) => unreachable!("a close is not written"),
        });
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
    Ok(done.into_iter().map(|d| d.expect("every write was made")).collect())
}

/// A slot's identity (the cell its create fills).
fn slot_key(s: &PlanSlot) -> usize {
    std::sync::Arc::as_ptr(&s.0) as usize
}

/// For each create of `ops` with a slot, the index of the first finish of that plan after it.
fn finishes_of_creates(ops: &[Op]) -> Vec<Option<usize>> {
    let mut out = vec![None; ops.len()];
    // The creates met so far whose finish is not, by slot.
    let mut open = rustc_hash::FxHashMap::default();
    for (k, op) in ops.iter().enumerate() {
        match op {
            Op::Create(p, _) => {
                if let Some(slot) = &p.slot {
                    open.insert(slot_key(slot), k);
                }
            }
            Op::Finish(f, _) => {
                if let PlanRef::Slot(s) = &f.id
                    && let Some(i) = open.remove(&slot_key(s))
                {
                    out[i] = Some(k);
                }
            }
            _ => {}
        }
    }
    out
}

/// Writes the creates of `ops` in one statement ([`CREATE_MANY_SQL`]), each finished when
/// `finishes` names its finish; gives the answer of each create made (`None` for the other
/// writes, and for a create left to [`create_alone`]).
async fn create_many(
    conn: &mut PgConnection,
    ops: &[Op],
    finishes: &[Option<usize>],
    made: &mut Vec<(PlanSlot, i64)>,
) -> Result<Vec<Option<Done>>, sqlx::Error> {
    let mut out: Vec<Option<Done>> = ops.iter().map(|_| None).collect();
    // The creates' element numbers (from 1, as the statement counts) are their places here.
    let creates: Vec<(usize, &Create, Option<&Finish>)> = ops
        .iter()
        .enumerate()
        .filter_map(|(k, op)| match op {
            Op::Create(p, _) => Some((
                k,
                &**p,
                finishes[k].and_then(|j| match &ops[j] {
                    Op::Finish(f, _) => Some(&**f),
                    _ => None,
                }),
            )),
            _ => None,
        })
        .collect();
    if creates.is_empty() {
        return Ok(out);
    }
    let texts = |t: fn(&Create) -> &Text| -> (Vec<&[u8]>, Vec<std::borrow::Cow<'_, str>>) {
        creates
            .iter()
            .map(|(_, p, _)| (t(p).hash.as_slice(), pg_text(&t(p).text)))
            .unzip()
    };
    let (dh, dt) = texts(|p| &p.domain);
    let (ph, pt) = texts(|p| &p.problem);
    let (rh, rt) = texts(|p| &p.request);
    let rows: Vec<(i64, i64, String)> = sqlx::query_as(CREATE_MANY_SQL)
        .bind(dh)
        .bind(dt.iter().map(|t| t.as_ref()).collect::<Vec<&str>>())
        .bind(ph)
        .bind(pt.iter().map(|t| t.as_ref()).collect::<Vec<&str>>())
        .bind(rh)
        .bind(rt.iter().map(|t| t.as_ref()).collect::<Vec<&str>>())
        .bind(creates.iter().map(|(_, p, _)| p.kind.as_str()).collect::<Vec<_>>())
        .bind(
            creates
                .iter()
                .map(|(_, p, _)| pg_text(&p.name).into_owned())
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, p, f)| f.is_none().then_some(p.owner.as_str()))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| f.map_or("queued", |f| f.status.name()))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| f.map_or(0, |f| f.figures.length))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| f.map_or(0.0, |f| finite_ms(f.figures.planning_ms)))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| f.is_some_and(|f| f.figures.reused))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| body_of(*f).map(|b| b.body.hash.as_slice()))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| body_of(*f).map(|b| pg_text(&b.body.text).into_owned()))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| body_of(*f).map(|b| b.stats.as_str()))
                .collect::<Vec<_>>(),
        )
        .bind(
            creates
                .iter()
                .map(|(_, _, f)| f.and_then(|f| f.error.as_deref()).map(|e| pg_text(e).into_owned()))
                .collect::<Vec<_>>(),
        )
        .bind(creates.iter().map(|(_, _, f)| f.is_some()).collect::<Vec<_>>())
        .fetch_all(&mut *conn)
        .await?;
    for (n, id, created_at) in rows {
        let Some(&(k, p, _)) = usize::try_from(n - 1).ok().and_then(|i| creates.get(i)) else {
            continue;
        };
        if let Some(slot) = &p.slot {
            made.push((slot.clone(), id));
        }
        out[k] = Some(Done::Created((id, created_at)));
    }
    Ok(out)
}

/// A create [`create_many`] left (its task was made by another transaction after that
/// statement's snapshot): its texts, its task (seen now) and its row, queued, one at a time.
async fn create_alone(
    conn: &mut PgConnection,
    p: &Create,
    made: &mut Vec<(PlanSlot, i64)>,
) -> Result<Done, sqlx::Error> {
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

/// Counts the uses of precedents finish `f` makes into `uses`.
fn count_uses<'o>(f: &'o Finish, uses: &mut std::collections::BTreeMap<&'o str, i64>) {
    for id in &f.used {
        *uses.entry(id.as_str()).or_default() += 1;
    }
}

/// The plan a finish, if any, leaves.
fn body_of(f: Option<&Finish>) -> Option<&super::contents::PlanHalves> {
    f.and_then(|f| f.plan.as_ref())
}

/// Writes finish `f`: its row (unless `row` is false: its create wrote the row finished),
/// then the precedents it left and their origin.
async fn finish(conn: &mut PgConnection, f: &Finish, made: &[(PlanSlot, i64)], row: bool) -> Result<Done, sqlx::Error> {
    let ms = finite_ms(f.figures.planning_ms);
    let Some(id) = resolve(&f.id, made) else {
        return Ok(Done::Finished(false));
    };
    if !row {
        return origins(conn, f, id).await.map(|()| Done::Finished(true));
    }
    let (body_hash, stats, body) = match &f.plan {
        Some(p) => (Some(&p.body.hash), Some(&p.stats), Some(&p.body.text)),
        None => (None, None, None),
    };
    let finished: i64 = sqlx::query_scalar(FINISH_ONE_SQL)
        .bind(id)
        .bind(f.status.name())
        .bind(f.figures.length)
        .bind(ms)
        .bind(f.figures.reused)
        .bind(body_hash)
        .bind(stats)
        .bind(f.error.as_deref().map(pg_text))
        .bind(body_hash)
        .bind(body.map(|b| pg_text(b)))
        .fetch_one(&mut *conn)
        .await?;
    let done = finished == 1;
    if done {
        origins(conn, f, id).await?;
    }
    Ok(Done::Finished(done))
}

/// The precedents finish `f` of plan `id` left, and that they came from it.
async fn origins(conn: &mut PgConnection, f: &Finish, id: i64) -> Result<(), sqlx::Error> {
    for p in &f.precedents {
        insert_precedent(Conn::from(&mut *conn), p).await?;
        sqlx::query(INSERT_ORIGIN_SQL)
            .bind(id)
            .bind(precedent_id(p))
            .execute(&mut *conn)
            .await?;
    }
    Ok(())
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
