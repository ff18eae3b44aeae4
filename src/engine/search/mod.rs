//! Plan synthesis: HierMAP's loop made complete and systematic.
//!
//! From the current situation, activity spreads up to the action meanings it enables
//! ([`ActivationIndex`]); each predicts a next situation; each next situation is ranked by
//! its [`Closeness`] to the goal; the closest is expanded next. Unlike the prototype's greedy
//! depth-first descent this keeps an open list (two: all candidates, and those activated by
//! the goal), never revisits a situation, breaks ties deterministically, and stops at a time
//! limit, a node limit or a cancel flag. Each search is a [`best_first::BestFirst`]; the
//! [`portfolio`] runs several strategies' searches in turns.

pub mod activation;
pub mod agenda;
pub mod best_first;
pub mod climb;
pub mod closeness;
pub mod explore;
pub mod improve;
pub mod landmarks;
pub mod mutex;
pub mod neighbourhood;
pub mod open_list;
pub mod portfolio;
pub mod situation;

pub use activation::ActivationIndex;
pub use closeness::Closeness;
pub use portfolio::synthesize;

use crate::engine::task::{ActionId, FactId};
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
    /// Count landmarks beside the closeness (LAMA): two more open lists, by the number of
    /// landmarks still to reach, taken in turns with the closeness's.
    pub landmarks: bool,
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
            landmarks: true,
        }
    }
}

impl Strategy {
    /// Eager evaluation in insertion order: every child is measured as it is generated, so
    /// the one closer child on a plateau is taken at once (deferred evaluation gives all
    /// children their parent's distance and can hide it for a long time).
    pub fn eager() -> Self {
        Strategy {
            lazy: false,
            explore: false,
            newest_first: false,
            disturbance: false,
            climb_first: false,
            agenda: false,
            landmarks: false,
        }
    }

    /// [`Strategy::eager`] with type-based exploration.
    pub fn eager_explore() -> Self {
        Strategy {
            explore: true,
            ..Strategy::eager()
        }
    }

    /// For long plateaus: goal agenda, type-based exploration, plain insertion order
    /// (somewhat longer plans).
    pub fn plateau() -> Self {
        Strategy {
            lazy: true,
            explore: true,
            newest_first: false,
            disturbance: false,
            climb_first: false,
            agenda: true,
            landmarks: false,
        }
    }

    /// The strategies that search beside the default one once it has searched alone for a
    /// while: each solves quickly tasks on which the others stall. The plateau strategy is
    /// listed twice (two turns to the other's one): it solves the most of the tasks the
    /// default leaves. Measured on the 185 IPC tasks of the 19 domains that take the longest:
    /// with landmarks in the default, plain eager evaluation solved nothing the others did
    /// not solve sooner, and leaving it out saved 5 % of the time.
    pub fn companions() -> Vec<Strategy> {
        vec![Strategy::eager_explore(), Strategy::plateau(), Strategy::plateau()]
    }
}

/// Bounds and hooks of one search.
pub struct Limits<'a> {
    /// The lead strategy.
    pub strategy: Strategy,
    /// Strategies that search beside the lead in turns once it has searched alone for a
    /// while (empty: the lead searches alone). See [`portfolio`].
    pub companions: Vec<Strategy>,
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
            companions: Strategy::companions(),
            time: None,
            nodes: None,
            memory_bytes: Some(DEFAULT_MEMORY_BYTES),
            cancel: None,
            progress: None,
            progress_every: 1000,
        }
    }
}

/// Search progress of a running plan (what the CLI's live line and the API's events show).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct Progress {
    pub expanded: u64,
    pub generated: u64,
    /// Goal facts still missing (spatial tasks: steps still to go, estimated) in the best
    /// situation so far (lower is closer).
    pub best_distance: u32,
    pub elapsed_ms: f64,
    /// Clarification level of the focus of attention where the search is (spatial tasks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<u32>,
    /// Goal facts not yet true in the situation being expanded (PDDL tasks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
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
    /// Work done, in the portfolio's units (see [`portfolio::ALONE_WORK`]): what turns are
    /// counted in.
    pub work: u64,
    pub search_ms: f64,
    pub store_bytes: usize,
    /// Groups of the goal agenda (0 when it was not used).
    pub agenda_entries: usize,
    /// Whether the plan came from the agenda (else from the single complete search).
    pub agenda_solved: bool,
    /// Whether the plan came from a companion of the lead strategy.
    pub fallback_used: bool,
}

#[derive(Clone, Debug)]
pub struct Outcome {
    pub status: Status,
    pub plan: Vec<ActionId>,
    pub stats: Stats,
}

/// Default bound on search memory: keeps the whole process well under 200 MB.
pub const DEFAULT_MEMORY_BYTES: usize = 120 << 20;

/// What a search must reach: facts that must hold and facts that must not.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Goal {
    pub pos: Vec<FactId>,
    pub neg: Vec<FactId>,
}

impl Stats {
    fn add(&mut self, o: &Stats) {
        self.expanded += o.expanded;
        self.generated += o.generated;
        self.evaluated += o.evaluated;
        self.heuristic_calls += o.heuristic_calls;
        self.work += o.work;
        self.store_bytes = self.store_bytes.max(o.store_bytes);
    }
}
