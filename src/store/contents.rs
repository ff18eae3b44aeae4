//! Texts stored once, by content address: a task's domain and problem, the request as
//! posted, and a plan's JSON without its stats. Rows hold the SHA-256 of their texts, so the
//! plans of identical posts share one copy; a plan's stats (timings that differ on every
//! run) stay in its own row, without their default fields (`stats`), and are joined back when
//! the plan is read.

use super::StoreError;
use super::backend::{Conn, on_conn};
use crate::engine::plan::Plan;
use sha2::{Digest, Sha256};

/// The content address of `text`.
pub(crate) fn hash(text: &str) -> Vec<u8> {
    Sha256::digest(text.as_bytes()).to_vec()
}

/// A text and its address, computed by the caller's thread (not the writer's).
pub(crate) struct Text {
    pub hash: Vec<u8>,
    pub text: String,
}

impl Text {
    pub fn new(text: String) -> Text {
        Text {
            hash: hash(&text),
            text,
        }
    }
}

/// Keeps a text under its address: (hash, text). A text already there stays as it is.
pub(crate) const PUT_SQL: &str = "INSERT INTO contents (hash, text) VALUES ($1, $2) ON CONFLICT (hash) DO NOTHING";

/// The task row of (kind, domain hash, problem hash), if there is one.
pub(crate) const FIND_TASK_SQL: &str =
    "SELECT id FROM tasks WHERE kind = $1 AND domain_hash = $2 AND problem_hash = $3";
/// A new task row of (kind, domain hash, problem hash) (the texts are in contents already);
/// gives its id. Asked after [`FIND_TASK_SQL`] found none, in the same immediate
/// transaction: no other writer can have made it meanwhile.
pub(crate) const NEW_TASK_SQL: &str =
    "INSERT INTO tasks (kind, domain, problem, domain_hash, problem_hash) VALUES ($1, '', '', $2, $3) RETURNING id";
/// [`NEW_TASK_SQL`] in PostgreSQL, where another server's transaction can make the same task
/// meanwhile: then it gives no row (and the task is found again once that one commits).
const PG_NEW_TASK_SQL: &str = "INSERT INTO tasks (kind, domain_hash, problem_hash) VALUES ($1, $2, $3)
     ON CONFLICT (kind, domain_hash, problem_hash) DO NOTHING RETURNING id";

/// Keeps `t` in contents through a sqlx connection (SQLite's writer thread has its own).
pub(crate) async fn put(conn: Conn<'_>, t: &Text) -> Result<(), sqlx::Error> {
    on_conn!(conn, |c, d| sqlx::query(PUT_SQL)
        .bind(&t.hash)
        .bind(super::backend::text_in(d, &t.text))
        .execute(c)
        .await?
        .rows_affected());
    Ok(())
}

/// The id of the task row of `kind`, `domain` and `problem` (in contents already), made if
/// it is new, through a sqlx connection inside a writing transaction.
pub(crate) async fn task_id(mut conn: Conn<'_>, kind: &str, domain: &Text, problem: &Text) -> Result<i64, sqlx::Error> {
    let make = conn.dialect().pick(NEW_TASK_SQL, PG_NEW_TASK_SQL);
    // Found, else made; made is empty when another writer made it first: find it then.
    loop {
        for sql in [FIND_TASK_SQL, make] {
            if let Some(id) = task_row(conn.reborrow(), sql, kind, domain, problem).await? {
                return Ok(id);
            }
        }
    }
}

/// The id `sql` (finding or making a task row) gives for `kind`, `domain` and `problem`.
async fn task_row(
    conn: Conn<'_>,
    sql: &str,
    kind: &str,
    domain: &Text,
    problem: &Text,
) -> Result<Option<i64>, sqlx::Error> {
    on_conn!(conn, |c, _d| sqlx::query_scalar(sql)
        .bind(kind)
        .bind(&domain.hash)
        .bind(&problem.hash)
        .fetch_optional(c)
        .await)
}

/// A plan's stored halves: its JSON without `stats` (kept in contents), and the stats' JSON
/// (kept in the plan's row).
pub(crate) struct PlanHalves {
    pub body: Text,
    pub stats: String,
}

impl PlanHalves {
    pub fn of(plan: &Plan) -> PlanHalves {
        // The whole text with the stats cut out: serde_json writes `"stats":` and the stats
        // as `to_string` of them writes them, and `,"` cannot occur inside a JSON string.
        let whole = serde_json::to_string(plan).expect("plans serialise");
        let stats = serde_json::to_string(&plan.stats).expect("stats serialise");
        let field = format!(",\"stats\":{stats}");
        match whole.find(&field) {
            Some(at) => PlanHalves {
                body: Text::new(format!("{}{}", &whole[..at], &whole[at + field.len()..])),
                stats: super::stats::compact(&stats),
            },
            None => PlanHalves::of_text(&whole),
        }
    }

    /// Splits a plan's whole JSON text (an import's, or one stored inline before contents
    /// existed). A text that is not a JSON object is kept whole, without stats, so that it
    /// reads back as it was.
    pub fn of_text(text: &str) -> PlanHalves {
        let mut v = match serde_json::from_str::<serde_json::Value>(text) {
            Ok(v) if v.is_object() => v,
            _ => {
                return PlanHalves {
                    body: Text::new(text.to_string()),
                    stats: "null".into(),
                };
            }
        };
        let stats = v
            .as_object_mut()
            .and_then(|m| m.shift_remove("stats"))
            .unwrap_or(serde_json::Value::Null);
        PlanHalves {
            body: Text::new(v.to_string()),
            stats: super::stats::compact(&stats.to_string()),
        }
    }
}

/// The plan's whole JSON from its halves: `stats`, whole again, goes back in as the last field.
pub(crate) fn join_plan(body: &str, stats: Option<&str>) -> Result<String, StoreError> {
    let Some(stats) = stats.filter(|s| *s != "null") else {
        return Ok(body.to_string());
    };
    let inner = body
        .trim_end()
        .strip_suffix('}')
        .filter(|b| b.starts_with('{'))
        .ok_or_else(|| StoreError::Corrupt("a stored plan body is not a JSON object".into()))?;
    let comma = if inner.trim_end() == "{" { "" } else { "," };
    let stats = super::stats::expand(stats);
    Ok(format!("{inner}{comma}\"stats\":{stats}}}"))
}

/// Deletes task `$1` once no plan points at it (see [`drop_unused_task`]).
const DROP_UNUSED_TASK_SQL: &str =
    "DELETE FROM tasks WHERE id = $1 AND NOT EXISTS (SELECT 1 FROM plans WHERE task_id = $1)";

/// Deletes task `task` if no plan points at it, inside a writing transaction. In PostgreSQL
/// the task's row is locked first: a plan another transaction is adding to it holds a lock
/// on it (its foreign key), so this waits for that commit, and the check that follows, a
/// statement of its own, sees that plan and keeps the task. (Checked in the same statement,
/// the plan would not be seen, and the task's deletion would take the plan with it.) A plan
/// added after the lock waits for this commit, finds the task gone and is made again.
pub(crate) async fn drop_unused_task(conn: Conn<'_>, task: i64) -> Result<(), sqlx::Error> {
    on_conn!(conn, |c, d| {
        if d == super::backend::Dialect::Postgres {
            sqlx::query("SELECT id FROM tasks WHERE id = $1 FOR UPDATE")
                .bind(task)
                .execute(&mut *c)
                .await?;
        }
        sqlx::query(DROP_UNUSED_TASK_SQL).bind(task).execute(&mut *c).await?;
        Ok(())
    })
}

/// Deletes the texts no row points at any more (after plans or tasks were deleted).
pub(crate) const SWEEP_SQL: &str = "DELETE FROM contents WHERE hash NOT IN (
        SELECT body_hash FROM plans WHERE body_hash IS NOT NULL
        UNION SELECT request_hash FROM plans WHERE request_hash IS NOT NULL
        UNION SELECT domain_hash FROM tasks WHERE domain_hash IS NOT NULL
        UNION SELECT problem_hash FROM tasks WHERE problem_hash IS NOT NULL)";
/// [`SWEEP_SQL`] in PostgreSQL, as anti-joins: PostgreSQL hashes `NOT IN`'s list only while it
/// fits in `work_mem`, and past that searches it for every row.
pub(crate) const PG_SWEEP_SQL: &str = "DELETE FROM contents c
     WHERE NOT EXISTS (SELECT 1 FROM plans p WHERE p.body_hash = c.hash)
       AND NOT EXISTS (SELECT 1 FROM plans p WHERE p.request_hash = c.hash)
       AND NOT EXISTS (SELECT 1 FROM tasks t WHERE t.domain_hash = c.hash)
       AND NOT EXISTS (SELECT 1 FROM tasks t WHERE t.problem_hash = c.hash)";

/// Rows moved into contents per transaction (other writers wait for each one).
const MOVE_BATCH: i64 = 256;

/// Moves the texts of rows written before contents existed (inline domain, problem, body and
/// request) into contents, in batches; identical tasks become one. Runs at open, until no
/// such row is left; safe for several processes at once (each batch is an immediate
/// transaction that picks rows still inline).
///
/// Once none is left the base says so (`PRAGMA user_version`, which nothing else sets): the
/// search reads every row, and no row of that form is written any more (a binary from before
/// refuses the migrated base).
pub(crate) async fn move_inline(pool: &sqlx::SqlitePool) -> Result<(), StoreError> {
    let moved: i64 = sqlx::query_scalar("PRAGMA user_version").fetch_one(pool).await?;
    if moved >= TEXTS_MOVED {
        return Ok(());
    }
    while move_tasks(pool).await? + move_plans(pool).await? > 0 {}
    sqlx::query(&format!("PRAGMA user_version = {TEXTS_MOVED}"))
        .execute(pool)
        .await?;
    Ok(())
}

/// `user_version` of a base whose inline texts are all in contents.
const TEXTS_MOVED: i64 = 1;

async fn move_tasks(pool: &sqlx::SqlitePool) -> Result<usize, StoreError> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    let rows: Vec<(i64, String, String, String)> =
        sqlx::query_as("SELECT id, kind, domain, problem FROM tasks WHERE domain_hash IS NULL LIMIT ?1")
            .bind(MOVE_BATCH)
            .fetch_all(&mut *tx)
            .await?;
    for (id, kind, domain, problem) in &rows {
        let (domain, problem) = (Text::new(domain.clone()), Text::new(problem.clone()));
        put((&mut *tx).into(), &domain).await?;
        put((&mut *tx).into(), &problem).await?;
        let same = task_row((&mut *tx).into(), FIND_TASK_SQL, kind, &domain, &problem).await?;
        match same {
            Some(to) => {
                sqlx::query("UPDATE plans SET task_id = ?1 WHERE task_id = ?2")
                    .bind(to)
                    .bind(id)
                    .execute(&mut *tx)
                    .await?;
                by_id(&mut tx, "DELETE FROM tasks WHERE id = ?1", *id).await?;
            }
            None => {
                sqlx::query(
                    "UPDATE tasks SET domain = '', problem = '', domain_hash = ?1, problem_hash = ?2 WHERE id = ?3",
                )
                .bind(&domain.hash)
                .bind(&problem.hash)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            }
        }
    }
    tx.commit().await?;
    Ok(rows.len())
}

/// Runs `sql`, whose one parameter is a row's id.
async fn by_id(tx: &mut sqlx::SqliteConnection, sql: &str, id: i64) -> Result<(), sqlx::Error> {
    sqlx::query(sql).bind(id).execute(tx).await.map(drop)
}

async fn move_plans(pool: &sqlx::SqlitePool) -> Result<usize, StoreError> {
    let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
    let rows: Vec<(i64, String, Option<String>)> = sqlx::query_as(
        "SELECT p.id, p.body, COALESCE(r.request, NULLIF(p.request, '')) FROM plans p
         LEFT JOIN plan_requests r ON r.plan_id = p.id
         WHERE (p.body != '' AND p.body_hash IS NULL) OR r.plan_id IS NOT NULL OR p.request != ''
         LIMIT ?1",
    )
    .bind(MOVE_BATCH)
    .fetch_all(&mut *tx)
    .await?;
    for (id, body, request) in &rows {
        if !body.is_empty() {
            let halves = PlanHalves::of_text(body);
            put((&mut *tx).into(), &halves.body).await?;
            sqlx::query("UPDATE plans SET body = '', body_hash = ?1, stats = ?2 WHERE id = ?3")
                .bind(&halves.body.hash)
                .bind(&halves.stats)
                .bind(id)
                .execute(&mut *tx)
                .await?;
        }
        if let Some(request) = request {
            let request = Text::new(request.clone());
            put((&mut *tx).into(), &request).await?;
            sqlx::query("UPDATE plans SET request = '', request_hash = ?1 WHERE id = ?2")
                .bind(&request.hash)
                .bind(id)
                .execute(&mut *tx)
                .await?;
            by_id(&mut tx, "DELETE FROM plan_requests WHERE plan_id = ?1", *id).await?;
        }
    }
    tx.commit().await?;
    Ok(rows.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plan_split_and_joined_is_the_same_json() {
        let plan = super::super::fixture::plan("p", 1.5);
        let halves = PlanHalves::of(&plan);
        assert!(!halves.body.text.contains("stats"), "{}", halves.body.text);
        let joined: Plan = serde_json::from_str(&join_plan(&halves.body.text, Some(&halves.stats)).unwrap()).unwrap();
        assert_eq!(joined, plan);
        let again = PlanHalves::of_text(&serde_json::to_string(&plan).unwrap());
        assert_eq!(again.body.hash, halves.body.hash);
        assert_eq!(again.stats, halves.stats);
    }

    #[test]
    fn joining_keeps_empty_objects_and_refuses_other_text() {
        assert_eq!(join_plan("{}", Some("{\"a\":1}")).unwrap(), "{\"stats\":{\"a\":1}}");
        assert_eq!(join_plan("{\"a\":1}", Some("null")).unwrap(), "{\"a\":1}");
        assert!(join_plan("[1]", Some("{}")).is_err());
        // A text that is not a plan object is kept whole, and reads back whole.
        let odd = PlanHalves::of_text("not json");
        assert_eq!(join_plan(&odd.body.text, Some(&odd.stats)).unwrap(), "not json");
        assert!(join_plan("", Some("{}")).is_err());
    }

    #[test]
    fn addresses_are_sha256() {
        assert_eq!(
            hash("abc").iter().map(|b| format!("{b:02x}")).collect::<String>(),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
