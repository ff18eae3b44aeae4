//! Plan synthesis: the search finds plans that really reach the goal, proves unsolvable
//! tasks unsolvable, honours its limits and hooks, and is deterministic; the situation,
//! activation, closeness and improvement parts behave as documented.

use crate::common::*;
use hiermap::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
use hiermap::engine::ground::ground;
use hiermap::engine::pddl::{parse_domain, parse_problem};
use hiermap::engine::search::closeness::INFINITE;
use hiermap::engine::search::situation::{
    SituationStore, applicable, apply, apply_effects, at_goal, clear, from_facts, has, set, true_facts, words_for,
};
use hiermap::engine::search::{
    ActivationIndex, Closeness, Limits, Progress, Status, Strategy, improve, neighbourhood, portfolio, synthesize,
};
use hiermap::engine::task::{ActionId, CondEffect, GroundAction, GroundTask};
use hiermap::engine::validate::validate;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

const SOLVABLE: &[(&str, &str)] = &[
    ("gripper/domain.pddl", "gripper/p01.pddl"),
    ("gripper/domain.pddl", "gripper/p04-six.pddl"),
    ("workshop/domain.pddl", "workshop/p01.pddl"),
    ("workshop/domain.pddl", "workshop/p02-or.pddl"),
    ("workshop/domain.pddl", "workshop/p04-lights-off.pddl"),
    ("exclusive/domain.pddl", "exclusive/p02-one.pddl"),
    ("blocks-ma/domain.pddl", "blocks-ma/p01.pddl"),
    ("blocks-ma/domain.pddl", "blocks-ma/p02-free.pddl"),
    ("ma-logistics/domain.pddl", "ma-logistics/p01.pddl"),
];

fn blocks_task(n: usize, seed: u64) -> GroundTask {
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    let p = parse_problem(&blocks_problem(n, seed), &d).unwrap();
    ground(&d, &p).unwrap()
}

fn limits<'a>() -> Limits<'a> {
    Limits {
        time: Some(Duration::from_secs(30)),
        ..Limits::default()
    }
}

#[test]
fn every_plan_found_reaches_the_goal_and_validates() {
    for (dp, pp) in SOLVABLE {
        let (d, p, t) = load_task(dp, pp);
        let out = synthesize(&t, limits());
        assert_eq!(out.status, Status::Solved, "{pp}");
        assert!(!out.plan.is_empty(), "{pp}: the goal does not hold at the start");
        let end = simulate(&t, &out.plan);
        assert!(is_goal(&t, &end), "{pp}: the plan does not reach the goal");
        let report = validate(&d, &p, &step_refs(&t, &out.plan));
        assert!(report.valid, "{pp}: {:?}", report.failure);
        assert!(
            out.stats.expanded >= 1 && out.stats.generated >= out.plan.len() as u64 - 1,
            "{pp}: {:?}",
            out.stats
        );
        assert!(out.stats.evaluated >= 1);
    }
}

#[test]
fn the_goal_in_the_start_situation_needs_no_step() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p03-done.pddl");
    let out = synthesize(&t, limits());
    assert_eq!(out.status, Status::Solved);
    assert!(out.plan.is_empty());
    assert_eq!(out.stats.expanded, 0);
}

#[test]
fn an_unreachable_goal_is_unsolvable_without_search() {
    for (dp, pp) in [
        ("gripper/domain.pddl", "gripper/p02-cellar.pddl"),
        ("workshop/domain.pddl", "workshop/p03-unreachable.pddl"),
    ] {
        let (_, _, t) = load_task(dp, pp);
        let out = synthesize(&t, limits());
        assert_eq!(out.status, Status::Unsolvable, "{pp}");
        assert!(out.plan.is_empty());
        assert_eq!(out.stats.expanded, 0, "{pp}");
    }
}

#[test]
fn an_unsolvable_task_with_a_finite_distance_is_exhausted() {
    let (_, _, t) = load_task("exclusive/domain.pddl", "exclusive/p01.pddl");
    assert!(!t.trivially_unsolvable);
    let mut c = Closeness::new(&t);
    let mut pref = vec![];
    let start = from_facts(&t.init, words_for(t.facts.len()));
    assert_ne!(
        c.estimate(&start, &mut pref),
        INFINITE,
        "deletes and negative conditions are ignored by the relaxation"
    );
    let out = synthesize(&t, limits());
    assert_eq!(out.status, Status::Unsolvable);
    assert!(out.plan.is_empty());
    assert!(out.stats.expanded >= 1);
}

#[test]
fn node_limit_stops_the_search() {
    let t = blocks_task(12, 7);
    let out = synthesize(
        &t,
        Limits {
            nodes: Some(1),
            ..limits()
        },
    );
    assert_eq!(out.status, Status::NodeLimit);
    assert!(out.plan.is_empty());
    // The same task without the limit is solved.
    let out = synthesize(&t, limits());
    assert_eq!(out.status, Status::Solved);
}

#[test]
fn time_limit_stops_the_search() {
    let t = blocks_task(12, 7);
    let out = synthesize(
        &t,
        Limits {
            time: Some(Duration::ZERO),
            ..Limits::default()
        },
    );
    assert_eq!(out.status, Status::Timeout);
    assert!(out.plan.is_empty());
}

/// An eager search evaluates every child of an expansion; on a wide task one expansion takes
/// a good part of a second, so the clock must be read between evaluations, not every few
/// dozen expansions.
#[test]
fn time_limit_stops_an_eager_search_between_evaluations() {
    let t = blocks_task(120, 3);
    let eager = Strategy {
        lazy: false,
        ..Strategy::default()
    };
    let run = |time: Option<Duration>, nodes: Option<u64>| {
        let t0 = std::time::Instant::now();
        let out = synthesize(
            &t,
            Limits {
                strategy: eager,
                companions: vec![],
                time,
                nodes,
                memory_bytes: None,
                ..Limits::default()
            },
        );
        (out, t0.elapsed())
    };
    let limit = Duration::from_millis(100);
    // The task is wide enough for the test to mean something: 48 expansions take at least
    // four times the limit, so a search that read the clock every few dozen expansions
    // would pass the bound below, which leaves half of that time as a margin.
    let (_, wide) = run(None, Some(48));
    assert!(
        wide >= 4 * limit,
        "48 expansions took only {wide:?}: the task is too small"
    );
    let bound = limit + wide / 2;
    let (out, took) = run(Some(limit), None);
    assert_eq!(out.status, Status::Timeout);
    assert!(took < bound, "a {limit:?} search stopped after {took:?}");
}

#[test]
fn cancel_flag_stops_the_search() {
    let t = blocks_task(12, 7);
    let with_cancel = |set: bool| {
        let cancel = AtomicBool::new(set);
        synthesize(
            &t,
            Limits {
                cancel: Some(&cancel),
                ..limits()
            },
        )
    };
    let out = with_cancel(true);
    assert_eq!(out.status, Status::Cancelled);
    assert!(out.plan.is_empty());
    assert_eq!(with_cancel(false).status, Status::Solved);
}

#[test]
fn progress_is_reported_while_expanding() {
    let t = blocks_task(9, 3);
    let mut seen: Vec<Progress> = vec![];
    let mut record = |p: &Progress| seen.push(*p);
    let out = synthesize(
        &t,
        Limits {
            progress: Some(&mut record),
            progress_every: 1,
            ..limits()
        },
    );
    assert_eq!(out.status, Status::Solved);
    assert!(!seen.is_empty());
    assert!(seen.len() as u64 <= out.stats.expanded);
    for w in seen.windows(2) {
        assert!(w[0].elapsed_ms <= w[1].elapsed_ms);
    }
    assert!(seen.iter().all(|p| p.expanded >= 1 && p.best_distance != INFINITE));
}

#[test]
fn search_is_deterministic() {
    for (dp, pp) in SOLVABLE {
        let (_, _, a) = load_task(dp, pp);
        let (_, _, b) = load_task(dp, pp);
        let x = synthesize(&a, limits());
        let y = synthesize(&b, limits());
        let z = synthesize(&a, limits());
        assert_eq!(x.plan, y.plan, "{pp}");
        assert_eq!(x.plan, z.plan, "{pp}");
        assert_eq!(
            (x.stats.expanded, x.stats.generated),
            (y.stats.expanded, y.stats.generated),
            "{pp}"
        );
    }
}

#[test]
fn every_strategy_finds_valid_plans() {
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    let tasks: Vec<_> = [(6usize, 1u64), (8, 2)]
        .into_iter()
        .map(|(n, s)| {
            let p = parse_problem(&blocks_problem(n, s), &d).unwrap();
            let t = ground(&d, &p).unwrap();
            (p, t)
        })
        .collect();
    let (gd, gp, gt) = load_task("gripper/domain.pddl", "gripper/p04-six.pddl");
    let (wd, wp, wt) = load_task("workshop/domain.pddl", "workshop/p01.pddl");
    for bits in 0..64u32 {
        let strategy = Strategy {
            lazy: bits & 1 != 0,
            explore: bits & 2 != 0,
            newest_first: bits & 4 != 0,
            disturbance: bits & 8 != 0,
            climb_first: bits & 16 != 0,
            agenda: bits & 32 != 0,
            landmarks: bits.count_ones() % 2 == 1,
        };
        for (p, t) in &tasks {
            let out = synthesize(t, Limits { strategy, ..limits() });
            assert_eq!(out.status, Status::Solved, "{strategy:?} on {}", p.name);
            assert!(is_goal(t, &simulate(t, &out.plan)));
            assert!(
                validate(&d, p, &step_refs(t, &out.plan)).valid,
                "{strategy:?} on {}",
                p.name
            );
        }
        for (dd, pp, t) in [(&gd, &gp, &gt), (&wd, &wp, &wt)] {
            let out = synthesize(t, Limits { strategy, ..limits() });
            assert_eq!(out.status, Status::Solved, "{strategy:?} on {}", pp.name);
            assert!(
                validate(dd, pp, &step_refs(t, &out.plan)).valid,
                "{strategy:?} on {}",
                pp.name
            );
        }
        // The exclusive task has no plan, whatever the strategy.
        let (_, _, ex) = load_task("exclusive/domain.pddl", "exclusive/p01.pddl");
        assert_eq!(
            synthesize(&ex, Limits { strategy, ..limits() }).status,
            Status::Unsolvable,
            "{strategy:?}"
        );
    }
}

// ---------------------------------------------------------------- situations

fn action(pre: &[u32], pre_neg: &[u32], add: &[u32], del: &[u32], cond: Vec<CondEffect>) -> GroundAction {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p03-done.pddl");
    let mut a = t.actions[0].clone();
    a.pre = pre.to_vec();
    a.pre_neg = pre_neg.to_vec();
    a.add = add.to_vec();
    a.del = del.to_vec();
    a.cond = cond;
    a
}

#[test]
fn situation_bits() {
    assert_eq!(words_for(0), 1);
    assert_eq!(words_for(1), 1);
    assert_eq!(words_for(64), 1);
    assert_eq!(words_for(65), 2);
    assert_eq!(words_for(200), 4);
    let mut s = from_facts(&[0, 63, 64, 130], 3);
    assert!(has(&s, 0) && has(&s, 63) && has(&s, 64) && has(&s, 130));
    assert!(!has(&s, 1) && !has(&s, 65) && !has(&s, 129));
    assert_eq!(true_facts(&s).collect::<Vec<_>>(), vec![0, 63, 64, 130]);
    clear(&mut s, 63);
    set(&mut s, 5);
    set(&mut s, 5);
    assert_eq!(true_facts(&s).collect::<Vec<_>>(), vec![0, 5, 64, 130]);
    assert_eq!(true_facts(&[0u64, 0]).count(), 0);
}

#[test]
fn applying_an_action_deletes_before_adding() {
    let s = from_facts(&[1, 2], 1);
    let a = action(&[1], &[3], &[2, 4], &[1, 2], vec![]);
    assert!(applicable(&s, &a));
    assert!(!applicable(&from_facts(&[1, 3], 1), &a), "a negative condition");
    assert!(!applicable(&from_facts(&[2], 1), &a), "a positive condition");
    let mut out = vec![];
    apply_effects(&s, &a, &mut out);
    assert_eq!(
        true_facts(&out).collect::<Vec<_>>(),
        vec![2, 4],
        "2 is deleted and added: it stays"
    );
    assert_eq!(true_facts(&s).collect::<Vec<_>>(), vec![1, 2], "the input is untouched");
}

#[test]
fn conditional_effects_are_evaluated_in_the_old_situation() {
    // Effect 1: when 5 holds, delete 5 and add 6; effect 2: when 6 holds (it does not yet), add 7.
    let c1 = CondEffect {
        pre: vec![5],
        pre_neg: vec![],
        add: vec![6],
        del: vec![5],
    };
    let c2 = CondEffect {
        pre: vec![6],
        pre_neg: vec![],
        add: vec![7],
        del: vec![],
    };
    let c3 = CondEffect {
        pre: vec![],
        pre_neg: vec![8],
        add: vec![9],
        del: vec![],
    };
    let a = action(&[], &[], &[1], &[], vec![c1, c2, c3]);
    let mut out = vec![];
    apply_effects(&from_facts(&[5], 1), &a, &mut out);
    assert_eq!(true_facts(&out).collect::<Vec<_>>(), vec![1, 6, 9]);
    apply_effects(&from_facts(&[6, 8], 1), &a, &mut out);
    assert_eq!(true_facts(&out).collect::<Vec<_>>(), vec![1, 6, 7, 8]);
    // A conditional delete never beats an add of the same fact.
    let c = CondEffect {
        pre: vec![],
        pre_neg: vec![],
        add: vec![],
        del: vec![1],
    };
    let a = action(&[], &[], &[1], &[], vec![c]);
    apply_effects(&from_facts(&[1], 1), &a, &mut out);
    assert_eq!(true_facts(&out).collect::<Vec<_>>(), vec![1]);
}

#[test]
fn situation_store_keeps_each_situation_once() {
    let mut st = SituationStore::new(2);
    assert!(st.is_empty());
    let a = from_facts(&[1, 70], 2);
    let b = from_facts(&[1], 2);
    assert_eq!(st.insert(&a), (0, true));
    assert_eq!(st.insert(&b), (1, true));
    assert_eq!(st.insert(&from_facts(&[70, 1], 2)), (0, false));
    assert_eq!(st.len(), 2);
    assert_eq!(st.get(0), &a[..]);
    assert_eq!(st.get(1), &b[..]);
    assert!(st.contains(&b));
    assert!(!st.contains(&from_facts(&[70], 2)));
    assert!(st.bytes() >= 4 * 8);
    for i in 0..1000u32 {
        let s = from_facts(&[i % 128, (i / 128) % 128], 2);
        st.insert(&s);
    }
    let distinct: std::collections::BTreeSet<Vec<u64>> = (0..st.len() as u32).map(|i| st.get(i).to_vec()).collect();
    assert_eq!(distinct.len(), st.len());
}

/// Random situations reached from the start by random applicable actions.
fn random_walk_states(t: &GroundTask, walks: usize, len: usize, seed: u64) -> Vec<Vec<u64>> {
    let words = words_for(t.facts.len());
    let mut rng = Rng::new(seed);
    let mut out = vec![];
    for _ in 0..walks {
        let mut s = from_facts(&t.init, words);
        out.push(s.clone());
        for _ in 0..len {
            let app: Vec<usize> = (0..t.actions.len())
                .filter(|&a| applicable(&s, &t.actions[a]))
                .collect();
            if app.is_empty() {
                break;
            }
            let a = app[rng.below(app.len())];
            let mut next = vec![];
            apply(t, &s, &t.actions[a], &mut next);
            s = next;
            out.push(s.clone());
        }
    }
    out
}

#[test]
fn activation_index_finds_exactly_the_applicable_actions() {
    for (dp, pp) in SOLVABLE {
        let (_, _, t) = load_task(dp, pp);
        let index = ActivationIndex::new(&t);
        let mut got = vec![];
        for s in random_walk_states(&t, 5, 30, 11) {
            index.applicable(&t, &s, &mut got);
            let want: Vec<ActionId> = (0..t.actions.len() as ActionId)
                .filter(|&a| applicable(&s, &t.actions[a as usize]))
                .collect();
            assert_eq!(got, want, "{pp}");
        }
    }
}

#[test]
fn closeness_is_zero_exactly_at_goals_and_prefers_applicable_actions() {
    for (dp, pp) in SOLVABLE {
        let (_, _, t) = load_task(dp, pp);
        let mut c = Closeness::new(&t);
        let mut preferred = vec![];
        for s in random_walk_states(&t, 4, 25, 5) {
            let h = c.estimate(&s, &mut preferred);
            if is_goal(&t, &s) {
                assert_eq!(h, 0, "{pp}");
            } else {
                assert!(h >= 1, "{pp}: a non-goal situation is at distance 0");
            }
            if h != INFINITE && h > 0 {
                assert!(
                    !preferred.is_empty() || !t.goal_neg.is_empty(),
                    "{pp}: no goal-activated action"
                );
            }
            assert!(preferred.windows(2).all(|w| w[0] < w[1]));
            for &a in &preferred {
                assert!(
                    applicable(&s, &t.actions[a as usize]) || !t.actions[a as usize].pre_neg.is_empty(),
                    "{pp}: preferred {} is not applicable",
                    t.action_name(a)
                );
            }
        }
    }
}

#[test]
fn closeness_of_the_start_is_the_relaxed_plan_length() {
    // Gripper, two balls: pick, pick, move, drop, drop (5 relaxed actions; no deletes are needed).
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let mut c = Closeness::new(&t);
    let mut preferred = vec![];
    let start = from_facts(&t.init, words_for(t.facts.len()));
    assert_eq!(c.estimate(&start, &mut preferred), 5);
    let names: Vec<String> = preferred.iter().map(|&a| t.action_name(a)).collect();
    assert!(names.contains(&"(move rooma roomb)".to_string()), "{names:?}");
    assert!(c.calls >= 1);
    // The empty situation (no robot anywhere) is a dead end even for the relaxation.
    let empty = vec![0u64; words_for(t.facts.len())];
    assert_eq!(c.estimate(&empty, &mut preferred), INFINITE);
    assert!(preferred.is_empty());
    // At the goal the distance is zero.
    let plan = synthesize(&t, limits()).plan;
    assert_eq!(c.estimate(&simulate(&t, &plan), &mut preferred), 0);
}

#[test]
fn redundant_steps_are_eliminated() {
    let (d, p, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let detour = [
        "(move rooma roomb)",
        "(move roomb rooma)",
        "(pick ball1 rooma left)",
        "(drop ball1 rooma left)",
    ];
    let good = synthesize(&t, limits()).plan;
    let mut plan: Vec<ActionId> = detour.iter().map(|a| action_id(&t, a)).collect();
    plan.extend(&good);
    assert!(is_goal(&t, &simulate(&t, &plan)));
    let better = improve::eliminate_redundant(&t, &plan);
    assert!(
        better.len() <= good.len(),
        "{:?}",
        better.iter().map(|&a| t.action_name(a)).collect::<Vec<_>>()
    );
    assert!(is_goal(&t, &simulate(&t, &better)));
    assert!(validate(&d, &p, &step_refs(&t, &better)).valid);
    // A plan without redundancy is kept as it is.
    assert_eq!(improve::eliminate_redundant(&t, &better), better);
    assert!(improve::eliminate_redundant(&t, &[]).is_empty());
}

/// A search run in many short turns finds the same plan, with the same effort, as one run.
#[test]
fn a_search_resumed_turn_after_turn_finds_what_one_run_finds() {
    use hiermap::engine::search::Goal;
    use hiermap::engine::search::best_first::{Beside, BestFirst, Step, Stint};
    use hiermap::engine::search::landmarks::Landmarks;
    let with_landmarks = Strategy {
        landmarks: true,
        ..Strategy::default()
    };
    for strategy in [
        Strategy::default(),
        Strategy::eager(),
        Strategy::eager_explore(),
        with_landmarks,
    ] {
        let t = blocks_task(14, 5);
        let index = ActivationIndex::new(&t);
        let landmarks = Landmarks::discover(&t, &Closeness::new(&t));
        let start = from_facts(&t.init, words_for(t.facts.len()));
        let goal = Goal {
            pos: t.goal.clone(),
            neg: t.goal_neg.clone(),
        };
        let search = || {
            BestFirst::new(
                &t,
                &index,
                &start,
                goal.clone(),
                Closeness::new(&t),
                strategy,
                Some(&landmarks),
            )
        };
        let beside = Beside {
            started: std::time::Instant::now(),
            expanded: 0,
            generated: 0,
            bytes: 0,
        };
        let stint = |until_work| Stint {
            deadline: None,
            until_work,
            beside,
        };
        let mut whole = search();
        let Step::Ended(Status::Solved, plan) = whole.run(&mut limits(), stint(None)) else {
            panic!("{strategy:?}: not solved in one run")
        };
        let mut turns = search();
        let mut paused = 0;
        let resumed = loop {
            // A turn of one unit of work: one expansion (the check comes before each).
            let until = turns.work() + 1;
            match turns.run(&mut limits(), stint(Some(until))) {
                Step::Paused => paused += 1,
                Step::Ended(st, p) => break (st, p),
            }
        };
        assert!(paused > 3, "{strategy:?}: only {paused} turns: the task is too small");
        assert_eq!(resumed, (Status::Solved, plan), "{strategy:?}");
        assert_eq!(turns.stats.expanded, whole.stats.expanded, "{strategy:?}");
        assert_eq!(turns.stats.evaluated, whole.stats.evaluated, "{strategy:?}");
    }
}

/// With companions, a task the lead takes long on is searched by all of them in turns, and
/// the outcome is the same on every run (turns are counted in work, not time).
#[test]
fn the_portfolio_takes_turns_and_gives_the_same_plan_every_run() {
    use hiermap::engine::search::portfolio::ALONE_WORK;
    let t = blocks_task(60, 1);
    let run = || {
        synthesize(
            &t,
            Limits {
                time: Some(Duration::from_secs(60)),
                ..Limits::default()
            },
        )
    };
    let first = run();
    assert_eq!(first.status, Status::Solved);
    let size = Closeness::new(&t).size();
    assert!(
        first.stats.evaluated * size > 2 * ALONE_WORK,
        "{} evaluations: the lead may have searched alone throughout",
        first.stats.evaluated
    );
    assert!(is_goal(&t, &simulate(&t, &first.plan)));
    let second = run();
    assert_eq!(second.plan, first.plan);
    assert_eq!(second.stats.expanded, first.stats.expanded);
    assert_eq!(second.stats.fallback_used, first.stats.fallback_used);
}

/// The node limit bounds the strategies together, not each of them.
#[test]
fn the_node_limit_bounds_all_the_strategies_together() {
    let t = blocks_task(60, 1);
    let out = synthesize(
        &t,
        Limits {
            nodes: Some(3_000),
            time: Some(Duration::from_secs(60)),
            ..Limits::default()
        },
    );
    assert_eq!(out.status, Status::NodeLimit);
    assert!(out.stats.expanded <= 3_000, "{} expanded", out.stats.expanded);
    assert!(out.stats.expanded >= 2_900, "{} expanded", out.stats.expanded);
}

/// An unsolvable task is proved so by the portfolio too (any complete search exhausting the
/// space proves it), and a strategy that does not end does not hide the proof.
#[test]
fn the_portfolio_proves_an_unsolvable_task_unsolvable() {
    let (_, _, ex) = load_task("exclusive/domain.pddl", "exclusive/p01.pddl");
    let out = synthesize(&ex, limits());
    assert_eq!(out.status, Status::Unsolvable);
}

fn is_plan(t: &GroundTask, plan: &[ActionId]) -> bool {
    let mut s = from_facts(&t.init, words_for(t.facts.len()));
    let mut next = vec![];
    for &a in plan {
        if !applicable(&s, &t.actions[a as usize]) {
            return false;
        }
        apply(t, &s, &t.actions[a as usize], &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    at_goal(t, &s)
}

/// Going straight costs 10; three steps round cost 3: improvement counts costs, not steps.
const ROADS: &str = "(define (domain roads) (:requirements :strips :typing :action-costs)
  (:types place)
  (:predicates (at ?p - place) (road ?a ?b - place))
  (:functions (length ?a ?b - place) (total-cost))
  (:action drive :parameters (?a ?b - place)
    :precondition (and (at ?a) (road ?a ?b))
    :effect (and (at ?b) (not (at ?a)) (increase (total-cost) (length ?a ?b)))))";
const ROUND: &str = "(define (problem round) (:domain roads)
  (:objects s x y g - place)
  (:init (at s) (road s g) (road s x) (road x y) (road y g)
    (= (length s g) 10) (= (length s x) 1) (= (length x y) 1) (= (length y g) 1) (= (total-cost) 0))
  (:goal (at g)) (:metric minimize (total-cost)))";

#[test]
fn improvement_by_default_is_five_times_the_first_plans_work_within_200_ms_and_a_quarter_of_the_limit() {
    use hiermap::engine::planner::{DEFAULT_IMPROVE_MS, improve_work};
    let per_ms = portfolio::WORK_PER_MS;
    let ten_s = Some(Duration::from_secs(10));
    assert_eq!(improve_work(None, 1000, ten_s), 5000);
    assert_eq!(
        improve_work(None, 0, ten_s),
        0,
        "a plan found for nothing is not worked on"
    );
    assert_eq!(improve_work(None, u64::MAX, ten_s), DEFAULT_IMPROVE_MS * per_ms);
    assert_eq!(
        improve_work(None, u64::MAX, Some(Duration::from_millis(400))),
        100 * per_ms
    );
    assert_eq!(improve_work(Some(0), 1000, ten_s), 0);
    assert_eq!(improve_work(Some(100), 1000, ten_s), 100 * per_ms);
    assert_eq!(
        improve_work(Some(10_000), 1000, Some(Duration::from_secs(1))),
        250 * per_ms
    );
    assert_eq!(improve_work(Some(u64::MAX), 1000, None), u64::MAX);
}

fn shorten_within(t: &GroundTask, plan: Vec<ActionId>, work: u64) -> neighbourhood::Shortened {
    let bounds = neighbourhood::Bounds {
        work,
        until: std::time::Instant::now() + Duration::from_secs(30),
        cancel: None,
        memory_bytes: 1 << 30,
    };
    neighbourhood::shorten(t, &ActivationIndex::new(t), plan, &bounds)
}

/// The length of a shortest plan, breadth first over every situation.
fn shortest_plan(t: &GroundTask) -> Option<usize> {
    let words = words_for(t.facts.len());
    let mut store = SituationStore::new(words);
    store.insert(&from_facts(&t.init, words));
    let (mut layer, mut depth, mut next) = (vec![from_facts(&t.init, words)], 0, vec![]);
    while !layer.is_empty() {
        let mut after = vec![];
        for s in &layer {
            if at_goal(t, s) {
                return Some(depth);
            }
            for a in t.actions.iter().filter(|a| applicable(s, a)) {
                apply(t, s, a, &mut next);
                if store.insert(&next).1 {
                    after.push(next.clone());
                }
            }
        }
        (layer, depth) = (after, depth + 1);
    }
    None
}

#[test]
fn neighbourhood_search_finds_shorter_valid_plans_the_same_way_every_run() {
    let (mut found, mut first_total, mut total) = (0, 0, 0);
    for seed in 0..6 {
        let t = blocks_task(9, seed);
        let first = synthesize(&t, limits());
        assert_eq!(first.status, Status::Solved);
        let work = 10 * portfolio::WORK_PER_MS;
        let short = shorten_within(&t, first.plan.clone(), work);
        assert!(is_plan(&t, &short.plan), "seed {seed}");
        assert_eq!(short.cost, neighbourhood::cost_of(&t, &short.plan));
        assert!(short.cost <= first.plan.len() as u64, "seed {seed}");
        assert_eq!(
            short.improvements > 0,
            short.cost < first.plan.len() as u64,
            "seed {seed}"
        );
        // The work bound holds, give or take the last graph's cheapest-path search.
        assert!(short.work <= work + work / 4, "seed {seed}: {} of {work}", short.work);
        assert_eq!(
            shorten_within(&t, first.plan.clone(), work),
            short,
            "seed {seed}: nondeterministic"
        );
        found += short.improvements;
        first_total += first.plan.len();
        total += short.plan.len();
    }
    assert!(found > 0, "no shorter plan on any of the tasks");
    assert!(total < first_total, "{total} steps against {first_total}");
}

#[test]
fn neighbourhood_search_that_holds_every_situation_proves_its_plan_shortest() {
    for seed in 0..4 {
        let t = blocks_task(4, seed);
        let first = synthesize(&t, limits());
        let short = shorten_within(&t, first.plan.clone(), u64::MAX / 4);
        assert!(short.optimal, "seed {seed}: 4 blocks are a few hundred situations");
        assert_eq!(Some(short.plan.len()), shortest_plan(&t), "seed {seed}");
        assert!(is_plan(&t, &short.plan));
    }
}

#[test]
fn neighbourhood_search_without_work_keeps_the_plan_and_counts_action_costs() {
    let t = blocks_task(7, 1);
    let first = synthesize(&t, limits());
    let kept = shorten_within(&t, first.plan.clone(), 0);
    assert_eq!((kept.plan, kept.improvements), (first.plan, 0));

    let d = parse_domain(ROADS).unwrap();
    let p = parse_problem(ROUND, &d).unwrap();
    let t = ground(&d, &p).unwrap();
    let straight: Vec<ActionId> = vec![
        (0..t.actions.len() as u32)
            .find(|&a| t.action_name(a) == "(drive s g)")
            .unwrap(),
    ];
    let round = shorten_within(&t, straight, 10 * portfolio::WORK_PER_MS);
    assert_eq!((round.cost, round.plan.len(), round.improvements), (3, 3, 1));
    assert!(round.optimal);
}

/// Whether `task` has a plan that never makes `fact` true (breadth-first over its situations;
/// `None` when it passes `cap` situations).
fn plan_avoiding(task: &GroundTask, fact: u32, cap: usize) -> Option<bool> {
    let words = words_for(task.facts.len());
    let start = from_facts(&task.init, words);
    let mut store = SituationStore::new(words);
    store.insert(&start);
    let mut queue = std::collections::VecDeque::from([start]);
    let mut next = vec![];
    while let Some(s) = queue.pop_front() {
        if at_goal(task, &s) {
            return Some(true);
        }
        for a in &task.actions {
            if !applicable(&s, a) {
                continue;
            }
            apply(task, &s, a, &mut next);
            if has(&next, fact) {
                continue;
            }
            if store.insert(&next).1 {
                if store.len() > cap {
                    return None;
                }
                queue.push_back(next.clone());
            }
        }
    }
    Some(false)
}

/// Every landmark found is one: with it never made true, no plan exists (checked by a
/// breadth-first search over the real task, deletes and all), and every ordering points
/// from a fact that holds right before its landmark is first reached in a plan found.
#[test]
fn every_landmark_is_reached_by_every_plan() {
    use hiermap::engine::search::landmarks::Landmarks;
    let mut tasks: Vec<(String, GroundTask)> = (0..6)
        .map(|seed| (format!("blocks 5/{seed}"), blocks_task(5, seed)))
        .collect();
    for (dp, pp) in SOLVABLE {
        tasks.push((pp.to_string(), load_task(dp, pp).2));
    }
    let (mut checked, mut ordered) = (0, 0);
    for (name, t) in &tasks {
        let landmarks = Landmarks::discover(t, &Closeness::new(t));
        assert!(
            t.goal.iter().all(|g| landmarks.facts().contains(g)),
            "{name}: a goal fact is no landmark"
        );
        for &l in landmarks.facts() {
            if t.init.binary_search(&l).is_ok() {
                continue;
            }
            let avoided = plan_avoiding(t, l, 200_000).unwrap_or_else(|| panic!("{name}: too large to check"));
            assert!(!avoided, "{name}: a plan avoids landmark {}", t.fact_name(l));
            checked += 1;
        }
        // In a plan found, each landmark's orderings hold when it is first reached.
        let out = synthesize(t, limits());
        assert_eq!(out.status, Status::Solved, "{name}");
        let mut s = from_facts(&t.init, words_for(t.facts.len()));
        let mut next = vec![];
        let mut first = vec![true; landmarks.len()];
        for &a in &out.plan {
            apply(t, &s, &t.actions[a as usize], &mut next);
            for (i, &l) in landmarks.facts().iter().enumerate() {
                if has(&next, l) && !has(&s, l) && std::mem::take(&mut first[i]) {
                    for &p in landmarks.before(i) {
                        let pf = landmarks.facts()[p as usize];
                        assert!(has(&s, pf), "{name}: {} before {}", t.fact_name(pf), t.fact_name(l));
                        ordered += 1;
                    }
                }
            }
            std::mem::swap(&mut s, &mut next);
        }
    }
    assert!(
        checked >= 40 && ordered >= 10,
        "{checked} landmarks checked, {ordered} orderings"
    );
}

/// The landmark count: landmarks not reached yet, plus reached ones lost and needed again
/// (a goal, or a fact ordered before a landmark still to come); 0 at the goal.
#[test]
fn the_landmark_count_falls_to_zero_along_a_plan() {
    use hiermap::engine::search::landmarks::Landmarks;
    let t = blocks_task(8, 3);
    let landmarks = Landmarks::discover(&t, &Closeness::new(&t));
    let out = synthesize(&t, limits());
    assert_eq!(out.status, Status::Solved);
    let mut s = from_facts(&t.init, words_for(t.facts.len()));
    let mut reached = vec![];
    landmarks.reached(None, &s, &mut reached);
    let first = landmarks.count(&s, &reached);
    let not_true = landmarks.facts().iter().filter(|&&f| !has(&s, f)).count() as u32;
    assert_eq!(
        first, not_true,
        "at the start every landmark not true is still to reach"
    );
    let (mut next, mut reached_next) = (vec![], vec![]);
    for &a in &out.plan {
        apply(&t, &s, &t.actions[a as usize], &mut next);
        landmarks.reached(Some((&s, &reached)), &next, &mut reached_next);
        // Reached stays reached.
        assert!(reached.iter().zip(&reached_next).all(|(&a, &b)| a & !b == 0));
        std::mem::swap(&mut s, &mut next);
        std::mem::swap(&mut reached, &mut reached_next);
    }
    assert_eq!(
        landmarks.count(&s, &reached),
        0,
        "the goal has every landmark reached and none needed"
    );
    // A goal fact lost again counts again.
    let g = t.goal[0];
    let mut lost = s.clone();
    clear(&mut lost, g);
    assert_eq!(landmarks.count(&lost, &reached), 1);
}
