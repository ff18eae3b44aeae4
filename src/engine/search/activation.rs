//! Spreading activity upward from a situation to the action meanings whose conditions it
//! satisfies: each action is indexed under one of its conditions (its trigger), so only
//! actions triggered by a true fact of the situation are checked.

use super::situation::{Bits, applicable, true_facts};
use crate::engine::task::{ActionId, GroundTask};

pub struct ActivationIndex {
    /// CSR: actions triggered by each fact.
    start: Vec<u32>,
    actions: Vec<ActionId>,
    /// Actions without positive conditions: activated by every situation.
    always: Vec<ActionId>,
}

impl ActivationIndex {
    pub fn new(task: &GroundTask) -> Self {
        // Trigger on the condition shared by the fewest actions, so lists stay short.
        let mut uses = vec![0u32; task.facts.len()];
        for a in &task.actions {
            for &f in &a.pre {
                uses[f as usize] += 1;
            }
        }
        let mut count = vec![0u32; task.facts.len() + 1];
        let mut trigger = vec![u32::MAX; task.actions.len()];
        let mut always = vec![];
        for (i, a) in task.actions.iter().enumerate() {
            match a.pre.iter().min_by_key(|&&f| (uses[f as usize], f)) {
                Some(&f) => {
                    trigger[i] = f;
                    count[f as usize + 1] += 1;
                }
                None => always.push(i as ActionId),
            }
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let start = count.clone();
        let mut fill = count;
        let mut actions = vec![0; task.actions.len() - always.len()];
        for (i, &t) in trigger.iter().enumerate() {
            if t != u32::MAX {
                actions[fill[t as usize] as usize] = i as ActionId;
                fill[t as usize] += 1;
            }
        }
        ActivationIndex { start, actions, always }
    }

    /// Appends the actions applicable in `s` to `out`, in ascending id order (deterministic);
    /// returns how many candidates were checked (the work it took).
    pub fn applicable(&self, task: &GroundTask, s: &Bits, out: &mut Vec<ActionId>) -> usize {
        out.clear();
        let mut checked = self.always.len();
        for f in true_facts(s) {
            let (a, b) = (self.start[f as usize] as usize, self.start[f as usize + 1] as usize);
            checked += b - a;
            for &act in &self.actions[a..b] {
                if applicable(s, &task.actions[act as usize]) {
                    out.push(act);
                }
            }
        }
        for &act in &self.always {
            if applicable(s, &task.actions[act as usize]) {
                out.push(act);
            }
        }
        out.sort_unstable();
        checked
    }
}
