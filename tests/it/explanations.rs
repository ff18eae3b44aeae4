//! Explanations: every step says which facts allowed it, who produced them, what it changes
//! and why it is there (the later step it enables, or the goal it achieves); causal links
//! agree with an independent simulation.

use crate::common::*;
use hiermap::engine::explain::{action_phrase, actor, causal_links, explain, fact_phrase, negate};
use hiermap::engine::plan::StepKind;
use hiermap::engine::search::situation::{apply, from_facts, has, words_for};
use hiermap::engine::search::{Limits, Status, improve, synthesize};
use hiermap::engine::task::{ActionId, FactId, GroundTask};
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};

/// Tasks with conjunctive goals whose every goal fact is positive or is achieved together
/// with a positive one (so every needed step has a reason the explanation can name).
const TASKS: &[(&str, &str)] = &[
    ("gripper/domain.pddl", "gripper/p01.pddl"),
    ("gripper/domain.pddl", "gripper/p04-six.pddl"),
    ("workshop/domain.pddl", "workshop/p01.pddl"),
    ("workshop/domain.pddl", "workshop/p04-lights-off.pddl"),
    ("exclusive/domain.pddl", "exclusive/p02-one.pddl"),
    ("blocks-ma/domain.pddl", "blocks-ma/p01.pddl"),
    ("ma-logistics/domain.pddl", "ma-logistics/p01.pddl"),
];

fn phrase(t: &GroundTask, f: FactId) -> String {
    let fa = &t.facts[f as usize];
    let sy = &t.model.symbols;
    let args: Vec<&str> = fa.args.iter().map(|&a| sy.name(a)).collect();
    fact_phrase(sy.name(fa.pred), &args)
}

/// The numbers mentioned in a text, in order.
fn step_numbers(text: &str) -> Vec<usize> {
    text.split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .map(|w| w.parse().unwrap())
        .collect()
}

fn solve(t: &GroundTask) -> Vec<ActionId> {
    let out = synthesize(t, Limits::default());
    assert_eq!(out.status, Status::Solved, "{}", t.problem);
    improve::eliminate_redundant(t, &out.plan)
}

/// Causal links computed here, independently: for each step, each condition fact's last
/// producer before it.
/// Per step, each condition fact with the step that produced it (None: the start).
type Supports = Vec<Vec<(FactId, Option<usize>)>>;

fn producers(t: &GroundTask, plan: &[ActionId]) -> (Supports, Vec<Option<usize>>) {
    let words = words_for(t.facts.len());
    let mut s = from_facts(&t.init, words);
    let mut last: Vec<Option<usize>> = vec![None; t.facts.len()];
    let mut supports = vec![];
    for (i, &a) in plan.iter().enumerate() {
        let act = &t.actions[a as usize];
        supports.push(act.pre.iter().map(|&f| (f, last[f as usize])).collect());
        let mut next = vec![];
        apply(t, &s, act, &mut next);
        for f in 0..t.facts.len() as u32 {
            if !has(&s, f) && has(&next, f) {
                last[f as usize] = Some(i);
            }
        }
        s = next;
    }
    (supports, last)
}

#[test]
fn causal_links_agree_with_a_simulation() {
    for (dp, pp) in TASKS {
        let (_, _, t) = load_task(dp, pp);
        let plan = solve(&t);
        let links = causal_links(&t, &plan);
        let (supports, last) = producers(&t, &plan);
        assert_eq!(links.supports, supports, "{pp}");
        for (i, en) in links.enables.iter().enumerate() {
            for &(f, k) in en {
                assert!(k > i, "{pp}: step {i} enables an earlier step {k}");
                assert!(links.supports[k].contains(&(f, Some(i))), "{pp}");
            }
        }
        let n_enables: usize = links.enables.iter().map(Vec::len).sum();
        let n_supported = supports.iter().flatten().filter(|(_, p)| p.is_some()).count();
        assert_eq!(
            n_enables, n_supported,
            "{pp}: every produced condition is an enabling link"
        );
        for (j, goals) in links.achieves.iter().enumerate() {
            for g in goals {
                assert!(t.goal.contains(g));
                assert_eq!(
                    last[*g as usize],
                    Some(j),
                    "{pp}: the last producer achieves the goal fact"
                );
            }
        }
        for &g in &t.goal {
            let achieved = links.achieves.iter().any(|a| a.contains(&g));
            assert_eq!(achieved, last[g as usize].is_some(), "{pp}: {}", t.fact_name(g));
        }
        // Negative conditions: the step that deleted the fact "clears" it for the later one.
        for (j, cl) in links.clears.iter().enumerate() {
            for &(f, k) in cl {
                assert!(k > j);
                assert!(t.actions[plan[k] as usize].pre_neg.contains(&f));
                assert!(t.init.contains(&f) || plan[..j].iter().any(|&a| t.actions[a as usize].add.contains(&f)));
            }
        }
    }
}

#[test]
fn every_step_names_its_conditions_its_producers_and_its_reason() {
    for (dp, pp) in TASKS {
        let (_, _, t) = load_task(dp, pp);
        let plan = solve(&t);
        let (sentences, summary) = explain(&t, &plan);
        assert_eq!(sentences.len(), plan.len(), "{pp}");
        let links = causal_links(&t, &plan);
        for (i, (s, &a)) in sentences.iter().zip(&plan).enumerate() {
            let act = &t.actions[a as usize];
            let ctx = format!("{pp} step {}: {s}", i + 1);
            assert!(s.ends_with('.'), "{ctx}");
            assert!(
                s.starts_with(&format!("{} {}", actor(&t, a), action_phrase(&t, a))),
                "{ctx}"
            );
            // The condition facts, positive and negative, and what it changes.
            for (facts, negated, what) in [
                (&act.pre, false, "condition"),
                (&act.pre_neg, true, "negative condition"),
                (&act.add, false, "effect"),
                (&act.del, true, "deleted"),
            ] {
                for &f in facts {
                    let said = if negated { negate(&phrase(&t, f)) } else { phrase(&t, f) };
                    assert!(s.contains(&said), "{ctx}: misses {what} {}", t.fact_name(f));
                }
            }
            // The producers of its conditions.
            let mut from: Vec<usize> = vec![];
            for p in links.supports[i].iter().filter_map(|&(_, p)| p) {
                if !from.contains(&p) {
                    from.push(p);
                }
            }
            match s.find("(thanks to ") {
                Some(k) => {
                    let end = s[k..].find(')').unwrap() + k;
                    let part = &s[k..end];
                    assert!(!from.is_empty(), "{ctx}");
                    assert!(part.contains("step"), "{ctx}");
                    let mut named = step_numbers(part);
                    named.sort_unstable();
                    let mut want: Vec<usize> = from.iter().map(|p| p + 1).collect();
                    want.sort_unstable();
                    assert_eq!(named, want, "{ctx}: the producers named");
                }
                None => assert!(from.is_empty(), "{ctx}: producers {from:?} not named"),
            }
            // Why it is there: the enabling link or a goal.
            let why_step = s.find("so that in step ");
            let why_goal = s.contains("achieves the goal that");
            assert!(why_step.is_some() || why_goal, "{ctx}: no reason given");
            if let Some(k) = why_step {
                let rest = &s[k + "so that in step ".len()..];
                let n: usize = rest.split_whitespace().next().unwrap().parse().unwrap();
                assert!(
                    n > i + 1 && n <= plan.len(),
                    "{ctx}: step {n} does not exist after this one"
                );
                let first = links.enables[i]
                    .iter()
                    .map(|&(_, k)| k)
                    .chain(links.clears[i].iter().map(|&(_, k)| k))
                    .min();
                assert_eq!(first, Some(n - 1), "{ctx}");
                let later = plan[n - 1];
                assert!(rest.contains(&action_phrase(&t, later)), "{ctx}");
                let who = actor(&t, later);
                let can = if who == "I" {
                    "I can".to_string()
                } else {
                    format!("{who} can")
                };
                assert!(rest.contains(&can), "{ctx}");
            }
            if why_goal {
                assert!(!links.achieves[i].is_empty(), "{ctx}");
                for &g in &links.achieves[i] {
                    assert!(s.contains(&phrase(&t, g)), "{ctx}");
                }
            }
        }
        // The summary.
        let n = plan.len();
        assert!(
            summary.starts_with(&format!("In {n} step{}", if n == 1 { "" } else { "s" })),
            "{pp}: {summary}"
        );
        assert!(summary.contains("the goal"), "{summary}");
        for &g in &t.goal {
            assert!(summary.contains(&phrase(&t, g)), "{pp}: {summary}");
        }
        let achievers: Vec<String> = links
            .achieves
            .iter()
            .enumerate()
            .filter(|(_, g)| !g.is_empty())
            .map(|(i, _)| (i + 1).to_string())
            .collect();
        assert!(!achievers.is_empty());
        let listed = match &achievers[..] {
            [x] => x.clone(),
            [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
            [] => unreachable!(),
        };
        assert!(
            summary.ends_with(&format!("the steps that achieve goal facts are {listed}.")),
            "{pp}: {summary}"
        );
    }
}

#[test]
fn gripper_explanation_reads_as_expected() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p01.pddl");
    let plan: Vec<ActionId> = [
        "(pick ball1 rooma left)",
        "(move rooma roomb)",
        "(drop ball1 roomb left)",
        "(move roomb rooma)",
        "(pick ball2 rooma left)",
        "(move rooma roomb)",
        "(drop ball2 roomb left)",
    ]
    .iter()
    .map(|a| action_id(&t, a))
    .collect();
    assert!(is_goal(&t, &simulate(&t, &plan)));
    let (s, summary) = explain(&t, &plan);
    assert_eq!(
        s[0],
        "I pick ball1 rooma left: ball1 is at rooma, rooma is at robby and left is free; now the carry of ball1 is left, ball1 is no longer at rooma and left is no longer free, so that in step 3 I can drop ball1 roomb left."
    );
    assert_eq!(
        s[1],
        "I move rooma roomb: rooma is at robby; now roomb is at robby and rooma is no longer at robby, so that in step 3 I can drop ball1 roomb left."
    );
    assert!(s[2].contains("(thanks to steps 1 and 2)"), "{}", s[2]);
    assert!(
        s[2].contains(
            ", so that in step 5 I can pick ball2 rooma left, and it achieves the goal that ball1 is at roomb."
        ),
        "{}",
        s[2]
    );
    assert!(
        s[3].contains("(thanks to step 2)") && s[3].contains("so that in step 5 I can pick ball2 rooma left."),
        "{}",
        s[3]
    );
    assert!(
        s[5].contains("(thanks to step 4)") && s[5].contains("so that in step 7 I can drop ball2 roomb left."),
        "{}",
        s[5]
    );
    assert!(s[6].contains("(thanks to steps 5 and 6)"), "{}", s[6]);
    assert!(
        s[6].ends_with(", which achieves the goal that ball2 is at roomb."),
        "{}",
        s[6]
    );
    assert_eq!(
        summary,
        "In 7 steps I reach the goal (ball1 is at roomb and ball2 is at roomb), relying on 4 facts of the start situation; the steps that achieve goal facts are 3 and 7."
    );
}

#[test]
fn multi_agent_explanations_name_the_actor() {
    let (_, _, t) = load_task("ma-logistics/domain.pddl", "ma-logistics/p01.pddl");
    let plan = solve(&t);
    let (sentences, summary) = explain(&t, &plan);
    let sy = &t.model.symbols;
    for (s, &a) in sentences.iter().zip(&plan) {
        let act = &t.actions[a as usize];
        let agent = sy.name(act.agent.unwrap());
        if agent == "t1" {
            assert!(s.starts_with("I "), "the first agent is I: {s}");
        } else {
            assert!(s.starts_with("t2 "), "{s}");
        }
        // The acting agent is left out of the action phrase.
        let ph = action_phrase(&t, a);
        assert!(!ph.split_whitespace().any(|w| w == agent), "{ph}");
        assert_eq!(
            ph.split_whitespace().count(),
            act.args.len(),
            "name + arguments without the agent"
        );
    }
    assert!(summary.contains("I and t2 reach the goal"), "{summary}");
    let (_, _, b) = load_task("blocks-ma/domain.pddl", "blocks-ma/p01.pddl");
    let a1 = action_id(&b, "(pick-up a1 a)");
    let a2 = action_id(&b, "(pick-up a2 c)");
    assert_eq!(actor(&b, a1), "I");
    assert_eq!(actor(&b, a2), "a2");
    assert_eq!(action_phrase(&b, a1), "pick up a");
    assert_eq!(action_phrase(&b, a2), "pick up c");
    let (s, summary) = explain(&b, &[a2]);
    assert!(
        s[0].starts_with("a2 pick up c: a2 is handempty, c is clear and c is ontable; now a2 is holding c"),
        "{}",
        s[0]
    );
    assert!(summary.starts_with("In 1 step a2 reaches the goal"), "{summary}");
}

#[test]
fn an_empty_plan_is_explained() {
    let (_, _, t) = load_task("gripper/domain.pddl", "gripper/p03-done.pddl");
    let (s, summary) = explain(&t, &[]);
    assert!(s.is_empty());
    assert_eq!(summary, "The goal already holds in the start situation: nothing to do.");
}

#[test]
fn plan_steps_carry_the_explanations() {
    for (dp, pp) in TASKS {
        let (d, p, mut t) = load_task(dp, pp);
        // The search's own plan (no cheaper one searched for), which `solve` finds again.
        let opts = PlanOptions {
            improve_ms: Some(0),
            ..PlanOptions::default()
        };
        let plan = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap();
        let actions: Vec<&hiermap::engine::plan::Step> =
            plan.steps.iter().filter(|s| s.kind == StepKind::Action).collect();
        // A coalition's plan is its chosen role assignment, told by the agent whose plan won.
        let ids: Vec<u32> = match &plan.coalition {
            None => solve(&t),
            Some(c) => {
                let speaker = t
                    .agents
                    .iter()
                    .position(|&a| t.model.symbols.name(a) == c.speaker)
                    .unwrap();
                let s = t.agents.remove(speaker);
                t.agents.insert(0, s);
                actions
                    .iter()
                    .map(|st| {
                        let name = format!("({} {})", st.action, st.args.join(" "));
                        (0..t.actions.len() as u32).find(|&a| t.action_name(a) == name).unwrap()
                    })
                    .collect()
            }
        };
        let (sentences, summary) = explain(&t, &ids);
        assert_eq!(actions.len(), ids.len(), "{pp}");
        for (st, (s, &a)) in actions.iter().zip(sentences.iter().zip(&ids)) {
            assert_eq!(&st.explanation, s, "{pp}");
            let shown: Vec<&str> = std::iter::once(st.action.as_str())
                .chain(st.args.iter().map(String::as_str))
                .collect();
            assert_eq!(format!("({})", shown.join(" ")), t.action_name(a), "{pp}");
            // A coalition's steps name the agent doing them; a single agent's say I.
            match t.actions[a as usize].agent {
                Some(g) => assert_eq!(st.agent, t.model.symbols.name(g), "{pp}"),
                None => assert_eq!(st.agent, actor(&t, a), "{pp}"),
            }
        }
        match &plan.coalition {
            None => assert_eq!(plan.explanation, summary, "{pp}"),
            Some(c) => {
                assert_eq!(plan.explanation, format!("{summary} {}", c.why), "{pp}");
                let last = plan.steps.last().unwrap();
                assert_eq!(last.kind, StepKind::Communicate, "{pp}");
                assert_eq!(last.agent, c.speaker, "{pp}");
            }
        }
    }
}

#[test]
fn fact_phrases_follow_the_shape_of_the_predicate() {
    assert_eq!(fact_phrase("at-robby", &["rooma"]), "rooma is at robby");
    assert_eq!(fact_phrase("carry", &["ball1", "left"]), "the carry of ball1 is left");
    assert_eq!(fact_phrase("in", &["p1", "t1"]), "p1 is in t1");
    assert_eq!(fact_phrase("road", &["t1", "l1", "l2"]), "road(t1, l1, l2)");
    assert_eq!(fact_phrase("have-x", &[]), "have x holds");
    assert_eq!(fact_phrase("holding", &["b"]), "I am holding b");
    assert_eq!(negate("I am holding b"), "I am no longer holding b");
    assert_eq!(fact_phrase("robot_at", &["depot"]), "the robot is at depot");
    assert_eq!(negate("road(t1, l1, l2)"), "not road(t1, l1, l2)");
    assert_eq!(
        negate("the carry of ball1 is left"),
        "the carry of ball1 is no longer left"
    );
}
