//! An independent check of a spatial plan: replays the steps' states against the map with
//! the rules of the spatial domain (straight moves of the disc clear of walls, tables, floor
//! blocks and the other agents; only moves change the position; reach for pick-up and
//! put-down; the exact goal). For a coalition each step is its agent's: every agent keeps
//! its own position, heading and hands, stays within its area and carries only the blocks
//! its capabilities allow.

use crate::engine::budget::{Budget, Exhausted};
use crate::engine::plan::{Plan, StepKind};
use crate::engine::spatial::geometry::{EPS, Rect, point_segment_distance, segment_rect_distance};
use crate::engine::spatial::task::{Kind, SpatialTask, direction_index};
use nalgebra::Point2;
use std::cell::Cell;

/// One agent as the check follows it.
struct Agent<'a> {
    name: &'a str,
    object: usize,
    orientation: usize,
    held: Option<usize>,
    goal_point: Option<Point2<f64>>,
    goal_orientation: Option<usize>,
    goal_holding: Option<usize>,
    fences: &'a [Rect],
    carries: Option<&'a [usize]>,
}

fn agents(task: &SpatialTask) -> Vec<Agent<'_>> {
    if task.team.is_empty() {
        return vec![Agent {
            name: &task.agent_name,
            object: 0,
            orientation: task.start_orientation,
            held: task.start_holding,
            goal_point: task.goal_point,
            goal_orientation: task.goal_orientation,
            goal_holding: task.goal_holding,
            fences: &[],
            carries: None,
        }];
    }
    task.team
        .iter()
        .map(|m| Agent {
            name: &m.name,
            object: m.object,
            orientation: m.start_orientation,
            held: m.start_holding,
            goal_point: m.goal_point,
            goal_orientation: m.goal_orientation,
            goal_holding: m.goal_holding,
            fences: &m.fences,
            carries: m.carries.as_deref(),
        })
        .collect()
}

/// `Ok(())` if the plan is valid, else the first fault.
pub fn validate_spatial(task: &SpatialTask, plan: &Plan) -> Result<(), String> {
    let stopped = Cell::new(None);
    check(task, plan, &Budget::unlimited(), &stopped)
}

/// [`validate_spatial`] within `budget`: `Err` when its time, cancel flag or memory ran out
/// before the check was done (a plan of very many steps on a map of very many walls).
pub fn validate_spatial_within(
    task: &SpatialTask,
    plan: &Plan,
    budget: &Budget,
) -> Result<Result<(), String>, Exhausted> {
    let stopped = Cell::new(None);
    let verdict = check(task, plan, budget, &stopped);
    match stopped.get() {
        Some(why) => Err(why),
        None => Ok(verdict),
    }
}

/// The check; a budget that runs out is told through `stopped` (its verdict then is none).
fn check(task: &SpatialTask, plan: &Plan, budget: &Budget, stopped: &Cell<Option<Exhausted>>) -> Result<(), String> {
    let mut team = agents(task);
    let mut at: Vec<Point2<f64>> = task.objects.iter().map(|o| o.pos).collect();
    let several = team.len() > 1;
    for st in plan.steps.iter().filter(|s| s.kind == StepKind::Action) {
        if let Err(why) = budget.tick() {
            stopped.set(Some(why));
            return Err(why.to_string());
        }
        let n = st.index;
        // A single agent's steps may name it any way ("I", its name); a coalition's must
        // name one of its agents.
        let k = if several {
            team.iter()
                .position(|a| a.name == st.agent)
                .ok_or_else(|| format!("step {n}: unknown agent \"{}\"", st.agent))?
        } else {
            0
        };
        let me = team[k].object;
        let r = task.objects[me].r;
        let pos = at[me];
        let who = if several {
            format!("step {n} ({})", team[k].name)
        } else {
            format!("step {n}")
        };
        let s = st.state.as_ref().ok_or_else(|| format!("{who}: no state"))?;
        let to = Point2::new(s.x, s.y);
        if st.action != "move" && (to - pos).norm() > 1e-3 {
            return Err(format!("{who}: {} changed the position", st.action));
        }
        match st.action.as_str() {
            "move" => {
                if to.x < -EPS || to.y < -EPS || to.x > task.size.x + EPS || to.y > task.size.y + EPS {
                    return Err(format!("{who}: leaves the map"));
                }
                if let Some(w) = task
                    .walls
                    .iter()
                    .find(|w| segment_rect_distance(&pos, &to, w) < r - EPS)
                {
                    return Err(format!("{who}: the move touches the wall {:?}", w));
                }
                if let Some(f) = team[k]
                    .fences
                    .iter()
                    .find(|f| segment_rect_distance(&pos, &to, f) < r - EPS)
                {
                    return Err(format!(
                        "{who}: the move leaves the agent's area (into [{:.1}, {:.1}, {:.1}, {:.1}])",
                        f.min.x, f.min.y, f.max.x, f.max.y
                    ));
                }
                let held_any = |i: usize| team.iter().any(|a| a.held == Some(i));
                for (i, o) in task.objects.iter().enumerate() {
                    if i == me || held_any(i) {
                        continue;
                    }
                    if point_segment_distance(&at[i], &pos, &to) < r + o.r - EPS {
                        return Err(format!("{who}: the move runs into {}", o.name));
                    }
                }
            }
            "rotate" | "clarify" | "abstract" => {}
            "pick-up" => {
                if team[k].held.is_some() {
                    return Err(format!("{who}: pick-up with full hands"));
                }
                let name = s
                    .holding
                    .as_deref()
                    .ok_or_else(|| format!("{who}: pick-up leaves nothing held"))?;
                let b = task
                    .index_of(name)
                    .filter(|&b| task.objects[b].kind == Kind::Block)
                    .ok_or_else(|| format!("{who}: {name} is no block"))?;
                if let Some(other) = team.iter().find(|a| a.held == Some(b)) {
                    return Err(format!("{who}: {name} is in {}'s hands", other.name));
                }
                if team[k].carries.is_some_and(|c| !c.contains(&b)) {
                    return Err(format!("{who}: {} may not carry {name}", team[k].name));
                }
                if (at[b] - to).norm() - r - task.objects[b].r > 4.0 * r + EPS {
                    return Err(format!("{who}: {name} is out of reach"));
                }
                team[k].held = Some(b);
            }
            "put-down" => {
                let b = team[k]
                    .held
                    .ok_or_else(|| format!("{who}: put-down with empty hands"))?;
                let table = task
                    .objects
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| o.kind == Kind::Table)
                    .min_by(|x, y| (x.1.pos - to).norm().total_cmp(&(y.1.pos - to).norm()))
                    .ok_or_else(|| format!("{who}: no table"))?;
                if (table.1.pos - to).norm() - r - table.1.r > 4.0 * r + EPS {
                    return Err(format!("{who}: no table within reach"));
                }
                at[b] = table.1.pos;
                team[k].held = None;
            }
            other => return Err(format!("{who}: unknown action {other}")),
        }
        if let Some(o) = &s.orientation {
            team[k].orientation = direction_index(o).ok_or_else(|| format!("{who}: unknown orientation"))?;
        }
        at[me] = to;
        if let Some(b) = team[k].held {
            at[b] = to;
        }
    }
    for a in &team {
        let end = if several {
            format!("end ({})", a.name)
        } else {
            "end".to_string()
        };
        let pos = at[a.object];
        if let Some(g) = a.goal_point
            && (pos - g).norm() > task.tolerance + EPS
        {
            return Err(format!("{end}: {:.1} from the goal point", (pos - g).norm()));
        }
        if a.goal_orientation.is_some_and(|o| o != a.orientation) {
            return Err(format!("{end}: wrong orientation"));
        }
        if a.held != a.goal_holding {
            return Err(format!("{end}: holding differs from the goal"));
        }
    }
    for &(b, p) in &task.goal_blocks {
        if (at[b] - p).norm() > task.objects[b].r + EPS {
            return Err(format!("end: {} is not at its goal point", task.objects[b].name));
        }
    }
    Ok(())
}
