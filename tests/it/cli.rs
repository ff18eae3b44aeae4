//! The real `hiermap` binary: the plan JSON contract, the text and IPC formats, exit codes
//! (0 solved/valid, 1 not solved/invalid, 2 bad input) and `file:line:col` on stderr.

use crate::common::bin::{code, hiermap, hiermap_stdin, stderr, stdout};
use crate::common::fixture_path;
use crate::common::{items, repo_file};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fx(rel: &str) -> String {
    fixture_path(rel).to_str().unwrap().to_string()
}

fn plan_json(domain: &str, problem: &str, extra: &[&str]) -> (i32, Value, String) {
    let mut args = vec!["plan", domain, problem, "--format", "json", "--no-experience"];
    args.extend_from_slice(extra);
    let o = hiermap(&args);
    let v: Value = serde_json::from_str(&stdout(&o))
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {}\nstderr: {}", stdout(&o), stderr(&o)));
    (code(&o), v, stderr(&o))
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Checks every field of the plan JSON contract.
fn assert_contract(v: &Value) {
    for key in [
        "status",
        "kind",
        "domain",
        "problem",
        "steps",
        "subplans",
        "explanation",
        "stats",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert!(
        ["solved", "unsolvable", "timeout", "cancelled"].contains(&v["status"].as_str().unwrap()),
        "{}",
        v["status"]
    );
    assert_eq!(v["kind"], "pddl");
    assert!(v["domain"].is_string() && v["problem"].is_string() && v["explanation"].is_string());
    for (i, st) in v["steps"].as_array().unwrap().iter().enumerate() {
        assert_eq!(st["index"].as_u64(), Some(i as u64 + 1), "{st}");
        assert!(st["action"].is_string(), "{st}");
        assert!(st["args"].as_array().unwrap().iter().all(Value::is_string), "{st}");
        assert!(st["agent"].is_string(), "{st}");
        assert!(
            ["action", "communicate"].contains(&st["kind"].as_str().unwrap()),
            "{st}"
        );
        assert!(st["level"].is_u64(), "{st}");
        assert!(st.get("precedent").is_some(), "{st}");
        assert!(st["precedent"].is_null() || st["precedent"].is_string(), "{st}");
        assert!(st["explanation"].as_str().is_some_and(|e| !e.is_empty()), "{st}");
    }
    for sp in v["subplans"].as_array().unwrap() {
        assert!(
            sp["from"].is_u64() && sp["to"].is_u64() && sp["label"].is_string(),
            "{sp}"
        );
    }
    let stats = &v["stats"];
    assert!(stats["planning_ms"].as_f64().is_some_and(|x| x >= 0.0), "{stats}");
    assert!(stats["expanded"].is_u64(), "{stats}");
    assert!(stats["generated"].is_u64(), "{stats}");
    assert!(stats["reused"].is_boolean(), "{stats}");
    assert!(stats["precedents_used"].is_array(), "{stats}");
}

#[test]
fn plan_json_follows_the_contract() {
    let (c, v, err) = plan_json(&fx("gripper/domain.pddl"), &fx("gripper/p01.pddl"), &[]);
    assert_eq!(c, 0, "{err}");
    assert_contract(&v);
    assert_eq!(v["status"], "solved");
    assert_eq!(v["domain"], "gripper-typed");
    assert_eq!(v["problem"], "gripper-two");
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 5);
    assert!(
        steps
            .iter()
            .all(|s| s["agent"] == "I" && s["kind"] == "action" && s["level"] == 0 && s["precedent"].is_null())
    );
    assert_eq!(v["stats"]["reused"], false);
    assert_eq!(v["stats"]["precedents_used"], serde_json::json!([]));
    assert!(v["stats"]["expanded"].as_u64().unwrap() >= 1);
    assert!(v["explanation"].as_str().unwrap().starts_with("In 5 steps"));
    // The subplans cover every step.
    let sp = v["subplans"].as_array().unwrap();
    assert_eq!(sp.first().unwrap()["from"], 1);
    assert_eq!(sp.last().unwrap()["to"], 5);
}

#[test]
fn multi_agent_plans_name_their_agents() {
    let (c, v, err) = plan_json(&fx("ma-logistics/domain.pddl"), &fx("ma-logistics/p01.pddl"), &[]);
    assert_eq!(c, 0, "{err}");
    assert_contract(&v);
    let agents: std::collections::BTreeSet<&str> = items(&v["steps"]).map(|s| s["agent"].as_str().unwrap()).collect();
    // Each action names the truck doing it; the plan ends with the speaker's message.
    assert_eq!(agents, ["t1", "t2"].into_iter().collect());
    let steps = v["steps"].as_array().unwrap();
    let (last, actions) = steps.split_last().unwrap();
    for st in actions {
        assert_eq!(st["kind"], "action");
        assert_eq!(st["agent"], st["args"][0], "{st}");
    }
    assert_eq!(last["kind"], "communicate");
    assert_eq!(last["action"], "notify", "two trucks: a notification");
    assert_eq!(last["agent"], v["coalition"]["speaker"]);
    let speaker = last["agent"].as_str().unwrap();
    assert!(
        last["explanation"]
            .as_str()
            .unwrap()
            .starts_with(&format!("I, {speaker}, made a plan: ")),
        "{last}"
    );
    let (c, v, _) = plan_json(&fx("blocks-ma/domain.pddl"), &fx("blocks-ma/p01.pddl"), &[]);
    assert_eq!(c, 0);
    assert_contract(&v);
    // The capability constraints hold: a2 handles only c and d.
    for st in v["steps"].as_array().unwrap().iter().filter(|s| s["kind"] == "action") {
        let args: Vec<&str> = items(&st["args"]).map(|a| a.as_str().unwrap()).collect();
        if args[0] == "a2" {
            assert!(["c", "d"].contains(&args[1]), "{st}");
            assert_eq!(st["agent"], "a2");
        } else {
            assert!(["a", "b"].contains(&args[1]), "{st}");
            assert_eq!(st["agent"], "a1");
        }
    }
}

#[test]
fn unsolvable_and_timed_out_tasks_exit_1() {
    let (c, v, _) = plan_json(&fx("gripper/domain.pddl"), &fx("gripper/p02-cellar.pddl"), &[]);
    assert_eq!(c, 1);
    assert_contract(&v);
    assert_eq!(v["status"], "unsolvable");
    assert!(v["steps"].as_array().unwrap().is_empty());
    let (c, v, _) = plan_json(&fx("exclusive/domain.pddl"), &fx("exclusive/p01.pddl"), &[]);
    assert_eq!(c, 1);
    assert_eq!(v["status"], "unsolvable");
    // A task that needs search, with no time at all.
    let dir = tempfile::tempdir().unwrap();
    let d = write(
        dir.path(),
        "blocks.pddl",
        &stdout(&hiermap(&["generate", "blocks", "--domain"])),
    );
    let p = write(
        dir.path(),
        "b12.pddl",
        &stdout(&hiermap(&["generate", "blocks", "--blocks", "12", "--seed", "7"])),
    );
    let (c, v, _) = plan_json(s(&d), s(&p), &["--time-limit-ms", "0"]);
    assert_eq!(c, 1);
    assert_contract(&v);
    assert_eq!(v["status"], "timeout");
    let (c, v, _) = plan_json(s(&d), s(&p), &["--node-limit", "1"]);
    assert_eq!(c, 1);
    assert_eq!(v["status"], "timeout");
    // The same task with time is solved.
    let (c, v, _) = plan_json(s(&d), s(&p), &["--time-limit-ms", "20000"]);
    assert_eq!(c, 0);
    assert_eq!(v["status"], "solved");
}

#[test]
fn text_and_ipc_formats() {
    let o = hiermap(&[
        "plan",
        &fx("gripper/domain.pddl"),
        &fx("gripper/p01.pddl"),
        "--format",
        "ipc",
    ]);
    assert_eq!(code(&o), 0);
    let ipc = stdout(&o);
    let lines: Vec<&str> = ipc.lines().collect();
    assert_eq!(lines.len(), 5, "{ipc}");
    assert!(lines.iter().all(|l| l.starts_with('(') && l.ends_with(')')), "{ipc}");
    let o = hiermap(&["plan", &fx("gripper/domain.pddl"), &fx("gripper/p01.pddl")]);
    assert_eq!(code(&o), 0);
    let text = stdout(&o);
    assert!(text.starts_with("gripper-typed / gripper-two: solved"), "{text}");
    for l in &lines {
        assert!(text.contains(l), "the text shows {l}: {text}");
    }
    assert!(text.contains("In 5 steps"), "{text}");
    // IPC output of a parameterless action has no stray space.
    let o = hiermap(&[
        "plan",
        &fx("exclusive/domain.pddl"),
        &fx("exclusive/p02-one.pddl"),
        "--format",
        "ipc",
    ]);
    assert_eq!(stdout(&o), "(take-y)\n");
}

#[test]
fn bad_input_exits_2_with_file_line_col() {
    let cases = [
        ("bad/unbalanced.pddl", None, "6:19"),
        ("bad/extra-paren.pddl", None, "3:65"),
        ("bad/unknown-predicate.pddl", None, "6:28"),
        ("bad/wrong-arity.pddl", None, "8:13"),
        ("bad/durative.pddl", None, "4:3"),
        ("bad/numeric-fluents.pddl", None, "3:18"),
        ("bad/unknown-requirement.pddl", None, "3:26"),
        ("bad/unbound-variable.pddl", None, "9:23"),
        ("gripper/domain.pddl", Some("bad/problem-unknown-object.pddl"), "5:10"),
        ("gripper/domain.pddl", Some("bad/problem-wrong-domain.pddl"), "2:12"),
        ("gripper/domain.pddl", Some("bad/problem-undeclared-type.pddl"), "3:26"),
        ("gripper/domain.pddl", Some("bad/problem-no-goal.pddl"), "2:1"),
        (
            "gripper/domain.pddl",
            Some("bad/problem-unknown-goal-predicate.pddl"),
            "6:15",
        ),
    ];
    for (domain, problem, place) in cases {
        let d = fx(domain);
        let p = fx(problem.unwrap_or("gripper/p01.pddl"));
        let bad = if problem.is_some() { &p } else { &d };
        for format in ["json", "text", "ipc"] {
            let o = hiermap(&["plan", &d, &p, "--format", format]);
            assert_eq!(code(&o), 2, "{domain} {problem:?}: {}", stderr(&o));
            let err = stderr(&o);
            assert!(
                err.contains(&format!("{bad}:{place}:")),
                "{domain} {problem:?}: stderr {err:?} lacks {bad}:{place}"
            );
            assert!(stdout(&o).is_empty(), "nothing on stdout for bad input");
        }
        // validate reads the task the same way.
        let dir = tempfile::tempdir().unwrap();
        let plan = write(dir.path(), "plan.txt", "");
        let o = hiermap(&["validate", &d, &p, s(&plan)]);
        assert_eq!(code(&o), 2);
        assert!(stderr(&o).contains(&format!("{bad}:{place}:")), "{}", stderr(&o));
    }
}

#[test]
fn grounding_errors_name_the_problem_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "p.pddl",
        "(define (problem x) (:domain blocks-ma)\n (:objects a - block a1 - agent big - size)\n (:init (handempty a1) (ontable a) (clear a) (blocktype big a))\n (:goal (holding a1 a))\n (:constraints (always (forall (?x - block) (implies (blocktype big ?x) (holding a9 ?x))))))",
    );
    let o = hiermap(&["plan", &fx("blocks-ma/domain.pddl"), s(&p), "--format", "json"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains(&format!("{}:5:16:", s(&p))), "{}", stderr(&o));
}

#[test]
fn other_bad_invocations_exit_2() {
    let d = fx("gripper/domain.pddl");
    let p = fx("gripper/p01.pddl");
    // The experience base takes SQLite URLs only; the two experience flags conflict.
    let o = hiermap(&["plan", &d, &p, "--db", "x"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("--db"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty());
    let o = hiermap(&["plan", &d, &p, "--db", "sqlite:///x", "--no-experience"]);
    assert_eq!(code(&o), 2, "the two flags conflict");
    // With a base: the first run feeds it, the second reuses the precedent.
    let base = tempfile::tempdir().unwrap();
    let url = format!("sqlite://{}/exp.db", base.path().display());
    let first = hiermap(&["plan", &d, &p, "--db", &url, "--format", "json"]);
    assert_eq!(code(&first), 0, "{}", stderr(&first));
    assert!(base.path().join("exp.db").exists());
    let second = hiermap(&["plan", &d, &p, "--db", &url, "--format", "json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&second)).unwrap();
    assert_eq!(v["stats"]["reused"], true, "{}", stdout(&second));
    assert_eq!(v["stats"]["precedents_used"].as_array().unwrap().len(), 1);
    // A missing file, a spatial task, an unknown strategy switch, an unknown command.
    let o = hiermap(&["plan", &d, "/nonexistent/problem.pddl"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("/nonexistent/problem.pddl"), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let j = write(dir.path(), "task.json", "{}");
    let o = hiermap(&["plan", &d, s(&j)]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("spatial"), "{}", stderr(&o));
    let o = hiermap(&["plan", &d, &p, "--strategy", "teleport"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("teleport"), "{}", stderr(&o));
    // (No command at all serves the API: the server's tests cover it.)
    let o = hiermap(&["frobnicate"]);
    assert_eq!(code(&o), 2);
    let o = hiermap(&["plan", &d, &p, "--format", "yaml"]);
    assert_eq!(code(&o), 2);
    // Known strategy switches are accepted.
    let o = hiermap(&[
        "plan",
        &d,
        &p,
        "--strategy",
        "no-lazy,explore,no-disturbance",
        "--format",
        "ipc",
        "--no-improve",
    ]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    // Several strategies in turns, and a bad switch in any of them is named.
    let o = hiermap(&["plan", &d, &p, "--strategy", "lazy+no-lazy,no-newest-first+agenda"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let o = hiermap(&["plan", &d, &p, "--strategy", "lazy+warp"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("warp"), "{}", stderr(&o));
}

#[test]
fn validate_accepts_good_plans_in_both_formats() {
    let d = fx("gripper/domain.pddl");
    let p = fx("gripper/p01.pddl");
    let dir = tempfile::tempdir().unwrap();
    // The planner's own JSON, as is.
    let o = hiermap(&["plan", &d, &p, "--format", "json"]);
    let json = write(dir.path(), "plan.json", &stdout(&o));
    let o = hiermap(&["validate", &d, &p, s(&json)]);
    assert_eq!(code(&o), 0, "{}{}", stdout(&o), stderr(&o));
    assert_eq!(stdout(&o).trim(), "VALID 5 steps");
    // IPC text with comments, blank lines and upper case.
    let ipc = write(
        dir.path(),
        "plan.ipc",
        "; a plan\n(PICK ball1 rooma left)\n\n(pick ball2 rooma right) ; second\n(move rooma roomb)\n(drop ball1 roomb left)\n(drop ball2 roomb right)\n; cost = 5 (unit cost)\n",
    );
    let o = hiermap(&["validate", &d, &p, s(&ipc)]);
    assert_eq!(code(&o), 0, "{}", stdout(&o));
    // From standard input.
    let o = hiermap_stdin(&["validate", &d, &p, "-"], &std::fs::read_to_string(&ipc).unwrap());
    assert_eq!(code(&o), 0, "{}{}", stdout(&o), stderr(&o));
    // --json gives the report.
    let o = hiermap(&["validate", &d, &p, s(&ipc), "--json"]);
    assert_eq!(code(&o), 0);
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v, serde_json::json!({"valid": true, "steps": 5, "failure": null}));
}

#[test]
fn validate_reports_the_first_failing_step() {
    let d = fx("gripper/domain.pddl");
    let p = fx("gripper/p01.pddl");
    let dir = tempfile::tempdir().unwrap();
    let bad = write(
        dir.path(),
        "bad.ipc",
        "(pick ball1 rooma left)\n(pick ball2 rooma left)\n(move rooma roomb)\n",
    );
    let invalid = |plan: &std::path::Path, starts: &str, names: &str| {
        let o = hiermap(&["validate", &d, &p, s(plan)]);
        assert_eq!(code(&o), 1);
        let out = stdout(&o);
        assert!(out.starts_with(starts), "{out}");
        assert!(out.contains(names), "{out}");
        let o = hiermap(&["validate", &d, &p, s(plan), "--json"]);
        assert_eq!(code(&o), 1);
        serde_json::from_str::<Value>(&stdout(&o)).unwrap()
    };
    let v = invalid(&bad, "INVALID step 2:", "(free left)");
    assert_eq!(v["valid"], false);
    assert_eq!(v["steps"], 3);
    assert_eq!(v["failure"]["step"], 2);
    assert_eq!(v["failure"]["unsatisfied"], serde_json::json!(["(free left)"]));
    // Every step applies but the goal is not reached.
    let short = write(
        dir.path(),
        "short.ipc",
        "(pick ball1 rooma left)\n(move rooma roomb)\n(drop ball1 roomb left)\n",
    );
    let v = invalid(&short, "INVALID:", "(at ball2 roomb)");
    assert!(v["failure"]["step"].is_null());
    // A capability constraint broken by a plan from another problem.
    let md = fx("blocks-ma/domain.pddl");
    let o = hiermap(&["plan", &md, &fx("blocks-ma/p02-free.pddl"), "--format", "json"]);
    let free_plan = write(dir.path(), "free.json", &stdout(&o));
    let wrong = write(dir.path(), "wrong.ipc", "(pick-up a2 a)\n");
    let o = hiermap(&["validate", &md, &fx("blocks-ma/p01.pddl"), s(&wrong)]);
    assert_eq!(code(&o), 1);
    assert!(
        stdout(&o).contains("INVALID step 1: capability constraint broken: (holding a2 a) but only a1 may"),
        "{}",
        stdout(&o)
    );
    let o = hiermap(&["validate", &md, &fx("blocks-ma/p02-free.pddl"), s(&free_plan)]);
    assert_eq!(code(&o), 0, "{}", stdout(&o));
}

#[test]
fn validate_refuses_unreadable_plans() {
    let d = fx("gripper/domain.pddl");
    let p = fx("gripper/p01.pddl");
    let dir = tempfile::tempdir().unwrap();
    let garbage = write(dir.path(), "garbage.txt", "pick ball1 rooma left\n");
    let o = hiermap(&["validate", &d, &p, s(&garbage)]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("line 1"), "{}", stderr(&o));
    let json = write(dir.path(), "nosteps.json", "{\"status\": \"solved\"}");
    let o = hiermap(&["validate", &d, &p, s(&json)]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("steps"), "{}", stderr(&o));
    let o = hiermap(&["validate", &d, &p, "/nonexistent/plan.txt"]);
    assert_eq!(code(&o), 2);
}

#[test]
fn generated_tasks_plan_and_validate() {
    let dir = tempfile::tempdir().unwrap();
    let o = hiermap(&["generate", "blocks", "--domain"]);
    assert_eq!(code(&o), 0);
    assert_eq!(stdout(&o), hiermap::engine::generate::BLOCKS_DOMAIN);
    let d = write(dir.path(), "domain.pddl", &stdout(&o));
    for (n, seed) in [(3, 1), (7, 2), (10, 5)] {
        let o = hiermap(&[
            "generate",
            "blocks",
            "--blocks",
            &n.to_string(),
            "--seed",
            &seed.to_string(),
        ]);
        assert_eq!(code(&o), 0);
        assert_eq!(stdout(&o), hiermap::engine::generate::blocks_problem(n, seed));
        let p = write(dir.path(), &format!("p{n}.pddl"), &stdout(&o));
        let (c, v, err) = plan_json(s(&d), s(&p), &[]);
        assert_eq!(c, 0, "{err}");
        assert_contract(&v);
        let plan = write(dir.path(), &format!("p{n}.json"), &v.to_string());
        let o = hiermap(&["validate", s(&d), s(&p), s(&plan)]);
        assert_eq!(code(&o), 0, "{}", stdout(&o));
        // The same invocation twice prints the same plan.
        let (_, again, _) = plan_json(s(&d), s(&p), &[]);
        assert_eq!(v["steps"], again["steps"]);
    }
}

#[test]
fn feedback_from_the_command_line_moves_a_failed_role_to_another_agent() {
    let dir = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}", dir.path().join("x.db").display());
    let (d, p) = (fx("blocks-ma/domain.pddl"), fx("blocks-ma/p03-three.pddl"));
    let plan = |db: &str| {
        let o = hiermap(&["plan", &d, &p, "--format", "json", "--db", db]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
        assert!(stderr(&o).is_empty(), "stderr is for errors when it is no terminal");
        let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
        // The plan just kept is the newest in the base.
        let file = db.trim_start_matches("sqlite://");
        let conn = rusqlite::Connection::open(file).unwrap();
        let id: i64 = conn.query_row("SELECT max(id) FROM plans", [], |r| r.get(0)).unwrap();
        (v, id)
    };
    let (first, id) = plan(&db);
    let step = items(&first["steps"])
        .find(|s| s["action"] == "stack" && s["agent"] == "a2")
        .expect("a2 stacks in the first plan")["index"]
        .to_string();
    let id_text = id.to_string();
    // A step the plan does not have: exit 1 and the reason.
    let failed_at = |step: &str| {
        hiermap(&[
            "feedback",
            &id_text,
            "--outcome",
            "failure",
            "--step",
            step,
            "--db",
            &db,
        ])
    };
    let o = failed_at("42");
    assert_eq!(code(&o), 1);
    assert!(stderr(&o).contains("step 42"), "{}", stderr(&o));
    let o = hiermap(&["feedback", "4242", "--outcome", "success", "--db", &db]);
    assert_eq!(code(&o), 1);
    assert!(stderr(&o).contains("no plan 4242"), "{}", stderr(&o));
    let o = failed_at(&step);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let rec: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(rec["interactions"][0]["agent"], "a2");
    assert_eq!(rec["interactions"][0]["success"], false);
    let (second, _) = plan(&db);
    let stackers: std::collections::BTreeSet<&str> = items(&second["steps"])
        .filter(|s| s["action"] == "stack")
        .map(|s| s["agent"].as_str().unwrap())
        .collect();
    assert_eq!(stackers, ["a3"].into_iter().collect(), "{second}");
}

#[test]
fn a_spatial_coalitions_parts_leave_precedents_that_the_same_task_replays() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("x.db");
    let db = format!("sqlite://{}", file.display());
    let d = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/spatial/domain.json").to_string();
    let p = fx("spatial/handover.json");
    let run = || {
        let o = hiermap(&["plan", &d, &p, "--format", "json", "--db", &db]);
        assert_eq!(code(&o), 0, "{}", stderr(&o));
        serde_json::from_str::<Value>(&stdout(&o)).unwrap()
    };
    // Another coalition on another map first.
    let other = hiermap(&["plan", &d, &fx("spatial/two-agents-cross.json"), "--db", &db]);
    assert_eq!(code(&other), 0, "{}", stderr(&other));
    // Planned again, every order it weighs (the loser's too) is replayed: nothing searched.
    let again = hiermap(&[
        "plan",
        &d,
        &fx("spatial/two-agents-cross.json"),
        "--db",
        &db,
        "--format",
        "json",
    ]);
    let again: Value = serde_json::from_str(&stdout(&again)).unwrap();
    assert_eq!(again["coalition"]["candidates"].as_array().unwrap().len(), 2, "{again}");
    assert_eq!(again["stats"]["reused"], true);
    assert_eq!(again["stats"]["expanded"], 0, "{}", again["stats"]);
    let conn = rusqlite::Connection::open(&file).unwrap();
    let count = || -> i64 {
        conn.query_row("SELECT count(*) FROM precedents", [], |r| r.get(0))
            .unwrap()
    };
    let before = count();
    // The other map's precedents have goals of the same shape: whatever of them the hand-over
    // task tries, its plan stays within a quarter of the plan made without them (a mend along
    // a way of the other map once took 42 steps where 24 do).
    let alone = hiermap(&["plan", &d, &p, "--format", "json"]);
    let alone: Value = serde_json::from_str(&stdout(&alone)).unwrap();
    let cold = run();
    let (n, n_alone) = (
        cold["steps"].as_array().unwrap().len(),
        alone["steps"].as_array().unwrap().len(),
    );
    assert!(n <= n_alone + n_alone / 4, "{n} steps, {n_alone} alone");
    assert_eq!(count() - before, 2, "one precedent for each agent's part");
    let warm = run();
    assert_eq!(warm["stats"]["reused"], true, "{warm}");
    assert_eq!(warm["stats"]["precedents_used"].as_array().unwrap().len(), 2);
    // Every action step comes from a precedent; the plan is the same, and so is the message.
    let steps = warm["steps"].as_array().unwrap();
    assert!(
        steps
            .iter()
            .filter(|s| s["kind"] == "action")
            .all(|s| s["precedent"].is_string()),
        "{warm}"
    );
    let actions = |v: &Value| -> Vec<(Value, Value, Value)> {
        v["steps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| (s["agent"].clone(), s["action"].clone(), s["args"].clone()))
            .collect()
    };
    assert_eq!(actions(&cold), actions(&warm));
    for id in warm["stats"]["precedents_used"].as_array().unwrap() {
        let used: i64 = conn
            .query_row(
                "SELECT used FROM precedents WHERE id = ?1",
                [id.as_str().unwrap()],
                |r| r.get(0),
            )
            .unwrap();
        assert!(used >= 1, "{id}");
    }
}

/// The container image: a numeric non-root user and group, plain logs, a grace period inside
/// Docker's default stop timeout (10 s), a health check by the binary itself (the image has no
/// curl), and no base files sent to the build.
#[test]
fn the_image_runs_unprivileged_with_its_own_health_check() {
    let docker = repo_file("Dockerfile");
    assert!(docker.contains("\nUSER 10001:10001\n"), "{docker}");
    assert!(docker.contains("NO_COLOR=1"));
    let installs = docker.split("FROM ").last().unwrap();
    assert!(!installs.contains(" curl"), "the runtime image installs no curl");
    assert!(docker.contains(r#"CMD ["/usr/local/bin/hiermap", "health""#));
    let grace: u64 = docker
        .split("HIERMAP_GRACE_S=")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("the image sets HIERMAP_GRACE_S");
    assert!(grace < 10, "grace {grace} s");
    let ignore = repo_file(".dockerignore");
    assert!(ignore.lines().any(|l| l.trim() == "**/*.db"), "{ignore}");
}

/// `compose.yaml`: PostgreSQL, two servers on one database (through the PostgreSQL service,
/// stopped after their grace period) and a proxy in front of both.
#[test]
fn the_compose_file_runs_two_servers_on_one_postgres_behind_a_proxy() {
    let compose = repo_file("compose.yaml");
    assert!(compose.contains("\n  postgres:\n"), "{compose}");
    assert!(compose.contains("image: postgres:"));
    assert!(compose.contains("HIERMAP_DB: postgres://hiermap:hiermap@postgres:5432/hiermap"));
    assert!(
        compose.contains("POSTGRES_DB: hiermap"),
        "the database exists before the servers start"
    );
    assert!(compose.contains("condition: service_healthy"));
    for server in ["hiermap-a", "hiermap-b"] {
        assert!(compose.contains(&format!("\n  {server}:")), "{server}");
        assert!(
            compose.contains(&format!("server {server}:8080")),
            "the proxy sends to {server}"
        );
    }
    let grace: u64 = compose
        .split("stop_grace_period: ")
        .nth(1)
        .and_then(|r| r.split('s').next())
        .and_then(|v| v.trim().parse().ok())
        .expect("a stop grace period in seconds");
    assert!(grace > 8, "longer than the image's HIERMAP_GRACE_S: {grace}");
    assert!(compose.contains("proxy_buffering off"), "event streams pass unbuffered");
}
