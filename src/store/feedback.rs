//! Reports on how plans went, and the interactions they record (migration 0011).

use super::backend::{on_pool, text_in};
use super::{Store, StoreError};
use crate::engine::coalition::select::Outcome;
use crate::feedback::{Report, Verdict};
use serde::Serialize;

/// Interactions read per planning call: the latest this many of a domain.
const INTERACTIONS_READ: i64 = 10_000;

/// A report as stored (documented as the API's `FeedbackRecord`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FeedbackRow {
    pub id: i64,
    pub plan_id: i64,
    pub created_at: String,
    #[serde(flatten)]
    pub report: Report,
    /// What it records of each agent's actions.
    pub interactions: Vec<InteractionRow>,
}

/// How an agent fared at an action.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
#[schema(as = Interaction)]
pub struct InteractionRow {
    pub agent: String,
    pub action: String,
    /// The step as it was done, without its agent (`stack c b`).
    pub what: String,
    pub success: bool,
}

impl Store {
    /// Keeps a report on plan `plan_id` (of domain `domain`) and its interactions in one
    /// immediate transaction; `None` when there is no such plan.
    pub async fn add_feedback(
        &self,
        plan_id: i64,
        domain: &str,
        report: &Report,
        interactions: &[Outcome],
    ) -> Result<Option<FeedbackRow>, StoreError> {
        let insert = format!(
            "INSERT INTO feedback (plan_id, outcome, step, agent, note, created_at)
             VALUES ($1, $2, $3, $4, $5, {}) RETURNING id, created_at",
            self.dialect().now()
        );
        let (id, created_at): (i64, String) = on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM plans WHERE id = $1")
                .bind(plan_id)
                .fetch_optional(&mut *tx)
                .await?;
            if exists.is_none() {
                return Ok(None);
            }
            let row: (i64, String) = sqlx::query_as(&insert)
                .bind(plan_id)
                .bind(match report.outcome {
                    Verdict::Success => "success",
                    Verdict::Failure => "failure",
                })
                .bind(report.step.map(|s| s as i64))
                .bind(report.agent.as_deref().map(|a| text_in(d, a)))
                .bind(report.note.as_deref().map(|n| text_in(d, n)))
                .fetch_one(&mut *tx)
                .await?;
            for o in interactions {
                sqlx::query(
                    "INSERT INTO interactions (feedback_id, domain, agent, action, what, success)
                     VALUES ($1, $2, $3, $4, $5, $6)",
                )
                .bind(row.0)
                .bind(text_in(d, domain))
                .bind(text_in(d, &o.agent))
                .bind(text_in(d, &o.action))
                .bind(text_in(d, &o.what))
                .bind(o.success)
                .execute(&mut *tx)
                .await?;
            }
            tx.commit().await?;
            row
        });
        Ok(Some(FeedbackRow {
            id,
            plan_id,
            created_at,
            report: report.clone(),
            interactions: interactions
                .iter()
                .map(|o| InteractionRow {
                    agent: o.agent.clone(),
                    action: o.action.clone(),
                    what: o.what.clone(),
                    success: o.success,
                })
                .collect(),
        }))
    }

    /// The interactions recorded in plans of `domain`, oldest first (the latest
    /// [`INTERACTIONS_READ`]).
    pub async fn interactions(&self, domain: &str) -> Result<Vec<Outcome>, StoreError> {
        let rows: Vec<(String, String, String, bool)> = on_pool!(&self.pool, |pool, d| sqlx::query_as(
            "SELECT agent, action, what, success FROM (
                 SELECT id, agent, action, what, success FROM interactions
                 WHERE domain = $1 ORDER BY id DESC LIMIT $2) AS latest
             ORDER BY id",
        )
        .bind(text_in(d, domain))
        .bind(INTERACTIONS_READ)
        .fetch_all(pool)
        .await?);
        Ok(rows
            .into_iter()
            .map(|(agent, action, what, success)| Outcome {
                agent,
                action,
                success,
                what,
            })
            .collect())
    }
}
