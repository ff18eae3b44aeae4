//! How close a predicted situation comes to the goal situation.
//!
//! Activity spreads from the situation's facts up through the conditions of action meanings
//! to their effects (ignoring deletes) until the goal's facts are reached; then it spreads
//! back down from the goal through the best supporting actions to the situation — a relaxed
//! regression on the significance network. The number of actions activated on the way back
//! (the FF relaxed plan) is the distance; those applicable now are "activated by the goal"
//! and preferred.

use super::situation::{Bits, has, true_facts};
use crate::engine::task::{ActionId, GroundTask};
use rustc_hash::FxHashMap;

pub const INFINITE: u32 = u32::MAX;
/// The `action` of a relaxed operator that is a derived predicate's rule.
const AXIOM: ActionId = ActionId::MAX;

/// One relaxed action: an action's conditions (plus, for a conditional effect, its own) and
/// the facts it adds.
#[derive(Clone)]
struct RelaxedOp {
    pre: (u32, u32),
    add: (u32, u32),
    action: ActionId,
}

#[derive(Clone)]
pub struct Closeness {
    ops: Vec<RelaxedOp>,
    pre: Vec<u32>,
    add: Vec<u32>,
    /// CSR op → the other actions it stands for (same conditions and adds).
    twin_start: Vec<u32>,
    twin: Vec<ActionId>,
    /// CSR fact → ops having it as a condition.
    uses_start: Vec<u32>,
    uses: Vec<u32>,
    no_pre: Vec<u32>,
    goal: Vec<u32>,
    goal_neg: Vec<u32>,
    // Scratch, reused by every evaluation.
    cost: Vec<u32>,
    supporter: Vec<u32>,
    /// Per relaxed action: (conditions not yet reached, the sum of their costs so far), side
    /// by side so that reaching a condition touches one cache line, not two.
    progress: Vec<(u32, u32)>,
    /// Bucket queue: facts by activation cost (costs are small integers).
    buckets: Vec<Vec<u32>>,
    /// `progress` at the start of an estimate: (number of conditions, 0).
    fresh: Vec<(u32, u32)>,
    is_goal: Vec<bool>,
    marked_op: Vec<u32>,
    marked_fact: Vec<u32>,
    epoch: u32,
    stack: Vec<u32>,
    pub calls: u64,
    /// How many actions of the last relaxed plan need each fact (for `disturbance`).
    rp_uses: Vec<u32>,
    rp_touched: Vec<u32>,
    /// The additive activation cost of the goal from the last estimate (tie-breaker).
    pub last_additive: u32,
}

impl Closeness {
    pub fn new(task: &GroundTask) -> Self {
        Self::for_goal(task, &task.goal, &task.goal_neg)
    }

    /// Closeness to another goal than the task's (a step of the goal agenda).
    pub fn for_goal(task: &GroundTask, goal: &[u32], goal_neg: &[u32]) -> Self {
        let mut ops = vec![];
        let (mut pre, mut add) = (vec![], vec![]);
        // Actions that differ only in what the relaxation ignores (static parameters, deletes)
        // are one relaxed action: a task of 300,000 ground actions over 236 facts has far
        // fewer distinct ones, and each estimate walks them all. The others are kept beside
        // it, to be preferred with it.
        let mut seen: FxHashMap<(Vec<u32>, Vec<u32>), u32> = FxHashMap::default();
        let mut twins: Vec<(u32, ActionId)> = vec![];
        let mut push = |p: &mut dyn Iterator<Item = u32>, e: &[u32], action: ActionId, ops: &mut Vec<RelaxedOp>| {
            if e.is_empty() {
                return;
            }
            let mut ps_v: Vec<u32> = p.collect();
            ps_v.sort_unstable();
            ps_v.dedup();
            let mut es_v = e.to_vec();
            es_v.sort_unstable();
            es_v.dedup();
            let key = (ps_v, es_v);
            if let Some(&k) = seen.get(&key) {
                if action != AXIOM && ops[k as usize].action != action {
                    twins.push((k, action));
                }
                return;
            }
            let ps = pre.len() as u32;
            pre.extend_from_slice(&key.0);
            let as_ = add.len() as u32;
            add.extend_from_slice(&key.1);
            seen.insert(key, ops.len() as u32);
            ops.push(RelaxedOp {
                pre: (ps, pre.len() as u32),
                add: (as_, add.len() as u32),
                action,
            });
        };
        // A derived fact's rule is a relaxed action of no cost (`AXIOM`): it takes no step.
        for (head, pre, _) in task.axioms.rules() {
            push(&mut pre.into_iter(), &[head], AXIOM, &mut ops);
        }
        for (i, a) in task.actions.iter().enumerate() {
            push(&mut a.pre.iter().copied(), &a.add, i as ActionId, &mut ops);
            for c in &a.cond {
                push(
                    &mut a.pre.iter().chain(&c.pre).copied(),
                    &c.add,
                    i as ActionId,
                    &mut ops,
                );
            }
        }
        drop(seen);
        // CSR op → its twins.
        twins.sort_unstable();
        twins.dedup();
        let mut twin_start = vec![0u32; ops.len() + 1];
        for &(k, _) in &twins {
            twin_start[k as usize + 1] += 1;
        }
        for i in 1..twin_start.len() {
            twin_start[i] += twin_start[i - 1];
        }
        let twin: Vec<ActionId> = twins.iter().map(|&(_, a)| a).collect();
        let nf = task.facts.len();
        let mut count = vec![0u32; nf + 1];
        let mut no_pre = vec![];
        for (k, op) in ops.iter().enumerate() {
            if op.pre.0 == op.pre.1 {
                no_pre.push(k as u32);
            }
            for &f in &pre[op.pre.0 as usize..op.pre.1 as usize] {
                count[f as usize + 1] += 1;
            }
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let uses_start = count.clone();
        let mut fill = count;
        let mut uses = vec![0; pre.len()];
        for (k, op) in ops.iter().enumerate() {
            for &f in &pre[op.pre.0 as usize..op.pre.1 as usize] {
                uses[fill[f as usize] as usize] = k as u32;
                fill[f as usize] += 1;
            }
        }
        let nops = ops.len();
        let fresh: Vec<(u32, u32)> = ops.iter().map(|o| (o.pre.1 - o.pre.0, 0)).collect();
        let mut is_goal = vec![false; nf];
        for &g in goal {
            is_goal[g as usize] = true;
        }
        let mut c = Closeness {
            ops,
            pre,
            add,
            twin_start,
            twin,
            uses_start,
            uses,
            no_pre,
            goal: goal.to_vec(),
            goal_neg: goal_neg.to_vec(),
            cost: vec![INFINITE; nf],
            supporter: vec![u32::MAX; nf],
            progress: vec![(0, 0); nops],
            buckets: vec![],
            rp_uses: vec![0; nf],
            rp_touched: vec![],
            fresh: vec![],
            is_goal: vec![],
            marked_op: vec![0; nops],
            marked_fact: vec![0; nf],
            epoch: 0,
            stack: vec![],
            calls: 0,
            last_additive: 0,
        };
        c.fresh = fresh;
        c.is_goal = is_goal;
        c
    }

    /// How many relaxed actions there are (ids `0..ops()`).
    pub(super) fn ops(&self) -> usize {
        self.ops.len()
    }

    /// Relaxed action `k`'s conditions.
    pub(super) fn op_pre(&self, k: usize) -> &[u32] {
        let (a, b) = self.ops[k].pre;
        &self.pre[a as usize..b as usize]
    }

    /// The facts relaxed action `k` adds.
    pub(super) fn op_add(&self, k: usize) -> &[u32] {
        let (a, b) = self.ops[k].add;
        &self.add[a as usize..b as usize]
    }

    /// The relaxed actions having fact `f` as a condition.
    pub(super) fn op_uses(&self, f: u32) -> &[u32] {
        let (a, b) = (self.uses_start[f as usize], self.uses_start[f as usize + 1]);
        &self.uses[a as usize..b as usize]
    }

    /// The relaxed actions without conditions.
    pub(super) fn ops_without_pre(&self) -> &[u32] {
        &self.no_pre
    }

    /// How much one estimate walks at most: relaxed actions, their conditions and effects.
    /// The cost of an evaluation grows with it (from microseconds to milliseconds).
    pub fn size(&self) -> u64 {
        (self.ops.len() + self.pre.len() + self.add.len()) as u64
    }

    /// How much `a` disturbs the goal-directed activity of the last estimate: the number of
    /// other relaxed-plan actions whose conditions it deletes. Used to order equally close
    /// candidates ("do not take away what the rest of the plan still needs").
    pub fn disturbance(&self, a: &crate::engine::task::GroundAction) -> u32 {
        a.del
            .iter()
            .map(|&f| {
                let u = self.rp_uses[f as usize];
                if u > 0 && a.pre.binary_search(&f).is_ok() {
                    u - 1
                } else {
                    u
                }
            })
            .sum()
    }

    #[inline]
    fn push(&mut self, c: u32, f: u32) {
        let c = c as usize;
        if c >= self.buckets.len() {
            self.buckets.resize_with(c + 1, Vec::new);
        }
        self.buckets[c].push(f);
    }

    /// Distance from `s` to the goal (INFINITE if the goal is unreachable even ignoring
    /// deletes); the goal-activated actions applicable in `s` are appended to `preferred`.
    pub fn estimate(&mut self, s: &Bits, preferred: &mut Vec<ActionId>) -> u32 {
        self.calls += 1;
        preferred.clear();
        self.cost.fill(INFINITE);
        self.progress.copy_from_slice(&self.fresh);
        for b in &mut self.buckets {
            b.clear();
        }
        for f in true_facts(s) {
            if (f as usize) < self.cost.len() {
                self.cost[f as usize] = 0;
                self.push(0, f);
            }
        }
        for i in 0..self.no_pre.len() {
            let k = self.no_pre[i];
            self.fire(k, 0);
        }
        let mut goals_left = self.goal.iter().filter(|&&g| !has(s, g)).count();
        let mut c = 0usize;
        'outer: while c < self.buckets.len() {
            let mut i = 0;
            while i < self.buckets[c].len() {
                let f = self.buckets[c][i];
                i += 1;
                if c as u32 > self.cost[f as usize] {
                    continue;
                }
                // A goal fact reached counts once: at cost 0 only when a derived predicate's
                // rule (no cost) reached it, not when it holds already.
                if self.is_goal[f as usize] && (c > 0 || !has(s, f)) {
                    goals_left -= 1;
                    if goals_left == 0 {
                        break 'outer;
                    }
                }
                let (a, b) = (
                    self.uses_start[f as usize] as usize,
                    self.uses_start[f as usize + 1] as usize,
                );
                for j in a..b {
                    let k = self.uses[j] as usize;
                    let p = &mut self.progress[k];
                    p.1 = p.1.saturating_add(c as u32);
                    p.0 -= 1;
                    if p.0 == 0 {
                        let oc = p.1;
                        self.fire(k as u32, oc);
                    }
                }
            }
            c += 1;
        }
        if goals_left > 0 {
            return INFINITE;
        }
        self.last_additive = self
            .goal
            .iter()
            .fold(0u32, |acc, &g| acc.saturating_add(self.cost[g as usize]));
        // Spread back down from the goal through the best supporters.
        for &f in &self.rp_touched {
            self.rp_uses[f as usize] = 0;
        }
        self.rp_touched.clear();
        self.epoch += 1;
        let epoch = self.epoch;
        let mut h = 0u32;
        self.stack.clear();
        for &g in &self.goal {
            if self.cost[g as usize] > 0 && self.marked_fact[g as usize] != epoch {
                self.marked_fact[g as usize] = epoch;
                self.stack.push(g);
            }
        }
        while let Some(f) = self.stack.pop() {
            let k = self.supporter[f as usize] as usize;
            if self.marked_op[k] == epoch {
                continue;
            }
            self.marked_op[k] = epoch;
            let op = &self.ops[k];
            let axiom = op.action == AXIOM;
            if !axiom {
                h += 1;
            }
            let mut all_true = true;
            for &p in &self.pre[op.pre.0 as usize..op.pre.1 as usize] {
                if self.rp_uses[p as usize] == 0 {
                    self.rp_touched.push(p);
                }
                self.rp_uses[p as usize] += 1;
                if self.cost[p as usize] > 0 {
                    all_true = false;
                    if self.marked_fact[p as usize] != epoch {
                        self.marked_fact[p as usize] = epoch;
                        self.stack.push(p);
                    }
                }
            }
            if all_true && !axiom {
                preferred.push(op.action);
                let (a, b) = (self.twin_start[k] as usize, self.twin_start[k + 1] as usize);
                preferred.extend_from_slice(&self.twin[a..b]);
            }
        }
        preferred.sort_unstable();
        preferred.dedup();
        // Goal facts that must become false are not seen by the relaxation: count them.
        h + self.goal_neg.iter().filter(|&&g| has(s, g)).count() as u32
    }

    #[inline]
    fn fire(&mut self, k: u32, pre_cost: u32) {
        let op = &self.ops[k as usize];
        let c = pre_cost.saturating_add(u32::from(op.action != AXIOM));
        for i in op.add.0..op.add.1 {
            let e = self.add[i as usize] as usize;
            if c < self.cost[e] {
                self.cost[e] = c;
                self.supporter[e] = k;
                self.push(c, e as u32);
            }
        }
    }
}
