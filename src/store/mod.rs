//! The experience base in SQLite (sqlx): tasks, plans and precedents, shared by every client
//! of one file. WAL journal, a busy timeout, foreign keys, and writes in immediate
//! transactions, so concurrent writers wait instead of failing with "database is locked".

use crate::engine::experience::{KnownId, Precedent, precedent_id};
use crate::engine::plan::Plan;
use backend::{on_conn, on_pool};
use contents::{PlanHalves, Text};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::str::FromStr;
use std::time::{Duration, Instant};

/// `sqlx` reading of a text column as `$t`, through `$t::parse`: a name the program does not
/// know is a fault of the file, said as such (not read as some other value).
macro_rules! text_column {
    ($t:ty, $what:literal) => {
        text_column!(@ $t, $what, sqlx::Sqlite);
        text_column!(@ $t, $what, sqlx::Postgres);
    };
    (@ $t:ty, $what:literal, $db:ty) => {
        impl sqlx::Type<$db> for $t {
            fn type_info() -> <$db as sqlx::Database>::TypeInfo {
                <str as sqlx::Type<$db>>::type_info()
            }

            fn compatible(ty: &<$db as sqlx::Database>::TypeInfo) -> bool {
                <str as sqlx::Type<$db>>::compatible(ty)
            }
        }

        impl<'r> sqlx::Decode<'r, $db> for $t {
            fn decode(value: <$db as sqlx::Database>::ValueRef<'r>) -> Result<Self, sqlx::error::BoxDynError> {
                let s = <&str as sqlx::Decode<$db>>::decode(value)?;
                <$t>::parse(s).ok_or_else(|| format!(concat!("unknown ", $what, " \"{}\""), s).into())
            }
        }
    };
}

mod admin;
pub(crate) mod backend;
mod bulk;
mod contents;
mod export;
mod feedback;
mod kind;
mod pg_writer;
mod plans;
pub mod postgres;
mod retention;
mod retrieval;
mod stats;
mod status;
mod writer;
pub use export::{EXPORT_CHUNK, ExportSink, ExportSummary};
pub use feedback::{FeedbackRow, InteractionRow};
pub use kind::PlanKind;
pub use plans::{Finished, NewPlan, PlanFilter, PlanRow, PlanSummaryRow};
pub use retention::Retention;
pub use retrieval::Wanted;
pub use status::Status;
pub use writer::{PlanRef, PlanSlot};

/// The current time as stored (UTC, ISO 8601 with milliseconds).
pub(crate) const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";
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
    #[error("experience base: {0}")]
    Sqlite(#[from] rusqlite::Error),
    /// The sink of a streamed export failed (its reader left, its disk is full).
    #[error("experience base: writing the export: {0}")]
    Export(std::io::Error),
    /// A base this version cannot serve yet.
    #[error("experience base {url}: {why}")]
    Unsupported { url: String, why: String },
    /// The store was closed (the server is stopping).
    #[error("experience base: closed")]
    Closed,
    #[error("experience base: cannot start the writer thread: {0}")]
    Thread(#[from] std::io::Error),
    /// The file is not (or not a version of) a hiermap base: refused before anything in it
    /// was written.
    #[error("{path} is not a hiermap experience base ({why}); it was left unchanged")]
    Foreign { path: String, why: String },
}

pub const DEFAULT_URL: &str = "sqlite://hiermap.db";

/// Refuses what names no base this program opens (said with the URL, its password hidden).
pub fn check_url(url: &str) -> Result<(), String> {
    if url.starts_with("sqlite:") || postgres::is_postgres(url) {
        Ok(())
    } else {
        Err(format!(
            "{}: expected a SQLite URL such as sqlite://hiermap.db or a PostgreSQL one such as postgres://USER@HOST/DB",
            postgres::hide_password(url)
        ))
    }
}

/// The file a base's `url` names when that file does not exist (`None`: it exists, or the
/// base is in memory), so that a caller can refuse a missing base rather than create an
/// empty one by mistake.
pub fn missing_file(url: &str) -> Result<Option<std::path::PathBuf>, StoreError> {
    // A PostgreSQL database is never created by opening it: a missing one fails to connect.
    if postgres::is_postgres(url) {
        return Ok(None);
    }
    let opts = SqliteConnectOptions::from_str(url).map_err(|source| StoreError::Open {
        url: url.to_string(),
        source,
    })?;
    let file = opts.get_filename();
    Ok((!in_memory(url) && !file.exists()).then(|| file.to_path_buf()))
}

/// Whether `url` names an in-memory base (sqlx's `sqlite::memory:` or `mode=memory`).
fn in_memory(url: &str) -> bool {
    url.contains(":memory:") || url.contains("mode=memory")
}

/// How long a client waits for another's lock before failing.
const BUSY_TIMEOUT: Duration = Duration::from_secs(30);

#[derive(Clone)]
pub struct Store {
    pool: backend::Pool,
    /// The read side: retrieval's connections and decoded precedents.
    retrieval: std::sync::Arc<retrieval::Retrieval>,
    /// The writer of plan rows (a thread owning a connection for SQLite, a task for
    /// PostgreSQL; see `writer` and `pg_writer`).
    writer: tokio::sync::mpsc::UnboundedSender<writer::Op>,
    /// Set when plans were deleted since the last sweep of texts (and at open, when it is not
    /// known): [`Store::retain`] sweeps only then.
    orphans: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Store {
    /// Opens the base at `url`: a SQLite file (created if missing) or a PostgreSQL database
    /// (`postgres://…`, which must exist; its schema is built if it is empty), and applies
    /// the migrations.
    pub async fn open(url: &str) -> Result<Self, StoreError> {
        if postgres::is_postgres(url) {
            return Self::open_postgres(url, &[]).await;
        }
        let opts = SqliteConnectOptions::from_str(url).map_err(|source| StoreError::Open {
            url: url.to_string(),
            source,
        })?;
        let migrator = sqlx::migrate!("./migrations/sqlite");
        let in_memory = in_memory(url);
        if !in_memory {
            refuse_foreign(opts.get_filename(), &migrator)?;
        }
        let opts = opts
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
        let writer = writer::spawn(
            writer::connect(&opts, in_memory)?,
            if in_memory {
                None
            } else {
                Some(writer::connect(&opts, false)?)
            },
        )?;
        let store = Store {
            pool: backend::Pool::Sqlite(pool.clone()),
            retrieval: std::sync::Arc::new(retrieval::Retrieval::sqlite(&opts, in_memory)),
            writer,
            orphans: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true)),
        };
        store.key_unkeyed().await?;
        contents::move_inline(&pool).await?;
        Ok(store)
    }

    /// [`Store::open`] of a PostgreSQL database, with more connection settings `options`
    /// (such as a `search_path`).
    pub async fn open_postgres(url: &str, options: &[(&str, &str)]) -> Result<Self, StoreError> {
        let pool = postgres::connect_and_migrate(url, options).await?;
        let store = Store {
            pool: backend::Pool::Postgres(pool.clone()),
            retrieval: std::sync::Arc::new(retrieval::Retrieval::postgres(&pool)),
            writer: pg_writer::spawn(pool),
            orphans: std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true)),
        };
        store.key_unkeyed().await?;
        Ok(store)
    }

    /// Which SQL the base speaks.
    pub(crate) fn dialect(&self) -> backend::Dialect {
        self.pool.dialect()
    }

    /// The SQLite pool (the store's own tests look at rows through it).
    #[cfg(test)]
    pub(crate) fn sqlite(&self) -> &sqlx::SqlitePool {
        match &self.pool {
            backend::Pool::Sqlite(p) => p,
            backend::Pool::Postgres(_) => panic!("a SQLite base was expected"),
        }
    }

    /// Gives precedents stored before goal or start keys existed (or imported without one)
    /// their keys.
    async fn key_unkeyed(&self) -> Result<(), StoreError> {
        on_pool!(&self.pool, |pool, d| {
            let rows: Vec<admin::PrecedentRow> = sqlx::query_as(&format!(
                "SELECT {} FROM precedents WHERE goal_key = '' OR start_key = ''",
                admin::PRECEDENT_COLUMNS
            ))
            .fetch_all(pool)
            .await?;
            for row in rows {
                let (id, domain) = (row.0.clone(), row.1.clone());
                let p = precedent_of(&domain, KnownId::new(id.clone()), &|name| {
                    Ok(match name {
                        "roles" => row.2.clone(),
                        "conditions" => row.3.clone(),
                        "effects" => row.4.clone(),
                        "columns" => row.5.clone(),
                        "label" => row.9.clone(),
                        "words" => row.10.clone(),
                        other => return Err(StoreError::Corrupt(format!("no column {other}"))),
                    })
                })?;
                sqlx::query("UPDATE precedents SET goal_key = $1, start_key = $2 WHERE id = $3")
                    .bind(p.goal_key())
                    .bind(p.start_key())
                    .bind(id)
                    .execute(pool)
                    .await?;
            }
            Ok(())
        })
    }

    /// Saves a planned task, its plan and (if any) its precedent in one immediate
    /// transaction; a precedent already stored has its counter raised instead.
    pub async fn save(&self, kind: &str, plan: &Plan, precedent: Option<&Precedent>) -> Result<(), StoreError> {
        self.save_all(kind, plan, &precedent.into_iter().cloned().collect::<Vec<_>>())
            .await
            .map(|_| ())
    }

    /// Saves a planned task, its plan and the precedents it leaves (the whole plan's and its
    /// parts') in one immediate transaction; each precedent already stored has its counter
    /// raised instead.
    /// Returns the plan's id.
    pub async fn save_all(&self, kind: &str, plan: &Plan, precedents: &[Precedent]) -> Result<i64, StoreError> {
        let (domain, problem) = (Text::new(plan.domain.clone()), Text::new(plan.problem.clone()));
        let halves = PlanHalves::of(plan);
        let status = serde_json::to_value(plan.status).expect("status serialises");
        let (now, (body, no_body)) = (self.dialect().now(), self.dialect().legacy_body());
        let insert = format!(
            "INSERT INTO plans (task_id, status, length, planning_ms, reused, body_hash, stats, kind, name, created_at, finished_at{body})
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, {now}, {now}{no_body}) RETURNING id"
        );
        // A conflict with another server's transaction (PostgreSQL) is made again.
        let mut tries = 0;
        let id = loop {
            let attempt = on_pool!(&self.pool, |pool, d| async {
                // A transaction object rolls back if it is dropped (an error, a cancelled future),
                // so a connection never returns to the pool inside an open transaction.
                let mut conn = pool.begin_with(d.begin_write()).await?;
                for t in [&domain, &problem, &halves.body] {
                    contents::put((&mut *conn).into(), t).await?;
                }
                let task_id = contents::task_id((&mut *conn).into(), kind, &domain, &problem).await?;
                let plan_id: i64 = sqlx::query_scalar(&insert)
                    .bind(task_id)
                    .bind(status.as_str().unwrap_or("").to_string())
                    .bind(plan.steps.len() as i64)
                    .bind(plan.stats.planning_ms)
                    .bind(plan.stats.reused)
                    .bind(&halves.body.hash)
                    .bind(&halves.stats)
                    .bind(kind)
                    .bind(&plan.problem)
                    .fetch_one(&mut *conn)
                    .await?;
                for id in &plan.stats.precedents_used {
                    sqlx::query(BUMP_USED_SQL).bind(id).execute(&mut *conn).await?;
                }
                for p in precedents {
                    insert_precedent((&mut *conn).into(), p).await?;
                }
                conn.commit().await?;
                Ok::<i64, sqlx::Error>(plan_id)
            }
            .await);
            match attempt {
                Err(e) if backend::is_retryable(&e) && tries < backend::RETRIES => tries += 1,
                r => break r?,
            }
        };
        self.remember_made(precedents);
        Ok(id)
    }

    /// Number of stored precedents.
    pub async fn precedent_count(&self) -> Result<i64, StoreError> {
        Ok(on_pool!(&self.pool, |p, d| sqlx::query_scalar(
            "SELECT COUNT(*) FROM precedents"
        )
        .fetch_one(p)
        .await?))
    }
}

/// Refuses a file that holds something other than a hiermap base, before the first write
/// (connecting switches the file to WAL mode, migrating adds tables): a file that is not
/// SQLite, one with tables but no migration record, or one whose migration record is not
/// this program's (another version's migration, or another program's). A missing or empty
/// file is a new base. Read through a read-only connection, which writes nothing.
fn refuse_foreign(path: &std::path::Path, migrator: &sqlx::migrate::Migrator) -> Result<(), StoreError> {
    use rusqlite::OpenFlags;
    let size = match std::fs::metadata(path) {
        Ok(m) => m.len(),
        Err(_) => return Ok(()),
    };
    if size == 0 {
        return Ok(());
    }
    let foreign = |why: String| StoreError::Foreign {
        path: path.display().to_string(),
        why,
    };
    let conn =
        rusqlite::Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(|e| foreign(format!("it cannot be opened as SQLite: {e}")))?;
    let tables: Vec<String> = conn
        .prepare("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")
        .and_then(|mut st| st.query_map([], |r| r.get::<_, String>(0))?.collect())
        .map_err(|e| foreign(format!("it is not an SQLite database: {e}")))?;
    if tables.is_empty() {
        return Ok(());
    }
    if !tables.iter().any(|t| t == "_sqlx_migrations") {
        let mut shown: Vec<&str> = tables.iter().take(5).map(String::as_str).collect();
        if tables.len() > 5 {
            shown.push("…");
        }
        return Err(foreign(format!(
            "it has tables ({}) but no hiermap migration record",
            shown.join(", ")
        )));
    }
    let applied: Vec<(i64, Vec<u8>)> = conn
        .prepare("SELECT version, checksum FROM _sqlx_migrations ORDER BY version")
        .and_then(|mut st| st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?.collect())
        .map_err(|e| foreign(format!("its migration record cannot be read: {e}")))?;
    for (version, checksum) in applied {
        match migrator.iter().find(|m| m.version == version) {
            Some(m) if *m.checksum == *checksum => {}
            Some(_) => return Err(foreign(format!("its migration {version} is not this program's"))),
            None => {
                return Err(foreign(format!(
                    "it was migrated to version {version}, which this program does not know (a newer hiermap, or another program)"
                )));
            }
        }
    }
    Ok(())
}

/// A precedent's row (or `saved` raised of the one already there), giving `saved`.
const INSERT_PRECEDENT_SQL: &str = "INSERT INTO precedents (id, domain, roles, conditions, effects, columns, goal_key, label, words, keyset, start_key)
     VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)
     ON CONFLICT(id) DO UPDATE SET saved = precedents.saved + 1
     RETURNING saved";
/// A retrieval key of a precedent: (id, domain, key).
const INSERT_KEY_SQL: &str =
    "INSERT INTO precedent_keys (precedent_id, domain, key) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING";
/// A key set among a domain's part key sets: (domain, keyset).
const INSERT_KEYSET_SQL: &str = "INSERT INTO part_keysets (domain, keyset) VALUES ($1, $2) ON CONFLICT DO NOTHING";
/// One more use of the precedent $1 (never past the largest integer).
pub(crate) const BUMP_USED_SQL: &str =
    "UPDATE precedents SET used = used + 1 WHERE id = $1 AND used < 9223372036854775807";
/// The precedent $2 among those plan $1 left.
pub(crate) const INSERT_ORIGIN_SQL: &str =
    "INSERT INTO precedent_origins (plan_id, precedent_id) VALUES ($1, $2) ON CONFLICT DO NOTHING";

/// Writes a precedent's row (or raises `saved` of the one already there) and its retrieval
/// keys; returns `saved` after the write (1: it is new).
pub(crate) async fn insert_precedent(conn: backend::Conn<'_>, p: &Precedent) -> Result<i64, sqlx::Error> {
    let id = precedent_id(p);
    let j = |v: &dyn erased::Json| v.json();
    on_conn!(conn, |c, d| {
        let (goal_key, start_key) = (p.goal_key(), p.start_key());
        let saved: i64 = sqlx::query_scalar(INSERT_PRECEDENT_SQL)
            .bind(&id)
            .bind(backend::text_in(d, &p.domain))
            .bind(j(&p.roles))
            .bind(j(&p.conditions))
            .bind(j(&p.effects))
            .bind(j(&p.columns))
            .bind(backend::text_in(d, &goal_key))
            .bind(backend::text_in(d, &p.label))
            .bind(p.words.as_ref().map(|w| j(w)).unwrap_or_default())
            .bind(j(&p.keys()))
            .bind(backend::text_in(d, &start_key))
            .fetch_one(&mut *c)
            .await?;
        index_keys(c.into(), &id, p).await?;
        Ok(saved)
    })
}

/// Writes the retrieval keys of the precedent `id` (whose row holds its key set), and its key
/// set among its domain's part key sets if it is a part.
pub(crate) async fn index_keys(conn: backend::Conn<'_>, id: &str, p: &Precedent) -> Result<(), sqlx::Error> {
    let keys = p.keys();
    on_conn!(conn, |c, d| {
        for key in &keys {
            sqlx::query(INSERT_KEY_SQL)
                .bind(id)
                .bind(backend::text_in(d, &p.domain))
                .bind(backend::text_in(d, key))
                .execute(&mut *c)
                .await?;
        }
        if p.is_part() {
            sqlx::query(INSERT_KEYSET_SQL)
                .bind(backend::text_in(d, &p.domain))
                .bind(serde_json::to_string(&keys).expect("keys serialise"))
                .execute(&mut *c)
                .await?;
        }
        Ok(())
    })
}

/// A decoded precedent for replay, or `None` (logged) when its row does not decode or fails
/// [`Precedent::check`]: a row anyone could have edited is skipped, never replayed, and the
/// task plans on without it.
pub(crate) fn usable(decoded: Result<Precedent, StoreError>) -> Option<Precedent> {
    match decoded {
        Ok(p) => Some(p),
        Err(StoreError::Corrupt(why)) => {
            tracing::warn!("a stored precedent is skipped: {why}");
            None
        }
        Err(e) => {
            tracing::warn!("a stored precedent is skipped: {e}");
            None
        }
    }
}

/// A precedent of `domain` from its structural columns as stored (JSON text), which `col`
/// reads by name.
fn precedent_of(
    domain: &str,
    known_id: KnownId,
    col: &dyn Fn(&str) -> Result<String, StoreError>,
) -> Result<Precedent, StoreError> {
    fn json<T: serde::de::DeserializeOwned>(text: &str, name: &str) -> Result<T, StoreError> {
        serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("{name}: {e}")))
    }
    type Col<'a> = &'a dyn Fn(&str) -> Result<String, StoreError>;
    fn field<T: serde::de::DeserializeOwned>(col: Col, name: &str) -> Result<T, StoreError> {
        json(&col(name)?, name)
    }
    let p = Precedent {
        domain: domain.to_string(),
        roles: field(col, "roles")?,
        conditions: field(col, "conditions")?,
        effects: field(col, "effects")?,
        columns: field(col, "columns")?,
        label: col("label")?,
        words: {
            let text = col("words")?;
            if text.is_empty() {
                None
            } else {
                Some(json(&text, "words")?)
            }
        },
        known_id,
    };
    // As untrusted as an imported one: the same check before anything replays it.
    p.check()
        .map_err(|f| StoreError::Corrupt(format!("precedent {}: {f}", precedent_id(&p))))?;
    Ok(p)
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

/// Precedents and plans for the store's tests.
#[cfg(test)]
pub(crate) mod fixture {
    /// Runs `test` on each base [`bases`] gives, one after the other.
    pub async fn on_every_base<F: std::future::Future<Output = ()>>(name: &str, test: impl Fn(String) -> F) {
        let dir = tempfile::tempdir().unwrap();
        for url in bases(&dir, name).await {
            test(url).await;
        }
    }

    /// Runs `test` on a store opened on each base [`bases`] gives (and the base's URL, for a
    /// test that opens it again).
    pub async fn on_every_store<F: std::future::Future<Output = ()>>(
        name: &str,
        test: impl Fn(super::Store, String) -> F,
    ) {
        let test = &test;
        on_every_base(name, move |url| async move {
            let store = super::Store::open(&url).await.unwrap();
            test(store, url).await
        })
        .await
    }

    /// Runs a statement of no parameters on a SQLite store, as a test writes a base by hand.
    pub async fn sql(store: &super::Store, statement: &str) {
        sqlx::query(statement).execute(store.sqlite()).await.unwrap();
    }

    /// The bases a store test runs on: a SQLite file `name` in `dir`, and a fresh PostgreSQL
    /// database on the server `HIERMAP_TEST_POSTGRES` names when it is set (said when not).
    pub async fn bases(dir: &tempfile::TempDir, name: &str) -> Vec<String> {
        let mut urls = vec![format!("sqlite://{}", dir.path().join(format!("{name}.db")).display())];
        match std::env::var("HIERMAP_TEST_POSTGRES") {
            Ok(server) => {
                static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
                let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let db = format!("t_{name}_{}_{k}", std::process::id());
                urls.push(
                    super::postgres::create_database(&server, &db)
                        .await
                        .expect("a test database on HIERMAP_TEST_POSTGRES"),
                );
            }
            Err(_) => eprintln!("{name}: on SQLite only (set HIERMAP_TEST_POSTGRES=URL to run it on PostgreSQL too)"),
        }
        urls
    }

    use crate::engine::experience::{Column, Precedent, RoleAtom};
    use crate::engine::plan::{Plan, PlanStats, PlanStatus, Step, StepKind, TaskKind};

    /// A solved one-step plan of `problem` that took `planning_ms`.
    pub fn plan(problem: &str, planning_ms: f64) -> Plan {
        Plan {
            status: PlanStatus::Solved,
            kind: TaskKind::Pddl,
            domain: "d".into(),
            problem: problem.into(),
            steps: vec![Step {
                index: 1,
                action: "a".into(),
                args: vec![],
                agent: "I".into(),
                kind: StepKind::Action,
                level: 0,
                precedent: None,
                explanation: "why".into(),
                state: None,
                t: None,
            }],
            subplans: vec![],
            explanation: "a long explanation".into(),
            stats: PlanStats {
                planning_ms,
                ..Default::default()
            },
            coalition: None,
        }
    }

    /// A whole plan's precedent of `domain` over roles of types `roles`, from `conditions` to
    /// `effects` (predicates over role indices) by one action `action` over every role.
    pub fn precedent(
        domain: &str,
        roles: &[&str],
        conditions: &[(&str, &[u32])],
        effects: &[(&str, &[u32])],
        action: &str,
    ) -> Precedent {
        let atoms = |v: &[(&str, &[u32])]| {
            v.iter()
                .map(|(pred, roles)| RoleAtom {
                    pred: pred.to_string(),
                    roles: roles.to_vec(),
                })
                .collect()
        };
        Precedent {
            domain: domain.into(),
            roles: roles.iter().map(|r| r.to_string()).collect(),
            conditions: atoms(conditions),
            effects: atoms(effects),
            columns: vec![Column {
                action: action.into(),
                roles: (0..roles.len() as u32).collect(),
                ..Default::default()
            }],
            label: String::new(),
            words: None,
            known_id: Default::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::experience::RoleAtom;
    use std::sync::Arc;

    /// Shared precedents as values, to compare with those a test made.
    fn owned(v: &[Arc<Precedent>]) -> Vec<Precedent> {
        v.iter().map(|p| (**p).clone()).collect()
    }

    const DOMAIN: &str = "d[p/1,q/1,r/1]";

    /// A precedent whose effects name `preds` (a part if `label` is not empty).
    fn precedent(preds: &[&str], label: &str, salt: &str) -> Precedent {
        let effects: Vec<(&str, &[u32])> = preds.iter().map(|p| (*p, &[0][..])).collect();
        let mut p = fixture::precedent(DOMAIN, &["block"], &[], &effects, &format!("a-{salt}"));
        p.label = label.into();
        p
    }

    /// The candidates of `wanted` read on a blocking thread, as a planning caller reads them.
    async fn candidates(
        store: &Store,
        domain: &str,
        goal_key: &str,
        start_key: Option<&str>,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<Arc<Precedent>>, StoreError> {
        let (store, domain, goal_key, start_key, goal_keys) = (
            store.clone(),
            domain.to_string(),
            goal_key.to_string(),
            start_key.map(str::to_string),
            goal_keys.to_vec(),
        );
        tokio::task::spawn_blocking(move || {
            store.candidates(Wanted {
                domain: &domain,
                goal_key: &goal_key,
                start_key: start_key.as_deref(),
                goal_keys: &goal_keys,
                limit,
            })
        })
        .await
        .unwrap()
    }

    /// The parts among the candidates (asked with a goal shape no whole plan has).
    async fn parts_offered(store: &Store, domain: &str, goal_keys: &[String], limit: u32) -> Vec<Precedent> {
        owned(
            &candidates(store, domain, "no whole plan", None, goal_keys, limit)
                .await
                .unwrap(),
        )
    }

    async fn set_used(store: &Store, p: &Precedent, used: i64) {
        on_pool!(&store.pool, |pool, d| sqlx::query(
            "UPDATE precedents SET used = $1 WHERE id = $2"
        )
        .bind(used)
        .bind(precedent_id(p))
        .execute(pool)
        .await
        .unwrap()
        .rows_affected());
    }

    /// Whole plans of one goal shape, more than a query offers by use: the one whose
    /// conditions have the task's start shape comes first however little it was used.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_precedent_of_the_tasks_start_is_offered_before_more_used_ones() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(&format!("sqlite://{}", dir.path().join("s.db").display()))
            .await
            .unwrap();
        let with_start = |salt: &str, cond: &str| {
            let mut p = precedent(&["p"], "", salt);
            p.conditions = vec![RoleAtom {
                pred: cond.into(),
                roles: vec![0],
            }];
            p
        };
        let popular: Vec<Precedent> = (0..12).map(|k| with_start(&format!("pop{k}"), "q")).collect();
        let mine = with_start("mine", "r");
        store.save_precedents(&popular).await.unwrap();
        store.save_precedents(std::slice::from_ref(&mine)).await.unwrap();
        for (k, p) in popular.iter().enumerate() {
            set_used(&store, p, 10 + k as i64).await;
        }
        let key = mine.goal_key();
        let by_use = candidates(&store, DOMAIN, &key, None, &[], 8).await.unwrap();
        assert_eq!(by_use.len(), 8);
        assert!(!by_use.iter().any(|p| **p == mine), "by use alone it is not offered");
        let start = mine.start_key();
        let got = candidates(&store, DOMAIN, &key, Some(&start), &[], 8).await.unwrap();
        assert_eq!(*got[0], mine, "the precedent of the task's start comes first");
        assert_eq!(got.len(), 9, "then the most used, as before");
        assert_eq!(&got[1..], &by_use[..]);
        store.close().await;
        // A base written before start keys existed is keyed when opened.
        let reopened = Store::open(&format!("sqlite://{}", dir.path().join("s.db").display()))
            .await
            .unwrap();
        fixture::sql(&reopened, "UPDATE precedents SET start_key = ''").await;
        reopened.close().await;
        let reopened = Store::open(&format!("sqlite://{}", dir.path().join("s.db").display()))
            .await
            .unwrap();
        let got = candidates(&reopened, DOMAIN, &key, Some(&start), &[], 8).await.unwrap();
        assert_eq!(*got[0], mine);
        reopened.close().await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn parts_offered_are_those_whose_keys_are_within_the_goals() {
        fixture::on_every_store("k", |store, _| async move {
            let sets: [&[&str]; 7] = [&["p"], &["q"], &["r"], &["p", "q"], &["q", "r"], &["p", "q", "r"], &[]];
            let mut parts = vec![];
            for (i, set) in sets.iter().enumerate() {
                for k in 0..3 {
                    parts.push((precedent(set, "so that", &format!("{i}-{k}")), (i * 3 + k) as i64 % 5));
                }
            }
            let whole = precedent(&["p", "q"], "", "whole");
            let mut all: Vec<Precedent> = parts.iter().map(|(p, _)| p.clone()).collect();
            all.push(whole.clone());
            store.save_precedents(&all).await.unwrap();
            for (p, used) in &parts {
                set_used(&store, p, *used).await;
            }
            let goals: [&[&str]; 6] = [&[], &["p"], &["q"], &["p", "q"], &["p", "r"], &["p", "q", "r", "s"]];
            for goal in goals {
                let keys: Vec<String> = goal.iter().map(|s| s.to_string()).collect();
                // Every part whose keys are all among the goal's, most used first (ties: saved,
                // then id).
                let mut expected: Vec<&(Precedent, i64)> = parts
                    .iter()
                    .filter(|(p, _)| p.keys().iter().all(|k| keys.contains(k)))
                    .collect();
                expected.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| precedent_id(&a.0).cmp(&precedent_id(&b.0))));
                let expected: Vec<Precedent> = expected.into_iter().map(|(p, _)| p.clone()).collect();
                for limit in [1, 2, 4, 100] {
                    let want: Vec<Precedent> = expected.iter().take(limit).cloned().collect();
                    assert_eq!(
                        parts_offered(&store, DOMAIN, &keys, limit as u32).await,
                        want,
                        "goal {goal:?}, limit {limit}"
                    );
                    let got = candidates(&store, DOMAIN, &whole.goal_key(), None, &keys, limit as u32)
                        .await
                        .unwrap();
                    assert_eq!(*got[0], whole);
                    assert_eq!(owned(&got[1..]), want, "goal {goal:?}, limit {limit}");
                }
            }
            // Another domain's parts are not offered.
            let mut other = precedent(&["p"], "so that", "other");
            other.domain = "e[p/1]".into();
            store.save_precedents(std::slice::from_ref(&other)).await.unwrap();
            assert_eq!(
                parts_offered(&store, "e[p/1]", &["p".to_string()], 8).await,
                vec![other]
            );
            store.close().await;
        })
        .await;
    }

    async fn blocking(store: &Store, goal_key: &str, keys: &[String], limit: u32) -> Vec<Arc<Precedent>> {
        candidates(store, DOMAIN, goal_key, None, keys, limit).await.unwrap()
    }

    /// What retrieval should offer from `all` (precedents with their `used` counts, each
    /// saved once): whole plans of `shape`, most used first (ties by id), at most `limit`; then
    /// parts whose key set is within `keys`, at most `limit` a key set, most used first, at
    /// most `limit` in all.
    fn offered(all: &[(Precedent, i64)], shape: &str, keys: &[String], limit: usize) -> Vec<Precedent> {
        let by_use = |v: &mut Vec<&(Precedent, i64)>| {
            v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| precedent_id(&a.0).cmp(&precedent_id(&b.0))))
        };
        let mut whole: Vec<&(Precedent, i64)> = all
            .iter()
            .filter(|(p, _)| !p.is_part() && p.goal_key() == shape)
            .collect();
        by_use(&mut whole);
        whole.truncate(limit);
        let mut sets: Vec<Vec<String>> = all.iter().filter(|(p, _)| p.is_part()).map(|(p, _)| p.keys()).collect();
        sets.sort();
        sets.dedup();
        let mut parts = vec![];
        for set in sets.iter().filter(|set| set.iter().all(|k| keys.contains(k))) {
            let mut of_set: Vec<&(Precedent, i64)> =
                all.iter().filter(|(p, _)| p.is_part() && p.keys() == *set).collect();
            by_use(&mut of_set);
            parts.extend(of_set.into_iter().take(limit));
        }
        by_use(&mut parts);
        parts.truncate(limit);
        whole.into_iter().chain(parts).map(|(p, _)| p.clone()).collect()
    }

    /// Retrieval offers what the rules say, from a file and from an in-memory base, read
    /// cold (decoding each row) and warm (from the decoded precedents), by the client that
    /// wrote the rows and by another.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn candidates_are_the_most_used_of_their_shape_and_key_sets() {
        let dir = tempfile::tempdir().unwrap();
        let mut urls = fixture::bases(&dir, "r").await;
        urls.insert(1, "sqlite::memory:".to_string());
        for url in urls.iter().map(String::as_str) {
            let store = Store::open(url).await.unwrap();
            // Whole plans of two goal shapes and parts of several key sets, with used counts
            // that tie and that differ.
            let mut all = vec![];
            for k in 0..5 {
                all.push((precedent(&["p", "q"], "", &format!("pq-{k}")), k % 3));
                all.push((precedent(&["r"], "", &format!("r-{k}")), k % 2));
            }
            let sets: [&[&str]; 5] = [&["p"], &["q"], &["p", "q"], &["q", "r"], &[]];
            for (i, set) in sets.iter().enumerate() {
                for k in 0..4 {
                    all.push((precedent(set, "so that", &format!("{i}-{k}")), (i + k) as i64 % 3));
                }
            }
            let precedents: Vec<Precedent> = all.iter().map(|(p, _)| p.clone()).collect();
            store.save_precedents(&precedents).await.unwrap();
            for (p, used) in &all {
                set_used(&store, p, *used).await;
            }
            let shapes = [
                precedent(&["p", "q"], "", "").goal_key(),
                precedent(&["r"], "", "").goal_key(),
                "no such shape".to_string(),
            ];
            let goals: [&[&str]; 5] = [&[], &["p"], &["p", "q"], &["q", "r"], &["p", "q", "r"]];
            // An in-memory base has no other client: it is read by its own twice.
            let other = if url != "sqlite::memory:" {
                Store::open(url).await.unwrap()
            } else {
                store.clone()
            };
            for round in ["cold", "warm"] {
                for shape in &shapes {
                    for goal in goals {
                        let keys: Vec<String> = goal.iter().map(|s| s.to_string()).collect();
                        for limit in [1, 3, 8] {
                            let want = offered(&all, shape, &keys, limit as usize);
                            let got = blocking(&other, shape, &keys, limit).await;
                            let at = format!("{url} {round}: shape {shape}, goal {goal:?}, limit {limit}");
                            assert_eq!(owned(&got), want, "{at}");
                            assert_eq!(owned(&blocking(&store, shape, &keys, limit).await), want, "{at}");
                            // Decoded with the row's id.
                            for p in &got {
                                assert_eq!(
                                    format!("{:?}", p.known_id),
                                    format!("{:?}", KnownId::new(crate::engine::experience::structure_id(p)))
                                );
                            }
                            assert!(!want.is_empty() || shape == "no such shape", "{at}");
                        }
                    }
                }
            }
            if url != "sqlite::memory:" {
                other.close().await;
            }
            // A closed store's readers are gone.
            store.close().await;
            let r = candidates(&store, DOMAIN, &shapes[0], None, &[], 8).await;
            assert!(matches!(r, Err(StoreError::Closed)), "{r:?}");
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn blocking_retrieval_sees_another_clients_commit_at_once() {
        fixture::on_every_base("c", |url| async move {
            let url = url.as_str();
            let reader = Store::open(url).await.unwrap();
            let writer = Store::open(url).await.unwrap();
            let shape = precedent(&["p"], "", "").goal_key();
            let keys = vec!["p".to_string()];
            assert_eq!(blocking(&reader, &shape, &keys, 8).await, vec![]);
            let mut seen = vec![];
            for k in 0..6 {
                // Alternately a whole plan and a part, each written by the other client.
                let label = if k % 2 == 0 { "" } else { "so that" };
                let p = precedent(&["p"], label, &format!("other-{k}"));
                writer.save_precedents(std::slice::from_ref(&p)).await.unwrap();
                seen.push(p);
                let got = blocking(&reader, &shape, &keys, 8).await;
                let mut want: Vec<&Precedent> = seen.iter().collect();
                want.sort_by_key(|p| (p.is_part(), precedent_id(p)));
                assert_eq!(got.iter().map(|p| &**p).collect::<Vec<_>>(), want, "after write {k}");
            }
            // Two threads reading at once each take a reader of their own.
            let (a, b) = tokio::join!(blocking(&reader, &shape, &keys, 8), blocking(&reader, &shape, &keys, 8));
            assert_eq!(a, b);
            if reader.dialect() == backend::Dialect::Postgres {
                // The server ends every other connection (as a restart would): the idle readers'
                // next read is made again on a new connection.
                let backend::Pool::Postgres(pool) = &writer.pool else {
                    unreachable!()
                };
                let ended: Vec<bool> = sqlx::query_scalar(
                    "SELECT pg_terminate_backend(pid) FROM pg_stat_activity
                     WHERE datname = current_database() AND pid <> pg_backend_pid() AND backend_type = 'client backend'",
                )
                .fetch_all(pool)
                .await
                .unwrap();
                assert!(ended.len() >= 2, "{ended:?}");
                let (c, d) = tokio::join!(blocking(&reader, &shape, &keys, 8), blocking(&reader, &shape, &keys, 8));
                assert_eq!((&c, &d), (&a, &a));
            }
            writer.close().await;
            reader.close().await;
        })
        .await;
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn a_base_from_before_key_sets_is_given_them() {
        // A file migrated up to 0003 only, with precedents written as that version did.
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("migrations");
        std::fs::create_dir(&old).unwrap();
        for name in ["0001_experience.sql", "0002_goal_key.sql", "0003_precedent_label.sql"] {
            std::fs::copy(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("migrations/sqlite")
                    .join(name),
                old.join(name),
            )
            .unwrap();
        }
        let url = format!("sqlite://{}", dir.path().join("old.db").display());
        let pool =
            sqlx::SqlitePool::connect_with(SqliteConnectOptions::from_str(&url).unwrap().create_if_missing(true))
                .await
                .unwrap();
        sqlx::migrate::Migrator::new(old.as_path())
            .await
            .unwrap()
            .run(&pool)
            .await
            .unwrap();
        let part = precedent(&["q", "p"], "so that", "old part");
        let other = precedent(&["r"], "so that", "old other");
        let whole = precedent(&["p"], "", "old whole");
        for p in [&part, &other, &whole] {
            let id = precedent_id(p);
            let j = |v: &dyn erased::Json| v.json();
            sqlx::query(
                "INSERT INTO precedents (id, domain, roles, conditions, effects, columns, goal_key, label)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            )
            .bind(&id)
            .bind(&p.domain)
            .bind(j(&p.roles))
            .bind(j(&p.conditions))
            .bind(j(&p.effects))
            .bind(j(&p.columns))
            .bind(p.goal_key())
            .bind(&p.label)
            .execute(&pool)
            .await
            .unwrap();
            for key in p.keys() {
                sqlx::query("INSERT INTO precedent_keys (precedent_id, domain, key) VALUES (?1, ?2, ?3)")
                    .bind(&id)
                    .bind(&p.domain)
                    .bind(key)
                    .execute(&pool)
                    .await
                    .unwrap();
            }
        }
        pool.close().await;
        let store = Store::open(&url).await.unwrap();
        let keysets: Vec<(String, String)> = sqlx::query_as("SELECT id, keyset FROM precedents ORDER BY id")
            .fetch_all(store.sqlite())
            .await
            .unwrap();
        for (id, keyset) in keysets {
            let p = [&part, &other, &whole]
                .into_iter()
                .find(|p| precedent_id(p) == id)
                .unwrap();
            // The key set the writers of this version store.
            assert_eq!(keyset, serde_json::to_string(&p.keys()).unwrap());
        }
        let sets: Vec<String> = sqlx::query_scalar("SELECT keyset FROM part_keysets ORDER BY keyset")
            .fetch_all(store.sqlite())
            .await
            .unwrap();
        assert_eq!(sets, [r#"["p","q"]"#, r#"["r"]"#]);
        let keys = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            owned(
                &candidates(&store, DOMAIN, &whole.goal_key(), None, &keys(&["p", "q"]), 8)
                    .await
                    .unwrap()
            ),
            vec![whole.clone(), part.clone()]
        );
        assert_eq!(
            parts_offered(&store, DOMAIN, &keys(&["p"]), 8).await,
            Vec::<Precedent>::new()
        );
        // A part saved after the migration joins the old ones of its key set.
        let new = precedent(&["p", "q"], "so that", "new part");
        store.save_precedents(std::slice::from_ref(&new)).await.unwrap();
        assert_eq!(parts_offered(&store, DOMAIN, &keys(&["p", "q", "r"]), 8).await.len(), 3);
        store.close().await;
    }
}
