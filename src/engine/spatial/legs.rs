//! Who carries each of the goal's blocks in a spatial coalition, and where it changes hands.
//! An agent's capabilities may confine it to an area and to some blocks, so a block may have
//! to go from one agent to another: the first puts it on a table both can reach, the next
//! picks it up there. For a given order of the agents each block gets the shortest chain of
//! legs (fewest hand-overs, then the earliest agents, then the shortest way), every leg's
//! agent later in the order than the one before it, since the agents act one after another.

use super::field::Reachable;
use super::geometry::EPS;
use super::task::{Kind, SpatialTask};
use nalgebra::Point2;

/// One agent's share of carrying a block: from where it lies (`from`: a table, or `None`
/// for its place at the start) to the table `to`.
#[derive(Clone, Debug, PartialEq)]
pub struct Leg {
    pub block: usize,
    /// Index of the agent in the task's team.
    pub agent: usize,
    pub from: Option<usize>,
    pub to: usize,
}

/// What each agent can get within reach of, from its start, within its area (other agents
/// aside, since they move): by object index.
pub struct Reach {
    near: Vec<Vec<bool>>,
}

impl Reach {
    pub fn of(task: &SpatialTask) -> Self {
        let starts: Vec<Point2<f64>> = task.objects.iter().map(|o| o.pos).collect();
        let near = (0..task.team.len())
            .map(|k| {
                let view = task.seen_by(k, &starts, &[]);
                let r = view.agent().r;
                let field = Reachable::of(&view);
                task.objects
                    .iter()
                    .enumerate()
                    .map(|(i, o)| match o.kind {
                        Kind::Block | Kind::Table => field.near(&o.pos, r + o.r + 4.0 * r),
                        _ => i == task.team[k].object,
                    })
                    .collect()
            })
            .collect();
        Reach { near }
    }

    fn can(&self, task: &SpatialTask, k: usize, o: usize) -> bool {
        self.near[k][o] || task.team[k].start_holding == Some(o)
    }
}

/// The goal's blocks that must move: (block, goal table), in the task's order.
pub fn to_move(task: &SpatialTask) -> Vec<(usize, usize)> {
    task.goal_blocks
        .iter()
        .filter(|(b, _)| !task.team.iter().any(|m| m.goal_holding == Some(*b)))
        .filter_map(|&(b, p)| {
            let rb = task.objects[b].r;
            if task.team.iter().all(|m| m.start_holding != Some(b)) && (task.objects[b].pos - p).norm() <= rb + EPS {
                return None; // already there
            }
            let t = task
                .objects
                .iter()
                .position(|o| o.kind == Kind::Table && (o.pos - p).norm() <= rb + EPS)?;
            Some((b, t))
        })
        .collect()
}

/// The legs of every block to move when the agents act in `order`, or the first block no
/// chain of agents in that order can bring to its table.
pub fn legs(task: &SpatialTask, reach: &Reach, order: &[usize]) -> Result<Vec<Leg>, usize> {
    let mut out = vec![];
    for (b, goal) in to_move(task) {
        out.extend(chain(task, reach, order, b, goal).ok_or(b)?);
    }
    Ok(out)
}

fn chain(task: &SpatialTask, reach: &Reach, order: &[usize], b: usize, goal: usize) -> Option<Vec<Leg>> {
    let holder = task.team.iter().position(|m| m.start_holding == Some(b));
    let tables: Vec<usize> = (0..task.objects.len())
        .filter(|&t| task.objects[t].kind == Kind::Table && t != goal)
        .collect();
    let able = |k: usize, o: usize| task.team[k].may_carry(b) && reach.can(task, k, o);
    let start_pos = task.objects[b].pos;
    // Breadth first over (position in the order, where the block lies): the fewest legs,
    // then the earliest agents; among chains of as many legs, the shortest way.
    let mut layer: Vec<(usize, Option<usize>, Vec<Leg>, f64)> = order
        .iter()
        .enumerate()
        .filter(|&(_, &k)| holder.map_or(able(k, b), |h| h == k))
        .map(|(i, _)| (i, None, vec![], 0.0))
        .collect();
    let pos_of = |at: Option<usize>| at.map_or(start_pos, |t| task.objects[t].pos);
    let mut seen: Vec<(usize, Option<usize>)> = vec![];
    while !layer.is_empty() {
        let mut done: Option<(Vec<Leg>, f64)> = None;
        for (i, at, legs, way) in &layer {
            let k = order[*i];
            if able(k, goal) {
                let total = way + (task.objects[goal].pos - pos_of(*at)).norm();
                if done.as_ref().is_none_or(|(_, w)| total < *w - EPS) {
                    let mut l = legs.clone();
                    l.push(Leg {
                        block: b,
                        agent: k,
                        from: *at,
                        to: goal,
                    });
                    done = Some((l, total));
                }
            }
        }
        if let Some((l, _)) = done {
            return Some(l);
        }
        let mut next = vec![];
        for (i, at, legs, way) in &layer {
            let k = order[*i];
            for &t in tables.iter().filter(|&&t| Some(t) != *at && able(k, t)) {
                for (j, &next_agent) in order.iter().enumerate().skip(*i + 1) {
                    if !able(next_agent, t) || seen.contains(&(j, Some(t))) {
                        continue;
                    }
                    seen.push((j, Some(t)));
                    let mut l = legs.clone();
                    l.push(Leg {
                        block: b,
                        agent: k,
                        from: *at,
                        to: t,
                    });
                    next.push((j, Some(t), l, way + (task.objects[t].pos - pos_of(*at)).norm()));
                }
            }
        }
        layer = next;
    }
    None
}

/// Why no chain of agents, in any order, brings `b` to its goal table: what each agent
/// lacks.
pub fn why_not(task: &SpatialTask, reach: &Reach, b: usize, goal: usize) -> String {
    let (bn, gn) = (&task.objects[b].name, &task.objects[goal].name);
    let parts: Vec<String> = task
        .team
        .iter()
        .enumerate()
        .map(|(k, m)| {
            if !m.may_carry(b) {
                return format!("{} may not carry {bn}", m.name);
            }
            match (reach.can(task, k, b), reach.can(task, k, goal)) {
                (true, true) => format!("{} can reach both", m.name),
                (true, false) => format!("{} can reach {bn} but not {gn}", m.name),
                (false, true) => format!("{} can reach {gn} but not {bn}", m.name),
                (false, false) => format!("{} can reach neither", m.name),
            }
        })
        .collect();
    format!(
        "nobody can bring {bn} to {gn}, not even handing it on over tables: {}",
        parts.join("; ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(capabilities: &str) -> SpatialTask {
        let text = format!(
            r#"{{"agents": ["a1", "a2", "a3"],
            "map": {{"map-size": [900, 300]}},
            "global-start": {{"objects": {{
                "a1": {{"x": 50, "y": 150, "r": 10}},
                "a2": {{"x": 450, "y": 250, "r": 10}},
                "a3": {{"x": 850, "y": 150, "r": 10}},
                "table-1": {{"x": 100, "y": 150, "r": 20}},
                "table-2": {{"x": 300, "y": 150, "r": 20}},
                "table-3": {{"x": 600, "y": 150, "r": 20}},
                "table-4": {{"x": 800, "y": 150, "r": 20}},
                "block-a": {{"x": 100, "y": 150, "r": 5}}}}}},
            "global-finish": {{"objects": {{"block-a": {{"x": 800, "y": 150, "r": 5}}}}}},
            "capabilities": {capabilities}}}"#
        );
        super::super::task::load("{}", &text).unwrap()
    }

    #[test]
    fn a_block_goes_through_as_many_hands_as_the_areas_need() {
        // Three areas side by side, overlapping at table-2 and table-3.
        let t = task(
            r#"{"a1": {"area": [0, 0, 330, 300]}, "a2": {"area": [270, 0, 630, 300]}, "a3": {"area": [570, 0, 900, 300]}}"#,
        );
        let reach = Reach::of(&t);
        let (b, t1, t2, t3, t4) = (
            t.index_of("block-a").unwrap(),
            t.index_of("table-1"),
            t.index_of("table-2").unwrap(),
            t.index_of("table-3").unwrap(),
            t.index_of("table-4").unwrap(),
        );
        let _ = t1;
        let l = legs(&t, &reach, &[0, 1, 2]).unwrap();
        assert_eq!(
            l,
            vec![
                Leg {
                    block: b,
                    agent: 0,
                    from: None,
                    to: t2
                },
                Leg {
                    block: b,
                    agent: 1,
                    from: Some(t2),
                    to: t3
                },
                Leg {
                    block: b,
                    agent: 2,
                    from: Some(t3),
                    to: t4
                },
            ]
        );
        // In any other order someone would have to hand it back in time.
        assert_eq!(legs(&t, &reach, &[1, 0, 2]), Err(b));
        assert_eq!(legs(&t, &reach, &[0, 2, 1]), Err(b));
    }

    #[test]
    fn an_agent_that_may_carry_a_block_the_whole_way_carries_it_alone() {
        let t = task(r#"{"a1": {"blocks": []}, "a2": {"area": [270, 0, 630, 300]}}"#);
        let reach = Reach::of(&t);
        let l = legs(&t, &reach, &[0, 1, 2]).unwrap();
        assert_eq!(l.len(), 1);
        assert_eq!(l[0].agent, 2, "a1 may carry nothing, a2 cannot reach table-4");
        let b = t.index_of("block-a").unwrap();
        let g = t.index_of("table-4").unwrap();
        let t = task(r#"{"a1": {"blocks": []}, "a2": {"blocks": []}, "a3": {"blocks": []}}"#);
        let reach = Reach::of(&t);
        assert_eq!(legs(&t, &reach, &[0, 1, 2]), Err(b));
        assert_eq!(
            why_not(&t, &reach, b, g),
            "nobody can bring block-a to table-4, not even handing it on over tables: a1 may not carry block-a; a2 may not carry block-a; a3 may not carry block-a"
        );
    }
}
