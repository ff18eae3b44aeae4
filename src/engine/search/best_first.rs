//! One best-first search, resumable: [`BestFirst::run`] works until the search ends or has
//! made a given number of evaluations, and a later call goes on from where it paused. The
//! portfolio ([`super::portfolio`]) interleaves several of them that way.

use super::closeness::{Closeness, INFINITE};
use super::landmarks::Landmarks;
use super::open_list::OpenList;
use super::situation::{SituationStore, apply, fingerprint, from_facts, has, meets, path_to, words_for};
use super::{ActivationIndex, Goal, Limits, Progress, Stats, Status, Strategy, climb, explore};
use crate::engine::task::{ActionId, GroundTask};
use rustc_hash::FxHashSet;
use std::time::{Duration, Instant};

/// Bytes of a search node's record beyond its situation bits.
const NODE_BYTES: usize = 16;

/// Work (in the portfolio's units, see [`super::portfolio::ALONE_WORK`]) of making one
/// successor: applying the action, testing the goal, ordering it into the lists. On tasks
/// with hundreds of applicable actions this, not the evaluations, is most of a deferred
/// search's time, so turns that counted only evaluations gave such a search many times
/// its share.
pub const SUCCESSOR_WORK: u64 = 24;

/// Expansions the goal-activated list gets first after each improvement (as in FD's boost).
const PREFERRED_BOOST: i64 = 1000;

struct Node {
    parent: u32,
    action: ActionId,
    g: u32,
    expanded: bool,
}

/// The node being expanded, as its successors see it.
#[derive(Clone, Copy)]
struct Here {
    id: u32,
    /// The successors' path length.
    g: u32,
    /// Its distance and landmark count (what deferred evaluation gives its successors).
    h: u32,
    landmarks: u32,
}

/// What an open-list entry stands for: a stored node (`action` = [`NO_ACTION`]), or, with
/// deferred evaluation, the successor of a node by an action, made into a node only when it
/// is taken out (most are never taken: storing each would cost its situation's bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    node: u32,
    action: ActionId,
}

const NO_ACTION: ActionId = u32::MAX;

/// Tie-breaker bit of a deferred successor whose situation was (most likely) made before.
const AGAIN: u32 = 1 << 30;

impl Item {
    fn node(node: u32) -> Self {
        Item {
            node,
            action: NO_ACTION,
        }
    }
}

/// Open entries by (distance, tie-breaker), equal ones in insertion order or newest first.
type Open = OpenList<Item>;

/// What one call of [`BestFirst::run`] came to.
#[derive(Debug, PartialEq)]
pub enum Step {
    /// It made the evaluations it was given and can go on.
    Paused,
    /// It ended: with the plan when solved.
    Ended(Status, Vec<ActionId>),
}

/// What the searches running beside this one have used (the portfolio's share of the
/// limits: nodes and memory are bounded for all of them together, progress shows the sum).
#[derive(Clone, Copy, Debug)]
pub struct Beside {
    /// When the portfolio started (progress shows the time since).
    pub started: Instant,
    pub expanded: u64,
    pub generated: u64,
    pub bytes: usize,
}

/// One turn's share of the limits: until when and until how much work it may run, and what
/// the other searches have used.
#[derive(Clone, Copy, Debug)]
pub struct Stint {
    pub deadline: Option<Instant>,
    /// The work at which the turn pauses (`None`: it runs until the search ends).
    pub until_work: Option<u64>,
    pub beside: Beside,
}

/// The landmark count beside the closeness (LAMA's second heuristic and its lists).
struct LandmarkLists<'t> {
    landmarks: &'t Landmarks,
    /// Node → the landmarks its path reached.
    reached: Vec<u64>,
    open_all: Open,
    open_pref: Open,
    /// Picks so far per list (closeness all, closeness preferred, count all, count
    /// preferred), lowered for the preferred lists on progress: the least is taken next.
    picks: [i64; 4],
    best: u32,
    here: Vec<u64>,
    next: Vec<u64>,
}

impl LandmarkLists<'_> {
    /// `here` := the landmarks the path to `node` reached.
    fn load_here(&mut self, node: u32) {
        let words = self.landmarks.words();
        let at = node as usize * words;
        self.here.clear();
        self.here.extend_from_slice(&self.reached[at..at + words]);
    }
}

pub struct BestFirst<'t> {
    task: &'t GroundTask,
    index: &'t ActivationIndex,
    goal: Goal,
    cfg: Strategy,
    closeness: Closeness,
    store: SituationStore,
    nodes: Vec<Node>,
    open_all: Open,
    open_pref: Open,
    /// With landmarks: the landmark count's lists (all, and those reaching a landmark next),
    /// the landmarks each node's path reached (`words` a node), and the lists' turns.
    lm: Option<LandmarkLists<'t>>,
    explore: explore::TypeBuckets,
    /// With deferred evaluation: fingerprints of the successors made so far. A situation
    /// made again is not dropped (a fingerprint can collide) but goes behind the others:
    /// with newest-first ties a state's later, deeper way would otherwise be taken first.
    made: FxHashSet<u64>,
    best: u32,
    boost: i64,
    turn: u64,
    started: bool,
    pub stats: Stats,
    /// Time spent in `run`, over all its calls.
    busy: Duration,
    preferred: Vec<ActionId>,
    scratch_pref: Vec<ActionId>,
    succ: Vec<ActionId>,
    next: Vec<u64>,
    current: Vec<u64>,
}

impl<'t> BestFirst<'t> {
    /// A search from `start` to `goal`; `closeness` must be for that goal.
    pub fn new(
        task: &'t GroundTask,
        index: &'t ActivationIndex,
        start: &[u64],
        goal: Goal,
        closeness: Closeness,
        cfg: Strategy,
        landmarks: Option<&'t Landmarks>,
    ) -> Self {
        let words = words_for(task.facts.len());
        let mut store = SituationStore::new(words);
        store.insert(start);
        let lm = landmarks.filter(|l| cfg.landmarks && !l.is_empty()).map(|landmarks| {
            let mut reached = vec![];
            landmarks.reached(None, start, &mut reached);
            LandmarkLists {
                landmarks,
                reached,
                open_all: Open::new(cfg.newest_first),
                open_pref: Open::new(cfg.newest_first),
                picks: [0; 4],
                best: INFINITE,
                here: vec![],
                next: vec![],
            }
        });
        BestFirst {
            task,
            index,
            goal,
            cfg,
            closeness,
            store,
            nodes: vec![Node {
                parent: u32::MAX,
                action: u32::MAX,
                g: 0,
                expanded: false,
            }],
            open_all: Open::new(cfg.newest_first),
            open_pref: Open::new(cfg.newest_first),
            lm,
            made: if cfg.lazy {
                std::iter::once(fingerprint(start)).collect()
            } else {
                FxHashSet::default()
            },
            explore: explore::TypeBuckets::new(task.facts.len() as u64 * 31 + task.actions.len() as u64),
            best: INFINITE,
            boost: 0,
            turn: 0,
            started: false,
            stats: Stats::default(),
            busy: Duration::ZERO,
            preferred: vec![],
            scratch_pref: vec![],
            succ: vec![],
            next: Vec::with_capacity(words),
            current: vec![0u64; words],
        }
    }

    /// Time spent in `run`, over all its calls.
    pub fn busy(&self) -> Duration {
        self.busy
    }

    /// Work done so far, in the portfolio's units: evaluations times the closeness's size,
    /// plus [`SUCCESSOR_WORK`] per successor made.
    pub fn work(&self) -> u64 {
        self.stats.work
    }

    /// Memory the search holds now.
    pub fn bytes(&self) -> usize {
        let lists = self.open_all.bytes()
            + self.open_pref.bytes()
            + self.lm.as_ref().map_or(0, |l| l.open_all.bytes() + l.open_pref.bytes());
        self.store.bytes()
            + self.nodes.len() * NODE_BYTES
            + lists
            + self.explore.len() * 8
            + self.made.capacity() * 9
            + self.lm.as_ref().map_or(0, |l| l.reached.len() * 8)
    }

    /// One evaluation's work.
    fn evaluation(&mut self) {
        self.stats.evaluated += 1;
        self.stats.work += self.closeness.size();
    }

    /// The statistics so far, with the time spent and the memory held.
    pub fn stats(&self) -> Stats {
        let mut s = self.stats.clone();
        s.heuristic_calls = self.closeness.calls;
        s.search_ms = self.busy.as_secs_f64() * 1000.0;
        s.store_bytes = self.store.bytes();
        s
    }

    /// Works until the search ends or has done `stint.until_work` work in all (see
    /// [`BestFirst::work`]).
    pub fn run(&mut self, limits: &mut Limits, stint: Stint) -> Step {
        let t = Instant::now();
        let step = self.search(limits, stint);
        self.busy += t.elapsed();
        step
    }

    fn is_goal(&self, s: &[u64]) -> bool {
        meets(s, &self.goal.pos, &self.goal.neg)
    }

    /// The first call's work: the start's evaluation, and the climb when the strategy asks
    /// for it.
    fn start(&mut self, limits: &mut Limits, deadline: Option<Instant>) -> Option<Step> {
        self.started = true;
        self.current.copy_from_slice(self.store.get(0));
        let h0 = self.closeness.estimate(&self.current, &mut self.preferred);
        self.evaluation();
        if self.is_goal(&self.current) {
            return Some(Step::Ended(Status::Solved, vec![]));
        }
        if h0 == INFINITE {
            return Some(Step::Ended(Status::Unsolvable, vec![]));
        }
        // The climb goes from the task's start to its goal: only for a search of those.
        let own_task = self.goal.pos == self.task.goal
            && self.goal.neg == self.task.goal_neg
            && self.current == from_facts(&self.task.init, self.current.len());
        if self.cfg.climb_first && own_task {
            match climb::climb(
                self.task,
                self.index,
                &mut self.closeness,
                limits,
                deadline,
                &mut self.stats,
            ) {
                climb::Climb::Solved(plan) => return Some(Step::Ended(Status::Solved, plan)),
                climb::Climb::Stopped(st) => return Some(Step::Ended(st, vec![])),
                climb::Climb::Stuck => {}
            }
        }
        let additive = self.closeness.last_additive;
        self.open_all.push(h0, additive, Item::node(0));
        self.open_pref.push(h0, additive, Item::node(0));
        self.best = h0;
        if let Some(lm) = self.lm.as_mut() {
            let n = landmark_count(lm.landmarks, &self.goal, &self.current, &lm.reached);
            lm.open_all.push(n, additive, Item::node(0));
            lm.open_pref.push(n, additive, Item::node(0));
            lm.best = n;
        }
        None
    }

    fn search(&mut self, limits: &mut Limits, stint: Stint) -> Step {
        let Stint { deadline, beside, .. } = stint;
        if !self.started
            && let Some(step) = self.start(limits, deadline)
        {
            return step;
        }
        loop {
            if let Some(step) = self.halted(limits, stint) {
                return step;
            }
            let Some(item) = self.pop() else {
                if self.exhausted() {
                    return Step::Ended(Status::Unsolvable, vec![]);
                }
                continue;
            };
            let Some(id) = self.node_of(item) else {
                continue;
            };
            if self.nodes[id as usize].expanded {
                continue;
            }
            self.nodes[id as usize].expanded = true;
            self.stats.expanded += 1;
            self.tell(limits, id, beside);
            let Some(here) = self.evaluate_here(id) else {
                continue;
            };
            self.index.applicable(self.task, &self.current, &mut self.succ);
            for i in 0..self.succ.len() {
                let a = self.succ[i];
                if let Some(step) = self.generate(here, a, limits, deadline) {
                    return step;
                }
            }
        }
    }

    /// Checked before every expansion: one evaluation on a large task can take milliseconds,
    /// and an eager expansion evaluates every child.
    fn halted(&self, limits: &mut Limits, stint: Stint) -> Option<Step> {
        let Stint {
            deadline,
            until_work,
            beside,
        } = stint;
        if let Some(st) = limits.interrupted(deadline) {
            return Some(Step::Ended(st, vec![]));
        }
        if limits.memory_bytes.is_some_and(|m| self.bytes() + beside.bytes > m) {
            return Some(Step::Ended(Status::MemoryLimit, vec![]));
        }
        if limits.nodes.is_some_and(|n| self.stats.expanded + beside.expanded >= n) {
            return Some(Step::Ended(Status::NodeLimit, vec![]));
        }
        if until_work.is_some_and(|u| self.stats.work >= u) {
            return Some(Step::Paused);
        }
        None
    }

    /// Every open list is empty: the space is exhausted.
    fn exhausted(&self) -> bool {
        self.open_all.is_empty()
            && self.open_pref.is_empty()
            && self.explore.is_empty()
            && self
                .lm
                .as_ref()
                .is_none_or(|l| l.open_all.is_empty() && l.open_pref.is_empty())
    }

    /// Loads node `id`'s situation into `current` and evaluates it: its distance, the actions
    /// activated by the goal, its landmark count. `None` when deferred evaluation finds it a
    /// dead end.
    fn evaluate_here(&mut self, id: u32) -> Option<Here> {
        self.current.copy_from_slice(self.store.get(id));
        let h = self.closeness.estimate(&self.current, &mut self.preferred);
        let mut landmarks = 0;
        if let Some(lm) = self.lm.as_mut() {
            lm.load_here(id);
            landmarks = landmark_count(lm.landmarks, &self.goal, &self.current, &lm.here);
        }
        if self.cfg.lazy {
            self.evaluation();
            if h == INFINITE {
                return None;
            }
            self.improved(h);
            self.improved_count(landmarks);
        }
        Some(Here {
            id,
            g: self.nodes[id as usize].g + 1,
            h,
            landmarks,
        })
    }

    /// Makes the successor of `here` by action `a` (into `next`) and puts it on the open
    /// lists; a `Step` when that ends the search (a goal reached, or a limit while an eager
    /// search evaluates it).
    fn generate(&mut self, here: Here, a: ActionId, limits: &mut Limits, deadline: Option<Instant>) -> Option<Step> {
        let (task, lazy, id) = (self.task, self.cfg.lazy, here.id);
        self.stats.work += SUCCESSOR_WORK;
        apply(task, &self.current, &task.actions[a as usize], &mut self.next);
        // Deferred evaluation stores a successor only when it is taken out.
        let mut again = false;
        let item = if lazy {
            if self.next == self.current {
                return None;
            }
            again = !self.made.insert(fingerprint(&self.next));
            Item { node: id, action: a }
        } else {
            let (nid, fresh) = self.store.insert(&self.next);
            if !fresh {
                return None;
            }
            self.nodes.push(Node {
                parent: id,
                action: a,
                g: here.g,
                expanded: false,
            });
            Item::node(nid)
        };
        self.stats.generated += 1;
        if self.is_goal(&self.next) {
            let mut plan = self.extract(id);
            plan.push(a);
            return Some(Step::Ended(Status::Solved, plan));
        }
        let is_pref = self.preferred.binary_search(&a).is_ok();
        // Whether the child reaches a landmark next, and (measured now) the landmarks its path
        // reached. A successor made before goes to one list only.
        let mut lm_pref = false;
        if let Some(lm) = self.lm.as_mut()
            && !again
        {
            let LandmarkLists {
                landmarks, here, next, ..
            } = lm;
            lm_pref = landmarks.reaches_next(&self.current, &self.next, here);
            if !lazy {
                landmarks.reached(Some((&self.current, here)), &self.next, next);
                lm.reached.extend_from_slice(&lm.next);
            }
        }
        let (h, tie) = if lazy {
            let disturbance = if self.cfg.disturbance {
                self.closeness.disturbance(&task.actions[a as usize]).min(0xffff)
            } else {
                0
            };
            (here.h, (u32::from(!is_pref) << 16) | disturbance)
        } else {
            if let Some(st) = limits.interrupted(deadline) {
                return Some(Step::Ended(st, vec![]));
            }
            let h = self.closeness.estimate(&self.next, &mut self.scratch_pref);
            self.evaluation();
            if h == INFINITE {
                return None;
            }
            self.improved(h);
            (h, self.closeness.last_additive)
        };
        let count = match self.lm.as_ref() {
            Some(lm) if !lazy => landmark_count(lm.landmarks, &self.goal, &self.next, &lm.next),
            _ => here.landmarks,
        };
        if !lazy {
            self.improved_count(count);
        }
        if again {
            // Most likely made before (a fingerprint can collide, so it is kept): behind every
            // situation of its distance not made before, in one list.
            self.open_all.push(h, tie | AGAIN, item);
            return None;
        }
        self.open_all.push(h, tie, item);
        if self.cfg.explore {
            self.explore.push(h, here.g, item);
        }
        if is_pref {
            self.open_pref.push(h, tie, item);
        }
        if let Some(lm) = self.lm.as_mut() {
            // Equal counts: the closer first, then the closeness lists' own order.
            let tie = (h.min(0x7fff) << 17) | (tie & 0x1_ffff);
            lm.open_all.push(count, tie, item);
            if lm_pref {
                lm.open_pref.push(count, tie, item);
            }
        }
        None
    }

    fn node_of(&mut self, item: Item) -> Option<u32> {
        if item.action == NO_ACTION {
            return Some(item.node);
        }
        let parent = item.node;
        self.current.copy_from_slice(self.store.get(parent));
        apply(
            self.task,
            &self.current,
            &self.task.actions[item.action as usize],
            &mut self.next,
        );
        let (nid, fresh) = self.store.insert(&self.next);
        let g = self.nodes[parent as usize].g + 1;
        if !fresh {
            // Reached again by a shorter path (a deeper way can be taken out first): the
            // plan goes the shorter way. g stays strictly increasing along parent links (the
            // node's children keep their larger g), so no cycle can form.
            let node = &mut self.nodes[nid as usize];
            if g < node.g {
                node.parent = parent;
                node.action = item.action;
                node.g = g;
            }
            return None;
        }
        self.nodes.push(Node {
            parent,
            action: item.action,
            g,
            expanded: false,
        });
        if let Some(lm) = self.lm.as_mut() {
            lm.load_here(parent);
            lm.landmarks
                .reached(Some((&self.current, &lm.here)), &self.next, &mut lm.next);
            lm.reached.extend_from_slice(&lm.next);
        }
        Some(nid)
    }

    /// The next situation to expand. The lists alternate, the goal-activated one first while
    /// boosted; with exploration on, every third pick is a random (distance, depth) group.
    fn pop(&mut self) -> Option<Item> {
        let explore_now = self.cfg.explore && self.turn % 3 == 2 && !self.explore.is_empty();
        if let Some(lm) = self.lm.as_mut()
            && !explore_now
        {
            self.turn += 1;
            // The four lists in turns, the least picked first (FD's alternation).
            let lists = [
                &mut self.open_all,
                &mut self.open_pref,
                &mut lm.open_all,
                &mut lm.open_pref,
            ];
            let k = (0..4)
                .filter(|&k| !lists[k].is_empty())
                .min_by_key(|&k| (lm.picks[k], k))?;
            lm.picks[k] += 1;
            return lists[k].pop();
        }
        let use_pref = !self.open_pref.is_empty() && (self.boost > 0 || self.turn % 2 == 1 || self.open_all.is_empty());
        self.turn += 1;
        if explore_now {
            self.explore.pop()
        } else if use_pref {
            self.boost -= 1;
            self.open_pref.pop()
        } else {
            self.open_all.pop()
        }
    }

    /// A new best distance boosts the goal-activated list.
    fn improved(&mut self, h: u32) {
        if h < self.best {
            self.best = h;
            self.boost += PREFERRED_BOOST;
            self.boost_lists();
        }
    }

    /// A new best landmark count boosts the preferred lists as a new best distance does.
    fn improved_count(&mut self, n: u32) {
        if let Some(lm) = self.lm.as_mut()
            && n < lm.best
        {
            lm.best = n;
            self.boost_lists();
        }
    }

    fn boost_lists(&mut self) {
        if let Some(lm) = self.lm.as_mut() {
            lm.picks[1] -= PREFERRED_BOOST;
            lm.picks[3] -= PREFERRED_BOOST;
        }
    }

    fn tell(&mut self, limits: &mut Limits, id: u32, beside: Beside) {
        let every = limits.progress_every.max(1);
        if let Some(p) = limits.progress.as_mut()
            && self.stats.expanded.is_multiple_of(every)
        {
            p(&Progress {
                expanded: beside.expanded + self.stats.expanded,
                generated: beside.generated + self.stats.generated,
                best_distance: self.best,
                elapsed_ms: beside.started.elapsed().as_secs_f64() * 1000.0,
                level: None,
                goals_open: Some(open_goals(&self.goal, self.store.get(id))),
            });
        }
    }

    fn extract(&self, id: u32) -> Vec<ActionId> {
        path_to(id, |k| {
            let n = &self.nodes[k as usize];
            (n.parent != u32::MAX).then_some((n.parent, n.action))
        })
    }
}

/// The landmark count of `s` reached along a path that reached `reached`, plus the goal's
/// facts `s` has and must not (landmarks are facts to reach; these are not among them).
fn landmark_count(landmarks: &Landmarks, goal: &Goal, s: &[u64], reached: &[u64]) -> u32 {
    landmarks.count(s, reached) + neg_open(goal, s)
}

/// Goal facts `s` has that the goal wants false.
fn neg_open(goal: &Goal, s: &[u64]) -> u32 {
    goal.neg.iter().filter(|&&f| has(s, f)).count() as u32
}

/// Goal facts `s` does not have as the goal wants them.
fn open_goals(goal: &Goal, s: &[u64]) -> u32 {
    goal.pos.iter().filter(|&&f| !has(s, f)).count() as u32 + neg_open(goal, s)
}
