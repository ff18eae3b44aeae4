//! Plans as the server keeps them: a row from the moment a task is posted, finished in place,
//! listed newest first with a cursor, and the server instances that own unfinished ones.

use super::backend::on_pool;
use super::contents::{PlanHalves, Text, join_plan};
use super::writer::{PlanRef, PlanSlot};
use super::{PlanKind, Status, Store, StoreError, writer};
use crate::engine::experience::Precedent;
use crate::engine::plan::Plan;
use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

/// A plan row: what the API returns about a plan besides the plan itself.
#[derive(Clone, Debug, Serialize, sqlx::FromRow)]
pub struct PlanRow {
    pub id: i64,
    pub name: String,
    pub kind: PlanKind,
    pub status: Status,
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, sqlx::FromRow, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = PlanSummary)]
pub struct PlanSummaryRow {
    pub id: i64,
    pub name: String,
    pub kind: PlanKind,
    pub status: Status,
    pub created_at: String,
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
}

/// Filters of the plans list.
#[derive(Clone, Debug, Default)]
pub struct PlanFilter {
    pub status: Option<Status>,
    pub kind: Option<PlanKind>,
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
    /// How long the row may wait for the plan's finish, to be written with it, finished,
    /// in one commit (zero: committed with the writes gathered now). A client that waits
    /// for the plan sees one commit instead of two; the row is committed by then either
    /// way. PostgreSQL's writer holds rows; SQLite's, whose commits cost little, does not.
    pub hold: std::time::Duration,
}

/// How a plan ended.
pub struct Finished<'a> {
    pub status: Status,
    pub plan: Option<&'a Plan>,
    pub error: Option<&'a str>,
    pub precedents: &'a [Precedent],
    /// Raise the counters of the precedents the plan reused.
    pub count_uses: bool,
}

#[cfg(test)]
impl Finished<'_> {
    /// An end with nothing else to keep: no plan, no error, no precedents.
    pub fn bare(status: Status) -> Self {
        Finished {
            status,
            plan: None,
            error: None,
            precedents: &[],
            count_uses: false,
        }
    }
}

/// The lease of [`Store::heartbeat`], in seconds.
const DEFAULT_LEASE_S: f64 = 20.0;

impl Store {
    /// Creates the row of a posted task (status `queued`); returns its id and creation time.
    /// Written by the store's writer, in a transaction shared with the writes gathered meanwhile.
    pub async fn create_plan(&self, p: &NewPlan<'_>) -> Result<(i64, String), StoreError> {
        self.send_create(p, None)?.await
    }

    /// Records that a plan started (only a row still queued).
    pub async fn start_plan(&self, id: i64) -> Result<(), StoreError> {
        self.start(PlanRef::Id(id)).await
    }

    /// [`Store::start_plan`] of a plan named by id or by the slot of its create.
    pub async fn start(&self, plan: PlanRef) -> Result<(), StoreError> {
        let (tx, rx) = oneshot::channel();
        self.writer
            .send(writer::Op::Start(plan, tx))
            .map_err(|_| writer::gone())?;
        rx.await.map_err(|_| writer::gone())?
    }

    /// Finishes a plan row in one immediate transaction (the writer's, shared with the
    /// writes gathered meanwhile): status, body, the counters of the precedents it reused
    /// and the precedents it leaves. Returns false when the row is gone (deleted meanwhile):
    /// nothing is written then.
    pub async fn finish_plan(&self, id: i64, f: &Finished<'_>) -> Result<bool, StoreError> {
        self.send_finish(PlanRef::Id(id), f)?.await
    }

    /// [`Store::create_plan`] in two halves: the write is queued now (writes queued after
    /// it can name the plan by `slot`, which is filled in when the row commits), and the
    /// future gives the id and creation time once committed.
    pub fn send_create(
        &self,
        p: &NewPlan<'_>,
        slot: Option<PlanSlot>,
    ) -> Result<impl std::future::Future<Output = Result<(i64, String), StoreError>> + Send + use<>, StoreError> {
        let op = writer::Create {
            kind: p.kind.to_string(),
            name: p.name.to_string(),
            domain: Text::new(p.domain.to_string()),
            problem: Text::new(p.problem.to_string()),
            request: Text::new(p.request.to_string()),
            owner: p.owner.to_string(),
            hold_until: (!p.hold.is_zero())
                .then(|| std::time::Instant::now().checked_add(p.hold))
                .flatten(),
            slot,
        };
        let (tx, rx) = oneshot::channel();
        self.writer
            .send(writer::Op::Create(Box::new(op), tx))
            .map_err(|_| writer::gone())?;
        Ok(async move { rx.await.map_err(|_| writer::gone())? })
    }

    /// [`Store::finish_plan`] in two halves: the write is queued now, in the order of the
    /// calls (a later write, a close included, comes after it), and the future tells when it
    /// is committed. A planning thread queues its plan's write and takes the next task
    /// instead of waiting for the commit.
    pub fn send_finish(
        &self,
        id: PlanRef,
        f: &Finished<'_>,
    ) -> Result<impl std::future::Future<Output = Result<bool, StoreError>> + Send + use<>, StoreError> {
        let plan = f.plan.map(PlanHalves::of);
        let used = match f.plan.filter(|_| f.count_uses) {
            Some(p) => p.stats.precedents_used.clone(),
            None => vec![],
        };
        let op = writer::Finish {
            id,
            status: f.status,
            figures: writer::Figures::of(f.plan),
            plan,
            error: f.error.map(str::to_string),
            used,
            precedents: f.precedents.to_vec(),
        };
        self.remember_made(f.precedents);
        let (tx, rx) = oneshot::channel();
        self.writer
            .send(writer::Op::Finish(Box::new(op), tx))
            .map_err(|_| writer::gone())?;
        Ok(async move { rx.await.map_err(|_| writer::gone())? })
    }

    /// The precedents plan `id` left (its whole plan first, then its parts), as (id, label);
    /// `None` when there is no such plan.
    pub async fn precedents_left_by(&self, id: i64) -> Result<Option<Vec<(String, String)>>, StoreError> {
        on_pool!(&self.pool, |pool, d| {
            let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM plans WHERE id = $1")
                .bind(id)
                .fetch_optional(pool)
                .await?;
            if exists.is_none() {
                return Ok(None);
            }
            let rows: Vec<(String, String)> = sqlx::query_as(
                "SELECT p.id, p.label FROM precedent_origins o JOIN precedents p ON p.id = o.precedent_id
                 WHERE o.plan_id = $1 ORDER BY p.label != '', p.label, p.id",
            )
            .bind(id)
            .fetch_all(pool)
            .await?;
            Ok(Some(rows))
        })
    }

    pub async fn plan_row(&self, id: i64) -> Result<Option<PlanRow>, StoreError> {
        /// A plan row as stored: its stats apart from its body (see `contents`).
        #[derive(sqlx::FromRow)]
        struct Stored {
            #[sqlx(flatten)]
            row: PlanRow,
            stats: Option<String>,
        }
        let stored: Option<Stored> = on_pool!(&self.pool, |pool, d| sqlx::query_as(
            "SELECT p.id, p.name, p.kind, p.status, p.created_at, p.finished_at, p.error, b.text AS body, p.stats,
                    COALESCE(r.text, '') AS request
             FROM plans p LEFT JOIN contents b ON b.hash = p.body_hash LEFT JOIN contents r ON r.hash = p.request_hash
             WHERE p.id = $1",
        )
        .bind(id)
        .fetch_optional(pool)
        .await?);
        let Some(Stored { mut row, stats }) = stored else {
            return Ok(None);
        };
        if let Some(body) = &row.body {
            row.body = Some(join_plan(body, stats.as_deref())?);
        }
        Ok(Some(row))
    }

    /// Plans newest first, filtered; at most `limit`, and the cursor of the next page.
    pub async fn list_plans(&self, f: &PlanFilter) -> Result<(Vec<PlanSummaryRow>, Option<i64>), StoreError> {
        let limit = f.limit.clamp(1, 500) as i64;
        let sql = self.dialect().pick(
            "SELECT id, name, kind, status, created_at, length, planning_ms, reused FROM plans
             WHERE ($1 IS NULL OR id < $1) AND ($2 IS NULL OR status = $2) AND ($3 IS NULL OR kind = $3)
               AND ($4 IS NULL OR instr(lower(name), lower($4)) > 0)
             ORDER BY id DESC LIMIT $5",
            "SELECT id, name, kind, status, created_at, length, planning_ms, reused FROM plans
             WHERE ($1::BIGINT IS NULL OR id < $1) AND ($2::TEXT IS NULL OR status = $2)
               AND ($3::TEXT IS NULL OR kind = $3) AND ($4::TEXT IS NULL OR strpos(lower(name), lower($4)) > 0)
             ORDER BY id DESC LIMIT $5",
        );
        let mut out: Vec<PlanSummaryRow> = on_pool!(&self.pool, |pool, d| sqlx::query_as(sql)
            .bind(f.before)
            .bind(f.status.map(Status::name))
            .bind(f.kind.map(PlanKind::name))
            .bind(f.q.as_deref().map(|q| super::backend::text_in(d, q)))
            .bind(limit + 1)
            .fetch_all(pool)
            .await?);
        let next = (out.len() as i64 > limit).then(|| {
            out.truncate(limit as usize);
            out.last().map(|p| p.id)
        });
        Ok((out, next.flatten()))
    }

    /// Deletes a plan (and its task); false when there was none.
    pub async fn delete_plan(&self, id: i64) -> Result<bool, StoreError> {
        let task = on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let task: Option<i64> = sqlx::query_scalar("DELETE FROM plans WHERE id = $1 RETURNING task_id")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
            if let Some(t) = task {
                super::contents::drop_unused_task((&mut *tx).into(), t).await?;
            }
            tx.commit().await?;
            task
        });
        if task.is_some() {
            self.orphans.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        Ok(task.is_some())
    }

    /// Says that server instance `id` (process `pid` on `host`) is alive (called at start and
    /// every few seconds).
    pub async fn heartbeat(&self, id: &str, pid: u32, host: Option<&str>) -> Result<(), StoreError> {
        self.heartbeat_lease(id, pid, host, DEFAULT_LEASE_S).await
    }

    /// [`Store::heartbeat`] with the lease it renews: the instance counts as alive for
    /// `lease_s` seconds from now.
    pub async fn heartbeat_lease(
        &self,
        id: &str,
        pid: u32,
        host: Option<&str>,
        lease_s: f64,
    ) -> Result<(), StoreError> {
        let sql = format!(
            "INSERT INTO instances (id, pid, seen_at, host, lease_s) VALUES ($1, $2, {}, $3, $4)
             ON CONFLICT(id) DO UPDATE SET seen_at = excluded.seen_at, lease_s = excluded.lease_s",
            self.dialect().epoch()
        );
        on_pool!(&self.pool, |pool, d| sqlx::query(&sql)
            .bind(id)
            .bind(i64::from(pid))
            .bind(host)
            .bind(lease_s)
            .execute(pool)
            .await?
            .rows_affected());
        Ok(())
    }

    /// The server instances recorded on `host`: their ids and process ids.
    pub async fn instances_on(&self, host: &str) -> Result<Vec<(String, i64)>, StoreError> {
        Ok(on_pool!(&self.pool, |pool, d| sqlx::query_as(
            "SELECT id, pid FROM instances WHERE host = $1"
        )
        .bind(host)
        .fetch_all(pool)
        .await?))
    }

    /// Forgets instance `id`, known to be gone: its unfinished plans count as interrupted.
    pub async fn forget_instance(&self, id: &str) -> Result<(), StoreError> {
        on_pool!(&self.pool, |pool, d| sqlx::query("DELETE FROM instances WHERE id = $1")
            .bind(id)
            .execute(pool)
            .await?
            .rows_affected());
        Ok(())
    }

    /// Marks interrupted the unfinished plans of instances whose lease expired (not seen for
    /// their `lease_s`, or `stale_s` seconds for instances without one: a server that stopped
    /// without finishing them, or was killed), and of `me` when it stops; returns how many.
    pub async fn mark_interrupted(&self, me: Option<&str>, stale_s: f64, why: &str) -> Result<u64, StoreError> {
        let (now, epoch) = (self.dialect().now(), self.dialect().epoch());
        let mark = format!(
            "UPDATE plans SET status = 'interrupted', error = $3, finished_at = {now}, owner = NULL
             WHERE finished_at IS NULL
               AND (owner IS NOT DISTINCT FROM $1 OR owner IS NULL
                    OR owner NOT IN (SELECT id FROM instances
                                     WHERE seen_at > {epoch} - COALESCE(lease_s, $2)))"
        );
        let forget = format!(
            "DELETE FROM instances WHERE seen_at <= {epoch} - COALESCE(lease_s, $1) OR id IS NOT DISTINCT FROM $2"
        );
        Ok(on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let n = sqlx::query(&mark)
                .bind(me)
                .bind(stale_s)
                .bind(why)
                .execute(&mut *tx)
                .await?
                .rows_affected();
            sqlx::query(&forget).bind(stale_s).bind(me).execute(&mut *tx).await?;
            tx.commit().await?;
            n
        }))
    }
}
