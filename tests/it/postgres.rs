//! The PostgreSQL schema (`migrations/postgres/`) on a real PostgreSQL: `HIERMAP_TEST_POSTGRES`
//! names a database (`.ci/run` starts a throwaway cluster for it); each test builds its schema
//! in a schema of its own there. Without the variable these tests are listed as ignored.

use crate::common::bin::{code, hiermap, stderr, stdout};
use crate::common::server::{Api, Server};
use crate::common::{fixture, fixture_path, plan_refs};
use crate::http_api::{
    blocks_domain, created_id, precedent_ids, precedent_list, start_hard, tower, tower_renamed, used_precedents,
};
use hiermap::store::postgres::connect_and_migrate;
use hiermap::store::{Store, StoreError};
use serde_json::json;
use sqlx::PgPool;
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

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
#[cfg_attr(not(hiermap_postgres), ignore = "needs HIERMAP_TEST_POSTGRES=URL")]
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
#[cfg_attr(not(hiermap_postgres), ignore = "needs HIERMAP_TEST_POSTGRES=URL")]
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

/// A fresh database on the test server, for a test of its own.
fn fresh_database(tag: &str) -> String {
    let name = format!("t_{tag}_{}", std::process::id());
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
        .block_on(async {
            let admin = PgPool::connect(&url()).await.expect("the test database answers");
            sqlx::query(&format!("DROP DATABASE IF EXISTS {name}"))
                .execute(&admin)
                .await
                .unwrap();
            admin.close().await;
            hiermap::store::postgres::create_database(&url(), &name).await.unwrap()
        })
}

/// `hiermap plan` of the tower with `--db url`: its JSON plan.
fn cli_plan(url: &str, problem: &str) -> serde_json::Value {
    let (d, p) = (fixture_path("http/blocks-domain.pddl"), fixture_path(problem));
    let o = hiermap(&["plan", s(&d), s(&p), "--db", url, "--format", "json"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap()
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

/// Whether a PDDL plan (as the API gives it) solves `problem` of the blocks domain.
fn valid_blocks_plan(problem: &str, plan: &serde_json::Value) -> bool {
    let d = hiermap::engine::pddl::parse_domain(&blocks_domain()).unwrap();
    let p = hiermap::engine::pddl::parse_problem(problem, &d).unwrap();
    let plan: hiermap::engine::Plan = serde_json::from_value(plan.clone()).unwrap();
    hiermap::engine::validate::validate(&d, &p, &plan_refs(&plan)).valid
}

/// The acceptance run on one PostgreSQL database: two servers share what they learn
/// (a task planned through A is reused through B, and a renamed variant too); 4 clients × 50
/// mixed posts over both give no 5xx and only valid plans, and both list the same
/// precedents, each once; A killed (-9) with plans acknowledged: B reads every one, and A's
/// unfinished ones become `interrupted` within 60 s; the CLI shares the same base; an export
/// imported into a fresh database gives the same reuse.
#[test]
#[cfg_attr(not(hiermap_postgres), ignore = "needs HIERMAP_TEST_POSTGRES=URL")]
fn two_servers_on_one_database_share_experience_and_outlive_each_other() {
    let url = fresh_database("two");
    let nowhere = std::path::Path::new("/nonexistent");
    let lease = ["--workers", "2", "--lease-s", "3"];
    let mut a = Server::start_on(&url, nowhere, &lease, &[]);
    let b = Server::start_on(&url, nowhere, &lease, &[]);

    let first = a.post_json("/api/tasks", &tower());
    assert_eq!(first.status, 201, "{}", first.text());
    let from_a = precedent_ids(&a);
    assert!(!from_a.is_empty());
    assert_eq!(precedent_ids(&b), from_a, "B reads A's precedents at once");
    for task in [tower(), tower_renamed()] {
        let r = b.post_json("/api/tasks", &task);
        assert_eq!(r.status, 201, "{}", r.text());
        let plan = r.json();
        assert_eq!(plan["stats"]["reused"], true, "{}", plan["stats"]);
        assert!(used_precedents(&plan).is_subset(&from_a), "{}", plan["stats"]);
    }

    // 4 clients × 50 posts, alternating servers: random blocks problems of 3 to 8 blocks
    // (some posted twice) and the towers.
    let servers = [&a, &b];
    std::thread::scope(|scope| {
        for client in 0..4u64 {
            let servers = &servers;
            scope.spawn(move || {
                for k in 0..50u64 {
                    let server = servers[((client + k) % 2) as usize];
                    let problem = match k % 5 {
                        0 => fixture("http/tower-4.pddl"),
                        1 => fixture("http/tower-4-renamed.pddl"),
                        _ => generated(3 + (k % 6), (client * 7 + k) % 23),
                    };
                    let r = server.post_json("/api/tasks", &json!({ "domain": blocks_domain(), "problem": problem }));
                    assert!(r.status < 500, "client {client} post {k}: {} {}", r.status, r.text());
                    let id = created_id(&r);
                    let plan = if r.status == 201 {
                        r.json()
                    } else {
                        server.wait_final(id, LONG)
                    };
                    assert_eq!(plan["status"], "solved", "client {client} post {k}: {plan}");
                    assert!(valid_blocks_plan(&problem, &plan), "client {client} post {k}: {plan}");
                }
            });
        }
    });
    let (on_a, on_b) = (precedent_list(&a), precedent_list(&b));
    assert_eq!(on_a, on_b, "both servers list the same precedents");
    let unique: BTreeSet<&String> = on_a.iter().collect();
    assert_eq!(unique.len(), on_a.len(), "each precedent once");

    // A dies with two plans running and more queued behind them, all acknowledged.
    let mut acknowledged = vec![start_hard(&a, 31), start_hard(&a, 32)];
    for seed in 33..36 {
        let r = a.post_json("/api/tasks", &hard_task(seed));
        assert_eq!(r.status, 202, "{}", r.text());
        acknowledged.push(created_id(&r));
    }
    a.kill9();
    let died = Instant::now();
    for id in &acknowledged {
        let r = b.get(&format!("/api/plans/{id}"));
        assert_eq!(r.status, 200, "plan {id}, acknowledged by A: {}", r.text());
    }
    for id in &acknowledged {
        let p = b.poll(&format!("/api/plans/{id}"), Duration::from_secs(60), |v| {
            v["status"] == "interrupted"
        });
        assert_eq!(p["status"], "interrupted", "{p}");
    }
    let took = died.elapsed();
    assert!(took < Duration::from_secs(60), "{took:?}");
    eprintln!("A's unfinished plans were interrupted {took:?} after it died");

    // The CLI on the same base reuses what the servers learnt.
    let plan = cli_plan(&url, "http/tower-4.pddl");
    assert_eq!(plan["stats"]["reused"], true, "{}", plan["stats"]);

    // The export (from the CLI and from HTTP: the same precedents, counters and times
    // included) imported into a fresh database gives the same reuse.
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("x.json");
    let o = hiermap(&["experience", "--db", &url, "export", s(&file)]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let from_cli: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    let from_http = b.get("/api/experience/export").json();
    assert_eq!(from_cli["precedents"], from_http["precedents"]);
    assert_eq!(from_cli["precedents"].as_array().unwrap().len(), on_b.len());
    let fresh = fresh_database("two_import");
    let o = hiermap(&["experience", "--db", &fresh, "import", s(&file)]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let again = cli_plan(&fresh, "http/tower-4-renamed.pddl");
    assert_eq!(again["stats"]["reused"], true, "{}", again["stats"]);
}

const LONG: Duration = Duration::from_secs(30);

/// A random blocks problem of `blocks` blocks (`hiermap generate blocks`).
fn generated(blocks: u64, seed: u64) -> String {
    let o = hiermap(&[
        "generate",
        "blocks",
        "--blocks",
        &blocks.to_string(),
        "--seed",
        &seed.to_string(),
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    stdout(&o)
}

/// A hard task that must not finish by itself during a test.
fn hard_task(seed: u64) -> serde_json::Value {
    json!({
        "domain": blocks_domain(),
        "problem": generated(60, seed),
        "options": { "time_limit_ms": 120_000, "wait_ms": 0, "use_experience": false },
    })
}
