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
        .max_connections(8)
        .connect_with(opts)
        .await
        .map_err(open)?;
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok(pool)
}

/// `url` without its password, for messages and logs.
pub fn redacted(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let user_pass = &url[scheme + 3..at];
            match user_pass.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &url[..scheme + 3], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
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
    }
}
