//! Distances through free space: a fine grid over the map marks where the agent's disc fits
//! (walls, tables and floor blocks inflated by its radius); Dijkstra from a target region
//! gives, for every free cell, the length of the shortest 8-connected path to it. These
//! geodesic distances make the closeness estimate see walls, and the grid doubles as the
//! reference solvability check for random maps.

use super::geometry::EPS;
use super::task::{Kind, SpatialTask};
use nalgebra::Point2;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

pub struct Grid {
    pub step: f64,
    pub nx: usize,
    pub ny: usize,
    pub free: Vec<bool>,
}

/// Cells per map side (the finer, the more exact and the slower).
const CELLS: f64 = 160.0;

impl Grid {
    pub fn new(task: &SpatialTask) -> Self {
        let r = task.agent().r;
        let step = (task.size.x.max(task.size.y) / CELLS).min(r / 2.0).max(0.5);
        let nx = (task.size.x / step).floor() as usize + 1;
        let ny = (task.size.y / step).floor() as usize + 1;
        let mut free = vec![true; nx * ny];
        for j in 0..ny {
            for i in 0..nx {
                let p = Point2::new(i as f64 * step, j as f64 * step);
                let blocked = task.walls.iter().any(|w| w.point_distance(&p) < r - EPS)
                    || task.objects.iter().skip(1).any(|o| {
                        matches!(o.kind, Kind::Table | Kind::Obstacle | Kind::Agent | Kind::Block) && (o.pos - p).norm() < r + o.r - EPS
                    });
                free[j * nx + i] = !blocked;
            }
        }
        Grid { step, nx, ny, free }
    }

    pub fn point(&self, c: usize) -> Point2<f64> {
        Point2::new((c % self.nx) as f64 * self.step, (c / self.nx) as f64 * self.step)
    }

    /// The free cell nearest to `p` (looking a few cells around), if any.
    pub fn cell_of(&self, p: &Point2<f64>) -> Option<usize> {
        let (ci, cj) = ((p.x / self.step).round() as i64, (p.y / self.step).round() as i64);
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

    /// Shortest path lengths from every free cell to the cells where `target` holds.
    pub fn distances(&self, target: impl Fn(&Point2<f64>) -> bool) -> Vec<f64> {
        let n = self.nx * self.ny;
        let mut dist = vec![f64::INFINITY; n];
        let mut heap = BinaryHeap::new();
        for c in 0..n {
            if self.free[c] && target(&self.point(c)) {
                dist[c] = 0.0;
                heap.push(Reverse((0u64, c)));
            }
        }
        let diag = self.step * std::f64::consts::SQRT_2;
        while let Some(Reverse((dq, c))) = heap.pop() {
            let d = dq as f64 / 1000.0;
            if d > dist[c] + 1e-9 {
                continue;
            }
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
                // A diagonal step must not cut a blocked corner.
                if di != 0 && dj != 0 && (!self.free[j as usize * self.nx + a as usize] || !self.free[b as usize * self.nx + i as usize]) {
                    continue;
                }
                let nd = d + if di != 0 && dj != 0 { diag } else { self.step };
                if nd + 1e-9 < dist[nc] {
                    dist[nc] = nd;
                    heap.push(Reverse(((nd * 1000.0) as u64, nc)));
                }
            }
        }
        dist
    }

    /// The distance field's value at `p` (infinite when `p` is nowhere near free space).
    pub fn at(&self, field: &[f64], p: &Point2<f64>) -> f64 {
        match self.cell_of(p) {
            Some(c) => field[c] + (self.point(c) - p).norm(),
            None => f64::INFINITY,
        }
    }
}
