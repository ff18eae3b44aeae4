//! Who carries each of the goal's blocks in a spatial coalition, and where it changes hands.
//! An agent's capabilities may confine it to an area and to some blocks, so a block may have
//! to go from one agent to another: the first puts it on a table both can reach, the next
//! picks it up there. For a given order of the agents each block gets a chain of legs with
//! the fewest hand-overs and, among those, the shortest way (on equal ways, the earliest
//! agents), every leg's agent later in the order than the one before it, since the agents act
//! one after another.

use super::field::Reachable;
use super::geometry::EPS;
use super::task::{Kind, SpatialTask};
use crate::engine::budget::{Budget, Exhausted};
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

/// Where a block of the goal must end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Goal {
    /// On this table.
    Table(usize),
    /// In the hands of this agent (index in the team).
    Held(usize),
}

/// What each agent can get within reach of, from its start, within its area (other agents
/// aside, since they move): by object index.
pub struct Reach {
    near: Vec<Vec<bool>>,
}

impl Reach {
    /// What each agent reaches, worked out within `budget`.
    pub fn of(task: &SpatialTask, budget: &Budget) -> Result<Self, Exhausted> {
        let starts: Vec<Point2<f64>> = task.objects.iter().map(|o| o.pos).collect();
        let near = (0..task.team.len())
            .map(|k| {
                budget.check()?;
                let view = task.seen_by(k, &starts, &[]);
                let r = view.agent().r;
                // The grid tells which places the agent's disc can get to when its cells
                // are at most half the disc's radius (see `Reachable`); on a coarser one,
                // only where the disc fits counts.
                let field = if Reachable::step_for(&view) <= r / 2.0 + EPS {
                    Some(Reachable::of(&view, budget)?)
                } else {
                    None
                };
                // The place the agent reaches from must really hold its disc: clear of the
                // walls (its area's edges among them) and of the tables.
                let fits = |p: &Point2<f64>| {
                    p.x >= 0.0
                        && p.y >= 0.0
                        && p.x <= view.size.x
                        && p.y <= view.size.y
                        && view.walls.iter().all(|w| w.point_distance(p) >= r - EPS)
                        && view
                            .objects
                            .iter()
                            .skip(1)
                            .all(|o| o.kind != Kind::Table || (o.pos - p).norm() >= r + o.r - EPS)
                        && field.as_ref().is_none_or(|f| f.seen_at(p))
                };
                let mut near = Vec::with_capacity(task.objects.len());
                for (i, o) in task.objects.iter().enumerate() {
                    budget.check()?;
                    near.push(match o.kind {
                        Kind::Block | Kind::Table => around(o.pos, r + o.r, 5.0 * r + o.r).any(|p| fits(&p)),
                        _ => i == task.team[k].object,
                    });
                }
                Ok(near)
            })
            .collect::<Result<_, Exhausted>>()?;
        Ok(Reach { near })
    }

    fn can(&self, task: &SpatialTask, k: usize, o: usize) -> bool {
        self.near[k][o] || task.team[k].start_holding == Some(o)
    }
}

/// Points around `c` between the distances `from` and `to` (rings of 24): where an agent
/// within reach of an object at `c` may stand.
fn around(c: Point2<f64>, from: f64, to: f64) -> impl Iterator<Item = Point2<f64>> {
    (0..=4).flat_map(move |ring| {
        let d = from + (to - from) * ring as f64 / 4.0;
        (0..24).map(move |i| {
            let a = i as f64 * std::f64::consts::PI / 12.0;
            c + nalgebra::Vector2::new(a.cos(), a.sin()) * d
        })
    })
}

/// The goal's blocks that must move, with where each must end, in the task's order; or why
/// one cannot be placed at all.
pub fn to_move(task: &SpatialTask) -> Result<Vec<(usize, Goal)>, String> {
    let mut out = vec![];
    for (k, m) in task.team.iter().enumerate() {
        if let Some(b) = m.goal_holding
            && m.start_holding != Some(b)
        {
            out.push((b, Goal::Held(k)));
        }
    }
    for &(b, p) in &task.goal_blocks {
        if out.iter().any(|&(x, _)| x == b) {
            continue;
        }
        let rb = task.objects[b].r;
        let table = task
            .objects
            .iter()
            .position(|o| o.kind == Kind::Table && (o.pos - p).norm() <= rb + EPS);
        let held = task.team.iter().any(|m| m.start_holding == Some(b));
        match table {
            Some(t) if held || (task.objects[b].pos - task.objects[t].pos).norm() > rb + EPS => {
                out.push((b, Goal::Table(t)))
            }
            Some(_) => {} // already there
            None if !held && (task.objects[b].pos - p).norm() <= rb + EPS => {}
            None => {
                return Err(format!(
                    "the goal puts {} at ({:.1}, {:.1}), where no table stands: a block can only rest on a table",
                    task.objects[b].name, p.x, p.y
                ));
            }
        }
    }
    Ok(out)
}

/// The legs of every block in `blocks` (from [`to_move`]) when the agents act in `order`,
/// or the first block no chain of agents in that order can bring where it must end.
pub fn legs(task: &SpatialTask, reach: &Reach, order: &[usize], blocks: &[(usize, Goal)]) -> Result<Vec<Leg>, usize> {
    let mut out = vec![];
    for &(b, goal) in blocks {
        out.extend(chain(task, reach, order, b, goal).ok_or(b)?);
    }
    Ok(out)
}

/// A state of the chain search: agent `order[at_pos]` takes the block from `from`.
struct Link {
    at_pos: usize,
    from: Option<usize>,
    legs: Vec<Leg>,
    way: f64,
}

fn chain(task: &SpatialTask, reach: &Reach, order: &[usize], b: usize, goal: Goal) -> Option<Vec<Leg>> {
    let holder = task.team.iter().position(|m| m.start_holding == Some(b));
    let goal_table = match goal {
        Goal::Table(t) => Some(t),
        Goal::Held(_) => None,
    };
    let tables: Vec<usize> = (0..task.objects.len())
        .filter(|&t| task.objects[t].kind == Kind::Table && Some(t) != goal_table)
        .collect();
    let able = |k: usize, o: usize| task.team[k].may_carry(b) && reach.can(task, k, o);
    let start_pos = task.objects[b].pos;
    let pos_of = |at: Option<usize>| at.map_or(start_pos, |t| task.objects[t].pos);
    // Breadth first over (position in the order, where the block lies): the fewest legs; a
    // state reached again by a shorter way keeps the shorter.
    let mut layer: Vec<Link> = order
        .iter()
        .enumerate()
        .filter(|&(_, &k)| holder.map_or(able(k, b), |h| h == k))
        .map(|(i, _)| Link {
            at_pos: i,
            from: None,
            legs: vec![],
            way: 0.0,
        })
        .collect();
    let mut seen: Vec<(usize, usize)> = vec![];
    while !layer.is_empty() {
        let mut done: Option<(Vec<Leg>, f64)> = None;
        for l in &layer {
            let k = order[l.at_pos];
            let end = match goal {
                Goal::Table(g) if able(k, g) => Some((Some(g), (task.objects[g].pos - pos_of(l.from)).norm())),
                // The agent that must end holding it takes it; its part picks it up.
                Goal::Held(h) if h == k => Some((None, 0.0)),
                _ => None,
            };
            if let Some((to, last)) = end {
                let total = l.way + last;
                if done.as_ref().is_none_or(|(_, w)| total < *w - EPS) {
                    let mut legs = l.legs.clone();
                    if let Some(to) = to {
                        legs.push(Leg {
                            block: b,
                            agent: k,
                            from: l.from,
                            to,
                        });
                    }
                    done = Some((legs, total));
                }
            }
        }
        if let Some((legs, _)) = done {
            return Some(legs);
        }
        let mut next: Vec<Link> = vec![];
        for l in &layer {
            let k = order[l.at_pos];
            for &t in tables.iter().filter(|&&t| Some(t) != l.from && able(k, t)) {
                for (j, &then) in order.iter().enumerate().skip(l.at_pos + 1) {
                    if !able(then, t) || seen.contains(&(j, t)) {
                        continue;
                    }
                    let way = l.way + (task.objects[t].pos - pos_of(l.from)).norm();
                    let existing = next.iter().position(|n| n.at_pos == j && n.from == Some(t));
                    if existing.is_some_and(|e| way >= next[e].way - EPS) {
                        continue;
                    }
                    let mut legs = l.legs.clone();
                    legs.push(Leg {
                        block: b,
                        agent: k,
                        from: l.from,
                        to: t,
                    });
                    let link = Link {
                        at_pos: j,
                        from: Some(t),
                        legs,
                        way,
                    };
                    // A state reached again by a shorter way keeps the shorter.
                    match existing {
                        Some(e) => next[e] = link,
                        None => next.push(link),
                    }
                }
            }
        }
        seen.extend(next.iter().map(|n| (n.at_pos, n.from.expect("a hand-over table"))));
        layer = next;
    }
    None
}

/// Why `b` cannot end where it must: no chain of agents, in any order, brings it there —
/// what each agent lacks.
pub fn why_not(task: &SpatialTask, reach: &Reach, b: usize, goal: Goal) -> String {
    let bn = &task.objects[b].name;
    let (gn, goal_obj) = match goal {
        Goal::Table(t) => (task.objects[t].name.clone(), Some(t)),
        Goal::Held(h) => (format!("{}'s hands", task.team[h].name), None),
    };
    let parts: Vec<String> = task
        .team
        .iter()
        .enumerate()
        .map(|(k, m)| {
            if !m.may_carry(b) {
                return format!("{} may not carry {bn}", m.name);
            }
            let to = goal_obj.is_none_or(|g| reach.can(task, k, g));
            match (reach.can(task, k, b), to, goal_obj) {
                (true, true, Some(_)) => format!("{} can reach both", m.name),
                (true, false, _) => format!("{} can reach {bn} but not {gn}", m.name),
                (false, true, Some(_)) => format!("{} can reach {gn} but not {bn}", m.name),
                (true, true, None) => format!("{} can reach {bn}", m.name),
                (false, _, _) => format!("{} cannot reach {bn}", m.name),
            }
        })
        .collect();
    format!(
        "nobody can bring {bn} to {gn}, not even handing it on over tables: {}",
        parts.join("; ")
    )
}

/// Can `b` reach its goal in some order of the agents?
pub fn placeable(task: &SpatialTask, reach: &Reach, orders: &[Vec<usize>], b: usize, goal: Goal) -> bool {
    orders.iter().any(|o| chain(task, reach, o, b, goal).is_some())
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
        let reach = Reach::of(&t, &Budget::unlimited()).unwrap();
        let (b, t1, t2, t3, t4) = (
            t.index_of("block-a").unwrap(),
            t.index_of("table-1"),
            t.index_of("table-2").unwrap(),
            t.index_of("table-3").unwrap(),
            t.index_of("table-4").unwrap(),
        );
        let _ = t1;
        let l = legs(&t, &reach, &[0, 1, 2], &to_move(&t).unwrap()).unwrap();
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
        assert_eq!(legs(&t, &reach, &[1, 0, 2], &to_move(&t).unwrap()), Err(b));
        assert_eq!(legs(&t, &reach, &[0, 2, 1], &to_move(&t).unwrap()), Err(b));
    }

    #[test]
    fn reach_is_where_the_disc_really_fits_within_its_area() {
        // a1's disc (r 10) keeps within x <= 320, so its centre within x <= 310; a table of
        // radius 15 is within reach (a gap of 4 r) up to x = 310 + 10 + 15 + 40 = 375.
        let text = r#"{"agents": ["a1", "a2"], "map": {"map-size": [600, 300]},
            "capabilities": {"a1": {"area": [0, 0, 320, 300]}},
            "global-start": {"objects": {
                "a1": {"x": 50, "y": 150, "r": 10}, "a2": {"x": 550, "y": 150, "r": 10},
                "table-near": {"x": 370, "y": 60, "r": 15}, "table-far": {"x": 382, "y": 240, "r": 15}}},
            "global-finish": {"objects": {}}}"#;
        let t = super::super::task::load("{}", text).unwrap();
        let reach = Reach::of(&t, &Budget::unlimited()).unwrap();
        let (near, far) = (t.index_of("table-near").unwrap(), t.index_of("table-far").unwrap());
        assert!(reach.can(&t, 0, near));
        assert!(!reach.can(&t, 0, far), "72 beyond the area's edge");
        assert!(reach.can(&t, 1, far) && reach.can(&t, 1, near), "a2 goes anywhere");
    }

    #[test]
    fn an_agent_that_may_carry_a_block_the_whole_way_carries_it_alone() {
        let t = task(r#"{"a1": {"blocks": []}, "a2": {"area": [270, 0, 630, 300]}}"#);
        let reach = Reach::of(&t, &Budget::unlimited()).unwrap();
        let l = legs(&t, &reach, &[0, 1, 2], &to_move(&t).unwrap()).unwrap();
        assert_eq!(l.len(), 1);
        assert_eq!(l[0].agent, 2, "a1 may carry nothing, a2 cannot reach table-4");
        let b = t.index_of("block-a").unwrap();
        let g = t.index_of("table-4").unwrap();
        let t = task(r#"{"a1": {"blocks": []}, "a2": {"blocks": []}, "a3": {"blocks": []}}"#);
        let reach = Reach::of(&t, &Budget::unlimited()).unwrap();
        assert_eq!(legs(&t, &reach, &[0, 1, 2], &to_move(&t).unwrap()), Err(b));
        assert_eq!(
            why_not(&t, &reach, b, Goal::Table(g)),
            "nobody can bring block-a to table-4, not even handing it on over tables: a1 may not carry block-a; a2 may not carry block-a; a3 may not carry block-a"
        );
    }
}
