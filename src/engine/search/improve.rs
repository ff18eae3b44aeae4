//! Plan improvement after search: greedy action elimination. A step is dropped when the
//! plan without it (and without the later steps that then become inapplicable) still
//! reaches the goal. Shorter plans, same validity; the validator checks the result anyway.

use super::situation::{applicable, apply, at_goal, from_facts, words_for};
use crate::engine::task::{ActionId, GroundTask};

fn reaches_goal(task: &GroundTask, plan: &[ActionId], skip: &mut [bool]) -> bool {
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut next = Vec::with_capacity(words);
    for (i, &a) in plan.iter().enumerate() {
        if skip[i] {
            continue;
        }
        let act = &task.actions[a as usize];
        if !applicable(&s, act) {
            skip[i] = true;
            continue;
        }
        apply(task, &s, act, &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    at_goal(task, &s)
}

/// Removes redundant steps until none can be removed.
pub fn eliminate_redundant(task: &GroundTask, plan: &[ActionId]) -> Vec<ActionId> {
    let mut plan = plan.to_vec();
    loop {
        let mut changed = false;
        let mut i = 0;
        while i < plan.len() {
            let mut skip = vec![false; plan.len()];
            skip[i] = true;
            if reaches_goal(task, &plan, &mut skip) {
                plan = plan.iter().zip(&skip).filter(|(_, s)| !**s).map(|(a, _)| *a).collect();
                changed = true;
            } else {
                i += 1;
            }
        }
        if !changed {
            return plan;
        }
    }
}
