//! Spatial precedents: a solved spatial plan kept as a complex-action sign in the agent's
//! own terms — turns and moves by compass direction at a clarification level, "onto the goal
//! point", picking up and putting down role blocks on role tables — so that it applies
//! wherever the same moves are free: the same map, the map with its objects renamed, or the
//! start and goal shifted together over the same local structure.
//!
//! Its conditions are the start situation as the agent saw it (what each focus cell held,
//! the region, the orientation); they rank candidates. Its effects are the goal relations
//! (block on table, at the goal point, facing the goal orientation); they bind its roles.

use super::focus::{self, Content, cell_direction};
use super::search::{Act, Space, State};
use super::task::{DIRECTIONS, Kind, SpatialTask, direction_index};
use crate::engine::experience::{Column, Precedent, RoleAtom, shape_key};

/// The fingerprint spatial precedents carry instead of a PDDL domain's.
pub fn domain_of(task: &SpatialTask) -> String {
    format!("spatial:{}", task.domain)
}

/// The goal relations of a task, over object indices.
fn goal_atoms(space: &Space) -> Vec<(&'static str, Vec<usize>)> {
    let t = space.task;
    let mut v: Vec<(&'static str, Vec<usize>)> = space.goal_tables.iter().map(|&(b, tb)| ("on", vec![b, tb])).collect();
    if t.goal_point.is_some() {
        v.push(("at-goal-point", vec![]));
    }
    if t.goal_orientation.is_some() {
        v.push(("facing-goal-orientation", vec![]));
    }
    if let Some(h) = t.goal_holding {
        v.push(("holding", vec![h]));
    }
    v
}

fn kind_name(k: Kind) -> &'static str {
    match k {
        Kind::Block => "block",
        Kind::Table => "table",
        Kind::Agent => "agent",
        Kind::Obstacle => "obstacle",
    }
}

/// The renaming-invariant shape of a spatial task's goal (matches [`Precedent::goal_key`]).
pub fn goal_key(space: &Space) -> String {
    let atoms = goal_atoms(space);
    shape_key(&atoms, |o: usize| kind_name(space.task.objects[o].kind))
}

/// The start situation in the agent's terms: per focus cell, the kind of what it holds.
fn situation_words(space: &Space, s: &State) -> Vec<String> {
    let f = focus::focus(space, s);
    let mut v: Vec<String> = f
        .contents
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let what = match c {
                Content::Nothing => "nothing".to_string(),
                Content::Outside => "outside".to_string(),
                Content::Wall => "wall".to_string(),
                Content::Objects(names) => {
                    let mut kinds: Vec<&str> = names
                        .iter()
                        .filter_map(|n| space.task.index_of(n))
                        .map(|i| kind_name(space.task.objects[i].kind))
                        .collect();
                    kinds.sort_unstable();
                    kinds.dedup();
                    kinds.join("+")
                }
            };
            format!("focus-{}-{what}", cell_direction(k))
        })
        .collect();
    v.push(format!("region-{}", f.region));
    v.push(format!("level-{}", s.level));
    v
}

/// Generalises a found spatial plan into a precedent (objects become typed roles).
pub fn precedent_of(space: &Space, start: &State, steps: &[(Act, State)]) -> Option<Precedent> {
    if steps.is_empty() {
        return None;
    }
    let t = space.task;
    let mut role_of: Vec<Option<u32>> = vec![None; t.objects.len()];
    let mut roles: Vec<String> = vec![];
    let mut role = |o: usize| -> u32 {
        *role_of[o].get_or_insert_with(|| {
            roles.push(kind_name(t.objects[o].kind).to_string());
            roles.len() as u32 - 1
        })
    };
    let mut effects: Vec<RoleAtom> = goal_atoms(space)
        .into_iter()
        .map(|(pred, args)| RoleAtom {
            pred: pred.to_string(),
            roles: args.into_iter().map(&mut role).collect(),
        })
        .collect();
    effects.sort();
    let mut prev = start;
    let mut columns = vec![];
    for (a, s) in steps {
        let (action, objs, params): (&str, Vec<usize>, Vec<String>) = match *a {
            Act::Move(d) => {
                let mut p = vec![DIRECTIONS[d].to_string()];
                if space.onto_goal(prev, s) {
                    p.push("goal".into());
                }
                ("move", vec![], p)
            }
            Act::Rotate(d) => ("rotate", vec![], vec![DIRECTIONS[d].to_string()]),
            Act::Clarify => ("clarify", vec![], vec![]),
            Act::Abstract => ("abstract", vec![], vec![]),
            Act::PickUp(b) => ("pick-up", vec![b], vec![]),
            Act::PutDown(b, tb) => ("put-down", vec![b, tb], vec![]),
        };
        columns.push(Column {
            action: action.to_string(),
            roles: objs.into_iter().map(&mut role).collect(),
            agent: None,
            params,
        });
        prev = s;
    }
    let mut conditions: Vec<RoleAtom> = situation_words(space, start)
        .into_iter()
        .map(|w| RoleAtom { pred: w, roles: vec![] })
        .collect();
    if let Some(h) = t.start_holding {
        conditions.push(RoleAtom {
            pred: "holding".into(),
            roles: vec![role(h)],
        });
    }
    conditions.sort();
    Some(Precedent {
        domain: domain_of(t),
        roles,
        conditions,
        effects,
        columns,
        label: String::new(),
        words: None,
        known_id: Default::default(),
    })
}

/// How many of a precedent's conditions the start situation shows (to try the closest first).
pub fn resemblance(space: &Space, start: &State, p: &Precedent) -> usize {
    let words = situation_words(space, start);
    p.conditions.iter().filter(|c| words.contains(&c.pred)).count()
}

/// Binds `p`'s roles through its effects to the task's goal relations and replays its
/// columns by the domain's rules; returns the steps when they reach the goal.
pub fn replay(space: &Space, start: &State, p: &Precedent) -> Option<Vec<(Act, State)>> {
    let goal = goal_atoms(space);
    if goal.len() != p.effects.len() {
        return None;
    }
    let mut binding: Vec<Option<usize>> = vec![None; p.roles.len()];
    let mut result = None;
    bind(space, &goal, p, 0, &mut binding, &mut |b| {
        result = run(space, start, p, b);
        result.is_some()
    });
    result
}

fn bind(
    space: &Space,
    goal: &[(&str, Vec<usize>)],
    p: &Precedent,
    i: usize,
    b: &mut Vec<Option<usize>>,
    done: &mut dyn FnMut(&[Option<usize>]) -> bool,
) -> bool {
    if i == goal.len() {
        return done(b);
    }
    let (pred, args) = &goal[i];
    for e in p
        .effects
        .iter()
        .filter(|e| e.pred == *pred && e.roles.len() == args.len())
    {
        let saved = b.clone();
        let ok = e.roles.iter().zip(args).all(|(&r, &o)| match b[r as usize] {
            Some(x) => x == o,
            None => {
                let fits = p.roles[r as usize] == kind_name(space.task.objects[o].kind) && !b.contains(&Some(o));
                if fits {
                    b[r as usize] = Some(o);
                }
                fits
            }
        });
        if ok && bind(space, goal, p, i + 1, b, done) {
            return true;
        }
        *b = saved;
    }
    false
}

fn run(space: &Space, start: &State, p: &Precedent, b: &[Option<usize>]) -> Option<Vec<(Act, State)>> {
    let obj = |k: usize, c: &Column| c.roles.get(k).and_then(|&r| b[r as usize]);
    let dir = |c: &Column| c.params.first().and_then(|d| direction_index(d));
    let mut s = start.clone();
    let mut steps = Vec::with_capacity(p.columns.len());
    for c in &p.columns {
        let a = match c.action.as_str() {
            "move" => Act::Move(dir(c)?),
            "rotate" => Act::Rotate(dir(c)?),
            "clarify" => Act::Clarify,
            "abstract" => Act::Abstract,
            "pick-up" => Act::PickUp(obj(0, c)?),
            "put-down" => Act::PutDown(obj(0, c)?, obj(1, c)?),
            _ => return None,
        };
        let to_goal = c.params.get(1).is_some_and(|x| x == "goal");
        s = space.apply(&s, a, to_goal)?;
        steps.push((a, s.clone()));
    }
    space.is_goal(&s).then_some(steps)
}
