//! Helpers shared by the integration tests: fixture loading, plan simulation on ground
//! tasks, and conversions between engine plans and validator steps.
#![allow(dead_code)]

pub mod app;
pub mod bin;
pub mod server;

use hiermap::engine::Plan;
use hiermap::engine::ground::ground;
use hiermap::engine::pddl::{Domain, Problem, parse_domain, parse_problem};
use hiermap::engine::search::situation::{applicable, apply, from_facts, has, words_for};
use hiermap::engine::task::{ActionId, GroundTask};
use hiermap::engine::validate::StepRef;
use std::path::PathBuf;

/// Absolute path of a file under `tests/fixtures/`.
/// The experience base of a test whose SQLite file would be `db`: that file, or, with
/// `HIERMAP_TEST_BACKEND=postgres`, a database of its own (the same one for the same path,
/// made if missing) on the PostgreSQL server `HIERMAP_TEST_POSTGRES` names. `.ci/run` runs
/// the HTTP tests both ways.
pub fn base_url(db: &std::path::Path) -> String {
    match std::env::var("HIERMAP_TEST_BACKEND").as_deref() {
        Err(_) | Ok("") | Ok("sqlite") => format!("sqlite://{}", db.display()),
        Ok("postgres") => {
            use sha2::Digest;
            let server = std::env::var("HIERMAP_TEST_POSTGRES")
                .expect("HIERMAP_TEST_BACKEND=postgres needs HIERMAP_TEST_POSTGRES=URL (a PostgreSQL database)");
            let hash = sha2::Sha256::digest(db.display().to_string().as_bytes());
            let name: String = format!(
                "t_{}",
                hash[..10].iter().map(|b| format!("{b:02x}")).collect::<String>()
            );
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .expect("a runtime");
            match rt.block_on(hiermap::store::postgres::create_database(&server, &name)) {
                Ok(url) => url,
                // Made before, for the same path (a restarted server).
                Err(hiermap::store::StoreError::Sql(sqlx::Error::Database(e)))
                    if e.code().as_deref() == Some("42P04") =>
                {
                    hiermap::store::postgres::database_url(&server, &name)
                }
                Err(e) => panic!("a test database on {server}: {e}"),
            }
        }
        Ok(other) => panic!("HIERMAP_TEST_BACKEND={other}: sqlite or postgres"),
    }
}

/// Whether some step of `plan` does `action` with `args`.
pub fn has_step(plan: &Plan, action: &str, args: &[&str]) -> bool {
    plan.steps.iter().any(|s| s.action == action && s.args == args)
}

/// The elements of a JSON array (a test's failure when it is not one).
pub fn items(v: &serde_json::Value) -> std::slice::Iter<'_, serde_json::Value> {
    v.as_array().unwrap_or_else(|| panic!("not an array: {v}")).iter()
}

pub fn fixture_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("fixtures")
        .join(rel)
}

/// The text of a fixture file.
pub fn fixture(rel: &str) -> String {
    let p = fixture_path(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()))
}

/// A file of the repository, as text.
pub fn repo_file(name: &str) -> String {
    std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(name)).unwrap()
}

/// Parses a fixture domain and problem.
pub fn load(domain: &str, problem: &str) -> (Domain, Problem) {
    let d = parse_domain(&fixture(domain)).unwrap_or_else(|e| panic!("{domain}: {e}"));
    let p = parse_problem(&fixture(problem), &d).unwrap_or_else(|e| panic!("{problem}: {e}"));
    (d, p)
}

/// Parses and grounds a fixture task.
pub fn load_task(domain: &str, problem: &str) -> (Domain, Problem, GroundTask) {
    let (d, p) = load(domain, problem);
    let t = ground(&d, &p).unwrap_or_else(|e| panic!("grounding {problem}: {e}"));
    (d, p, t)
}

/// Runs `plan` on the task's bitset situations, asserting every step is applicable;
/// returns the final situation.
pub fn simulate(task: &GroundTask, plan: &[ActionId]) -> Vec<u64> {
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut next = vec![];
    for (i, &a) in plan.iter().enumerate() {
        let act = &task.actions[a as usize];
        assert!(
            applicable(&s, act),
            "step {} {} is not applicable",
            i + 1,
            task.action_name(a)
        );
        apply(task, &s, act, &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    s
}

/// The bitset goal test of a ground task.
pub fn is_goal(task: &GroundTask, s: &[u64]) -> bool {
    task.goal.iter().all(|&f| has(s, f)) && task.goal_neg.iter().all(|&f| !has(s, f))
}

/// The visible steps of an engine plan (hidden helper actions left out) as validator steps.
pub fn step_refs(task: &GroundTask, plan: &[ActionId]) -> Vec<StepRef> {
    let sy = &task.model.symbols;
    plan.iter()
        .map(|&a| &task.actions[a as usize])
        .filter(|a| !a.hidden)
        .map(|a| StepRef {
            action: sy.name(a.name).to_string(),
            args: a.args.iter().map(|&x| sy.name(x).to_string()).collect(),
        })
        .collect()
}

/// The action steps of a [`Plan`] as validator steps (communication is no action).
pub fn plan_refs(plan: &Plan) -> Vec<StepRef> {
    hiermap::engine::validate::action_steps(&plan.steps)
}

/// A validator step from text like `"pick ball1 rooma left"`.
pub fn step(text: &str) -> StepRef {
    let mut parts = text.split_whitespace().map(str::to_string);
    let action = parts.next().expect("an action name");
    StepRef {
        action,
        args: parts.collect(),
    }
}

pub fn steps(texts: &[&str]) -> Vec<StepRef> {
    texts.iter().map(|t| step(t)).collect()
}

/// The id of the ground action printed as `(name arg …)`.
pub fn action_id(task: &GroundTask, text: &str) -> ActionId {
    (0..task.actions.len() as ActionId)
        .find(|&a| task.action_name(a) == text)
        .unwrap_or_else(|| panic!("no ground action {text}"))
}

/// The id of the fact printed as `(pred arg …)`.
pub fn fact_id(task: &GroundTask, text: &str) -> u32 {
    (0..task.facts.len() as u32)
        .find(|&f| task.fact_name(f) == text)
        .unwrap_or_else(|| panic!("no fact {text}"))
}

pub fn has_fact(task: &GroundTask, text: &str) -> bool {
    (0..task.facts.len() as u32).any(|f| task.fact_name(f) == text)
}

pub fn has_action(task: &GroundTask, text: &str) -> bool {
    (0..task.actions.len() as ActionId).any(|a| task.action_name(a) == text)
}
