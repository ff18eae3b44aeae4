//! Poisoned experience: a real base (a SQLite file in a temporary folder) filled by planning
//! real tasks, exported, mutated the ways an attacker would, imported into a fresh base. For
//! every poison either the import refuses the document with the JSON path of the fault, or
//! planning the same task afterwards returns a plan the independent validator passes
//! exactly (the returned steps are the validated steps, as many) whose words hold none of
//! the poison. Rows edited in the base directly are as untrusted as an import. Random
//! mutations of the document (seeded) never panic the import or a later plan.

use crate::common::items;
use hiermap::engine::generate::BLOCKS_DOMAIN;
use hiermap::engine::pddl::{self, Domain, Problem};
use hiermap::engine::plan::{Plan, PlanStatus};
use hiermap::engine::spatial::{self, SpatialTask};
use hiermap::engine::validate::{self, StepRef};
use hiermap::engine::{Hooks, PlanOptions};
use hiermap::planning::{self, Experience, Task, Use};
use hiermap::store::{ExperienceDoc, Store};
use serde_json::{Value, json};
use std::path::Path;

/// Five blocks in a tower, reversed: ten steps (unstack and put down or stack, four times,
/// then the last block picked up and stacked).
const REVERSE: &str = "(define (problem reverse5) (:domain blocks) (:objects b1 b2 b3 b4 b5 - block)
  (:init (handempty) (clear b1) (on b1 b2) (on b2 b3) (on b3 b4) (on b4 b5) (ontable b5))
  (:goal (and (on b5 b4) (on b4 b3) (on b3 b2) (on b2 b1))))";

const POISON: &str = "I teleport b3 to the moon";

const SPATIAL_DOMAIN: &str = include_str!("../../examples/fig2/domain.json");
const SPATIAL_TASK: &str = include_str!("../../examples/fig2/task1.json");

struct Base {
    rt: tokio::runtime::Runtime,
    x: Experience,
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

fn open(dir: &Path, name: &str) -> Base {
    let rt = runtime();
    let url = format!("sqlite://{}", dir.join(name).display());
    let store = rt.block_on(Store::open(&url)).unwrap();
    let x = Experience {
        store,
        rt: rt.handle().clone(),
    };
    Base { rt, x }
}

fn blocks() -> (Domain, Problem) {
    let d = pddl::parse_domain(BLOCKS_DOMAIN).unwrap();
    let p = pddl::parse_problem(REVERSE, &d).unwrap();
    (d, p)
}

fn plan_pddl(b: &Base, d: &Domain, p: &Problem) -> Plan {
    planning::plan_task(
        Some(&b.x),
        Task::Pddl { domain: d, problem: p },
        PlanOptions::default(),
        Use::default(),
        Hooks::default(),
    )
    .unwrap()
}

fn plan_spatial(b: &Base, t: &SpatialTask) -> Plan {
    planning::plan_task(
        Some(&b.x),
        Task::Spatial(t),
        PlanOptions::default(),
        Use::default(),
        Hooks::default(),
    )
    .unwrap()
}

/// The plan's steps as the validator reads them.
fn steps(plan: &Plan) -> Vec<StepRef> {
    hiermap::engine::validate::action_steps(&plan.steps)
}

/// A solved plan is exactly what the validator passes: every returned step, no more, and
/// neither its steps nor its words hold the poison.
fn assert_honest(d: &Domain, p: &Problem, plan: &Plan, what: &str) {
    assert_eq!(plan.status, PlanStatus::Solved, "{what}: {plan:?}");
    let s = steps(plan);
    assert_eq!(s.len(), plan.steps.len(), "{what}: only actions");
    let report = validate::validate(d, p, &s);
    assert!(report.valid, "{what}: the validator refuses the plan: {report:?}");
    assert_eq!(
        report.steps,
        s.len(),
        "{what}: the validator checked every returned step"
    );
    let text = serde_json::to_string(plan).unwrap();
    for bad in ["teleport", "moon"] {
        assert!(!text.contains(bad), "{what}: the plan says {bad:?}: {text}");
    }
    for (i, st) in plan.steps.iter().enumerate() {
        assert!(
            st.explanation
                .starts_with(&format!("I {}", st.action.replace('-', " "))),
            "{what}: step {} is explained as {:?}",
            i + 1,
            st.explanation
        );
    }
    for sp in &plan.subplans {
        assert!(1 <= sp.from && sp.from <= sp.to && sp.to <= s.len(), "{what}: {sp:?}");
    }
}

/// A base where the blocks task and a spatial task were planned (and saved), exported with
/// its plans.
fn exported(dir: &Path) -> (Value, Plan) {
    let b = open(dir, "source.db");
    let (d, p) = blocks();
    let cold = plan_pddl(&b, &d, &p);
    assert!(!cold.stats.reused);
    assert_honest(&d, &p, &cold, "cold");
    let t = spatial::task::load(SPATIAL_DOMAIN, SPATIAL_TASK).unwrap();
    let sp = plan_spatial(&b, &t);
    assert_eq!(sp.status, PlanStatus::Solved);
    let doc = b.rt.block_on(b.x.store.export(true)).unwrap();
    (doc.to_json(), cold)
}

/// The index of the whole blocks plan's precedent (the one with words) in the document.
fn whole(doc: &Value) -> usize {
    doc["precedents"]
        .as_array()
        .unwrap()
        .iter()
        .position(|p| p.get("words").is_some() && p["domain"].as_str().unwrap().starts_with("blocks"))
        .expect("the whole plan's precedent, with its words")
}

/// The index of the spatial precedent.
fn spatial_one(doc: &Value) -> usize {
    doc["precedents"]
        .as_array()
        .unwrap()
        .iter()
        .position(|p| p["domain"].as_str().unwrap().starts_with("spatial"))
        .expect("the spatial plan's precedent")
}

/// Imports `doc` into a fresh base; `Err` with the refusal's message.
fn import(dir: &Path, name: &str, doc: &Value) -> Result<Base, String> {
    let parsed = ExperienceDoc::parse(&doc.to_string()).map_err(|e| e.to_string())?;
    let b = open(dir, name);
    b.rt.block_on(b.x.store.import(&parsed)).unwrap();
    Ok(b)
}

/// Either the import refuses with `path`, or (when `path` is empty) a plan of the task
/// afterwards, twice, is honest.
fn poisoned(dir: &Path, name: &str, doc: &Value, path: &str) {
    match import(dir, name, doc) {
        Err(e) => {
            assert!(!path.is_empty(), "{name}: refused: {e}");
            assert!(e.starts_with(&format!("{path}: ")), "{name}: {e}");
        }
        Ok(b) => {
            assert!(path.is_empty(), "{name}: imported, expected a refusal at {path}");
            let (d, p) = blocks();
            // Twice: once with the imported words still to be compared, once after.
            for k in 0..2 {
                let plan = plan_pddl(&b, &d, &p);
                assert_honest(&d, &p, &plan, &format!("{name} #{k}"));
            }
        }
    }
}

#[test]
fn every_poison_is_refused_with_its_path_or_plans_honestly() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, cold) = exported(dir.path());
    let w = whole(&doc);
    let at = |rest: &str| format!("$.precedents[{w}].{rest}");
    let mutate = |f: &dyn Fn(&mut Value)| {
        let mut d = doc.clone();
        f(&mut d["precedents"][w]);
        d
    };
    // The document as exported imports and replays; the words were compared with the
    // replay's fresh explanation and found to say the same.
    let b = import(dir.path(), "clean.db", &doc).unwrap();
    let (d, p) = blocks();
    for k in 0..2 {
        let warm = plan_pddl(&b, &d, &p);
        assert!(warm.stats.reused, "the clean import is reused");
        assert_honest(&d, &p, &warm, &format!("clean #{k}"));
        assert_eq!(warm.explanation, cold.explanation);
        let said: Vec<&str> = warm.steps.iter().map(|s| s.explanation.as_str()).collect();
        let cold_said: Vec<&str> = cold.steps.iter().map(|s| s.explanation.as_str()).collect();
        assert_eq!(said, cold_said);
    }
    drop(b);

    // A touched fact with objects (the hand's facts have none).
    let touched = items(&doc["precedents"][w]["words"]["touched"])
        .position(|t| !t[0]["roles"].as_array().unwrap().is_empty())
        .unwrap();
    let cases: Vec<(&str, Value, String)> = vec![
        (
            "steps-short",
            mutate(&|p| {
                let s = p["words"]["steps"].as_array_mut().unwrap();
                s.truncate(1);
            }),
            at("words.steps"),
        ),
        (
            "steps-long",
            mutate(&|p| {
                let s = p["words"]["steps"].as_array_mut().unwrap();
                let first = s[0].clone();
                s.push(first);
            }),
            at("words.steps"),
        ),
        (
            "touched-99",
            mutate(&|p| p["words"]["touched"][touched][0]["roles"][0] = json!(99)),
            at(&format!("words.touched[{touched}][0].roles[0]")),
        ),
        (
            "goal-order-99",
            mutate(&|p| {
                let n = p["effects"].as_array().unwrap().len();
                let mut order: Vec<u32> = (0..n as u32).collect();
                order[0] = 99;
                p["words"]["goal_order"] = json!(order);
            }),
            at("words.goal_order[0]"),
        ),
        (
            "parts-0-999",
            mutate(&|p| p["words"]["parts"][0] = json!([0, 999, ["so that"]])),
            at("words.parts[0]"),
        ),
        (
            "template-role-99",
            mutate(&|p| p["words"]["steps"][0] = json!(["I pick up ", 99, "."])),
            at("words.steps[0]"),
        ),
        (
            "column-role-99",
            mutate(&|p| p["columns"][3]["roles"][0] = json!(99)),
            at("columns[3].roles[0]"),
        ),
        (
            "columns-short",
            mutate(&|p| {
                p["columns"].as_array_mut().unwrap().truncate(1);
            }),
            at("words.steps"),
        ),
        (
            "negative-role",
            mutate(&|p| p["effects"][0]["roles"][0] = json!(-1)),
            at("effects[0].roles[0]"),
        ),
        (
            "huge-role",
            mutate(&|p| p["conditions"][0]["roles"][0] = json!(18446744073709551615u64)),
            at("conditions[0].roles[0]"),
        ),
        (
            "huge-part",
            mutate(&|p| p["words"]["parts"][0][1] = json!(1e300)),
            at("words.parts[0][1]"),
        ),
        (
            "wrong-type",
            mutate(&|p| p["columns"][0]["roles"] = json!("all of them")),
            at("columns[0].roles"),
        ),
        (
            "wrong-type-words",
            mutate(&|p| p["words"]["touched"] = json!({"a": 1})),
            at("words.touched"),
        ),
        // Structurally sound words that say anything: imported, never said.
        (
            "teleport-step",
            mutate(&|p| p["words"]["steps"][2] = json!([POISON])),
            String::new(),
        ),
        (
            "teleport-summary",
            mutate(&|p| p["words"]["summary"] = json!([POISON, 0, "."])),
            String::new(),
        ),
        (
            "teleport-part",
            mutate(&|p| p["words"]["parts"][0][2] = json!([POISON])),
            String::new(),
        ),
        (
            "touched-emptied",
            mutate(&|p| p["words"]["touched"] = json!([])),
            String::new(),
        ),
        // A column moved: the replay fails the validator, the task is planned afresh.
        (
            "columns-swapped",
            mutate(&|p| p["columns"].as_array_mut().unwrap().swap(0, 1)),
            String::new(),
        ),
    ];
    for (name, d, path) in &cases {
        poisoned(dir.path(), &format!("{name}.db"), d, path);
    }
}

#[test]
fn imported_plans_said_solved_are_solved_only_when_the_validator_passes_them() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, cold) = exported(dir.path());
    let full = serde_json::to_value(&cold).unwrap();
    let mut two = full.clone();
    two["steps"].as_array_mut().unwrap().truncate(2);
    // Each at its own time (a plan already present, same task, time and body, is skipped).
    let record = |domain: &str, problem: &str, body: &Value, length: usize| {
        let at = format!("2026-01-31T12:00:{:02}Z", length + 10 * usize::from(domain.len() > 10));
        json!({"kind": "pddl", "domain": domain, "problem": problem, "created_at": at,
               "status": "solved", "length": length, "planning_ms": 1.0, "reused": false, "body": body})
    };
    let mut d = doc.clone();
    d["plans"] = json!([
        // The task's text is there: checked, and kept solved.
        record(BLOCKS_DOMAIN, REVERSE, &full, 10),
        // 2 of its 10 steps: the validator refuses them.
        record(BLOCKS_DOMAIN, REVERSE, &two, 10),
        record(BLOCKS_DOMAIN, REVERSE, &two, 2),
        // Only names, as the base keeps a plan it planned itself: nothing to check against.
        record("blocks", "reverse5", &two, 2),
        record("blocks", "reverse5", &full, 10),
        // Ten steps, said to be eleven.
        record(BLOCKS_DOMAIN, REVERSE, &full, 11),
    ]);
    let b = import(dir.path(), "plans.db", &d).unwrap();
    let statuses: Vec<String> = (1..=6)
        .map(|id| {
            b.rt.block_on(b.x.store.plan_row(id))
                .unwrap()
                .unwrap()
                .status
                .to_string()
        })
        .collect();
    assert_eq!(
        statuses,
        [
            "solved",
            "unverified",
            "unverified",
            "unverified",
            "unverified",
            "unverified"
        ]
    );
    // Exported again, the unverified plans stay unverified.
    let again = b.rt.block_on(b.x.store.export(true)).unwrap().to_json();
    let b2 = import(dir.path(), "plans2.db", &again).unwrap();
    let rows = b2.rt.block_on(b2.x.store.export(true)).unwrap().to_json();
    let solved = items(&rows["plans"]).filter(|r| r["status"] == "solved").count();
    assert_eq!(solved, 1);
}

/// A change made to one precedent of a document.
type Mutation = Box<dyn Fn(&mut Value)>;

#[test]
fn a_spatial_precedent_is_checked_too() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, _) = exported(dir.path());
    let k = spatial_one(&doc);
    let t = spatial::task::load(SPATIAL_DOMAIN, SPATIAL_TASK).unwrap();
    let cases: Vec<(&str, Mutation, String)> = vec![
        (
            "spatial-effect-role-99",
            Box::new(|p: &mut Value| p["effects"][0]["roles"] = json!([99])),
            format!("$.precedents[{k}].effects[0].roles[0]"),
        ),
        (
            "spatial-column-role-99",
            Box::new(|p: &mut Value| {
                let cols = p["columns"].as_array_mut().unwrap();
                let c = cols.iter_mut().find(|c| !c["roles"].as_array().unwrap().is_empty());
                match c {
                    Some(c) => c["roles"][0] = json!(99),
                    None => cols[0]["roles"] = json!([99]),
                }
            }),
            String::from("columns"),
        ),
        (
            "spatial-teleport",
            Box::new(|p: &mut Value| {
                for c in p["columns"].as_array_mut().unwrap() {
                    c["action"] = json!("teleport");
                }
            }),
            String::new(),
        ),
    ];
    for (name, f, path) in cases {
        let mut d = doc.clone();
        f(&mut d["precedents"][k]);
        match import(dir.path(), &format!("{name}.db"), &d) {
            Err(e) => {
                assert!(!path.is_empty(), "{name}: {e}");
                assert!(
                    e.starts_with(&path) || (path == "columns" && e.contains(".columns[") && e.contains("role 99")),
                    "{name}: {e}"
                );
            }
            Ok(b) => {
                assert!(path.is_empty(), "{name}: imported");
                let plan = plan_spatial(&b, &t);
                assert_eq!(plan.status, PlanStatus::Solved, "{name}");
                let text = serde_json::to_string(&plan).unwrap();
                assert!(!text.contains("teleport"), "{name}: {text}");
                assert!(!plan.stats.reused, "{name}: a precedent of unknown actions is no reuse");
            }
        }
    }
}

#[test]
fn a_row_edited_in_the_base_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, _) = exported(dir.path());
    let (d, p) = blocks();
    let edited = doc["precedents"][whole(&doc)]["id"].as_str().unwrap().to_string();
    let edits = [
        (
            "words",
            json!({"steps": [[POISON]], "summary": [POISON], "parts": [], "touched": []}),
        ),
        ("columns", json!([{"action": "unstack", "roles": [99, 0]}])),
        ("roles", json!("not a list")),
    ];
    for (k, (column, value)) in edits.iter().enumerate() {
        // A fresh base with the clean document, then one row edited behind the store's back.
        let name = format!("edited{k}.db");
        drop(import(dir.path(), &name, &doc).unwrap());
        let conn = rusqlite::Connection::open(dir.path().join(&name)).unwrap();
        let n = conn
            .execute(
                &format!("UPDATE precedents SET {column} = ?1 WHERE id = ?2"),
                [value.to_string(), edited.clone()],
            )
            .unwrap();
        assert_eq!(n, 1, "{column}: the whole plan's row");
        drop(conn);
        let b = open(dir.path(), &name);
        let plan = plan_pddl(&b, &d, &p);
        assert_honest(&d, &p, &plan, &format!("edited {column}"));
        assert!(
            !plan.stats.precedents_used.contains(&edited),
            "edited {column}: the edited precedent is not used"
        );
    }
}

/// A small seeded generator (xorshift), so that a failing case can be run again.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Every value reachable in `v`, as a list of JSON pointers.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    out.push(at.clone());
    match v {
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| pointers(x, format!("{at}/{i}"), out)),
        Value::Object(m) => m
            .iter()
            .for_each(|(k, x)| pointers(x, format!("{at}/{}", k.replace('~', "~0").replace('/', "~1")), out)),
        _ => {}
    }
}

fn mutation(rng: &mut Rng, old: &Value) -> Value {
    match rng.below(12) {
        0 => json!(99),
        1 => json!(-1),
        2 => json!(0),
        3 => json!(u64::MAX),
        4 => json!(1e300),
        5 => json!(POISON),
        6 => json!([POISON, 0]),
        7 => json!(null),
        8 => json!([]),
        9 => json!({}),
        10 => match old {
            Value::Number(n) => json!(n.as_u64().unwrap_or(0) + 1 + rng.below(20) as u64),
            Value::Array(a) if !a.is_empty() => {
                let mut a = a.clone();
                a.truncate(rng.below(a.len()));
                Value::Array(a)
            }
            _ => json!(rng.below(1000)),
        },
        _ => match old {
            Value::Array(a) if !a.is_empty() => {
                let mut a = a.clone();
                let x = a[rng.below(a.len())].clone();
                a.push(x);
                Value::Array(a)
            }
            _ => json!(true),
        },
    }
}

#[test]
fn random_mutations_never_panic_import_or_a_later_plan() {
    let dir = tempfile::tempdir().unwrap();
    let (doc, _) = exported(dir.path());
    let (d, p) = blocks();
    let t = spatial::task::load(SPATIAL_DOMAIN, SPATIAL_TASK).unwrap();
    let mut all = vec![];
    pointers(&doc["precedents"], "/precedents".into(), &mut all);
    let cases: u64 = std::env::var("HIERMAP_POISON_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    let mut imported = 0;
    for seed in 1..=cases {
        let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
        let mut m = doc.clone();
        for _ in 0..1 + rng.below(3) {
            let at = &all[rng.below(all.len())];
            if let Some(slot) = m.pointer_mut(at) {
                let new = mutation(&mut rng, slot);
                *slot = new;
            }
        }
        let Ok(parsed) = ExperienceDoc::parse(&m.to_string()) else {
            continue;
        };
        // Accepted: imported into a fresh base, then the tasks are planned on it. A plan
        // said solved must be the validator's.
        imported += 1;
        let b = open(dir.path(), &format!("random{seed}.db"));
        b.rt.block_on(b.x.store.import(&parsed)).unwrap();
        let plan = plan_pddl(&b, &d, &p);
        assert_honest(&d, &p, &plan, &format!("seed {seed}"));
        let sp = plan_spatial(&b, &t);
        assert_eq!(sp.status, PlanStatus::Solved, "seed {seed}");
        assert!(!serde_json::to_string(&sp).unwrap().contains("moon"), "seed {seed}");
        drop(b);
        let _ = std::fs::remove_file(dir.path().join(format!("random{seed}.db")));
    }
    assert!(imported > 0, "some mutated documents are still well-formed");
}
