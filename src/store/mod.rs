//! The experience base in SQLite (sqlx): tasks, plans and precedents, shared by every client
//! of one file. WAL journal, a busy timeout, foreign keys, and writes in immediate
//! transactions, so concurrent writers wait instead of failing with "database is locked".

use crate::engine::experience::{KnownId, Precedent, precedent_id};
use crate::engine::plan::Plan;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::str::FromStr;
use std::time::{Duration, Instant};

mod admin;
mod bulk;
pub use admin::{
    EXPORT_FORMAT, EXPORT_VERSION, ExperienceDoc, FormatError, ImportReport, ListQuery, PlanRecord, PlanUse,
    PrecedentDetail, PrecedentPage, PrecedentSummary, PruneOptions, PruneReport, StoredPrecedent,
};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("experience base {url}: {source}")]
    Open { url: String, source: sqlx::Error },
    #[error("experience base: {0}")]
    Sql(#[from] sqlx::Error),
    #[error("experience base: migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("experience base: a stored precedent is malformed: {0}")]
    Corrupt(String),
}

pub const DEFAULT_URL: &str = "sqlite://hiermap.db";

/// How long a client waits for another's lock before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Clone)]
pub struct Store {
    pool: SqlitePool,
    /// Decoded precedents by id. A precedent's id is the hash of its structure, so an entry
    /// can never go stale; only the counters change, and planning does not read them.
    cache: std::sync::Arc<std::sync::Mutex<rustc_hash::FxHashMap<String, Precedent>>>,
}

/// Most decoded precedents kept in memory (the cache is emptied when it would grow past).
const CACHE_LIMIT: usize = 4096;

impl Store {
    /// Opens (creating if missing) the database at `url` and applies the migrations.
    pub async fn open(url: &str) -> Result<Self, StoreError> {
        let opts = SqliteConnectOptions::from_str(url)
            .map_err(|source| StoreError::Open {
                url: url.to_string(),
                source,
            })?
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .busy_timeout(BUSY_TIMEOUT)
            .foreign_keys(true);
        // Switching a file not yet in WAL mode (a new one) to WAL promotes a read transaction
        // to write the header, and SQLite answers a contended promotion with SQLITE_BUSY at
        // once, without the busy handler (it could deadlock): clients creating the file
        // together can fail to connect. The switch is a no-op once the file is in WAL mode, so
        // connecting is retried on SQLITE_BUSY, within the busy timeout.
        let started = Instant::now();
        let pool = loop {
            match SqlitePoolOptions::new()
                .max_connections(4)
                .connect_with(opts.clone())
                .await
            {
                Err(sqlx::Error::Database(e))
                    if e.code()
                        .and_then(|c| c.parse::<i32>().ok())
                        .is_some_and(|c| c & 0xff == 5)
                        && started.elapsed() < BUSY_TIMEOUT =>
                {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                r => {
                    break r.map_err(|source| StoreError::Open {
                        url: url.to_string(),
                        source,
                    })?;
                }
            }
        };
        let migrator = sqlx::migrate!("./migrations");
        // sqlx's SQLite migrator takes no lock: clients opening a fresh file at once all find
        // the migration pending, and all but the first fail on `_sqlx_migrations`' primary key
        // (or on a stale snapshot). A failed run is retried inside an immediate transaction,
        // which holds the write lock from the check to the commit (waiting out the busy
        // timeout for the other migrator), so it finds the migration applied, or applies it
        // alone; a genuine error recurs and is returned.
        if migrator.run(&pool).await.is_err() {
            let mut tx = pool.begin_with("BEGIN IMMEDIATE").await?;
            migrator.run(&mut *tx).await?;
            tx.commit().await?;
        }
        let store = Store {
            pool,
            cache: Default::default(),
        };
        store.key_unkeyed().await?;
        Ok(store)
    }

    /// Gives precedents stored before goal keys existed (or imported without one) their key.
    async fn key_unkeyed(&self) -> Result<(), StoreError> {
        let rows = sqlx::query(
            "SELECT id, domain, roles, conditions, effects, columns, label, words FROM precedents WHERE goal_key = ''",
        )
        .fetch_all(&self.pool)
        .await?;
        for r in &rows {
            let id: String = r.try_get("id")?;
            let p = precedent_of_row(r, &r.try_get::<String, _>("domain")?)?;
            sqlx::query("UPDATE precedents SET goal_key = ?1 WHERE id = ?2")
                .bind(p.goal_key())
                .bind(id)
                .execute(&self.pool)
                .await?;
        }
        Ok(())
    }

    /// Precedents of a domain whose effects have the shape `goal_key` (the task's goal
    /// shape), most used first: an indexed lookup, whatever the size of the base.
    pub async fn precedents_with_goal(
        &self,
        domain: &str,
        goal_key: &str,
        limit: u32,
    ) -> Result<Vec<Precedent>, StoreError> {
        let rows = sqlx::query(
            "SELECT roles, conditions, effects, columns, label, words FROM precedents
             WHERE domain = ?1 AND goal_key = ?2 ORDER BY used DESC, saved DESC, id LIMIT ?3",
        )
        .bind(domain)
        .bind(goal_key)
        .bind(limit as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(|r| precedent_of_row(r, domain)).collect()
    }

    /// The candidates for a task: whole plans of its goal's shape, then parts of plans whose
    /// effects name only predicates in `goal_keys` (each kind most used first, at most
    /// `limit` of each). One indexed query for their ids; the structure of those not decoded
    /// before is read in a second.
    pub async fn candidates(
        &self,
        domain: &str,
        goal_key: &str,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<Precedent>, StoreError> {
        let ids: Vec<String> = sqlx::query_scalar(
            "SELECT id FROM (SELECT id FROM precedents WHERE domain = ?1 AND goal_key = ?2 AND label = ''
                             ORDER BY used DESC, saved DESC, id LIMIT ?4)
             UNION ALL
             SELECT id FROM (SELECT p.id FROM precedents p
                             WHERE p.domain = ?1 AND p.label != ''
                               AND NOT EXISTS (SELECT 1 FROM precedent_keys k WHERE k.precedent_id = p.id
                                               AND k.key NOT IN (SELECT value FROM json_each(?3)))
                             ORDER BY p.used DESC LIMIT ?4)",
        )
        .bind(domain)
        .bind(goal_key)
        .bind(serde_json::to_string(goal_keys).expect("keys serialise"))
        .bind(limit as i64)
        .fetch_all(&self.pool)
        .await?;
        let missing: Vec<&String> = {
            let cache = self.cache.lock().expect("cache lock");
            ids.iter().filter(|id| !cache.contains_key(*id)).collect()
        };
        if !missing.is_empty() {
            let rows = sqlx::query(
                "SELECT id, roles, conditions, effects, columns, label, words FROM precedents
                 WHERE id IN (SELECT value FROM json_each(?1))",
            )
            .bind(serde_json::to_string(&missing).expect("ids serialise"))
            .fetch_all(&self.pool)
            .await?;
            let decoded: Vec<(String, Precedent)> = rows
                .iter()
                .map(|r| Ok((r.try_get::<String, _>("id")?, precedent_of_row(r, domain)?)))
                .collect::<Result<_, StoreError>>()?;
            let mut cache = self.cache.lock().expect("cache lock");
            if cache.len() + decoded.len() > CACHE_LIMIT {
                cache.clear();
            }
            cache.extend(decoded);
        }
        let cache = self.cache.lock().expect("cache lock");
        // A precedent deleted between the two queries is simply not offered.
        Ok(ids.iter().filter_map(|id| cache.get(id).cloned()).collect())
    }

    /// Precedents of parts of plans in a domain whose effects name only predicates in
    /// `goal_keys`, most used first.
    pub async fn parts_for(
        &self,
        domain: &str,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<Precedent>, StoreError> {
        let rows = sqlx::query(
            "SELECT p.roles, p.conditions, p.effects, p.columns, p.label, p.words FROM precedents p
             WHERE p.domain = ?1 AND p.label != ''
               AND NOT EXISTS (SELECT 1 FROM precedent_keys k WHERE k.precedent_id = p.id
                               AND k.key NOT IN (SELECT value FROM json_each(?2)))
             ORDER BY p.used DESC LIMIT ?3",
        )
        .bind(domain)
        .bind(serde_json::to_string(goal_keys).expect("keys serialise"))
        .bind(limit as i64)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(|r| precedent_of_row(r, domain)).collect()
    }

    /// Saves a planned task, its plan and (if any) its precedent in one immediate
    /// transaction; a precedent already stored has its counter raised instead.
    pub async fn save(&self, kind: &str, plan: &Plan, precedent: Option<&Precedent>) -> Result<(), StoreError> {
        self.save_all(kind, plan, &precedent.into_iter().cloned().collect::<Vec<_>>())
            .await
    }

    /// Saves a planned task, its plan and the precedents it leaves (the whole plan's and its
    /// parts') in one immediate transaction; each precedent already stored has its counter
    /// raised instead.
    pub async fn save_all(&self, kind: &str, plan: &Plan, precedents: &[Precedent]) -> Result<(), StoreError> {
        // A transaction object rolls back if it is dropped (an error, a cancelled future),
        // so a connection never returns to the pool inside an open transaction.
        let mut conn = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let result = async {
            let task_id: i64 = sqlx::query_scalar("INSERT INTO tasks (kind, domain, problem) VALUES (?1, ?2, ?3) RETURNING id")
                .bind(kind)
                .bind(&plan.domain)
                .bind(&plan.problem)
                .fetch_one(&mut *conn)
                .await?;
            sqlx::query("INSERT INTO plans (task_id, status, length, planning_ms, reused, body) VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
                .bind(task_id)
                .bind(serde_json::to_value(plan.status).expect("status serialises").as_str().unwrap_or("").to_string())
                .bind(plan.steps.len() as i64)
                .bind(plan.stats.planning_ms)
                .bind(plan.stats.reused)
                .bind(serde_json::to_string(plan).expect("plan serialises"))
                .execute(&mut *conn)
                .await?;
            for id in &plan.stats.precedents_used {
                sqlx::query("UPDATE precedents SET used = used + 1 WHERE id = ?1").bind(id).execute(&mut *conn).await?;
            }
            for p in precedents {
                insert_precedent(&mut conn, p).await?;
            }
            Ok::<(), sqlx::Error>(())
        }
        .await;
        match result {
            Ok(()) => Ok(conn.commit().await?),
            Err(e) => {
                conn.rollback().await?;
                Err(e.into())
            }
        }
    }

    /// Number of stored precedents.
    pub async fn precedent_count(&self) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar("SELECT COUNT(*) FROM precedents")
            .fetch_one(&self.pool)
            .await?)
    }
}

/// Writes a precedent's row (or raises `saved` of the one already there) and its retrieval
/// keys; returns `saved` after the write (1: it is new).
pub(crate) async fn insert_precedent(conn: &mut sqlx::SqliteConnection, p: &Precedent) -> Result<i64, sqlx::Error> {
    let id = precedent_id(p);
    let j = |v: &dyn erased::Json| v.json();
    let saved: i64 = sqlx::query_scalar(
        "INSERT INTO precedents (id, domain, roles, conditions, effects, columns, goal_key, label, words)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)
         ON CONFLICT(id) DO UPDATE SET saved = saved + 1
         RETURNING saved",
    )
    .bind(&id)
    .bind(&p.domain)
    .bind(j(&p.roles))
    .bind(j(&p.conditions))
    .bind(j(&p.effects))
    .bind(j(&p.columns))
    .bind(p.goal_key())
    .bind(&p.label)
    .bind(p.words.as_ref().map(|w| j(w)).unwrap_or_default())
    .fetch_one(&mut *conn)
    .await?;
    for key in p.keys() {
        sqlx::query("INSERT OR IGNORE INTO precedent_keys (precedent_id, domain, key) VALUES (?1, ?2, ?3)")
            .bind(&id)
            .bind(&p.domain)
            .bind(key)
            .execute(&mut *conn)
            .await?;
    }
    Ok(saved)
}

/// A precedent from a row holding its structural columns.
fn precedent_of_row(r: &sqlx::sqlite::SqliteRow, domain: &str) -> Result<Precedent, StoreError> {
    fn col<T: serde::de::DeserializeOwned>(r: &sqlx::sqlite::SqliteRow, name: &str) -> Result<T, StoreError> {
        let text: String = r.try_get(name)?;
        serde_json::from_str(&text).map_err(|e| StoreError::Corrupt(format!("{name}: {e}")))
    }
    Ok(Precedent {
        domain: domain.to_string(),
        roles: col(r, "roles")?,
        conditions: col(r, "conditions")?,
        effects: col(r, "effects")?,
        columns: col(r, "columns")?,
        label: r.try_get("label")?,
        words: {
            let text: String = r.try_get("words")?;
            if text.is_empty() {
                None
            } else {
                Some(serde_json::from_str(&text).map_err(|e| StoreError::Corrupt(format!("words: {e}")))?)
            }
        },
        // Rows are keyed by the structure's id (saves and imports compute it), so a replay
        // can report it without hashing the structure again.
        known_id: r.try_get::<String, _>("id").map(KnownId::new).unwrap_or_default(),
    })
}

mod erased {
    /// Any serialisable value as JSON text (for the structural columns).
    pub trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).expect("serialisable")
        }
    }
}
