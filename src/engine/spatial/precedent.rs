//! Spatial precedents: a solved spatial plan kept as a complex-action sign in the agent's
//! own terms — turns and moves by compass direction at a clarification level, "onto the goal
//! point", picking up and putting down role blocks on role tables — so that it applies
//! wherever the same moves are free: the same map, the map with its objects renamed, or the
//! start and goal shifted together over the same local structure.
//!
//! Its conditions are the start situation as the agent saw it (what each focus cell held,
//! the region, the orientation); they rank candidates. Its effects are the goal relations
//! (block on table, at the goal point, facing the goal orientation); they bind its roles.
//!
//! Where some of its steps are blocked (the same layout, start and goal moved so that its
//! way grazes a wall or a table), it is reused in part ([`mend`]): its steps where they
//! apply, short detours found by search where they do not.

use super::focus::{self, Content, cell_direction};
use super::search::{self, Act, Space, State};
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
            communicate: false,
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

/// The start situation's key in the terms of a precedent's conditions: equal to
/// [`Precedent::start_key`] of the precedent a plan from this situation leaves.
pub fn start_key(space: &Space, start: &State) -> String {
    let mut atoms: Vec<(String, Vec<usize>)> = situation_words(space, start).into_iter().map(|w| (w, vec![])).collect();
    if let Some(h) = space.task.start_holding {
        atoms.push(("holding".into(), vec![h]));
    }
    shape_key(&atoms, |o: usize| kind_name(space.task.objects[o].kind))
}

/// How many of a precedent's conditions the start situation shows (to try the closest first).
pub fn resemblance(space: &Space, start: &State, p: &Precedent) -> usize {
    let words = situation_words(space, start);
    p.conditions.iter().filter(|c| words.contains(&c.pred)).count()
}

/// Binds `p`'s roles through its effects to the task's goal relations and replays its
/// columns by the domain's rules; returns the steps when they reach the goal.
pub fn replay(space: &Space, start: &State, p: &Precedent) -> Option<Vec<(Act, State)>> {
    first_binding(space, p, |b| run(space, start, p, b))
}

/// The first answer of `f` over the bindings of `p`'s roles through its effects to the
/// task's goal relations.
fn first_binding<T>(space: &Space, p: &Precedent, mut f: impl FnMut(&[Option<usize>]) -> Option<T>) -> Option<T> {
    let goal = goal_atoms(space);
    // A precedent read from outside is checked where it is read; again here, so that no
    // caller replays one whose role indices do not fit.
    if goal.len() != p.effects.len() || p.check().is_err() {
        return None;
    }
    let mut binding: Vec<Option<usize>> = vec![None; p.roles.len()];
    let mut result = None;
    bind(space, &goal, p, 0, &mut binding, &mut |b| {
        result = f(b);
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
        // Indices out of range (an unchecked precedent) bind nothing.
        let ok = e
            .roles
            .iter()
            .zip(args)
            .all(|(&r, &o)| match b.get(r as usize).copied() {
                None => false,
                Some(Some(x)) => x == o,
                Some(None) => {
                    let fits = p.roles.get(r as usize).map(String::as_str)
                        == space.task.objects.get(o).map(|x| kind_name(x.kind))
                        && !b.contains(&Some(o));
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

/// The step a precedent's column means under binding `b`, and whether it moves onto the
/// goal point.
fn step_of(c: &Column, b: &[Option<usize>]) -> Option<(Act, bool)> {
    let obj = |k: usize| c.roles.get(k).and_then(|&r| b.get(r as usize).copied().flatten());
    let dir = || c.params.first().and_then(|d| direction_index(d));
    let a = match c.action.as_str() {
        "move" => Act::Move(dir()?),
        "rotate" => Act::Rotate(dir()?),
        "clarify" => Act::Clarify,
        "abstract" => Act::Abstract,
        "pick-up" => Act::PickUp(obj(0)?),
        "put-down" => Act::PutDown(obj(0)?, obj(1)?),
        _ => return None,
    };
    Some((a, c.params.get(1).is_some_and(|x| x == "goal")))
}

fn run(space: &Space, start: &State, p: &Precedent, b: &[Option<usize>]) -> Option<Vec<(Act, State)>> {
    let mut s = start.clone();
    let mut steps = Vec::with_capacity(p.columns.len());
    for c in &p.columns {
        let (a, to_goal) = step_of(c, b)?;
        s = space.apply(&s, a, to_goal)?;
        steps.push((a, s.clone()));
    }
    space.is_goal(&s).then_some(steps)
}

/// A plan made partly of a precedent's steps.
#[derive(Clone, Debug)]
pub struct Mended {
    /// Each step with the state after it.
    pub steps: Vec<(Act, State)>,
    /// Per step: taken from the precedent (else found by the search that joins its parts).
    pub reused: Vec<bool>,
    pub expanded: u64,
    pub generated: u64,
}

/// Partial reuse, where [`replay`] fails because some of the precedent's steps are blocked
/// here (the start and the goal moved over the same layout, an obstacle on its way). The
/// precedent's way from `start` is its steps as if each applied; the agent follows it while
/// its steps apply (each checked by the domain's rules). Where the next one is blocked, a
/// short search — from the situation reached or one of the few passed just before it —
/// goes round to one of the next few situations of the way where its following step
/// applies, guided by the steps still to go along the way; then the way goes on from where
/// the detour came back to it. A detour comes back to the way's situation itself, or to the
/// same situation in what the way's steps depend on (level, hands, blocks), less than half a
/// focus cell off, from where the way's steps apply at least as far as from its own (see
/// [`rejoins`]): start and goal shifted by less than a cell shift the whole way off the
/// cells' lattice, and the way taken a little off its own places is the same way. At the
/// end, detours that come back to a situation already passed are cut and stretches a
/// straight way covers in fewer steps are straightened. The searches expand at most
/// `budget` situations in all (what they spend is taken off `budget`); `None` when the
/// precedent does not reach the goal here or the detours find no way within the budget.
pub fn mend(space: &Space, start: &State, p: &Precedent, budget: &mut u64) -> Option<Mended> {
    first_binding(space, p, |b| {
        if *budget > 0 {
            mend_bound(space, start, p, b, budget)
        } else {
            None
        }
    })
}

/// Situations of the precedent's way a detour may rejoin: the next so many where its
/// following step applies (as many steps back it may leave the way). A detour is local: farther ones would draw it by straight lines
/// that know no walls, away from the way.
const REJOIN: usize = 4;

/// Steps a blocked step of the precedent's way counts for, when a detour weighs rejoining
/// before it (a way around what blocks it).
const BLOCKED: f64 = 2.0;

/// The weight of a detour's estimate: lower than the planner's, for a short detour.
const DETOUR_WEIGHT: f64 = 2.0;

/// The precedent's way from `sit[m]` on: each later situation as if every step applied.
fn follow(space: &Space, acts: &[(Act, bool)], sit: &mut [State], m: usize) -> Option<()> {
    for j in m..acts.len() {
        sit[j + 1] = space.effect(&sit[j], acts[j].0, acts[j].1)?;
    }
    Some(())
}

/// Whether each step of the way applies where the way puts it, and how many blocked steps
/// lie ahead of each situation.
fn survey(space: &Space, acts: &[(Act, bool)], sit: &[State]) -> (Vec<bool>, Vec<usize>) {
    let n = acts.len();
    let applies: Vec<bool> = (0..n)
        .map(|k| space.apply(&sit[k], acts[k].0, acts[k].1).is_some())
        .collect();
    let mut blocked_after = vec![0usize; n + 1];
    for k in (0..n).rev() {
        blocked_after[k] = blocked_after[k + 1] + (!applies[k]) as usize;
    }
    (applies, blocked_after)
}

/// Does a move of the way come before any turn of it from step `m` on?
fn moves_first(acts: &[(Act, bool)], m: usize) -> bool {
    acts[m..]
        .iter()
        .map(|(a, _)| a)
        .find(|a| matches!(a, Act::Move(_) | Act::Rotate(_)))
        .is_some_and(|a| matches!(a, Act::Move(_)))
}

/// Can the way go on from `x` at its `m`-th step, whose situation is `t`: `x` is `t`'s
/// place, or it is the same situation in what the way's steps depend on — the same level,
/// hands and blocks, within the focus cell centred on `t` (anywhere, for a pick-up or a
/// put-down: it needs its block or table within reach, not a place) — and the way's steps
/// apply from it at least as far as from `t` (`applies`: whether each applies where the way
/// puts it), facing the way's orientation where a move comes first. A way shifted a little
/// takes the same moves, unless it grazes a wall or a table its own situations clear.
fn rejoins(space: &Space, acts: &[(Act, bool)], applies: &[bool], x: &State, m: usize, t: &State) -> bool {
    if space.same_place(x, t) {
        return true;
    }
    let n = acts.len();
    if m == n
        || x.level != t.level
        || x.holding != t.holding
        || x.blocks != t.blocks
        || !(within_cell(space, x, t) || matches!(acts[m].0, Act::PickUp(_) | Act::PutDown(..)))
    {
        return false;
    }
    let as_far = (m..n).find(|&j| !applies[j]).unwrap_or(n);
    let mut y = x.clone();
    if t.orientation < DIRECTIONS.len() && moves_first(acts, m) {
        y.orientation = t.orientation;
    }
    for &(a, to_goal) in &acts[m..as_far] {
        match space.apply(&y, a, to_goal) {
            Some(z) => y = z,
            None => return false,
        }
    }
    true
}

/// Does `x` stand within the focus cell centred on `t` at `t`'s level (less than half a
/// cell off in each axis: a way shifted by less than it takes the same moves)?
fn within_cell(space: &Space, x: &State, t: &State) -> bool {
    let c = space.cell[t.level as usize];
    let d = x.pos - t.pos;
    d.x.abs() < c.x / 2.0 && d.y.abs() < c.y / 2.0
}

fn mend_bound(space: &Space, start: &State, p: &Precedent, b: &[Option<usize>], budget: &mut u64) -> Option<Mended> {
    // The precedent's way from here: each step and the situation before and after it
    // (`sit[k]` before the k-th step), as if every step applied.
    let acts: Vec<(Act, bool)> = p.columns.iter().map(|c| step_of(c, b)).collect::<Option<_>>()?;
    let n = acts.len();
    let mut sit: Vec<State> = vec![start.clone(); n + 1];
    follow(space, &acts, &mut sit, 0)?;
    if !space.is_goal(&sit[n]) {
        return None;
    }
    // Where the way is blocked, and how many blocked steps lie ahead of each situation.
    let (mut applies, mut blocked_after) = survey(space, &acts, &sit);
    if applies.iter().all(|&x| x) {
        return None; // the whole precedent applies: that is a replay
    }
    let mut steps: Vec<(Act, State)> = vec![];
    let mut reused: Vec<bool> = vec![];
    let (mut expanded, mut generated) = (0, 0);
    let mut s = start.clone();
    // The situation of the way the agent stands at (place, holding and blocks as there).
    let mut k = 0;
    // Where the steps taken along the way since the last detour begin.
    let mut stretch = 0;
    loop {
        // Along the way while its steps apply.
        while k < n
            && let Some(x) = space.apply(&s, acts[k].0, acts[k].1)
        {
            s = x;
            steps.push((acts[k].0, s.clone()));
            reused.push(true);
            k += 1;
        }
        if space.is_goal(&s) {
            break;
        }
        // A detour: from the situation reached, or from one passed since the last detour,
        // to a situation ahead on the way where its next step applies.
        let mut targets: Vec<(usize, &State)> = (k + 1..=n)
            .filter(|&m| m == n || applies[m])
            .take(REJOIN)
            .map(|m| (m, &sit[m]))
            .collect();
        // Only those in the same errand as the first: a detour does not skip a pick-up or a
        // put-down of the way (its straight lines would draw it across the map).
        if let Some(&(_, first)) = targets.first() {
            let phase = (first.holding, first.blocks.clone());
            targets.retain(|(_, t)| (t.holding, &t.blocks) == (phase.0, &phase.1));
        }
        let estimate = |x: &State| {
            if targets.is_empty() {
                return space.closeness(x);
            }
            targets
                .iter()
                .map(|&(m, t)| {
                    // A pick-up or a put-down goes on from wherever its object is in reach.
                    let to = match acts.get(m).map(|a| a.0) {
                        Some(Act::PickUp(o) | Act::PutDown(_, o)) => space.steps_to_reach(x, o, t.level),
                        _ => space.errands_between(x, t),
                    };
                    to + (n - m) as f64 + BLOCKED * blocked_after[m] as f64
                })
                .fold(f64::INFINITY, f64::min)
        };
        let joins = |x: &State| {
            targets
                .iter()
                .rev()
                .find(|&&(m, t)| rejoins(space, &acts, &applies, x, m, t))
                .map(|&(m, _)| m)
        };
        // A situation passed since the last detour may already be one the way goes on from
        // (a shifted way comes near its own situations again): the farthest such, from the
        // earliest situation, needs no search.
        let passed = (stretch..=steps.len())
            .filter_map(|i| joins(if i == 0 { start } else { &steps[i - 1].1 }).map(|m| (m, i)))
            .max_by_key(|&(m, i)| (m, std::cmp::Reverse(i)));
        if let Some((m, i)) = passed {
            steps.truncate(i);
            reused.truncate(i);
            s = steps.last().map_or_else(|| start.clone(), |(_, x)| x.clone());
            k = m;
        } else {
            // It leaves the way at most so many steps back: the straight lines that guide
            // it know no walls, and would draw it back to where the way began.
            let leave = stretch.max(steps.len().saturating_sub(REJOIN));
            let from = if leave == 0 {
                start.clone()
            } else {
                steps[leave - 1].1.clone()
            };
            let found = detour(
                space,
                &from,
                &steps[leave..],
                estimate,
                |x| space.is_goal(x) || joins(x).is_some(),
                budget,
            )?;
            expanded += found.expanded;
            generated += found.generated;
            // The way left at the found.seeded-th step from there.
            steps.truncate(leave + found.seeded);
            reused.truncate(leave + found.seeded);
            let detour = found.steps.len() - found.seeded;
            steps.extend(found.steps.into_iter().skip(found.seeded));
            reused.extend(std::iter::repeat_n(false, detour));
            s = steps.last().map_or_else(|| start.clone(), |(_, x)| x.clone());
            if space.is_goal(&s) {
                break;
            }
            k = joins(&s)?;
        }
        // Face the way's orientation where a move of the way comes before a turn of it.
        let want = sit[k].orientation;
        if s.orientation != want && want < DIRECTIONS.len() && moves_first(&acts, k) {
            s = space.apply(&s, Act::Rotate(want), false)?;
            steps.push((Act::Rotate(want), s.clone()));
            reused.push(false);
        }
        // The way goes on from where the detour came back to it.
        if !space.same(&s, &sit[k]) {
            sit[k] = s.clone();
            follow(space, &acts, &mut sit, k)?;
            (applies, blocked_after) = survey(space, &acts, &sit);
        }
        stretch = steps.len();
    }
    let (steps, reused) = without_loops(space, start, steps, reused)?;
    let (steps, reused) = straightened(space, start, steps, reused)?;
    Some(Mended {
        steps,
        reused,
        expanded,
        generated,
    })
}

/// A detour searched from `from` (with the steps `seed` taken there since the last one) to a
/// situation `reached` accepts, guided by `estimate`; its expansions are taken from `budget`.
fn detour(
    space: &Space,
    from: &State,
    seed: &[(Act, State)],
    estimate: impl Fn(&State) -> f64,
    reached: impl Fn(&State) -> bool,
    budget: &mut u64,
) -> Option<search::Found> {
    let limits = search::Limits {
        nodes: Some(*budget),
        weight: Some(DETOUR_WEIGHT),
        ..Default::default()
    };
    match search::best_first(space, from, seed, estimate, reached, limits) {
        search::Outcome::Solved(f) => {
            *budget = budget.saturating_sub(f.expanded.max(1));
            Some(f)
        }
        search::Outcome::Timeout { expanded } | search::Outcome::Unsolvable { expanded, .. } => {
            *budget = budget.saturating_sub(expanded);
            None
        }
        search::Outcome::Cancelled { .. } => None,
    }
}

/// Steps, each with the state after it, and per step whether it is the precedent's.
type Flagged = (Vec<(Act, State)>, Vec<bool>);

/// The steps without the detours that come back to a situation already passed (a way in
/// and out of the precedent may touch the same place twice), re-checked by the rules.
fn without_loops(space: &Space, start: &State, steps: Vec<(Act, State)>, reused: Vec<bool>) -> Option<Flagged> {
    // Situations passed so far: the start, then after each kept step.
    let mut passed: Vec<State> = vec![start.clone()];
    let mut kept: Vec<(Act, bool)> = vec![];
    for ((a, s), r) in steps.into_iter().zip(reused) {
        match passed.iter().position(|x| space.same(x, &s)) {
            Some(i) => {
                passed.truncate(i + 1);
                kept.truncate(i);
            }
            None => {
                passed.push(s);
                kept.push((a, r));
            }
        }
    }
    // Re-apply what is kept (a move onto the goal point is the one off the lattice).
    let mut s = start.clone();
    let mut out = Vec::with_capacity(kept.len());
    let mut flags = Vec::with_capacity(kept.len());
    for (i, (a, r)) in kept.into_iter().enumerate() {
        let next = space.apply(&s, a, false).filter(|x| space.same(x, &passed[i + 1]));
        s = next.or_else(|| space.apply(&s, a, true).filter(|x| space.same(x, &passed[i + 1])))?;
        out.push((a, s.clone()));
        flags.push(r);
    }
    space.is_goal(&s).then_some((out, flags))
}

/// Does anything after step `j` (0 = the start) need the orientation the agent has there:
/// a move before any turn, or the goal's orientation at the end?
fn needs_orientation(space: &Space, steps: &[(Act, State)], j: usize) -> bool {
    match steps[j..]
        .iter()
        .find(|(a, _)| matches!(a, Act::Move(_) | Act::Rotate(_)))
    {
        Some((a, _)) => matches!(a, Act::Move(_)),
        None => space.task.goal_orientation.is_some(),
    }
}

/// A straight way from `s` to the place of `t` (same holding and blocks): to some level,
/// a turn, moves in one direction (or one move onto the goal point), back to `t`'s level,
/// a turn to `t`'s orientation if `turn` — each step checked by the rules; `None` unless
/// it takes fewer than `fewer` steps.
fn straight(space: &Space, s: &State, t: &State, turn: bool, fewer: usize) -> Option<Vec<(Act, State)>> {
    if s.holding != t.holding || s.blocks != t.blocks {
        return None;
    }
    let d = t.pos - s.pos;
    let onto_goal = space.task.goal_point.is_some_and(|g| (g - t.pos).norm() < 1e-6);
    let mut best: Option<(usize, usize, usize, usize, bool)> = None; // cost, level, direction, count, to goal
    for (l, c) in space.cell.iter().enumerate() {
        let (a, b) = (d.x / c.x, d.y / c.y);
        let lattice = |v: f64| (v - v.round()).abs() < 1e-6;
        let run = if lattice(a) && lattice(b) {
            let (a, b) = (a.round() as i64, b.round() as i64);
            (a == 0 || b == 0 || a.abs() == b.abs()).then(|| {
                let v = nalgebra::Vector2::new(a.signum() as f64, b.signum() as f64);
                let dir = (0..8).find(|&k| super::task::direction_vector(k) == v);
                (dir, a.abs().max(b.abs()) as usize, false)
            })
        } else if onto_goal && d.norm() <= c.norm() + super::geometry::EPS {
            // One move onto the goal point, in the orientation closest to its bearing.
            let dir = (0..8).max_by(|&x, &y| {
                let (u, v) = (super::task::direction_vector(x), super::task::direction_vector(y));
                u.normalize().dot(&d).total_cmp(&v.normalize().dot(&d))
            });
            Some((dir, 1, true))
        } else {
            None
        };
        let Some((Some(dir), count, to_goal)) = run else {
            continue;
        };
        if count == 0 {
            continue;
        }
        let end_turn = turn && t.orientation != dir;
        let cost = (s.level as usize).abs_diff(l)
            + (s.orientation != dir) as usize
            + count
            + l.abs_diff(t.level as usize)
            + end_turn as usize;
        if cost < fewer && best.is_none_or(|b| cost < b.0) {
            best = Some((cost, l, dir, count, to_goal));
        }
    }
    let (_, l, dir, count, to_goal) = best?;
    let mut out = vec![];
    let mut x = s.clone();
    let step = |x: &mut State, a: Act, to_goal: bool, out: &mut Vec<(Act, State)>| -> Option<()> {
        *x = space.apply(x, a, to_goal)?;
        out.push((a, x.clone()));
        Some(())
    };
    while (x.level as usize) < l {
        step(&mut x, Act::Clarify, false, &mut out)?;
    }
    while (x.level as usize) > l {
        step(&mut x, Act::Abstract, false, &mut out)?;
    }
    if x.orientation != dir {
        step(&mut x, Act::Rotate(dir), false, &mut out)?;
    }
    for _ in 0..count {
        step(&mut x, Act::Move(dir), to_goal, &mut out)?;
    }
    while x.level < t.level {
        step(&mut x, Act::Clarify, false, &mut out)?;
    }
    while x.level > t.level {
        step(&mut x, Act::Abstract, false, &mut out)?;
    }
    if turn && x.orientation != t.orientation {
        step(&mut x, Act::Rotate(t.orientation), false, &mut out)?;
    }
    (space.same_place(&x, t) && out.len() < fewer).then_some(out)
}

/// The steps with every stretch that a straight way covers in fewer steps replaced by it
/// (a detour and the precedent's way may meet at an angle), farthest first; re-checked.
fn straightened(space: &Space, start: &State, steps: Vec<(Act, State)>, reused: Vec<bool>) -> Option<Flagged> {
    let n = steps.len();
    let at = |k: usize| if k == 0 { start } else { &steps[k - 1].1 };
    let mut out: Vec<(Act, State)> = Vec::with_capacity(n);
    let mut flags = Vec::with_capacity(n);
    let mut i = 0;
    while i < n {
        let from = out.last().map_or(start, |(_, s)| s);
        let short = (i + 2..=n).rev().find_map(|j| {
            let turn = needs_orientation(space, &steps, j);
            straight(space, from, at(j), turn, j - i).map(|w| (j, w))
        });
        match short {
            Some((j, w)) => {
                flags.extend(std::iter::repeat_n(false, w.len()));
                out.extend(w);
                i = j;
            }
            None => {
                // The step from where the agent now stands (its orientation may differ).
                let (a, s) = &steps[i];
                let to_goal = space.onto_goal(at(i), s);
                let x = space.apply(from, *a, to_goal)?;
                out.push((*a, x));
                flags.push(reused[i]);
                i += 1;
            }
        }
    }
    let end = out.last().map_or(start, |(_, s)| s);
    space.is_goal(end).then_some((out, flags))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::spatial::load;
    use crate::engine::spatial::search::{Outcome, search};

    const DOMAIN: &str = include_str!("../../../examples/spatial/domain.json");

    /// Three tables in a row; the way from left to right squeezes between two of them.
    fn task(dx: f64) -> SpatialTask {
        let mut t = load(
            DOMAIN,
            include_str!("../../../tests/fixtures/spatial/three_tables.json"),
        )
        .unwrap();
        t.objects[0].pos.x += dx;
        t.goal_point = t.goal_point.map(|g| g + nalgebra::Vector2::new(dx, 0.0));
        t
    }

    fn precedent_for(t: &SpatialTask) -> Precedent {
        let space = Space::new(t).unwrap();
        let Outcome::Solved(f) = search(&space, None, None, None, None) else {
            panic!("solvable")
        };
        precedent_of(&space, &space.start(), &f.steps).unwrap()
    }

    /// Retrieval finds a task's own precedent by the shape of its start: the key of the
    /// start situation is the key of the precedent a plan from it leaves.
    #[test]
    fn the_start_key_of_a_task_is_that_of_its_precedent() {
        let dir = env!("CARGO_MANIFEST_DIR");
        let read = |f: &str| std::fs::read_to_string(format!("{dir}/examples/{f}")).unwrap();
        let mut tasks = vec![(DOMAIN.to_string(), read("spatial/two-rooms.json"))];
        tasks.extend((1..=5).map(|k| (read("fig2/domain.json"), read(&format!("fig2/task{k}.json")))));
        for (domain, text) in &tasks {
            let t = crate::engine::spatial::task::load(domain, text).unwrap();
            let (_, left) = crate::engine::spatial::plan_spatial_with(
                &t,
                None,
                None,
                None,
                crate::engine::experience::NO_PRECEDENTS,
            )
            .unwrap();
            let p = left.expect("a solved plan leaves a precedent");
            let space = Space::for_replay(&t).unwrap();
            assert_eq!(start_key(&space, &space.start()), p.start_key(), "{}", t.name);
        }
    }

    /// Each step of `m` applies by the rules and the last reaches the goal.
    fn reaches_the_goal(space: &Space, start: &State, m: &Mended) {
        let mut s = start.clone();
        for (a, after) in &m.steps {
            let to_goal = space.onto_goal(&s, after);
            s = space.apply(&s, *a, to_goal).expect("applies");
            assert!(space.same(&s, after));
        }
        assert!(space.is_goal(&s));
    }

    /// Runs `check` on the first of the tasks moved by `dxs` where `p` does not replay as it
    /// is: its space, start, `p` mended there, and what is left of a budget of 10,000.
    fn mended_where_replay_fails(p: &Precedent, dxs: &[f64], check: impl FnOnce(&Space, &State, Mended, u64)) {
        for &dx in dxs {
            let t = task(dx);
            let space = Space::for_replay(&t).unwrap();
            let start = space.start();
            if replay(&space, &start, p).is_some() {
                continue;
            }
            let mut budget = 10_000;
            let m = mend(&space, &start, p, &mut budget).expect("mended");
            check(&space, &start, m, budget);
            return;
        }
        panic!("no moved variant where the replay fails");
    }

    #[test]
    fn a_way_blocked_in_the_middle_is_mended_by_a_detour() {
        let p = precedent_for(&task(0.0));
        // Start and goal moved right: the old way between the tables now grazes one.
        mended_where_replay_fails(&p, &[8.0, 4.0, 16.0], |space, start, m, budget| {
            assert!(budget < 10_000, "the detours spent from the budget");
            assert_eq!(m.steps.len(), m.reused.len());
            assert!(
                m.reused.iter().any(|&r| r) && m.reused.iter().any(|&r| !r),
                "{:?}",
                m.reused
            );
            reaches_the_goal(space, start, &m);
            // No situation twice.
            let mut seen = vec![start.clone()];
            for (_, x) in &m.steps {
                assert!(!seen.iter().any(|y| space.same(x, y)), "a loop");
                seen.push(x.clone());
            }
            // Without budget, no detour.
            let mut none = 0;
            assert!(mend(space, start, &p, &mut none).is_none());
        });
    }

    #[test]
    fn a_shifted_way_is_rejoined_where_its_steps_apply_off_its_own_situations() {
        let p = precedent_for(&task(0.0));
        // Start and goal moved by less than a cell: the precedent's way, shifted with them,
        // grazes a table; the detours come back to it where its steps apply again.
        mended_where_replay_fails(&p, &[8.0, 5.0, 13.0], |space, start, m, _| {
            // The precedent's own situations here, as if each of its steps applied.
            let acts: Vec<(Act, bool)> = p.columns.iter().map(|c| step_of(c, &[]).unwrap()).collect();
            let mut sit = vec![start.clone(); acts.len() + 1];
            follow(space, &acts, &mut sit, 0).unwrap();
            reaches_the_goal(space, start, &m);
            // Some of the precedent's steps are taken after a detour, where the agent stands
            // off every situation of the precedent's way (an exact rejoin cannot be that).
            let after_detour = m.reused.iter().position(|&r| !r).expect("a detour");
            let off_way = (after_detour..m.steps.len())
                .filter(|&i| m.reused[i])
                .any(|i| !sit.iter().any(|x| space.same_place(x, &m.steps[i].1)));
            assert!(off_way, "{:?}", m.reused);
        });
    }
}
