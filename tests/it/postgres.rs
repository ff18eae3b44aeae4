//! The PostgreSQL schema (`migrations/postgres/`) on a real PostgreSQL: `HIERMAP_TEST_POSTGRES`
//! names a database (`.ci/run` starts a throwaway cluster for it); each test builds its schema
//! in a schema of its own there. Without the variable these tests are listed as ignored.

use hiermap::store::postgres::connect_and_migrate;
use hiermap::store::{Store, StoreError};
use sqlx::PgPool;

fn url() -> String {
    std::env::var("HIERMAP_TEST_POSTGRES").expect("HIERMAP_TEST_POSTGRES names a database")
}

/// A fresh, empty schema of the test database, and the connection setting that makes it the
/// one written to.
async fn fresh_schema(tag: &str) -> String {
    let name = format!("t_{tag}_{}", std::process::id());
    let admin = PgPool::connect(&url()).await.expect("the test database answers");
    sqlx::query(&format!("DROP SCHEMA IF EXISTS {name} CASCADE"))
        .execute(&admin)
        .await
        .unwrap();
    sqlx::query(&format!("CREATE SCHEMA {name}"))
        .execute(&admin)
        .await
        .unwrap();
    admin.close().await;
    name
}

async fn open(schema: &str) -> PgPool {
    connect_and_migrate(&url(), &[("search_path", schema)])
        .await
        .expect("the schema is built")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(
    not(hiermap_postgres),
    ignore = "set HIERMAP_TEST_POSTGRES=URL (a PostgreSQL database) to run"
)]
async fn two_servers_starting_at_once_on_an_empty_database_both_come_up() {
    let schema = fresh_schema("start").await;
    let (a, b) = tokio::join!(open(&schema), open(&schema));
    let tables: Vec<String> =
        sqlx::query_scalar("SELECT table_name::text FROM information_schema.tables WHERE table_schema = $1 ORDER BY 1")
            .bind(&schema)
            .fetch_all(&a)
            .await
            .unwrap();
    for t in [
        "contents",
        "plans",
        "precedent_keys",
        "precedents",
        "tasks",
        "instances",
        "feedback",
    ] {
        assert!(tables.iter().any(|x| x == t), "{t} in {tables:?}");
    }
    let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
        .fetch_one(&b)
        .await
        .unwrap();
    assert_eq!(applied, 1, "the migration ran once");
    // A third start finds it built.
    open(&schema).await.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[cfg_attr(
    not(hiermap_postgres),
    ignore = "set HIERMAP_TEST_POSTGRES=URL (a PostgreSQL database) to run"
)]
async fn counters_ids_and_texts_hold_under_concurrent_writers() {
    let schema = fresh_schema("writes").await;
    let (a, b) = tokio::join!(open(&schema), open(&schema));
    let hash = vec![7u8; 32];
    let mut writers = vec![];
    for k in 0..8 {
        let pool = if k % 2 == 0 { a.clone() } else { b.clone() };
        let hash = hash.clone();
        writers.push(tokio::spawn(async move {
            let mut ids = vec![];
            for _ in 0..25 {
                // The same precedent saved by everyone: one row, every save counted.
                sqlx::query(
                    "INSERT INTO precedents (id, domain, roles, conditions, effects, columns) VALUES ('p', 'd', '[]', '[]', '[]', '[]')
                     ON CONFLICT (id) DO UPDATE SET saved = precedents.saved + 1",
                )
                .execute(&pool)
                .await
                .unwrap();
                sqlx::query("INSERT INTO contents (hash, text) VALUES ($1, 'the task') ON CONFLICT (hash) DO NOTHING")
                    .bind(&hash)
                    .execute(&pool)
                    .await
                    .unwrap();
                let task: i64 = sqlx::query_scalar(
                    "INSERT INTO tasks (kind, domain_hash, problem_hash) VALUES ('pddl', $1, $1)
                     ON CONFLICT (kind, domain_hash, problem_hash) DO UPDATE SET kind = EXCLUDED.kind RETURNING id",
                )
                .bind(&hash)
                .fetch_one(&pool)
                .await
                .unwrap();
                let id: i64 = sqlx::query_scalar(
                    "INSERT INTO plans (task_id, status, length, planning_ms, reused, created_at)
                     VALUES ($1, 'queued', 0, 0, false, '2026-12-24T00:00:00.000Z') RETURNING id",
                )
                .bind(task)
                .fetch_one(&pool)
                .await
                .unwrap();
                ids.push(id);
            }
            ids
        }));
    }
    let mut ids = vec![];
    for w in writers {
        ids.extend(w.await.unwrap());
    }
    let saved: i64 = sqlx::query_scalar("SELECT saved FROM precedents WHERE id = 'p'")
        .fetch_one(&a)
        .await
        .unwrap();
    assert_eq!(saved, 200, "no save lost");
    let n = ids.len();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), n, "plan ids are unique across servers");
    let counts: (i64, i64) = sqlx::query_as("SELECT (SELECT COUNT(*) FROM contents), (SELECT COUNT(*) FROM tasks)")
        .fetch_one(&b)
        .await
        .unwrap();
    assert_eq!(counts, (1, 1), "one text and one task for 200 identical posts");
    // A text a task points at cannot be deleted from under it.
    assert!(sqlx::query("DELETE FROM contents").execute(&a).await.is_err());
}

/// A PostgreSQL server that is not there fails the open with a message that names the base,
/// without the password.
#[tokio::test]
async fn a_postgres_base_that_is_not_there_fails_clearly() {
    let started = std::time::Instant::now();
    let e = Store::open("postgres://me:secret@127.0.0.1:1/db")
        .await
        .err()
        .expect("no server listens on port 1");
    assert!(matches!(e, StoreError::Open { .. }), "{e}");
    let text = e.to_string();
    assert!(
        text.contains("postgres://me:***@127.0.0.1:1/db") && !text.contains("secret"),
        "{text}"
    );
    assert!(started.elapsed().as_secs() < 15, "{:?}", started.elapsed());
}
