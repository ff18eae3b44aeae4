//! Random maps: a reference solvability check of its own (breadth-first search for the disc
//! on a fine grid, written independently of the planner), then the planner on 200 solvable
//! maps: at least 98 % solved, every plan checked step by step.

use hiermap::engine::plan::PlanStatus;
use hiermap::engine::spatial::generate::{DOMAIN_JSON, random_task};
use hiermap::engine::spatial::{SpatialTask, load, plan_spatial};
use hiermap::engine::validate::spatial::validate_spatial;
use std::collections::VecDeque;
use std::time::Duration;

/// Can the disc get from the start to within tolerance of the goal? Grid of 4 units, a point
/// is free when the disc there touches no wall or table; 8-connected moves.
fn reference_solvable(t: &SpatialTask) -> bool {
    let step = 4.0;
    let n = (t.size.x / step) as i64 + 1;
    let r = t.agent().r;
    let free = |i: i64, j: i64| -> bool {
        let (x, y) = (i as f64 * step, j as f64 * step);
        if i < 0 || j < 0 || i >= n || j >= n {
            return false;
        }
        t.walls.iter().all(|w| {
            let dx = (w.min.x - x).max(0.0).max(x - w.max.x);
            let dy = (w.min.y - y).max(0.0).max(y - w.max.y);
            dx.hypot(dy) >= r
        }) && t
            .objects
            .iter()
            .skip(1)
            .all(|o| (o.pos.x - x).hypot(o.pos.y - y) >= r + o.r)
    };
    let s = (
        (t.agent().pos.x / step).round() as i64,
        (t.agent().pos.y / step).round() as i64,
    );
    let g = t.goal_point.unwrap();
    let mut seen = vec![false; (n * n) as usize];
    let mut q = VecDeque::from([s]);
    seen[(s.1 * n + s.0) as usize] = true;
    while let Some((i, j)) = q.pop_front() {
        if (i as f64 * step - g.x).hypot(j as f64 * step - g.y) <= t.tolerance {
            return true;
        }
        for (di, dj) in [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)] {
            let (a, b) = (i + di, j + dj);
            if free(a, b) && !seen[(b * n + a) as usize] {
                seen[(b * n + a) as usize] = true;
                q.push_back((a, b));
            }
        }
    }
    false
}

#[test]
fn planner_solves_random_solvable_maps() {
    let mut tried = 0;
    let mut solvable = 0;
    let mut solved = 0;
    let mut failures = vec![];
    let mut seed = 0u64;
    while solvable < 200 {
        seed += 1;
        tried += 1;
        let task = load(DOMAIN_JSON, &random_task(seed)).expect("generated tasks load");
        if !reference_solvable(&task) {
            continue;
        }
        solvable += 1;
        let plan = plan_spatial(&task, Some(Duration::from_secs(2)), None, None).expect("no internal error");
        if plan.status == PlanStatus::Solved {
            validate_spatial(&task, &plan).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            solved += 1;
        } else {
            failures.push((seed, plan.status));
        }
    }
    let rate = solved as f64 / solvable as f64;
    println!(
        "random maps: {tried} generated, {solvable} solvable by the reference, {solved} solved ({:.1} %)",
        rate * 100.0
    );
    assert!(rate >= 0.98, "solved {solved}/{solvable}; failures {failures:?}");
}

#[test]
fn generated_tasks_are_deterministic_and_load() {
    assert_eq!(random_task(7), random_task(7));
    assert_ne!(random_task(7), random_task(8));
    let t = load(DOMAIN_JSON, &random_task(7)).unwrap();
    assert_eq!(t.size.x, 729.0);
    assert!(t.walls.len() >= 4);
}
