//! Explanations built from the plan's causal structure: for every step, the facts that
//! allowed it (and who produced them), what it changes, and why it is there — which later
//! step it enables or which goal fact it achieves.

mod trace;
mod words;

pub use trace::{Atom, FactTable, Trace, TraceStep};
pub use words::{fact_phrase, negate};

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

/// Computes the causal links of the visible steps of `plan` by simulating them (fact ids
/// are the task's).
pub fn causal_links(task: &GroundTask, plan: &[ActionId]) -> CausalLinks {
    let trace = Trace::from_ground(task, plan);
    let mut l = links(&trace);
    let o = |f: &mut FactId| *f = trace.origin[*f as usize];
    for v in l.supports.iter_mut() {
        v.iter_mut().for_each(|(f, _)| o(f));
    }
    for v in l.enables.iter_mut().chain(l.clears.iter_mut()) {
        v.iter_mut().for_each(|(f, _)| o(f));
    }
    for v in l.achieves.iter_mut().chain(l.achieves_neg.iter_mut()) {
        v.iter_mut().for_each(o);
    }
    l
}

/// The causal links of a trace (fact ids are the trace's).
pub fn links(trace: &Trace) -> CausalLinks {
    let n = trace.steps.len();
    let mut l = CausalLinks {
        supports: vec![vec![]; n],
        enables: vec![vec![]; n],
        achieves: vec![vec![]; n],
        achieves_neg: vec![vec![]; n],
        clears: vec![vec![]; n],
    };
    let mut producer: Vec<Option<usize>> = vec![None; trace.names.len()];
    let mut remover: Vec<Option<usize>> = vec![None; trace.names.len()];
    for (i, st) in trace.steps.iter().enumerate() {
        for &f in &st.pre {
            let p = producer[f as usize];
            l.supports[i].push((f, p));
            if let Some(j) = p {
                l.enables[j].push((f, i));
            }
        }
        for &f in &st.pre_neg {
            if let Some(j) = remover[f as usize] {
                l.clears[j].push((f, i));
            }
        }
        for &f in &st.made_true {
            producer[f as usize] = Some(i);
        }
        for &f in &st.made_false {
            remover[f as usize] = Some(i);
        }
    }
    for &g in &trace.goal {
        if let Some(j) = producer[g as usize] {
            l.achieves[j].push(g);
        }
    }
    for &g in &trace.goal_neg {
        if let Some(j) = remover[g as usize] {
            l.achieves_neg[j].push(g);
        }
    }
    l
}

/// Per fact, its phrase with each object written as the place it first appears in the plan
/// (its steps' arguments in order, then the facts): a sort key that renaming leaves alone.
fn renaming_free_keys(trace: &Trace) -> Vec<String> {
    let order = first_mentions(trace.steps.iter().map(|st| st.args.as_slice()));
    trace
        .names
        .iter()
        .map(|(pred, args)| place_key(pred, args.iter().map(|a| order.get(a.as_str()).copied())))
        .collect()
}

/// Each object's place of first appearance among the steps' arguments.
pub fn first_mentions<'a, S: AsRef<str> + 'a>(
    steps: impl Iterator<Item = &'a [S]>,
) -> rustc_hash::FxHashMap<&'a str, usize> {
    let mut order: rustc_hash::FxHashMap<&str, usize> = rustc_hash::FxHashMap::default();
    for x in steps.flatten() {
        let n = order.len();
        order.entry(x.as_ref()).or_insert(n);
    }
    order
}

/// A fact's sort key: its phrase over the places of its objects (objects no step names all
/// share one place, and such facts then go by their words).
pub fn place_key(pred: &str, places: impl Iterator<Item = Option<usize>>) -> String {
    let places: Vec<String> = places.map(|p| format!("{:05}", p.unwrap_or(99_999))).collect();
    let places: Vec<&str> = places.iter().map(String::as_str).collect();
    fact_phrase(pred, &places)
}

/// The goal facts, in words, in the renaming-free order of [`renaming_free_keys`].
pub fn goal_list(mut facts: Vec<(String, String)>) -> String {
    facts.sort();
    let words: Vec<String> = facts.into_iter().map(|(_, phrase)| phrase).collect();
    list(&words)
}

/// Appends "a, b and c".
fn push_list(s: &mut String, items: &[&str]) {
    for (k, x) in items.iter().enumerate() {
        if k > 0 {
            s.push_str(if k + 1 == items.len() { " and " } else { ", " });
        }
        s.push_str(x);
    }
}

/// "a, b and c".
pub fn list(items: &[String]) -> String {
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

/// One sentence per visible step, and a summary of the plan.
pub fn explain(task: &GroundTask, plan: &[ActionId]) -> (Vec<String>, String) {
    explain_trace(&Trace::from_ground(task, plan))
}

/// One sentence per step of a trace, and a summary of the plan.
pub fn explain_trace(trace: &Trace) -> (Vec<String>, String) {
    let e = explain_all(trace);
    (e.steps, e.summary)
}

/// A plan in words: a sentence per step, the summary, and the readable sub-plans — each run
/// of steps that ends where goal facts are achieved, as (from, to, label), 1-based.
#[derive(Clone, Debug, PartialEq)]
pub struct Explained {
    pub steps: Vec<String>,
    pub summary: String,
    /// The summary with [`GOALS`] where the list of goal facts goes.
    pub frame: String,
    pub parts: Vec<(usize, usize, String)>,
}

/// The summary's frame: how many steps, who, how many facts of the start situation they
/// rely on, and which steps achieve goal facts, with [`GOALS`] for the goals' list.
fn frame(trace: &Trace, links: &CausalLinks) -> String {
    let used_start = links
        .supports
        .iter()
        .flatten()
        .filter(|(_, p)| p.is_none())
        .map(|(f, _)| *f)
        .collect::<std::collections::BTreeSet<_>>();
    let agents: std::collections::BTreeSet<String> = trace.steps.iter().map(|st| st.actor.clone()).collect();
    let n = trace.steps.len();
    if n == 0 {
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
            n,
            if n == 1 { "" } else { "s" },
            GOALS,
            used_start.len(),
            if used_start.len() == 1 { "" } else { "s" },
            list(
                &(0..n)
                    .filter(|&i| !links.achieves[i].is_empty() || !links.achieves_neg[i].is_empty())
                    .map(|i| (i + 1).to_string())
                    .collect::<Vec<_>>()
            )
        )
    }
}

/// Where a summary's list of goal facts goes in its frame.
pub const GOALS: &str = "⟨goals⟩";

/// Explains a trace: sentences, summary and sub-plans from one pass over its causal links.
pub fn explain_all(trace: &Trace) -> Explained {
    let links = links(trace);
    let (goal, goal_neg) = (&trace.goal, &trace.goal_neg);
    // Each fact's phrase, and its negation, once: a step names its conditions and effects,
    // and later steps name them again.
    let phrases = trace.phrases();
    let mut negated: Vec<String> = vec![String::new(); phrases.len()];
    let negs = trace
        .steps
        .iter()
        .flat_map(|st| st.pre_neg.iter().chain(&st.del))
        .chain(goal_neg)
        .chain(links.achieves_neg.iter().flatten());
    for &f in negs {
        if negated[f as usize].is_empty() {
            negated[f as usize] = negate(&phrases[f as usize]);
        }
    }
    let fact = |f: FactId| phrases[f as usize].as_str();
    let neg = |f: FactId| negated[f as usize].as_str();
    // Lists go in an order that does not depend on the objects' names: each fact's phrase
    // with its objects written as the place they first appear in the plan. A plan and the
    // same plan with its objects renamed (a replayed precedent) then read alike.
    let keys = renaming_free_keys(trace);
    let by_key = |mut v: Vec<FactId>| {
        v.sort_by(|a, b| (&keys[*a as usize], &phrases[*a as usize]).cmp(&(&keys[*b as usize], &phrases[*b as usize])));
        v
    };
    let step_phrases: Vec<String> = (0..trace.steps.len()).map(|i| trace.phrase(i)).collect();
    let mut out = Vec::with_capacity(trace.steps.len());
    for (i, act) in trace.steps.iter().enumerate() {
        let mut s = String::with_capacity(256);
        s.push_str(&act.actor);
        s.push(' ');
        s.push_str(&step_phrases[i]);
        let mut all: Vec<&str> = by_key(act.pre.clone()).into_iter().map(fact).collect();
        all.extend(by_key(act.pre_neg.clone()).into_iter().map(neg));
        if !all.is_empty() {
            s.push_str(": ");
            push_list(&mut s, &all);
        }
        let mut from: Vec<usize> = links.supports[i].iter().filter_map(|(_, p)| *p).collect();
        from.sort_unstable();
        from.dedup();
        if !from.is_empty() {
            let from: Vec<String> = from.iter().map(|p| (p + 1).to_string()).collect();
            let from: Vec<&str> = from.iter().map(String::as_str).collect();
            s.push_str(if from.len() == 1 {
                " (thanks to step "
            } else {
                " (thanks to steps "
            });
            push_list(&mut s, &from);
            s.push(')');
        }
        let mut changes: Vec<&str> = by_key(act.add.clone()).into_iter().map(fact).collect();
        changes.extend(by_key(act.del.clone()).into_iter().map(neg));
        if !changes.is_empty() {
            s.push_str("; now ");
            push_list(&mut s, &changes);
        }
        let next = links.enables[i]
            .iter()
            .map(|&(_, k)| k)
            .chain(links.clears[i].iter().map(|&(_, k)| k))
            .min();
        if let Some(k) = next {
            let whok = &trace.steps[k].actor;
            s.push_str(", so that in step ");
            s.push_str(&(k + 1).to_string());
            s.push(' ');
            s.push_str(if whok == "I" { "I" } else { whok });
            s.push_str(" can ");
            s.push_str(&step_phrases[k]);
        }
        if !links.achieves[i].is_empty() || !links.achieves_neg[i].is_empty() {
            let mut goals: Vec<&str> = links.achieves[i].iter().map(|&f| fact(f)).collect();
            goals.extend(links.achieves_neg[i].iter().map(|&f| neg(f)));
            s.push_str(if next.is_none() {
                ", which achieves the goal that "
            } else {
                ", and it achieves the goal that "
            });
            push_list(&mut s, &goals);
        }
        s.push('.');
        out.push(s);
    }
    // The goals go in one list ordered by (key, words), so that a replayed precedent can
    // order them the same way from its effects alone.
    let goal_facts: Vec<(String, String)> = goal
        .iter()
        .map(|&f| (keys[f as usize].clone(), fact(f).to_string()))
        .chain(goal_neg.iter().map(|&f| (keys[f as usize].clone(), neg(f).to_string())))
        .collect();
    let goals_text = goal_list(goal_facts);
    let n = trace.steps.len();
    let frame = frame(trace, &links);
    let summary = frame.replace(GOALS, &goals_text);
    // Readable segments: each ends at a step that achieves goal facts.
    let mut parts = vec![];
    let mut from = 1;
    for i in 0..n {
        if links.achieves[i].is_empty() && links.achieves_neg[i].is_empty() {
            continue;
        }
        let mut names: Vec<&str> = links.achieves[i].iter().map(|&f| fact(f)).collect();
        names.extend(links.achieves_neg[i].iter().map(|&f| neg(f)));
        parts.push((from, i + 1, format!("so that {}", names.join(" and "))));
        from = i + 2;
    }
    if from <= n {
        parts.push((from, n, "finish: the remaining steps keep the goal true".into()));
    }
    Explained {
        steps: out,
        summary,
        frame,
        parts,
    }
}
