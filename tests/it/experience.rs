//! Precedents: a solved plan generalised into a complex-action sign and reused — for the same
//! task, and for the same task with its objects renamed.

use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use hiermap::engine::pddl::{parse_domain, parse_problem};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::planner::precedent_of;
use hiermap::engine::validate::{StepRef, validate};
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};

fn refs(p: &hiermap::engine::Plan) -> Vec<StepRef> {
    hiermap::engine::validate::action_steps(&p.steps)
}

#[test]
fn a_solved_plan_is_reused_for_the_same_and_a_renamed_task() {
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    let text = blocks_problem(9, 4);
    let p = parse_problem(&text, &d).unwrap();
    let cold = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(cold.status, PlanStatus::Solved);
    assert!(!cold.stats.reused);
    let precedent = precedent_of(&d, &p, &cold).unwrap().expect("a precedent");
    assert_eq!(precedent.columns.len(), cold.steps.len());
    assert!(
        precedent.roles.iter().all(|r| r == "block"),
        "objects become typed roles"
    );
    let opts = PlanOptions {
        precedents: vec![precedent.clone().into()],
        ..PlanOptions::default()
    };
    let warm = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap();
    assert!(warm.stats.reused);
    assert_eq!(warm.stats.precedents_used.len(), 1);
    assert!(
        warm.steps
            .iter()
            .all(|s| s.precedent.as_deref() == Some(warm.stats.precedents_used[0].as_str()))
    );
    assert_eq!(warm.steps.len(), cold.steps.len());
    assert!(validate(&d, &p, &refs(&warm)).valid);
    // Renamed objects: b1 → x1, …; the precedent's roles bind to the new names.
    let renamed_text = (1..=9)
        .rev()
        .fold(text.clone(), |t, i| t.replace(&format!("b{i}"), &format!("x{i}")));
    let renamed = parse_problem(&renamed_text, &d).unwrap();
    let again = plan_pddl(&d, &renamed, &opts, Hooks::default()).unwrap();
    assert!(again.stats.reused, "{}", again.explanation);
    assert!(validate(&d, &renamed, &refs(&again)).valid);
    // A different task does not take it.
    let other = parse_problem(&blocks_problem(9, 5), &d).unwrap();
    let fresh = plan_pddl(&d, &other, &opts, Hooks::default()).unwrap();
    assert!(!fresh.stats.reused);
    assert_eq!(fresh.status, PlanStatus::Solved);
}
