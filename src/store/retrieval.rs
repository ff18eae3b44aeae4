//! Retrieval: the one read of the base every planning call makes, its candidates.
//!
//! The read runs on the caller's thread, through a small pool of read-only rusqlite
//! connections to the same base (the same bundled SQLite as sqlx's, through the one
//! `libsqlite3-sys`), opened lazily, one per concurrent caller. Through sqlx the read would be
//! a hand-off to the connection's own thread and back, the caller sleeping and waking (maybe
//! on another core, its caches cold): on busy cores, most of what retrieval costs. A file is
//! in WAL mode, so these readers see what every client of it committed before each query and
//! never block its writers; an in-memory base is opened through its shared cache.
//!
//! On PostgreSQL the read is one round trip on the store's pool, driven from the caller's
//! thread by the runtime the store was opened on.
//!
//! Decoded precedents are kept by id: a precedent's id is the hash of its structure, so an
//! entry can never go stale; only the counters change, and planning does not read them. Every
//! read asks the base for the candidates' ids, so a precedent another client or another server
//! saved is offered at the next read: nothing but decoded structures is cached.

use super::{Store, StoreError, precedent_of};
use crate::engine::experience::{KnownId, Precedent, precedent_id};
use rusqlite::{Connection, OpenFlags};
use rustc_hash::FxHashMap;
use sqlx::{PgPool, Row};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Idle readers kept for reuse; a caller finding none opens one.
const IDLE_LIMIT: usize = 8;

/// Most decoded precedents kept in memory (the cache is emptied when it would grow past).
const CACHE_LIMIT: usize = 4096;

/// What one planning call asks the base for.
#[derive(Clone, Copy, Debug)]
pub struct Wanted<'a> {
    /// The domain's fingerprint.
    pub domain: &'a str,
    /// The task's goal shape: whole plans of this shape are offered.
    pub goal_key: &'a str,
    /// The task's start shape ([`Precedent::start_key`]): whole plans whose conditions have
    /// it are offered first, before the most used.
    pub start_key: Option<&'a str>,
    /// The goal's predicates: parts of plans whose effects name only these are offered.
    pub goal_keys: &'a [String],
    /// At most this many of each kind (whole plans, parts).
    pub limit: u32,
}

/// The query: domain ?1, goal shape ?2, goal keys ?3 (a JSON array), limit ?4, start shape ?5
/// (NULL: none); one row, the candidates' ids as a JSON array: whole plans of the start's
/// shape (at most two), then the most used whole plans, then parts. Index-driven whatever the
/// size of the base: whole plans by their goal shape; parts through the key sets of the
/// domain's parts (`part_keysets`), each set within ?3 read most used first from its index
/// `precedents_parts_by_keyset`, ?4 at most per set. Each branch names its index: the planner,
/// seeing `label = ''` match the partial start index, would otherwise read the goal's rows
/// through it and sort them all by use. One row rather than one per candidate: a result of
/// many rows comes back row by row, and in the common case every candidate is decoded already.
const CANDIDATES_SQL: &str = "SELECT json_group_array(id ORDER BY kind, used DESC, saved DESC, id) FROM (
     SELECT min(kind) AS kind, used, saved, id FROM (
         SELECT -1 AS kind, used, saved, id FROM (
             SELECT used, saved, id FROM precedents INDEXED BY precedents_by_start
             WHERE domain = ?1 AND goal_key = ?2 AND start_key = ?5 AND label = ''
             ORDER BY used DESC, saved DESC, id LIMIT 2)
         UNION ALL
         SELECT 0, used, saved, id FROM (
             SELECT used, saved, id FROM precedents INDEXED BY precedents_by_goal_order
             WHERE domain = ?1 AND goal_key = ?2 AND label = ''
             ORDER BY used DESC, saved DESC, id LIMIT ?4))
     GROUP BY id
     UNION ALL
     SELECT 1, used, saved, id FROM (
         SELECT q.used, q.saved, q.id FROM part_keysets s
         JOIN precedents q ON q.rowid IN (SELECT x.rowid FROM precedents x
                                           WHERE x.domain = s.domain AND x.keyset = s.keyset AND x.label != ''
                                           ORDER BY x.used DESC, x.saved DESC, x.id LIMIT ?4)
         WHERE s.domain = ?1
           AND NOT EXISTS (SELECT 1 FROM json_each(s.keyset) e WHERE e.value NOT IN (SELECT value FROM json_each(?3)))
         ORDER BY q.used DESC, q.saved DESC, q.id LIMIT ?4))";

/// [`CANDIDATES_SQL`] in PostgreSQL: each branch reads its index in order and stops at its
/// limit (the parts through a lateral read per key set).
const PG_CANDIDATES_SQL: &str =
    "SELECT COALESCE(json_agg(id ORDER BY kind, used DESC, saved DESC, id)::text, '[]') FROM (
     SELECT min(kind) AS kind, used, saved, id FROM (
         (SELECT -1 AS kind, used, saved, id FROM precedents
          WHERE domain = $1 AND goal_key = $2 AND start_key = $5 AND label = ''
          ORDER BY used DESC, saved DESC, id LIMIT 2)
         UNION ALL
         (SELECT 0, used, saved, id FROM precedents
          WHERE domain = $1 AND goal_key = $2 AND label = ''
          ORDER BY used DESC, saved DESC, id LIMIT $4)) w
     GROUP BY id, used, saved
     UNION ALL
     (SELECT 1, q.used, q.saved, q.id FROM part_keysets s
      CROSS JOIN LATERAL (SELECT x.used, x.saved, x.id FROM precedents x
                          WHERE x.domain = s.domain AND x.keyset = s.keyset AND x.label != ''
                          ORDER BY x.used DESC, x.saved DESC, x.id LIMIT $4) q
      WHERE s.domain = $1 AND s.keyset::jsonb <@ $3::jsonb
      ORDER BY q.used DESC, q.saved DESC, q.id LIMIT $4)) c";

/// The structural columns of the precedents whose ids are in the array $1 (PostgreSQL).
const PG_MISSING_SQL: &str =
    "SELECT id, roles, conditions, effects, columns, label, words FROM precedents WHERE id = ANY($1)";

/// The structural columns of the precedents whose ids are in the JSON array ?1.
const MISSING_SQL: &str = "SELECT id, roles, conditions, effects, columns, label, words FROM precedents
                           WHERE id IN (SELECT value FROM json_each(?1))";

/// The read side of a store: its connections and its decoded precedents.
pub(super) struct Retrieval {
    readers: Readers,
    /// Decoded precedents by id; `None`: a row that failed to decode or failed the check,
    /// skipped without reading it again.
    cache: Mutex<FxHashMap<String, Option<Arc<Precedent>>>>,
}

/// Where retrieval reads.
enum Readers {
    /// Read-only rusqlite connections to a SQLite base.
    Sqlite {
        /// What the readers open: a file's absolute path, or an in-memory base's shared name.
        target: PathBuf,
        in_memory: bool,
        /// Idle readers; `None` once the store is closed.
        idle: Mutex<Option<Vec<Connection>>>,
    },
    /// Connections of their own to a PostgreSQL base, each driven by a runtime of its own on
    /// the planning thread that reads: a read through the store's pool would wait for the
    /// server's runtime to poll its socket, and under load that runtime is busy with requests
    /// (the planning threads would idle, waiting for it).
    Postgres {
        opts: Box<sqlx::postgres::PgConnectOptions>,
        /// Idle readers; `None` once the store is closed.
        idle: Mutex<Option<Vec<PgReader>>>,
        /// Idle readers kept, at most: one a planning thread, as many as cores (a reader
        /// beyond them connects and authenticates on every read).
        keep: usize,
    },
}

/// A PostgreSQL reader: its connection and the single-threaded runtime that drives it.
struct PgReader {
    conn: sqlx::PgConnection,
    /// Always there; taken when the reader is dropped.
    runtime: Option<tokio::runtime::Runtime>,
}

impl PgReader {
    /// A new connection to the base `opts` names, within [`super::postgres::CONNECT_TIMEOUT`].
    fn connect(opts: &sqlx::postgres::PgConnectOptions) -> Result<PgReader, StoreError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| StoreError::Sql(sqlx::Error::Io(e)))?;
        let conn = runtime
            .block_on(async {
                tokio::time::timeout(super::postgres::CONNECT_TIMEOUT, sqlx::ConnectOptions::connect(opts)).await
            })
            .map_err(|_| {
                StoreError::Sql(sqlx::Error::Io(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    format!("no connection within {:?}", super::postgres::CONNECT_TIMEOUT),
                )))
            })??;
        Ok(PgReader {
            conn,
            runtime: Some(runtime),
        })
    }

    /// The candidates `wanted` names, read on this reader's connection.
    fn read(&mut self, retrieval: &Retrieval, wanted: &Wanted) -> Result<Vec<Arc<Precedent>>, StoreError> {
        let runtime = self.runtime.as_ref().expect("a reader's runtime");
        runtime.block_on(retrieval.read_postgres(&mut self.conn, wanted))
    }
}

impl Drop for PgReader {
    fn drop(&mut self) {
        // A runtime dropped in the normal way blocks, which panics in an async context (a
        // store closed or dropped by the server's tasks).
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_background();
        }
    }
}

impl Retrieval {
    /// The read side of the SQLite base the sqlx options `opts` open, once it exists.
    pub(super) fn sqlite(opts: &sqlx::sqlite::SqliteConnectOptions, in_memory: bool) -> Retrieval {
        let name = opts.get_filename();
        Retrieval {
            readers: Readers::Sqlite {
                // An absolute path keeps the readers on the file whatever the working directory.
                target: if in_memory {
                    name.to_path_buf()
                } else {
                    std::fs::canonicalize(name).unwrap_or_else(|_| name.to_path_buf())
                },
                in_memory,
                idle: Mutex::new(Some(vec![])),
            },
            cache: Mutex::default(),
        }
    }

    /// The read side of a PostgreSQL base: readers connected as `pool`'s connections are.
    pub(super) fn postgres(pool: &PgPool) -> Retrieval {
        Retrieval {
            readers: Readers::Postgres {
                opts: Box::new((*pool.connect_options()).clone()),
                idle: Mutex::new(Some(vec![])),
                keep: std::thread::available_parallelism().map_or(IDLE_LIMIT, |n| n.get().max(IDLE_LIMIT)),
            },
            cache: Mutex::default(),
        }
    }

    /// Drops the idle readers; later reads fail with [`StoreError::Closed`].
    pub(super) fn close(&self) {
        match &self.readers {
            Readers::Sqlite { idle, .. } => drop(idle.lock().expect("readers lock").take()),
            Readers::Postgres { idle, .. } => drop(idle.lock().expect("readers lock").take()),
        }
    }

    fn checkout(
        target: &std::path::Path,
        in_memory: bool,
        idle: &Mutex<Option<Vec<Connection>>>,
    ) -> Result<Connection, StoreError> {
        match idle.lock().expect("readers lock").as_mut() {
            None => return Err(StoreError::Closed),
            Some(idle) => {
                if let Some(c) = idle.pop() {
                    return Ok(c);
                }
            }
        }
        let mut flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX | OpenFlags::SQLITE_OPEN_URI;
        if in_memory {
            flags |= OpenFlags::SQLITE_OPEN_MEMORY | OpenFlags::SQLITE_OPEN_SHARED_CACHE;
        }
        let conn = Connection::open_with_flags(target, flags)?;
        conn.busy_timeout(super::BUSY_TIMEOUT)?;
        Ok(conn)
    }

    fn give_back(idle: &Mutex<Option<Vec<Connection>>>, conn: Connection) {
        if let Some(idle) = idle.lock().expect("readers lock").as_mut()
            && idle.len() < IDLE_LIMIT
        {
            idle.push(conn);
        }
    }

    /// The candidates `wanted` names, decoded.
    fn candidates(&self, wanted: &Wanted) -> Result<Vec<Arc<Precedent>>, StoreError> {
        match &self.readers {
            Readers::Sqlite {
                target,
                in_memory,
                idle,
            } => {
                let conn = Self::checkout(target, *in_memory, idle)?;
                let result = self.read(&conn, wanted);
                Self::give_back(idle, conn);
                result
            }
            Readers::Postgres { opts, idle, keep } => {
                let reused = match idle.lock().expect("readers lock").as_mut() {
                    None => return Err(StoreError::Closed),
                    Some(idle) => idle.pop(),
                };
                let was_reused = reused.is_some();
                let mut reader = match reused {
                    Some(r) => r,
                    None => PgReader::connect(opts)?,
                };
                let mut result = reader.read(self, wanted);
                // An idle connection may have been closed meanwhile (the server restarted, or
                // ended it): the read is made again, once, on a new one.
                if was_reused && result.is_err() {
                    reader = PgReader::connect(opts)?;
                    result = reader.read(self, wanted);
                }
                // A reader whose read failed may have lost its connection: it is not kept.
                if result.is_ok()
                    && let Some(idle) = idle.lock().expect("readers lock").as_mut()
                    && idle.len() < *keep
                {
                    idle.push(reader);
                }
                result
            }
        }
    }

    async fn read_postgres(
        &self,
        conn: &mut sqlx::PgConnection,
        wanted: &Wanted<'_>,
    ) -> Result<Vec<Arc<Precedent>>, StoreError> {
        let keys = serde_json::to_string(wanted.goal_keys).expect("keys serialise");
        let ids: String = sqlx::query_scalar(PG_CANDIDATES_SQL)
            .bind(super::backend::pg_text(wanted.domain))
            .bind(super::backend::pg_text(wanted.goal_key))
            .bind(keys)
            .bind(wanted.limit as i64)
            .bind(wanted.start_key.map(super::backend::pg_text))
            .fetch_one(&mut *conn)
            .await?;
        let ids = candidate_ids(&ids)?;
        let missing: Vec<String> = self.missing(&ids).into_iter().cloned().collect();
        if !missing.is_empty() {
            let rows = sqlx::query(PG_MISSING_SQL).bind(&missing).fetch_all(&mut *conn).await?;
            let mut decoded = vec![];
            for r in &rows {
                decoded.push(decode(wanted.domain, r.try_get("id")?, &|name| Ok(r.try_get(name)?)));
            }
            self.remember(decoded);
        }
        Ok(self.cached(&ids))
    }

    /// The ids among `ids` not decoded yet.
    fn missing<'a>(&self, ids: &'a [String]) -> Vec<&'a String> {
        let cache = self.cache.lock().expect("cache lock");
        ids.iter().filter(|id| !cache.contains_key(*id)).collect()
    }

    /// Keeps decoded precedents by id (emptying the cache when it would grow past its limit).
    fn remember(&self, decoded: Vec<(String, Option<Precedent>)>) {
        let mut cache = self.cache.lock().expect("cache lock");
        if cache.len() + decoded.len() > CACHE_LIMIT {
            cache.clear();
        }
        cache.extend(decoded.into_iter().map(|(id, p)| (id, p.map(Arc::new))));
    }

    /// The decoded precedents of `ids`, in order. A precedent deleted between the two
    /// queries (or evicted since) is simply not offered.
    fn cached(&self, ids: &[String]) -> Vec<Arc<Precedent>> {
        let cache = self.cache.lock().expect("cache lock");
        ids.iter().filter_map(|id| cache.get(id).cloned().flatten()).collect()
    }

    fn read(&self, conn: &Connection, wanted: &Wanted) -> Result<Vec<Arc<Precedent>>, StoreError> {
        let keys = serde_json::to_string(wanted.goal_keys).expect("keys serialise");
        let ids: String = conn.prepare_cached(CANDIDATES_SQL)?.query_row(
            rusqlite::params![
                wanted.domain,
                wanted.goal_key,
                keys,
                wanted.limit as i64,
                wanted.start_key
            ],
            |r| r.get(0),
        )?;
        let ids = candidate_ids(&ids)?;
        let missing = self.missing(&ids);
        if !missing.is_empty() {
            let mut stmt = conn.prepare_cached(MISSING_SQL)?;
            let mut rows = stmt.query([serde_json::to_string(&missing).expect("ids serialise")])?;
            let mut decoded = vec![];
            while let Some(r) = rows.next()? {
                decoded.push(decode(wanted.domain, r.get("id")?, &|name| Ok(r.get(name)?)));
            }
            self.remember(decoded);
        }
        Ok(self.cached(&ids))
    }
}

/// The candidates' ids from the query's one JSON array.
fn candidate_ids(text: &str) -> Result<Vec<String>, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("candidate ids: {e}")))
}

/// The row of precedent `id` of `domain` (its columns read by `col`) decoded for the cache:
/// kept even when skipped (`None`), so a refused row is not read again.
fn decode(domain: &str, id: String, col: &dyn Fn(&str) -> Result<String, StoreError>) -> (String, Option<Precedent>) {
    let p = super::usable(precedent_of(domain, KnownId::new(id.clone()), col));
    (id, p)
}

impl Store {
    /// The candidates for a task: whole plans of its goal's shape (those of its start's shape
    /// first), then parts of plans whose effects name only predicates of its goal; each kind
    /// most used first, at most `wanted.limit` of each. It decodes only the candidates not
    /// decoded before.
    ///
    /// It blocks: call it from a plain thread (or `spawn_blocking`), never from an async task.
    pub fn candidates(&self, wanted: Wanted) -> Result<Vec<Arc<Precedent>>, StoreError> {
        self.retrieval.candidates(&wanted)
    }

    /// Keeps the precedents a plan of this process leaves as if decoded: they are the
    /// engine's own (their words made from the plan's trace, known to fit), so a later
    /// replay of them here need not compare their words again. A row edited afterwards is
    /// not read while this copy is kept; a process that did not make it decodes and checks it.
    pub(crate) fn remember_made(&self, precedents: &[Precedent]) {
        self.retrieval.remember(
            precedents
                .iter()
                .map(|p| {
                    let id = precedent_id(p);
                    let mut p = p.clone();
                    p.known_id = KnownId::new(id.clone());
                    (id, Some(p))
                })
                .collect(),
        );
    }
}
