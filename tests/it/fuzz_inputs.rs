//! Seeded fuzzing of every reader a user's bytes reach: the PDDL reader (mutated domains and
//! problems, random s-expression trees, deep nesting), the spatial loader (JSON values swapped
//! for hostile ones at random places), and the plan reader. Properties: no reader panics,
//! overflows its stack or runs past its budget; a refusal names a place that exists in the
//! input (a line:column inside the text, a JSON path from `$`); what is accepted plans under
//! a short time limit without a panic, and a plan said to be solved passes the validator.
//!
//! `cargo test` runs a few thousand cases from fixed seeds (the same cases on every machine);
//! `HIERMAP_FUZZ_CASES=N` runs N cases a property, and `HIERMAP_FUZZ_SEED=S` another seed, for
//! longer runs.

use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use hiermap::engine::pddl::{self, PddlError};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::{PlanOptions, spatial, validate};
use hiermap::planning::{self, Task, Use};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use serde_json::Value;
use std::time::{Duration, Instant};

fn config(cases: u32) -> Config {
    let cases = std::env::var("HIERMAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    let seed = std::env::var("HIERMAP_FUZZ_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x4849_4552);
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    }
}

const GRIPPER_DOMAIN: &str = include_str!("../fixtures/gripper/domain.pddl");
const GRIPPER_PROBLEM: &str = include_str!("../fixtures/gripper/p01.pddl");
const WORKSHOP_DOMAIN: &str = include_str!("../fixtures/workshop/domain.pddl");
const WORKSHOP_PROBLEM: &str = include_str!("../fixtures/workshop/p02-or.pddl");
const SPATIAL_DOMAIN: &str = include_str!("../fixtures/http/spatial-domain.json");
const SPATIAL_TASKS: [&str; 3] = [
    include_str!("../fixtures/http/spatial-room.json"),
    include_str!("../fixtures/spatial/handover.json"),
    include_str!("../fixtures/spatial/three_tables.json"),
];

/// The place a PDDL error names must be inside the text it was read from.
fn place_is_inside(text: &str, e: &PddlError) -> Result<(), TestCaseError> {
    let Some(pos) = e.pos() else { return Ok(()) };
    let lines = text.split('\n').count() as u32;
    prop_assert!(
        pos.line >= 1 && pos.line <= lines.max(1),
        "{e} names line {} of {lines}",
        pos.line
    );
    let line = text.split('\n').nth(pos.line as usize - 1).unwrap_or("");
    prop_assert!(
        pos.col >= 1 && pos.col as usize <= line.chars().count() + 1,
        "{e} names column {} of a line of {} characters",
        pos.col,
        line.chars().count()
    );
    Ok(())
}

/// Mutations of a text: a byte-level edit at a random place, drawn from edits that tend to
/// reach deep into a reader (parentheses, variables, keywords, huge numbers, non-ASCII).
fn mutate(text: &str, edits: &[(usize, usize, u8)]) -> String {
    const PIECES: [&str; 16] = [
        "(",
        ")",
        "?",
        "?x",
        " - ",
        "(and ",
        "(not ",
        "(forall (?v) ",
        "(either a b) ",
        ":parameters",
        "99999999999999999999",
        "\u{feff}",
        "é",
        ";",
        "\n",
        "(= (total-cost) 1)",
    ];
    let mut s: Vec<char> = text.chars().collect();
    for &(at, len, kind) in edits {
        if s.is_empty() {
            break;
        }
        let at = at % s.len();
        match kind % 4 {
            0 => {
                let end = (at + len % 40).min(s.len());
                s.drain(at..end);
            }
            1 => {
                let piece = PIECES[len % PIECES.len()];
                for (k, c) in piece.chars().enumerate() {
                    s.insert(at + k, c);
                }
            }
            2 => {
                let end = (at + len % 60).min(s.len());
                let copy: Vec<char> = s[at..end].to_vec();
                for (k, c) in copy.into_iter().enumerate() {
                    s.insert(end + k, c);
                }
            }
            _ => s[at] = char::from(b"()?- ab1:\t"[len % 10]),
        }
    }
    s.into_iter().collect()
}

/// A short planning run on what was read: no panic; a solved plan validates.
fn plan_briefly(d: &pddl::Domain, p: &pddl::Problem) -> Result<(), TestCaseError> {
    let opts = PlanOptions {
        time_limit: Some(Duration::from_millis(200)),
        ..PlanOptions::default()
    };
    let t = Instant::now();
    let out = planning::plan_and_keep(
        None,
        Task::Pddl { domain: d, problem: p },
        opts,
        Use {
            reuse: false,
            save: false,
        },
        Default::default(),
    );
    prop_assert!(
        t.elapsed() < Duration::from_millis(1200),
        "planning took {:?}",
        t.elapsed()
    );
    if let Ok((plan, _)) = out
        && plan.status == PlanStatus::Solved
    {
        let steps: Vec<validate::StepRef> = validate::read_plan_steps(&plan.to_ipc()).expect("our own IPC text reads");
        let report = validate::validate(d, p, &steps);
        prop_assert!(report.valid, "a solved plan fails validation: {:?}", report.failure);
    }
    Ok(())
}

fn pddl_pair() -> impl Strategy<Value = (&'static str, String)> {
    prop_oneof![
        Just((BLOCKS_DOMAIN, blocks_problem(5, 3))),
        Just((GRIPPER_DOMAIN, GRIPPER_PROBLEM.to_string())),
        Just((WORKSHOP_DOMAIN, WORKSHOP_PROBLEM.to_string())),
    ]
}

fn edits() -> impl Strategy<Value = Vec<(usize, usize, u8)>> {
    prop::collection::vec((any::<usize>(), any::<usize>(), any::<u8>()), 1..6)
}

proptest! {
    #![proptest_config(config(600))]

    #[test]
    fn mutated_problems_are_read_or_refused_at_a_real_place(pair in pddl_pair(), e in edits()) {
        let (dtext, ptext) = pair;
        let d = pddl::parse_domain(dtext).expect("the fixture domain reads");
        let text = mutate(&ptext, &e);
        match pddl::parse_problem(&text, &d) {
            Ok(p) => plan_briefly(&d, &p)?,
            Err(err) => place_is_inside(&text, &err)?,
        }
    }

    #[test]
    fn mutated_domains_are_read_or_refused_at_a_real_place(pair in pddl_pair(), e in edits()) {
        let (dtext, ptext) = pair;
        let text = mutate(dtext, &e);
        match pddl::parse_domain(&text) {
            Ok(d) => {
                if let Ok(p) = pddl::parse_problem(&ptext, &d) {
                    plan_briefly(&d, &p)?;
                }
            }
            Err(err) => place_is_inside(&text, &err)?,
        }
    }
}

/// Random s-expression trees, some of them very deep: the reader must refuse what is too
/// deep with a place, never recurse on it.
fn tree(depth: u32) -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("(on b1 b2)".to_string()),
        Just("(clear b1)".to_string()),
        Just("x".to_string()),
        Just("?y".to_string()),
    ];
    leaf.prop_recursive(depth, 64, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(|v| format!("(and {})", v.join(" "))),
            inner.clone().prop_map(|x| format!("(not {x})")),
            prop::collection::vec(inner, 0..3).prop_map(|v| format!("(or {})", v.join(" "))),
        ]
    })
}

proptest! {
    #![proptest_config(config(400))]

    #[test]
    fn random_goal_trees_never_crash_the_reader(goal in tree(12), wrap in 0usize..3, deep in 0usize..30_000) {
        let d = pddl::parse_domain(BLOCKS_DOMAIN).unwrap();
        // Some goals go inside a tower of `and`/`not` thousands deep.
        let (open, close) = match wrap {
            0 => (String::new(), String::new()),
            1 => ("(and ".repeat(deep), ")".repeat(deep)),
            _ => ("(not ".repeat(deep), ")".repeat(deep)),
        };
        let text = format!(
            "(define (problem t) (:domain blocks) (:objects b1 b2 - block)\n (:init (ontable b1) (ontable b2) (clear b1) (clear b2) (handempty))\n (:goal {open}{goal}{close}))"
        );
        match pddl::parse_problem(&text, &d) {
            Ok(p) => plan_briefly(&d, &p)?,
            Err(err) => place_is_inside(&text, &err)?,
        }
    }

    #[test]
    fn any_text_given_as_a_plan_is_read_or_refused(text in "[()a-z0-9 ;\n{}\"\\[\\]:,-]{0,400}") {
        let d = pddl::parse_domain(BLOCKS_DOMAIN).unwrap();
        let p = pddl::parse_problem(&blocks_problem(4, 1), &d).unwrap();
        if let Ok(steps) = validate::read_plan_steps(&text) {
            let _ = validate::validate(&d, &p, &steps);
        }
    }
}

/// Every place in a JSON document, as (JSON pointer, JSON path).
fn places(v: &Value, pointer: String, path: String, out: &mut Vec<(String, String)>) {
    out.push((pointer.clone(), path.clone()));
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = k.replace('~', "~0").replace('/', "~1");
                places(x, format!("{pointer}/{key}"), format!("{path}.{k}"), out);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                places(x, format!("{pointer}/{i}"), format!("{path}[{i}]"), out);
            }
        }
        _ => {}
    }
}

fn hostile_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        Just(Value::Bool(true)),
        Just(serde_json::json!(-1)),
        Just(serde_json::json!(0)),
        Just(serde_json::json!(1e308)),
        Just(serde_json::json!(-1e308)),
        Just(serde_json::json!(u64::MAX)),
        Just(serde_json::json!(i64::MIN)),
        Just(serde_json::json!(0.5)),
        Just(serde_json::json!("")),
        Just(serde_json::json!("<script>x</script>")),
        Just(serde_json::json!([])),
        Just(serde_json::json!([1, 2])),
        Just(serde_json::json!([0, 0, 1e9, 1e9])),
        Just(serde_json::json!({})),
        Just(serde_json::json!({"x": 1})),
    ]
}

proptest! {
    #![proptest_config(config(800))]

    #[test]
    fn hostile_spatial_values_are_loaded_or_refused_at_a_path(
        k in 0usize..SPATIAL_TASKS.len(),
        picks in prop::collection::vec((any::<usize>(), hostile_value()), 1..4),
        on_domain in any::<bool>(),
    ) {
        let mut task: Value = serde_json::from_str(SPATIAL_TASKS[k]).unwrap();
        let mut domain: Value = serde_json::from_str(SPATIAL_DOMAIN).unwrap();
        let target = if on_domain { &mut domain } else { &mut task };
        for (at, value) in picks {
            let mut all = vec![];
            places(target, String::new(), "$".into(), &mut all);
            let (pointer, _) = &all[at % all.len()];
            if pointer.is_empty() {
                continue;
            }
            if let Some(slot) = target.pointer_mut(pointer) {
                *slot = value;
            }
        }
        let t = Instant::now();
        match spatial::load(&domain.to_string(), &task.to_string()) {
            Ok(loaded) => {
                let opts = PlanOptions { time_limit: Some(Duration::from_millis(200)), ..PlanOptions::default() };
                let _ = planning::plan_and_keep(None, Task::Spatial(&loaded), opts, Use { reuse: false, save: false }, Default::default());
                prop_assert!(t.elapsed() < Duration::from_millis(1500), "took {:?}", t.elapsed());
            }
            Err(e) => {
                prop_assert!(e.path.starts_with('$'), "a refusal without a JSON path: {e:?}");
                prop_assert!(!e.message.is_empty());
            }
        }
    }
}
