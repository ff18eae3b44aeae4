//! Anytime improvement of a found plan: weighted A* searches with falling weights, each
//! bounded by the cheapest plan found so far (LAMA's restarts), until a work budget is spent
//! or the last weight's search ends.
//!
//! The first plan comes from greedy search, which counts only the distance left; a weighted
//! A* also counts the cost so far (`f = g + w·h`), and with `w` falling towards 1 its plans
//! come close to the cheapest. Situations reached again more cheaply are reopened. A node
//! whose cost so far, plus the cheapest action when it is not a goal, reaches the bound
//! cannot lead to a cheaper plan and is pruned.

use super::ActivationIndex;
use super::closeness::{Closeness, INFINITE};
use super::situation::{SituationStore, apply, at_goal, from_facts, path_to, words_for};
use crate::engine::task::{ActionId, GroundTask};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The weights of the searches, in halves: 2, 1.5, 1. Greedy search found the first plan;
/// weights this low come to cheaper plans within milliseconds on small tasks.
const HALF_WEIGHTS: [u64; 3] = [4, 3, 2];

/// Rough bytes per node beyond its situation bits: the node record and open-list entries.
const NODE_BYTES: usize = 24 + 2 * 32;

/// What improvement came to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Improved {
    /// The cheapest plan known (the first one if none was cheaper).
    pub plan: Vec<ActionId>,
    pub cost: u64,
    /// How many times a cheaper plan was found.
    pub improvements: u32,
    pub expanded: u64,
    pub evaluated: u64,
}

/// Bounds of an improvement run.
pub struct Bounds<'a> {
    /// Work it may do, counted as the portfolio counts it (evaluations times the closeness's
    /// size): the same task improves the same way on every run.
    pub work: u64,
    /// When to stop in any case (a slow machine) and keep the best plan so far.
    pub until: Instant,
    pub cancel: Option<&'a AtomicBool>,
    /// Memory one search may hold.
    pub memory_bytes: usize,
}

impl Bounds<'_> {
    fn over(&self) -> bool {
        Instant::now() >= self.until || self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// The cost of `plan` in `task`.
pub fn cost_of(task: &GroundTask, plan: &[ActionId]) -> u64 {
    plan.iter().map(|&a| task.actions[a as usize].cost).sum()
}

/// Searches for plans cheaper than `plan` (a valid plan of `task`) within `bounds`.
pub fn improve(
    task: &GroundTask,
    index: &ActivationIndex,
    closeness: &mut Closeness,
    plan: Vec<ActionId>,
    bounds: &Bounds,
) -> Improved {
    let cost = cost_of(task, &plan);
    let mut best = Improved {
        plan,
        cost,
        improvements: 0,
        expanded: 0,
        evaluated: 0,
    };
    // The cheapest step any plan takes: a node not at the goal needs at least one more.
    let cheapest = task.actions.iter().map(|a| a.cost).min().unwrap_or(0);
    // Situations and their distances are kept from one search to the next: a restart
    // finds most of them again, and their estimates are the most of its work.
    let evaluations = bounds.work / closeness.size().max(1);
    let mut seen = Seen {
        store: SituationStore::new(words_for(task.facts.len())),
        h: vec![],
    };
    for &w in &HALF_WEIGHTS {
        let mut search = Weighted::new(task, index, w, cheapest, &mut seen);
        let end = search.run(closeness, &mut best, bounds, evaluations);
        best.expanded += search.expanded;
        best.evaluated += search.evaluated;
        if end == End::Stopped || best.cost == 0 {
            break;
        }
    }
    best
}

/// Situations met by the searches, with their distances to the goal.
struct Seen {
    store: SituationStore,
    h: Vec<u32>,
}

#[derive(Debug, PartialEq, Eq)]
enum End {
    /// The open list ran out under the bound.
    Exhausted,
    /// Time, cancel or memory.
    Stopped,
}

/// A situation's place in one search (`g == u64::MAX`: not reached by it yet).
#[derive(Clone)]
struct Node {
    parent: u32,
    action: ActionId,
    g: u64,
}

const UNREACHED: Node = Node {
    parent: u32::MAX,
    action: ActionId::MAX,
    g: u64::MAX,
};

/// An open-list entry: (f in halves, h, insertion order, node, its g when pushed).
type Open = (u64, u32, u64, u32, u64);

/// One weighted A* search.
struct Weighted<'t, 's> {
    task: &'t GroundTask,
    index: &'t ActivationIndex,
    half_weight: u64,
    cheapest: u64,
    seen: &'s mut Seen,
    /// By situation id.
    nodes: Vec<Node>,
    open: BinaryHeap<Reverse<Open>>,
    seq: u64,
    expanded: u64,
    evaluated: u64,
}

impl<'t, 's> Weighted<'t, 's> {
    fn new(
        task: &'t GroundTask,
        index: &'t ActivationIndex,
        half_weight: u64,
        cheapest: u64,
        seen: &'s mut Seen,
    ) -> Self {
        Weighted {
            task,
            index,
            half_weight,
            cheapest,
            seen,
            nodes: vec![],
            open: BinaryHeap::new(),
            seq: 0,
            expanded: 0,
            evaluated: 0,
        }
    }

    fn bytes(&self) -> usize {
        self.seen.store.bytes() + self.nodes.len() * NODE_BYTES
    }

    fn push(&mut self, id: u32) {
        let (g, h) = (self.nodes[id as usize].g, self.seen.h[id as usize]);
        let f = 2 * g + self.half_weight * u64::from(h);
        self.seq += 1;
        self.open.push(Reverse((f, h, self.seq, id, g)));
    }

    /// The id of situation `s` and its distance, estimated when it is new.
    fn meet(&mut self, closeness: &mut Closeness, s: &[u64], preferred: &mut Vec<ActionId>) -> (u32, u32) {
        let (id, fresh) = self.seen.store.insert(s);
        if fresh {
            self.seen.h.push(closeness.estimate(s, preferred));
            self.evaluated += 1;
        }
        if self.nodes.len() <= id as usize {
            self.nodes.resize(id as usize + 1, UNREACHED);
        }
        (id, self.seen.h[id as usize])
    }

    /// Whether a node at cost `g` can still lead to a plan cheaper than `bound`.
    fn promising(&self, g: u64, at_goal: bool, bound: u64) -> bool {
        g.saturating_add(if at_goal { 0 } else { self.cheapest }) < bound
    }

    /// Searches until the open list runs out under the bound, or until `evaluations` in all
    /// searches so far, the time or the memory are spent.
    fn run(&mut self, closeness: &mut Closeness, best: &mut Improved, bounds: &Bounds, evaluations: u64) -> End {
        let task = self.task;
        let start = from_facts(&task.init, words_for(task.facts.len()));
        let mut preferred = vec![];
        let (root, h0) = self.meet(closeness, &start, &mut preferred);
        if h0 == INFINITE {
            return End::Exhausted;
        }
        self.nodes[root as usize].g = 0;
        self.push(root);
        let (mut current, mut next, mut succ) = (start.clone(), Vec::with_capacity(start.len()), vec![]);
        while let Some(Reverse((_, _, _, id, g))) = self.open.pop() {
            if self.seen.h.len() as u64 >= evaluations || bounds.over() || self.bytes() > bounds.memory_bytes {
                return End::Stopped;
            }
            // Stale: the node was reached more cheaply since this entry was pushed.
            if g != self.nodes[id as usize].g {
                continue;
            }
            current.copy_from_slice(self.seen.store.get(id));
            let at_goal = at_goal(task, &current);
            if !self.promising(g, at_goal, best.cost) {
                continue;
            }
            if at_goal {
                best.plan = self.extract(id);
                best.cost = g;
                best.improvements += 1;
                continue;
            }
            self.expanded += 1;
            self.index.applicable(task, &current, &mut succ);
            for &a in &succ {
                let action = &task.actions[a as usize];
                let g2 = g + action.cost;
                // Not even a goal here would be cheaper.
                if g2 >= best.cost {
                    continue;
                }
                apply(task, &current, action, &mut next);
                let (nid, h) = self.meet(closeness, &next, &mut preferred);
                let n = &mut self.nodes[nid as usize];
                if h == INFINITE || g2 >= n.g {
                    continue;
                }
                *n = Node {
                    parent: id,
                    action: a,
                    g: g2,
                };
                self.push(nid);
            }
        }
        End::Exhausted
    }

    fn extract(&self, id: u32) -> Vec<ActionId> {
        path_to(id, |k| {
            let n = &self.nodes[k as usize];
            (n.parent != u32::MAX).then_some((n.parent, n.action))
        })
    }
}
