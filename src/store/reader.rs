//! Retrieval on the calling thread. Every planning call does one read of the base (its
//! candidates); through sqlx that read is a hand-off to the connection's own thread and back,
//! the caller sleeping and waking (maybe on another core, its caches cold) — on busy cores,
//! most of what retrieval costs. Here the read runs on the caller's thread, through a small
//! pool of read-only rusqlite connections to the same file (the same bundled SQLite, through
//! the one `libsqlite3-sys`), opened lazily, one per concurrent caller. The file is in WAL
//! mode, so these readers see what every client of the file committed before each query and
//! never block its writers. An in-memory base has no file to open: it is read through sqlx.

use super::{CANDIDATES_SQL, MISSING_SQL, Store, StoreError, precedent_of};
use crate::engine::experience::{KnownId, Precedent};
use rusqlite::{Connection, OpenFlags};
use std::path::PathBuf;
use std::sync::Mutex;

/// Idle readers kept for reuse; a caller finding none opens one.
const IDLE_LIMIT: usize = 8;

/// The read-only connections of a store whose base is a file.
pub(super) struct Readers {
    /// The base's file (absolute); `None` for an in-memory base.
    path: Option<PathBuf>,
    /// Idle readers; `None` once the store is closed.
    idle: Mutex<Option<Vec<Connection>>>,
    /// The runtime the store was opened on, for reading an in-memory base through sqlx.
    rt: tokio::runtime::Handle,
}

impl Readers {
    /// Readers of the base the sqlx options `opts` open (`url` tells an in-memory one).
    pub(super) fn new(url: &str, opts: &sqlx::sqlite::SqliteConnectOptions) -> Readers {
        let in_memory = url.contains(":memory:") || url.contains("mode=memory");
        Readers {
            // The file exists once the store is open; an absolute path keeps the readers on
            // it whatever the working directory later.
            path: if in_memory {
                None
            } else {
                std::fs::canonicalize(opts.get_filename()).ok()
            },
            idle: Mutex::new(Some(vec![])),
            rt: tokio::runtime::Handle::current(),
        }
    }

    /// Drops the idle readers; later reads fail as the closed pool does.
    pub(super) fn close(&self) {
        self.idle.lock().expect("readers lock").take();
    }

    fn checkout(&self, path: &PathBuf) -> Result<Connection, StoreError> {
        match self.idle.lock().expect("readers lock").as_mut() {
            None => return Err(sqlx::Error::PoolClosed.into()),
            Some(idle) => {
                if let Some(c) = idle.pop() {
                    return Ok(c);
                }
            }
        }
        let conn = Connection::open_with_flags(
            path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX | OpenFlags::SQLITE_OPEN_URI,
        )?;
        conn.busy_timeout(super::BUSY_TIMEOUT)?;
        Ok(conn)
    }

    fn give_back(&self, conn: Connection) {
        if let Some(idle) = self.idle.lock().expect("readers lock").as_mut()
            && idle.len() < IDLE_LIMIT
        {
            idle.push(conn);
        }
    }
}

impl Store {
    /// [`Store::candidates`] on the calling thread, without a hand-off to another: the same
    /// query, order and decoded-precedent cache, read through a read-only connection of the
    /// store's own. It blocks: call it from a plain thread (or `spawn_blocking`), never from
    /// an async task. An in-memory base is read through sqlx on the store's runtime.
    pub fn candidates_blocking(
        &self,
        domain: &str,
        goal_key: &str,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<std::sync::Arc<Precedent>>, StoreError> {
        self.candidates_blocking_from(domain, goal_key, None, goal_keys, limit)
    }

    /// [`Store::candidates_from`] on the calling thread (see [`Store::candidates_blocking`]).
    pub fn candidates_blocking_from(
        &self,
        domain: &str,
        goal_key: &str,
        start_key: Option<&str>,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<std::sync::Arc<Precedent>>, StoreError> {
        let Some(path) = &self.readers.path else {
            return self
                .readers
                .rt
                .block_on(self.candidates_from(domain, goal_key, start_key, goal_keys, limit));
        };
        let conn = self.readers.checkout(path)?;
        let result = self.candidates_on(&conn, domain, goal_key, start_key, goal_keys, limit);
        self.readers.give_back(conn);
        result
    }

    fn candidates_on(
        &self,
        conn: &Connection,
        domain: &str,
        goal_key: &str,
        start_key: Option<&str>,
        goal_keys: &[String],
        limit: u32,
    ) -> Result<Vec<std::sync::Arc<Precedent>>, StoreError> {
        let keys = serde_json::to_string(goal_keys).expect("keys serialise");
        let ids: String = conn.prepare_cached(CANDIDATES_SQL)?.query_row(
            rusqlite::params![domain, goal_key, keys, limit as i64, start_key],
            |r| r.get(0),
        )?;
        let ids: Vec<String> =
            serde_json::from_str(&ids).map_err(|e| StoreError::Corrupt(format!("candidate ids: {e}")))?;
        let missing = self.missing(&ids);
        if !missing.is_empty() {
            let mut stmt = conn.prepare_cached(MISSING_SQL)?;
            let mut rows = stmt.query([serde_json::to_string(&missing).expect("ids serialise")])?;
            let mut decoded = vec![];
            while let Some(r) = rows.next()? {
                let id: String = r.get("id")?;
                // Kept even when skipped (`None`), so a refused row is not read again.
                let p = super::usable(precedent_of(domain, KnownId::new(id.clone()), &|name| Ok(r.get(name)?)));
                decoded.push((id, p));
            }
            self.remember(decoded);
        }
        Ok(self.cached(&ids))
    }
}
