//! Grounding: relaxed reachability, static facts, typing, ADL compilation, disjunctive
//! goals, capability constraints, MA-PDDL agents, and the sign-model matrices every fact
//! and action keeps.

use crate::common::*;
use hiermap::engine::ground::ground;
use hiermap::engine::pddl::{Domain, Pos, Problem, parse_domain, parse_problem};
use hiermap::engine::plan::Plan;
use hiermap::engine::sign::{Network, SignKind};
use hiermap::engine::task::GroundTask;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};
use std::collections::BTreeSet;

fn fact_names(t: &GroundTask, fs: &[u32]) -> BTreeSet<String> {
    fs.iter().map(|&f| t.fact_name(f)).collect()
}

fn set(names: &[&str]) -> BTreeSet<String> {
    names.iter().map(|s| s.to_string()).collect()
}

fn all_fact_names(t: &GroundTask) -> BTreeSet<String> {
    (0..t.facts.len() as u32).map(|f| t.fact_name(f)).collect()
}

fn actions_named<'a>(t: &'a GroundTask, name: &str) -> Vec<(u32, &'a hiermap::engine::task::GroundAction)> {
    t.actions
        .iter()
        .enumerate()
        .filter(|(i, _)| t.action_name(*i as u32) == name)
        .map(|(i, a)| (i as u32, a))
        .collect()
}

fn ground_inline(domain: &str, problem: &str) -> GroundTask {
    let d = parse_domain(domain).unwrap();
    let p = parse_problem(problem, &d).unwrap();
    ground(&d, &p).unwrap()
}

/// A problem of the `SMALL` domain, grounded: `sections` from `(:objects …)` on.
fn small_task(sections: &str) -> GroundTask {
    ground_inline(SMALL, &format!("(define (problem s) (:domain small) {sections})"))
}

#[test]
fn gripper_grounds_only_what_is_reachable() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    assert_eq!(t.domain, "gripper-typed");
    assert_eq!(t.problem, "gripper-two");
    // 2 robot places, 4 ball places, 2 free grippers, 4 carry facts; the doors are static.
    assert_eq!(t.facts.len(), 12);
    assert_eq!(t.static_facts, 2);
    // 2 moves, 4 picks and 4 drops in each of the two rooms.
    assert_eq!(t.actions.len(), 18);
    assert!(!t.trivially_unsolvable);
    assert!(!t.is_multi_agent());
    let names = all_fact_names(&t);
    assert!(
        names.iter().all(|n| !n.contains("cellar")),
        "nothing reaches the cellar: {names:?}"
    );
    assert!(
        names.iter().all(|n| !n.starts_with("(door")),
        "static facts are not fluents"
    );
    let actions: BTreeSet<String> = (0..t.actions.len() as u32).map(|a| t.action_name(a)).collect();
    assert_eq!(actions.len(), 18, "no duplicates");
    assert!(actions.iter().all(|a| !a.contains("cellar")));
    assert!(actions.contains("(move rooma roomb)") && actions.contains("(move roomb rooma)"));
    assert!(
        t.actions
            .iter()
            .all(|a| !a.hidden && a.agent.is_none() && a.cond.is_empty())
    );
}

#[test]
fn gripper_ground_action_has_exact_conditions_and_effects() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let a = &t.actions[action_id(&t, "(pick ball1 rooma left)") as usize];
    assert_eq!(
        fact_names(&t, &a.pre),
        set(&["(at ball1 rooma)", "(at-robby rooma)", "(free left)"])
    );
    assert_eq!(fact_names(&t, &a.add), set(&["(carry ball1 left)"]));
    assert_eq!(fact_names(&t, &a.del), set(&["(at ball1 rooma)", "(free left)"]));
    assert!(a.pre_neg.is_empty());
    // The static door is decided at grounding and is not a condition.
    let m = &t.actions[action_id(&t, "(move rooma roomb)") as usize];
    assert_eq!(fact_names(&t, &m.pre), set(&["(at-robby rooma)"]));
    assert_eq!(fact_names(&t, &m.add), set(&["(at-robby roomb)"]));
    assert_eq!(fact_names(&t, &m.del), set(&["(at-robby rooma)"]));
    // Fact lists are sorted and free of duplicates.
    for a in &t.actions {
        for l in [&a.pre, &a.add, &a.del, &a.pre_neg] {
            assert!(l.windows(2).all(|w| w[0] < w[1]), "{l:?}");
        }
    }
}

#[test]
fn init_and_goal_are_fact_ids() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    assert_eq!(
        fact_names(&t, &t.init),
        set(&[
            "(at-robby rooma)",
            "(at ball1 rooma)",
            "(at ball2 rooma)",
            "(free left)",
            "(free right)"
        ])
    );
    assert!(t.init.windows(2).all(|w| w[0] < w[1]), "init is sorted");
    assert_eq!(fact_names(&t, &t.goal), set(&["(at ball1 roomb)", "(at ball2 roomb)"]));
    assert!(t.goal_neg.is_empty());
}

#[test]
fn an_unreachable_goal_is_found_during_grounding() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p02-cellar.pddl");
    assert!(t.trivially_unsolvable);
    assert!(!has_fact(&t, "(at ball1 cellar)"));
    assert!(!has_fact(&t, "(at-robby cellar)"));
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p03-unreachable.pddl");
    assert!(t.trivially_unsolvable, "the cog is never broken, so never fixed");
    assert!(!has_fact(&t, "(fixed cog)"));
    assert!(has_fact(&t, "(fixed gear)"));
}

#[test]
fn a_goal_that_holds_is_recognised() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p03-done.pddl");
    assert!(!t.trivially_unsolvable);
    assert!(t.goal.iter().all(|g| t.init.contains(g)));
}

#[test]
fn equality_removes_self_moves() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let moves: BTreeSet<String> = (0..t.actions.len() as u32)
        .map(|a| t.action_name(a))
        .filter(|n| n.starts_with("(move "))
        .collect();
    let expected = set(&[
        "(move r1 bench shelf)",
        "(move r1 bench booth)",
        "(move r1 shelf bench)",
        "(move r1 shelf booth)",
        "(move r1 booth bench)",
        "(move r1 booth shelf)",
    ]);
    assert_eq!(moves, expected);
}

#[test]
fn either_types_and_subtypes_select_the_right_objects() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let sy = &t.model.symbols;
    let mut picked = BTreeSet::new();
    let mut dropped = BTreeSet::new();
    for a in &t.actions {
        match sy.name(a.name) {
            "pick" => picked.insert(sy.name(a.args[1]).to_string()),
            "drop" => dropped.insert(sy.name(a.args[1]).to_string()),
            _ => false,
        };
    }
    // (either part tool) and item: the hammer (a constant), the gear and the cog; never the robot.
    assert_eq!(picked, set(&["cog", "gear", "hammer"]));
    assert_eq!(dropped, set(&["cog", "gear", "hammer"]));
    // Robots and items share the (either item robot) predicate.
    assert!(has_fact(&t, "(at r1 shelf)") && has_fact(&t, "(at hammer shelf)"));
}

#[test]
fn constants_and_existentials_are_grounded() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let repairs = actions_named(&t, "(repair r1 gear)");
    // The existential station is lifted: one ground action per station where both can meet.
    assert_eq!(repairs.len(), 3);
    let mut stations = BTreeSet::new();
    for (_, a) in &repairs {
        let pre = fact_names(&t, &a.pre);
        assert!(pre.contains("(holding r1 hammer)"), "the constant hammer: {pre:?}");
        assert!(pre.contains("(broken gear)"));
        let s: Vec<&str> = ["bench", "shelf", "booth"]
            .into_iter()
            .filter(|s| pre.contains(&format!("(at r1 {s})")) && pre.contains(&format!("(at gear {s})")))
            .collect();
        assert_eq!(s.len(), 1, "{pre:?}");
        stations.insert(s[0]);
        assert_eq!(fact_names(&t, &a.add), set(&["(fixed gear)"]));
        assert_eq!(fact_names(&t, &a.del), set(&["(broken gear)"]));
    }
    assert_eq!(stations.len(), 3);
    // The cog is not broken in the start situation and nothing breaks it: no repair.
    assert!(!has_action(&t, "(repair r1 cog)"));
}

#[test]
fn negative_disjunctive_and_implied_conditions() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let painted_gear = fact_id(&t, "(painted gear)");
    let lit = |s: &str| fact_id(&t, &format!("(lit {s})"));
    // The gear is fragile: every way of painting it needs the light; none needs power alone.
    let gear = actions_named(&t, "(paint r1 gear shelf)");
    assert!(!gear.is_empty());
    for (_, a) in &gear {
        assert!(a.pre_neg.contains(&painted_gear));
        assert!(a.pre.contains(&lit("shelf")), "{:?}", fact_names(&t, &a.pre));
    }
    // The cog is not fragile and the booth is powered: one way needs no light at all.
    let cog = actions_named(&t, "(paint r1 cog booth)");
    assert!(cog.iter().any(|(_, a)| !a.pre.contains(&lit("booth"))));
    // The shelf has no power: painting the cog there needs the light.
    for (_, a) in actions_named(&t, "(paint r1 cog shelf)") {
        assert!(a.pre.contains(&lit("shelf")));
    }
    // (not (lit ?s)) of switch-on.
    let sw = &t.actions[action_id(&t, "(switch-on r1 shelf)") as usize];
    assert_eq!(sw.pre_neg, vec![lit("shelf")]);
}

#[test]
fn universal_preconditions_are_expanded_over_objects() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let cleanups = actions_named(&t, "(cleanup r1 booth)");
    assert_eq!(cleanups.len(), 4, "two parts, each either absent or painted");
    for (_, a) in &cleanups {
        for part in ["gear", "cog"] {
            let absent = a.pre_neg.contains(&fact_id(&t, &format!("(at {part} booth)")));
            let painted = a.pre.contains(&fact_id(&t, &format!("(painted {part})")));
            assert!(
                absent ^ painted,
                "{part}: {:?} / {:?}",
                fact_names(&t, &a.pre),
                fact_names(&t, &a.pre_neg)
            );
        }
        assert_eq!(fact_names(&t, &a.add), set(&["(tidy booth)"]));
    }
}

#[test]
fn forall_when_effects_become_conditional_effects() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    for s in ["bench", "shelf", "booth"] {
        let a = &t.actions[action_id(&t, &format!("(switch-on r1 {s})")) as usize];
        assert_eq!(fact_names(&t, &a.add), set(&[&format!("(lit {s})")]));
        assert!(a.del.is_empty());
        let mut turned_off = BTreeSet::new();
        for c in &a.cond {
            assert_eq!(c.pre.len(), 1);
            assert_eq!(c.pre, c.del, "the light that is on goes off");
            assert!(c.add.is_empty() && c.pre_neg.is_empty());
            turned_off.insert(t.fact_name(c.del[0]));
        }
        let others: BTreeSet<String> = ["bench", "shelf", "booth"]
            .into_iter()
            .filter(|o| *o != s)
            .map(|o| format!("(lit {o})"))
            .collect();
        assert_eq!(turned_off, others, "(= ?t ?s) keeps its own light out of the forall");
    }
}

#[test]
fn disjunctive_goals_become_hidden_goal_actions() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p02-or.pddl");
    let hidden: Vec<_> = t.actions.iter().filter(|a| a.hidden).collect();
    assert_eq!(hidden.len(), 2);
    assert_eq!(t.goal.len(), 1);
    assert!(t.goal_neg.is_empty());
    let g = t.goal[0];
    assert_eq!(t.fact_name(g), "(goal reached)", "a name no PDDL predicate can have");
    assert!(!t.init.contains(&g));
    let alternatives: BTreeSet<BTreeSet<String>> = hidden
        .iter()
        .map(|a| {
            assert_eq!(a.add, vec![g]);
            assert!(a.del.is_empty() && a.pre_neg.is_empty());
            fact_names(&t, &a.pre)
        })
        .collect();
    let expected: BTreeSet<BTreeSet<String>> = [set(&["(painted cog)"]), set(&["(fixed gear)", "(tidy shelf)"])]
        .into_iter()
        .collect();
    assert_eq!(alternatives, expected);
    // Only the helper actions achieve the helper fact.
    assert!(t.actions.iter().filter(|a| !a.hidden).all(|a| !a.add.contains(&g)));
}

#[test]
fn negative_goals_are_kept_apart() {
    let (_, _, t) = load_task("workshop/domain.pddl", "workshop/p04-lights-off.pddl");
    assert_eq!(fact_names(&t, &t.goal), set(&["(lit shelf)"]));
    assert_eq!(fact_names(&t, &t.goal_neg), set(&["(lit bench)"]));
    assert!(t.init.contains(&fact_id(&t, "(lit bench)")));
}

#[test]
fn capability_constraints_drop_forbidden_actions() {
    let (_, _, t) = load_task("blocks-ma/domain.pddl", "blocks-ma/p01.pddl");
    assert!(t.is_multi_agent());
    let agents: Vec<&str> = t.agents.iter().map(|&a| t.model.symbols.name(a)).collect();
    assert_eq!(agents, vec!["a1", "a2"]);
    let adds = |t: &GroundTask, fact: &str| -> bool {
        t.actions.iter().any(|a| a.add.iter().any(|&f| t.fact_name(f) == fact))
    };
    for (agent, blocks_ok, blocks_forbidden) in [("a1", ["a", "b"], ["c", "d"]), ("a2", ["c", "d"], ["a", "b"])] {
        for b in blocks_ok {
            assert!(adds(&t, &format!("(holding {agent} {b})")), "{agent} may hold {b}");
        }
        for b in blocks_forbidden {
            assert!(
                !adds(&t, &format!("(holding {agent} {b})")),
                "{agent} must not hold {b}"
            );
        }
    }
    assert!(!has_action(&t, "(pick-up a2 a)"));
    assert!(has_action(&t, "(pick-up a1 a)"));
    // Without the constraints both agents may hold every block.
    let (_, _, free) = load_task("blocks-ma/domain.pddl", "blocks-ma/p02-free.pddl");
    for agent in ["a1", "a2"] {
        for b in ["a", "b", "c", "d"] {
            assert!(adds(&free, &format!("(holding {agent} {b})")));
        }
    }
    assert!(free.actions.len() > t.actions.len());
    // Each action's agent is the agent object among its arguments.
    for a in &t.actions {
        let agent = a.agent.expect("every blocks-ma action has an agent");
        assert_eq!(agent, a.args[0]);
    }
}

#[test]
fn capability_naming_an_unknown_agent_is_refused_with_its_place() {
    let d = parse_domain(&fixture("blocks-ma/domain.pddl")).unwrap();
    let text = "(define (problem x) (:domain blocks-ma)\n (:objects a - block a1 - agent big - size)\n (:init (handempty a1) (ontable a) (clear a) (blocktype big a))\n (:goal (holding a1 a))\n (:constraints (always (forall (?x - block) (implies (blocktype big ?x) (holding a9 ?x))))))";
    let p = parse_problem(text, &d).unwrap();
    let e = ground(&d, &p).unwrap_err();
    assert_eq!(e.pos(), Some(Pos::at(5, 16).in_problem()));
    assert!(e.message().contains("unknown object 'a9'"), "{}", e.message());
}

#[test]
fn ma_pddl_agents_act_on_their_own_roads() {
    let (_, _, t) = load_task("ma-logistics/domain.pddl", "ma-logistics/p01.pddl");
    let sy = &t.model.symbols;
    let agents: Vec<&str> = t.agents.iter().map(|&a| sy.name(a)).collect();
    assert_eq!(agents, vec!["t1", "t2"]);
    for a in &t.actions {
        assert_eq!(a.agent, Some(a.args[0]), "the :agent parameter is the first argument");
    }
    let drives: BTreeSet<String> = (0..t.actions.len() as u32)
        .map(|a| t.action_name(a))
        .filter(|n| n.starts_with("(drive"))
        .collect();
    assert_eq!(
        drives,
        set(&[
            "(drive t1 l1 l2)",
            "(drive t1 l2 l1)",
            "(drive t2 l2 l3)",
            "(drive t2 l3 l2)"
        ])
    );
    // Roads are static; trucks and packages are both locatable.
    assert_eq!(t.static_facts, 4);
    assert!(has_fact(&t, "(at t1 l2)") && has_fact(&t, "(at p1 l3)"));
    assert!(!has_fact(&t, "(at t1 l3)"), "t1 has no road to l3");
}

#[test]
fn facts_and_actions_keep_their_sign_matrices() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let wm = &t.model;
    assert!(wm.sign_named(SignKind::Agent, "I").is_some() && wm.sign_named(SignKind::Agent, "They").is_some());
    for (f, fact) in t.facts.iter().enumerate() {
        let m = wm.matrix(fact.matrix);
        assert_eq!(m.network, Network::Meaning);
        assert_eq!(wm.sign(m.sign).kind, SignKind::Predicate);
        assert_eq!(wm.name(m.sign), wm.symbols.name(fact.pred));
        // One event per argument, linking to the object's sign.
        let objs: Vec<&str> = wm
            .cause(fact.matrix)
            .map(|(ls, neg)| {
                assert!(!neg);
                assert_eq!(ls.len(), 1);
                wm.name(ls[0].sign)
            })
            .collect();
        let args: Vec<&str> = fact.args.iter().map(|&a| wm.symbols.name(a)).collect();
        assert_eq!(objs, args, "fact {}", t.fact_name(f as u32));
        assert!(!m.is_causal());
    }
    for (i, a) in t.actions.iter().enumerate() {
        let m = wm.matrix(a.matrix);
        assert_eq!(m.network, Network::Meaning);
        assert_eq!(wm.sign(m.sign).kind, SignKind::Action);
        assert_eq!(wm.name(m.sign), wm.symbols.name(a.name));
        assert!(m.is_causal(), "an action meaning has effects");
        // Every condition fact's meaning is linked from the action's cause.
        let linked: BTreeSet<_> = wm
            .cause(a.matrix)
            .flat_map(|(ls, _)| ls.iter().filter_map(|l| l.matrix))
            .collect();
        for &f in &a.pre {
            assert!(
                linked.contains(&t.facts[f as usize].matrix),
                "{}: {}",
                t.action_name(i as u32),
                t.fact_name(f)
            );
        }
        // Every effect fact's meaning is linked from the action's effect, deletes negated.
        let added: BTreeSet<_> = wm
            .effect(a.matrix)
            .filter(|(_, n)| !n)
            .flat_map(|(ls, _)| ls.iter().filter_map(|l| l.matrix))
            .collect();
        let deleted: BTreeSet<_> = wm
            .effect(a.matrix)
            .filter(|(_, n)| *n)
            .flat_map(|(ls, _)| ls.iter().filter_map(|l| l.matrix))
            .collect();
        for &f in &a.add {
            assert!(added.contains(&t.facts[f as usize].matrix));
        }
        for &f in &a.del {
            assert!(deleted.contains(&t.facts[f as usize].matrix));
        }
        // The roles are bound: the first cause event names the objects of the arguments.
        let (roles, _) = wm.cause(a.matrix).next().unwrap();
        let bound: Vec<&str> = roles.iter().map(|l| wm.name(l.sign)).collect();
        let args: Vec<&str> = a.args.iter().map(|&x| wm.symbols.name(x)).collect();
        assert_eq!(bound, args);
    }
}

#[test]
fn situations_are_meaning_matrices_of_their_facts() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let wm = &t.model;
    let start = wm.matrix(t.start_situation);
    assert_eq!(start.network, Network::Meaning);
    assert_eq!(wm.sign(start.sign).kind, SignKind::Situation);
    assert_eq!(wm.name(start.sign), "situation-start-gripper-two");
    // The start situation names the fluent facts and the static ones.
    let linked: BTreeSet<_> = wm
        .cause(t.start_situation)
        .flat_map(|(ls, _)| ls.iter().filter_map(|l| l.matrix))
        .collect();
    assert_eq!(linked.len(), t.init.len() + t.static_facts);
    for &f in &t.init {
        assert!(linked.contains(&t.facts[f as usize].matrix));
    }
    let goal: BTreeSet<_> = wm
        .cause(t.goal_situation)
        .flat_map(|(ls, _)| ls.iter().filter_map(|l| l.matrix))
        .collect();
    let want: BTreeSet<_> = t.goal.iter().map(|&g| t.facts[g as usize].matrix).collect();
    assert_eq!(goal, want);
    assert!(!wm.includes(t.start_situation, t.goal_situation));
    assert!(wm.includes(t.start_situation, t.start_situation));
    let (_, _, done) = load_task("gripper/domain.pddl", "gripper/p03-done.pddl");
    assert!(done.model.includes(done.start_situation, done.goal_situation));
    // Negative goal facts are negated events of the goal situation.
    let (_, _, off) = load_task("workshop/domain.pddl", "workshop/p04-lights-off.pddl");
    let negs: Vec<bool> = off.model.cause(off.goal_situation).map(|(_, n)| n).collect();
    assert_eq!(negs.iter().filter(|n| **n).count(), 1);
    assert_eq!(negs.len(), 2);
}

#[test]
fn grounding_is_deterministic() {
    let (_, _, a) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let (_, _, b) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    let fa: Vec<String> = (0..a.facts.len() as u32).map(|f| a.fact_name(f)).collect();
    let fb: Vec<String> = (0..b.facts.len() as u32).map(|f| b.fact_name(f)).collect();
    assert_eq!(fa, fb);
    assert_eq!(a.actions.len(), b.actions.len());
    for (x, y) in a.actions.iter().zip(&b.actions) {
        assert_eq!(
            (&x.pre, &x.pre_neg, &x.add, &x.del, &x.cond),
            (&y.pre, &y.pre_neg, &y.add, &y.del, &y.cond)
        );
    }
    assert_eq!(a.init, b.init);
    assert_eq!(a.goal, b.goal);
}

const SMALL: &str = "(define (domain small)
  (:requirements :strips :typing :negative-preconditions)
  (:types thing spot)
  (:predicates (p) (q) (r ?t - thing) (blocked ?t - thing) (near ?t - thing ?s - spot))
  (:action nothing :parameters () :precondition (p) :effect (p))
  (:action impossible :parameters () :precondition (and (p) (not (p))) :effect (q))
  (:action mark :parameters (?t - thing) :precondition (and (p) (not (blocked ?t))) :effect (r ?t))
  (:action visit :parameters (?t - thing ?s - spot) :precondition (near ?t ?s) :effect (q)))";

#[test]
fn useless_contradictory_and_statically_blocked_actions_are_dropped() {
    let t = small_task("(:objects t1 t2 t3 - thing) (:init (p) (blocked t2)) (:goal (and (r t1) (r t3)))");
    assert!(
        !has_action(&t, "(nothing)"),
        "an action that changes nothing is dropped"
    );
    assert!(!has_action(&t, "(impossible)"), "a contradictory condition is dropped");
    assert!(has_action(&t, "(mark t1)") && has_action(&t, "(mark t3)"));
    assert!(
        !has_action(&t, "(mark t2)"),
        "the static (blocked t2) decides at grounding"
    );
    // No spot objects: visit has no binding at all.
    assert!(!(0..t.actions.len() as u32).any(|a| t.action_name(a).starts_with("(visit")));
    // The static negative condition is not kept as a condition.
    assert!(t.actions[action_id(&t, "(mark t1)") as usize].pre_neg.is_empty());
    assert!(!t.trivially_unsolvable);
    let t = small_task("(:objects t1 t2 - thing) (:init (p) (blocked t2)) (:goal (r t2))");
    assert!(t.trivially_unsolvable);
}

#[test]
fn static_goal_parts_are_decided_at_grounding() {
    let ok = small_task(
        "(:objects t1 t2 - thing) (:init (p) (blocked t2)) (:goal (and (blocked t2) (not (blocked t1)) (r t1)))",
    );
    assert!(!ok.trivially_unsolvable);
    assert_eq!(fact_names(&ok, &ok.goal), set(&["(r t1)"]));
    let bad = small_task("(:objects t1 t2 - thing) (:init (p) (blocked t2)) (:goal (and (blocked t1) (r t1)))");
    assert!(bad.trivially_unsolvable);
}

#[test]
fn quantified_goals_are_expanded() {
    let t = small_task("(:objects t1 t3 - thing) (:init (p)) (:goal (forall (?t - thing) (r ?t)))");
    assert_eq!(fact_names(&t, &t.goal), set(&["(r t1)", "(r t3)"]));
    let t = small_task("(:objects t1 t3 - thing) (:init (p) (blocked t1)) (:goal (exists (?t - thing) (r ?t)))");
    // One alternative is impossible (t1 is blocked), so a single conjunctive goal remains.
    assert_eq!(fact_names(&t, &t.goal), set(&["(r t3)"]));
    assert!(t.actions.iter().all(|a| !a.hidden));
}

/// A cost function over a parameter pair, and a step of a fixed cost.
const ROADS: &str = "costs/roads.pddl";

fn roads(metric: &str) -> String {
    format!(
        "(define (problem r) (:domain roads) (:objects x y z w - place)
          (:init (at x) (road x y) (road y z) (road x z) (road z w)
                 (= (length x y) 7) (= (length y z) 3) (= (length x z) 12))
          (:goal (at z)) {metric})"
    )
}

#[test]
fn ground_actions_carry_their_costs_and_an_undefined_cost_leaves_the_action_out() {
    let t = ground_inline(&fixture(ROADS), &roads("(:metric minimize (total-cost))"));
    let cost = |name: &str| actions_named(&t, name).first().map(|(_, a)| a.cost);
    assert_eq!(cost("(drive x y)"), Some(7));
    assert_eq!(cost("(drive y z)"), Some(3));
    assert_eq!(cost("(drive x z)"), Some(12));
    // (length z w) has no value: driving there cannot be part of a valid plan.
    assert_eq!(cost("(drive z w)"), None);
    // Without the metric, every step costs 1.
    let t = ground_inline(&fixture(ROADS), &roads(""));
    assert!(t.actions.iter().all(|a| a.cost == 1));
    assert!(actions_named(&t, "(drive z w)").len() == 1);
}

#[test]
fn a_plan_reports_its_cost() {
    use hiermap::engine::plan::PlanStatus;
    let d = parse_domain(&fixture(ROADS)).unwrap();
    for (metric, by_length) in [("(:metric minimize (total-cost))", false), ("", true)] {
        let p = parse_problem(&roads(metric), &d).unwrap();
        let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
        assert_eq!(plan.status, PlanStatus::Solved);
        let costs: u64 = plan
            .steps
            .iter()
            .map(|s| match (by_length, s.args.as_slice()) {
                (true, _) => 1,
                (false, [a, b]) if a == "x" && b == "y" => 7,
                (false, [a, b]) if a == "y" && b == "z" => 3,
                (false, [a, b]) if a == "x" && b == "z" => 12,
                (false, _) => 2,
            })
            .sum();
        assert_eq!(plan.stats.cost, Some(costs), "{metric}: {:?}", plan.steps);
        assert!(plan.to_text().contains(&format!("cost {costs}")));
    }
}

/// A quantifier over a static relation of a parameter (recharging robots' configurations,
/// assembly's parts): 2⁴⁰ alternatives lifted, a few facts once the parameter is bound and the
/// static atoms are decided.
#[test]
fn a_quantified_condition_over_a_static_relation_grounds_to_its_instances() {
    let domain = "(define (domain guard) (:requirements :adl :typing)
      (:types loc config)
      (:predicates (in-config ?c - config ?l - loc) (guarded ?l - loc) (done ?c - config))
      (:action verify :parameters (?c - config)
        :precondition (forall (?l - loc) (imply (in-config ?c ?l) (guarded ?l)))
        :effect (done ?c))
      (:action guard :parameters (?l - loc) :precondition (and) :effect (guarded ?l)))";
    let locs: Vec<String> = (0..40).map(|i| format!("l{i}")).collect();
    let problem = format!(
        "(define (problem p) (:domain guard) (:objects {} - loc c0 c1 c2 - config)
          (:init (in-config c0 l1) (in-config c0 l2) (in-config c1 l3))
          (:goal (and (done c0) (done c1) (done c2))))",
        locs.join(" ")
    );
    let t0 = std::time::Instant::now();
    let t = ground_inline(domain, &problem);
    assert!(t0.elapsed() < std::time::Duration::from_secs(2), "{:?}", t0.elapsed());
    let pre = |name: &str| {
        let (_, a) = actions_named(&t, name)[0];
        fact_names(&t, &a.pre)
    };
    assert_eq!(pre("(verify c0)"), set(&["(guarded l1)", "(guarded l2)"]));
    assert_eq!(pre("(verify c1)"), set(&["(guarded l3)"]));
    assert_eq!(pre("(verify c2)"), set(&[]));
    assert_eq!(actions_named(&t, "(verify c0)").len(), 1, "one alternative, not 2^40");
}

// ---------------------------------------------------------------- derived predicates

/// Power flows from a switched-on source along wires through switched-on nodes (recursion);
/// a node is dark when it is not powered (negation of a lower stratum).
const LIGHTS: &str = "(define (domain lights) (:requirements :adl :derived-predicates)
  (:types node)
  (:predicates (wire ?a ?b - node) (on ?a - node) (source ?a - node) (powered ?a - node) (dark ?a - node))
  (:derived (powered ?x - node) (and (source ?x) (on ?x)))
  (:derived (powered ?x - node) (exists (?y - node) (and (powered ?y) (wire ?y ?x) (on ?x))))
  (:derived (dark ?x - node) (not (powered ?x)))
  (:action switch-on :parameters (?x - node) :precondition (not (on ?x)) :effect (on ?x))
  (:action switch-off :parameters (?x - node) :precondition (on ?x) :effect (not (on ?x))))";

fn lights(goal: &str) -> String {
    format!(
        "(define (problem chain) (:domain lights) (:objects n0 n1 n2 n3 n4 - node)
          (:init (source n0) (wire n0 n1) (wire n1 n2) (wire n2 n3) (wire n3 n4) (on n1) (on n4))
          (:goal {goal}))"
    )
}

/// The lights task with `goal`, planned with the default options.
fn plan_lights(goal: &str) -> (Domain, Problem, Plan) {
    let d = parse_domain(LIGHTS).unwrap();
    let p = parse_problem(&lights(goal), &d).unwrap();
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    (d, p, plan)
}

#[test]
fn derived_facts_of_the_start_are_computed_by_strata() {
    let t = ground_inline(LIGHTS, &lights("(powered n3)"));
    let init = fact_names(&t, &t.init);
    // Nothing is powered while the source is off; so every node is dark.
    assert!(!init.iter().any(|f| f.starts_with("(powered")), "{init:?}");
    for n in 0..5 {
        assert!(init.contains(&format!("(dark n{n})")), "{init:?}");
    }
    assert!(t.axioms.len() >= 5, "{}", t.axioms.len());
}

#[test]
fn derived_goals_are_planned_and_the_plans_validate() {
    use hiermap::engine::plan::PlanStatus;
    use hiermap::engine::validate::validate;
    // Power to n3 (switch n0, n2, n3 on) while n4 stays dark (switch it off).
    let (d, p, plan) = plan_lights("(and (powered n3) (dark n4))");
    assert_eq!(plan.status, PlanStatus::Solved, "{}", plan.explanation);
    let report = validate(&d, &p, &plan_refs(&plan));
    assert!(report.valid, "{report:?}");
    assert_eq!(plan.steps.len(), 4, "{:?}", plan.steps);
    // A step that only reaches derived facts is explained by what it made true.
    let last = plan.steps.last().unwrap();
    assert!(!last.explanation.is_empty());
}

#[test]
fn a_goal_the_rules_contradict_is_unsolvable_after_exhaustive_search() {
    use hiermap::engine::plan::PlanStatus;
    let (_, _, plan) = plan_lights("(and (powered n3) (dark n3))");
    assert_eq!(plan.status, PlanStatus::Unsolvable, "{}", plan.explanation);
    // All 2^5 switch settings were looked at before saying so.
    assert!(plan.stats.expanded >= 16, "{:?}", plan.stats);
}

#[test]
fn the_validator_derives_facts_after_every_step() {
    use hiermap::engine::validate::validate;
    let d = parse_domain(LIGHTS).unwrap();
    let p = parse_problem(&lights("(dark n4)"), &d).unwrap();
    // Power reaches n4 once n0, n2 and n3 are on; switching n2 off again makes it dark.
    let on = steps(&["switch-on n0", "switch-on n2", "switch-on n3"]);
    assert!(validate(&d, &p, &[]).valid, "dark at the start");
    assert!(!validate(&d, &p, &on).valid, "powered once the chain is on");
    let p2 = parse_problem(&lights("(powered n4)"), &d).unwrap();
    let r = validate(&d, &p2, &on);
    assert!(r.valid, "{r:?}");
    let mut off = on.clone();
    off.push(step("switch-off n2"));
    assert!(!validate(&d, &p2, &off).valid);
    assert!(validate(&d, &p, &off).valid);
}

/// A universally quantified disjunction over many objects that no static atom decides
/// (2^14 alternatives expanded): compiled into a derived predicate, grounded at once, planned,
/// and the plan checks out.
#[test]
fn a_universal_condition_too_large_to_expand_becomes_a_derived_predicate() {
    use hiermap::engine::plan::PlanStatus;
    use hiermap::engine::validate::validate;
    let domain = "(define (domain wide) (:requirements :adl)
      (:predicates (p ?x) (q ?x) (done))
      (:action finish :parameters ()
        :precondition (forall (?x) (or (p ?x) (q ?x)))
        :effect (done))
      (:action make-p :parameters (?x) :precondition (and) :effect (p ?x))
      (:action make-q :parameters (?x) :precondition (and) :effect (q ?x)))";
    let objects: Vec<String> = (0..14).map(|i| format!("o{i}")).collect();
    let init: Vec<String> = objects[1..].iter().map(|o| format!("(p {o})")).collect();
    let problem = format!(
        "(define (problem w) (:domain wide) (:objects {}) (:init {}) (:goal (done)))",
        objects.join(" "),
        init.join(" ")
    );
    let d = parse_domain(domain).unwrap();
    let p = parse_problem(&problem, &d).unwrap();
    let t0 = std::time::Instant::now();
    let t = ground(&d, &p).unwrap();
    assert!(t0.elapsed() < std::time::Duration::from_secs(2), "{:?}", t0.elapsed());
    assert!(!t.axioms.is_empty());
    // One finish action with one negated derived condition, not thousands of alternatives.
    let finish = actions_named(&t, "(finish)");
    assert_eq!(finish.len(), 1);
    assert!(finish[0].1.pre.is_empty() && finish[0].1.pre_neg.len() == 1);
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved, "{}", plan.explanation);
    assert!(validate(&d, &p, &plan_refs(&plan)).valid);
    assert_eq!(plan.steps.len(), 2, "{:?}", plan.steps);
}

/// A condition that expands past the limit with no quantifier to compile stays refused, at
/// the action's place in the domain file (not the problem's).
#[test]
fn a_refused_domain_condition_names_the_domain_file() {
    let preds: String = (0..13).map(|i| format!("(a{i}) (b{i}) ")).collect();
    let ors: String = (0..13).map(|i| format!("(or (a{i}) (b{i})) ")).collect();
    let makes: String = (0..13)
        .map(|i| format!("(:action make{i} :parameters () :precondition (and) :effect (and (a{i}) (b{i})))\n"))
        .collect();
    let domain = format!(
        "(define (domain wide) (:requirements :adl)\n (:predicates {preds} (done))\n (:action finish :parameters ()\n :precondition (and {ors})\n :effect (done))\n {makes})"
    );
    let d = parse_domain(&domain).unwrap();
    let p = parse_problem("(define (problem w) (:domain wide) (:init) (:goal (done)))", &d).unwrap();
    let e = ground(&d, &p).unwrap_err();
    assert_eq!(e.file(), Some(hiermap::engine::pddl::PddlFile::Domain), "{e}");
    assert_eq!(e.pos().map(|p| p.line), Some(3), "{e}");
}

#[test]
fn a_binding_reached_over_several_rounds_is_made_once() {
    // `light` needs two `at` atoms that become reachable one round after the other, so its
    // join is walked again in every round; each binding must become one action (its
    // conditional effect keeps duplicates from being merged later).
    let domain = "(define (domain line) (:requirements :strips :typing :conditional-effects)
      (:types cell)
      (:predicates (at ?c - cell) (next ?a ?b - cell) (lit ?c - cell) (done))
      (:action walk :parameters (?a ?b - cell)
        :precondition (and (at ?a) (next ?a ?b)) :effect (and (at ?b) (not (at ?a))))
      (:action light :parameters (?a ?b - cell)
        :precondition (and (at ?a) (at ?b) (next ?a ?b))
        :effect (and (lit ?a) (when (lit ?b) (done)))))";
    let problem = "(define (problem five) (:domain line) (:objects c0 c1 c2 c3 c4 c5 - cell)
      (:init (at c0) (next c0 c1) (next c1 c2) (next c2 c3) (next c3 c4) (next c4 c5))
      (:goal (done)))";
    let t = ground_inline(domain, problem);
    let names: Vec<String> = (0..t.actions.len() as u32).map(|a| t.action_name(a)).collect();
    let unique: BTreeSet<&String> = names.iter().collect();
    assert_eq!(unique.len(), names.len(), "an action made twice: {names:?}");
    let lights: BTreeSet<&str> = names
        .iter()
        .filter(|n| n.starts_with("(light"))
        .map(String::as_str)
        .collect();
    let expected: BTreeSet<String> = (0..5).map(|i| format!("(light c{i} c{})", i + 1)).collect();
    assert_eq!(lights, expected.iter().map(String::as_str).collect());
    assert_eq!(names.iter().filter(|n| n.starts_with("(walk")).count(), 5);
}
