//! Plan synthesis: HierMAP's loop made complete and systematic.
//!
//! From the current situation, activity spreads up to the action meanings it enables
//! ([`ActivationIndex`]); each predicts a next situation; each next situation is ranked by
//! its [`Closeness`] to the goal; the closest is expanded next. Unlike the prototype's greedy
//! depth-first descent this keeps an open list (two: all candidates, and those activated by
//! the goal), never revisits a situation, breaks ties by insertion order (deterministic), and
//! stops at a time limit, a node limit or a cancel flag.

pub mod activation;
pub mod climb;
pub mod closeness;
pub mod explore;
pub mod improve;
pub mod situation;

pub use activation::ActivationIndex;
pub use closeness::Closeness;

use crate::engine::task::{ActionId, GroundTask};
use closeness::INFINITE;
use situation::{apply, from_facts, has, words_for, SituationStore};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How the best-first search orders its candidates. The defaults were chosen by measuring
/// every benchmark set (see the engine issue's notes); each switch is a known technique.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Strategy {
    /// Deferred evaluation: a situation's distance is computed when it is expanded, its
    /// successors wait with their parent's distance (fewer evaluations, as in LAMA).
    pub lazy: bool,
    /// Mix in type-based exploration picks (every third expansion).
    pub explore: bool,
    /// Among equally close candidates, prefer the newest (depth-first on plateaus).
    pub newest_first: bool,
    /// Among equally close candidates, prefer the one that disturbs the relaxed plan least.
    pub disturbance: bool,
    /// Try the paper's hill-climbing loop first, the complete search if it gets stuck.
    pub climb_first: bool,
}

impl Default for Strategy {
    fn default() -> Self {
        Strategy { lazy: true, explore: true, newest_first: true, disturbance: true, climb_first: false }
    }
}

/// Bounds and hooks of one search.
pub struct Limits<'a> {
    pub strategy: Strategy,
    pub time: Option<Duration>,
    pub nodes: Option<u64>,
    pub cancel: Option<&'a AtomicBool>,
    /// Called every `progress_every` expansions (for live views).
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    pub progress_every: u64,
}

impl Default for Limits<'_> {
    fn default() -> Self {
        Limits { strategy: Strategy::default(), time: None, nodes: None, cancel: None, progress: None, progress_every: 1000 }
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    pub expanded: u64,
    pub generated: u64,
    pub best_distance: u32,
    pub elapsed_ms: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Solved,
    Unsolvable,
    Timeout,
    NodeLimit,
    Cancelled,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Stats {
    pub expanded: u64,
    pub generated: u64,
    pub evaluated: u64,
    pub heuristic_calls: u64,
    pub search_ms: f64,
    pub store_bytes: usize,
}

#[derive(Clone, Debug)]
pub struct Outcome {
    pub status: Status,
    pub plan: Vec<ActionId>,
    pub stats: Stats,
}

struct Node {
    parent: u32,
    action: ActionId,
    g: u32,
}

/// How often (in expansions) the clock and the cancel flag are read.
const CHECK_EVERY: u64 = 64;
/// Expansions the goal-activated list gets first after each improvement (as in FD's boost).
const PREFERRED_BOOST: i64 = 1000;

/// Finds a plan from the task's start situation to its goal.
pub fn synthesize(task: &GroundTask, mut limits: Limits) -> Outcome {
    let cfg = limits.strategy;
    let lazy = cfg.lazy;
    let t0 = Instant::now();
    let mut stats = Stats::default();
    let deadline = limits.time.map(|d| t0 + d);
    if task.trivially_unsolvable {
        return Outcome { status: Status::Unsolvable, plan: vec![], stats };
    }
    let words = words_for(task.facts.len());
    let index = ActivationIndex::new(task);
    let mut closeness = Closeness::new(task);
    let mut store = SituationStore::new(words);
    let mut nodes: Vec<Node> = vec![];
    let mut preferred = vec![];
    let is_goal = |s: &[u64]| task.goal.iter().all(|&f| has(s, f)) && task.goal_neg.iter().all(|&f| !has(s, f));

    let start = from_facts(&task.init, words);
    let (root, _) = store.insert(&start);
    nodes.push(Node { parent: u32::MAX, action: u32::MAX, g: 0 });
    let h0 = closeness.estimate(&start, &mut preferred);
    stats.evaluated += 1;
    let finish = |status, plan, mut stats: Stats, c: &Closeness, store: &SituationStore| {
        stats.heuristic_calls = c.calls;
        stats.search_ms = t0.elapsed().as_secs_f64() * 1000.0;
        stats.store_bytes = store.bytes();
        Outcome { status, plan, stats }
    };
    if is_goal(&start) {
        return finish(Status::Solved, vec![], stats, &closeness, &store);
    }
    if h0 == INFINITE {
        return finish(Status::Unsolvable, vec![], stats, &closeness, &store);
    }
    if cfg.climb_first {
        match climb::climb(task, &index, &mut closeness, &limits, deadline, &mut stats) {
            climb::Climb::Solved(plan) => return finish(Status::Solved, plan, stats, &closeness, &store),
            climb::Climb::Stopped => {
                let timed_out = deadline.is_some_and(|d| Instant::now() >= d);
                let st = if timed_out { Status::Timeout } else if limits.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) { Status::Cancelled } else { Status::NodeLimit };
                return finish(st, vec![], stats, &closeness, &store);
            }
            climb::Climb::Stuck => {}
        }
    }
    // Two open lists keyed by (distance, insertion order).
    let mut open_all: BinaryHeap<Reverse<(u32, u32, u64, u32)>> = BinaryHeap::new();
    let mut open_pref: BinaryHeap<Reverse<(u32, u32, u64, u32)>> = BinaryHeap::new();
    let mut seq = 0u64;
    open_all.push(Reverse((h0, closeness.last_additive, seq, root)));
    open_pref.push(Reverse((h0, closeness.last_additive, seq, root)));
    let mut expanded_flag: Vec<bool> = vec![false];
    let mut best = h0;
    let mut boost: i64 = 0;
    let mut turn = 0u64;
    let explore_on = cfg.explore;
    let mut explore = explore::TypeBuckets::new(task.facts.len() as u64 * 31 + task.actions.len() as u64);
    let mut succ = vec![];
    let mut scratch_pref = vec![];
    let mut next = Vec::with_capacity(words);
    let mut current = vec![0u64; words];

    loop {
        if stats.expanded % CHECK_EVERY == 0 {
            if limits.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                return finish(Status::Cancelled, vec![], stats, &closeness, &store);
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return finish(Status::Timeout, vec![], stats, &closeness, &store);
            }
        }
        if limits.nodes.is_some_and(|n| stats.expanded >= n) {
            return finish(Status::NodeLimit, vec![], stats, &closeness, &store);
        }
        // Alternate between the lists, favouring the goal-activated one while boosted.
        // Every third pick explores a random (distance, depth) group instead.
        let explore_now = explore_on && turn % 3 == 2 && !explore.is_empty();
        let use_pref = !open_pref.is_empty() && (boost > 0 || turn % 2 == 1 || open_all.is_empty());
        turn += 1;
        let popped = if explore_now {
            explore.pop()
        } else if use_pref {
            boost -= 1;
            open_pref.pop().map(|Reverse(e)| e.3)
        } else {
            open_all.pop().map(|Reverse(e)| e.3)
        };
        let Some(id) = popped else {
            if open_all.is_empty() && open_pref.is_empty() && explore.is_empty() {
                return finish(Status::Unsolvable, vec![], stats, &closeness, &store);
            }
            continue;
        };
        if expanded_flag[id as usize] {
            continue;
        }
        expanded_flag[id as usize] = true;
        stats.expanded += 1;
        if let Some(p) = limits.progress.as_mut() {
            if stats.expanded % limits.progress_every.max(1) == 0 {
                p(&Progress {
                    expanded: stats.expanded,
                    generated: stats.generated,
                    best_distance: best,
                    elapsed_ms: t0.elapsed().as_secs_f64() * 1000.0,
                });
            }
        }
        current.copy_from_slice(store.get(id));
        // Evaluate the situation: its distance and the actions activated by the goal.
        let h_here = closeness.estimate(&current, &mut preferred);
        if lazy {
            stats.evaluated += 1;
            if h_here == INFINITE {
                continue;
            }
            if h_here < best {
                best = h_here;
                boost += PREFERRED_BOOST;
            }
        }
        index.applicable(task, &current, &mut succ);
        let g = nodes[id as usize].g + 1;
        for &a in &succ {
            apply(&current, &task.actions[a as usize], &mut next);
            let (nid, fresh) = store.insert(&next);
            if !fresh {
                continue;
            }
            stats.generated += 1;
            nodes.push(Node { parent: id, action: a, g });
            expanded_flag.push(false);
            if is_goal(&next) {
                return finish(Status::Solved, extract(&nodes, nid), stats, &closeness, &store);
            }
            let is_pref = preferred.binary_search(&a).is_ok();
            let (h, tie) = if lazy {
                let disturbance = if cfg.disturbance { closeness.disturbance(&task.actions[a as usize]).min(0xffff) } else { 0 };
                (h_here, (u32::from(!is_pref) << 16) | disturbance)
            } else {
                let h = closeness.estimate(&next, &mut scratch_pref);
                stats.evaluated += 1;
                if h == INFINITE {
                    continue;
                }
                if h < best {
                    best = h;
                    boost += PREFERRED_BOOST;
                }
                (h, closeness.last_additive)
            };
            seq += 1;
            let order = if cfg.newest_first { u64::MAX - seq } else { seq };
            open_all.push(Reverse((h, tie, order, nid)));
            if explore_on {
                explore.push(h, g, nid);
            }
            if is_pref {
                open_pref.push(Reverse((h, tie, order, nid)));
            }
        }
    }
}

fn extract(nodes: &[Node], mut id: u32) -> Vec<ActionId> {
    let mut plan = vec![];
    while nodes[id as usize].parent != u32::MAX {
        plan.push(nodes[id as usize].action);
        id = nodes[id as usize].parent;
    }
    plan.reverse();
    plan
}
