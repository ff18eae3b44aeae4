//! Explanations built from the plan's causal structure: for every step, the facts that
//! allowed it (and who produced them), what it changes, and why it is there — which later
//! step it enables or which goal fact it achieves.

mod words;

pub use words::{fact_phrase, negate};

use crate::engine::search::situation::{apply, from_facts, has, words_for};
use crate::engine::task::{ActionId, FactId, GroundTask};

/// The causal links of a plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CausalLinks {
    /// For each step, for each condition fact: the producing step (None = start situation).
    pub supports: Vec<Vec<(FactId, Option<usize>)>>,
    /// For each step: (fact, consuming later step) — steps are 0-based.
    pub enables: Vec<Vec<(FactId, usize)>>,
    /// For each step: goal facts it achieves (it is their last producer).
    pub achieves: Vec<Vec<FactId>>,
    /// For each step: facts the goal wants false that it makes false (their last remover).
    pub achieves_neg: Vec<Vec<FactId>>,
    /// For each step: facts it deletes that a later step needs false, with that step.
    pub clears: Vec<Vec<(FactId, usize)>>,
}

/// The steps a person sees (compiled helper actions left out) and the goal facts they serve:
/// the task's goal, or for a disjunctive goal the alternative the plan reached.
pub fn visible_plan(task: &GroundTask, plan: &[ActionId]) -> (Vec<ActionId>, Vec<FactId>, Vec<FactId>) {
    let visible: Vec<ActionId> = plan
        .iter()
        .copied()
        .filter(|&a| !task.actions[a as usize].hidden)
        .collect();
    match plan.iter().rev().find(|&&a| task.actions[a as usize].hidden) {
        Some(&h) => {
            let act = &task.actions[h as usize];
            (visible, act.pre.clone(), act.pre_neg.clone())
        }
        None => (visible, task.goal.clone(), task.goal_neg.clone()),
    }
}

/// Computes the causal links of the visible steps of `plan` by simulating them.
pub fn causal_links(task: &GroundTask, plan: &[ActionId]) -> CausalLinks {
    let (plan, goal, goal_neg) = visible_plan(task, plan);
    let plan = &plan[..];
    let n = plan.len();
    let mut l = CausalLinks {
        supports: vec![vec![]; n],
        enables: vec![vec![]; n],
        achieves: vec![vec![]; n],
        achieves_neg: vec![vec![]; n],
        clears: vec![vec![]; n],
    };
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut next = vec![];
    let mut producer: Vec<Option<usize>> = vec![None; task.facts.len()];
    let mut remover: Vec<Option<usize>> = vec![None; task.facts.len()];
    for (i, &a) in plan.iter().enumerate() {
        let act = &task.actions[a as usize];
        for &f in &act.pre {
            let p = producer[f as usize];
            l.supports[i].push((f, p));
            if let Some(j) = p {
                l.enables[j].push((f, i));
            }
        }
        for &f in &act.pre_neg {
            if let Some(j) = remover[f as usize] {
                l.clears[j].push((f, i));
            }
        }
        apply(&s, act, &mut next);
        for f in 0..task.facts.len() as u32 {
            let (was, now) = (has(&s, f), has(&next, f));
            if !was && now {
                producer[f as usize] = Some(i);
            } else if was && !now {
                remover[f as usize] = Some(i);
            }
        }
        std::mem::swap(&mut s, &mut next);
    }
    for &g in &goal {
        if let Some(j) = producer[g as usize] {
            l.achieves[j].push(g);
        }
    }
    for &g in &goal_neg {
        if let Some(j) = remover[g as usize] {
            l.achieves_neg[j].push(g);
        }
    }
    l
}

fn list(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [x] => x.clone(),
        [rest @ .., last] => format!("{} and {}", rest.join(", "), last),
    }
}

/// Who acts in a step: `I`, or an agent's name (the first agent of a coalition is `I`).
pub fn actor(task: &GroundTask, a: ActionId) -> String {
    match task.actions[a as usize].agent {
        None => "I".into(),
        Some(ag) if task.agents.first() == Some(&ag) => "I".into(),
        Some(ag) => task.model.symbols.name(ag).to_string(),
    }
}

/// The action as a phrase: "unstack b a" (the acting agent's own name left out).
pub fn action_phrase(task: &GroundTask, a: ActionId) -> String {
    let act = &task.actions[a as usize];
    let sy = &task.model.symbols;
    let mut s = sy.name(act.name).replace('-', " ");
    for &x in act.args.iter().filter(|&&x| Some(x) != act.agent) {
        s.push(' ');
        s.push_str(sy.name(x));
    }
    s
}

fn fact(task: &GroundTask, f: FactId) -> String {
    let fa = &task.facts[f as usize];
    let sy = &task.model.symbols;
    let args: Vec<&str> = fa.args.iter().map(|&a| sy.name(a)).collect();
    fact_phrase(sy.name(fa.pred), &args)
}

/// One sentence per visible step, and a summary of the plan.
pub fn explain(task: &GroundTask, plan: &[ActionId]) -> (Vec<String>, String) {
    let links = causal_links(task, plan);
    let (plan, goal, goal_neg) = visible_plan(task, plan);
    let plan = &plan[..];
    let mut out = vec![];
    for (i, &a) in plan.iter().enumerate() {
        let act = &task.actions[a as usize];
        let who = actor(task, a);
        let mut s = format!("{who} {}", action_phrase(task, a));
        let held: Vec<String> = act.pre.iter().map(|&f| fact(task, f)).collect();
        let held_neg: Vec<String> = act.pre_neg.iter().map(|&f| negate(&fact(task, f))).collect();
        let all: Vec<String> = held.into_iter().chain(held_neg).collect();
        if !all.is_empty() {
            s.push_str(": ");
            s.push_str(&list(&all));
        }
        let mut from: Vec<usize> = links.supports[i].iter().filter_map(|(_, p)| *p).collect();
        from.sort_unstable();
        from.dedup();
        let from: Vec<String> = from.iter().map(|p| (p + 1).to_string()).collect();
        match from.len() {
            0 => {}
            1 => s.push_str(&format!(" (thanks to step {})", from[0])),
            _ => s.push_str(&format!(" (thanks to steps {})", list(&from))),
        }
        let mut changes: Vec<String> = act.add.iter().map(|&f| fact(task, f)).collect();
        changes.extend(act.del.iter().map(|&f| negate(&fact(task, f))));
        if !changes.is_empty() {
            s.push_str("; now ");
            s.push_str(&list(&changes));
        }
        let mut why: Vec<String> = vec![];
        let mut next_steps: Vec<usize> = links.enables[i]
            .iter()
            .map(|&(_, k)| k)
            .chain(links.clears[i].iter().map(|&(_, k)| k))
            .collect();
        next_steps.sort_unstable();
        next_steps.dedup();
        if let Some(&k) = next_steps.first() {
            let whok = actor(task, plan[k]);
            let can = if whok == "I" {
                "I can".to_string()
            } else {
                format!("{whok} can")
            };
            why.push(format!(
                "so that in step {} {can} {}",
                k + 1,
                action_phrase(task, plan[k])
            ));
        }
        if !links.achieves[i].is_empty() || !links.achieves_neg[i].is_empty() {
            let goals: Vec<String> = links.achieves[i]
                .iter()
                .map(|&f| fact(task, f))
                .chain(links.achieves_neg[i].iter().map(|&f| negate(&fact(task, f))))
                .collect();
            let prefix = if why.is_empty() {
                "which achieves the goal that "
            } else {
                "and it achieves the goal that "
            };
            why.push(format!("{prefix}{}", list(&goals)));
        }
        if !why.is_empty() {
            s.push_str(", ");
            s.push_str(&why.join(", "));
        }
        s.push('.');
        out.push(s);
    }
    let goals: Vec<String> = goal
        .iter()
        .map(|&f| fact(task, f))
        .chain(goal_neg.iter().map(|&f| negate(&fact(task, f))))
        .collect();
    let used_start = links
        .supports
        .iter()
        .flatten()
        .filter(|(_, p)| p.is_none())
        .map(|(f, _)| *f)
        .collect::<std::collections::BTreeSet<_>>();
    let agents: std::collections::BTreeSet<String> = plan.iter().map(|&a| actor(task, a)).collect();
    let summary = if plan.is_empty() {
        "The goal already holds in the start situation: nothing to do.".to_string()
    } else {
        let who = list(&agents.into_iter().collect::<Vec<_>>());
        let verb = if who == "I" || who.contains(" and ") {
            "reach"
        } else {
            "reaches"
        };
        format!(
            "In {} step{} {who} {verb} the goal ({}), relying on {} fact{} of the start situation; the steps that achieve goal facts are {}.",
            plan.len(),
            if plan.len() == 1 { "" } else { "s" },
            list(&goals),
            used_start.len(),
            if used_start.len() == 1 { "" } else { "s" },
            list(
                &(0..plan.len())
                    .filter(|&i| !links.achieves[i].is_empty() || !links.achieves_neg[i].is_empty())
                    .map(|i| (i + 1).to_string())
                    .collect::<Vec<_>>()
            )
        )
    };
    (out, summary)
}
