//! Spatial coalitions: several agents on one map. The agents act one after another: each
//! plans its own part on the map as it then is — the agents that have not moved yet at
//! their starts, those that have at their ends, all of them obstacles — so no move of one
//! sweeps through another. Every order of the agents (all of them for up to three agents,
//! each rotation for more) that lets each reach its goal is a candidate; every agent ranks
//! the candidates by the coalition's rules and the coalition votes, as for PDDL tasks. Each
//! of the goal's blocks is carried by the first agent in the order able to carry it the whole
//! way, or, where capabilities (areas, blocks) allow no one that, handed from agent to agent
//! over tables (see [`super::legs`]); every agent leaves the other blocks be.

use super::search::Space;
use super::task::SpatialTask;
use crate::engine::EngineError;
use crate::engine::budget::{Budget, Exhausted};
use crate::engine::coalition::select::{Figures, Shape};
use crate::engine::coalition::{Candidate, decide};
use crate::engine::experience::Precedent;
use crate::engine::plan::{Plan, PlanStats, PlanStatus, Step, StepKind, Subplan, TaskKind};
use nalgebra::Point2;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// Orders of `n` agents to try.
fn orders(n: usize) -> Vec<Vec<usize>> {
    if n <= 3 {
        let mut out = vec![];
        let mut p: Vec<usize> = (0..n).collect();
        permute(&mut p, 0, &mut out);
        out
    } else {
        (0..n).map(|s| (0..n).map(|i| (s + i) % n).collect()).collect()
    }
}

fn permute(p: &mut Vec<usize>, k: usize, out: &mut Vec<Vec<usize>>) {
    if k == p.len() {
        out.push(p.clone());
        return;
    }
    for i in k..p.len() {
        p.swap(k, i);
        permute(p, k + 1, out);
        p.swap(k, i);
    }
    // Lexicographic order, whatever the swaps made of it.
    if k == 0 {
        out.sort();
    }
}

/// Experience for the parts of a coalition's plan: asked with each part's own space (the map
/// as that agent sees it then), it answers the precedents to try, the most resembling first.
pub type PartPrecedents<'e> = &'e mut dyn FnMut(&Space) -> Vec<Arc<Precedent>>;

/// Plans a spatial task with two or more agents; `seed` settles the vote's ties. Each part
/// first tries the precedents `experience` offers for it, and the plan comes with the
/// precedents the parts of every candidate leave (none for a part replayed whole).
pub fn plan_team(
    task: &SpatialTask,
    time_limit: Option<Duration>,
    node_limit: Option<u64>,
    cancel: Option<&AtomicBool>,
    seed: u64,
    experience: Option<PartPrecedents>,
) -> Result<(Plan, Vec<Precedent>), EngineError> {
    let budget = Budget::new(time_limit, cancel, None);
    plan_team_within(task, &budget, node_limit, seed, experience)
}

/// [`plan_team`] within `budget`: each part plans within a side budget of its share of the
/// time left.
pub fn plan_team_within(
    task: &SpatialTask,
    budget: &Budget,
    node_limit: Option<u64>,
    seed: u64,
    mut experience: Option<PartPrecedents>,
) -> Result<(Plan, Vec<Precedent>), EngineError> {
    let t0 = Instant::now();
    let mut stats = PlanStats::default();
    let blocks = match super::legs::to_move(task) {
        Ok(b) => b,
        Err(why) => {
            stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
            return Ok((
                no_plan(task, PlanStatus::Unsolvable, format!("No plan: {why}."), stats),
                vec![],
            ));
        }
    };
    let stop = |why: Exhausted, mut stats: PlanStats| {
        let (status, explanation) = super::stopped_outcome(why, &mut stats, t0);
        Ok((no_plan(task, status, explanation, stats), vec![]))
    };
    // A run cancelled (or out of time) before it began plans nothing.
    if let Err(why) = budget.check() {
        return stop(why, stats);
    }
    let reach = match super::legs::Reach::of(task, budget) {
        Ok(r) => r,
        Err(why) => return stop(why, stats),
    };
    let team = Team {
        task,
        budget,
        node_limit,
        names: task.team.iter().map(|m| m.name.clone()).collect(),
        blocks,
        reach,
        orders: orders(task.team.len()),
    };
    let tried = team.try_orders(&mut experience, &mut stats)?;
    if tried.candidates.is_empty() {
        stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
        let (status, explanation) = team.why_no_order(&tried);
        if let Some(status) = tried.stopped {
            stats.stopped_by = (status == PlanStatus::Timeout).then(|| "time".to_string());
        }
        return Ok((no_plan(task, status, explanation, stats), vec![]));
    }
    let (plan, left) = team.elect(tried, seed, stats, t0);
    // The whole coalition's plan, checked as one: each agent in its area, carrying only what
    // it may, clear of the others where they stand.
    crate::engine::validate::spatial::validate_spatial(task, &plan).map_err(EngineError::InvalidPlan)?;
    Ok((plan, left))
}

/// What every phase of a coalition's planning reads.
struct Team<'a> {
    task: &'a SpatialTask,
    budget: &'a Budget<'a>,
    node_limit: Option<u64>,
    names: Vec<String>,
    /// The goal's blocks and where each must end.
    blocks: Vec<(usize, super::legs::Goal)>,
    reach: super::legs::Reach,
    /// The orders of the agents to try.
    orders: Vec<Vec<usize>>,
}

/// An order of the agents in which every agent's part was planned.
struct OrderPlan {
    order: Vec<usize>,
    parts: Vec<Plan>,
    legs: Vec<super::legs::Leg>,
    /// The precedents its parts leave.
    left: Vec<Precedent>,
}

/// The parts of one order planned so far.
struct Parts {
    parts: Vec<Plan>,
    left: Vec<Precedent>,
    /// The status of a part that ran out of time or was cancelled.
    stopped: Option<PlanStatus>,
}

/// What trying the orders found.
struct Tried {
    candidates: Vec<OrderPlan>,
    /// Orders in which some block cannot get from hand to hand.
    unplaced: usize,
    /// A part that ran out of time (or was cancelled) says nothing about whether a plan
    /// exists.
    stopped: Option<PlanStatus>,
}

impl Team<'_> {
    /// Plans every order's parts; the orders whose parts all succeed are the candidates.
    fn try_orders(&self, experience: &mut Option<PartPrecedents>, stats: &mut PlanStats) -> Result<Tried, EngineError> {
        let mut tried = Tried {
            candidates: vec![],
            unplaced: 0,
            stopped: None,
        };
        for order in &self.orders {
            match self.budget.check() {
                Err(Exhausted::Cancelled) => {
                    tried.stopped = Some(PlanStatus::Cancelled);
                    break;
                }
                Err(_) => {
                    tried.stopped.get_or_insert(PlanStatus::Timeout);
                    break;
                }
                Ok(()) => {}
            }
            let Ok(legs) = super::legs::legs(self.task, &self.reach, order, &self.blocks) else {
                tried.unplaced += 1;
                continue;
            };
            let tries_left = (self.orders.len() - tried.candidates.len()).max(1) as u32;
            let Parts { parts, left, stopped } = self.plan_parts(order, &legs, tries_left, experience, stats)?;
            if let Some(status) = stopped {
                let cancelled = tried.stopped == Some(PlanStatus::Cancelled) || status == PlanStatus::Cancelled;
                tried.stopped = Some(if cancelled {
                    PlanStatus::Cancelled
                } else {
                    PlanStatus::Timeout
                });
            }
            if parts.len() == order.len() {
                tried.candidates.push(OrderPlan {
                    order: order.clone(),
                    parts,
                    legs,
                    left,
                });
            }
        }
        Ok(tried)
    }

    /// Plans the agents' parts of `order` one after another, each on the map as the parts
    /// before it left it, until one fails.
    fn plan_parts(
        &self,
        order: &[usize],
        legs: &[super::legs::Leg],
        tries_left: u32,
        experience: &mut Option<PartPrecedents>,
        stats: &mut PlanStats,
    ) -> Result<Parts, EngineError> {
        let task = self.task;
        let mut done = Parts {
            parts: vec![],
            left: vec![],
            stopped: None,
        };
        let mut pos: Vec<Point2<f64>> = task.objects.iter().map(|o| o.pos).collect();
        for &k in order {
            // An agent whose goal another agent still stands on cannot go yet: this order fails.
            let me = &task.team[k];
            let r = task.objects[me.object].r;
            let blocked = me.goal_point.is_some_and(|g| {
                task.team
                    .iter()
                    .enumerate()
                    .any(|(j, o)| j != k && (pos[o.object] - g).norm() < r + task.objects[o.object].r)
            });
            if blocked {
                return Ok(done);
            }
            let mine: Vec<(usize, Point2<f64>)> = legs
                .iter()
                .filter(|l| l.agent == k)
                .map(|l| (l.block, task.objects[l.to].pos))
                .collect();
            let view = task.seen_by(k, &pos, &mine);
            // Each order gets its share of the time left, so one that cannot work does not
            // take it all.
            let part = self.budget.sub(self.budget.remaining().map(|t| t / tries_left));
            let space = Space::for_replay(&view).ok();
            let offered = match (experience.as_mut(), &space) {
                (Some(ask), Some(sp)) => ask(sp),
                _ => vec![],
            };
            stats.precedents_offered += offered.len();
            let (plan, leaves) = super::plan_spatial_within(&view, space, &part, self.node_limit, None, &offered)?;
            stats.expanded += plan.stats.expanded;
            stats.generated += plan.stats.generated;
            if plan.status != PlanStatus::Solved {
                let stopped = matches!(plan.status, PlanStatus::Timeout | PlanStatus::Cancelled);
                done.stopped = stopped.then_some(plan.status);
                return Ok(done);
            }
            after_part(task, k, &plan, &mut pos);
            done.parts.push(plan);
            done.left.extend(leaves);
        }
        Ok(done)
    }

    /// Why no order is a candidate: the status and the plan's explanation.
    fn why_no_order(&self, tried: &Tried) -> (PlanStatus, String) {
        let agents = crate::engine::explain::list(&self.names);
        match tried.stopped {
            Some(PlanStatus::Cancelled) => return (PlanStatus::Cancelled, "Planning was cancelled.".into()),
            Some(status) => {
                return (
                    status,
                    format!(
                        "No plan within the limits: some order of {agents} ran out of time before its agents' parts were planned."
                    ),
                );
            }
            None => {}
        }
        // Every order failed to hand some block on: say what the agents lack, or that the
        // blocks need different orders.
        let explanation = if tried.unplaced == self.orders.len() {
            match self
                .blocks
                .iter()
                .find(|&&(b, g)| !super::legs::placeable(self.task, &self.reach, &self.orders, b, g))
            {
                Some(&(b, goal)) => format!("No plan: {}.", super::legs::why_not(self.task, &self.reach, b, goal)),
                None => format!(
                    "No plan: each block can be handed on in some order of {agents}, but no one order suits them all (the agents act one after another)."
                ),
            }
        } else {
            format!(
                "No plan: in no order of {agents} can each agent reach its goal while the others stand where they are."
            )
        };
        (PlanStatus::Unsolvable, explanation)
    }

    /// The rules and the vote, as for a PDDL coalition (every agent finds every order), and
    /// the winner's parts as one plan; with every candidate's precedents, the winner's first.
    fn elect(&self, tried: Tried, seed: u64, mut stats: PlanStats, t0: Instant) -> (Plan, Vec<Precedent>) {
        let names = &self.names;
        let candidates = tried.candidates;
        let all: Vec<(Shape, Figures)> = candidates.iter().map(|c| shape_of(&c.parts)).collect();
        let ids: Vec<usize> = (0..all.len()).collect();
        let own = vec![ids; names.len()];
        let d = decide(names, &all, &own, seed).expect("a candidate for every agent");
        let winner = d.winner;
        let speaker = names[d.picked.iter().position(|&c| c == winner).expect("a voter")].clone();
        let won = &candidates[winner];
        // The winner's parts: the precedents they used (raised when the plan is saved).
        for p in &won.parts {
            for id in &p.stats.precedents_used {
                if !stats.precedents_used.contains(id) {
                    stats.precedents_used.push(id.clone());
                }
            }
        }
        stats.reused = won.parts.iter().any(|p| p.stats.reused);
        let order_names: Vec<String> = won.order.iter().map(|&k| names[k].clone()).collect();
        let why = d.sentence(names, &format!(" ({} one after another)", order_names.join(", then ")));
        let (steps, subplans) = self.merge(won, &speaker);
        let summaries: Vec<String> = won
            .parts
            .iter()
            .zip(&won.order)
            .map(|(p, &k)| format!("{}: {}", names[k], p.explanation))
            .collect();
        let explanation = format!("{} {why}", summaries.join(" Then "));
        let reports = candidates
            .iter()
            .zip(&all)
            .enumerate()
            .map(|(id, (c, (s, f)))| candidate_report(names, id, &c.order, s, f))
            .collect();
        let report = d.into_report(names.clone(), speaker, communication(names), reports, seed, why);
        stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
        let plan = Plan {
            status: PlanStatus::Solved,
            kind: TaskKind::Spatial,
            domain: self.task.domain.clone(),
            problem: self.task.name.clone(),
            steps,
            subplans,
            explanation,
            stats,
            coalition: Some(report),
        };
        (plan, every_left(candidates, winner))
    }

    /// The parts of `won` in order as one plan's steps, renumbered (the sub-plans name their
    /// agent), and the speaker's message to the others as the last step.
    fn merge(&self, won: &OrderPlan, speaker: &str) -> (Vec<Step>, Vec<Subplan>) {
        let names = &self.names;
        let mut steps: Vec<Step> = vec![];
        let mut subplans: Vec<Subplan> = vec![];
        let mut told: Vec<String> = vec![];
        let mut asks: Vec<String> = vec![];
        for (part, &k) in won.parts.iter().zip(&won.order) {
            let first = steps.len() + 1;
            for sp in &part.subplans {
                subplans.push(Subplan {
                    from: sp.from + first - 1,
                    to: sp.to + first - 1,
                    label: format!("{}: {}", names[k], sp.label),
                    ..sp.clone()
                });
            }
            let mut handed: Vec<String> = vec![];
            for st in &part.steps {
                let mut step = Step {
                    index: steps.len() + 1,
                    ..st.clone()
                };
                if let Some(note) = hand_over_note(self.task, names, &won.legs, &self.blocks, k, st) {
                    if st.action == "put-down" {
                        // The part's goal was the hand-over table, not the task's.
                        step.explanation = step.explanation.replace(" — where the goal wants it.", ".");
                        handed.push(note.1);
                    }
                    step.explanation.push(' ');
                    step.explanation.push_str(&note.0);
                }
                steps.push(step);
            }
            let range = if steps.len() > first {
                format!("steps {first}–{}", steps.len())
            } else {
                format!("step {first}")
            };
            let me = names[k] == speaker;
            told.push(told_of(&names[k], me, part, &range, &handed));
            if !me {
                asks.push(if part.steps.is_empty() {
                    format!("{}, nothing is needed of you this time", names[k])
                } else {
                    format!("{}, please do {range}", names[k])
                });
            }
        }
        let mut message = format!("I, {speaker}, made a plan: {}", told.join(", then "));
        if !asks.is_empty() {
            message.push_str("; ");
            message.push_str(&asks.join("; "));
        }
        message.push('.');
        steps.push(Step {
            index: steps.len() + 1,
            action: communication(names).into(),
            args: names.iter().filter(|n| *n != speaker).cloned().collect(),
            agent: speaker.to_string(),
            kind: StepKind::Communicate,
            level: 0,
            precedent: None,
            explanation: message,
            state: None,
            t: None,
        });
        (steps, subplans)
    }
}

/// Two agents notify each other; more broadcast.
fn communication(names: &[String]) -> &'static str {
    if names.len() == 2 { "notify" } else { "broadcast" }
}

/// Where the blocks agent `k`'s part put down now lie, where the agent ends, and a block it
/// still holds there with it.
fn after_part(task: &SpatialTask, k: usize, plan: &Plan, pos: &mut [Point2<f64>]) {
    for st in plan
        .steps
        .iter()
        .filter(|s| s.action == "put-down" && s.args.len() == 2)
    {
        if let (Some(b), Some(t)) = (task.index_of(&st.args[0]), task.index_of(&st.args[1])) {
            pos[b] = pos[t];
        }
    }
    let me = task.team[k].object;
    if let Some(s) = plan.steps.iter().rev().find_map(|s| s.state.as_ref()) {
        pos[me] = Point2::new(s.x, s.y);
        if let Some(b) = s.holding.as_deref().and_then(|h| task.index_of(h)) {
            pos[b] = pos[me];
        }
    }
}

/// A candidate's steps as the coalition's rules read them, and its figures.
fn shape_of(parts: &[Plan]) -> (Shape, Figures) {
    let steps = parts.iter().flat_map(|p| p.steps.iter());
    let s = Shape {
        actors: steps.clone().map(|st| Some(st.agent.clone())).collect(),
        actions: steps.clone().map(|st| st.action.clone()).collect(),
        args: steps.map(|st| st.args.join(" ")).collect(),
    };
    let f = Figures::of(&s, &[]);
    (s, f)
}

/// What the speaker's message says of agent `name`'s part (`me`: the speaker's own).
fn told_of(name: &str, me: bool, part: &Plan, range: &str, handed: &[String]) -> String {
    if part.steps.is_empty() {
        return if me {
            "I have nothing to do".to_string()
        } else {
            format!("{name} has nothing to do")
        };
    }
    let who = if me { "I go".to_string() } else { format!("{name} goes") };
    let moves = part.steps.iter().filter(|s| s.action == "move").count();
    let handed: Vec<String> = handed
        .iter()
        .map(|h| {
            if me {
                format!("I leave {h}")
            } else {
                format!("{name} leaves {h}")
            }
        })
        .collect();
    if handed.is_empty() {
        format!("{who} ({range}, {moves} moves)")
    } else {
        format!("{who} ({range}, {moves} moves; {})", handed.join(", "))
    }
}

/// The report of candidate `id`, the order `order` of the agents.
fn candidate_report(names: &[String], id: usize, order: &[usize], s: &Shape, f: &Figures) -> Candidate {
    let mut steps = vec![format!(
        "order: {}",
        order.iter().map(|&k| names[k].as_str()).collect::<Vec<_>>().join(", ")
    )];
    steps.extend(
        s.actors
            .iter()
            .zip(&s.actions)
            .map(|(a, x)| format!("{}: {x}", a.as_deref().unwrap_or(""))),
    );
    Candidate {
        id,
        found_by: names.to_vec(),
        length: f.length,
        longest_run: f.longest_run,
        agents: f.agents,
        failed_roles: f.failed_roles,
        proven_roles: f.proven_roles,
        steps,
    }
}

/// Every candidate's parts are plans found and checked for the map as their agent saw it:
/// all are kept (the winner's first, each once), so that a later run of the task replays
/// every order it weighs, not only the one that won.
fn every_left(candidates: Vec<OrderPlan>, winner: usize) -> Vec<Precedent> {
    let mut by: Vec<Vec<Precedent>> = candidates.into_iter().map(|c| c.left).collect();
    let mut left = std::mem::take(&mut by[winner]);
    for p in by.into_iter().flatten() {
        let id = crate::engine::experience::structure_id(&p);
        if !left.iter().any(|q| crate::engine::experience::structure_id(q) == id) {
            left.push(p);
        }
    }
    left
}

/// A plan without steps.
fn no_plan(task: &SpatialTask, status: PlanStatus, explanation: String, stats: PlanStats) -> Plan {
    Plan {
        status,
        kind: TaskKind::Spatial,
        domain: task.domain.clone(),
        problem: task.name.clone(),
        steps: vec![],
        subplans: vec![],
        explanation,
        stats,
        coalition: None,
    }
}

/// What a step of agent `k` means for a hand-over: the sentence for its explanation and, for
/// a put-down, what the message says is left where ("block-a on table-2 for r2"). A block's
/// legs are in the order of its chain; the agent whose goal holds it has no leg of its own.
fn hand_over_note(
    task: &SpatialTask,
    names: &[String],
    legs: &[super::legs::Leg],
    blocks: &[(usize, super::legs::Goal)],
    k: usize,
    st: &Step,
) -> Option<(String, String)> {
    use super::legs::Goal;
    let b = task.index_of(st.args.first()?)?;
    let goal = blocks.iter().find(|(x, _)| *x == b)?.1;
    let of_b: Vec<&super::legs::Leg> = legs.iter().filter(|l| l.block == b).collect();
    let name = |o: usize| task.objects[o].name.as_str();
    let mine = of_b.iter().position(|l| l.agent == k);
    match st.action.as_str() {
        "put-down" => {
            let t = task.index_of(st.args.get(1)?)?;
            let i = mine?;
            if of_b[i].to != t {
                return None;
            }
            // Who takes it on from here: the next leg's agent, or the agent to end holding it.
            let other = match (of_b.get(i + 1), goal) {
                (Some(n), _) => n.agent,
                (None, Goal::Held(h)) => h,
                (None, Goal::Table(_)) => return None,
            };
            let target = match goal {
                Goal::Table(g) => name(g).to_string(),
                Goal::Held(h) => names[h].clone(),
            };
            let (bn, tn, on) = (name(b), name(t), &names[other]);
            Some((
                format!(
                    "A hand-over: I cannot bring {bn} to {target} myself, so I leave it on {tn} for {on} to pick up."
                ),
                format!("{bn} on {tn} for {on}"),
            ))
        }
        "pick-up" => {
            // The leg before this agent's (or the last one, when its goal is to hold it).
            let before = match mine {
                Some(i) => of_b[..i].last().copied(),
                None if goal == Goal::Held(k) => of_b.last().copied(),
                None => None,
            }?;
            let then = match mine {
                Some(i) => format!("carry on to {}", name(of_b[i].to)),
                None => "hold".to_string(),
            };
            Some((
                format!(
                    "A hand-over: {} left {} on {} for me to {then}.",
                    names[before.agent],
                    name(b),
                    name(before.to)
                ),
                String::new(),
            ))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn orders_are_every_permutation_up_to_three_then_rotations() {
        assert_eq!(super::orders(2), vec![vec![0, 1], vec![1, 0]]);
        assert_eq!(super::orders(3).len(), 6);
        assert_eq!(super::orders(3)[0], vec![0, 1, 2]);
        assert_eq!(
            super::orders(4),
            vec![vec![0, 1, 2, 3], vec![1, 2, 3, 0], vec![2, 3, 0, 1], vec![3, 0, 1, 2]]
        );
    }
}
