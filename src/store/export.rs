//! The export document written while it is read: precedents and plans come from one read
//! transaction row by row and leave in chunks of JSON text, so an export costs a chunk of
//! memory whatever the size of the base ([`Store::export`] builds the whole document, for
//! callers that want it as values).

use super::admin::{ExportedPlan, PLAN_EXPORT_QUERY, PRECEDENT_COLUMNS, PrecedentRow, stored_from_row};
use super::backend::on_pool;
use super::{EXPORT_FORMAT, EXPORT_VERSION, Store, StoreError};
use futures_util::TryStreamExt;
use serde::Serialize;
use serde_json::value::RawValue;

/// Bytes gathered before a chunk is handed to the sink.
pub const EXPORT_CHUNK: usize = 64 * 1024;

/// Where an export document goes, a chunk at a time. An error ends the export (a reader
/// that has gone, a full disk) and is returned as [`StoreError::Export`].
pub trait ExportSink {
    fn send(&mut self, chunk: Vec<u8>) -> impl std::future::Future<Output = std::io::Result<()>> + Send;
}

/// What an export wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExportSummary {
    pub precedents: u64,
    pub plans: u64,
    pub bytes: u64,
}

/// A plan record as exported: the stored plan text goes out as it is (checked to be JSON,
/// never parsed into values).
#[derive(Serialize)]
struct PlanOut<'a> {
    kind: &'a str,
    domain: &'a str,
    problem: &'a str,
    created_at: &'a str,
    status: &'a str,
    length: i64,
    planning_ms: f64,
    reused: bool,
    body: &'a RawValue,
}

struct Chunks<'s, S> {
    sink: &'s mut S,
    buf: Vec<u8>,
    summary: ExportSummary,
}

impl<S: ExportSink + Send> Chunks<'_, S> {
    async fn put(&mut self, bytes: &[u8]) -> Result<(), StoreError> {
        self.buf.extend_from_slice(bytes);
        self.spill().await
    }

    async fn put_json(&mut self, v: &impl Serialize) -> Result<(), StoreError> {
        serde_json::to_writer(&mut self.buf, v).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        self.spill().await
    }

    /// Hands the buffer on once it holds a chunk.
    async fn spill(&mut self) -> Result<(), StoreError> {
        if self.buf.len() >= EXPORT_CHUNK {
            self.flush().await?;
        }
        Ok(())
    }

    async fn flush(&mut self) -> Result<(), StoreError> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = std::mem::replace(&mut self.buf, Vec::with_capacity(EXPORT_CHUNK + 4096));
        self.summary.bytes += chunk.len() as u64;
        self.sink.send(chunk).await.map_err(StoreError::Export)
    }
}

impl Store {
    /// Writes the export document (the form [`super::ExperienceDoc::parse`] reads) to `sink`:
    /// `{"format", "version", "exported_at", "precedents": […], "plans": […]}`, plans only
    /// when `with_plans`. Precedents and plans are of one moment (one read transaction).
    pub async fn export_to<S: ExportSink + Send>(
        &self,
        with_plans: bool,
        sink: &mut S,
    ) -> Result<ExportSummary, StoreError> {
        let now = format!("SELECT {}", self.dialect().now());
        let query = format!("SELECT {PRECEDENT_COLUMNS} FROM precedents ORDER BY id");
        let summary = on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_snapshot()).await?;
            let exported_at: String = sqlx::query_scalar(&now).fetch_one(&mut *tx).await?;
            let mut out = Chunks {
                sink,
                buf: Vec::with_capacity(EXPORT_CHUNK + 4096),
                summary: ExportSummary::default(),
            };
            let head = serde_json::json!({
                "format": EXPORT_FORMAT,
                "version": EXPORT_VERSION,
                "exported_at": exported_at,
            });
            let mut head = serde_json::to_vec(&head).map_err(|e| StoreError::Corrupt(e.to_string()))?;
            head.pop(); // the closing brace: the arrays follow
            out.put(&head).await?;
            out.put(b",\"precedents\":[").await?;
            {
                let mut rows = sqlx::query_as::<_, PrecedentRow>(&query).fetch(&mut *tx);
                while let Some(row) = rows.try_next().await? {
                    let p = stored_from_row(row)?;
                    if out.summary.precedents > 0 {
                        out.put(b",").await?;
                    }
                    out.put_json(&p.to_json()).await?;
                    out.summary.precedents += 1;
                }
            }
            out.put(b"]").await?;
            if with_plans {
                out.put(b",\"plans\":[").await?;
                let mut rows = sqlx::query_as::<_, ExportedPlan>(PLAN_EXPORT_QUERY).fetch(&mut *tx);
                while let Some(plan) = rows.try_next().await? {
                    let body = plan.body()?;
                    let body: &RawValue = serde_json::from_str(&body)
                        .map_err(|e| StoreError::Corrupt(format!("plan of {}: {e}", plan.problem)))?;
                    if out.summary.plans > 0 {
                        out.put(b",").await?;
                    }
                    out.put_json(&PlanOut {
                        kind: &plan.kind,
                        domain: &plan.domain,
                        problem: &plan.problem,
                        created_at: &plan.created_at,
                        status: &plan.status,
                        length: plan.length,
                        planning_ms: plan.planning_ms,
                        reused: plan.reused,
                        body,
                    })
                    .await?;
                    out.summary.plans += 1;
                }
                drop(rows);
                out.put(b"]").await?;
            }
            out.put(b"}").await?;
            out.flush().await?;
            tx.commit().await?;
            out.summary
        });
        Ok(summary)
    }
}

/// A sink that gathers the whole document (tests, small bases).
impl ExportSink for Vec<u8> {
    async fn send(&mut self, chunk: Vec<u8>) -> std::io::Result<()> {
        self.extend_from_slice(&chunk);
        Ok(())
    }
}
