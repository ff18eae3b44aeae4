//! Coalitions of agents: the communication step by coalition size, capability constraints,
//! the auction's determinism, and earlier interactions changing who does what.

mod common;

use common::*;
use hiermap::engine::coalition::select::Outcome;
use hiermap::engine::plan::{Plan, StepKind};
use hiermap::engine::validate::validate;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};

const DOMAIN: &str = "blocks-ma/domain.pddl";

fn plan_with(problem: &str, opts: PlanOptions) -> Plan {
    let (d, p) = load(DOMAIN, problem);
    let plan = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap();
    assert_eq!(plan.status, hiermap::engine::plan::PlanStatus::Solved, "{problem}");
    // Whatever the coalition chose, the independent validator accepts it (capabilities too).
    assert!(validate(&d, &p, &plan_refs(&plan)).valid, "{problem}");
    plan
}

fn plan(problem: &str) -> Plan {
    plan_with(problem, PlanOptions::default())
}

fn failed(agent: &str, action: &str, what: &str) -> Outcome {
    Outcome {
        agent: agent.into(),
        action: action.into(),
        success: false,
        what: what.into(),
    }
}

/// Who does each action step.
fn doers<'a>(p: &'a Plan, action: &str) -> Vec<&'a str> {
    p.steps
        .iter()
        .filter(|s| s.kind == StepKind::Action && s.action == action)
        .map(|s| s.agent.as_str())
        .collect()
}

#[test]
fn two_agents_notify_and_three_broadcast_at_the_end_of_the_plan() {
    for (problem, action, others) in [
        ("blocks-ma/p01.pddl", "notify", 1),
        ("blocks-ma/p03-three.pddl", "broadcast", 2),
    ] {
        let p = plan(problem);
        let c = p.coalition.as_ref().expect("a coalition report");
        let (last, actions) = p.steps.split_last().unwrap();
        assert!(actions.iter().all(|s| s.kind == StepKind::Action), "{problem}");
        assert_eq!(last.kind, StepKind::Communicate, "{problem}");
        assert_eq!(last.action, action, "{problem}");
        assert_eq!(c.communication, action);
        assert_eq!(last.agent, c.speaker);
        assert_eq!(last.args.len(), others, "{problem}: the others are the recipients");
        assert!(!last.args.contains(&c.speaker));
        assert_eq!(last.index, p.steps.len());
        // The message lists the plan and asks each other agent for its steps.
        let msg = &last.explanation;
        assert!(msg.starts_with(&format!("I, {}, made a plan: ", c.speaker)), "{msg}");
        for other in &last.args {
            let mine: Vec<String> = actions
                .iter()
                .filter(|s| &s.agent == other)
                .map(|s| s.index.to_string())
                .collect();
            if !mine.is_empty() {
                assert!(msg.contains(&format!("{other}, please do step")), "{msg}");
                assert!(msg.contains(mine.last().unwrap().as_str()), "{msg}");
            }
        }
        // The report: every agent chose, the votes add up, the winner is the plan shown.
        assert_eq!(c.choices.len(), c.agents.len());
        assert_eq!(c.votes.iter().sum::<usize>(), c.agents.len());
        let shown: Vec<String> = actions
            .iter()
            .map(|s| format!("{}: {} {}", s.agent, s.action, s.args.join(" ")))
            .collect();
        assert_eq!(c.candidates[c.winner].steps, shown, "{problem}");
        assert!(p.explanation.ends_with(&c.why), "{}", p.explanation);
        assert!(c.why.contains(&format!("chose plan {}", c.winner)), "{}", c.why);
    }
}

#[test]
fn a_plan_that_breaks_a_capability_constraint_is_rejected() {
    let (d, p) = load(DOMAIN, "blocks-ma/p01.pddl");
    // Only a1 may hold the big blocks a and b.
    let bad = steps(&["(pick-up a2 a)", "(stack a2 a c)"]);
    let r = validate(&d, &p, &bad);
    assert!(!r.valid);
    assert_eq!(r.failure.unwrap().step, Some(1));
    // And no plan the coalition settles on gives a2 a big block.
    let plan = plan("blocks-ma/p01.pddl");
    for s in plan.steps.iter().filter(|s| s.kind == StepKind::Action) {
        if s.agent == "a2" {
            assert!(["c", "d"].contains(&s.args[1].as_str()), "{s:?}");
        }
    }
}

#[test]
fn the_auction_is_deterministic_and_its_seed_is_the_only_tie_break() {
    let a = plan("blocks-ma/p03-three.pddl");
    let b = plan("blocks-ma/p03-three.pddl");
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.coalition, b.coalition);
    // The two role assignments tie on every rule: each seed settles it its own way, the same
    // way every time.
    let c = a.coalition.as_ref().unwrap();
    assert_eq!(c.candidates.len(), 2, "{c:?}");
    let mut winners = std::collections::BTreeSet::new();
    for seed in 0..16 {
        let opts = || PlanOptions {
            seed,
            ..PlanOptions::default()
        };
        let x = plan_with("blocks-ma/p03-three.pddl", opts());
        let y = plan_with("blocks-ma/p03-three.pddl", opts());
        assert_eq!(x.coalition, y.coalition, "seed {seed}");
        let xc = x.coalition.unwrap();
        assert_eq!(xc.seed, seed);
        winners.insert(xc.winner);
    }
    assert_eq!(winners.len(), 2, "some seeds pick each plan");
}

#[test]
fn an_agent_that_failed_at_a_role_is_not_given_it_while_another_can_do_it() {
    let before = plan("blocks-ma/p03-three.pddl");
    assert!(
        doers(&before, "stack").contains(&"a2"),
        "a2 stacks in the plan without experience"
    );
    let opts = PlanOptions {
        interactions: vec![failed("a2", "stack", "stack c b")],
        ..PlanOptions::default()
    };
    let after = plan_with("blocks-ma/p03-three.pddl", opts);
    let stackers = doers(&after, "stack");
    assert!(
        !stackers.is_empty() && stackers.iter().all(|&a| a == "a3"),
        "{stackers:?}"
    );
    let c = after.coalition.as_ref().unwrap();
    assert!(
        c.why.contains("a2 failed to stack c b last time; a3 does it."),
        "{}",
        c.why
    );
    assert_eq!(c.candidates[c.winner].failed_roles, 0);
    assert!(
        c.candidates.iter().any(|x| x.failed_roles > 0),
        "the failing plans were candidates"
    );
    // A later success gives a2 the role back.
    let mut ok = failed("a2", "stack", "stack c b");
    ok.success = true;
    let opts = PlanOptions {
        interactions: vec![failed("a2", "stack", "stack c b"), ok],
        ..PlanOptions::default()
    };
    let again = plan_with("blocks-ma/p03-three.pddl", opts);
    assert!(doers(&again, "stack").contains(&"a2"));
}

#[test]
fn an_agent_that_failed_is_given_the_role_again_when_no_other_can_do_it() {
    let opts = PlanOptions {
        interactions: vec![failed("a2", "stack", "stack c b")],
        ..PlanOptions::default()
    };
    let p = plan_with("blocks-ma/p04-only-a2.pddl", opts);
    let stackers = doers(&p, "stack");
    assert!(stackers.contains(&"a2"), "{stackers:?}");
    let why = &p.coalition.as_ref().unwrap().why;
    assert!(
        why.contains("a2 failed to stack c b last time, but no other agent can do it here, so a2 does it again."),
        "{why}"
    );
}
