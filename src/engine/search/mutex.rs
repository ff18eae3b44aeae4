//! Pairs of facts that can never hold together (h² mutexes, Bonet & Geffner): the pairs not
//! reached by a fixpoint over actions that tracks which facts can coexist. Used by the goal
//! agenda to know what is false whenever a goal fact holds.

use crate::engine::task::{FactId, GroundTask};

/// Above this many facts the quadratic table is not built.
pub const MAX_FACTS: usize = 3000;
/// Above this much work a fixpoint round (actions × facts) the table is not built either: it
/// would cost more than the search it is meant to guide.
pub const MAX_ROUND_WORK: usize = 50_000_000;

pub struct Mutexes {
    n: usize,
    /// `reach[p * n + q]`: p and q can hold together (p == q: p can hold).
    reach: Vec<bool>,
}

impl Mutexes {
    /// The table, or `None` when the task is too large for it, has conditional effects, or
    /// `stop` says the time for it is over (it is read once an action).
    pub fn compute(task: &GroundTask, stop: &dyn Fn() -> bool) -> Option<Self> {
        let n = task.facts.len();
        if n > MAX_FACTS
            || n.saturating_mul(task.actions.len()) > MAX_ROUND_WORK
            || task.actions.iter().any(|a| !a.cond.is_empty())
            || !task.axioms.is_empty()
        {
            // Derived facts change without an action adding them: the fixpoint over
            // actions would call them unreachable.
            return None;
        }
        let mut m = Mutexes {
            n,
            reach: vec![false; n * n],
        };
        for &p in &task.init {
            for &q in &task.init {
                m.reach[p as usize * n + q as usize] = true;
            }
        }
        let mut applied = vec![false; task.actions.len()];
        loop {
            let mut changed = false;
            for (ai, a) in task.actions.iter().enumerate() {
                if stop() {
                    return None;
                }
                let ok = a.pre.iter().all(|&p| a.pre.iter().all(|&q| m.can(p, q)));
                if !ok {
                    continue;
                }
                if !applied[ai] {
                    applied[ai] = true;
                    for &p in &a.add {
                        for &q in &a.add {
                            changed |= m.set(p, q);
                        }
                    }
                }
                // A fact r that can hold with all conditions and is not deleted survives
                // the action, so it can hold with each added fact.
                for r in 0..n as FactId {
                    if !m.can(r, r) || a.del.binary_search(&r).is_ok() || a.add.binary_search(&r).is_ok() {
                        continue;
                    }
                    if a.pre.iter().all(|&p| m.can(r, p)) {
                        for &p in &a.add {
                            changed |= m.set(p, r);
                        }
                    }
                }
            }
            if !changed {
                return Some(m);
            }
        }
    }

    #[inline]
    pub fn can(&self, p: FactId, q: FactId) -> bool {
        self.reach[p as usize * self.n + q as usize]
    }

    fn set(&mut self, p: FactId, q: FactId) -> bool {
        let (i, j) = (p as usize * self.n + q as usize, q as usize * self.n + p as usize);
        if self.reach[i] {
            return false;
        }
        self.reach[i] = true;
        self.reach[j] = true;
        true
    }
}
