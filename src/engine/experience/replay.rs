//! Replaying precedents: whole plans on a parsed task (checked by the validator) or on a
//! grounded one, and parts of plans chained from the start situation.

use super::bind::{TaskAtoms, bound_steps, for_each_binding, for_each_part_binding};
use super::words::Filled;
use super::{ObjectTypes, Precedent};
use crate::engine::explain::Trace;
use crate::engine::pddl::ast::{Domain, Problem};
use crate::engine::search::situation::{applicable, apply, at_goal, from_facts, has, words_for};
use crate::engine::task::{ActionId, GroundTask};
use crate::engine::validate::{self, Report, StepRef};
use rustc_hash::FxHashMap;

/// Ground actions by (name, args), so a column bound to objects finds its action.
pub struct ActionIndex(FxHashMap<(String, Vec<String>), ActionId>);

impl ActionIndex {
    pub fn new(task: &GroundTask) -> Self {
        let sy = &task.model.symbols;
        ActionIndex(
            task.actions
                .iter()
                .enumerate()
                .filter(|(_, a)| !a.hidden)
                .map(|(i, a)| {
                    (
                        (
                            sy.name(a.name).to_string(),
                            a.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                        ),
                        i as ActionId,
                    )
                })
                .collect(),
        )
    }
}

impl ActionIndex {
    pub fn get(&self, action: &str, args: &[String]) -> Option<ActionId> {
        self.0.get(&(action.to_string(), args.to_vec())).copied()
    }
}

/// A precedent replayed on a parsed task: its steps, the validator's report and the trace.
pub struct Replayed {
    pub steps: Vec<StepRef>,
    pub report: Report,
    /// The precedent's words filled for this binding (sentences, summary, sub-plans), or
    /// the replay's trace to explain it afresh.
    pub words: Option<Filled>,
    pub trace: Option<Trace>,
}

/// Tries to apply `p` to a parsed task without grounding it: binds the roles and replays the
/// columns in the independent validator, which checks every step against the situation as
/// it goes. Returns the replay when it reaches the goal.
pub fn reuse_lifted(d: &Domain, prob: &Problem, t: &TaskAtoms, p: &Precedent) -> Option<Replayed> {
    // An untrusted precedent (a document, a row anyone can edit) is checked where it is
    // read; checked again here, so that no caller can replay one whose indices do not fit.
    if p.check().is_err() {
        return None;
    }
    let mut out = None;
    for_each_binding(p, t, &mut |b, ids| {
        let Some(steps) = bound_steps(p, b) else {
            return false;
        };
        // The precedent's own words hold when the start agrees with the original's on every
        // fact the plan touches and the goal is the precedent's: then only the check of every
        // step is left to do — once the words are known to say what a fresh explanation of
        // the replay says (engine-made, or compared on an earlier replay).
        let words = p
            .words
            .as_ref()
            .filter(|_| t.goal.len() == p.effects.len() && t.goal_neg == 0)
            .filter(|w| {
                w.touched.iter().all(|(a, was)| {
                    let args: Option<smallvec::SmallVec<[u32; 4]>> =
                        a.roles.iter().map(|&r| ids.get(r as usize).copied()).collect();
                    args.is_some_and(|args| t.in_start(&a.pred, &args) == *was)
                })
            });
        if let Some(w) = words.filter(|w| w.fit.fits()) {
            let report = validate::validate(d, prob, &steps);
            if !report.valid {
                return false;
            }
            // The plan is the validated steps whatever the words say; checked words have a
            // sentence per step (else the replay is explained afresh below).
            let filled = w.fill(p, b);
            if filled.0.len() == steps.len() {
                out = Some(Replayed {
                    steps,
                    report,
                    words: Some(filled),
                    trace: None,
                });
                return true;
            }
        }
        let (report, trace) = validate::validate_traced(d, prob, &steps);
        match trace {
            Some(trace) if report.valid => {
                // Words not yet compared are compared with this replay's explanation once;
                // this replay is explained afresh either way.
                if let Some(w) = words
                    && w.fit.known().is_none()
                {
                    w.fit.settle(w.says(p, b, &trace));
                }
                out = Some(Replayed {
                    steps,
                    report,
                    words: None,
                    trace: Some(trace),
                });
                true
            }
            _ => false,
        }
    });
    out
}

/// `p`'s columns bound by `b`, replayed on a grounded task from situation `s`, every step
/// checked: the actions and the situation they lead to, or `None` where a step does not apply.
fn replay_ground(
    task: &GroundTask,
    index: &ActionIndex,
    p: &Precedent,
    b: &[String],
    s: &[u64],
) -> Option<(Vec<ActionId>, Vec<u64>)> {
    let mut cur = s.to_vec();
    let mut next = vec![];
    let mut plan = vec![];
    for st in bound_steps(p, b)? {
        let a = index.get(&st.action, &st.args)?;
        let act = task.actions.get(a as usize)?;
        if !applicable(&cur, act) {
            return None;
        }
        apply(task, &cur, act, &mut next);
        std::mem::swap(&mut cur, &mut next);
        plan.push(a);
    }
    Some((plan, cur))
}

/// Tries to apply `p` to a grounded task: binds its roles and replays its columns, checking
/// each step. Returns the plan when the replay reaches the task's goal.
pub fn reuse(task: &GroundTask, index: &ActionIndex, p: &Precedent, types: &ObjectTypes) -> Option<Vec<ActionId>> {
    if p.check().is_err() {
        return None;
    }
    let t = TaskAtoms::of_ground(task, types);
    let words = words_for(task.facts.len());
    let mut result = None;
    let start = from_facts(&task.init, words);
    for_each_binding(p, &t, &mut |b, _| {
        let Some((plan, s)) = replay_ground(task, index, p, b, &start) else {
            return false;
        };
        let ok = at_goal(task, &s);
        if ok {
            result = Some(plan);
        }
        ok
    });
    result
}

/// Parts of earlier plans chained from the start situation of a grounded task: each part
/// whose conditions the current situation includes and whose effects are goal facts not yet
/// true is replayed (every step checked); goal facts already reached must stay true. Returns
/// the steps and, per part used, its index in `parts` and how many steps it gave.
pub fn compose(
    task: &GroundTask,
    index: &ActionIndex,
    parts: &[&Precedent],
    types: &ObjectTypes,
) -> (Vec<ActionId>, Vec<(usize, usize)>) {
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut plan: Vec<ActionId> = vec![];
    let mut used: Vec<(usize, usize)> = vec![];
    let sy = &task.model.symbols;
    let atom = |f: u32| {
        let fa = &task.facts[f as usize];
        (
            sy.name(fa.pred).to_string(),
            fa.args.iter().map(|&x| sy.name(x)).collect::<Vec<_>>(),
        )
    };
    loop {
        let open_goal: Vec<u32> = task.goal.iter().copied().filter(|&f| !has(&s, f)).collect();
        if open_goal.is_empty() {
            break;
        }
        let reached: Vec<u32> = task.goal.iter().copied().filter(|&f| has(&s, f)).collect();
        let now: Vec<u32> = crate::engine::search::situation::true_facts(&s).collect();
        let t = TaskAtoms::build(types, open_goal.iter().map(|&f| atom(f)), now.iter().map(|&f| atom(f)));
        let mut progressed = false;
        for (k, p) in parts.iter().enumerate() {
            if used.iter().any(|&(u, _)| u == k) || p.check().is_err() {
                continue;
            }
            let mut got: Option<(Vec<ActionId>, Vec<u64>)> = None;
            for_each_part_binding(p, &t, &mut |b, _| {
                let Some((steps, cur)) = replay_ground(task, index, p, b, &s) else {
                    return false;
                };
                let gained = open_goal.iter().any(|&f| has(&cur, f));
                let kept = reached.iter().all(|&f| has(&cur, f));
                if gained && kept {
                    got = Some((steps, cur));
                }
                gained && kept
            });
            if let Some((steps, cur)) = got {
                used.push((k, steps.len()));
                plan.extend(steps);
                s = cur;
                progressed = true;
                break;
            }
        }
        if !progressed {
            break;
        }
    }
    (plan, used)
}
