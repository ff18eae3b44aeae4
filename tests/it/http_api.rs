//! The HTTP API end to end: the real `hiermap serve` on a random port and a temporary SQLite
//! file, talked to over HTTP/1.1 — every endpoint, every error status, event streams,
//! cancellation, the time limit, the token, restart persistence and shared experience.

use crate::common::app::App;
use crate::common::fixture;
use crate::common::items;
use crate::common::server::{Api, Response, Server, metric, temp_db};
use serde_json::{Value, json};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

const LONG: Duration = Duration::from_secs(20);

pub(crate) fn blocks_domain() -> String {
    fixture("http/blocks-domain.pddl")
}

/// A PDDL task body on the blocks domain.
fn blocks_task(problem: &str) -> Value {
    json!({ "domain": blocks_domain(), "problem": problem })
}

pub(crate) fn tower() -> Value {
    blocks_task(&fixture("http/tower-4.pddl"))
}

pub(crate) fn tower_renamed() -> Value {
    blocks_task(&fixture("http/tower-4-renamed.pddl"))
}

fn spatial_task() -> Value {
    let parse = |rel: &str| -> Value { serde_json::from_str(&fixture(rel)).unwrap() };
    json!({ "domain": parse("http/spatial-domain.json"), "problem": parse("http/spatial-room.json") })
}

/// A random 60-block problem (as `hiermap generate blocks` prints it): many seconds of search.
fn hard_problem(seed: u64) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_hiermap"))
        .args(["generate", "blocks", "--blocks", "60", "--seed", &seed.to_string()])
        .output()
        .expect("hiermap generate runs");
    assert!(out.status.success());
    String::from_utf8(out.stdout).unwrap()
}

/// A hard task that must not finish by itself during a test.
fn hard_task(seed: u64) -> Value {
    json!({
        "domain": blocks_domain(),
        "problem": hard_problem(seed),
        "name": format!("hard-{seed}"),
        "options": { "time_limit_ms": 60_000, "wait_ms": 0, "use_experience": false },
    })
}

fn with_options(mut task: Value, options: Value) -> Value {
    task["options"] = options;
    task
}

/// The id a 201/202 answer gives, checked against its Location header.
pub(crate) fn created_id(r: &Response) -> i64 {
    let v = r.json();
    let id = v["id"].as_i64().unwrap_or_else(|| panic!("an id: {v}"));
    assert_eq!(r.header("location"), Some(format!("/api/plans/{id}").as_str()));
    id
}

/// Posts a task that must be planned within the default wait: 201 and the plan.
fn plan_now(s: &impl Api, task: &Value) -> Value {
    let r = s.post_json("/api/tasks", task);
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/json"));
    created_id(&r);
    r.json()
}

/// Posts a hard task (202) and waits until a planning thread runs it; its id.
pub(crate) fn start_hard(s: &impl Api, seed: u64) -> i64 {
    let r = s.post_json("/api/tasks", &hard_task(seed));
    assert_eq!(r.status, 202, "{}", r.text());
    let id = created_id(&r);
    assert!(matches!(r.json()["status"].as_str(), Some("queued" | "running")));
    s.poll(&format!("/api/plans/{id}"), LONG, |v| v["status"] == "running");
    id
}

pub(crate) fn precedent_ids(s: &impl Api) -> BTreeSet<String> {
    precedent_list(s).into_iter().collect()
}

/// The ids of the precedents as listed, in the list's order (one page of 500).
pub(crate) fn precedent_list(s: &impl Api) -> Vec<String> {
    let r = s.get("/api/precedents?limit=500");
    assert_eq!(r.status, 200, "{}", r.text());
    let v = r.json();
    assert!(v["next_cursor"].is_null(), "one page holds them all: {v}");
    v["precedents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect()
}

pub(crate) fn used_precedents(plan: &Value) -> BTreeSet<String> {
    plan["stats"]["precedents_used"]
        .as_array()
        .unwrap_or_else(|| panic!("stats.precedents_used: {plan}"))
        .iter()
        .map(|p| p.as_str().unwrap().to_string())
        .collect()
}

#[test]
fn tasks_of_every_kind_are_planned_and_read_back() {
    let s = App::configured(|c, _| c.workers = 2);

    let p = plan_now(&s, &tower());
    assert_eq!(p["status"], "solved");
    assert_eq!(p["kind"], "pddl");
    assert_eq!(p["name"], "tower-4", "the problem's name by default");
    assert_eq!(p["steps"].as_array().unwrap().len(), 6);
    assert!(p["created_at"].as_str().is_some_and(|t| t.starts_with("20")), "{p}");
    assert_eq!(p["stats"]["reused"], false, "an empty base has nothing to reuse");
    let id = p["id"].as_i64().unwrap();

    let r = s.get(&format!("/api/plans/{id}"));
    assert_eq!(r.status, 200);
    let g = r.json();
    for k in [
        "id",
        "name",
        "created_at",
        "status",
        "kind",
        "steps",
        "subplans",
        "explanation",
        "stats",
    ] {
        assert_eq!(g[k], p[k], "GET gives the posted plan's {k}");
    }
    assert!(g["steps"][0]["explanation"].as_str().is_some_and(|e| !e.is_empty()));

    let sp = plan_now(&s, &with_options(spatial_task(), json!({ "save_experience": false })));
    assert_eq!(sp["status"], "solved", "{sp}");
    assert_eq!(sp["kind"], "spatial");
    assert_eq!(sp["name"], "room: past one table to the window");
    assert!(!sp["steps"].as_array().unwrap().is_empty());
    assert_eq!(s.get(&format!("/api/plans/{}", sp["id"])).json()["kind"], "spatial");

    let ma = plan_now(
        &s,
        &json!({
            "domain": fixture("blocks-ma/domain.pddl"),
            "problem": fixture("blocks-ma/p01.pddl"),
            "name": "two agents",
        }),
    );
    assert_eq!(ma["status"], "solved", "{ma}");
    assert_eq!(ma["name"], "two agents");
    // The plan JSON keeps the CLI's kind (pddl); the API's summaries tell multi-agent apart.
    assert_eq!(ma["kind"], "pddl");
    let listed = s.get("/api/plans?kind=multi-agent").json();
    assert_eq!(listed["plans"].as_array().unwrap().len(), 1, "{listed}");
    assert_eq!(listed["plans"][0]["id"], ma["id"]);
    // Big blocks only a1 may hold, small ones only a2: both act (a1 speaks as "I").
    let steps = ma["steps"].as_array().unwrap();
    let actors: BTreeSet<&str> = steps.iter().filter_map(|st| st["args"][0].as_str()).collect();
    assert_eq!(actors, BTreeSet::from(["a1", "a2"]), "{ma}");
    let agents: BTreeSet<&str> = steps.iter().filter_map(|st| st["agent"].as_str()).collect();
    assert_eq!(agents.len(), 2, "{agents:?}");

    // Not done within `wait_ms: 0`: 202 with the id and Location, then polled until done.
    let r = s.post_json(
        "/api/tasks",
        &with_options(
            blocks_task(&hard_problem(3)),
            json!({ "wait_ms": 0, "time_limit_ms": 300 }),
        ),
    );
    assert_eq!(r.status, 202, "{}", r.text());
    let late = created_id(&r);
    assert!(matches!(r.json()["status"].as_str(), Some("queued" | "running")));
    let done = s.wait_final(late, LONG);
    assert_eq!(done["status"], "timeout", "a 300 ms limit on a 60-block task: {done}");
    assert!(done["finished_at"].is_string() || done["stats"].is_object(), "{done}");

    let r = s.get("/api/plans/999999");
    assert_eq!(r.status, 404);
    assert_eq!(r.error()["code"], "not_found");
    assert_eq!(s.get("/api/plans/not-a-number").status, 404);
}

#[test]
fn plans_are_listed_newest_first_filtered_and_paginated() {
    let s = App::new();
    let mut posted = vec![];
    for k in 0..7 {
        let name = if k % 2 == 0 {
            format!("Alpha job {k}")
        } else {
            format!("beta job {k}")
        };
        let mut t = tower();
        t["name"] = json!(name);
        posted.push(plan_now(&s, &t)["id"].as_i64().unwrap());
    }
    let spatial = plan_now(&s, &spatial_task())["id"].as_i64().unwrap();
    posted.push(spatial);

    // Pages of 3, following next_cursor: every plan once, newest first.
    let mut seen = vec![];
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let path = match &cursor {
            Some(c) => format!("/api/plans?limit=3&cursor={c}"),
            None => "/api/plans?limit=3".to_string(),
        };
        let r = s.get(&path);
        assert_eq!(r.status, 200, "{}", r.text());
        let v = r.json();
        let page = v["plans"].as_array().unwrap();
        assert!(page.len() <= 3);
        for p in page {
            for k in [
                "id",
                "name",
                "kind",
                "status",
                "created_at",
                "length",
                "planning_ms",
                "reused",
            ] {
                assert!(!p[k].is_null(), "summary field {k}: {p}");
            }
            seen.push(p["id"].as_i64().unwrap());
        }
        pages += 1;
        match v["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
        assert!(pages < 10, "pagination does not end");
    }
    assert_eq!(pages, 3, "8 plans in pages of 3");
    let mut expected = posted.clone();
    expected.reverse();
    assert_eq!(seen, expected, "newest first, each plan once");

    let ids = |path: &str| -> Vec<i64> {
        let r = s.get(path);
        assert_eq!(r.status, 200, "{path}: {}", r.text());
        r.json()["plans"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["id"].as_i64().unwrap())
            .collect()
    };
    assert_eq!(ids("/api/plans?kind=spatial"), vec![spatial]);
    assert_eq!(ids("/api/plans?kind=pddl&limit=100").len(), 7);
    assert_eq!(ids("/api/plans?status=solved&limit=100").len(), 8);
    assert!(ids("/api/plans?status=timeout").is_empty());
    // `q`: part of the name, case-insensitive.
    let alpha: Vec<i64> = [6, 4, 2, 0].iter().map(|&k| posted[k]).collect();
    assert_eq!(ids("/api/plans?q=alpha&limit=100"), alpha);
    assert_eq!(ids("/api/plans?q=BETA&kind=pddl&status=solved&limit=2").len(), 2);

    for bad in ["status=done", "kind=lisp", "limit=0", "limit=x", "cursor=-4"] {
        let r = s.get(&format!("/api/plans?{bad}"));
        assert_eq!(r.status, 422, "{bad}: {}", r.text());
        assert!(r.error()["details"]["path"].as_str().unwrap().starts_with("query."));
    }
}

#[test]
fn events_stream_state_progress_then_done_and_a_late_client_gets_state_then_done() {
    let s = App::new();
    let task = with_options(
        blocks_task(&hard_problem(5)),
        json!({ "wait_ms": 0, "time_limit_ms": 1200, "use_experience": false }),
    );
    let r = s.post_json("/api/tasks", &task);
    assert_eq!(r.status, 202, "{}", r.text());
    let id = created_id(&r);

    let started = Instant::now();
    let (r, events) = s.events(&format!("/api/plans/{id}/events"));
    assert_eq!(r.status, 200);
    assert!(r.header("content-type").unwrap().starts_with("text/event-stream"));
    let names: Vec<&str> = events.iter().map(|e| e.event.as_str()).collect();
    assert!(names.len() >= 3, "state, progress…, done: {names:?}");
    assert_eq!(names[0], "state");
    assert_eq!(*names.last().unwrap(), "done");
    assert!(names[1..names.len() - 1].iter().all(|n| *n == "progress"), "{names:?}");
    let first = events[0].json();
    assert_eq!(first["id"], id);
    assert!(
        matches!(first["status"].as_str(), Some("queued" | "running")),
        "{first}"
    );
    // Progress in time order, with the search's figures (the first event after `state` may
    // only say that the plan now runs; each search phase counts its own expansions).
    let (mut last_ms, mut expanded, mut updates) = (0.0, 0, 0);
    for e in &events[1..events.len() - 1] {
        let v = e.json();
        assert_eq!(v["status"], "running");
        let p = &v["progress"];
        if p.is_null() && updates == 0 {
            continue;
        }
        let ms = p["elapsed_ms"].as_f64().unwrap_or_else(|| panic!("{v}"));
        assert!(ms >= last_ms, "progress in time order: {v}");
        assert!(p["best_distance"].is_u64() && p["generated"].is_u64(), "{v}");
        expanded = expanded.max(p["expanded"].as_u64().unwrap());
        last_ms = ms;
        updates += 1;
    }
    assert!(updates >= 2 && expanded > 0, "progress while planning: {names:?}");
    let done = events.last().unwrap().json();
    assert_eq!(done["status"], "timeout", "{done}");
    assert!(
        started.elapsed() < Duration::from_secs(15),
        "the stream ends with the plan"
    );

    // A late client: the state now, then done, then the stream ends.
    let (_, late) = s.events(&format!("/api/plans/{id}/events"));
    let names: Vec<&str> = late.iter().map(|e| e.event.as_str()).collect();
    assert_eq!(names, ["state", "done"]);
    assert_eq!(late[0].json()["status"], "timeout");
    assert_eq!(late[1].json()["status"], "timeout");

    // A quick solved plan: done carries its length.
    let p = plan_now(&s, &tower());
    let (_, evs) = s.events(&format!("/api/plans/{}/events", p["id"]));
    assert_eq!(evs.len(), 2);
    let d = evs[1].json();
    assert_eq!((d["status"].as_str(), d["length"].as_u64()), (Some("solved"), Some(6)));

    let r = s.get("/api/plans/424242/events");
    assert_eq!(r.status, 404);
    assert_eq!(r.error()["code"], "not_found");
}

#[test]
fn a_long_plan_is_cancelled_quickly_then_deleted() {
    let (_dir, db) = temp_db();
    let s = Server::start(&db, &["--workers", "1"]);
    let id = start_hard(&s, 7);
    let asked = Instant::now();
    let r = s.cancel(id);
    assert_eq!(r.status, 202, "{}", r.text());
    assert_eq!(r.json()["id"], id);
    let p = s.wait_final(id, LONG);
    let took = asked.elapsed();
    assert_eq!(p["status"], "cancelled", "{p}");
    assert!(took < Duration::from_secs(3), "cancelled in {took:?}");

    let r = s.cancel(id);
    assert_eq!(r.status, 409, "cancelling a finished plan: {}", r.text());
    assert_eq!(r.error()["code"], "conflict");
    let r = s.request("POST", "/api/plans/777777/cancel", &[], None);
    assert_eq!(r.status, 404);

    // A solved plan cannot be cancelled either; deleting it: 204, then it is gone.
    let solved = plan_now(&s, &tower())["id"].as_i64().unwrap();
    assert_eq!(s.cancel(solved).status, 409);
    for gone in [id, solved] {
        let r = s.delete(&format!("/api/plans/{gone}"));
        assert_eq!(r.status, 204, "{}", r.text());
        assert!(r.body.is_empty());
        assert_eq!(s.get(&format!("/api/plans/{gone}")).status, 404);
        assert_eq!(s.get(&format!("/api/plans/{gone}/events")).status, 404);
        let r = s.delete(&format!("/api/plans/{gone}"));
        assert_eq!(r.status, 404);
        assert_eq!(r.error()["code"], "not_found");
    }
    assert!(s.get("/api/plans").json()["plans"].as_array().unwrap().is_empty());
    // A deleted plan's id is never given again.
    let next = plan_now(&s, &tower())["id"].as_i64().unwrap();
    assert!(next > id.max(solved), "{next} after deleting {id} and {solved}");
    assert_eq!(s.delete(&format!("/api/plans/{next}")).status, 204);

    // Deleting a running plan stops it too, and it is gone at once.
    let running = start_hard(&s, 8);
    assert_eq!(s.delete(&format!("/api/plans/{running}")).status, 204);
    assert_eq!(s.get(&format!("/api/plans/{running}")).status, 404);
    assert_eq!(s.get(&format!("/api/plans/{running}/events")).status, 404);
    // Even while its poster still waits for it (the answer it gets is not kept).
    let addr = s.addr.clone();
    let mut waiting = hard_task(9);
    waiting["options"]["wait_ms"] = json!(30_000);
    let poster = std::thread::spawn(move || {
        crate::common::server::request(
            &addr,
            "POST",
            "/api/tasks",
            &[("Content-Type", "application/json")],
            Some(waiting.to_string().as_bytes()),
        )
    });
    let listed = s.poll("/api/plans?status=running", LONG, |v| v["plans"][0]["name"] == "hard-9");
    let doomed = listed["plans"][0]["id"].as_i64().unwrap();
    assert_eq!(s.delete(&format!("/api/plans/{doomed}")).status, 204);
    let r = poster.join().unwrap();
    assert_eq!(r.status, 201, "{}", r.text());
    assert_eq!(r.json()["status"], "cancelled");
    assert_eq!(s.get(&format!("/api/plans/{doomed}")).status, 404);
    let idle = s.poll("/api/health", LONG, |h| h["queue"]["running"] == 0);
    assert_eq!(idle["queue"]["waiting"], 0);
}

#[test]
fn precedents_are_listed_read_deleted_exported_and_imported() {
    let (_dir, db) = temp_db();
    let a = Server::start(&db, &[]);
    let first = plan_now(&a, &tower());
    assert_eq!(first["stats"]["reused"], false);
    let saved = precedent_ids(&a);
    assert!(!saved.is_empty(), "a solved plan leaves precedents");

    // A second client's similar task (objects renamed) reuses the first's precedents.
    let second = plan_now(&a, &tower_renamed());
    assert_eq!(second["status"], "solved");
    assert_eq!(second["stats"]["reused"], true, "{}", second["stats"]);
    let used = used_precedents(&second);
    assert!(!used.is_empty() && used.is_subset(&saved), "{used:?} of {saved:?}");
    assert_eq!(
        second["steps"][0]["args"][0], "blue",
        "the plan is in the new task's names"
    );
    // Without experience, nothing is reused.
    let cold = plan_now(&a, &with_options(tower_renamed(), json!({ "use_experience": false })));
    assert_eq!(cold["stats"]["reused"], false);
    let saved = precedent_ids(&a);

    let list = a.get("/api/precedents?limit=1");
    assert_eq!(list.status, 200);
    let page = list.json();
    assert_eq!(page["precedents"].as_array().unwrap().len(), 1);
    assert!(page["next_cursor"].is_string(), "{page}");
    let next = a.get(&format!(
        "/api/precedents?limit=500&cursor={}",
        page["next_cursor"].as_str().unwrap()
    ));
    assert_eq!(next.json()["precedents"].as_array().unwrap().len(), saved.len() - 1);
    let by_domain = a.get("/api/precedents?domain=blocks").json();
    assert_eq!(by_domain["precedents"].as_array().unwrap().len(), saved.len());
    assert!(
        a.get("/api/precedents?domain=nosuchdomain").json()["precedents"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    assert_eq!(a.get("/api/precedents?limit=0").status, 422);

    let one = used.iter().next().unwrap();
    let r = a.get(&format!("/api/precedents/{one}"));
    assert_eq!(r.status, 200, "{}", r.text());
    let p = r.json();
    assert_eq!(p["id"], one.as_str());
    for k in ["conditions", "effects", "columns", "used_by"] {
        assert!(p[k].as_array().is_some_and(|a| !a.is_empty()), "{k}: {p}");
    }
    assert!(p["used"].as_u64().unwrap() >= 1);
    assert!(
        p["used_by"]
            .as_array()
            .unwrap()
            .iter()
            .any(|u| u["plan"] == second["id"]),
        "used_by names the plan that reused it: {}",
        p["used_by"]
    );

    // Export, then import into a second server on an empty file: the same task reuses there.
    let r = a.get("/api/experience/export");
    assert_eq!(r.status, 200);
    let doc = r.json();
    assert_eq!(doc["format"], "hiermap-experience");
    assert_eq!(doc["precedents"].as_array().unwrap().len(), saved.len());
    let (_dir2, db2) = temp_db();
    let b = Server::start(&db2, &[]);
    assert!(precedent_ids(&b).is_empty());
    let r = b.post_raw("/api/experience/import", &r.body);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["imported"].as_u64(), Some(saved.len() as u64));
    assert_eq!(precedent_ids(&b), saved);
    let again = b.post_raw(
        "/api/experience/import",
        &a.get("/api/experience/export?plans=false").body,
    );
    assert_eq!(again.status, 200);
    assert_eq!(again.json()["imported"], 0, "known precedents are merged, not added");
    assert_eq!(again.json()["merged"].as_u64(), Some(saved.len() as u64));
    let there = plan_now(&b, &tower_renamed());
    assert_eq!(there["stats"]["reused"], true);
    assert!(used_precedents(&there).is_subset(&saved));
    assert_eq!(b.post_raw("/api/experience/import", b"{not json").status, 400);
    let r = b.post_json("/api/experience/import", &json!({ "format": "something else" }));
    assert_eq!(r.status, 422, "{}", r.text());

    // Delete: 204, then 404 for reading and deleting it.
    let r = a.delete(&format!("/api/precedents/{one}"));
    assert_eq!(r.status, 204, "{}", r.text());
    assert_eq!(a.get(&format!("/api/precedents/{one}")).status, 404);
    let r = a.delete(&format!("/api/precedents/{one}"));
    assert_eq!(r.status, 404);
    assert_eq!(r.error()["code"], "not_found");
    assert!(!precedent_ids(&a).contains(one));
}

#[test]
fn two_servers_on_one_file_share_plans_and_precedents() {
    let (_dir, db) = temp_db();
    let a = Server::start(&db, &["--workers", "1"]);
    // A plan running on A is not taken for a dead server's when B starts.
    let running = start_hard(&a, 11);
    let b = Server::start(&db, &["--workers", "1"]);
    // A records a plan as running once it has run 50 ms; B reads the file.
    let seen = b.poll(&format!("/api/plans/{running}"), LONG, |v| v["status"] != "queued");
    assert_eq!(seen["status"], "running");
    assert_eq!(a.get(&format!("/api/plans/{running}")).json()["status"], "running");
    assert_eq!(a.cancel(running).status, 202);
    assert_eq!(a.wait_final(running, LONG)["status"], "cancelled");

    let first = plan_now(&a, &tower());
    let from_a = precedent_ids(&a);
    assert_eq!(precedent_ids(&b), from_a, "B sees A's precedents");
    let second = plan_now(&b, &tower_renamed());
    assert_eq!(second["stats"]["reused"], true, "{}", second["stats"]);
    assert!(used_precedents(&second).is_subset(&from_a));
    // Each sees the other's plans.
    assert_eq!(
        b.get(&format!("/api/plans/{}", first["id"])).json()["steps"],
        first["steps"]
    );
    assert_eq!(
        a.get(&format!("/api/plans/{}", second["id"])).json()["status"],
        "solved"
    );
    assert_eq!(
        a.get("/api/plans?limit=100").json()["plans"].as_array().unwrap().len(),
        3
    );
}

#[test]
fn plans_are_validated() {
    let s = App::new();
    let validate = |plan: Value| {
        let mut body = tower();
        body["plan"] = plan;
        s.post_json("/api/validate", &body)
    };
    let r = validate(json!(fixture("http/plan-ok.txt")));
    assert_eq!(r.status, 200, "{}", r.text());
    let v = r.json();
    assert_eq!(v["valid"], true, "{v}");
    assert!(v["failed_step"].is_null() && v["reason"].is_null());
    assert_eq!(v["steps"], 6);

    let r = validate(json!(fixture("http/plan-bad.txt")));
    assert_eq!(r.status, 200);
    let v = r.json();
    assert_eq!(v["valid"], false);
    assert_eq!(v["failed_step"], 3, "(stack b c) without holding b: {v}");
    assert!(v["reason"].as_str().is_some_and(|m| !m.is_empty()), "{v}");

    // The server's own plan JSON validates, PDDL and spatial.
    let plan = plan_now(&s, &tower());
    assert_eq!(validate(plan).json()["valid"], true);
    let mut sp = spatial_task();
    let sp_plan = plan_now(&s, &sp);
    sp["plan"] = sp_plan;
    let r = s.post_json("/api/validate", &sp);
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.json()["valid"], true, "{}", r.text());

    // Bad input.
    let r = validate(json!(42));
    assert_eq!(r.status, 422);
    assert_eq!(r.error()["details"]["path"], "$.plan");
    let r = validate(json!("(fly away)"));
    assert!(matches!(r.status, 200 | 422), "{}", r.text());
    if r.status == 200 {
        assert_eq!(r.json()["valid"], false);
    }
    let r = s.post_json("/api/validate", &tower());
    assert_eq!(r.status, 422, "no plan: {}", r.text());
    assert_eq!(s.post_raw("/api/validate", b"{\"domain\": ").status, 400);
    let mut bad = blocks_task(&fixture("http/bad-problem.pddl"));
    bad["plan"] = json!("");
    let r = s.post_json("/api/validate", &bad);
    assert_eq!(r.status, 422);
    assert_eq!(r.error()["details"]["line"], 4);

    // A plan name holding a NUL is refused, whatever the base (PostgreSQL's text cannot hold
    // one).
    let mut named = tower();
    named["name"] = json!("a\u{0}b");
    let r = s.post_json("/api/tasks", &named);
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(r.error()["details"]["path"], "$.name");
    // Filters, cursors and ids holding one find nothing, on either base.
    for path in [
        "/api/plans?q=a%00b",
        "/api/precedents?domain=%00d",
        "/api/precedents?cursor=%00",
    ] {
        let r = s.get(path);
        assert_eq!(r.status, 200, "{path}: {}", r.text());
    }
    assert_eq!(s.get("/api/precedents/a%00b").status, 404);
}

#[test]
fn health_metrics_and_openapi() {
    let s = App::configured(|c, _| {
        c.workers = 2;
        c.queue = 7;
    });
    let r = s.get("/api/health");
    assert_eq!(r.status, 200);
    let h = r.json();
    assert_eq!(h["status"], "ok");
    assert_eq!(h["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(h["workers"], 2);
    assert_eq!(h["queue"], json!({ "waiting": 0, "running": 0, "capacity": 7 }));

    plan_now(&s, &tower());
    let reused = plan_now(&s, &tower_renamed());
    assert_eq!(reused["stats"]["reused"], true);
    let r = s.request("GET", "/api/health", &[("X-Request-Id", "trace-me-42")], None);
    assert_eq!(r.header("x-request-id"), Some("trace-me-42"));
    assert!(
        s.get("/api/health")
            .header("x-request-id")
            .is_some_and(|v| !v.is_empty())
    );
    s.get("/nope");

    // The planning thread counts itself idle just after it answers.
    s.poll("/api/health", LONG, |h| h["queue"]["running"] == 0);
    let r = s.get("/metrics");
    assert_eq!(r.status, 200);
    assert!(r.header("content-type").unwrap().starts_with("text/plain"));
    let m = r.text();
    for name in [
        "hiermap_http_requests_total",
        "hiermap_plans_total",
        "hiermap_precedent_hits_total",
        "hiermap_planning_ms",
        "hiermap_queue_depth",
        "hiermap_plans_running",
    ] {
        assert!(m.contains(&format!("# TYPE {name} ")), "{name} in:\n{m}");
    }
    let get = |name: &str| metric(&m, name).unwrap_or_else(|| panic!("{name} in:\n{m}"));
    assert_eq!(
        get(r#"hiermap_http_requests_total{method="POST",route="/api/tasks",status="201"}"#),
        2.0
    );
    assert_eq!(
        get(r#"hiermap_http_requests_total{method="GET",route="unmatched",status="404"}"#),
        1.0
    );
    assert!(get(r#"hiermap_http_requests_total{method="GET",route="/api/health",status="200"}"#) >= 3.0);
    assert_eq!(get(r#"hiermap_plans_total{status="solved"}"#), 2.0);
    assert_eq!(get(r#"hiermap_plans_total{status="failed"}"#), 0.0);
    assert_eq!(get("hiermap_precedent_hits_total"), 1.0);
    assert_eq!(get("hiermap_planning_ms_count"), 2.0);
    assert_eq!(get(r#"hiermap_planning_ms_bucket{le="+Inf"}"#), 2.0);
    assert!(get(r#"hiermap_planning_ms_bucket{le="60000"}"#) <= 2.0);
    assert!(get("hiermap_planning_ms_sum") > 0.0);
    assert_eq!(get("hiermap_queue_depth"), 0.0);
    assert_eq!(get("hiermap_plans_running"), 0.0);

    let r = s.get("/api/openapi.json");
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("application/json"));
    let doc = r.json();
    assert!(doc["openapi"].as_str().is_some_and(|v| v.starts_with("3.")), "{doc}");
    assert_eq!(doc["info"]["title"], "hiermap");
}

#[test]
fn a_plan_says_when_its_first_plan_came_and_how_often_it_improved() {
    let s = App::configured(|_, _| {});
    let r = s.post_json(
        "/api/tasks",
        &with_options(tower(), json!({ "improve_ms": 50, "use_experience": false })),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let stats = &r.json()["stats"];
    assert!(
        stats["first_solution_ms"].as_f64().is_some_and(|ms| ms > 0.0),
        "{}",
        r.text()
    );
    assert!(stats["improvements"].as_u64().is_some(), "{}", r.text());
}

#[test]
fn every_error_status_has_the_error_shape() {
    let s = App::configured(|c, _| {
        c.max_time_limit = Duration::from_millis(5000);
        c.default_time_limit = c.default_time_limit.min(c.max_time_limit);
    });

    // 400: not JSON.
    let r = s.post_raw("/api/tasks", b"{\"domain\": \"(define\", ");
    assert_eq!(r.status, 400);
    assert_eq!(r.error()["code"], "malformed_json");

    // 422: bad PDDL, with the line and column of the fault.
    let r = s.post_json("/api/tasks", &blocks_task(&fixture("http/bad-problem.pddl")));
    assert_eq!(r.status, 422, "{}", r.text());
    let e = r.error();
    assert_eq!(e["code"], "invalid_task");
    assert_eq!(e["details"]["field"], "problem");
    assert_eq!(
        (e["details"]["line"].as_u64(), e["details"]["column"].as_u64()),
        (Some(4), Some(13))
    );
    assert!(e["message"].as_str().unwrap().contains("brick"), "{e}");
    let r = s.post_json("/api/tasks", &json!({ "domain": "(define (domain", "problem": "" }));
    assert_eq!(r.status, 422);
    let d = &r.error()["details"];
    assert_eq!(d["field"], "domain");
    assert!(d["line"].is_u64() && d["column"].is_u64(), "{d}");

    // 422: JSON of the wrong structure, with the JSON path of the fault.
    let r = s.post_json("/api/tasks", &with_options(tower(), json!({ "time_limit_ms": "soon" })));
    assert_eq!(r.status, 422);
    let e = r.error();
    assert_eq!(e["code"], "invalid_json");
    assert_eq!(e["details"]["path"], "$.options.time_limit_ms");
    let r = s.post_json("/api/tasks", &json!({ "problem": "" }));
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(r.error()["details"]["path"], "$");
    let mut sp = spatial_task();
    sp["problem"]["global-start"]["objects"]["agent"]["x"] = json!("left");
    let r = s.post_json("/api/tasks", &sp);
    assert_eq!(r.status, 422, "{}", r.text());
    let e = r.error();
    assert_eq!(e["details"]["field"], "problem");
    let path = e["details"]["path"].as_str().unwrap();
    assert!(path.contains("global-start") && path.contains("agent"), "{e}");
    let r = s.post_json("/api/tasks", &json!({ "domain": blocks_domain(), "problem": {} }));
    assert_eq!(r.status, 422);
    assert_eq!(r.error()["details"]["field"], "problem");

    // 422 at the option's path: the time limit out of range (1 ms to --max-time-limit-ms), the
    // wait over an hour, the memory limit out of 16 MB to 1 TB (a larger one than the server's
    // share is lowered).
    let out_of_range: [(&str, &[u64]); 3] = [
        ("time_limit_ms", &[0, 5001, 10_000_000]),
        ("wait_ms", &[3_600_000]),
        ("memory_limit_mb", &[0, 15, 2_000_000]),
    ];
    for (option, values) in out_of_range {
        for &v in values {
            let r = s.post_json("/api/tasks", &with_options(tower(), json!({ option: v })));
            assert_eq!(r.status, 422, "{option} {v}: {}", r.text());
            assert_eq!(r.error()["details"]["path"], format!("$.options.{option}"));
        }
    }
    // The improvement time: at most the time limit; within it the plan says what it did.
    let r = s.post_json(
        "/api/tasks",
        &with_options(tower(), json!({ "time_limit_ms": 1000, "improve_ms": 1001 })),
    );
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(r.error()["details"]["path"], "$.options.improve_ms");
    // 404 for unknown routes, 405 for known routes with the wrong method, both as JSON.
    for path in ["/nope", "/api", "/api/plans/1/nothing"] {
        let r = s.get(path);
        assert_eq!(r.status, 404, "{path}");
        assert_eq!(r.error()["code"], "not_found");
    }
    let r = s.request("PUT", "/api/plans", &[], None);
    assert_eq!(r.status, 405);
    assert_eq!(r.error()["code"], "method_not_allowed");
    let r = s.request("GET", "/api/tasks", &[], None);
    assert_eq!(r.status, 405);
    assert_eq!(r.error()["code"], "method_not_allowed");
    assert_eq!(s.request("DELETE", "/api/health", &[], None).status, 405);
    // No plan was created by any of these.
    assert!(s.get("/api/plans").json()["plans"].as_array().unwrap().is_empty());
}

#[test]
fn a_token_guards_write_routes_and_the_body_limit_holds() {
    let s = App::configured(|_, h| {
        h.api_token = Some("s3cret".into());
        h.body_limit = 8192;
    });
    let auth = [("Authorization", "Bearer s3cret"), ("Content-Type", "application/json")];
    let body = tower().to_string();
    assert!(body.len() < 8192);

    let r = s.post_json("/api/tasks", &tower());
    assert_eq!(r.status, 401);
    assert_eq!(r.error()["code"], "unauthorized");
    assert_eq!(r.header("www-authenticate"), Some("Bearer"));
    for wrong in ["Bearer s3cre", "Bearer s3cretx", "s3cret", "Basic czNjcmV0"] {
        let r = s.request("POST", "/api/tasks", &[("Authorization", wrong)], Some(body.as_bytes()));
        assert_eq!(r.status, 401, "{wrong}");
    }
    let r = s.request("POST", "/api/tasks", &auth, Some(body.as_bytes()));
    assert_eq!(r.status, 201, "{}", r.text());
    let id = created_id(&r);

    // Reading needs no token.
    assert_eq!(s.get(&format!("/api/plans/{id}")).status, 200);
    assert_eq!(s.get("/api/plans").status, 200);
    assert_eq!(s.get("/api/precedents").status, 200);
    assert_eq!(s.get("/api/health").status, 200);
    // Every other write route needs it.
    let one = precedent_ids(&s).into_iter().next().unwrap();
    for (method, path) in [
        ("DELETE", format!("/api/plans/{id}")),
        ("POST", format!("/api/plans/{id}/cancel")),
        ("DELETE", format!("/api/precedents/{one}")),
        ("POST", "/api/experience/import".to_string()),
        ("POST", "/api/validate".to_string()),
    ] {
        let r = s.request(method, &path, &[], Some(b"{}"));
        assert_eq!(r.status, 401, "{method} {path}");
        assert_eq!(r.error()["code"], "unauthorized");
    }
    let mut v = tower();
    v["plan"] = json!(fixture("http/plan-ok.txt"));
    let r = s.request("POST", "/api/validate", &auth, Some(v.to_string().as_bytes()));
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["valid"], true);
    assert_eq!(
        s.request("POST", &format!("/api/plans/{id}/cancel"), &auth, None)
            .status,
        409
    );
    assert_eq!(
        s.request("DELETE", &format!("/api/precedents/{one}"), &auth, None)
            .status,
        204
    );
    assert_eq!(
        s.request("DELETE", &format!("/api/plans/{id}"), &auth, None).status,
        204
    );

    // 413 over the body limit (with the token: the limit, not the token, refuses it).
    let mut big = tower();
    big["name"] = json!("x".repeat(10_000));
    let r = s.request("POST", "/api/tasks", &auth, Some(big.to_string().as_bytes()));
    assert_eq!(r.status, 413, "{}", r.text());
    assert_eq!(r.error()["code"], "payload_too_large");
    let r = s.request("POST", "/api/validate", &auth, Some(big.to_string().as_bytes()));
    assert_eq!(r.status, 413);
    let r = s.request("POST", "/api/experience/import", &auth, Some(&[b' '; 9000]));
    assert_eq!(r.status, 413);
    assert!(s.get("/api/plans").json()["plans"].as_array().unwrap().is_empty());
}

#[test]
fn a_full_queue_answers_503_with_retry_after() {
    let s = App::configured(|c, _| {
        c.queue = 1;
        c.workers = 1;
    });
    let running = start_hard(&s, 21);
    let r = s.post_json("/api/tasks", &hard_task(22));
    assert_eq!(r.status, 202, "{}", r.text());
    let queued = created_id(&r);
    assert_eq!(r.json()["status"], "queued");
    let h = s.get("/api/health").json();
    assert_eq!(h["queue"], json!({ "waiting": 1, "running": 1, "capacity": 1 }));

    for _ in 0..3 {
        let r = s.post_json("/api/tasks", &hard_task(23));
        assert_eq!(r.status, 503, "{}", r.text());
        assert_eq!(r.header("retry-after"), Some("1"));
        let e = r.error();
        assert_eq!(e["code"], "unavailable");
        assert_eq!(e["details"]["retry_after_s"], 1);
    }
    assert_eq!(metric(&s.get("/metrics").text(), "hiermap_queue_depth"), Some(1.0));
    assert_eq!(
        s.get("/api/plans?limit=100").json()["plans"].as_array().unwrap().len(),
        2,
        "refused tasks leave no plan"
    );

    // A queued plan cancelled is done at once; then the running one.
    let r = s.cancel(queued);
    assert_eq!(r.status, 202);
    assert_eq!(s.get(&format!("/api/plans/{queued}")).json()["status"], "cancelled");
    assert_eq!(s.cancel(running).status, 202);
    assert_eq!(s.wait_final(running, LONG)["status"], "cancelled");
    // Room again.
    let p = plan_now(&s, &tower());
    assert_eq!(p["status"], "solved");
}

#[test]
fn plans_and_precedents_survive_a_restart_and_plans_cut_short_are_marked() {
    let (_dir, db) = temp_db();
    let mut s = Server::start(&db, &["--workers", "1", "--grace-s", "0"]);
    let solved = plan_now(&s, &tower());
    let id = solved["id"].as_i64().unwrap();
    let precedents = precedent_ids(&s);
    let running = start_hard(&s, 31);
    let r = s.post_json("/api/tasks", &hard_task(32));
    assert_eq!(r.status, 202);
    let queued = created_id(&r);

    let asked = Instant::now();
    s.terminate();
    assert!(
        asked.elapsed() < Duration::from_secs(5),
        "stopped in {:?}",
        asked.elapsed()
    );

    let s = Server::start(&db, &["--workers", "1"]);
    let again = s.get(&format!("/api/plans/{id}"));
    assert_eq!(again.status, 200);
    let again = again.json();
    for k in ["id", "name", "created_at", "status", "steps", "explanation"] {
        assert_eq!(again[k], solved[k], "{k} after a restart");
    }
    assert_eq!(precedent_ids(&s), precedents);
    // Running at shutdown with no grace: cancelled; still queued: interrupted.
    let r = s.get(&format!("/api/plans/{running}")).json();
    assert_eq!(r["status"], "cancelled", "{r}");
    let q = s.get(&format!("/api/plans/{queued}")).json();
    assert_eq!(q["status"], "interrupted", "{q}");
    assert!(q["error"].as_str().is_some_and(|e| e.contains("stopped")), "{q}");
    let (_, evs) = s.events(&format!("/api/plans/{queued}/events"));
    assert_eq!(
        evs.iter().map(|e| e.event.as_str()).collect::<Vec<_>>(),
        ["state", "done"]
    );
    assert_eq!(evs[1].json()["status"], "interrupted");
    // And the restarted server reuses the old precedents.
    assert_eq!(plan_now(&s, &tower_renamed())["stats"]["reused"], true);
}

#[test]
fn a_killed_servers_plan_is_interrupted_at_the_next_start() {
    let (_dir, db) = temp_db();
    let mut s = Server::start(&db, &["--workers", "1"]);
    let done = plan_now(&s, &tower())["id"].as_i64().unwrap();
    let running = start_hard(&s, 41);
    s.kill9();

    let started = Instant::now();
    let s = Server::start(&db, &[]);
    let p = s.get(&format!("/api/plans/{running}")).json();
    assert_eq!(p["status"], "interrupted", "{p}");
    assert!(p["error"].is_string(), "{p}");
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "marked without waiting for a stale heartbeat: {:?}",
        started.elapsed()
    );
    assert_eq!(s.get(&format!("/api/plans/{done}")).json()["status"], "solved");
    let r = s.cancel(running);
    assert_eq!(r.status, 409, "an interrupted plan is finished");
    let listed = s.get("/api/plans?status=interrupted").json();
    assert_eq!(listed["plans"][0]["id"], running);
}

/// The web page's routes: one HTML document with a strict content policy for every page,
/// its modules and style, the example tasks; and what the page reads of a plan besides its
/// JSON: a spatial plan's map and the precedents a plan left.
#[test]
fn the_web_page_and_what_it_reads_of_plans() {
    let s = App::new();
    for page in ["/", "/plans/1", "/precedents", "/precedents/abc", "/submit"] {
        let r = s.get(page);
        assert_eq!(r.status, 200, "{page}");
        assert_eq!(r.header("content-type"), Some("text/html; charset=utf-8"), "{page}");
        let csp = r.header("content-security-policy").unwrap_or_default().to_string();
        assert!(
            csp.contains("script-src 'self'") && !csp.contains("unsafe-inline"),
            "{csp}"
        );
        assert!(r.text().contains(r#"<script type="module" src="/assets/app.js">"#));
    }
    for (asset, kind) in [
        ("/assets/app.js", "text/javascript; charset=utf-8"),
        ("/assets/map.js", "text/javascript; charset=utf-8"),
        ("/assets/style.css", "text/css; charset=utf-8"),
    ] {
        let r = s.get(asset);
        assert_eq!((r.status, r.header("content-type")), (200, Some(kind)), "{asset}");
    }
    for ex in ["blocks", "spatial", "multi-agent"] {
        let r = s.get(&format!("/assets/examples/{ex}.json"));
        assert_eq!(r.status, 200, "{ex}");
        let v = r.json();
        assert!(v["domain"].is_string() || v["domain"].is_object(), "{ex}: {v}");
    }
    assert_eq!(s.get("/assets/examples/none.json").status, 404);
    assert_eq!(s.get("/assets/nothing.js").status, 404);

    // A spatial plan: its map has the task's walls and objects, and the precedent it left.
    let plan = plan_now(&s, &spatial_task());
    let id = plan["id"].as_i64().unwrap();
    let r = s.get(&format!("/api/plans/{id}/map"));
    assert_eq!(r.status, 200, "{}", r.text());
    let map = r.json();
    assert_eq!(map["size"].as_array().unwrap().len(), 2);
    assert_eq!(map["regions"].as_array().unwrap().len(), 9);
    assert_eq!(map["objects"][0]["kind"], "agent");
    let start = &plan["steps"][0]["state"];
    assert!(start["x"].is_number(), "steps carry the agent's situation: {start}");
    let left = s.get(&format!("/api/plans/{id}/precedents")).json();
    let left: Vec<&str> = items(&left["precedents"]).map(|p| p["id"].as_str().unwrap()).collect();
    assert!(!left.is_empty(), "a cold plan leaves its precedent");
    for p in &left {
        assert_eq!(s.get(&format!("/api/precedents/{p}")).status, 200);
    }
    // The same task again is replayed whole: it leaves nothing new.
    let again = plan_now(&s, &spatial_task());
    let again_id = again["id"].as_i64().unwrap();
    assert!(again["stats"]["reused"].as_bool().unwrap());
    let none = s.get(&format!("/api/plans/{again_id}/precedents")).json();
    assert_eq!(none["precedents"], json!([]));

    // A PDDL plan has no map; no plan, no answer.
    let pddl = plan_now(&s, &tower());
    let r = s.get(&format!("/api/plans/{}/map", pddl["id"]));
    assert_eq!(r.status, 404);
    assert_eq!(r.json()["error"]["code"], "not_found");
    assert_eq!(s.get("/api/plans/999999/map").status, 404);
    assert_eq!(s.get("/api/plans/999999/precedents").status, 404);
}

#[test]
fn feedback_on_a_coalition_plan_changes_who_does_the_role_next_time() {
    let s = App::new();
    let task = json!({
        "domain": fixture("blocks-ma/domain.pddl"),
        "problem": fixture("blocks-ma/p03-three.pddl"),
    });
    let first = plan_now(&s, &task);
    assert_eq!(first["status"], "solved", "{first}");
    let c = &first["coalition"];
    assert_eq!(c["communication"], "broadcast", "three agents: {c}");
    let steps = first["steps"].as_array().unwrap();
    assert_eq!(steps.last().unwrap()["kind"], "communicate");
    let stack = steps
        .iter()
        .find(|st| st["action"] == "stack" && st["agent"] == "a2")
        .expect("a2 stacks a block in the first plan");
    let id = first["id"].as_i64().unwrap();
    let url = format!("/api/plans/{id}/feedback");

    // Reports that do not fit the plan: 422 with the reason; no plan: 404; bad shape: 422.
    let r = s.post_json(&url, &json!({"outcome": "failure", "step": 99}));
    assert_eq!(r.status, 422, "{}", r.text());
    assert!(r.json()["error"]["message"].as_str().unwrap().contains("step 99"));
    let r = s.post_json(
        &url,
        &json!({"outcome": "failure", "step": stack["index"], "agent": "a1"}),
    );
    assert_eq!(r.status, 422, "{}", r.text());
    let r = s.post_json(&url, &json!({"outcome": "broken"}));
    assert_eq!(r.status, 422, "{}", r.text());
    assert_eq!(r.json()["error"]["details"]["path"], "$.outcome", "{}", r.text());
    assert_eq!(
        s.post_json("/api/plans/999999/feedback", &json!({"outcome": "success"}))
            .status,
        404
    );

    let r = s.post_json(
        &url,
        &json!({"outcome": "failure", "step": stack["index"], "agent": "a2", "note": "dropped it"}),
    );
    assert_eq!(r.status, 201, "{}", r.text());
    let rec = r.json();
    assert_eq!(rec["plan_id"], id);
    assert_eq!(rec["outcome"], "failure");
    assert_eq!(rec["note"], "dropped it");
    let what = format!(
        "stack {}",
        stack["args"].as_array().unwrap()[1..]
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect::<Vec<_>>()
            .join(" ")
    );
    assert_eq!(
        rec["interactions"],
        json!([{"agent": "a2", "action": "stack", "what": what, "success": false}])
    );

    // The same task again: a3 stacks, and the plan says why.
    let second = plan_now(&s, &task);
    let stackers: BTreeSet<&str> = items(&second["steps"])
        .filter(|st| st["action"] == "stack")
        .map(|st| st["agent"].as_str().unwrap())
        .collect();
    assert_eq!(stackers, BTreeSet::from(["a3"]), "{second}");
    let why = second["coalition"]["why"].as_str().unwrap();
    assert!(
        why.contains(&format!("a2 failed to {what} last time; a3 does it.")),
        "{why}"
    );
    assert!(second["explanation"].as_str().unwrap().ends_with(why));

    // The seed of the vote's tie-breaks is an option; the plan says which it used.
    assert_eq!(second["coalition"]["seed"], 0);
    let mut seeded = task.clone();
    seeded["options"] = json!({"seed": 7});
    assert_eq!(plan_now(&s, &seeded)["coalition"]["seed"], 7);
    seeded["options"] = json!({"seed": -1});
    let r = s.post_json("/api/tasks", &seeded);
    assert_eq!(r.status, 422, "{}", r.text());
}

/// A task's own memory limit: a small one and one above the server's share both plan (the
/// larger is lowered to the share).
#[test]
fn a_task_may_set_its_memory_limit() {
    let s = App::new();
    for mb in [16, 1_000_000] {
        let r = s.post_json(
            "/api/tasks",
            &with_options(tower(), json!({ "memory_limit_mb": mb, "wait_ms": 5000 })),
        );
        assert_eq!(r.status, 201, "{mb}: {}", r.text());
        assert_eq!(r.json()["status"], "solved", "{mb}: {}", r.text());
    }
}

/// The log goes to a pipe here, as in a container: plain text, no colour codes, even when
/// the log level shows every request.
#[test]
fn the_log_is_plain_text_when_stdout_is_not_a_terminal() {
    let (_dir, db) = temp_db();
    let mut s = Server::start_with_env(&db, &[], &[("HIERMAP_LOG", "info")]);
    assert_eq!(s.get("/api/health").status, 200);
    s.terminate();
    // The reader thread may still be taking the last lines.
    std::thread::sleep(Duration::from_millis(200));
    let log = s.log.lock().unwrap().clone();
    assert!(
        log.iter().any(|l| l.contains("request") && l.contains("/api/health")),
        "the request was not logged: {log:?}"
    );
    assert!(
        log.iter().all(|l| !l.contains('\u{1b}')),
        "colour codes in the log: {log:?}"
    );
}

/// `hiermap health` is the container's health check: 0 while a server answers, 1 once it is
/// gone; a server bound to every interface is asked on loopback.
#[test]
fn the_health_command_tells_a_serving_server_from_none() {
    let (_dir, db) = temp_db();
    let mut s = Server::start(&db, &[]);
    let health = |addr: &str| crate::common::bin::hiermap(&["health", "--addr", addr, "--timeout-s", "2"]);
    let o = health(&s.addr);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let port = s.addr.rsplit_once(':').unwrap().1.to_string();
    assert_eq!(health(&format!("0.0.0.0:{port}")).status.code(), Some(0));
    s.child.kill().unwrap();
    s.child.wait().unwrap();
    let o = health(&s.addr);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&s.addr), "{o:?}");
}

/// The retention flags are range-checked like every numeric flag.
#[test]
fn retention_flags_out_of_range_are_refused() {
    for flag in ["--retain-days", "--max-plans"] {
        let o = crate::common::bin::hiermap(&["serve", "--addr", "127.0.0.1:0", flag, "0"]);
        assert_eq!(o.status.code(), Some(2), "{flag} 0: {o:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(flag), "{o:?}");
    }
}
