//! Plan synthesis: HierMAP's loop made complete and systematic.
//!
//! From the current situation, activity spreads up to the action meanings it enables
//! ([`ActivationIndex`]); each predicts a next situation; each next situation is ranked by
//! its [`Closeness`] to the goal; the closest is expanded next. Unlike the prototype's greedy
//! depth-first descent this keeps an open list (two: all candidates, and those activated by
//! the goal), never revisits a situation, breaks ties by insertion order (deterministic), and
//! stops at a time limit, a node limit or a cancel flag.

pub mod activation;
pub mod agenda;
pub mod climb;
pub mod closeness;
pub mod explore;
pub mod improve;
pub mod mutex;
pub mod situation;

pub use activation::ActivationIndex;
pub use closeness::Closeness;

use crate::engine::task::{ActionId, FactId, GroundTask};
use closeness::INFINITE;
use situation::{SituationStore, apply, from_facts, has, words_for};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How the best-first search orders its candidates. Each switch is a known technique; the
/// defaults are the best measured over the benchmark sets.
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
    /// Reach ordered goals one group at a time (the goal agenda) before a single search.
    pub agenda: bool,
}

impl Default for Strategy {
    /// First choice: short plans fast on most tasks.
    fn default() -> Self {
        Strategy {
            lazy: true,
            explore: false,
            newest_first: true,
            disturbance: true,
            climb_first: false,
            agenda: false,
        }
    }
}

impl Strategy {
    /// Second choice, for the tasks the first cannot finish quickly: goal agenda, plain
    /// insertion order (more robust on plateaus, somewhat longer plans).
    pub fn fallback() -> Self {
        Strategy {
            lazy: true,
            explore: true,
            newest_first: false,
            disturbance: false,
            climb_first: false,
            agenda: true,
        }
    }
}

/// Share of the time limit the first strategy gets before the fallback takes over.
pub const FIRST_SHARE: f64 = 0.25;
/// Share the first strategy gets next with every situation evaluated as it is generated
/// (eager): deferred evaluation keeps a parent's distance for all its children, which on
/// some plateaus hides the one child that is closer.
pub const EAGER_SHARE: f64 = 0.10;

/// Bounds and hooks of one search.
pub struct Limits<'a> {
    pub strategy: Strategy,
    /// Run when `strategy` fails within its share of the time (`None`: no second try).
    pub fallback: Option<Strategy>,
    pub time: Option<Duration>,
    pub nodes: Option<u64>,
    /// Stop (as with the time limit) when the search's memory would pass this many bytes.
    pub memory_bytes: Option<usize>,
    pub cancel: Option<&'a AtomicBool>,
    /// Called every `progress_every` expansions (for live views).
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    pub progress_every: u64,
}

impl Limits<'_> {
    /// Why the search must stop now, if it must: its cancel flag, or `deadline` passed.
    pub fn interrupted(&self, deadline: Option<Instant>) -> Option<Status> {
        if self.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            Some(Status::Cancelled)
        } else if deadline.is_some_and(|d| Instant::now() >= d) {
            Some(Status::Timeout)
        } else {
            None
        }
    }
}

impl Default for Limits<'_> {
    fn default() -> Self {
        Limits {
            strategy: Strategy::default(),
            fallback: Some(Strategy::fallback()),
            time: None,
            nodes: None,
            memory_bytes: Some(DEFAULT_MEMORY_BYTES),
            cancel: None,
            progress: None,
            progress_every: 1000,
        }
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Progress {
    pub expanded: u64,
    pub generated: u64,
    /// Goal facts still missing (spatial tasks: steps still to go, estimated) in the best
    /// situation so far.
    pub best_distance: u32,
    pub elapsed_ms: f64,
    /// Clarification level of the focus of attention where the search is (spatial tasks).
    pub level: Option<u32>,
    /// Goal facts not yet true in the situation being expanded (PDDL tasks).
    pub goals_open: Option<u32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    Solved,
    Unsolvable,
    Timeout,
    NodeLimit,
    MemoryLimit,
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
    /// Groups of the goal agenda (0 when it was not used).
    pub agenda_entries: usize,
    /// Whether the plan came from the agenda (else from the single complete search).
    pub agenda_solved: bool,
    /// Whether a strategy after the first ran (its eager variant, or the fallback).
    pub fallback_used: bool,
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

/// Default bound on search memory: keeps the whole process well under 200 MB.
pub const DEFAULT_MEMORY_BYTES: usize = 120 << 20;

/// Expansions the goal-activated list gets first after each improvement (as in FD's boost).
const PREFERRED_BOOST: i64 = 1000;

/// What a search must reach: facts that must hold and facts that must not.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Goal {
    pub pos: Vec<FactId>,
    pub neg: Vec<FactId>,
}

/// Finds a plan from the task's start situation to its goal with the first strategy and,
/// if it does not finish within its share of the time, with the fallback.
pub fn synthesize(task: &GroundTask, mut limits: Limits) -> Outcome {
    let t0 = Instant::now();
    let deadline = limits.time.map(|d| t0 + d);
    let Some(fallback) = limits.fallback else {
        return synthesize_with(task, &mut limits, t0, deadline);
    };
    let first_deadline = limits.time.map(|d| t0 + d.mul_f64(FIRST_SHARE));
    let finished = |s: Status| matches!(s, Status::Solved | Status::Unsolvable | Status::Cancelled);
    let first = synthesize_with(task, &mut limits, t0, first_deadline);
    if finished(first.status) {
        return first;
    }
    let mut total = first.stats.clone();
    if limits.strategy.lazy {
        let eager_deadline = limits.time.map(|d| t0 + d.mul_f64(FIRST_SHARE + EAGER_SHARE));
        limits.strategy.lazy = false;
        let mut eager = synthesize_with(task, &mut limits, t0, eager_deadline);
        total.add(&eager.stats);
        if finished(eager.status) {
            total.fallback_used = true;
            eager.stats = total.done(t0);
            return eager;
        }
    }
    limits.strategy = fallback;
    let mut second = synthesize_with(task, &mut limits, t0, deadline);
    total.add(&second.stats);
    total.agenda_entries = second.stats.agenda_entries;
    total.agenda_solved = second.stats.agenda_solved;
    total.fallback_used = true;
    second.stats = total.done(t0);
    second
}

/// One strategy: first along the goal agenda (when enabled and the goals have a natural
/// order), then, if that fails, by one complete search.
fn synthesize_with(task: &GroundTask, limits: &mut Limits, t0: Instant, deadline: Option<Instant>) -> Outcome {
    if task.trivially_unsolvable {
        return Outcome {
            status: Status::Unsolvable,
            plan: vec![],
            stats: Stats::default(),
        };
    }
    let index = ActivationIndex::new(task);
    let words = words_for(task.facts.len());
    let start = from_facts(&task.init, words);
    let full = Goal {
        pos: task.goal.clone(),
        neg: task.goal_neg.clone(),
    };
    let mut total = Stats::default();
    let agenda = if limits.strategy.agenda {
        // Ordering the goals may take a quarter of the time at most; past it, there is none
        // (its mutexes can take seconds on a large task, and without an order the search
        // still has the rest).
        // The window starts now: a fallback run starts late in the shared time.
        let now = Instant::now();
        let by = deadline.map(|d| now + d.saturating_duration_since(now) / 4);
        let cancel = limits.cancel;
        let stop = || {
            by.is_some_and(|b| Instant::now() >= b)
                || cancel.is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed))
        };
        agenda::goal_agenda(task, &stop).unwrap_or_default()
    } else {
        vec![]
    };
    total.agenda_entries = if agenda.len() > 1 { agenda.len() } else { 0 };
    if agenda.len() > 1 {
        // The agenda gets half of the time; the complete search keeps the rest.
        let half = deadline.map(|d| t0 + (d - t0) / 2);
        let mut state = start.clone();
        let mut plan = vec![];
        let mut reached: Vec<FactId> = vec![];
        let mut ok = true;
        for (i, entry) in agenda.iter().enumerate() {
            reached.extend(entry);
            reached.sort_unstable();
            let last = i + 1 == agenda.len();
            let goal = Goal {
                pos: reached.clone(),
                neg: if last { task.goal_neg.clone() } else { vec![] },
            };
            let out = best_first(task, &index, &state, &goal, limits, half, false);
            total.add(&out.stats);
            match out.status {
                Status::Solved => {
                    let mut next = vec![];
                    for &a in &out.plan {
                        apply(task, &state, &task.actions[a as usize], &mut next);
                        std::mem::swap(&mut state, &mut next);
                    }
                    plan.extend(out.plan);
                }
                Status::Cancelled => {
                    return Outcome {
                        status: Status::Cancelled,
                        plan: vec![],
                        stats: total.done(t0),
                    };
                }
                _ => {
                    ok = false;
                    break;
                }
            }
        }
        if ok {
            total.agenda_solved = true;
            return Outcome {
                status: Status::Solved,
                plan,
                stats: total.done(t0),
            };
        }
    }
    let climb_first = limits.strategy.climb_first;
    let mut out = best_first(task, &index, &start, &full, limits, deadline, climb_first);
    total.add(&out.stats);
    out.stats = total.done(t0);
    out
}

impl Stats {
    fn add(&mut self, o: &Stats) {
        self.expanded += o.expanded;
        self.generated += o.generated;
        self.evaluated += o.evaluated;
        self.heuristic_calls += o.heuristic_calls;
        self.store_bytes = self.store_bytes.max(o.store_bytes);
    }
    fn done(mut self, t0: Instant) -> Stats {
        self.search_ms = t0.elapsed().as_secs_f64() * 1000.0;
        self
    }
}

/// Rough bytes per search node beyond its situation bits: node record, open-list entries.
const NODE_OVERHEAD: usize = 16 + 2 * 24 + 8;

/// Best-first search from `start` to `goal`.
fn best_first(
    task: &GroundTask,
    index: &ActivationIndex,
    start: &[u64],
    goal: &Goal,
    limits: &mut Limits,
    deadline: Option<Instant>,
    climb_first: bool,
) -> Outcome {
    let cfg = limits.strategy;
    let lazy = cfg.lazy;
    let t0 = Instant::now();
    let mut stats = Stats::default();
    let words = words_for(task.facts.len());
    let mut closeness = Closeness::for_goal(task, &goal.pos, &goal.neg);
    let mut store = SituationStore::new(words);
    let mut nodes: Vec<Node> = vec![];
    let mut preferred = vec![];
    let is_goal = |s: &[u64]| goal.pos.iter().all(|&f| has(s, f)) && goal.neg.iter().all(|&f| !has(s, f));

    let (root, _) = store.insert(start);
    nodes.push(Node {
        parent: u32::MAX,
        action: u32::MAX,
        g: 0,
    });
    let h0 = closeness.estimate(start, &mut preferred);
    stats.evaluated += 1;
    let finish = |status, plan, mut stats: Stats, c: &Closeness, store: &SituationStore| {
        stats.heuristic_calls = c.calls;
        stats.search_ms = t0.elapsed().as_secs_f64() * 1000.0;
        stats.store_bytes = store.bytes();
        Outcome { status, plan, stats }
    };
    if is_goal(start) {
        return finish(Status::Solved, vec![], stats, &closeness, &store);
    }
    if h0 == INFINITE {
        return finish(Status::Unsolvable, vec![], stats, &closeness, &store);
    }
    if climb_first {
        match climb::climb(task, index, &mut closeness, limits, deadline, &mut stats) {
            climb::Climb::Solved(plan) => return finish(Status::Solved, plan, stats, &closeness, &store),
            climb::Climb::Stopped(st) => return finish(st, vec![], stats, &closeness, &store),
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
        // Every expansion: one evaluation on a large task can take milliseconds, and an
        // eager expansion evaluates every child.
        if let Some(st) = limits.interrupted(deadline) {
            return finish(st, vec![], stats, &closeness, &store);
        }
        if limits
            .memory_bytes
            .is_some_and(|m| store.bytes() + nodes.len() * NODE_OVERHEAD > m)
        {
            return finish(Status::MemoryLimit, vec![], stats, &closeness, &store);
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
        if let Some(p) = limits.progress.as_mut()
            && stats.expanded.is_multiple_of(limits.progress_every.max(1))
        {
            p(&Progress {
                expanded: stats.expanded,
                generated: stats.generated,
                best_distance: best,
                elapsed_ms: t0.elapsed().as_secs_f64() * 1000.0,
                level: None,
                goals_open: Some(open_goals(goal, store.get(id))),
            });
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
            apply(task, &current, &task.actions[a as usize], &mut next);
            let (nid, fresh) = store.insert(&next);
            if !fresh {
                continue;
            }
            stats.generated += 1;
            nodes.push(Node {
                parent: id,
                action: a,
                g,
            });
            expanded_flag.push(false);
            if is_goal(&next) {
                return finish(Status::Solved, extract(&nodes, nid), stats, &closeness, &store);
            }
            let is_pref = preferred.binary_search(&a).is_ok();
            let (h, tie) = if lazy {
                let disturbance = if cfg.disturbance {
                    closeness.disturbance(&task.actions[a as usize]).min(0xffff)
                } else {
                    0
                };
                (h_here, (u32::from(!is_pref) << 16) | disturbance)
            } else {
                if let Some(st) = limits.interrupted(deadline) {
                    return finish(st, vec![], stats, &closeness, &store);
                }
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

/// Goal facts `s` does not have as the goal wants them.
fn open_goals(goal: &Goal, s: &[u64]) -> u32 {
    let pos = goal.pos.iter().filter(|&&f| !has(s, f)).count();
    let neg = goal.neg.iter().filter(|&&f| has(s, f)).count();
    (pos + neg) as u32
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
