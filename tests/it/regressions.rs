//! Regression tests: each pins down a bug that was found and fixed (the doc comment of each
//! test says what was wrong).

use crate::common::*;
use hiermap::engine::explain::explain;
use hiermap::engine::pddl::parse_domain;
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::search::{Limits, Status, Strategy, synthesize};
use hiermap::engine::validate::validate;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};

/// src/engine/ground/model.rs (`add.retain(|f| pre.binary_search(f).is_err())`): an add
/// effect that is also a precondition is dropped as "changing nothing", although a
/// conditional effect of the same action deletes that atom. PDDL applies deletes before
/// adds, so the atom must stay true; the ground action instead makes it false.
#[test]
fn an_add_effect_overrides_a_conditional_delete_of_a_precondition() {
    // keeper/p01-keep: the one-step plan (touch) is valid...
    let (d, p, t) = load_task("keeper/domain.pddl", "keeper/p01-keep.pddl");
    assert!(validate(&d, &p, &steps(&["touch"])).valid);
    // ...but the ground action makes (p) false, so the search finds no plan.
    let touch = &t.actions[action_id(&t, "(touch)") as usize];
    let end = simulate(&t, &[action_id(&t, "(touch)")]);
    assert!(
        is_goal(&t, &end),
        "after (touch) the ground task must still have (p): {touch:?}"
    );
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved);
    // keeper/p02-finish has no plan, but the search finds (touch) (finish), which the
    // validator rejects: plan_pddl returns an internal InvalidPlan error.
    let (d, p, _) = load_task("keeper/domain.pddl", "keeper/p02-finish.pddl");
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).expect("no internal error");
    assert_eq!(plan.status, PlanStatus::Unsolvable);
}

/// src/engine/search/climb.rs: the hill-climbing applies the goal-activated ("preferred")
/// actions of the closeness estimate without checking that they are applicable. The
/// estimate ignores negative conditions, so an action whose negative condition fails is
/// applied anyway and the climb returns an invalid plan.
#[test]
fn hill_climbing_only_applies_applicable_actions() {
    let (d, p, t) = load_task("exclusive/domain.pddl", "exclusive/p01.pddl");
    let strategy = Strategy {
        climb_first: true,
        ..Strategy::default()
    };
    let out = synthesize(
        &t,
        Limits {
            strategy,
            companions: vec![],
            ..Limits::default()
        },
    );
    // Today: Solved with (take-x) (take-y), whose second step is not applicable.
    assert_eq!(
        out.status,
        Status::Unsolvable,
        "plan {:?}",
        out.plan.iter().map(|&a| t.action_name(a)).collect::<Vec<_>>()
    );
    let opts = PlanOptions {
        strategy,
        companions: vec![],
        ..PlanOptions::default()
    };
    let plan = plan_pddl(&d, &p, &opts, Hooks::default()).expect("no internal InvalidPlan error");
    assert_eq!(plan.status, PlanStatus::Unsolvable);
}

/// src/engine/planner.rs (`render` / `plan_pddl`): for a disjunctive goal the explanations
/// are computed on the plan including the hidden `reach the goal` helper action, so the last
/// visible step says "so that in step N+1 I can reach goal" about a step that is not in the
/// plan, and the summary counts the helper ("In 3 steps … (goal reached holds)") for a
/// 2-step plan.
#[test]
fn disjunctive_goal_explanations_mention_only_visible_steps() {
    let (d, p) = load("workshop/domain.pddl", "workshop/p02-or.pddl");
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved);
    let n = plan.steps.len();
    for st in &plan.steps {
        assert!(!st.explanation.contains("reach goal"), "{}", st.explanation);
        if let Some(k) = st.explanation.find("in step ") {
            let m: usize = st.explanation[k + 8..]
                .split_whitespace()
                .next()
                .unwrap()
                .parse()
                .unwrap();
            assert!(
                m <= n,
                "step {} refers to step {m} of a {n}-step plan: {}",
                st.index,
                st.explanation
            );
        }
    }
    assert!(
        plan.explanation.starts_with(&format!("In {n} step")),
        "{}",
        plan.explanation
    );
    assert!(!plan.explanation.contains("goal reached"), "{}", plan.explanation);
}

/// src/engine/explain/mod.rs (`causal_links`): `achieves` only looks at positive goal facts,
/// so a step whose purpose is to make a negative goal fact false is explained with no
/// reason at all (neither an enabled step nor a goal), and the summary names no goal.
#[test]
fn a_step_achieving_a_negative_goal_says_so() {
    let (_, _, t) = load_task("lamp/domain.pddl", "lamp/p01.pddl");
    let out = synthesize(&t, Limits::default());
    assert_eq!(out.status, Status::Solved);
    assert_eq!(out.plan.len(), 1);
    let (sentences, summary) = explain(&t, &out.plan);
    assert!(sentences[0].contains("goal"), "no reason: {}", sentences[0]);
    assert!(summary.contains("on"), "the goal is not named: {summary}");
}

/// src/engine/pddl/convert.rs (`check_domain`): types used by parameters and predicates are
/// not checked against `(:types …)`. A misspelt type is accepted and the action silently
/// grounds to nothing (problem objects with undeclared types, by contrast, are refused).
#[test]
fn undeclared_parameter_types_are_refused() {
    let text = "(define (domain typo)\n (:requirements :strips :typing)\n (:types block)\n (:predicates (clear ?x - block))\n (:action a :parameters (?x - blok) :precondition (clear ?x) :effect (not (clear ?x))))";
    let e = parse_domain(text).expect_err("'blok' is not a declared type");
    assert_eq!(e.pos().map(|p| p.line), Some(5));
}

/// src/engine/plan.rs (`Plan::to_text`): a step without arguments is shown as "(take-y )"
/// with a stray space (the IPC rendering gets it right).
#[test]
fn text_rendering_of_parameterless_steps() {
    let (d, p) = load("exclusive/domain.pddl", "exclusive/p02-one.pddl");
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan.to_ipc(), "(take-y)\n");
    let text = plan.to_text();
    assert!(text.contains("(take-y)"), "{text}");
}
