//! The independent validator: PDDL semantics simulated directly on the parsed model, the
//! first failing step with its unsatisfied conditions, and the goal check.

use crate::common::{load, steps};
use hiermap::engine::validate::{Report, validate};

fn check(domain: &str, problem: &str, plan: &[&str]) -> Report {
    let (d, p) = load(domain, problem);
    validate(&d, &p, &steps(plan))
}

fn assert_valid(domain: &str, problem: &str, plan: &[&str]) {
    let r = check(domain, problem, plan);
    assert!(r.valid, "{problem} {plan:?}: {:?}", r.failure);
    assert!(r.failure.is_none());
    assert_eq!(r.steps, plan.len());
}

/// Asserts the plan fails at `step` (None = the goal) and returns (reason, unsatisfied).
fn assert_fails(domain: &str, problem: &str, plan: &[&str], step: Option<usize>) -> (String, Vec<String>) {
    let r = check(domain, problem, plan);
    assert!(!r.valid, "{problem} {plan:?} should be invalid");
    assert_eq!(r.steps, plan.len());
    let f = r.failure.expect("an invalid plan has a failure");
    assert_eq!(f.step, step, "{problem} {plan:?}: {}", f.reason);
    (f.reason, f.unsatisfied)
}

const G: &str = "gripper/domain.pddl";
const G1: &str = "gripper/p01.pddl";
const W: &str = "workshop/domain.pddl";

#[test]
fn a_correct_plan_is_valid() {
    assert_valid(
        G,
        G1,
        &[
            "pick ball1 rooma left",
            "pick ball2 rooma right",
            "move rooma roomb",
            "drop ball1 roomb left",
            "drop ball2 roomb right",
        ],
    );
}

#[test]
fn names_are_case_insensitive() {
    assert_valid(
        G,
        G1,
        &[
            "PICK Ball1 RoomA LEFT",
            "Pick BALL2 rooma Right",
            "MOVE rooma ROOMB",
            "drop ball1 roomb left",
            "drop ball2 roomb right",
        ],
    );
}

#[test]
fn the_first_failing_step_and_its_unsatisfied_conditions_are_reported() {
    let (reason, unsat) = assert_fails(
        G,
        G1,
        &[
            "pick ball1 rooma left",
            "pick ball2 rooma left",
            "move rooma roomb",
            "this step is never looked at",
        ],
        Some(2),
    );
    assert!(
        reason.contains("(pick ball2 rooma left): precondition not satisfied"),
        "{reason}"
    );
    assert_eq!(unsat, vec!["(free left)"]);
    let (_, unsat) = assert_fails(G, G1, &["move roomb rooma"], Some(1));
    assert_eq!(
        unsat,
        vec!["(at-robby roomb)"],
        "the static door holds, the robot is elsewhere"
    );
    let (_, unsat) = assert_fails(G, G1, &["move rooma rooma"], Some(1));
    assert_eq!(unsat, vec!["(door rooma rooma)"]);
    let (_, unsat) = assert_fails(G, G1, &["move rooma roomb", "pick ball1 roomb left"], Some(2));
    assert_eq!(unsat, vec!["(at ball1 roomb)"]);
}

#[test]
fn a_plan_that_stops_short_reports_the_missing_goal_parts() {
    let (reason, unsat) = assert_fails(
        G,
        G1,
        &["pick ball1 rooma left", "move rooma roomb", "drop ball1 roomb left"],
        None,
    );
    assert!(reason.contains("goal not reached after 3 step(s)"), "{reason}");
    assert_eq!(unsat, vec!["(at ball2 roomb)"]);
    let (reason, unsat) = assert_fails(G, G1, &[], None);
    assert!(reason.contains("after 0 step(s)"));
    assert_eq!(unsat, vec!["(at ball1 roomb)", "(at ball2 roomb)"]);
}

#[test]
fn the_empty_plan_is_valid_when_the_goal_holds() {
    assert_valid(G, "gripper/p03-done.pddl", &[]);
}

#[test]
fn malformed_steps_are_reported() {
    let (reason, unsat) = assert_fails(G, G1, &["teleport ball1 roomb"], Some(1));
    assert!(reason.contains("unknown action 'teleport'"), "{reason}");
    assert!(unsat.is_empty());
    let (reason, _) = assert_fails(G, G1, &["move rooma"], Some(1));
    assert!(reason.contains("move takes 2 argument(s), got 1"), "{reason}");
    let (reason, _) = assert_fails(G, G1, &["pick ball1 rooma left", "move rooma attic"], Some(2));
    assert!(reason.contains("unknown object 'attic'"), "{reason}");
    let (reason, _) = assert_fails(G, G1, &["move ball1 roomb"], Some(1));
    assert!(reason.contains("'ball1' is not of type room"), "{reason}");
}

#[test]
fn either_types_subtypes_and_constants() {
    // The hammer is a domain constant; (either part tool) accepts it.
    assert_valid(
        W,
        "workshop/p04-lights-off.pddl",
        &["move r1 bench shelf", "switch-on r1 shelf"],
    );
    let (reason, _) = assert_fails(W, "workshop/p01.pddl", &["pick r1 r1 bench"], Some(1));
    assert!(reason.contains("'r1' is not of type part or tool"), "{reason}");
    let (reason, _) = assert_fails(W, "workshop/p01.pddl", &["drop r1 bench bench"], Some(1));
    assert!(reason.contains("'bench' is not of type item"), "{reason}");
    let (_, unsat) = assert_fails(W, "workshop/p01.pddl", &["drop r1 hammer bench"], Some(1));
    assert_eq!(
        unsat,
        vec!["(holding r1 hammer)"],
        "a subtype (tool) fits an item parameter"
    );
}

#[test]
fn disjunctive_and_implied_preconditions() {
    let (_, unsat) = assert_fails(
        W,
        "workshop/p01.pddl",
        &["move r1 bench shelf", "paint r1 gear shelf"],
        Some(2),
    );
    assert_eq!(
        unsat,
        vec!["(or (lit shelf) (powered shelf))", "(imply (fragile gear) (lit shelf))"]
    );
    // The booth is powered and the cog is not fragile: no light needed.
    let r = check(W, "workshop/p01.pddl", &["move r1 bench booth", "paint r1 cog booth"]);
    assert_eq!(r.failure.unwrap().step, None, "both steps apply");
    // The gear is fragile: power is not enough, the light is.
    let (_, unsat) = assert_fails(
        W,
        "workshop/p01.pddl",
        &[
            "move r1 bench shelf",
            "pick r1 gear shelf",
            "move r1 shelf booth",
            "drop r1 gear booth",
            "paint r1 gear booth",
        ],
        Some(5),
    );
    assert_eq!(unsat, vec!["(imply (fragile gear) (lit booth))"]);
    // Painting twice: (not (painted ?p)).
    let (_, unsat) = assert_fails(
        W,
        "workshop/p01.pddl",
        &["move r1 bench booth", "paint r1 cog booth", "paint r1 cog booth"],
        Some(3),
    );
    assert_eq!(unsat, vec!["(not (painted cog))"]);
}

#[test]
fn quantified_preconditions() {
    // Each: a plan failing its step 2 on the quantified condition, and the plan that meets
    // the condition first (then fails only on the goal).
    let cases: [(&[&str], &str, &[&str]); 2] = [
        // exists: the robot must be where the gear is.
        (
            &["pick r1 hammer bench", "repair r1 gear"],
            "(exists …)",
            &["pick r1 hammer bench", "move r1 bench shelf", "repair r1 gear"],
        ),
        // forall: every part at the booth must be painted first.
        (
            &["move r1 bench booth", "cleanup r1 booth"],
            "(forall …)",
            &["move r1 bench booth", "paint r1 cog booth", "cleanup r1 booth"],
        ),
    ];
    for (failing, condition, met) in cases {
        let (_, unsat) = assert_fails(W, "workshop/p01.pddl", failing, Some(2));
        assert_eq!(unsat, vec![condition]);
        let r = check(W, "workshop/p01.pddl", met);
        assert_eq!(r.failure.unwrap().step, None);
    }
    // forall over no matching part: an empty station can be tidied at once.
    let r = check(W, "workshop/p01.pddl", &["cleanup r1 bench"]);
    assert_eq!(r.failure.unwrap().step, None);
}

#[test]
fn conditional_effects_and_negative_goals() {
    const P: &str = "workshop/p04-lights-off.pddl";
    assert_valid(W, P, &["move r1 bench shelf", "switch-on r1 shelf"]);
    let (_, unsat) = assert_fails(W, P, &["move r1 bench shelf"], None);
    assert_eq!(unsat, vec!["(not (lit bench))", "(lit shelf)"]);
    let (_, unsat) = assert_fails(W, P, &["switch-on r1 bench"], Some(1));
    assert_eq!(unsat, vec!["(not (lit bench))"]);
    // Switching the bench light on again (after the shelf's) turns the shelf's off.
    let (_, unsat) = assert_fails(
        W,
        P,
        &[
            "move r1 bench shelf",
            "switch-on r1 shelf",
            "move r1 shelf bench",
            "switch-on r1 bench",
        ],
        None,
    );
    assert_eq!(unsat, vec!["(not (lit bench))", "(lit shelf)"]);
}

#[test]
fn deletes_come_before_adds() {
    // touch adds (p) and, since (q) holds, deletes it: the add wins.
    assert_valid("keeper/domain.pddl", "keeper/p01-keep.pddl", &["touch"]);
    let (_, unsat) = assert_fails(
        "keeper/domain.pddl",
        "keeper/p02-finish.pddl",
        &["touch", "finish"],
        Some(2),
    );
    assert_eq!(unsat, vec!["(not (p))"]);
}

#[test]
fn disjunctive_goals() {
    const P: &str = "workshop/p02-or.pddl";
    assert_valid(W, P, &["move r1 bench booth", "paint r1 cog booth"]);
    let other = [
        "pick r1 hammer bench",
        "move r1 bench shelf",
        "repair r1 gear",
        "drop r1 hammer shelf",
        "switch-on r1 shelf",
        "paint r1 gear shelf",
        "cleanup r1 shelf",
    ];
    assert_valid(W, P, &other);
    // Tidying the shelf while the gear there is unpainted is refused.
    let (_, unsat) = assert_fails(W, P, &[other[0], other[1], other[2], other[3], other[6]], Some(5));
    assert_eq!(unsat, vec!["(forall …)"]);
    let (_, unsat) = assert_fails(W, P, &[], None);
    assert_eq!(unsat, vec!["(or (painted cog) (and (fixed gear) (tidy shelf)))"]);
    let (_, unsat) = assert_fails(
        W,
        P,
        &["pick r1 hammer bench", "move r1 bench shelf", "repair r1 gear"],
        None,
    );
    assert_eq!(unsat.len(), 1);
}

#[test]
fn capability_constraints_are_checked_after_every_step() {
    const D: &str = "blocks-ma/domain.pddl";
    let (reason, unsat) = assert_fails(D, "blocks-ma/p01.pddl", &["pick-up a2 a"], Some(1));
    assert_eq!(reason, "capability constraint broken: (holding a2 a) but only a1 may");
    assert!(unsat.is_empty());
    let (reason, _) = assert_fails(
        D,
        "blocks-ma/p01.pddl",
        &["pick-up a1 b", "stack a1 b d", "pick-up a1 c"],
        Some(3),
    );
    assert_eq!(reason, "capability constraint broken: (holding a1 c) but only a2 may");
    let plan = [
        "pick-up a1 b",
        "stack a1 b d",
        "pick-up a2 c",
        "stack a2 c b",
        "pick-up a1 a",
        "stack a1 a c",
    ];
    assert_valid(D, "blocks-ma/p01.pddl", &plan);
    // Without constraints any agent may hold any block.
    assert_valid(
        D,
        "blocks-ma/p02-free.pddl",
        &[
            "pick-up a2 b",
            "stack a2 b d",
            "pick-up a1 c",
            "stack a1 c b",
            "pick-up a2 a",
            "stack a2 a c",
        ],
    );
}

#[test]
fn ma_pddl_steps_name_the_agent_first() {
    const D: &str = "ma-logistics/domain.pddl";
    const P: &str = "ma-logistics/p01.pddl";
    let plan = [
        "load t1 p1 l1",
        "drive t1 l1 l2",
        "unload t1 p1 l2",
        "load t2 p2 l3",
        "drive t2 l3 l2",
        "unload t2 p2 l2",
        "load t2 p1 l2",
        "drive t2 l2 l3",
        "unload t2 p1 l3",
    ];
    assert_valid(D, P, &plan);
    let (_, unsat) = assert_fails(D, P, &["drive t2 l1 l2"], Some(1));
    assert_eq!(unsat, vec!["(at t2 l1)", "(road t2 l1 l2)"]);
    let (reason, _) = assert_fails(D, P, &["drive l1 t1 l2"], Some(1));
    assert!(reason.contains("'l1' is not of type truck"), "{reason}");
}

#[test]
fn reports_serialise_as_json() {
    let r = check(G, G1, &["pick ball1 rooma left", "pick ball2 rooma left"]);
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v["valid"], false);
    assert_eq!(v["steps"], 2);
    assert_eq!(v["failure"]["step"], 2);
    assert_eq!(v["failure"]["unsatisfied"], serde_json::json!(["(free left)"]));
    assert!(v["failure"]["reason"].as_str().unwrap().contains("precondition"));
    let r = check(G, G1, &[]);
    let v = serde_json::to_value(&r).unwrap();
    assert!(v["failure"]["step"].is_null());
    let r = check(G, "gripper/p03-done.pddl", &[]);
    let v = serde_json::to_value(&r).unwrap();
    assert_eq!(v, serde_json::json!({"valid": true, "steps": 0, "failure": null}));
}
