//! Plan-neighbourhood graph search (Nakhost and Müller, ICAPS 2010): shortcuts near a found
//! plan. A breadth-first search grows from every situation the plan passes through at once,
//! up to a bound on the situations kept; the cheapest path from the start to a goal in the
//! graph it met is a valid plan, never dearer than the one it grew from (which is in the
//! graph). A cheaper one becomes the plan the next graph grows around; otherwise the bound
//! doubles. No closeness is estimated, so a situation costs a successor's making and a hash:
//! far cheaper than weighted A*'s evaluations, and detours of a few steps (a block stacked
//! and taken off again) are exactly what it finds.
//!
//! When a graph holds every situation reachable from the start, its cheapest plan is the
//! cheapest there is, and the search ends.

use super::ActivationIndex;
use super::best_first::SUCCESSOR_WORK;
use super::situation::{SituationStore, apply, at_goal, from_facts, path_to, words_for};
use crate::engine::task::{ActionId, GroundTask};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Bounds of an improvement run.
pub struct Bounds<'a> {
    /// Work it may do, counted as the portfolio counts it (a unit is a few nanoseconds): the
    /// same task improves the same way on every run.
    pub work: u64,
    /// When to stop in any case (a slow machine) and keep the best plan so far.
    pub until: Instant,
    pub cancel: Option<&'a AtomicBool>,
    /// Memory the graph may hold.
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

/// Bytes an edge of the graph takes (to, action), and a situation beside its bits (its
/// edges' place, its place in the breadth-first queue and in the cheapest-path search).
const EDGE_BYTES: usize = 8;
const NODE_BYTES: usize = 8 + 4 + 24;

/// The first graph's bound on situations, per step of the plan: enough for every
/// situation one or two steps off a short plan's path.
const FIRST_BOUND_PER_STEP: usize = 16;

/// What the search came to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shortened {
    /// The cheapest plan found (the given one when none was cheaper).
    pub plan: Vec<ActionId>,
    pub cost: u64,
    /// How many times a cheaper plan was found.
    pub improvements: u32,
    /// Situations expanded over all graphs.
    pub expanded: u64,
    /// Work done, in the portfolio's units.
    pub work: u64,
    /// Whether the last graph held every reachable situation: the plan is a cheapest one.
    pub optimal: bool,
}

/// Looks for plans cheaper than `plan` (a valid plan of `task`) in ever larger
/// neighbourhoods of it, within `bounds`.
pub fn shorten(task: &GroundTask, index: &ActivationIndex, plan: Vec<ActionId>, bounds: &Bounds) -> Shortened {
    let cost = cost_of(task, &plan);
    let mut best = Shortened {
        plan,
        cost,
        improvements: 0,
        expanded: 0,
        work: 0,
        optimal: false,
    };
    let mut bound = FIRST_BOUND_PER_STEP * (best.plan.len() + 1);
    let mut graph = Graph::new(task, index);
    graph.around(&best.plan);
    loop {
        let end = graph.grow(bound, bounds, &mut best.work);
        match graph.cheapest(&mut best.work) {
            Some((plan, cost)) if (cost, plan.len()) < (best.cost, best.plan.len()) => {
                best.plan = plan;
                best.cost = cost;
                best.improvements += 1;
                if end == Grown::Complete {
                    // The whole space is in the graph: nothing is cheaper than its cheapest.
                    best.optimal = true;
                    break;
                }
                // The next graph grows around the new plan, from its own situations.
                graph.around(&best.plan);
            }
            _ if end == Grown::Complete => {
                best.optimal = true;
                break;
            }
            // The same graph grows on: what it holds is still the neighbourhood's core.
            _ => bound = bound.saturating_mul(2),
        }
        if end == Grown::Stopped || best.cost == 0 {
            break;
        }
    }
    best.expanded = graph.expanded;
    best
}

#[derive(Debug, PartialEq, Eq)]
enum Grown {
    /// The bound on situations was reached.
    Bounded,
    /// Every situation reachable from the start is in the graph.
    Complete,
    /// Work, time, cancel or memory ran out.
    Stopped,
}

/// The situations met around one plan, and the actions between them.
struct Graph<'t> {
    task: &'t GroundTask,
    index: &'t ActivationIndex,
    store: SituationStore,
    /// (to, action): each expanded situation's successors side by side, after the plan's
    /// own steps (one a situation it passes through).
    edges: Vec<(u32, ActionId)>,
    /// By situation: where its edges start in `edges`, and how many.
    out: Vec<(u32, u32)>,
    /// Situations still to expand, breadth first (the plan's own first).
    queue: VecDeque<u32>,
    /// All actions cost the same: the cheapest path is the shortest, found breadth first.
    uniform: bool,
    /// Edges when the cheapest path was last sought (none new: the same answer).
    searched: usize,
    expanded: u64,
    /// The cheapest-path search's (cost, steps) and (parent, action) by situation, kept
    /// from one search to the next for their memory.
    dist: Vec<(u64, u32)>,
    parent: Vec<(u32, ActionId)>,
}

impl<'t> Graph<'t> {
    fn new(task: &'t GroundTask, index: &'t ActivationIndex) -> Self {
        let cost = task.actions.first().map(|a| a.cost);
        Graph {
            task,
            index,
            store: SituationStore::new(words_for(task.facts.len())),
            edges: vec![],
            out: vec![],
            queue: VecDeque::new(),
            uniform: task.actions.iter().all(|a| Some(a.cost) == cost),
            searched: 0,
            expanded: 0,
            dist: vec![],
            parent: vec![],
        }
    }

    /// Starts over from the situations `plan` passes through, the start first (id 0), with
    /// the plan's steps as the first edges; the memory of the last graph is kept for this one.
    fn around(&mut self, plan: &[ActionId]) {
        let task = self.task;
        self.store.clear();
        self.edges.clear();
        self.out.clear();
        self.queue.clear();
        self.searched = 0;
        let mut s = from_facts(&task.init, words_for(task.facts.len()));
        let mut next = Vec::with_capacity(s.len());
        let (mut at, _) = self.store.insert(&s);
        self.queue.push_back(at);
        self.out.push((0, 0));
        for &a in plan {
            apply(task, &s, &task.actions[a as usize], &mut next);
            std::mem::swap(&mut s, &mut next);
            let (id, fresh) = self.store.insert(&s);
            if fresh {
                self.queue.push_back(id);
                self.out.push((0, 0));
            }
            // A plan that passes a situation twice leaves it by its last step from there.
            self.out[at as usize] = (self.edges.len() as u32, 1);
            self.edges.push((id, a));
            at = id;
        }
    }

    fn bytes(&self) -> usize {
        self.store.bytes() + self.out.capacity() * NODE_BYTES + self.edges.capacity() * EDGE_BYTES
    }

    /// Work the cheapest-path search over the graph as it is would take, per edge: a third
    /// of a successor's making breadth first (blocks), and a heap operation's worth more in
    /// Dijkstra's order (parcprinter), measured.
    fn search_work(&self) -> u64 {
        let e = self.edges.len() as u64;
        let per_edge = if self.uniform {
            SUCCESSOR_WORK / 3
        } else {
            SUCCESSOR_WORK / 3 + 4 * u64::from(e.max(2).ilog2())
        };
        per_edge * e
    }

    /// Expands breadth first until `bound` situations are known, the queue is empty, or the
    /// budget (`work` counts what has been done, over all graphs) would be spent by the
    /// cheapest-path search that follows.
    fn grow(&mut self, bound: usize, bounds: &Bounds, work: &mut u64) -> Grown {
        let task = self.task;
        let (mut current, mut next, mut succ) = (vec![], vec![], vec![]);
        let words = words_for(task.facts.len()) as u64;
        while let Some(&id) = self.queue.front() {
            if *work + self.search_work() >= bounds.work || bounds.over() || self.bytes() > bounds.memory_bytes {
                return Grown::Stopped;
            }
            self.queue.pop_front();
            current.clear();
            current.extend_from_slice(self.store.get(id));
            self.expanded += 1;
            let checked = self.index.applicable(task, &current, &mut succ);
            // A successor is made, hashed and compared word by word.
            *work += checked as u64 + (SUCCESSOR_WORK + words) * succ.len() as u64;
            self.out[id as usize] = (self.edges.len() as u32, succ.len() as u32);
            for &a in &succ {
                apply(task, &current, &task.actions[a as usize], &mut next);
                let (to, fresh) = self.store.insert(&next);
                self.edges.push((to, a));
                if fresh {
                    self.queue.push_back(to);
                    self.out.push((0, 0));
                }
            }
            if self.store.len() >= bound {
                return Grown::Bounded;
            }
        }
        Grown::Complete
    }

    /// The cheapest path from the start to a goal situation (fewest steps among equally
    /// cheap ones) and its cost, unless the graph has not grown since the last search;
    /// `None` also if the plan the graph grew from (whose steps are its first edges) was
    /// no plan.
    fn cheapest(&mut self, work: &mut u64) -> Option<(Vec<ActionId>, u64)> {
        if self.edges.len() == self.searched {
            return None;
        }
        self.searched = self.edges.len();
        *work += self.search_work();
        let n = self.store.len();
        let (mut dist, mut parent) = (std::mem::take(&mut self.dist), std::mem::take(&mut self.parent));
        dist.clear();
        dist.resize(n, (u64::MAX, u32::MAX));
        parent.clear();
        parent.resize(n, (u32::MAX, ActionId::MAX));
        dist[0] = (0, 0);
        let found = self.cheapest_in(&mut dist, &mut parent);
        (self.dist, self.parent) = (dist, parent);
        found
    }

    fn cheapest_in(&self, dist: &mut [(u64, u32)], parent: &mut [(u32, ActionId)]) -> Option<(Vec<ActionId>, u64)> {
        // Breadth first when every step costs the same, else Dijkstra's order.
        let mut fifo = VecDeque::from([0u32]);
        let mut heap = BinaryHeap::new();
        if !self.uniform {
            heap.push(Reverse((0u64, 0u32, 0u32)));
            fifo.clear();
        }
        loop {
            let id = if self.uniform {
                fifo.pop_front()?
            } else {
                let Reverse((c, len, id)) = heap.pop()?;
                if (c, len) != dist[id as usize] {
                    continue;
                }
                id
            };
            let (c, len) = dist[id as usize];
            if at_goal(self.task, self.store.get(id)) {
                let plan = path_to(id, |k| {
                    let (p, a) = parent[k as usize];
                    (p != u32::MAX).then_some((p, a))
                });
                return Some((plan, c));
            }
            let (lo, k) = self.out[id as usize];
            for &(to, a) in &self.edges[lo as usize..(lo + k) as usize] {
                let d = (c + self.task.actions[a as usize].cost, len + 1);
                if d < dist[to as usize] {
                    dist[to as usize] = d;
                    parent[to as usize] = (id, a);
                    if self.uniform {
                        fifo.push_back(to);
                    } else {
                        heap.push(Reverse((d.0, d.1, to)));
                    }
                }
            }
        }
    }
}
