//! Coalitions of agents: the communication step by coalition size, capability constraints,
//! the auction's determinism, and earlier interactions changing who does what.

use crate::common::*;
use hiermap::engine::coalition::select::Outcome;
use hiermap::engine::pddl::{Domain, Problem, parse_domain, parse_problem};
use hiermap::engine::plan::{Plan, StepKind};
use hiermap::engine::validate::{self, validate};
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

// ---- spatial coalitions ------------------------------------------------------------------

/// Plans a loaded spatial task within 20 s.
fn plan_loaded(t: &hiermap::engine::spatial::SpatialTask) -> Plan {
    hiermap::engine::spatial::plan_spatial(t, Some(std::time::Duration::from_secs(20)), None, None).unwrap()
}

fn spatial_plan(file: &str) -> (hiermap::engine::spatial::SpatialTask, Plan) {
    let t = load_spatial(&fixture(file)).unwrap();
    let p = plan_loaded(&t);
    (t, p)
}

fn dist_to_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let l = vx * vx + vy * vy;
    let t = if l == 0.0 {
        0.0
    } else {
        (((p.0 - a.0) * vx + (p.1 - a.1) * vy) / l).clamp(0.0, 1.0)
    };
    ((p.0 - a.0 - t * vx).powi(2) + (p.1 - a.1 - t * vy).powi(2)).sqrt()
}

/// Replays who is where: every move keeps clear of the other agents, and each agent ends at
/// its goal point.
fn check_no_collisions_and_goals(t: &hiermap::engine::spatial::SpatialTask, p: &Plan) {
    let mut at: std::collections::BTreeMap<String, (f64, f64)> = t
        .team
        .iter()
        .map(|m| (m.name.clone(), (t.objects[m.object].pos.x, t.objects[m.object].pos.y)))
        .collect();
    for st in p.steps.iter().filter(|s| s.kind == StepKind::Action) {
        let s = st.state.as_ref().expect("a spatial step has a state");
        let from = at[&st.agent];
        let to = (s.x, s.y);
        for (other, &q) in &at {
            if *other != st.agent {
                assert!(
                    dist_to_segment(q, from, to) >= 20.0 - 1e-6,
                    "step {}: {} sweeps through {other}",
                    st.index,
                    st.agent
                );
            }
        }
        at.insert(st.agent.clone(), to);
    }
    for m in &t.team {
        let g = m.goal_point.unwrap();
        let (x, y) = at[&m.name];
        assert!(
            ((x - g.x).powi(2) + (y - g.y).powi(2)).sqrt() <= t.tolerance + 1e-6,
            "{} ends at {x},{y}",
            m.name
        );
    }
}

#[test]
fn two_agents_on_one_map_take_turns_without_colliding_and_one_notifies_the_other() {
    let (t, p) = spatial_plan("spatial/two-agents-cross.json");
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Solved, "{}", p.explanation);
    check_no_collisions_and_goals(&t, &p);
    let last = p.steps.last().unwrap();
    assert_eq!((last.kind, last.action.as_str()), (StepKind::Communicate, "notify"));
    let c = p.coalition.as_ref().unwrap();
    assert_eq!(last.agent, c.speaker);
    assert!(
        last.explanation
            .starts_with(&format!("I, {}, made a plan: ", c.speaker)),
        "{}",
        last.explanation
    );
    // The block reached its table: someone put it down there.
    assert!(has_step(&p, "put-down", &["block-a", "table-3"]));
    // Each agent's steps are one uninterrupted run.
    let runs = p
        .steps
        .iter()
        .filter(|s| s.kind == StepKind::Action)
        .collect::<Vec<_>>()
        .windows(2)
        .filter(|w| w[0].agent != w[1].agent)
        .count();
    assert_eq!(runs, 1);
}

#[test]
fn three_agents_broadcast_and_an_agent_leaves_anothers_goal_first() {
    let (t, p) = spatial_plan("spatial/three-agents.json");
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Solved, "{}", p.explanation);
    check_no_collisions_and_goals(&t, &p);
    assert_eq!(p.steps.last().unwrap().action, "broadcast");
    // r3 starts on r2's goal: r3 moves before r2 in the plan (and in every candidate).
    let first = |who: &str| p.steps.iter().position(|s| s.agent == who).unwrap();
    assert!(first("r3") < first("r2"));
    let c = p.coalition.as_ref().unwrap();
    for k in &c.candidates {
        let order = &k.steps[0];
        assert!(order.find("r3").unwrap() < order.find("r2").unwrap(), "{order}");
    }
}

// ---- hand-over: capabilities on a map ---------------------------------------------------------

fn load_spatial(text: &str) -> Result<hiermap::engine::spatial::SpatialTask, hiermap::engine::spatial::SpatialError> {
    let domain = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/spatial/domain.json")).unwrap();
    hiermap::engine::spatial::load(&domain, text)
}

#[test]
fn a_block_one_agent_cannot_take_all_the_way_is_handed_over_on_a_table_both_reach() {
    let (t, p) = spatial_plan("spatial/handover.json");
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Solved, "{}", p.explanation);
    check_no_collisions_and_goals(&t, &p);
    hiermap::engine::validate::spatial::validate_spatial(&t, &p).unwrap();
    let puts: Vec<(&str, &[String])> = p
        .steps
        .iter()
        .filter(|s| s.action == "put-down")
        .map(|s| (s.agent.as_str(), s.args.as_slice()))
        .collect();
    assert_eq!(
        puts,
        vec![
            ("r1", &["block-a".to_string(), "table-2".to_string()][..]),
            ("r2", &["block-a".to_string(), "table-3".to_string()][..])
        ]
    );
    let picks: Vec<&str> = p
        .steps
        .iter()
        .filter(|s| s.action == "pick-up")
        .map(|s| s.agent.as_str())
        .collect();
    assert_eq!(picks, ["r1", "r2"]);
    // Each agent's moves stay in its half (its disc within [0, 320] or [280, 600]).
    for s in p.steps.iter().filter(|s| s.kind == StepKind::Action) {
        let x = s.state.as_ref().unwrap().x;
        match s.agent.as_str() {
            "r1" => assert!(x <= 310.0 + 1e-6, "step {}: r1 at x = {x}", s.index),
            _ => assert!(x >= 290.0 - 1e-6, "step {}: r2 at x = {x}", s.index),
        }
    }
    explained(
        &p,
        "put-down",
        "A hand-over: I cannot bring block-a to table-3 myself, so I leave it on table-2 for r2 to pick up.",
    );
    explained(
        &p,
        "pick-up",
        "A hand-over: r1 left block-a on table-2 for me to carry on to table-3.",
    );
    let told = &p.steps.last().unwrap().explanation;
    assert!(told.contains("leave block-a on table-2 for r2"), "{told}");
    // In the order r2 then r1 the block could not pass from hand to hand: the only candidate.
    assert_eq!(p.coalition.as_ref().unwrap().candidates.len(), 1);
}

#[test]
fn a_block_is_relayed_through_three_agents_in_the_only_order_that_can_pass_it_on() {
    let (t, p) = spatial_plan("spatial/handover-relay.json");
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Solved, "{}", p.explanation);
    hiermap::engine::validate::spatial::validate_spatial(&t, &p).unwrap();
    let puts: Vec<String> = p
        .steps
        .iter()
        .filter(|s| s.action == "put-down")
        .map(|s| format!("{} {}", s.agent, s.args[1]))
        .collect();
    assert_eq!(puts, ["a1 table-2", "a2 table-3", "a3 table-4"]);
    let told = &p.steps.last().unwrap();
    assert_eq!(told.action, "broadcast");
    assert!(
        told.explanation.contains("a2 leaves block-a on table-3 for a3"),
        "{}",
        told.explanation
    );
    assert_eq!(p.coalition.as_ref().unwrap().candidates.len(), 1);
}

#[test]
fn the_validator_rejects_an_agent_outside_its_area_or_carrying_a_block_it_may_not() {
    let (t, p) = spatial_plan("spatial/handover.json");
    // The same plan for a task where r2's area stops short of where it picked the block up.
    let narrow = fixture("spatial/handover.json").replace("[280, 0, 600, 300]", "[360, 0, 600, 300]");
    let t2 = load_spatial(&narrow).unwrap();
    let e = hiermap::engine::validate::spatial::validate_spatial(&t2, &p).unwrap_err();
    assert!(e.contains("(r2): the move leaves the agent's area"), "{e}");
    // And where r2 may carry no block.
    let no_blocks = fixture("spatial/handover.json").replace(
        r#""r2": {"area": [280, 0, 600, 300]}"#,
        r#""r2": {"area": [280, 0, 600, 300], "blocks": []}"#,
    );
    let t3 = load_spatial(&no_blocks).unwrap();
    let e = hiermap::engine::validate::spatial::validate_spatial(&t3, &p).unwrap_err();
    assert!(e.ends_with("(r2): r2 may not carry block-a"), "{e}");
    // Planned with that, nobody can bring it: the plan says what each agent lacks.
    let q = plan_loaded(&t3);
    assert_eq!(q.status, hiermap::engine::plan::PlanStatus::Unsolvable);
    assert_eq!(
        q.explanation,
        "No plan: nobody can bring block-a to table-3, not even handing it on over tables: r1 can reach block-a but not table-3; r2 may not carry block-a."
    );
    // A step naming no agent of the coalition.
    let mut bad = p.clone();
    bad.steps[0].agent = "r9".into();
    let e = hiermap::engine::validate::spatial::validate_spatial(&t, &bad).unwrap_err();
    assert_eq!(e, "step 1: unknown agent \"r9\"");
}

#[test]
fn capabilities_that_cannot_be_met_are_refused_with_their_json_path() {
    let base = fixture("spatial/handover.json");
    let cases = [
        (
            base.replace(r#""r2": {"area""#, r#""r7": {"area""#),
            "$.capabilities.r7",
            "no agent \"r7\" (the agents are r1, r2)",
        ),
        (
            base.replace("[0, 0, 320, 300]", "[200, 0, 320, 300]"),
            "$.capabilities.r1.area",
            "r1 starts at (60.0, 60.0), not wholly within its area",
        ),
        (
            base.replace(
                r#""r1": {"area": [0, 0, 320, 300]}"#,
                r#""r1": {"blocks": ["block-z"]}"#,
            ),
            "$.capabilities.r1.blocks[0]",
            "no block \"block-z\" on the map",
        ),
        (
            base.replace(r#""r1": {"area": [0, 0, 320, 300]}"#, r#""r1": {"areas": []}"#),
            "$.capabilities.r1.areas",
            "unknown capability \"areas\"",
        ),
        (
            base.replace(
                "[280, 0, 600, 300]",
                &format!("[{}]", vec!["[280, 0, 600, 300]"; 65].join(", ")),
            ),
            "$.capabilities.r2.area",
            "at most 64 rectangles, found 65",
        ),
        (
            base.replace("[280, 0, 600, 300]", "[280, 100, 600, 300]"),
            "$.capabilities.r2.area",
            "r2's goal (500.0, 60.0) lies outside its area",
        ),
    ];
    for (text, path, message) in cases {
        let e = load_spatial(&text).unwrap_err();
        assert_eq!(e.path, path, "{}", e.message);
        assert!(e.message.starts_with(message), "{}", e.message);
    }
}

#[test]
fn a_block_an_agent_must_end_holding_is_handed_to_it_and_blocks_that_need_opposite_orders_are_told() {
    let base = fixture("spatial/handover.json");
    // r2 is to end holding block-a, which only r1 can reach: r1 leaves it on table-2 for r2.
    let hold = base
        .replace(
            r#""r2": {"agent-actuator": {"handempty": {"cause": [], "effect": []}}},
    "objects""#,
            r#""r2": {"agent-actuator": {"holding": {"cause": ["block-a"], "effect": []}}},
    "objects""#,
        )
        .replace(
            r#",
      "block-a": {"x": 520, "y": 150, "r": 5}"#,
            "",
        );
    assert_ne!(hold, base);
    let t = load_spatial(&hold).unwrap();
    let p = plan_loaded(&t);
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Solved, "{}", p.explanation);
    hiermap::engine::validate::spatial::validate_spatial(&t, &p).unwrap();
    let last_state = p
        .steps
        .iter()
        .rev()
        .find(|s| s.agent == "r2" && s.state.is_some())
        .unwrap();
    assert_eq!(last_state.state.as_ref().unwrap().holding.as_deref(), Some("block-a"));
    let pick = explained(&p, "pick-up", "A hand-over: r1 left block-a on table-2 for me to hold.");
    assert_eq!(pick.agent, "r2");
    explained(
        &p,
        "put-down",
        "A hand-over: I cannot bring block-a to r2 myself, so I leave it on table-2 for r2 to pick up.",
    );

    // Two blocks crossing in opposite directions: each could pass in one order, but not both.
    let swap = base
        .replace(
            r#""block-a": {"x": 80, "y": 150, "r": 5}"#,
            r#""block-a": {"x": 80, "y": 150, "r": 5}, "block-b": {"x": 520, "y": 150, "r": 5}"#,
        )
        .replace(
            r#""block-a": {"x": 520, "y": 150, "r": 5}"#,
            r#""block-a": {"x": 520, "y": 150, "r": 5}, "block-b": {"x": 80, "y": 150, "r": 5}"#,
        );
    unsolvable_because(
        &swap,
        "No plan: each block can be handed on in some order of r1 and r2, but no one order suits them all (the agents act one after another).",
    );

    // A goal block where no table stands: unsolvable, said plainly (not a failed check).
    let off = base.replace(
        r#""block-a": {"x": 520, "y": 150, "r": 5}"#,
        r#""block-a": {"x": 450, "y": 150, "r": 5}"#,
    );
    unsolvable_because(
        &off,
        "No plan: the goal puts block-a at (450.0, 150.0), where no table stands: a block can only rest on a table.",
    );
}

/// The spatial task `text` is planned `unsolvable`, and its explanation is `why`.
fn unsolvable_because(text: &str, why: &str) {
    let p = plan_loaded(&load_spatial(text).unwrap());
    assert_eq!(p.status, hiermap::engine::plan::PlanStatus::Unsolvable);
    assert_eq!(p.explanation, why);
}

/// The step of `p` doing `action` whose explanation ends with `ends`: the first put-down (a
/// hand-over's leaving), the last of any other action (its taking over).
fn explained<'a>(p: &'a hiermap::engine::Plan, action: &str, ends: &str) -> &'a hiermap::engine::plan::Step {
    let step = if action == "put-down" {
        p.steps.iter().find(|s| s.action == action)
    } else {
        p.steps.iter().rfind(|s| s.action == action)
    };
    let step = step.unwrap_or_else(|| panic!("no {action} step"));
    assert!(step.explanation.ends_with(ends), "{}", step.explanation);
    step
}

/// The coalition tasks of the fixtures, and the API's example as a file pair.
fn coalition_tasks() -> Vec<(Domain, Problem, String)> {
    let mut out = vec![];
    for (d, p) in [
        (DOMAIN, "blocks-ma/p01.pddl"),
        (DOMAIN, "blocks-ma/p02-free.pddl"),
        (DOMAIN, "blocks-ma/p03-three.pddl"),
        ("ma-logistics/domain.pddl", "ma-logistics/p01.pddl"),
    ] {
        let (dd, pp) = load(d, p);
        out.push((dd, pp, p.to_string()));
    }
    let example: serde_json::Value = serde_json::from_str(&repo_file("api/examples/multi-agent.json")).unwrap();
    let d = parse_domain(example["domain"].as_str().unwrap()).unwrap();
    let p = parse_problem(example["problem"].as_str().unwrap(), &d).unwrap();
    out.push((d, p, "api/examples/multi-agent.json".into()));
    out
}

#[test]
fn a_coalitions_steps_get_times_at_which_any_order_of_steps_together_is_valid() {
    let mut together = 0;
    for (d, p, name) in coalition_tasks() {
        let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
        let span = plan.stats.makespan.expect("a solved plan's makespan");
        let (said, acts) = plan.steps.split_last().unwrap();
        assert_eq!(said.t, Some(span), "{name}: the message comes after every step");
        assert!(span as usize <= acts.len(), "{name}");
        let times: Vec<u32> = acts.iter().map(|s| s.t.expect("every step has its time")).collect();
        assert_eq!(times.iter().max().map(|t| t + 1), Some(span), "{name}");
        for agent in plan.coalition.as_ref().unwrap().agents.iter() {
            let mine: Vec<u32> = acts
                .iter()
                .filter(|s| &s.agent == agent)
                .map(|s| s.t.unwrap())
                .collect();
            assert!(
                mine.windows(2).all(|w| w[0] < w[1]),
                "{name}: {agent} does one thing at a time"
            );
        }
        together += times.len() - times.iter().collect::<std::collections::BTreeSet<_>>().len();
        // Steps of one time run in any order: by time, and within a time last first.
        let mut order: Vec<usize> = (0..acts.len()).collect();
        order.sort_by_key(|&k| (times[k], std::cmp::Reverse(k)));
        let refs = validate::action_steps(acts);
        let reordered: Vec<_> = order.iter().map(|&k| refs[k].clone()).collect();
        assert!(validate(&d, &p, &reordered).valid, "{name}: {order:?}");
    }
    assert!(together > 0, "no two agents acted at once on any task");
}

#[test]
fn a_coalitions_plan_has_no_step_it_can_do_without() {
    for (d, p, name) in coalition_tasks() {
        let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
        let refs = plan_refs(&plan);
        for k in 0..refs.len() {
            let mut without = refs.clone();
            without.remove(k);
            assert!(
                !validate(&d, &p, &without).valid,
                "{name}: step {} is not needed",
                k + 1
            );
        }
    }
}

#[test]
fn the_api_example_coalition_takes_six_steps_two_at_once() {
    let (d, p, _) = coalition_tasks().pop().unwrap();
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan_refs(&plan).len(), 6, "{:?}", plan_refs(&plan));
    assert!(plan.stats.makespan.unwrap() < 6, "a1 and a2 work at the same time");
}

/// a2 may finish only once the derived `ready` holds, and a1's lighting is what makes it hold.
const RELAY: &str = "(define (domain relay) (:requirements :strips :typing :multi-agent :derived-predicates)
  (:types agent)
  (:predicates (lit ?a - agent) (ready) (done ?a - agent))
  (:derived (ready) (exists (?x - agent) (lit ?x)))
  (:action light :parameters (?a - agent) :precondition (not (lit ?a)) :effect (lit ?a))
  (:action finish :parameters (?a - agent) :precondition (ready) :effect (done ?a)))";
const RELAY_TASK: &str = "(define (problem relay-2) (:domain relay) (:objects a1 a2 - agent)
  (:init) (:goal (done a2)))";

#[test]
fn a_step_that_reads_a_derived_fact_waits_for_the_steps_it_is_derived_from() {
    let d = parse_domain(RELAY).unwrap();
    let p = parse_problem(RELAY_TASK, &d).unwrap();
    let t = hiermap::engine::ground::ground(&d, &p).unwrap();
    let id = |name: &str| (0..t.actions.len() as u32).find(|&a| t.action_name(a) == name).unwrap();
    let plan = [id("(light a1)"), id("(finish a2)")];
    assert_eq!(hiermap::engine::schedule::earliest_times(&t, &plan), vec![0, 1]);
    // And the planner's plan says so too.
    let planned = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    let acts: Vec<_> = planned.steps.iter().filter(|s| s.kind == StepKind::Action).collect();
    assert_eq!(acts.len(), 2, "{:?}", plan_refs(&planned));
    assert_eq!((acts[0].t, acts[1].t), (Some(0), Some(1)));
}
