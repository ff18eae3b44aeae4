//! Property tests on random blocks-world tasks (3 to 12 blocks, many seeds): every plan the
//! planner returns is valid for the independent validator, the search is deterministic, and
//! plan lengths respect a simple lower bound.

use crate::common::plan_refs;
use hiermap::cli::read_plan_steps;
use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use hiermap::engine::pddl::ast::Formula;
use hiermap::engine::pddl::{Domain, Problem, parse_domain, parse_problem};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::search::Strategy;
use hiermap::engine::validate::validate;
use hiermap::engine::{Hooks, Plan, PlanOptions, plan_pddl};
use std::time::Duration;

const SEEDS: u64 = 40;

fn options() -> PlanOptions {
    PlanOptions {
        time_limit: Some(Duration::from_secs(30)),
        ..PlanOptions::default()
    }
}

fn task(n: usize, seed: u64) -> (Domain, Problem) {
    let d = parse_domain(BLOCKS_DOMAIN).expect("the blocks domain parses");
    let text = blocks_problem(n, seed);
    let p = parse_problem(&text, &d).unwrap_or_else(|e| panic!("blocks {n}/{seed}: {e}\n{text}"));
    (d, p)
}

fn plan(d: &Domain, p: &Problem, opts: &PlanOptions) -> Plan {
    let plan = plan_pddl(d, p, opts, Hooks::default()).unwrap_or_else(|e| panic!("{}: {e}", p.name));
    assert_eq!(plan.status, PlanStatus::Solved, "{}: {}", p.name, plan.explanation);
    plan
}

/// Goal atoms that do not hold at the start: each names a different block that must be
/// picked up (or unstacked) and put in place, two steps of its own.
fn lower_bound(p: &Problem) -> usize {
    let Formula::And(goals) = &p.goal else {
        panic!("conjunctive goal")
    };
    goals
        .iter()
        .filter(|g| {
            let Formula::Atom(a) = g else { panic!("{g:?}") };
            let args: Vec<String> = a.args.iter().map(|t| t.name().to_string()).collect();
            !p.init.iter().any(|i| i.pred == a.pred && i.args == args)
        })
        .count()
        * 2
}

fn signature(plan: &Plan) -> Vec<(String, Vec<String>, String)> {
    plan.steps
        .iter()
        .map(|s| (s.action.clone(), s.args.clone(), s.explanation.clone()))
        .collect()
}

#[test]
fn random_tasks_are_generated_deterministically() {
    for n in 3..=12 {
        for seed in 0..SEEDS {
            assert_eq!(blocks_problem(n, seed), blocks_problem(n, seed));
        }
        let distinct: std::collections::BTreeSet<String> = (0..SEEDS).map(|s| blocks_problem(n, s)).collect();
        assert!(distinct.len() > 1, "{n} blocks: every seed gives the same task");
    }
}

#[test]
fn every_plan_validates_and_search_is_deterministic() {
    let opts = options();
    for n in 3..=12 {
        for seed in 0..SEEDS {
            let (d, p) = task(n, seed);
            let first = plan(&d, &p, &opts);
            let report = validate(&d, &p, &plan_refs(&first));
            assert!(report.valid, "blocks {n}/{seed}: {:?}", report.failure);
            assert!(
                first.steps.len() >= lower_bound(&p),
                "blocks {n}/{seed}: {} steps",
                first.steps.len()
            );
            for (i, s) in first.steps.iter().enumerate() {
                assert_eq!(s.index, i + 1);
                assert_eq!(s.agent, "I");
            }
            // The IPC rendering reads back to the same, valid plan.
            let back = read_plan_steps(&first.to_ipc()).unwrap();
            assert_eq!(back, plan_refs(&first), "blocks {n}/{seed}");
            // And so does the JSON contract.
            let json = serde_json::to_string(&first).unwrap();
            assert_eq!(read_plan_steps(&json).unwrap(), plan_refs(&first));
            // Same input, same plan, same explanations.
            let (d2, p2) = task(n, seed);
            let second = plan(&d2, &p2, &opts);
            assert_eq!(
                signature(&first),
                signature(&second),
                "blocks {n}/{seed}: nondeterministic"
            );
            assert_eq!(first.explanation, second.explanation);
            assert_eq!(first.subplans, second.subplans);
            assert_eq!(first.stats.expanded, second.stats.expanded);
        }
    }
}

#[test]
fn unimproved_and_plateau_strategy_plans_validate_too() {
    let raw = PlanOptions {
        improve: false,
        ..options()
    };
    let plateau = PlanOptions {
        strategy: Strategy::plateau(),
        companions: vec![],
        ..options()
    };
    for n in (3..=12).step_by(3) {
        for seed in 0..SEEDS / 2 {
            let (d, p) = task(n, seed);
            let improved = plan(&d, &p, &options());
            let unimproved = plan(&d, &p, &raw);
            assert!(validate(&d, &p, &plan_refs(&unimproved)).valid, "blocks {n}/{seed}");
            assert_eq!(unimproved.stats.improved_by, 0);
            // The same search, then redundant steps removed and shorter plans searched for:
            // `improved_by` counts the steps it saved, and a shorter plan found saves some.
            assert_eq!(
                improved.steps.len() + improved.stats.improved_by,
                unimproved.steps.len(),
                "blocks {n}/{seed}"
            );
            if improved.stats.improvements > 0 {
                assert!(improved.steps.len() < unimproved.steps.len(), "blocks {n}/{seed}");
            }
            let fb = plan(&d, &p, &plateau);
            assert!(
                validate(&d, &p, &plan_refs(&fb)).valid,
                "blocks {n}/{seed} (plateau strategy)"
            );
        }
    }
}

#[test]
fn subplans_cover_the_plan_in_order() {
    let opts = options();
    for n in [4usize, 8, 12] {
        for seed in 0..SEEDS / 3 {
            let (d, p) = task(n, seed);
            let pl = plan(&d, &p, &opts);
            if pl.steps.is_empty() {
                assert!(pl.subplans.is_empty());
                continue;
            }
            let mut next = 1;
            for sp in &pl.subplans {
                assert_eq!(sp.from, next, "blocks {n}/{seed}: {:?}", pl.subplans);
                assert!(sp.to >= sp.from);
                next = sp.to + 1;
            }
            assert_eq!(
                next,
                pl.steps.len() + 1,
                "blocks {n}/{seed}: the segments cover every step"
            );
        }
    }
}
