//! Spatial "smart relocation" tasks: a map with walls, tables and blocks, an agent with a
//! focus of attention that it clarifies near obstacles and abstracts in open space.

pub mod field;
pub mod focus;
pub mod generate;
pub mod geometry;
pub mod legs;
pub mod map;
pub mod precedent;
pub mod search;
pub mod svg;
pub mod task;
mod team;
pub use team::{PartPrecedents, plan_team};

use super::budget::{Budget, Exhausted};
use super::error::EngineError;
use super::experience::Precedent;
use super::plan::{Plan, PlanStats, PlanStatus, Step, StepKind, StepState, Subplan, TaskKind};
use focus::{Focus, SituationSigns, focus};
use search::{Act, Outcome, Space, State};
use std::borrow::Borrow;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};
use task::DIRECTIONS;
pub use task::{LoadError, SpatialError, SpatialTask, load, load_within};

fn action_name(a: &Act) -> &'static str {
    match a {
        Act::Move(_) => "move",
        Act::Rotate(_) => "rotate",
        Act::Clarify => "clarify",
        Act::Abstract => "abstract",
        Act::PickUp(_) => "pick-up",
        Act::PutDown(..) => "put-down",
    }
}

fn args(t: &SpatialTask, a: &Act) -> Vec<String> {
    match a {
        Act::Move(d) | Act::Rotate(d) => vec![DIRECTIONS[*d].to_string()],
        Act::Clarify | Act::Abstract => vec![],
        Act::PickUp(b) => vec![t.objects[*b].name.clone()],
        Act::PutDown(b, tb) => vec![t.objects[*b].name.clone(), t.objects[*tb].name.clone()],
    }
}

fn state_of(space: &Space, s: &State, f: &Focus) -> StepState {
    let c = f.cells[4];
    StepState {
        x: s.pos.x,
        y: s.pos.y,
        orientation: task::orientation_name(s.orientation).map(str::to_string),
        holding: s.holding.map(|b| space.task.objects[b].name.clone()),
        cell: [c.min.x, c.min.y, c.max.x, c.max.y],
        region: format!("region-{}", f.region),
        level: s.level as u32,
    }
}

/// Where a focus cell lies, as a person says it.
fn side(k: usize) -> &'static str {
    match focus::cell_direction(k) {
        "left" => "on my left",
        "right" => "on my right",
        "above" => "above me",
        "below" => "below me",
        "above-left" => "above-left of me",
        "above-right" => "above-right of me",
        "below-left" => "below-left of me",
        _ => "below-right of me",
    }
}

/// The focus cells around the agent that hold something, in words, grouped by content:
/// "a wall is close above me and on my right; table-1 is close below me". Written into `out`
/// (explaining a replayed plan is mostly this text, so it is built without temporaries).
fn surroundings(f: &Focus, out: &mut String) {
    // Groups of cells with the same content, in the order of their first cell.
    let mut groups: smallvec::SmallVec<[smallvec::SmallVec<[usize; 8]>; 8]> = Default::default();
    for k in (0..9).filter(|&k| k != 4) {
        if f.contents[k] == focus::Content::Nothing {
            continue;
        }
        match groups.iter_mut().find(|g| f.contents[g[0]] == f.contents[k]) {
            Some(g) => g.push(k),
            None => groups.push(smallvec::smallvec![k]),
        }
    }
    if groups.is_empty() {
        out.push_str("nothing is close around me");
        return;
    }
    for (n, cells) in groups.iter().enumerate() {
        if n > 0 {
            out.push_str("; ");
        }
        let from = out.len();
        f.contents[cells[0]].describe_into(out);
        let verb = match &f.contents[cells[0]] {
            focus::Content::Outside => "is",
            _ if out[from..].contains(" and ") => "are close",
            _ => "is close",
        };
        out.push(' ');
        out.push_str(verb);
        out.push(' ');
        for (i, &k) in cells.iter().enumerate() {
            if i > 0 {
                out.push_str(if i + 1 == cells.len() { " and " } else { ", " });
            }
            out.push_str(side(k));
        }
    }
}

/// A cell side as the explanations give it, to the nearest whole number (as `{:.0}` writes
/// it, ties to even), without formatting a float.
struct Whole(f64);

impl std::fmt::Display for Whole {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        let r = self.0.round_ties_even();
        if r.is_finite() && r.abs() < 1e15 && !(r == 0.0 && self.0.is_sign_negative()) {
            write!(f, "{}", r as i64)
        } else {
            write!(f, "{:.0}", self.0)
        }
    }
}

fn explain_step(space: &Space, before: &State, f: &Focus, a: &Act, after: &State, next: Option<&Act>) -> String {
    use std::fmt::Write;
    let t = space.task;
    let side = space.cell[before.level as usize].min();
    let finer = || Whole(space.cell[after.level as usize].min());
    let mut out = String::with_capacity(256);
    // Writing to a String cannot fail.
    let _ = write!(out, "I am in region-{} (focus cells of {})", f.region, Whole(side));
    match a {
        Act::Move(d) => {
            out.push_str("; ");
            surroundings(f, &mut out);
            let _ = write!(out, "; the cell ahead ({0}) is free, so I move {0}.", DIRECTIONS[*d]);
        }
        Act::Rotate(d) => match next {
            Some(Act::Move(m)) if m == d => {
                let _ = write!(out, "; my way leads {0}, so I turn to face {0}.", DIRECTIONS[*d]);
            }
            _ => {
                let _ = write!(
                    out,
                    "; I am at my goal point, so I turn to face {} as the goal asks.",
                    DIRECTIONS[*d]
                );
            }
        },
        Act::Clarify => {
            // Narrow: the coarse move the plan takes next (or, without one, the move ahead)
            // does not fit at the current cell size.
            let heading = match next {
                Some(Act::Move(d) | Act::Rotate(d)) => Some(*d),
                _ => (before.orientation < 8).then_some(before.orientation),
            };
            let blocked = heading.is_some_and(|d| {
                let v = task::direction_vector(d);
                let c = space.cell[before.level as usize];
                let to = before.pos + nalgebra::Vector2::new(v.x * c.x, v.y * c.y);
                !space.free_move(before, &before.pos, &to)
            });
            if blocked {
                out.push_str("; ");
                surroundings(f, &mut out);
                let _ = write!(
                    out,
                    ": the passage is too narrow for cells of {}, so I clarify my focus to cells of {}.",
                    Whole(side),
                    finer()
                );
            } else {
                let _ = write!(
                    out,
                    "; my target is closer than one cell, so I clarify my focus to cells of {}.",
                    finer()
                );
            }
        }
        Act::Abstract => {
            let coarse = focus(space, after);
            let empty = coarse
                .contents
                .iter()
                .enumerate()
                .all(|(k, c)| k == 4 || *c == focus::Content::Nothing);
            let why = if empty {
                "the area ahead is empty"
            } else {
                "the way ahead is long and open enough"
            };
            let _ = write!(out, "; {why}, so I abstract my focus to cells of {}.", finer());
        }
        Act::PickUp(b) => {
            let _ = write!(
                out,
                "; {} is within my reach and my hands are empty, so I pick it up.",
                t.objects[*b].name
            );
        }
        Act::PutDown(b, tb) => {
            let _ = write!(
                out,
                "; {} is within my reach, so I put {} down on it{}.",
                t.objects[*tb].name,
                t.objects[*b].name,
                if space.goal_tables.contains(&(*b, *tb)) {
                    " — where the goal wants it"
                } else {
                    ""
                }
            );
        }
    }
    out
}

/// Readable segments: errands (go to a block, carry it to a table, go to the goal) split
/// where the agent enters another region.
fn segments(space: &Space, steps: &[(Act, State)], start: &State) -> Vec<Subplan> {
    let t = space.task;
    let mut out: Vec<Subplan> = vec![];
    let mut from = 1;
    let mut prev = start.clone();
    let label = |s: &State, region: usize| -> String {
        match s.holding {
            Some(b) => format!("carry {} into region-{region}", t.objects[b].name),
            None => format!("move into region-{region}"),
        }
    };
    for (i, (a, s)) in steps.iter().enumerate() {
        let r_prev = focus::region_of(t.size, &prev.pos);
        let r_now = focus::region_of(t.size, &s.pos);
        let boundary = matches!(a, Act::PickUp(_) | Act::PutDown(..)) || r_now != r_prev || i + 1 == steps.len();
        if boundary {
            let lvl = steps[from - 1..=i]
                .iter()
                .map(|(_, s)| s.level as u32)
                .min()
                .unwrap_or(0);
            let text = match a {
                Act::PickUp(b) => format!("reach {} and pick it up", t.objects[*b].name),
                Act::PutDown(b, tb) => format!(
                    "carry {} to {} and put it down",
                    t.objects[*b].name, t.objects[*tb].name
                ),
                _ if i + 1 == steps.len() => "reach the goal point".to_string(),
                _ => label(s, r_now),
            };
            out.push(Subplan {
                from,
                to: i + 1,
                level: lvl,
                label: text,
                precedent: None,
            });
            from = i + 2;
        }
        prev = s.clone();
    }
    out
}

/// A spatial task's plan JSON.
fn spatial_plan(
    task: &SpatialTask,
    status: PlanStatus,
    steps: Vec<Step>,
    subplans: Vec<Subplan>,
    explanation: String,
    stats: PlanStats,
) -> Plan {
    Plan {
        status,
        kind: TaskKind::Spatial,
        domain: task.domain.clone(),
        problem: task.name.clone(),
        steps,
        subplans,
        explanation,
        stats,
        coalition: None,
    }
}

/// Plans a loaded spatial task.
pub fn plan_spatial(
    task: &SpatialTask,
    time_limit: Option<Duration>,
    node_limit: Option<u64>,
    cancel: Option<&AtomicBool>,
) -> Result<Plan, EngineError> {
    plan_spatial_with(
        task,
        time_limit,
        node_limit,
        cancel,
        crate::engine::experience::NO_PRECEDENTS,
    )
    .map(|(plan, _)| plan)
}

/// Plans a loaded spatial task, first trying `precedents` (candidates of the same goal shape,
/// the most resembling start situation first). Returns the plan and, for a plan made by
/// search, the precedent it leaves.
pub fn plan_spatial_with(
    task: &SpatialTask,
    time_limit: Option<Duration>,
    node_limit: Option<u64>,
    cancel: Option<&AtomicBool>,
    precedents: &[impl Borrow<Precedent>],
) -> Result<(Plan, Option<Precedent>), EngineError> {
    plan_spatial_in(task, None, time_limit, node_limit, cancel, None, precedents)
}

/// [`plan_spatial_with`] given the task's replay space when the caller has built it (for
/// retrieval's keys): built here when precedents need it.
pub fn plan_spatial_in<'t>(
    task: &'t SpatialTask,
    replay_space: Option<Space<'t>>,
    time_limit: Option<Duration>,
    node_limit: Option<u64>,
    cancel: Option<&AtomicBool>,
    progress: Option<&mut dyn FnMut(&crate::engine::search::Progress)>,
    precedents: &[impl Borrow<Precedent>],
) -> Result<(Plan, Option<Precedent>), EngineError> {
    let budget = Budget::new(time_limit, cancel, None);
    plan_spatial_within(task, replay_space, &budget, node_limit, progress, precedents)
}

/// The plan of a spatial task that stopped before it was done: out of time, memory, or
/// cancelled.
fn stopped_plan(task: &SpatialTask, why: Exhausted, mut stats: PlanStats, t0: Instant) -> Plan {
    let (status, explanation) = stopped_outcome(why, &mut stats, t0);
    spatial_plan(task, status, vec![], vec![], explanation, stats)
}

/// The status and explanation of a spatial run (one agent's or a coalition's) that stopped
/// for `why`, with its time and what stopped it written into `stats`.
pub(crate) fn stopped_outcome(why: Exhausted, stats: &mut PlanStats, t0: Instant) -> (PlanStatus, String) {
    stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
    match why {
        Exhausted::Cancelled => (PlanStatus::Cancelled, "Planning was cancelled.".to_string()),
        Exhausted::Time => {
            stats.stopped_by = Some("time".into());
            (PlanStatus::Timeout, "No plan within the limits.".to_string())
        }
        Exhausted::Memory { .. } => {
            stats.stopped_by = Some("memory".into());
            (PlanStatus::Timeout, format!("No plan within the limits: {why}."))
        }
    }
}

/// A spatial plan and the precedent it leaves (none for a plan replayed whole).
type Planned = (Plan, Option<Precedent>);

/// [`plan_spatial_in`] within `budget`: its deadline, cancel flag and memory allowance hold
/// in every phase (the distance fields, the reach grid, the search, a coalition's parts).
pub fn plan_spatial_within<'t>(
    task: &'t SpatialTask,
    replay_space: Option<Space<'t>>,
    budget: &Budget,
    node_limit: Option<u64>,
    progress: Option<&mut dyn FnMut(&crate::engine::search::Progress)>,
    precedents: &[impl Borrow<Precedent>],
) -> Result<Planned, EngineError> {
    if task.team.len() > 1 {
        // A coalition on one map: its parts' experience comes through `plan_team`, whose
        // caller asks the base part by part.
        let (plan, _) = team::plan_team_within(task, budget, node_limit, 0, None)?;
        return Ok((plan, None));
    }
    let t0 = Instant::now();
    let mut stats = PlanStats::default();
    // A run cancelled (or out of time) before it began plans nothing.
    if let Err(why) = budget.check() {
        return Ok((stopped_plan(task, why, stats, t0), None));
    }
    let no_plan =
        |status, explanation: String, stats| Ok((spatial_plan(task, status, vec![], vec![], explanation, stats), None));
    // Case-based first: a precedent replayed by the domain's rules needs no distance fields.
    if !precedents.is_empty()
        && let Some(space) = replay_space.or_else(|| Space::for_replay(task).ok())
        && let Some(planned) = reuse(&space, precedents, budget, &mut stats, t0)?
    {
        return Ok(planned);
    }
    if let Err(why) = budget.check() {
        return Ok((stopped_plan(task, why, stats, t0), None));
    }
    let space = match Space::within(task, budget) {
        Ok(s) => s,
        Err(search::Unbuilt::Unsolvable(why)) => {
            stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
            return no_plan(PlanStatus::Unsolvable, format!("No plan: {why}."), stats);
        }
        Err(search::Unbuilt::Exhausted(why)) => return Ok((stopped_plan(task, why, stats, t0), None)),
    };
    match cut_off(&space, budget) {
        Ok(None) => {}
        Ok(Some(why)) => {
            stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
            return no_plan(PlanStatus::Unsolvable, format!("No plan: {why}."), stats);
        }
        Err(why) => return Ok((stopped_plan(task, why, stats, t0), None)),
    }
    stats.grounding_ms = t0.elapsed().as_secs_f64() * 1000.0;
    // The search takes a shared callback; the caller's is borrowed mutably inside it.
    let progress = progress.map(std::cell::RefCell::new);
    let tell = |p: &crate::engine::search::Progress| {
        if let Some(f) = &progress {
            (f.borrow_mut())(p)
        }
    };
    let outcome = search::search_within(
        &space,
        budget,
        node_limit,
        progress
            .is_some()
            .then_some(&tell as &dyn Fn(&crate::engine::search::Progress)),
    );
    stats.search_ms = t0.elapsed().as_secs_f64() * 1000.0 - stats.grounding_ms;
    let (status, expanded, explanation) = match outcome {
        Outcome::Solved(found) => {
            let start = space.start();
            let left = precedent::precedent_of(&space, &start, &found.steps);
            let plan = render(&space, &found, stats, t0, None)?;
            return Ok((plan, left));
        }
        Outcome::Unsolvable { expanded, why } => (PlanStatus::Unsolvable, expanded, format!("No plan: {why}.")),
        Outcome::Timeout { expanded } => {
            stats.stopped_by = Some("time".into());
            (PlanStatus::Timeout, expanded, "No plan within the limits.".into())
        }
        Outcome::Cancelled { expanded } => (PlanStatus::Cancelled, expanded, "Planning was cancelled.".into()),
    };
    stats.expanded = expanded;
    stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
    no_plan(status, explanation, stats)
}

/// The precedents of `space`'s domain and goal, the most resembling first: the first that
/// replays whole is the plan; else the most resembling one whose steps partly apply,
/// joined by a short search (a bounded attempt, then the search from scratch). A stopped
/// budget gives the stopped plan; `None`: no precedent serves.
fn reuse(
    space: &Space,
    precedents: &[impl Borrow<Precedent>],
    budget: &Budget,
    stats: &mut PlanStats,
    t0: Instant,
) -> Result<Option<Planned>, EngineError> {
    let task = space.task;
    let start = space.start();
    let key = precedent::goal_key(space);
    let domain = precedent::domain_of(task);
    let mut candidates: Vec<(usize, &Precedent)> = precedents
        .iter()
        .map(|p| p.borrow())
        .filter(|p| p.domain == domain && p.goal_key() == key)
        .map(|p| (precedent::resemblance(space, &start, p), p))
        .collect();
    candidates.sort_by_key(|(r, _)| std::cmp::Reverse(*r));
    for &(_, p) in &candidates {
        if let Err(why) = budget.check() {
            return Ok(Some((stopped_plan(task, why, stats.clone(), t0), None)));
        }
        if let Some(steps) = precedent::replay(space, &start, p) {
            let id = crate::engine::experience::precedent_id(p);
            let found = search::Found {
                steps,
                expanded: 0,
                generated: 0,
                seeded: 0,
            };
            stats.reused = true;
            stats.precedents_used = vec![id.clone()];
            let reused = vec![true; found.steps.len()];
            let plan = render(space, &found, stats.clone(), t0, Some((&id, &reused)))?;
            return Ok(Some((plan, None)));
        }
    }
    let mut mending = mend_budget(&candidates);
    for &(_, p) in &candidates {
        if mending == 0 {
            break;
        }
        if let Err(why) = budget.check() {
            return Ok(Some((stopped_plan(task, why, stats.clone(), t0), None)));
        }
        // A plan none of whose steps are the precedent's is no reuse of it.
        if let Some(m) = precedent::mend(space, &start, p, &mut mending)
            && m.reused.iter().any(|&r| r)
            && m.steps.len() <= longest_mend(p)
        {
            let id = crate::engine::experience::precedent_id(p);
            let found = search::Found {
                steps: m.steps,
                expanded: m.expanded,
                generated: m.generated,
                seeded: 0,
            };
            stats.reused = true;
            stats.precedents_used = vec![id.clone()];
            let plan = render(space, &found, stats.clone(), t0, Some((&id, &m.reused)))?;
            let left = precedent::precedent_of(space, &start, &found.steps);
            return Ok(Some((plan, left)));
        }
    }
    Ok(None)
}

/// Why no plan exists when walls and tables cut the agent off from a place it must reach
/// (within reach of each goal block and its table, the goal point); `None` when none is.
fn cut_off(space: &Space, budget: &Budget) -> Result<Option<String>, Exhausted> {
    let task = space.task;
    let r = task.agent().r;
    let mut targets: Vec<(nalgebra::Point2<f64>, f64, String)> = vec![];
    let at_start = space.start();
    for &(b, tb) in space
        .goal_tables
        .iter()
        .filter(|&&(b, tb)| at_start.blocks[b] != search::BlockAt::Table(tb))
    {
        for o in [b, tb] {
            let ob = &task.objects[o];
            targets.push((ob.pos, r + ob.r + 4.0 * r, format!("within reach of {}", ob.name)));
        }
    }
    if let Some(g) = task.goal_point {
        targets.push((g, task.tolerance, format!("its goal point ({:.1}, {:.1})", g.x, g.y)));
    }
    let points: Vec<_> = targets.iter().map(|(p, w, _)| (*p, *w)).collect();
    Ok(field::cut_off(task, &points, budget)?.map(|k| {
        format!(
            "walls and tables cut the agent off from {}: even a disc of radius r − {:.1} finds no way there, so no plan exists",
            targets[k].2,
            (task.size.x.max(task.size.y) / 100.0).min(r / 2.0)
        )
    }))
}

/// Situations a partial reuse may expand in all, joining the parts of the precedents
/// offered: a few per step of the longest (a detour around what blocks its way), far fewer
/// than a search from scratch spends on a task of that length.
/// The most steps a mended plan of `p` may take. A mend follows the precedent's way with
/// short detours, so on a task it fits it is about as long as the precedent (often shorter:
/// the way is straightened); a mend much longer than that is mostly detours — a precedent
/// from another layout whose goal only looks alike — and a search from scratch does better.
fn longest_mend(p: &Precedent) -> usize {
    let n = p.columns.len();
    n + n / 4 + 4
}

fn mend_budget(candidates: &[(usize, &Precedent)]) -> u64 {
    let longest = candidates.iter().map(|(_, p)| p.columns.len()).max().unwrap_or(0) as u64;
    48 + 12 * longest
}

/// The plan of found steps: explanations, states, sub-plans, the summary; checked by the
/// independent spatial validator before it is returned.
fn render(
    space: &Space,
    found: &search::Found,
    mut stats: PlanStats,
    t0: Instant,
    precedent: Option<(&str, &[bool])>,
) -> Result<Plan, EngineError> {
    let task = space.task;
    stats.expanded = found.expanded;
    stats.generated = found.generated;
    let start = space.start();
    // Record every situation of the plan as sign meanings (focus and map situations).
    // A plan found by search records each of its situations as sign meanings; a replayed
    // precedent does not rebuild them: the precedent's own sign holds its situations (as a
    // replayed PDDL precedent builds no grounded model).
    let mut signs = precedent.is_none().then(SituationSigns::new);
    // Each situation's focus is computed once: it explains the next step and is recorded.
    let mut prev = start.clone();
    let mut prev_focus = focus(space, &start);
    if let Some(signs) = signs.as_mut() {
        signs.record("situation-start", space, &start, &prev_focus);
    }
    let mut steps = vec![];
    for (i, (a, s)) in found.steps.iter().enumerate() {
        let next = found.steps.get(i + 1).map(|x| &x.0);
        let explanation = explain_step(space, &prev, &prev_focus, a, s, next);
        let f = focus(space, s);
        if let Some(signs) = signs.as_mut() {
            signs.record(&format!("situation-{}", i + 1), space, s, &f);
        }
        steps.push(Step {
            index: i + 1,
            action: action_name(a).to_string(),
            args: args(task, a),
            agent: task.agent_name.clone(),
            kind: StepKind::Action,
            level: s.level as u32,
            precedent: precedent.filter(|(_, r)| r[i]).map(|(id, _)| id.to_string()),
            explanation,
            state: Some(state_of(space, s, &f)),
            t: None,
        });
        prev = s.clone();
        prev_focus = f;
    }
    let mut subplans = segments(space, &found.steps, &start);
    // A sub-plan is the precedent's when all its steps are.
    for sp in &mut subplans {
        sp.precedent = precedent
            .filter(|(_, r)| r[sp.from - 1..sp.to].iter().all(|&x| x))
            .map(|(id, _)| id.to_string());
    }
    let moves = found.steps.iter().filter(|(a, _)| matches!(a, Act::Move(_))).count();
    let levels = found.steps.iter().map(|(_, s)| s.level).max().unwrap_or(0);
    let end = found.steps.last().map(|(_, s)| s.clone()).unwrap_or(start);
    let explanation = format!(
        "In {} steps ({} moves, focus levels 0–{}) I go from region-{} to region-{}{}; I end {:.1} from my goal point facing {}.",
        steps.len(),
        moves,
        levels,
        focus::region_of(task.size, &task.agent().pos),
        focus::region_of(task.size, &end.pos),
        if space.goal_tables.is_empty() {
            String::new()
        } else {
            format!(
                ", placing {}",
                space
                    .goal_tables
                    .iter()
                    .map(|&(b, tb)| format!("{} on {}", task.objects[b].name, task.objects[tb].name))
                    .collect::<Vec<_>>()
                    .join(" and ")
            )
        },
        task.goal_point.map_or(0.0, |g| (end.pos - g).norm()),
        task::orientation_name(end.orientation).unwrap_or("as I started")
    );
    stats.facts = signs.map_or(0, |s| s.model.matrix_count());
    stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let plan = spatial_plan(task, PlanStatus::Solved, steps, subplans, explanation, stats);
    // Every plan is replayed by the independent checker before anyone sees it.
    crate::engine::validate::spatial::validate_spatial(task, &plan).map_err(EngineError::InvalidPlan)?;
    Ok(plan)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A live view is told of the search while it runs: expansions growing, the estimate of
    /// the best situation so far, and the clarification level.
    #[test]
    fn the_search_reports_progress_with_the_clarification_level() {
        let dir = env!("CARGO_MANIFEST_DIR");
        let read = |f: &str| std::fs::read_to_string(format!("{dir}/examples/spatial/{f}")).unwrap();
        let t = load(&read("domain.json"), &read("two-rooms.json")).unwrap();
        let mut seen: Vec<crate::engine::search::Progress> = vec![];
        let mut tell = |p: &crate::engine::search::Progress| seen.push(*p);
        let (plan, _) = plan_spatial_in(
            &t,
            None,
            None,
            None,
            None,
            Some(&mut tell),
            crate::engine::experience::NO_PRECEDENTS,
        )
        .unwrap();
        assert_eq!(plan.status, PlanStatus::Solved);
        assert!(
            !seen.is_empty(),
            "a search of {} expansions reports",
            plan.stats.expanded
        );
        assert!(
            seen.windows(2)
                .all(|w| w[0].expanded < w[1].expanded && w[0].elapsed_ms <= w[1].elapsed_ms)
        );
        assert!(
            seen.iter()
                .all(|p| p.level.is_some() && p.expanded <= plan.stats.expanded)
        );
        // Without a callback the plan is the same (determinism).
        let (again, _) = plan_spatial_in(
            &t,
            None,
            None,
            None,
            None,
            None,
            crate::engine::experience::NO_PRECEDENTS,
        )
        .unwrap();
        assert_eq!(again.steps, plan.steps);
    }
}
