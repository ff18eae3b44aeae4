//! Plans as the server keeps them: a row from the moment a task is posted, finished in place,
//! listed newest first with a cursor, and the server instances that own unfinished ones.

use super::{NOW, Store, StoreError, insert_precedent};
use crate::engine::experience::Precedent;
use crate::engine::plan::Plan;
use serde::Serialize;
use sqlx::Row;

/// A plan row: what the API returns about a plan besides the plan itself.
#[derive(Clone, Debug, Serialize)]
pub struct PlanRow {
    pub id: i64,
    pub name: String,
    pub kind: String,
    pub status: String,
    pub created_at: String,
    pub finished_at: Option<String>,
    pub error: Option<String>,
    /// The plan JSON once finished (`None` while queued or running, or when it failed).
    #[serde(skip)]
    pub body: Option<String>,
    /// The task as it was posted.
    #[serde(skip)]
    pub request: String,
}

/// One line of the plans list.
#[derive(Clone, Debug, Serialize)]
pub struct PlanSummaryRow {
    pub id: i64,
    pub name: String,
    pub kind: String,
    pub status: String,
    pub created_at: String,
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
}

/// Filters of the plans list.
#[derive(Clone, Debug, Default)]
pub struct PlanFilter {
    pub status: Option<String>,
    pub kind: Option<String>,
    /// Part of the name (case-insensitive).
    pub q: Option<String>,
    pub limit: u32,
    /// Plans with an id below this one (the previous page's last id).
    pub before: Option<i64>,
}

/// A new plan row to create at submission.
pub struct NewPlan<'a> {
    pub kind: &'a str,
    pub name: &'a str,
    pub domain: &'a str,
    pub problem: &'a str,
    pub request: &'a str,
    pub owner: &'a str,
}

/// How a plan ended.
pub struct Finished<'a> {
    pub status: &'a str,
    pub plan: Option<&'a Plan>,
    pub error: Option<&'a str>,
    pub precedents: &'a [Precedent],
    /// Raise the counters of the precedents the plan reused.
    pub count_uses: bool,
}

impl Store {
    /// Creates the row of a posted task (status `queued`); returns its id and creation time.
    pub async fn create_plan(&self, p: &NewPlan<'_>) -> Result<(i64, String), StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let task_id: i64 =
            sqlx::query_scalar("INSERT INTO tasks (kind, domain, problem) VALUES (?1, ?2, ?3) RETURNING id")
                .bind(p.kind)
                .bind(p.domain)
                .bind(p.problem)
                .fetch_one(&mut *tx)
                .await?;
        let row: (i64, String) = sqlx::query_as(&format!(
            "INSERT INTO plans (task_id, status, length, planning_ms, reused, body, name, kind, created_at, request, owner)
             VALUES (?1, 'queued', 0, 0, 0, '', ?2, ?3, {NOW}, ?4, ?5) RETURNING id, created_at"
        ))
        .bind(task_id)
        .bind(p.name)
        .bind(p.kind)
        .bind(p.request)
        .bind(p.owner)
        .fetch_one(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(row)
    }

    /// Records that a plan started (only a row still queued).
    pub async fn start_plan(&self, id: i64) -> Result<(), StoreError> {
        sqlx::query("UPDATE plans SET status = 'running' WHERE id = ?1 AND status = 'queued'")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Finishes a plan row in one immediate transaction: status, body, the counters of the
    /// precedents it reused and the precedents it leaves. Returns false when the row is gone
    /// (deleted meanwhile): nothing is written then.
    pub async fn finish_plan(&self, id: i64, f: &Finished<'_>) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (length, planning_ms, reused, body) = match f.plan {
            Some(p) => (
                p.steps.len() as i64,
                p.stats.planning_ms,
                p.stats.reused,
                serde_json::to_string(p).expect("plans serialise"),
            ),
            None => (0, 0.0, false, String::new()),
        };
        let done = sqlx::query(&format!(
            "UPDATE plans SET status = ?2, length = ?3, planning_ms = ?4, reused = ?5, body = ?6, error = ?7,
                              finished_at = {NOW}, owner = NULL
             WHERE id = ?1"
        ))
        .bind(id)
        .bind(f.status)
        .bind(length)
        .bind(planning_ms)
        .bind(reused)
        .bind(body)
        .bind(f.error)
        .execute(&mut *tx)
        .await?
        .rows_affected()
            == 1;
        if done {
            if let Some(p) = f.plan.filter(|_| f.count_uses) {
                for used in &p.stats.precedents_used {
                    sqlx::query("UPDATE precedents SET used = used + 1 WHERE id = ?1")
                        .bind(used)
                        .execute(&mut *tx)
                        .await?;
                }
            }
            for p in f.precedents {
                insert_precedent(&mut tx, p).await?;
            }
        }
        tx.commit().await?;
        Ok(done)
    }

    pub async fn plan_row(&self, id: i64) -> Result<Option<PlanRow>, StoreError> {
        let row = sqlx::query(
            "SELECT id, name, kind, status, created_at, finished_at, error, body, request FROM plans WHERE id = ?1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            let body: String = r.try_get("body")?;
            Ok(PlanRow {
                id: r.try_get("id")?,
                name: r.try_get("name")?,
                kind: r.try_get("kind")?,
                status: r.try_get("status")?,
                created_at: r.try_get("created_at")?,
                finished_at: r.try_get("finished_at")?,
                error: r.try_get("error")?,
                body: (!body.is_empty()).then_some(body),
                request: r.try_get("request")?,
            })
        })
        .transpose()
    }

    /// Plans newest first, filtered; at most `limit`, and the cursor of the next page.
    pub async fn list_plans(&self, f: &PlanFilter) -> Result<(Vec<PlanSummaryRow>, Option<i64>), StoreError> {
        let limit = f.limit.clamp(1, 500) as i64;
        let rows = sqlx::query(
            "SELECT id, name, kind, status, created_at, length, planning_ms, reused FROM plans
             WHERE (?1 IS NULL OR id < ?1) AND (?2 IS NULL OR status = ?2) AND (?3 IS NULL OR kind = ?3)
               AND (?4 IS NULL OR instr(lower(name), lower(?4)) > 0)
             ORDER BY id DESC LIMIT ?5",
        )
        .bind(f.before)
        .bind(&f.status)
        .bind(&f.kind)
        .bind(&f.q)
        .bind(limit + 1)
        .fetch_all(&self.pool)
        .await?;
        let mut out = rows
            .iter()
            .map(|r| {
                Ok(PlanSummaryRow {
                    id: r.try_get("id")?,
                    name: r.try_get("name")?,
                    kind: r.try_get("kind")?,
                    status: r.try_get("status")?,
                    created_at: r.try_get("created_at")?,
                    length: r.try_get("length")?,
                    planning_ms: r.try_get("planning_ms")?,
                    reused: r.try_get("reused")?,
                })
            })
            .collect::<Result<Vec<_>, sqlx::Error>>()?;
        let next = (out.len() as i64 > limit).then(|| {
            out.truncate(limit as usize);
            out.last().map(|p| p.id)
        });
        Ok((out, next.flatten()))
    }

    /// Deletes a plan (and its task); false when there was none.
    pub async fn delete_plan(&self, id: i64) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let task: Option<i64> = sqlx::query_scalar("DELETE FROM plans WHERE id = ?1 RETURNING task_id")
            .bind(id)
            .fetch_optional(&mut *tx)
            .await?;
        if let Some(t) = task {
            sqlx::query("DELETE FROM tasks WHERE id = ?1 AND NOT EXISTS (SELECT 1 FROM plans WHERE task_id = ?1)")
                .bind(t)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(task.is_some())
    }

    /// Says that server instance `id` (process `pid` on `host`) is alive (called at start and
    /// every few seconds).
    pub async fn heartbeat(&self, id: &str, pid: u32, host: Option<&str>) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO instances (id, pid, seen_at, host) VALUES (?1, ?2, unixepoch('subsec'), ?3)
             ON CONFLICT(id) DO UPDATE SET seen_at = excluded.seen_at",
        )
        .bind(id)
        .bind(pid)
        .bind(host)
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    /// The server instances recorded on `host`: their ids and process ids.
    pub async fn instances_on(&self, host: &str) -> Result<Vec<(String, i64)>, StoreError> {
        Ok(sqlx::query_as("SELECT id, pid FROM instances WHERE host = ?1")
            .bind(host)
            .fetch_all(&self.pool)
            .await?)
    }

    /// Forgets instance `id`, known to be gone: its unfinished plans count as interrupted.
    pub async fn forget_instance(&self, id: &str) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM instances WHERE id = ?1")
            .bind(id)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Marks interrupted the unfinished plans of instances not seen for `stale_s` seconds
    /// (a server that stopped without finishing them, or was killed), and of `me` when it
    /// stops; returns how many.
    pub async fn mark_interrupted(&self, me: Option<&str>, stale_s: f64, why: &str) -> Result<u64, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let n = sqlx::query(&format!(
            "UPDATE plans SET status = 'interrupted', error = ?3, finished_at = {NOW}, owner = NULL
             WHERE finished_at IS NULL
               AND (owner IS ?1 OR owner IS NULL
                    OR owner NOT IN (SELECT id FROM instances WHERE seen_at > unixepoch('subsec') - ?2))"
        ))
        .bind(me)
        .bind(stale_s)
        .bind(why)
        .execute(&mut *tx)
        .await?
        .rows_affected();
        sqlx::query("DELETE FROM instances WHERE seen_at <= unixepoch('subsec') - ?1 OR id IS ?2")
            .bind(stale_s)
            .bind(me)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(n)
    }
}
