//! Storage that stays bounded: finished plans older than a number of days, or beyond a
//! number of the newest plans, are removed (with their tasks and texts when no other plan
//! shares them); precedents are kept by their own `prune` rules. A plan with feedback is
//! kept: its interactions are experience later plans read.

use super::backend::{on_pool, pg_time};
use super::contents::{PG_SWEEP_SQL, SWEEP_SQL};
use super::{Store, StoreError};

/// What retention keeps; `None` keeps everything of that kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Retention {
    /// Plans posted at most this many days ago.
    pub days: Option<u32>,
    /// The newest this many plans.
    pub max_plans: Option<u64>,
}

impl Retention {
    pub fn keeps_everything(&self) -> bool {
        self.days.is_none() && self.max_plans.is_none()
    }
}

/// Plans removed per transaction (the writer waits for each one).
const BATCH: i64 = 1000;

impl Store {
    /// Removes the finished plans `r` does not keep, then the tasks and texts no plan points
    /// at any more (the texts only when some plan was deleted since the last sweep: a sweep
    /// reads every row's hashes); returns how many plans were removed.
    pub async fn retain(&self, r: &Retention) -> Result<u64, StoreError> {
        let mut removed = 0;
        if !r.keeps_everything() {
            loop {
                let n = self.retain_batch(r).await?;
                removed += n;
                if n < BATCH as u64 {
                    break;
                }
            }
        }
        if (self.orphans.swap(false, std::sync::atomic::Ordering::Relaxed) || removed > 0)
            && let Err(e) = self.sweep_contents().await
        {
            self.orphans.store(true, std::sync::atomic::Ordering::Relaxed);
            return Err(e);
        }
        Ok(removed)
    }

    async fn retain_batch(&self, r: &Retention) -> Result<u64, StoreError> {
        let max_plans = r.max_plans.map(|n| n.min(i64::MAX as u64) as i64);
        let sql = self.dialect().pick(
            "DELETE FROM plans WHERE id IN (
                 SELECT id FROM plans p
                 WHERE finished_at IS NOT NULL
                   AND NOT EXISTS (SELECT 1 FROM feedback f WHERE f.plan_id = p.id)
                   AND (($1 IS NOT NULL AND created_at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '-' || $1 || ' days'))
                        OR ($2 IS NOT NULL AND id <= (SELECT id FROM plans ORDER BY id DESC LIMIT 1 OFFSET $2)))
                 ORDER BY id LIMIT $3)
             RETURNING task_id",
            concat!(
                "DELETE FROM plans WHERE id IN (
                 SELECT id FROM plans p
                 WHERE finished_at IS NOT NULL
                   AND NOT EXISTS (SELECT 1 FROM feedback f WHERE f.plan_id = p.id)
                   AND (($1::BIGINT IS NOT NULL AND created_at < ",
                pg_time!("clock_timestamp() - make_interval(days => $1::INT)"),
                ")
                        OR ($2::BIGINT IS NOT NULL AND id <= (SELECT id FROM plans ORDER BY id DESC LIMIT 1 OFFSET $2)))
                 ORDER BY id LIMIT $3)
             RETURNING task_id"
            ),
        );
        let days = r.days.map(|n| i64::from(n.min(super::admin::MAX_DAYS)));
        let tasks: Vec<i64> = on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let tasks: Vec<i64> = sqlx::query_scalar(sql)
                .bind(days)
                .bind(max_plans)
                .bind(BATCH)
                .fetch_all(&mut *tx)
                .await?;
            for task in &tasks {
                super::contents::drop_unused_task((&mut *tx).into(), *task).await?;
            }
            tx.commit().await?;
            tasks
        });
        Ok(tasks.len() as u64)
    }

    /// Deletes the texts no plan or task points at (left by deleted plans).
    pub async fn sweep_contents(&self) -> Result<u64, StoreError> {
        Ok(on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let n = sqlx::query(d.pick(SWEEP_SQL, PG_SWEEP_SQL))
                .execute(&mut *tx)
                .await?
                .rows_affected();
            tx.commit().await?;
            n
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::plan::Plan;
    use crate::store::backend::{on_pool, pg_time};
    use crate::store::fixture::{self, plan};
    use crate::store::{Finished, NewPlan, Status};

    async fn open(dir: &tempfile::TempDir) -> Store {
        Store::open(&format!("sqlite://{}", dir.path().join("r.db").display()))
            .await
            .unwrap()
    }

    /// Posts `problem` and finishes it with its plan (or leaves it queued).
    async fn post(store: &Store, problem: &str, finish: bool) -> i64 {
        let request = format!("{{\"domain\":\"(define (domain d))\",\"problem\":\"{problem}\"}}");
        let (id, _) = store
            .create_plan(&NewPlan {
                kind: "pddl",
                name: problem,
                domain: "(define (domain d))",
                problem,
                request: &request,
                owner: "me",
                hold: std::time::Duration::ZERO,
            })
            .await
            .unwrap();
        if finish {
            let p = plan(problem, id as f64);
            let f = Finished {
                status: Status::Solved,
                plan: Some(&p),
                error: None,
                precedents: &[],
                count_uses: false,
            };
            assert!(store.finish_plan(id, &f).await.unwrap());
        }
        id
    }

    async fn count(store: &Store, table: &str) -> i64 {
        on_pool!(&store.pool, |pool, d| sqlx::query_scalar(&format!(
            "SELECT COUNT(*) FROM {table}"
        ))
        .fetch_one(pool)
        .await
        .unwrap())
    }

    async fn ids(store: &Store) -> Vec<i64> {
        on_pool!(&store.pool, |pool, d| sqlx::query_scalar(
            "SELECT id FROM plans ORDER BY id"
        )
        .fetch_all(pool)
        .await
        .unwrap())
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn identical_posts_share_their_texts_and_keep_their_own_stats() {
        fixture::on_every_store("same", |store, _| async move {
            let mut posted = vec![];
            for _ in 0..20 {
                posted.push(post(&store, "same", true).await);
            }
            // One domain, one problem, one request, one plan body; one task row.
            assert_eq!(count(&store, "contents").await, 4);
            assert_eq!(count(&store, "tasks").await, 1);
            assert_eq!(count(&store, "plans").await, 20);
            for id in posted {
                let row = store.plan_row(id).await.unwrap().unwrap();
                let read: Plan = serde_json::from_str(row.body.as_deref().unwrap()).unwrap();
                assert_eq!(read, plan("same", id as f64), "plan {id} reads back with its own stats");
                assert!(row.request.contains("\"same\""), "{}", row.request);
            }
            post(&store, "other", true).await;
            assert_eq!(count(&store, "contents").await, 7, "a new problem, request and body");
            assert_eq!(count(&store, "tasks").await, 2);
        })
        .await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn retention_by_count_removes_old_finished_plans_and_nothing_else() {
        fixture::on_every_store("count", |store, _| async move {
            let unfinished = post(&store, "p0", false).await;
            let mut finished = vec![];
            for k in 1..=8 {
                finished.push(post(&store, &format!("p{k}"), true).await);
            }
            let with_feedback = finished[0];
            on_pool!(&store.pool, |pool, d| sqlx::query(
                "INSERT INTO feedback (plan_id, outcome, created_at) VALUES ($1, 'success', '2026-01-01T00:00:00Z')",
            )
            .bind(with_feedback)
            .execute(pool)
            .await
            .unwrap()
            .rows_affected());
            let kept_precedent = fixture::precedent("d", &["x"], &[], &[("p", &[0])], "a");
            store
                .save_precedents(std::slice::from_ref(&kept_precedent))
                .await
                .unwrap();
            assert_eq!(
                store.retain(&Retention::default()).await.unwrap(),
                0,
                "keeps everything"
            );
            let removed = store
                .retain(&Retention {
                    days: None,
                    max_plans: Some(3),
                })
                .await
                .unwrap();
            // The newest three stay, and so do the unfinished plan and the one with feedback: of
            // the nine, four go.
            assert_eq!(removed, 4);
            let mut want = vec![unfinished, with_feedback];
            want.extend(&finished[5..]);
            assert_eq!(ids(&store).await, want);
            assert_eq!(
                count(&store, "tasks").await,
                5,
                "the removed plans' tasks went with them"
            );
            // Each kept plan's problem, request and body, and the one domain.
            assert_eq!(count(&store, "contents").await, 1 + 3 * 4 + 2);
            assert_eq!(store.precedent_count().await.unwrap(), 1, "precedents are not plans");
            for id in &want[1..] {
                assert!(
                    store.plan_row(*id).await.unwrap().unwrap().body.is_some(),
                    "plan {id} whole"
                );
            }
            // Again: nothing more to remove.
            let again = Retention {
                days: None,
                max_plans: Some(3),
            };
            assert_eq!(store.retain(&again).await.unwrap(), 0);
        })
        .await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_deleted_plans_texts_go_at_the_next_sweep_and_shared_ones_stay() {
        fixture::on_every_store("sweep", |store, _| async move {
            let alone = post(&store, "alone", true).await;
            let shared = post(&store, "shared", true).await;
            post(&store, "shared", true).await;
            store.retain(&Retention::default()).await.unwrap();
            let before = count(&store, "contents").await;
            assert!(store.delete_plan(alone).await.unwrap());
            assert!(store.delete_plan(shared).await.unwrap());
            assert_eq!(
                count(&store, "contents").await,
                before,
                "deleting leaves the texts to the sweep"
            );
            store.retain(&Retention::default()).await.unwrap();
            // The lone plan's problem, request and body go; the shared task's stay.
            assert_eq!(count(&store, "contents").await, before - 3);
            assert_eq!(count(&store, "tasks").await, 1);
        })
        .await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn retention_by_age_removes_only_plans_posted_before_it() {
        fixture::on_every_store("age", |store, _| async move {
            let old = post(&store, "old", true).await;
            let shared_old = post(&store, "shared", true).await;
            let recent = post(&store, "recent", true).await;
            let shared_recent = post(&store, "shared", true).await;
            let three_days_ago = store.dialect().pick(
                "UPDATE plans SET created_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '-3 days') WHERE id = $1",
                concat!(
                    "UPDATE plans SET created_at = ",
                    pg_time!("clock_timestamp() - interval '3 days'"),
                    " WHERE id = $1"
                ),
            );
            for id in [old, shared_old] {
                on_pool!(&store.pool, |pool, d| sqlx::query(three_days_ago)
                    .bind(id)
                    .execute(pool)
                    .await
                    .unwrap()
                    .rows_affected());
            }
            let two_days = Retention {
                days: Some(2),
                max_plans: None,
            };
            assert_eq!(store.retain(&two_days).await.unwrap(), 2);
            assert_eq!(ids(&store).await, vec![recent, shared_recent]);
            // The task and texts `shared` has in common with a kept plan stay.
            let row = store.plan_row(shared_recent).await.unwrap().unwrap();
            assert!(row.body.is_some() && row.request.contains("shared"));
            assert_eq!(count(&store, "tasks").await, 2);
            let four_days = Retention {
                days: Some(4),
                max_plans: None,
            };
            assert_eq!(store.retain(&four_days).await.unwrap(), 0);
        })
        .await;
    }

    /// A plan posted while the last plan of its task is deleted keeps its row: the task is
    /// not deleted from under it (on PostgreSQL the deletion's check and the writer's insert
    /// run in transactions of their own, at once).
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_plan_posted_while_its_tasks_last_plan_is_deleted_stays() {
        let dir = tempfile::tempdir().unwrap();
        for url in fixture::bases(&dir, "race").await {
            let store = Store::open(&url).await.unwrap();
            let mut last = post(&store, "same", true).await;
            for round in 0..40 {
                let (deleted, posted) = tokio::join!(store.delete_plan(last), post(&store, "same", round % 2 == 0));
                assert!(deleted.unwrap(), "round {round}");
                let row = store.plan_row(posted).await.unwrap();
                assert!(row.is_some(), "{url} round {round}: plan {posted} was acknowledged");
                assert_eq!(count(&store, "tasks").await, 1);
                last = posted;
            }
            store.close().await;
        }
    }

    /// A base written before contents existed: texts inline, the request in its own table,
    /// one task row per plan. Opening it moves them; every plan reads back as it was.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn rows_from_before_contents_are_moved_at_open() {
        let dir = tempfile::tempdir().unwrap();
        let store = open(&dir).await;
        let whole = |k: i64| serde_json::to_string(&plan("legacy", k as f64)).unwrap();
        for k in 1..=3 {
            let task: i64 = sqlx::query_scalar(
                "INSERT INTO tasks (kind, domain, problem) VALUES ('pddl', 'the domain', 'legacy') RETURNING id",
            )
            .fetch_one(store.sqlite())
            .await
            .unwrap();
            sqlx::query(
                "INSERT INTO plans (id, task_id, status, length, planning_ms, reused, body, name, kind, created_at, finished_at)
                 VALUES (?1, ?2, 'solved', 1, 1, 0, ?3, 'legacy', 'pddl', '2026-01-01T00:00:00Z', '2026-01-01T00:00:00Z')",
            )
            .bind(k)
            .bind(task)
            .bind(whole(k))
            .execute(store.sqlite())
            .await
            .unwrap();
            sqlx::query("INSERT INTO plan_requests (plan_id, request) VALUES (?1, '{\"posted\":1}')")
                .bind(k)
                .execute(store.sqlite())
                .await
                .unwrap();
        }
        // Written by hand here, after the base was opened once: the marker is taken back.
        fixture::sql(&store, "PRAGMA user_version = 0").await;
        // A body that is not a plan is kept as it is.
        fixture::sql(&store, "UPDATE plans SET body = 'not json' WHERE id = 3").await;
        store.close().await;
        let store = open(&dir).await;
        assert_eq!(count(&store, "tasks").await, 1, "identical tasks became one");
        assert_eq!(count(&store, "plan_requests").await, 0);
        let inline: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM plans WHERE body != '' OR request != ''")
            .fetch_one(store.sqlite())
            .await
            .unwrap();
        assert_eq!(inline, 0);
        for k in 1..=2 {
            let row = store.plan_row(k).await.unwrap().unwrap();
            let read: Plan = serde_json::from_str(row.body.as_deref().unwrap()).unwrap();
            assert_eq!(read, plan("legacy", k as f64));
            assert_eq!(row.request, "{\"posted\":1}");
        }
        let odd = store.plan_row(3).await.unwrap().unwrap();
        assert_eq!(odd.body.as_deref(), Some("not json"));
        assert!(store.delete_plan(3).await.unwrap());
        let exported = store.export(true).await.unwrap();
        assert_eq!(exported.plans.unwrap().len(), 2);
    }
}
