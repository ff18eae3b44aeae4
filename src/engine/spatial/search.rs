//! Plan synthesis in space: best-first search (weighted A*) over the agent's situations —
//! position, orientation, clarification level, what it holds and where the blocks are —
//! with the paper's actions: move into the faced focus cell, rotate, clarify, abstract,
//! pick-up, put-down. Closeness to the goal is the number of steps a straight-line trip
//! through the remaining errands would take at the best level.

use super::field::Grid;
use super::geometry::{EPS, point_segment_distance, segment_rect_distance};
use super::task::{Kind, SpatialTask, direction_vector};
use crate::engine::budget::{Budget, Exhausted};
use crate::engine::search::Progress;
use nalgebra::{Point2, Vector2};
use rustc_hash::FxHashMap;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BlockAt {
    /// Where the task put it at the start.
    Start,
    Held,
    /// On this table (object index), at the table's centre.
    Table(usize),
}

#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub pos: Point2<f64>,
    pub orientation: usize,
    pub level: u8,
    pub holding: Option<usize>,
    /// Per object index: where a block is (non-blocks: `Start`).
    pub blocks: Vec<BlockAt>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Act {
    Move(usize),
    Rotate(usize),
    Clarify,
    Abstract,
    PickUp(usize),
    /// Block, table.
    PutDown(usize, usize),
}

#[derive(Clone, Debug)]
pub struct Found {
    /// Each step with the state after it.
    pub steps: Vec<(Act, State)>,
    pub expanded: u64,
    pub generated: u64,
    /// How many of the first steps were given to the search rather than found by it (see
    /// [`best_first`]).
    pub seeded: usize,
}

#[derive(Clone, Debug)]
pub enum Outcome {
    Solved(Found),
    Unsolvable { expanded: u64, why: String },
    Timeout { expanded: u64 },
    Cancelled { expanded: u64 },
}

/// The geometry and goal of one task, precomputed for the search.
pub struct Space<'a> {
    pub task: &'a SpatialTask,
    /// Cell sides (x, y) per clarification level; level 0 is a map region.
    pub cell: Vec<Vector2<f64>>,
    /// The goal table of each goal block.
    pub goal_tables: Vec<(usize, usize)>,
    reach: f64,
    grid: Grid,
    /// Geodesic distance fields: to within reach of each object (by index), to the goal point.
    reach_field: Vec<Option<Vec<f64>>>,
    goal_field: Option<Vec<f64>>,
    /// Geodesic distance between errands: from within reach of object a to within reach of b.
    between: rustc_hash::FxHashMap<(usize, usize), f64>,
    /// From within reach of object a to the goal point.
    to_goal: Vec<f64>,
    /// Every block's object index.
    block_ids: Vec<usize>,
}

/// Finest clarification level: cells stay at least this wide.
const MIN_CELL: f64 = 1.0;
const MAX_LEVELS: usize = 7;
pub const WEIGHT: f64 = 5.0;

/// Why a space for the search was not built.
#[derive(Clone, Debug, PartialEq)]
pub enum Unbuilt {
    /// The goal asks what no plan can do (why, in words).
    Unsolvable(String),
    /// The budget ran out while the distance fields were computed.
    Exhausted(Exhausted),
}

impl From<Exhausted> for Unbuilt {
    fn from(x: Exhausted) -> Self {
        Unbuilt::Exhausted(x)
    }
}

impl<'a> Space<'a> {
    /// The space without distance fields: enough to replay and check steps (a precedent),
    /// not to search (closeness falls back to straight lines).
    pub fn for_replay(task: &'a SpatialTask) -> Result<Self, String> {
        Self::build(task, None).map_err(|e| match e {
            Unbuilt::Unsolvable(why) => why,
            Unbuilt::Exhausted(x) => x.to_string(),
        })
    }

    /// The space for a search, without a time limit (the default memory allowance).
    pub fn new(task: &'a SpatialTask) -> Result<Self, String> {
        Self::within(task, &Budget::unlimited()).map_err(|e| match e {
            Unbuilt::Unsolvable(why) => why,
            Unbuilt::Exhausted(x) => x.to_string(),
        })
    }

    /// The space for a search, its distance fields computed within `budget`.
    pub fn within(task: &'a SpatialTask, budget: &Budget) -> Result<Self, Unbuilt> {
        Self::build(task, Some(budget))
    }

    fn build(task: &'a SpatialTask, fields: Option<&Budget>) -> Result<Self, Unbuilt> {
        let mut cell = vec![task.size / 3.0];
        while cell.len() < MAX_LEVELS {
            let next = cell.last().unwrap() / 3.0;
            if next.x.min(next.y) < MIN_CELL {
                break;
            }
            cell.push(next);
        }
        let mut goal_tables = vec![];
        for &(b, p) in task.goal_blocks.iter().filter(|(b, _)| task.goal_holding != Some(*b)) {
            let rb = task.objects[b].r;
            let t = task
                .objects
                .iter()
                .enumerate()
                .filter(|(_, o)| o.kind == Kind::Table)
                .find(|(_, o)| (o.pos - p).norm() <= rb + EPS)
                .map(|(i, _)| i);
            match t {
                Some(t) => goal_tables.push((b, t)),
                None if (task.objects[b].pos - p).norm() <= rb + EPS => {} // already there
                None => {
                    return Err(Unbuilt::Unsolvable(format!(
                        "the goal puts {} at ({:.1}, {:.1}), where no table stands: a block can only rest on a table",
                        task.objects[b].name, p.x, p.y
                    )));
                }
            }
        }
        let reach = 4.0 * task.agent().r;
        let block_ids = (0..task.objects.len())
            .filter(|&i| task.objects[i].kind == Kind::Block)
            .collect();
        let Some(budget) = fields else {
            return Ok(Space {
                task,
                cell,
                goal_tables,
                reach,
                grid: Grid::empty(),
                reach_field: vec![None; task.objects.len()],
                goal_field: None,
                between: Default::default(),
                to_goal: vec![0.0; task.objects.len()],
                block_ids,
            });
        };
        let grid = Grid::new(task, budget)?;
        let r = task.agent().r;
        let mut reach_field: Vec<Option<Vec<f64>>> = vec![None; task.objects.len()];
        let mut wanted: Vec<usize> = vec![];
        for &(b, tb) in &goal_tables {
            wanted.push(b);
            wanted.push(tb);
        }
        wanted.sort_unstable();
        wanted.dedup();
        for &o in &wanted {
            let (c, ro) = (task.objects[o].pos, task.objects[o].r);
            reach_field[o] = Some(grid.distances(|p| (p - c).norm() - r - ro <= reach, budget)?);
        }
        // Seeds within the tolerance, or at least the grid points around the goal point.
        let seed = task.tolerance.max(grid.step * std::f64::consts::SQRT_2);
        let goal_field = match task.goal_point {
            Some(g) => Some(grid.distances(|p| (p - g).norm() <= seed, budget)?),
            None => None,
        };
        let mut between = rustc_hash::FxHashMap::default();
        let mut to_goal = vec![0.0; task.objects.len()];
        for &a in &wanted {
            let (ca, ra) = (task.objects[a].pos, task.objects[a].r);
            let mut near_a: Vec<usize> = vec![];
            for c in 0..grid.free.len() {
                budget.tick()?;
                if grid.free[c] && (grid.point(c) - ca).norm() - r - ra <= reach {
                    near_a.push(c);
                }
            }
            let min_over = |f: &[f64]| -> Result<f64, Exhausted> {
                let mut m = f64::INFINITY;
                for &c in &near_a {
                    budget.tick()?;
                    m = m.min(f[c]);
                }
                Ok(m)
            };
            // Where the grid sees no way, the straight line stands in (see `to_reach`).
            for &b in &wanted {
                if let Some(f) = &reach_field[b] {
                    let straight =
                        ((task.objects[b].pos - ca).norm() - 2.0 * r - ra - task.objects[b].r - 2.0 * reach).max(0.0);
                    between.insert((a, b), Some(min_over(f)?).filter(|d| d.is_finite()).unwrap_or(straight));
                }
            }
            let straight_goal = task
                .goal_point
                .map_or(0.0, |g| ((g - ca).norm() - r - ra - reach - task.tolerance).max(0.0));
            to_goal[a] = match &goal_field {
                Some(f) => Some(min_over(f)?).filter(|d| d.is_finite()).unwrap_or(straight_goal),
                None => 0.0,
            };
        }
        Ok(Space {
            task,
            cell,
            goal_tables,
            reach,
            grid,
            reach_field,
            goal_field,
            between,
            to_goal,
            block_ids,
        })
    }

    /// Geodesic distance from `p` to within reach of object `o` (straight line if unknown).
    fn to_reach(&self, p: &Point2<f64>, o: usize) -> f64 {
        let t = self.task;
        let straight = ((t.objects[o].pos - p).norm() - t.agent().r - t.objects[o].r - self.reach).max(0.0);
        match &self.reach_field[o] {
            // Where the grid sees no way (a passage narrower than its cells), the straight line.
            Some(f) => Some(self.grid.at(f, p)).filter(|d| d.is_finite()).unwrap_or(straight),
            None => straight,
        }
    }

    pub fn start(&self) -> State {
        let t = self.task;
        let mut blocks = vec![BlockAt::Start; t.objects.len()];
        for (b, o) in t.objects.iter().enumerate().filter(|(_, o)| o.kind == Kind::Block) {
            if let Some(tb) = t
                .objects
                .iter()
                .position(|x| x.kind == Kind::Table && (x.pos - o.pos).norm() <= o.r + EPS)
            {
                blocks[b] = BlockAt::Table(tb);
            }
        }
        if let Some(h) = t.start_holding {
            blocks[h] = BlockAt::Held;
        }
        State {
            pos: t.agent().pos,
            orientation: t.start_orientation,
            level: 0,
            holding: t.start_holding,
            blocks,
        }
    }

    pub fn block_pos(&self, s: &State, b: usize) -> Point2<f64> {
        match s.blocks[b] {
            BlockAt::Start => self.task.objects[b].pos,
            BlockAt::Held => s.pos,
            BlockAt::Table(t) => self.task.objects[t].pos,
        }
    }

    /// Is the straight move of the agent's disc from `a` to `b` free?
    pub fn free_move(&self, s: &State, a: &Point2<f64>, b: &Point2<f64>) -> bool {
        let t = self.task;
        let r = t.agent().r;
        if b.x < -EPS || b.y < -EPS || b.x > t.size.x + EPS || b.y > t.size.y + EPS {
            return false;
        }
        // Only walls near the swept box need the exact distance.
        let (lo_x, hi_x, lo_y, hi_y) = (a.x.min(b.x) - r, a.x.max(b.x) + r, a.y.min(b.y) - r, a.y.max(b.y) + r);
        let near =
            |w: &&super::geometry::Rect| w.max.x >= lo_x && w.min.x <= hi_x && w.max.y >= lo_y && w.min.y <= hi_y;
        if t.walls
            .iter()
            .filter(near)
            .any(|w| segment_rect_distance(a, b, w) < r - EPS)
        {
            return false;
        }
        t.objects.iter().enumerate().skip(1).all(|(i, o)| {
            let p = match o.kind {
                Kind::Block if s.blocks[i] == BlockAt::Held => return true,
                Kind::Block => self.block_pos(s, i),
                _ => o.pos,
            };
            point_segment_distance(&p, a, b) >= r + o.r - EPS
        })
    }

    fn gap(&self, s: &State, o: usize, p: &Point2<f64>) -> f64 {
        (p - s.pos).norm() - self.task.agent().r - self.task.objects[o].r
    }

    pub fn is_goal(&self, s: &State) -> bool {
        let t = self.task;
        t.goal_point.is_none_or(|g| (s.pos - g).norm() <= t.tolerance + EPS)
            && t.goal_orientation.is_none_or(|o| o == s.orientation)
            && s.holding == t.goal_holding
            && self
                .goal_tables
                .iter()
                .all(|&(b, tb)| s.blocks[b] == BlockAt::Table(tb))
    }

    /// Steps to cover distance `d` starting at `level`, choosing the best level.
    fn moves(&self, d: f64, level: u8) -> f64 {
        if d <= 0.0 {
            return 0.0;
        }
        (0..self.cell.len())
            .map(|l| (l as f64 - level as f64).abs() + (d / (self.cell[l].min() * std::f64::consts::SQRT_2)).ceil())
            .fold(f64::INFINITY, f64::min)
    }

    /// Closeness: the steps of the remaining errands (reach a block, carry it to its table,
    /// go to the goal point), each leg a shortest path through free space.
    pub fn closeness(&self, s: &State) -> f64 {
        let t = self.task;
        let mut h = 0.0;
        let mut level = s.level;
        let mut leg = |d: f64, h: &mut f64| {
            // The grid may miss a passage only a little wider than the agent: count such a
            // leg as long, not as impossible, so the estimate still orders situations.
            let d = if d.is_finite() {
                d
            } else {
                self.task.size.x + self.task.size.y
            };
            *h += self.moves(d, level);
            if d > 0.0 {
                level = 0;
            }
        };
        let pending: Vec<(usize, usize)> = self
            .goal_tables
            .iter()
            .copied()
            .filter(|&(b, tb)| s.blocks[b] != BlockAt::Table(tb))
            .collect();
        // Where the agent stands, as an errand: None = its own position.
        let mut at: Option<usize> = None;
        if let Some(held) = s.holding {
            match pending.iter().find(|(b, _)| *b == held) {
                Some(&(_, tb)) => {
                    leg(self.to_reach(&s.pos, tb), &mut h);
                    h += 1.0;
                    at = Some(tb);
                }
                None if t.goal_holding != Some(held) => h += 1.0,
                None => {}
            }
        }
        for &(b, tb) in pending.iter().filter(|(b, _)| Some(*b) != s.holding) {
            // The block is where it started or on some other table.
            let from = match s.blocks[b] {
                BlockAt::Table(x) if self.reach_field[x].is_some() => x,
                _ => b,
            };
            let d = match at {
                None => self.to_reach(&s.pos, from),
                Some(a) => self.between.get(&(a, from)).copied().unwrap_or(f64::INFINITY),
            };
            leg(d, &mut h);
            leg(self.between.get(&(from, tb)).copied().unwrap_or(f64::INFINITY), &mut h);
            h += 2.0;
            at = Some(tb);
        }
        if let Some(g) = t.goal_point {
            let straight = ((g - s.pos).norm() - t.tolerance).max(0.0);
            let d = match (at, &self.goal_field) {
                (None, Some(f)) => Some(self.grid.at(f, &s.pos))
                    .filter(|d| d.is_finite())
                    .unwrap_or(straight),
                (Some(a), _) => self.to_goal[a],
                // A space without distance fields: the straight line.
                (None, None) => straight,
            };
            leg(d, &mut h);
        }
        if t.goal_orientation.is_some_and(|o| o != s.orientation) {
            h += 1.0;
        }
        h
    }

    fn key(&self, s: &State) -> Key {
        let q = |v: f64| (v * 1000.0).round() as i64;
        // Where every block is (Start 0, Held 1, Table t + 2) — moving a block that the goal
        // does not name changes the situation too — packed without allocation for up to 8.
        let code = |b: usize| match s.blocks[b] {
            BlockAt::Start => 0u16,
            BlockAt::Held => 1,
            BlockAt::Table(t) => t as u16 + 2,
        };
        let blocks = if self.block_ids.len() <= 8 {
            BlocksKey::Packed(
                self.block_ids
                    .iter()
                    .enumerate()
                    .fold(0u128, |acc, (i, &b)| acc | (code(b) as u128) << (16 * i)),
            )
        } else {
            BlocksKey::Many(self.block_ids.iter().map(|&b| code(b)).collect())
        };
        (
            q(s.pos.x),
            q(s.pos.y),
            s.orientation as u8,
            s.level,
            s.holding.map_or(255, |h| h as u8),
            blocks,
        )
    }

    /// Can the agent, empty-handed, pick up block `b`?
    fn can_pick(&self, s: &State, b: usize) -> bool {
        s.holding.is_none()
            && self.task.objects[b].kind == Kind::Block
            && s.blocks[b] != BlockAt::Held
            && self.gap(s, b, &self.block_pos(s, b)) <= self.reach + EPS
    }

    /// The table the held block would go on: the nearest, if within reach.
    fn put_table(&self, s: &State) -> Option<usize> {
        let (tb, o) = self
            .task
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.kind == Kind::Table)
            .min_by(|x, y| (x.1.pos - s.pos).norm().total_cmp(&(y.1.pos - s.pos).norm()))?;
        (self.gap(s, tb, &o.pos) <= self.reach + EPS).then_some(tb)
    }

    /// One step by the domain's rules, or `None` where it does not apply. `to_goal` marks a
    /// move onto the goal point (off the cells' lattice).
    pub fn apply(&self, s: &State, a: Act, to_goal: bool) -> Option<State> {
        let c = self.effect(s, a, to_goal)?;
        let applies = match a {
            // The agent moves into the cell it faces, along a free line; a move onto the
            // goal point ends within the focus cell's reach.
            Act::Move(d) => {
                s.orientation == d
                    && (!to_goal || (c.pos - s.pos).norm() <= self.cell[s.level as usize].norm() + EPS)
                    && self.free_move(s, &s.pos, &c.pos)
            }
            Act::Rotate(_) | Act::Clarify | Act::Abstract => true,
            Act::PickUp(b) => self.can_pick(s, b),
            Act::PutDown(b, tb) => s.holding == Some(b) && self.put_table(s) == Some(tb),
        };
        applies.then_some(c)
    }

    /// What a step would change, whether or not its conditions hold (the situation a
    /// precedent's step would lead to, to see where the precedent could be rejoined); `None`
    /// only where the step means nothing here (no finer or coarser level, no goal point).
    pub fn effect(&self, s: &State, a: Act, to_goal: bool) -> Option<State> {
        let mut c = s.clone();
        match a {
            Act::Move(d) => {
                c.pos = if to_goal {
                    self.task.goal_point?
                } else {
                    let (v, step) = (direction_vector(d), self.cell[s.level as usize]);
                    s.pos + Vector2::new(v.x * step.x, v.y * step.y)
                };
            }
            Act::Rotate(d) => c.orientation = d,
            Act::Clarify => {
                if (s.level as usize) + 1 >= self.cell.len() {
                    return None;
                }
                c.level += 1;
            }
            Act::Abstract => c.level = s.level.checked_sub(1)?,
            Act::PickUp(b) => {
                if self.task.objects[b].kind != Kind::Block {
                    return None;
                }
                c.holding = Some(b);
                c.blocks[b] = BlockAt::Held;
            }
            Act::PutDown(b, tb) => {
                if self.task.objects[tb].kind != Kind::Table {
                    return None;
                }
                c.holding = None;
                c.blocks[b] = BlockAt::Table(tb);
            }
        }
        Some(c)
    }

    /// Does `s` stand where `t` does, holding and placing the same (orientation aside)?
    pub fn same_place(&self, s: &State, t: &State) -> bool {
        let (a, b) = (self.key(s), self.key(t));
        (a.0, a.1, a.3, a.4) == (b.0, b.1, b.3, b.4) && a.5 == b.5
    }

    /// Are two situations the same for the search (position to 1/1000, orientation, level,
    /// holding, blocks)?
    pub fn same(&self, s: &State, t: &State) -> bool {
        self.key(s) == self.key(t)
    }

    /// Steps from `s` to the place of `t` over open floor: the level changes and the moves
    /// at the best level (a diagonal move covers a cell in x and in y).
    pub fn steps_between(&self, s: &State, t: &State) -> f64 {
        let d = t.pos - s.pos;
        if d.x.abs() < 1e-6 && d.y.abs() < 1e-6 {
            return (s.level as f64 - t.level as f64).abs();
        }
        (0..self.cell.len())
            .map(|l| {
                let c = self.cell[l];
                let moves = (d.x.abs() / c.x - 1e-6).ceil().max((d.y.abs() / c.y - 1e-6).ceil());
                (l as f64 - s.level as f64).abs() + (l as f64 - t.level as f64).abs() + moves
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Steps from `s` to the place of `t` when what the agent holds or where the blocks are
    /// differ: the errands in between (the held block to the table `t` has it on, each
    /// other block that differs fetched from where it is and, unless `t` holds it, put on
    /// its table; each errand a pick-up or a put-down within reach), then the way to `t` —
    /// each leg a straight line at the best level. Equal to [`Self::steps_between`] where
    /// nothing differs.
    pub fn errands_between(&self, s: &State, t: &State) -> f64 {
        let r = self.task.agent().r;
        let mut h = 0.0;
        let mut at = s.pos;
        let mut level = s.level;
        let mut leg = |to: Point2<f64>, gap: f64, h: &mut f64, at: &mut Point2<f64>| {
            let d = ((to - *at).norm() - gap).max(0.0);
            *h += self.moves(d, level) + 1.0;
            if d > 0.0 {
                level = 0;
                *at = to + (*at - to) * (gap / (to - *at).norm().max(EPS)).min(1.0);
            }
        };
        let within = |o: usize| r + self.task.objects[o].r + self.reach;
        let table_of = |b: usize| match t.blocks[b] {
            BlockAt::Table(tb) => Some(tb),
            _ => None,
        };
        // The block held now, if `t` does not hold it: onto its table there.
        if let Some(b) = s.holding
            && t.holding != Some(b)
            && let Some(tb) = table_of(b)
        {
            leg(self.task.objects[tb].pos, within(tb), &mut h, &mut at);
        }
        for &b in &self.block_ids {
            if s.blocks[b] == t.blocks[b] || s.blocks[b] == BlockAt::Held {
                continue;
            }
            leg(self.block_pos(s, b), within(b), &mut h, &mut at);
            if let Some(tb) = table_of(b) {
                leg(self.task.objects[tb].pos, within(tb), &mut h, &mut at);
            }
        }
        if h == 0.0 {
            return self.steps_between(s, t);
        }
        let mut x = t.clone();
        x.pos = at;
        x.level = level;
        h + self.steps_between(&x, t)
    }

    /// Steps from `s` to within reach of object `o` (a block where it lies now) over open
    /// floor, ending at `level`: the level changes and the moves at the best level.
    pub fn steps_to_reach(&self, s: &State, o: usize, level: u8) -> f64 {
        let p = match self.task.objects[o].kind {
            Kind::Block => self.block_pos(s, o),
            _ => self.task.objects[o].pos,
        };
        let d = (self.gap(s, o, &p) - self.reach).max(0.0);
        if d <= 0.0 {
            return (s.level as f64 - level as f64).abs();
        }
        (0..self.cell.len())
            .map(|l| {
                let moves = (d / (self.cell[l].min() * std::f64::consts::SQRT_2)).ceil();
                (l as f64 - s.level as f64).abs() + (l as f64 - level as f64).abs() + moves
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Is this move's target the goal point rather than a lattice cell?
    pub fn onto_goal(&self, before: &State, after: &State) -> bool {
        let step = self.cell[before.level as usize];
        let lattice = (0..8).any(|d| {
            let v = direction_vector(d);
            (before.pos + Vector2::new(v.x * step.x, v.y * step.y) - after.pos).norm() < 1e-6
        });
        !lattice && self.task.goal_point.is_some_and(|g| (g - after.pos).norm() < 1e-6)
    }

    /// Successors: each a list of steps (rotate-then-move counts two) and the final state.
    fn successors(&self, s: &State, out: &mut Vec<(Vec<(Act, State)>, u32)>) {
        out.clear();
        let t = self.task;
        let step = self.cell[s.level as usize];
        for d in 0..8 {
            let v = direction_vector(d);
            let to = s.pos + Vector2::new(v.x * step.x, v.y * step.y);
            if self.free_move(s, &s.pos, &to) {
                out.push(turn_and_move(s, d, to));
            }
        }
        if (s.level as usize) + 1 < self.cell.len() {
            let mut c = s.clone();
            c.level += 1;
            out.push((vec![(Act::Clarify, c)], 1));
        }
        if s.level > 0 {
            let mut c = s.clone();
            c.level -= 1;
            out.push((vec![(Act::Abstract, c)], 1));
        }
        match s.holding {
            None => {
                for b in 0..t.objects.len() {
                    if self.can_pick(s, b) {
                        let mut c = s.clone();
                        c.holding = Some(b);
                        c.blocks[b] = BlockAt::Held;
                        out.push((vec![(Act::PickUp(b), c)], 1));
                    }
                }
            }
            Some(b) => {
                if let Some(tb) = self.put_table(s) {
                    let mut c = s.clone();
                    c.holding = None;
                    c.blocks[b] = BlockAt::Table(tb);
                    out.push((vec![(Act::PutDown(b, tb), c)], 1));
                }
            }
        }
        if let Some(o) = t.goal_orientation
            && o != s.orientation
            && t.goal_point.is_none_or(|g| (s.pos - g).norm() <= t.tolerance + EPS)
        {
            let mut c = s.clone();
            c.orientation = o;
            out.push((vec![(Act::Rotate(o), c)], 1));
        }
        // The goal point inside the focus cells but off the cells' lattice: one straight move
        // onto it, in the orientation closest to its bearing.
        if let Some(g) = t.goal_point {
            let d = g - s.pos;
            let dist = d.norm();
            if dist > t.tolerance + EPS && dist <= step.norm() + EPS && self.free_move(s, &s.pos, &g) {
                let dir = (0..8)
                    .max_by(|&a, &b| {
                        direction_vector(a)
                            .normalize()
                            .dot(&d)
                            .total_cmp(&direction_vector(b).normalize().dot(&d))
                    })
                    .unwrap();
                out.push(turn_and_move(s, dir, g));
            }
        }
    }
}

/// A move in direction `d` to `to`, preceded by a rotation when the agent faces elsewhere;
/// with its cost in steps.
fn turn_and_move(s: &State, d: usize, to: Point2<f64>) -> (Vec<(Act, State)>, u32) {
    let mut seq = vec![];
    let mut cur = s.clone();
    if d != s.orientation {
        cur.orientation = d;
        seq.push((Act::Rotate(d), cur.clone()));
    }
    cur.pos = to;
    seq.push((Act::Move(d), cur));
    let n = seq.len() as u32;
    (seq, n)
}

/// Duplicate detection key: position (to 1/1000), orientation, level, holding, goal blocks.
type Key = (i64, i64, u8, u8, u8, BlocksKey);

#[derive(Clone, PartialEq, Eq, Hash)]
enum BlocksKey {
    Packed(u128),
    Many(Vec<u16>),
}

/// A search node: its parent and the one or two actions (rotate, then move) that led here;
/// the situation itself sits in `states` under the same index.
struct Node {
    parent: u32,
    acts: [Option<Act>; 2],
    g: u32,
}

/// Most situations one spatial search keeps (about 100 MB); beyond, it stops as at the time
/// limit.
pub const MAX_NODES: usize = 250_000;

/// Weighted A* from the start situation.
pub fn search(
    space: &Space,
    time: Option<Duration>,
    node_limit: Option<u64>,
    cancel: Option<&AtomicBool>,
    progress: Option<&dyn Fn(&Progress)>,
) -> Outcome {
    search_within(space, &Budget::new(time, cancel, None), node_limit, progress)
}

/// Weighted A* from the start situation within `budget` (its time, cancel flag and memory).
pub fn search_within(
    space: &Space,
    budget: &Budget,
    node_limit: Option<u64>,
    progress: Option<&dyn Fn(&Progress)>,
) -> Outcome {
    let limits = Limits {
        nodes: node_limit,
        weight: None,
        progress,
        budget: Some(budget),
        ..Default::default()
    };
    best_first(
        space,
        &space.start(),
        &[],
        |s| space.closeness(s),
        |s| space.is_goal(s),
        limits,
    )
}

/// The bounds of one search.
#[derive(Clone, Copy, Default)]
pub struct Limits<'c> {
    pub time: Option<Duration>,
    pub nodes: Option<u64>,
    pub cancel: Option<&'c AtomicBool>,
    /// The estimate's weight (`None`: the planner's, [`WEIGHT`]).
    pub weight: Option<f64>,
    /// Told of the search every 256 expansions (for live views).
    pub progress: Option<&'c dyn Fn(&Progress)>,
    /// The run's budget: its time, cancel flag and memory hold in the search too.
    pub budget: Option<&'c Budget<'c>>,
}

/// About the bytes one situation the search keeps takes (its node, state, key and queue
/// entry), beside its blocks' places (`BlockAt` per object).
const NODE_BYTES: usize = 200;

/// Weighted A* from `start` and from every situation of `prefix` (steps already taken from
/// `start`, each with the state after it; entering the search at the k-th costs k steps) to
/// a situation where `done` holds, ordered by `estimate` (steps still to go). The found
/// steps begin with the prefix steps the way leaves from ([`Found::seeded`] of them).
pub fn best_first(
    space: &Space,
    start: &State,
    prefix: &[(Act, State)],
    estimate: impl Fn(&State) -> f64,
    done: impl Fn(&State) -> bool,
    limits: Limits,
) -> Outcome {
    let t0 = Instant::now();
    let mut nodes: Vec<Node> = vec![Node {
        parent: u32::MAX,
        acts: [None, None],
        g: 0,
    }];
    let mut states: Vec<State> = vec![start.clone()];
    let mut best_g: FxHashMap<Key, u32> = FxHashMap::default();
    best_g.insert(space.key(start), 0);
    let mut open = BinaryHeap::new();
    let weight = limits.weight.unwrap_or(WEIGHT);
    let key_f = |g: u32, h: f64| ((g as f64 + weight * h) * 1000.0) as u64;
    let h0 = estimate(start);
    open.push(Reverse((key_f(0, h0), (h0 * 1000.0) as u64, 0u64, 0u32)));
    let mut seq = 0u64;
    // The prefix: a chain of nodes, each open as a place to leave the given way from.
    for (a, s) in prefix {
        let id = nodes.len() as u32;
        let g = id;
        let k = space.key(s);
        if best_g.get(&k).is_none_or(|&bg| bg > g) {
            best_g.insert(k, g);
        }
        nodes.push(Node {
            parent: id - 1,
            acts: [Some(*a), None],
            g,
        });
        states.push(s.clone());
        let h = estimate(s);
        seq += 1;
        open.push(Reverse((key_f(g, h), (h * 1000.0) as u64, seq, id)));
    }
    let seeds = prefix.len() as u32;
    let mut expanded = 0u64;
    let mut generated = 0u64;
    let mut best_h = h0;
    let mut succ = vec![];
    let node_bytes = NODE_BYTES + std::mem::size_of::<BlockAt>() * space.task.objects.len();
    while let Some(Reverse((_, _, _, id))) = open.pop() {
        if let Some(b) = limits.budget {
            match b.tick() {
                Ok(()) => {}
                Err(Exhausted::Cancelled) => return Outcome::Cancelled { expanded },
                Err(_) => return Outcome::Timeout { expanded },
            }
        }
        let s = states[id as usize].clone();
        let g = nodes[id as usize].g;
        if best_g.get(&space.key(&s)).is_some_and(|&bg| bg < g) {
            continue;
        }
        if done(&s) {
            let mut path = vec![];
            let mut x = id;
            while x != 0 {
                path.push(x);
                x = nodes[x as usize].parent;
            }
            let seeded = path.iter().filter(|&&x| x <= seeds).count();
            let mut steps: Vec<(Act, State)> = vec![];
            for &x in path.iter().rev() {
                let n = &nodes[x as usize];
                // A rotation before a move: the parent's situation with the new orientation.
                if let [Some(Act::Rotate(d)), Some(_)] = n.acts {
                    let mut mid = states[n.parent as usize].clone();
                    mid.orientation = d;
                    steps.push((Act::Rotate(d), mid));
                }
                let last = n.acts[1].or(n.acts[0]).expect("a node has an action");
                steps.push((last, states[x as usize].clone()));
            }
            return Outcome::Solved(Found {
                steps,
                expanded,
                generated,
                seeded,
            });
        }
        expanded += 1;
        if expanded.is_multiple_of(256) {
            if let Some(tell) = limits.progress {
                tell(&Progress {
                    expanded,
                    generated,
                    best_distance: best_h.max(0.0).ceil() as u32,
                    elapsed_ms: t0.elapsed().as_secs_f64() * 1000.0,
                    level: Some(s.level as u32),
                    goals_open: None,
                });
            }
            if limits.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                return Outcome::Cancelled { expanded };
            }
            if limits.time.is_some_and(|tl| t0.elapsed() >= tl) {
                return Outcome::Timeout { expanded };
            }
            if limits
                .budget
                .is_some_and(|b| b.fits(nodes.len().saturating_mul(node_bytes)).is_err())
            {
                return Outcome::Timeout { expanded };
            }
        }
        if limits.nodes.is_some_and(|n| expanded >= n) || nodes.len() >= MAX_NODES {
            return Outcome::Timeout { expanded };
        }
        space.successors(&s, &mut succ);
        for (steps, cost) in succ.drain(..) {
            let ns = steps.last().unwrap().1.clone();
            let ng = g + cost;
            let k = space.key(&ns);
            if best_g.get(&k).is_some_and(|&bg| bg <= ng) {
                continue;
            }
            best_g.insert(k, ng);
            generated += 1;
            let h = estimate(&ns);
            best_h = best_h.min(h);
            seq += 1;
            let nid = nodes.len() as u32;
            let acts = match steps.as_slice() {
                [(a, _)] => [Some(*a), None],
                [(a, _), (b, _)] => [Some(*a), Some(*b)],
                _ => unreachable!("successors are one or two steps"),
            };
            nodes.push(Node {
                parent: id,
                acts,
                g: ng,
            });
            states.push(ns);
            open.push(Reverse((key_f(ng, h), (h * 1000.0) as u64, seq, nid)));
        }
    }
    Outcome::Unsolvable {
        expanded,
        why: format!("every situation reachable by moves of the focus cells was tried ({expanded} expanded)"),
    }
}
