//! Several strategies searching one task in turns.
//!
//! No single ordering of the open list suits every domain: deferred evaluation is fastest
//! on most tasks, eager evaluation in insertion order finds the one closer child that
//! deferred evaluation hides, and the goal agenda with exploration gets off long plateaus.
//! Run one after another with fixed shares of the time, a task the first cannot solve
//! waits for its share to pass before the right one starts. Here the lead strategy searches
//! alone for a fifth of a second's work (most tasks end within it), then the strategies take
//! turns of a quarter of that, each as many as it is listed: a task any of them solves quickly
//! is solved quickly. Turns are counted in work, not time, so the same task gives the same
//! plan on every run.

use super::best_first::{Beside, BestFirst, Step, Stint};
use super::closeness::Closeness;
use super::landmarks::Landmarks;
use super::situation::{apply, from_facts, words_for};
use super::{ActivationIndex, Goal, Limits, Outcome, Stats, Status, Strategy, agenda};
use crate::engine::task::{ActionId, FactId, GroundTask};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// Work the lead strategy does alone before the others join. Work is counted in what
/// evaluations walk: evaluations times the closeness's size ([`Closeness::size`]), plus a
/// fixed amount per successor made
/// ([`SUCCESSOR_WORK`](super::best_first::SUCCESSOR_WORK)). One unit takes 2.5–5 ns on the IPC
/// tasks whether an evaluation takes microseconds or milliseconds, so this is a fifth of a
/// second, and a turn a twentieth, on any task — and, unlike time, the same on every run.
pub const ALONE_WORK: u64 = 50_000_000;
/// Work done in a millisecond, by the same count (for budgets given in time that must give
/// the same result on every run).
pub const WORK_PER_MS: u64 = ALONE_WORK / 200;
/// Work a strategy does per turn, times the number of times it is listed.
pub const SLICE_WORK: u64 = 12_500_000;

/// Finds a plan from the task's start situation to its goal with the lead strategy and its
/// companions in turns (see the module's note).
pub fn synthesize(task: &GroundTask, mut limits: Limits) -> Outcome {
    let t0 = Instant::now();
    let deadline = limits.time.map(|d| t0 + d);
    if task.trivially_unsolvable {
        return Outcome {
            status: Status::Unsolvable,
            plan: vec![],
            stats: Stats::default(),
        };
    }
    let index = ActivationIndex::new(task);
    let goal = Goal {
        pos: task.goal.clone(),
        neg: task.goal_neg.clone(),
    };
    let closeness = Closeness::for_goal(task, &goal.pos, &goal.neg);
    let wants_landmarks = std::iter::once(&limits.strategy)
        .chain(&limits.companions)
        .any(|s| s.landmarks);
    let landmarks = wants_landmarks.then(|| Landmarks::discover(task, &closeness));
    let ctx = Ctx {
        task,
        index: &index,
        goal,
        landmarks: landmarks.as_ref(),
        closeness,
        t0,
        deadline,
    };
    // A strategy listed n times (the lead among them) is one search with n turns to one.
    let mut runners: Vec<Runner> = vec![];
    for &s in std::iter::once(&limits.strategy).chain(&limits.companions) {
        match runners.iter_mut().find(|r| r.strategy == s) {
            Some(r) => r.weight += 1,
            None => runners.push(Runner::new(s, 1)),
        }
    }
    let mut last_failure = Status::MemoryLimit;
    loop {
        // The lead alone first; then whoever has had least of its share.
        let lead_alone = runners[0].live && runners[0].work() < ALONE_WORK;
        let Some(k) = (0..runners.len())
            .filter(|&k| runners[k].live && (k == 0 || !lead_alone))
            .min_by_key(|&k| (runners[k].work() / runners[k].weight, k))
        else {
            return ctx.outcome(last_failure, vec![], &runners, None);
        };
        let mut beside = Beside {
            started: t0,
            expanded: 0,
            generated: 0,
            bytes: 0,
        };
        for r in runners.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, r)| r) {
            beside.expanded += r.expanded();
            beside.generated += r.generated();
            beside.bytes += r.bytes();
        }
        let until = if k == 0 && lead_alone {
            ALONE_WORK
        } else {
            runners[k].work() + SLICE_WORK * runners[k].weight
        };
        // The part of the time this runner can expect: its weight among the live ones'.
        let weights: u64 = runners.iter().filter(|r| r.live).map(|r| r.weight).sum();
        let share = runners[k].weight as f64 / weights as f64;
        match runners[k].turn(&ctx, &mut limits, until, share, beside) {
            Turn::Paused => {}
            Turn::Solved(plan) => return ctx.outcome(Status::Solved, plan, &runners, Some(k)),
            Turn::Unsolvable => return ctx.outcome(Status::Unsolvable, vec![], &runners, Some(k)),
            // Memory ran out for this one: the others go on, with what it held freed.
            Turn::Failed(st) => {
                last_failure = st;
                runners[k].retire();
            }
            Turn::Stop(st) => return ctx.outcome(st, vec![], &runners, None),
        }
    }
}

/// What every runner of one portfolio shares.
struct Ctx<'t> {
    task: &'t GroundTask,
    index: &'t ActivationIndex,
    goal: Goal,
    /// Built once for the task's goal, copied for each complete search.
    closeness: Closeness,
    /// The task's landmarks, when a strategy counts them (complete searches only: a goal
    /// agenda's group has other landmarks).
    landmarks: Option<&'t Landmarks>,
    t0: Instant,
    deadline: Option<Instant>,
}

impl Ctx<'_> {
    fn outcome(&self, status: Status, plan: Vec<ActionId>, runners: &[Runner], by: Option<usize>) -> Outcome {
        let mut stats = Stats::default();
        for r in runners {
            stats.add(&r.stats());
        }
        if let Some(k) = by {
            stats.fallback_used = k > 0;
            stats.agenda_entries = runners[k].agenda_entries;
            stats.agenda_solved = status == Status::Solved && matches!(runners[k].phase, Phase::Agenda(_));
        }
        stats.search_ms = self.t0.elapsed().as_secs_f64() * 1000.0;
        Outcome { status, plan, stats }
    }
}

/// What one turn came to.
enum Turn {
    Paused,
    Solved(Vec<ActionId>),
    /// A complete search from the start exhausted the space: no plan exists.
    Unsolvable,
    /// This runner cannot go on (memory); the others can.
    Failed(Status),
    /// Everyone stops: time, cancel, node limit.
    Stop(Status),
}

/// Reaching the goal agenda's groups one after another.
struct AgendaRun<'t> {
    groups: Vec<Vec<FactId>>,
    /// The group being reached now.
    at: usize,
    reached: Vec<FactId>,
    state: Vec<u64>,
    plan: Vec<ActionId>,
    search: BestFirst<'t>,
    /// The agenda gives up when its searches have taken this long, and the complete search
    /// takes over.
    budget: Option<Duration>,
    /// Time its searches of the groups already reached took.
    spent: Duration,
}

enum Phase<'t> {
    New,
    Agenda(Box<AgendaRun<'t>>),
    Complete(Box<BestFirst<'t>>),
    Retired,
}

struct Runner<'t> {
    strategy: Strategy,
    weight: u64,
    phase: Phase<'t>,
    live: bool,
    /// The statistics of its searches that ended (agenda steps, a retired search).
    done: Stats,
    agenda_entries: usize,
}

impl<'t> Runner<'t> {
    fn new(strategy: Strategy, weight: u64) -> Self {
        Runner {
            strategy,
            weight,
            phase: Phase::New,
            live: true,
            done: Stats::default(),
            agenda_entries: 0,
        }
    }

    fn search(&self) -> Option<&BestFirst<'t>> {
        match &self.phase {
            Phase::Agenda(a) => Some(&a.search),
            Phase::Complete(s) => Some(s),
            Phase::New | Phase::Retired => None,
        }
    }

    fn stats(&self) -> Stats {
        let mut s = self.done.clone();
        if let Some(b) = self.search() {
            s.add(&b.stats());
        }
        s
    }

    /// Work done in all its searches (see [`BestFirst::work`]).
    fn work(&self) -> u64 {
        self.done.work + self.search().map_or(0, BestFirst::work)
    }

    fn expanded(&self) -> u64 {
        self.done.expanded + self.search().map_or(0, |s| s.stats.expanded)
    }

    fn generated(&self) -> u64 {
        self.done.generated + self.search().map_or(0, |s| s.stats.generated)
    }

    fn bytes(&self) -> usize {
        self.search().map_or(0, BestFirst::bytes)
    }

    /// Ends this runner, keeping its statistics and freeing its search.
    fn retire(&mut self) {
        if let Some(s) = self.search() {
            let st = s.stats();
            self.done.add(&st);
        }
        self.phase = Phase::Retired;
        self.live = false;
    }

    fn complete(&mut self, ctx: &Ctx<'t>) {
        let start = from_facts(&ctx.task.init, words_for(ctx.task.facts.len()));
        let search = BestFirst::new(
            ctx.task,
            ctx.index,
            &start,
            ctx.goal.clone(),
            ctx.closeness.clone(),
            self.strategy,
            ctx.landmarks,
        );
        self.phase = Phase::Complete(Box::new(search));
    }

    fn turn(&mut self, ctx: &Ctx<'t>, limits: &mut Limits, until: u64, share: f64, mut beside: Beside) -> Turn {
        if matches!(self.phase, Phase::New) {
            self.begin(ctx, limits, share);
        }
        // Its own searches that ended count with the others'.
        beside.expanded += self.done.expanded;
        beside.generated += self.done.generated;
        let before = self.done.work;
        match &mut self.phase {
            Phase::Agenda(run) => {
                let now = Instant::now();
                let left = run.budget.map(|b| b.saturating_sub(run.spent + run.search.busy()));
                let deadline = earliest(left.map(|l| now + l), ctx.deadline);
                let until_work = Some(until.saturating_sub(before));
                let step = run.search.run(
                    limits,
                    Stint {
                        deadline,
                        until_work,
                        beside,
                    },
                );
                match step {
                    Step::Paused => Turn::Paused,
                    Step::Ended(Status::Solved, plan) => {
                        match run.group_reached(ctx, self.strategy, plan, &mut self.done) {
                            Some(plan) => Turn::Solved(plan),
                            None => Turn::Paused,
                        }
                    }
                    Step::Ended(Status::Cancelled, _) => Turn::Stop(Status::Cancelled),
                    Step::Ended(Status::NodeLimit, _) => Turn::Stop(Status::NodeLimit),
                    Step::Ended(Status::Timeout, _) if ctx.deadline.is_some_and(|d| Instant::now() >= d) => {
                        Turn::Stop(Status::Timeout)
                    }
                    // The agenda's time is up, its group cannot be reached from where it
                    // stands, or memory ran out: the complete search takes over.
                    Step::Ended(_, _) => {
                        let st = run.search.stats();
                        self.done.add(&st);
                        self.complete(ctx);
                        Turn::Paused
                    }
                }
            }
            Phase::Complete(search) => {
                let stint = Stint {
                    deadline: ctx.deadline,
                    until_work: Some(until.saturating_sub(before)),
                    beside,
                };
                match search.run(limits, stint) {
                    Step::Paused => Turn::Paused,
                    Step::Ended(Status::Solved, plan) => Turn::Solved(plan),
                    Step::Ended(Status::Unsolvable, _) => Turn::Unsolvable,
                    Step::Ended(Status::MemoryLimit, _) => Turn::Failed(Status::MemoryLimit),
                    Step::Ended(st, _) => Turn::Stop(st),
                }
            }
            Phase::New | Phase::Retired => Turn::Failed(Status::MemoryLimit),
        }
    }

    /// The first turn: the goal agenda when the strategy has one and the goals have an
    /// order, else the complete search.
    /// `share`: the part of the time left this runner can expect.
    fn begin(&mut self, ctx: &Ctx<'t>, limits: &Limits, share: f64) {
        let now = Instant::now();
        let mine = ctx.deadline.map(|d| d.saturating_duration_since(now).mul_f64(share));
        let groups = if self.strategy.agenda {
            // Ordering the goals may take a quarter of this runner's time at most; past it,
            // there is none (its mutexes can take seconds on a large task, and without an
            // order the search still has the rest).
            let by = mine.map(|m| now + m / 4);
            let cancel = limits.cancel;
            let stop = || by.is_some_and(|b| Instant::now() >= b) || cancel.is_some_and(|c| c.load(Ordering::Relaxed));
            agenda::goal_agenda(ctx.task, &stop).unwrap_or_default()
        } else {
            vec![]
        };
        if groups.len() < 2 {
            self.complete(ctx);
            return;
        }
        self.agenda_entries = groups.len();
        let state = from_facts(&ctx.task.init, words_for(ctx.task.facts.len()));
        // The agenda gets half of this runner's time; the complete search keeps the rest.
        let budget = mine.map(|m| m / 2);
        let mut reached = vec![];
        let search = group_search(ctx, self.strategy, &groups, 0, &mut reached, &state);
        let run = AgendaRun {
            groups,
            at: 0,
            reached,
            search,
            state,
            plan: vec![],
            budget,
            spent: Duration::ZERO,
        };
        self.phase = Phase::Agenda(Box::new(run));
    }
}

impl<'t> AgendaRun<'t> {
    /// The current group is reached by `steps`: on to the next (its figures join `done`),
    /// or, after the last, the whole plan.
    fn group_reached(
        &mut self,
        ctx: &Ctx<'t>,
        strategy: Strategy,
        steps: Vec<ActionId>,
        done: &mut Stats,
    ) -> Option<Vec<ActionId>> {
        let mut next = vec![];
        for &a in &steps {
            apply(ctx.task, &self.state, &ctx.task.actions[a as usize], &mut next);
            std::mem::swap(&mut self.state, &mut next);
        }
        self.plan.extend(steps);
        self.at += 1;
        if self.at == self.groups.len() {
            return Some(std::mem::take(&mut self.plan));
        }
        done.add(&self.search.stats());
        self.spent += self.search.busy();
        self.search = group_search(ctx, strategy, &self.groups, self.at, &mut self.reached, &self.state);
        None
    }
}

/// A search from `state` to every group of the agenda up to `at` (the task's negative
/// goals with the last); `reached` holds the groups before `at`, and gains this one.
fn group_search<'t>(
    ctx: &Ctx<'t>,
    strategy: Strategy,
    groups: &[Vec<FactId>],
    at: usize,
    reached: &mut Vec<FactId>,
    state: &[u64],
) -> BestFirst<'t> {
    reached.extend(&groups[at]);
    reached.sort_unstable();
    reached.dedup();
    let last = at + 1 == groups.len();
    let goal = Goal {
        pos: reached.clone(),
        neg: if last { ctx.task.goal_neg.clone() } else { vec![] },
    };
    let closeness = Closeness::for_goal(ctx.task, &goal.pos, &goal.neg);
    // The climb plans from the task's start to its goal: not a group's search.
    let strategy = Strategy {
        climb_first: false,
        ..strategy
    };
    BestFirst::new(ctx.task, ctx.index, state, goal, closeness, strategy, None)
}

fn earliest(a: Option<Instant>, b: Option<Instant>) -> Option<Instant> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}
