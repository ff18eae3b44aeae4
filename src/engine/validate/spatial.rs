//! An independent check of a spatial plan: replays the steps' states against the map with
//! the rules of the spatial domain (straight moves of the disc clear of walls, tables, floor
//! blocks; only moves change the position; reach for pick-up and put-down; the exact goal).

use crate::engine::plan::{Plan, StepKind};
use crate::engine::spatial::geometry::{EPS, point_segment_distance, segment_rect_distance};
use crate::engine::spatial::task::{Kind, SpatialTask, direction_index};
use nalgebra::Point2;

/// `Ok(())` if the plan is valid, else the first fault.
pub fn validate_spatial(task: &SpatialTask, plan: &Plan) -> Result<(), String> {
    let r = task.agent().r;
    let mut pos = task.agent().pos;
    let mut orientation = task.start_orientation;
    let mut held = task.start_holding;
    let mut at: Vec<Point2<f64>> = task.objects.iter().map(|o| o.pos).collect();
    for st in plan.steps.iter().filter(|s| s.kind == StepKind::Action) {
        let n = st.index;
        let s = st.state.as_ref().ok_or_else(|| format!("step {n}: no state"))?;
        let to = Point2::new(s.x, s.y);
        if st.action != "move" && (to - pos).norm() > 1e-3 {
            return Err(format!("step {n}: {} changed the position", st.action));
        }
        match st.action.as_str() {
            "move" => {
                if to.x < -EPS || to.y < -EPS || to.x > task.size.x + EPS || to.y > task.size.y + EPS {
                    return Err(format!("step {n}: leaves the map"));
                }
                if let Some(w) = task
                    .walls
                    .iter()
                    .find(|w| segment_rect_distance(&pos, &to, w) < r - EPS)
                {
                    return Err(format!("step {n}: the move touches the wall {:?}", w));
                }
                for (i, o) in task.objects.iter().enumerate().skip(1) {
                    if Some(i) == held || !matches!(o.kind, Kind::Table | Kind::Block | Kind::Agent | Kind::Obstacle) {
                        continue;
                    }
                    if point_segment_distance(&at[i], &pos, &to) < r + o.r - EPS {
                        return Err(format!("step {n}: the move runs into {}", o.name));
                    }
                }
            }
            "rotate" | "clarify" | "abstract" => {}
            "pick-up" => {
                if held.is_some() {
                    return Err(format!("step {n}: pick-up with full hands"));
                }
                let name = s
                    .holding
                    .as_deref()
                    .ok_or_else(|| format!("step {n}: pick-up leaves nothing held"))?;
                let b = task
                    .index_of(name)
                    .filter(|&b| task.objects[b].kind == Kind::Block)
                    .ok_or_else(|| format!("step {n}: {name} is no block"))?;
                if (at[b] - to).norm() - r - task.objects[b].r > 4.0 * r + EPS {
                    return Err(format!("step {n}: {name} is out of reach"));
                }
                held = Some(b);
            }
            "put-down" => {
                let b = held.ok_or_else(|| format!("step {n}: put-down with empty hands"))?;
                let table = task
                    .objects
                    .iter()
                    .enumerate()
                    .filter(|(_, o)| o.kind == Kind::Table)
                    .min_by(|x, y| (x.1.pos - to).norm().total_cmp(&(y.1.pos - to).norm()))
                    .ok_or_else(|| format!("step {n}: no table"))?;
                if (table.1.pos - to).norm() - r - table.1.r > 4.0 * r + EPS {
                    return Err(format!("step {n}: no table within reach"));
                }
                at[b] = table.1.pos;
                held = None;
            }
            other => return Err(format!("step {n}: unknown action {other}")),
        }
        if let Some(o) = &s.orientation {
            orientation = direction_index(o).ok_or_else(|| format!("step {n}: unknown orientation"))?;
        }
        pos = to;
        if let Some(b) = held {
            at[b] = pos;
        }
    }
    if let Some(g) = task.goal_point
        && (pos - g).norm() > task.tolerance + EPS
    {
        return Err(format!("end: {:.1} from the goal point", (pos - g).norm()));
    }
    if task.goal_orientation.is_some_and(|o| o != orientation) {
        return Err("end: wrong orientation".into());
    }
    if held != task.goal_holding {
        return Err("end: holding differs from the goal".into());
    }
    for &(b, p) in &task.goal_blocks {
        if (at[b] - p).norm() > task.objects[b].r + EPS {
            return Err(format!("end: {} is not at its goal point", task.objects[b].name));
        }
    }
    Ok(())
}
