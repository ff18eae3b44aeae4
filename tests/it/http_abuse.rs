//! The server under attack, end to end (the real `hiermap serve` on a random port): slowloris
//! connections, cross-site writes and DNS rebinding, internal errors, cancel races, a dead
//! peer's plans, the memory budget, foreign database files and out-of-range flags.

use crate::common::fixture;
use crate::common::items;
use crate::common::server::{Api, Server, request, temp_db};
use serde_json::{Value, json};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::process::Command;
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(20);

fn tower() -> Value {
    json!({ "domain": fixture("http/blocks-domain.pddl"), "problem": fixture("http/tower-4.pddl") })
}

/// A random 150-block task: far more than a test's seconds of search.
fn hard_task(seed: u64) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_hiermap"))
        .args(["generate", "blocks", "--blocks", "150", "--seed", &seed.to_string()])
        .output()
        .expect("hiermap generate runs");
    assert!(out.status.success());
    json!({
        "domain": fixture("http/blocks-domain.pddl"),
        "problem": String::from_utf8(out.stdout).unwrap(),
        "options": { "time_limit_ms": 60_000, "wait_ms": 0, "use_experience": false },
    })
}

/// Posts a hard task and waits until it runs; its id.
fn start_hard(s: &Server, seed: u64) -> i64 {
    let r = s.post_json("/api/tasks", &hard_task(seed));
    assert_eq!(r.status, 202, "{}", r.text());
    let id = r.json()["id"].as_i64().unwrap();
    s.poll(&format!("/api/plans/{id}"), LONG, |v| v["status"] == "running");
    id
}

/// `GET /api/health` on a new connection: its status and how long it took.
fn health(addr: &str) -> (u16, Duration) {
    let t = Instant::now();
    let r = request(addr, "GET", "/api/health", &[], None);
    (r.status, t.elapsed())
}

/// Opens `n` connections that each send half a request line and then nothing.
fn slowloris(addr: &str, n: usize) -> Vec<TcpStream> {
    (0..n)
        .filter_map(|_| {
            let mut c = TcpStream::connect(addr).ok()?;
            c.write_all(b"GET /api/hea").ok()?;
            Some(c)
        })
        .collect()
}

/// Health polled every 100 ms while `attack` runs and for `after` more: the slowest answer.
fn health_during(
    addr: &str,
    after: Duration,
    attack: impl FnOnce() -> Vec<TcpStream> + Send,
) -> (Duration, Vec<TcpStream>) {
    std::thread::scope(|sc| {
        let opened = sc.spawn(attack);
        let mut worst = Duration::ZERO;
        let mut until: Option<Instant> = None;
        loop {
            let (status, took) = health(addr);
            assert_eq!(status, 200);
            worst = worst.max(took);
            if until.is_none() && opened.is_finished() {
                until = Some(Instant::now() + after);
            }
            if until.is_some_and(|u| Instant::now() >= u) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        (worst, opened.join().unwrap())
    })
}

/// Whether the server closed `c` (EOF or reset) within `within`.
fn closed_within(c: &mut TcpStream, within: Duration) -> bool {
    c.set_read_timeout(Some(within)).unwrap();
    let mut buf = [0u8; 64];
    match c.read(&mut buf) {
        Ok(0) => true,
        Ok(_) => true,
        Err(e) => !matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut),
    }
}

#[test]
fn slowloris_connections_neither_starve_health_nor_stay_open() {
    let (_dir, db) = temp_db();
    let s = Server::start(&db, &["--header-timeout-s", "3"]);
    let started = Instant::now();
    let (worst, mut held) = health_during(&s.addr, Duration::from_secs(2), || slowloris(&s.addr, 1100));
    assert!(held.len() >= 1000, "the attack opened {} connections", held.len());
    assert!(
        worst < Duration::from_secs(2),
        "health took {worst:?} under 1,100 slowloris connections"
    );
    // Each is closed once its head has been late for the header timeout (3 s).
    let left = Duration::from_secs(6).saturating_sub(started.elapsed()) + Duration::from_secs(1);
    for c in held.iter_mut().take(50) {
        assert!(
            closed_within(c, left),
            "a half-sent request was kept open past the header timeout"
        );
    }
    drop(held);
    assert_eq!(health(&s.addr).0, 200);
}

#[test]
fn past_the_connection_cap_the_oldest_idle_connections_make_room() {
    let (_dir, db) = temp_db();
    // A long header timeout: only the cap can close the attack's connections here.
    let s = Server::start(&db, &["--max-connections", "64", "--header-timeout-s", "600"]);
    let (worst, mut held) = health_during(&s.addr, Duration::from_secs(2), || slowloris(&s.addr, 400));
    assert!(
        worst < Duration::from_secs(2),
        "health took {worst:?} past the connection cap"
    );
    // The oldest were closed to make room, long before their header timeout.
    assert!(closed_within(&mut held[0], Duration::from_secs(2)));
    // A request being served is not closed to make room: an event stream stays open.
    let id = s.post_json("/api/tasks", &hard_task(5)).json()["id"].as_i64().unwrap();
    let mut stream = TcpStream::connect(&s.addr).unwrap();
    write!(
        stream,
        "GET /api/plans/{id}/events HTTP/1.1\r\nHost: {}\r\n\r\n",
        s.addr
    )
    .unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut buf = vec![0u8; 64 * 1024];
    let n = stream.read(&mut buf).unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"));
    let more = slowloris(&s.addr, 200);
    assert_eq!(health(&s.addr).0, 200);
    // Still open and sending (progress events of the running plan), not closed.
    let n = stream.read(&mut buf).expect("the event stream still answers");
    assert!(n > 0, "the event stream was closed to make room");
    drop(more);
}

#[test]
fn json_routes_take_only_json_and_refuse_cross_site_writes() {
    let (_dir, db) = temp_db();
    let s = Server::start(&db, &["--allowed-hosts", "planner.lan,box.lan:9000"]);
    let body = tower().to_string();
    let id = s.post_json("/api/tasks", &tower()).json()["id"].as_i64().unwrap();
    for path in [
        "/api/tasks".to_string(),
        "/api/experience/import".to_string(),
        "/api/validate".to_string(),
        format!("/api/plans/{id}/feedback"),
    ] {
        for ct in [
            Some("text/plain"),
            Some("application/x-www-form-urlencoded"),
            Some("multipart/form-data; boundary=x"),
            None,
        ] {
            let headers: Vec<(&str, &str)> = ct.map(|c| ("Content-Type", c)).into_iter().collect();
            let r = s.request("POST", &path, &headers, Some(body.as_bytes()));
            assert_eq!(r.status, 415, "{path} as {ct:?}: {}", r.text());
            assert_eq!(r.error()["code"], "unsupported_media_type");
        }
    }
    // JSON with a charset, in any case, is JSON.
    let r = s.request(
        "POST",
        "/api/tasks",
        &[("Content-Type", "Application/JSON; charset=utf-8")],
        Some(body.as_bytes()),
    );
    assert_eq!(r.status, 201, "{}", r.text());

    // A write from another site's page: 403, whatever its type; the page's own origin and
    // clients that send no Origin write.
    let json_ct = ("Content-Type", "application/json");
    for origin in [
        "http://evil.example",
        "null",
        "http://localhost:1",
        "https://planner.lan.evil.example",
    ] {
        let r = s.request(
            "POST",
            "/api/tasks",
            &[json_ct, ("Origin", origin)],
            Some(body.as_bytes()),
        );
        assert_eq!(r.status, 403, "{origin}: {}", r.text());
        assert_eq!(r.error()["code"], "forbidden");
        let r = s.request("DELETE", &format!("/api/plans/{id}"), &[("Origin", origin)], None);
        assert_eq!(r.status, 403, "{origin}");
    }
    let own = format!("http://{}", s.addr);
    let r = s.request(
        "POST",
        "/api/tasks",
        &[json_ct, ("Origin", &own)],
        Some(body.as_bytes()),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    // Reading from another origin is not a write (the browser keeps the answer from the page).
    let r = s.request("GET", "/api/health", &[("Origin", "http://evil.example")], None);
    assert_eq!(r.status, 200);
    assert_eq!(s.get(&format!("/api/plans/{id}")).status, 200, "nothing was deleted");

    // DNS rebinding: a loopback server answers only to its loopback names (and the allowed).
    let port = s.addr.rsplit(':').next().unwrap();
    for host in [
        "evil.example".to_string(),
        format!("evil.example:{port}"),
        "localhost:1".to_string(),
    ] {
        let r = raw_request(
            &s.addr,
            &format!("GET /api/health HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
        );
        assert!(r.starts_with("HTTP/1.1 421"), "{host}: {r}");
        assert!(r.contains("misdirected_request"), "{r}");
    }
    for host in [
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
        "planner.lan".to_string(),
        "box.lan:9000".to_string(),
    ] {
        let r = raw_request(
            &s.addr,
            &format!("GET /api/health HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
        );
        assert!(r.starts_with("HTTP/1.1 200"), "{host}: {r}");
    }
    // A page of an allowed name is the server's own.
    let r = s.request(
        "POST",
        "/api/tasks",
        &[json_ct, ("Origin", "http://planner.lan")],
        Some(body.as_bytes()),
    );
    assert_eq!(r.status, 201, "{}", r.text());
}

fn raw_request(addr: &str, text: &str) -> String {
    let mut c = TcpStream::connect(addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    c.write_all(text.as_bytes()).unwrap();
    let mut out = vec![];
    let _ = c.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// `hiermap serve` on a free port with the base at `db`.
fn serve_on(db: &std::path::Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_hiermap"));
    c.args([
        "serve",
        "--addr",
        "127.0.0.1:0",
        "--db",
        &format!("sqlite://{}", db.display()),
    ]);
    c
}

/// `hiermap serve` with `args` must stop at once with exit 2 and a message naming `what`.
fn refused(args: &[&str], what: &str) {
    let (_dir, db) = temp_db();
    let out = serve_on(&db)
        .args(args)
        .env_remove("HIERMAP_API_TOKEN")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(what), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("listening"));
}

#[test]
fn an_empty_token_and_out_of_range_flags_are_refused_at_start() {
    refused(&["--api-token", ""], "token is empty");
    refused(&["--api-token", "  "], "token is empty");
    let max = u64::MAX.to_string();
    for flag in [
        "--grace-s",
        "--queue",
        "--body-limit",
        "--max-time-limit-ms",
        "--workers",
        "--memory-budget-mb",
        "--header-timeout-s",
        "--max-connections",
        "--lease-s",
    ] {
        refused(&[flag, &max], flag);
        refused(&[&format!("{flag}=-1")], flag);
    }
    for (flag, zero) in [
        ("--queue", "0"),
        ("--workers", "0"),
        ("--lease-s", "0"),
        ("--body-limit", "0"),
    ] {
        refused(&[flag, zero], flag);
    }
    // The environment's value too.
    let (_dir, db) = temp_db();
    let out = serve_on(&db).env("HIERMAP_API_TOKEN", "").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn an_internal_error_answers_an_id_not_its_details() {
    let (dir, db) = temp_db();
    // The file is edited under the server: a SQLite base whatever HIERMAP_TEST_BACKEND says.
    let s = Server::start_sqlite(&db, &[]);
    assert_eq!(s.get("/api/precedents").status, 200);
    // The base loses a table under the server's feet.
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.execute_batch("PRAGMA foreign_keys = OFF; DROP TABLE precedents;")
        .unwrap();
    drop(conn);
    for path in ["/api/precedents", "/api/experience/export"] {
        let r = s.get(path);
        assert_eq!(r.status, 500, "{path}: {}", r.text());
        let e = r.error();
        assert_eq!(e["code"], "internal");
        let id = e["details"]["error_id"].as_str().expect("an error id");
        let text = r.text();
        assert!(text.contains(id));
        for secret in [
            "no such table",
            "precedents",
            "sqlite",
            "SELECT",
            &dir.path().display().to_string(),
        ] {
            assert!(
                !text.to_lowercase().contains(&secret.to_lowercase()),
                "{path} leaks '{secret}': {text}"
            );
        }
    }
}

#[test]
fn cancel_is_answered_202_only_for_plans_that_end_cancelled() {
    let (_dir, db) = temp_db();
    let s = Server::start(&db, &["--workers", "1"]);
    // A finished plan: 409, and it stays as it ended.
    let id = s.post_json("/api/tasks", &tower()).json()["id"].as_i64().unwrap();
    let r = s.cancel(id);
    assert_eq!(r.status, 409, "{}", r.text());
    assert_eq!(r.error()["code"], "conflict");
    assert_eq!(s.get(&format!("/api/plans/{id}")).json()["status"], "solved");
    // Short plans cancelled as they finish: every 202 ends `cancelled`, every 409 as it ended.
    let (mut accepted, mut late) = (0, 0);
    for k in 0..40 {
        let mut task = tower();
        task["options"] = json!({ "wait_ms": 0, "use_experience": k % 2 == 0 });
        let r = s.post_json("/api/tasks", &task);
        let id = r.json()["id"].as_i64().unwrap();
        let c = s.cancel(id);
        let end = s.wait_final(id, LONG);
        match c.status {
            202 => {
                accepted += 1;
                assert_eq!(end["status"], "cancelled", "a 202 for a plan that ended {end}");
            }
            409 => {
                late += 1;
                assert_ne!(end["status"], "cancelled", "{end}");
            }
            other => panic!("cancel answered {other}: {}", c.text()),
        }
    }
    // A running plan: 202, then cancelled; asked again while it stops: 202 again or 409.
    let hard = start_hard(&s, 3);
    let r = s.cancel(hard);
    assert_eq!(r.status, 202);
    accepted += 1;
    assert_eq!(s.wait_final(hard, LONG)["status"], "cancelled");
    assert!(accepted > 0 && accepted + late == 41);
}

#[test]
fn a_live_server_marks_a_dead_peers_plans_interrupted_when_its_lease_expires() {
    let (_dir, db) = temp_db();
    // The file is edited under the servers: a SQLite base whatever HIERMAP_TEST_BACKEND says.
    let mut a = Server::start_sqlite(&db, &["--workers", "1", "--lease-s", "2"]);
    let running = start_hard(&a, 11);
    let b = Server::start_sqlite(&db, &["--lease-s", "2"]);
    // A is alive: B leaves its plan alone.
    // As if A ran on another host (its heartbeat keeps the host it started with): only its
    // lease can tell B it is dead.
    let conn = rusqlite::Connection::open(&db).unwrap();
    conn.busy_timeout(Duration::from_secs(10)).unwrap();
    let moved = conn
        .execute("UPDATE instances SET host = 'another-host' WHERE pid = ?1", [a.pid()])
        .unwrap();
    assert_eq!(moved, 1);
    drop(conn);
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(b.get(&format!("/api/plans/{running}")).json()["status"], "running");
    a.kill9();
    let died = Instant::now();
    let p = b.poll(&format!("/api/plans/{running}"), Duration::from_secs(10), |v| {
        v["status"] != "running"
    });
    let took = died.elapsed();
    assert_eq!(p["status"], "interrupted", "{p}");
    // Within the lease (2 s) and one renewal (0.5 s), with a margin for a busy machine.
    assert!(took < Duration::from_secs(4), "marked {took:?} after the peer died");
    assert!(
        took >= Duration::from_millis(900),
        "marked before the lease could expire: {took:?}"
    );
}

#[test]
fn tasks_past_the_memory_budget_get_503_with_retry_after() {
    let (_dir, db) = temp_db();
    // 64 MB: 32 MB for the tasks queued and running, 32 MB for the planning run.
    let s = Server::start(&db, &["--workers", "1", "--memory-budget-mb", "64", "--queue", "1000"]);
    let running = start_hard(&s, 7);
    // A valid task of ~300 KB (a long comment): charged ~24 MB from before it is read.
    let mut big = tower();
    let problem = big["problem"].as_str().unwrap().to_string();
    big["problem"] = json!(format!("{problem}\n; {}\n", "x".repeat(300_000)));
    big["options"] = json!({ "wait_ms": 0 });
    let first = s.post_json("/api/tasks", &big);
    assert_eq!(first.status, 202, "{}", first.text());
    let r = s.post_json("/api/tasks", &big);
    assert_eq!(r.status, 503, "{}", r.text());
    assert_eq!(r.header("retry-after"), Some("2"));
    let e = r.error();
    assert_eq!(e["code"], "unavailable");
    assert!(e["message"].as_str().unwrap().contains("memory budget"), "{e}");
    // Small tasks still fit.
    let mut small = tower();
    small["options"] = json!({ "wait_ms": 0 });
    assert_eq!(s.post_json("/api/tasks", &small).status, 202);
    // Once the queued and running tasks are done, their memory is free again.
    assert_eq!(s.cancel(running).status, 202);
    let queued = first.json()["id"].as_i64().unwrap();
    s.wait_final(queued, LONG);
    let again = s.post_json("/api/tasks", &big);
    assert!(matches!(again.status, 201 | 202), "{}", again.text());
}

#[test]
fn a_foreign_database_file_is_refused_and_left_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("other.db");
    let conn = rusqlite::Connection::open(&other).unwrap();
    conn.execute_batch(
        "CREATE TABLE notes (id INTEGER PRIMARY KEY, text TEXT); INSERT INTO notes (text) VALUES ('mine');",
    )
    .unwrap();
    drop(conn);
    let text = dir.path().join("notes.txt");
    std::fs::write(&text, "not a database at all\n".repeat(100)).unwrap();
    // Another program's sqlx migrations.
    let sqlx_app = dir.path().join("app.db");
    let conn = rusqlite::Connection::open(&sqlx_app).unwrap();
    conn.execute_batch(
        "CREATE TABLE _sqlx_migrations (version BIGINT PRIMARY KEY, description TEXT NOT NULL,
            installed_on TIMESTAMP NOT NULL DEFAULT CURRENT_TIMESTAMP, success BOOLEAN NOT NULL,
            checksum BLOB NOT NULL, execution_time BIGINT NOT NULL);
         INSERT INTO _sqlx_migrations VALUES (1, 'users', CURRENT_TIMESTAMP, 1, x'00', 1);
         CREATE TABLE users (id INTEGER PRIMARY KEY);",
    )
    .unwrap();
    drop(conn);
    for file in [&other, &text, &sqlx_app] {
        let before = std::fs::read(file).unwrap();
        let out = serve_on(file).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{}: served", file.display());
        assert!(err.contains("not a hiermap experience base"), "{err}");
        assert!(err.contains("left unchanged"), "{err}");
        assert_eq!(std::fs::read(file).unwrap(), before, "{} was modified", file.display());
        for side in ["-wal", "-shm", "-journal"] {
            let mut p = file.as_os_str().to_owned();
            p.push(side);
            assert!(
                !std::path::Path::new(&p).exists(),
                "{side} left beside {}",
                file.display()
            );
        }
    }
    // A hiermap base opens again, and an empty file becomes one.
    let (_d, db) = temp_db();
    drop(Server::start(&db, &[]));
    drop(Server::start(&db, &[]));
    let empty = dir.path().join("empty.db");
    std::fs::write(&empty, b"").unwrap();
    drop(Server::start(&empty, &[]));
}

#[test]
fn a_plans_map_is_built_once_and_read_in_parallel_from_the_cache() {
    let (_dir, db) = temp_db();
    let s = Server::start(&db, &[]);
    let parse = |rel: &str| -> Value { serde_json::from_str(&fixture(rel)).unwrap() };
    let task = json!({ "domain": parse("http/spatial-domain.json"), "problem": parse("http/spatial-room.json") });
    let r = s.post_json("/api/tasks", &task);
    assert_eq!(r.status, 201, "{}", r.text());
    let id = r.json()["id"].as_i64().unwrap();
    let path = format!("/api/plans/{id}/map");
    let bodies: Vec<(u16, Vec<u8>)> = std::thread::scope(|sc| {
        let reads: Vec<_> = (0..4)
            .map(|_| {
                sc.spawn(|| {
                    let r = s.get(&path);
                    (r.status, r.body)
                })
            })
            .collect();
        reads.into_iter().map(|t| t.join().unwrap()).collect()
    });
    for (status, body) in &bodies {
        assert_eq!(*status, 200);
        assert_eq!(body, &bodies[0].1, "every read gives the same map");
    }
    let map: Value = serde_json::from_slice(&bodies[0].1).unwrap();
    assert!(map.is_object(), "{map}");
    // Deleted: its map goes with it.
    assert_eq!(s.delete(&format!("/api/plans/{id}")).status, 204);
    assert_eq!(s.get(&path).status, 404);
}

/// An imported plan record whose check cannot finish (a quantifier over 60⁶ bindings in the
/// record's own domain) is checked under the request's time and kept `unverified`; the
/// import answers in time and the server stays responsive meanwhile.
#[test]
fn an_import_whose_plans_cannot_be_checked_in_time_keeps_them_unverified() {
    let (_dir, db) = temp_db();
    let a = Server::start(&db, &["--workers", "1"]);
    let mut t = tower();
    t["options"] = json!({ "wait_ms": 20_000 });
    let r = a.post_json("/api/tasks", &t);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["status"], "solved");
    let mut doc = a.get("/api/experience/export").json();
    let record = &mut doc["plans"][0];
    // A record may carry its task's text (the base's own records carry the names): then the
    // import checks the plan against it.
    let domain = fixture("http/blocks-domain.pddl");
    record["domain"] = json!(
        domain
            .replace("(:types block)", "(:types block obj)")
            .replace(
                "(holding ?x - block))",
                "(holding ?x - block) (q ?a ?b ?c ?d ?e ?f - obj))"
            )
            // One atom reads all six variables: no binding of a part of them decides it.
            .replace(
                ":precondition (and (clear ?x) (ontable ?x) (handempty))",
                ":precondition (and (clear ?x) (ontable ?x) (handempty)
                   (forall (?a ?b ?c ?d ?e ?f - obj) (not (q ?a ?b ?c ?d ?e ?f))))"
            )
    );
    assert_ne!(record["domain"].as_str().unwrap(), domain, "the bomb is in the domain");
    let problem = fixture("http/tower-4.pddl");
    let objs: Vec<String> = (0..60).map(|i| format!("o{i}")).collect();
    record["problem"] = json!(problem.replace(
        "(:objects a b c d - block)",
        &format!("(:objects a b c d - block {} - obj)", objs.join(" "))
    ));
    assert_ne!(record["problem"].as_str().unwrap(), problem);
    let (_dir2, db2) = temp_db();
    let b = Server::start(&db2, &["--workers", "1"]);
    let addr = b.addr.clone();
    let watcher = std::thread::spawn(move || {
        (0..20)
            .map(|_| {
                std::thread::sleep(Duration::from_millis(250));
                health(&addr).1
            })
            .max()
            .unwrap()
    });
    let t0 = Instant::now();
    let r = b.post_json("/api/experience/import", &doc);
    let took = t0.elapsed();
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["plans_added"], 1);
    // The request's time is 10 s.
    assert!(took < Duration::from_secs(12), "the import took {took:?}");
    assert!(watcher.join().unwrap() < Duration::from_secs(2));
    let plans = b.get("/api/plans?limit=5").json();
    let statuses: Vec<&Value> = items(&plans["plans"]).map(|p| &p["status"]).collect();
    assert_eq!(statuses, [&json!("unverified")], "{plans}");
}

/// An import takes its share of the memory budget before it is read, as a task does.
#[test]
fn an_import_past_the_memory_budget_gets_503() {
    let (_dir, db) = temp_db();
    // 16 MB: 8 MB for what is queued and being read.
    let s = Server::start(&db, &["--workers", "1", "--memory-budget-mb", "16"]);
    let empty = json!({ "format": "hiermap-experience", "version": 1, "precedents": [] });
    assert_eq!(s.post_json("/api/experience/import", &empty).status, 200);
    // ~200 KB of whitespace is valid JSON, and is charged ~16 MB before it is read: alone
    // it is let in (a budget smaller than one document would refuse it for ever), beside a
    // running task it is not.
    let mut big = empty.to_string();
    big.insert_str(1, &" ".repeat(200_000));
    assert_eq!(s.post_raw("/api/experience/import", big.as_bytes()).status, 200);
    let running = start_hard(&s, 11);
    let r = s.post_raw("/api/experience/import", big.as_bytes());
    assert_eq!(r.status, 503, "{}", r.text());
    assert_eq!(r.header("retry-after"), Some("2"));
    assert!(r.error()["message"].as_str().unwrap().contains("memory budget"));
    assert_eq!(
        s.post_json("/api/experience/import", &empty).status,
        200,
        "small ones still fit"
    );
    let cancel = s.cancel(running);
    assert_eq!(cancel.status, 202);
    s.wait_final(running, LONG);
    assert_eq!(
        s.post_raw("/api/experience/import", big.as_bytes()).status,
        200,
        "the share is given back"
    );
}
