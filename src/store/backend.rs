//! The two backends of the experience base, SQLite and PostgreSQL, behind one store.
//!
//! A store method is written once: its body runs with a concrete sqlx pool (or connection)
//! and compiles once per driver ([`on_pool!`], [`on_conn!`]); only the SQL text that differs
//! between the dialects is chosen by [`Dialect`]. Statements use `$N` parameters, which both
//! drivers read.

use sqlx::{PgConnection, PgPool, SqliteConnection, SqlitePool};

/// The connections of a base.
#[derive(Clone, Debug)]
pub(crate) enum Pool {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// One connection of a base (inside a transaction, usually).
pub(crate) enum Conn<'c> {
    Sqlite(&'c mut SqliteConnection),
    Postgres(&'c mut PgConnection),
}

impl<'c> From<&'c mut SqliteConnection> for Conn<'c> {
    fn from(c: &'c mut SqliteConnection) -> Self {
        Conn::Sqlite(c)
    }
}

impl<'c> From<&'c mut PgConnection> for Conn<'c> {
    fn from(c: &'c mut PgConnection) -> Self {
        Conn::Postgres(c)
    }
}

impl Conn<'_> {
    /// The same connection for one more call, the original kept for the ones after.
    pub(crate) fn reborrow(&mut self) -> Conn<'_> {
        match self {
            Conn::Sqlite(c) => Conn::Sqlite(c),
            Conn::Postgres(c) => Conn::Postgres(c),
        }
    }

    pub(crate) fn dialect(&self) -> Dialect {
        match self {
            Conn::Sqlite(_) => Dialect::Sqlite,
            Conn::Postgres(_) => Dialect::Postgres,
        }
    }
}

/// The SQL dialect of a base.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Dialect {
    Sqlite,
    Postgres,
}

/// A time as stored in PostgreSQL (UTC, ISO 8601 with milliseconds), of the expression `$t`.
macro_rules! pg_time {
    ($t:literal) => {
        concat!(
            "to_char((",
            $t,
            ") AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')"
        )
    };
}
pub(crate) use pg_time;

impl Dialect {
    /// The statement `sqlite` or `postgres`: the one statement in this dialect.
    pub fn pick(self, sqlite: &'static str, postgres: &'static str) -> &'static str {
        match self {
            Dialect::Sqlite => sqlite,
            Dialect::Postgres => postgres,
        }
    }

    /// The current time as stored (UTC, ISO 8601 with milliseconds). PostgreSQL's is the
    /// clock's, not the transaction's start: a group commit's rows keep their own times.
    pub fn now(self) -> &'static str {
        self.pick(super::NOW, pg_time!("clock_timestamp()"))
    }

    /// The current time in unix seconds, with a fraction.
    pub fn epoch(self) -> &'static str {
        self.pick(
            "unixepoch('subsec')",
            "CAST(extract(epoch FROM clock_timestamp()) AS DOUBLE PRECISION)",
        )
    }

    /// The start of a writing transaction: SQLite's takes the write lock at once (a reader
    /// promoted to writer later can fail instead of waiting); PostgreSQL locks rows.
    pub fn begin_write(self) -> &'static str {
        self.pick("BEGIN IMMEDIATE", "BEGIN")
    }

    /// The column SQLite's plans keep from before contents (`body`, NOT NULL, empty since)
    /// and its value, to add to an insert's lists; none in PostgreSQL.
    pub fn legacy_body(self) -> (&'static str, &'static str) {
        match self {
            Dialect::Sqlite => (", body", ", ''"),
            Dialect::Postgres => ("", ""),
        }
    }

    /// The start of a read of one moment (an export).
    pub fn begin_snapshot(self) -> &'static str {
        self.pick("BEGIN", "BEGIN ISOLATION LEVEL REPEATABLE READ READ ONLY")
    }
}

/// Runs `$body` with `$x` the concrete value inside `$e` (a [`Pool`] or a [`Conn`], named by
/// `$enum`) and `$d` its [`Dialect`]: one body, compiled once per driver.
macro_rules! on_backend {
    ($enum:ident, $e:expr, |$x:ident, $d:ident| $body:expr) => {
        match $e {
            $crate::store::backend::$enum::Sqlite($x) => {
                #[allow(unused_variables)]
                let $d = $crate::store::backend::Dialect::Sqlite;
                $body
            }
            $crate::store::backend::$enum::Postgres($x) => {
                #[allow(unused_variables)]
                let $d = $crate::store::backend::Dialect::Postgres;
                $body
            }
        }
    };
}
pub(crate) use on_backend;

/// [`on_backend!`] of a [`Pool`]: `$p` the concrete sqlx pool.
macro_rules! on_pool {
    ($pool:expr, |$p:ident, $d:ident| $body:expr) => {
        $crate::store::backend::on_backend!(Pool, $pool, |$p, $d| $body)
    };
}
pub(crate) use on_pool;

/// [`on_backend!`] of a [`Conn`]: `$c` the concrete connection.
macro_rules! on_conn {
    ($conn:expr, |$c:ident, $d:ident| $body:expr) => {
        $crate::store::backend::on_backend!(Conn, $conn, |$c, $d| $body)
    };
}
pub(crate) use on_conn;

impl Pool {
    pub fn dialect(&self) -> Dialect {
        match self {
            Pool::Sqlite(_) => Dialect::Sqlite,
            Pool::Postgres(_) => Dialect::Postgres,
        }
    }

    pub async fn close(&self) {
        on_pool!(self, |p, d| p.close().await)
    }
}

/// `s` as PostgreSQL's text can hold it: a NUL (U+0000), which it cannot, becomes U+FFFD.
/// Texts keep their address (the hash of what was given), so identical ones are still one.
pub(crate) fn pg_text(s: &str) -> std::borrow::Cow<'_, str> {
    if s.contains('\0') {
        std::borrow::Cow::Owned(s.replace('\0', "\u{FFFD}"))
    } else {
        std::borrow::Cow::Borrowed(s)
    }
}

/// [`pg_text`] in PostgreSQL, `s` itself in SQLite.
pub(crate) fn text_in(d: Dialect, s: &str) -> std::borrow::Cow<'_, str> {
    match d {
        Dialect::Sqlite => std::borrow::Cow::Borrowed(s),
        Dialect::Postgres => pg_text(s),
    }
}

/// Whether `e` is a conflict PostgreSQL resolves by aborting one side (a deadlock, a
/// serialization failure), so that the same transaction made again succeeds.
pub(crate) fn is_retryable(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if matches!(d.code().as_deref(), Some("40001") | Some("40P01")))
}

/// Whether `e` is a row pointing at one another transaction removed meanwhile (a task or a
/// text deleted under a write that found it): made again, the write makes the row anew.
pub(crate) fn is_gone_reference(e: &sqlx::Error) -> bool {
    matches!(e, sqlx::Error::Database(d) if d.code().as_deref() == Some("23503"))
}

/// How many times a PostgreSQL transaction aborted by a conflict is made again.
pub(crate) const RETRIES: usize = 5;
