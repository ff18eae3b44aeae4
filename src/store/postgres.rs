//! The experience base's schema in PostgreSQL (`migrations/postgres/`), built in an existing,
//! empty database (never the database itself). Several servers may start at once on it: the
//! migrator holds a PostgreSQL advisory lock from its check to its commit, so one builds the
//! schema and the others find it built.

use super::StoreError;
use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};
use std::str::FromStr;

/// Whether `url` names a PostgreSQL database (`postgres://` or `postgresql://`).
pub fn is_postgres(url: &str) -> bool {
    let lower = url.trim_start().to_ascii_lowercase();
    lower.starts_with("postgres://") || lower.starts_with("postgresql://")
}

/// How long a connection may take to open before the open fails.
pub(crate) const CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Connects to the database at `url` (`options` are more connection settings, such as a
/// `search_path`) and builds or updates the schema.
pub async fn connect_and_migrate(url: &str, options: &[(&str, &str)]) -> Result<PgPool, StoreError> {
    let open = |source| StoreError::Open {
        url: redacted(url),
        source,
    };
    let opts = PgConnectOptions::from_str(url)
        .map_err(open)?
        .options(options.iter().copied());
    let pool = PgPoolOptions::new()
        // The writer, the heartbeat and the readers of the API share these (retrieval has
        // connections of its own, one a planning thread: `retrieval`).
        .max_connections(16)
        // A server that is not there fails the open within this, rather than sqlx's 30 s.
        .acquire_timeout(CONNECT_TIMEOUT)
        .connect_with(opts)
        .await
        .map_err(open)?;
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok(pool)
}

/// Creates the empty database `name` on the server `url` names (connecting to `url`'s own
/// database to do it) and gives its URL: a fresh base for a test or a benchmark. `name` is
/// letters, digits and `_` only.
pub async fn create_database(url: &str, name: &str) -> Result<String, StoreError> {
    use sqlx::Connection;
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        return Err(StoreError::Unsupported {
            url: redacted(url),
            why: format!("\"{name}\" is not a database name of letters, digits and _"),
        });
    }
    let open = |source| StoreError::Open {
        url: redacted(url),
        source,
    };
    let mut admin = sqlx::PgConnection::connect(url).await.map_err(open)?;
    sqlx::query(&format!("CREATE DATABASE \"{name}\""))
        .execute(&mut admin)
        .await?;
    admin.close().await?;
    Ok(database_url(url, name))
}

/// `url` with its database replaced by `name`: the same server, user and settings.
pub fn database_url(url: &str, name: &str) -> String {
    // The path after the authority, before any query.
    let (head, query) = url.split_once('?').map_or((url, None), |(h, q)| (h, Some(q)));
    let authority = head.find("://").map_or(0, |i| i + 3);
    let base = match head[authority..].find('/') {
        Some(slash) => &head[..authority + slash],
        None => head,
    };
    match query {
        Some(q) => format!("{base}/{name}?{q}"),
        None => format!("{base}/{name}"),
    }
}

/// `url` without its password, for messages and logs.
pub fn redacted(url: &str) -> String {
    if !is_postgres(url) {
        return url.to_string();
    }
    hide_password(url)
}

/// `url` with the password of its authority (`user:PASS@`) and of a `password=` setting in its
/// query replaced by `***`, whatever its scheme.
pub fn hide_password(url: &str) -> String {
    let (head, query) = url.split_once('?').map_or((url, None), |(h, q)| (h, Some(q)));
    let head = match (head.find("://"), head.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let user_pass = &head[scheme + 3..at];
            match user_pass.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &head[..scheme + 3], &head[at..]),
                None => head.to_string(),
            }
        }
        _ => head.to_string(),
    };
    match query {
        None => head,
        Some(q) => {
            let settings: Vec<String> = q
                .split('&')
                .map(|kv| match kv.split_once('=') {
                    Some((k, _)) if k.eq_ignore_ascii_case("password") => format!("{k}=***"),
                    _ => kv.to_string(),
                })
                .collect();
            format!("{head}?{}", settings.join("&"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_are_told_apart_and_passwords_kept_out_of_messages() {
        assert!(is_postgres("postgres://u@h/db"));
        assert!(is_postgres("PostgreSQL://u@h:5433/db"));
        assert!(!is_postgres("sqlite://hiermap.db"));
        assert!(!is_postgres("hiermap.db"));
        assert_eq!(redacted("postgres://u:secret@h:5432/db"), "postgres://u:***@h:5432/db");
        assert_eq!(redacted("postgres://u@h/db"), "postgres://u@h/db");
        assert_eq!(redacted("postgres://h/db"), "postgres://h/db");
        assert_eq!(redacted("sqlite:///a:b@c.db"), "sqlite:///a:b@c.db");
        assert_eq!(
            redacted("postgres://u@h/db?sslmode=disable&password=secret"),
            "postgres://u@h/db?sslmode=disable&password=***"
        );
        assert_eq!(hide_password("postgress://u:secret@h/db"), "postgress://u:***@h/db");
        assert_eq!(database_url("postgres://u@h:5/db", "t_1"), "postgres://u@h:5/t_1");
        assert_eq!(
            database_url("postgres://u@h/db?sslmode=disable", "x"),
            "postgres://u@h/x?sslmode=disable"
        );
        assert_eq!(database_url("postgres://h", "x"), "postgres://h/x");
    }
}
