//! Distances through free space: a fine grid over the map marks where the agent's disc fits
//! (walls, tables and floor blocks inflated by its radius); Dijkstra from a target region
//! gives, for every free cell, the length of the shortest 8-connected path to it. These
//! geodesic distances make the closeness estimate see walls, and the grid doubles as the
//! reference solvability check for random maps.

use super::geometry::{EPS, Rect};
use super::task::{Kind, SpatialTask};
use crate::engine::budget::{Budget, Exhausted};
use nalgebra::Point2;

pub struct Grid {
    pub step: f64,
    pub nx: usize,
    pub ny: usize,
    pub free: Vec<bool>,
}

/// Cells per map side (the finer, the more exact and the slower); the cell side also stays
/// between a quarter of the agent's radius and 0.6 of it, so that most passages it fits through
/// show in the grid.
const CELLS: f64 = 100.0;
const MAX_CELLS: f64 = 250_000.0;
/// Most grid points along one side: with [`MAX_CELLS`] this bounds a grid of a long thin map
/// too (about 252,000 points at most, whatever the map, the agent and the numbers in the file).
const MAX_SIDE_CELLS: f64 = 1000.0;

/// The coarsest spacing any grid over a map of `size` may have to keep within the bounds.
fn min_step(size: &nalgebra::Vector2<f64>) -> f64 {
    (size.x * size.y / MAX_CELLS)
        .sqrt()
        .max(size.x.max(size.y) / MAX_SIDE_CELLS)
}

/// The grid points `i` (of `n`, spaced `step`) with `lo <= i·step <= hi`, if any.
fn span(lo: f64, hi: f64, step: f64, n: usize) -> Option<(usize, usize)> {
    let last = (n - 1) as f64;
    let (a, b) = ((lo / step).floor().max(0.0), (hi / step).ceil().min(last));
    (a <= b && b >= 0.0 && a <= last).then_some((a as usize, b as usize))
}

/// Marks blocked (`false`) the points of an `nx`-wide grid within `by` of the rectangle `w`
/// where `blocked` holds: only the points near a wall are visited, so a map of many small
/// walls costs its walls' area, not walls × points.
fn mark_near(
    free: &mut [bool],
    (nx, step): (usize, f64),
    w: &Rect,
    by: f64,
    blocked: impl Fn(&Point2<f64>) -> bool,
    budget: &Budget,
) -> Result<(), Exhausted> {
    let ny = free.len() / nx;
    let (Some((i0, i1)), Some((j0, j1))) = (
        span(w.min.x - by, w.max.x + by, step, nx),
        span(w.min.y - by, w.max.y + by, step, ny),
    ) else {
        return Ok(());
    };
    for j in j0..=j1 {
        for i in i0..=i1 {
            budget.tick()?;
            let c = j * nx + i;
            if free[c] && blocked(&Point2::new(i as f64 * step, j as f64 * step)) {
                free[c] = false;
            }
        }
    }
    Ok(())
}

impl Grid {
    /// No cells: for a space that only replays steps and never estimates distances.
    pub fn empty() -> Self {
        Grid {
            step: 1.0,
            nx: 0,
            ny: 0,
            free: vec![],
        }
    }

    /// The grid of `task`, refused when its points would not fit the budget's memory, stopped
    /// when its time or cancel flag says.
    pub fn new(task: &SpatialTask, budget: &Budget) -> Result<Self, Exhausted> {
        let r = task.agent().r;
        // At most about MAX_CELLS grid points, whatever the map and the agent.
        let step = (task.size.x.max(task.size.y) / CELLS)
            .clamp(r / 4.0, 0.6 * r)
            .max(min_step(&task.size));
        let nx = (task.size.x / step).floor() as usize + 1;
        let ny = (task.size.y / step).floor() as usize + 1;
        let n = nx.saturating_mul(ny);
        budget.charge(n)?;
        let mut free = vec![true; n];
        // A point is blocked where the disc there overlaps a wall or any other object.
        for w in &task.walls {
            budget.tick()?;
            mark_near(&mut free, (nx, step), w, r, |p| w.point_distance(p) < r - EPS, budget)?;
        }
        for o in task.objects.iter().skip(1) {
            let by = r + o.r;
            let around = Rect::new(o.pos.x, o.pos.y, o.pos.x, o.pos.y);
            mark_near(
                &mut free,
                (nx, step),
                &around,
                by,
                |p| (o.pos - p).norm() < by - EPS,
                budget,
            )?;
        }
        Ok(Grid { step, nx, ny, free })
    }

    pub fn point(&self, c: usize) -> Point2<f64> {
        Point2::new((c % self.nx) as f64 * self.step, (c / self.nx) as f64 * self.step)
    }

    /// The free cell nearest to `p` (looking a few cells around), if any.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<usize> {
        let (ci, cj) = ((p.x / self.step).round() as i64, (p.y / self.step).round() as i64);
        // The usual case: the nearest grid point itself is free.
        if ci >= 0 && cj >= 0 && (ci as usize) < self.nx && (cj as usize) < self.ny {
            let c = cj as usize * self.nx + ci as usize;
            if self.free[c] {
                return Some(c);
            }
        }
        let mut best: Option<(f64, usize)> = None;
        for dj in -2..=2i64 {
            for di in -2..=2i64 {
                let (i, j) = (ci + di, cj + dj);
                if i < 0 || j < 0 || i >= self.nx as i64 || j >= self.ny as i64 {
                    continue;
                }
                let c = j as usize * self.nx + i as usize;
                if self.free[c] {
                    let d = (self.point(c) - p).norm();
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, c));
                    }
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// Shortest path lengths from every free cell to the cells where `target` holds
    /// (octile metric: straight steps cost 5 units, diagonal 7; Dial's bucket queue). The
    /// field returned is the caller's to keep and is charged to `budget`.
    pub fn distances(&self, target: impl Fn(&Point2<f64>) -> bool, budget: &Budget) -> Result<Vec<f64>, Exhausted> {
        let n = self.nx * self.ny;
        // The kept field (8 bytes a point), and the work space while it is built: the units
        // (4) and the bucket queue (about 8 more).
        budget.fits(n.saturating_mul(20))?;
        budget.charge(n.saturating_mul(8))?;
        let mut units = vec![u32::MAX; n];
        let mut buckets: Vec<Vec<u32>> = vec![vec![]];
        for (c, u) in units.iter_mut().enumerate() {
            budget.tick()?;
            if self.free[c] && target(&self.point(c)) {
                *u = 0;
                buckets[0].push(c as u32);
            }
        }
        let mut d = 0usize;
        while d < buckets.len() {
            let mut k = 0;
            while k < buckets[d].len() {
                let c = buckets[d][k] as usize;
                k += 1;
                if units[c] as usize != d {
                    continue;
                }
                budget.tick()?;
                let (i, j) = ((c % self.nx) as i64, (c / self.nx) as i64);
                for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= self.nx as i64 || b >= self.ny as i64 {
                        continue;
                    }
                    let nc = b as usize * self.nx + a as usize;
                    if !self.free[nc] {
                        continue;
                    }
                    let diagonal = di != 0 && dj != 0;
                    // A diagonal step must not cut a blocked corner.
                    if diagonal
                        && (!self.free[j as usize * self.nx + a as usize]
                            || !self.free[b as usize * self.nx + i as usize])
                    {
                        continue;
                    }
                    let nd = d + if diagonal { 7 } else { 5 };
                    if (nd as u32) < units[nc] {
                        units[nc] = nd as u32;
                        if nd >= buckets.len() {
                            buckets.resize_with(nd + 1, Vec::new);
                        }
                        buckets[nd].push(nc as u32);
                    }
                }
            }
            d += 1;
        }
        let unit = self.step / 5.0;
        Ok(units
            .into_iter()
            .map(|u| if u == u32::MAX { f64::INFINITY } else { u as f64 * unit })
            .collect())
    }

    /// The distance field's value at `p` (infinite when `p` is nowhere near free space).
    pub fn at(&self, field: &[f64], p: &Point2<f64>) -> f64 {
        match self.cell_of(p) {
            Some(c) => field[c] + (self.point(c) - p).norm(),
            None => f64::INFINITY,
        }
    }
}

/// A proof that a target cannot be reached: on a grid whose points count as free when the
/// disc there keeps `r − step` from every wall and table (blocks can be moved away, so they
/// are ignored), any real path of the disc passes near a chain of 8-adjacent free points. If
/// no such chain joins the start to a target, no plan exists. Returns the index of the first
/// target so cut off.
pub fn cut_off(
    task: &SpatialTask,
    targets: &[(Point2<f64>, f64)],
    budget: &Budget,
) -> Result<Option<usize>, Exhausted> {
    let reach = Reachable::of(task, budget)?;
    Ok(targets.iter().position(|(t, within)| !reach.near(t, *within)))
}

/// The grid points the agent's disc may get to from its start (see [`cut_off`]): an
/// over-estimate, so a point it does not come near is out of its reach for certain.
pub struct Reachable {
    step: f64,
    nx: usize,
    seen: Vec<bool>,
}

impl Reachable {
    /// The grid's spacing for `task` (the coarser, the less the grid tells).
    pub fn step_for(task: &SpatialTask) -> f64 {
        let r = task.agent().r;
        (task.size.x.max(task.size.y) / CELLS)
            .min(r / 2.0)
            .max(min_step(&task.size))
    }

    /// The grid of `task` (see [`cut_off`]), within `budget`.
    pub fn of(task: &SpatialTask, budget: &Budget) -> Result<Self, Exhausted> {
        let r = task.agent().r;
        let step = Self::step_for(task);
        let clearance = r - step;
        let nx = (task.size.x / step).ceil() as usize + 1;
        let ny = (task.size.y / step).ceil() as usize + 1;
        let n = nx.saturating_mul(ny);
        // Free and seen points, and the stack of the fill (4 bytes a point at most).
        budget.fits(n.saturating_mul(6))?;
        let mut free = vec![true; n];
        // A point is blocked where it lies nearer than the clearance to a wall or a table
        // (nothing is, when the clearance is not positive).
        for w in &task.walls {
            budget.tick()?;
            mark_near(
                &mut free,
                (nx, step),
                w,
                clearance,
                |p| w.point_distance(p) < clearance,
                budget,
            )?;
        }
        for o in task.objects.iter().skip(1).filter(|o| o.kind == Kind::Table) {
            let by = clearance + o.r;
            let around = Rect::new(o.pos.x, o.pos.y, o.pos.x, o.pos.y);
            mark_near(&mut free, (nx, step), &around, by, |p| (o.pos - p).norm() < by, budget)?;
        }
        let start = task.agent().pos;
        let (i, j) = (
            (start.x / step).round().clamp(0.0, (nx - 1) as f64) as usize,
            (start.y / step).round().clamp(0.0, (ny - 1) as f64) as usize,
        );
        let s = j * nx + i;
        let mut seen = vec![false; nx * ny];
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(c) = stack.pop() {
            budget.tick()?;
            let (i, j) = ((c % nx) as i64, (c / nx) as i64);
            for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= nx as i64 || b >= ny as i64 {
                    continue;
                }
                let nc = b as usize * nx + a as usize;
                if free[nc] && !seen[nc] {
                    seen[nc] = true;
                    stack.push(nc);
                }
            }
        }
        Ok(Reachable { step, nx, seen })
    }

    /// Can the disc's centre get within `within` of `t`? (Within a grid cell's slack: the
    /// over-estimate [`cut_off`] needs.)
    pub fn near(&self, t: &Point2<f64>, within: f64) -> bool {
        let slack = self.step * std::f64::consts::SQRT_2;
        let within = within + slack;
        let (nx, step) = (self.nx, self.step);
        let ny = self.seen.len() / nx;
        // Only the cells around `t`.
        let range = |c: f64, n: usize| {
            let lo = ((c - within) / step).floor().max(0.0) as usize;
            let hi = (((c + within) / step).ceil().max(0.0) as usize).min(n - 1);
            lo..=hi
        };
        range(t.y, ny).any(|j| {
            range(t.x, nx)
                .any(|i| self.seen[j * nx + i] && (Point2::new(i as f64 * step, j as f64 * step) - t).norm() <= within)
        })
    }

    /// Does the grid reach the point nearest to `p`?
    pub fn seen_at(&self, p: &Point2<f64>) -> bool {
        let ny = self.seen.len() / self.nx;
        let i = (p.x / self.step).round().clamp(0.0, (self.nx - 1) as f64) as usize;
        let j = (p.y / self.step).round().clamp(0.0, (ny - 1) as f64) as usize;
        self.seen[j * self.nx + i]
    }
}
