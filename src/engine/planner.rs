//! The engine's front door: task in, validated and explained plan out.

use super::budget::{Budget, Exhausted};
use super::coalition;
use super::error::EngineError;
use super::experience::{self, Precedent};
use super::explain;
use super::ground::{ground, ground_in};
use super::pddl::{Domain, PddlError, Problem};
use super::plan::{Plan, PlanStats, PlanStatus, Step, StepKind, Subplan, TaskKind};
use super::schedule;
use super::search::{self, Limits, Progress, Status, improve};
use super::task::{ActionId, GroundTask};
use super::validate;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// What a caller may set for one planning run.
#[derive(Clone, Debug)]
pub struct PlanOptions {
    pub time_limit: Option<Duration>,
    pub node_limit: Option<u64>,
    /// Improve the first plan: redundant steps removed, then cheaper plans looked for near
    /// it within `improve_ms` (on by default).
    pub improve: bool,
    /// Time improvement may take after the first plan (`None`: a default share of the first
    /// plan's; see [`improve_work`]).
    pub improve_ms: Option<u64>,
    /// The lead search strategy, and those that search beside it in turns.
    pub strategy: search::Strategy,
    pub companions: Vec<search::Strategy>,
    /// Precedents to try before searching (the caller's experience base).
    /// Shared: the experience base's decoded precedents, not copies of them.
    pub precedents: Vec<std::sync::Arc<Precedent>>,
    /// Multi-agent tasks: how agents fared at actions before (oldest first), which role
    /// assignment heeds.
    pub interactions: Vec<coalition::select::Outcome>,
    /// Multi-agent tasks: the seed of the plan selection's tie-breaks.
    pub seed: u64,
    /// Memory the run may use, in bytes (`None`: [`PLAN_MEMORY_BYTES`]): grounding charges
    /// what it keeps and search gets the rest.
    pub memory_limit: Option<usize>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            time_limit: Some(Duration::from_secs(60)),
            node_limit: None,
            improve: true,
            improve_ms: None,
            strategy: search::Strategy::default(),
            companions: search::Strategy::companions(),
            precedents: vec![],
            interactions: vec![],
            seed: 0,
            memory_limit: None,
        }
    }
}

/// The work improvement may do after a first plan that took `first_work` (in the
/// portfolio's units; [`search::portfolio::WORK_PER_MS`] to a millisecond): `improve_ms`
/// milliseconds' worth when asked, else [`DEFAULT_IMPROVE_FACTOR`] times the first plan's work, at most
/// [`DEFAULT_IMPROVE_MS`]; never more than a quarter of the time limit. The default keeps a
/// task that planned in a millisecond within a few more, and, being counted in work rather
/// than time, improves the same task the same way on every run.
pub fn improve_work(improve_ms: Option<u64>, first_work: u64, time_limit: Option<Duration>) -> u64 {
    let per_ms = search::portfolio::WORK_PER_MS;
    let quarter = time_limit.map_or(u64::MAX, |l| (l.as_millis() as u64 / 4).saturating_mul(per_ms));
    let asked = improve_ms.map_or_else(
        || {
            first_work
                .saturating_mul(DEFAULT_IMPROVE_FACTOR)
                .min(DEFAULT_IMPROVE_MS * per_ms)
        },
        |ms| ms.saturating_mul(per_ms),
    );
    asked.min(quarter)
}

/// The most improvement does by default, in milliseconds' worth of work.
pub const DEFAULT_IMPROVE_MS: u64 = 200;
/// Memory improvement may hold at most: its graphs are cheaper plans' only source, and on
/// large situations (40 blocks: 280 bytes each) a larger graph costs more in fresh pages than
/// it finds.
pub const IMPROVE_MEMORY_BYTES: usize = 64 << 20;
/// Improvement's default work, in multiples of the first plan's. Measured on the 26 blocks
/// tasks with a known optimum: 3× gives 1.07× the optimal total, 5× 1.03×, 10× 1.01× but
/// over 100 ms on the largest; 5× keeps every one of them within about 60 ms.
pub const DEFAULT_IMPROVE_FACTOR: u64 = 5;

/// Hooks a caller may pass: a cancel flag and a progress callback.
#[derive(Default)]
pub struct Hooks<'a> {
    pub cancel: Option<&'a AtomicBool>,
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
}

/// Plans a parsed PDDL task.
pub fn plan_pddl(domain: &Domain, problem: &Problem, opts: &PlanOptions, hooks: Hooks) -> Result<Plan, EngineError> {
    plan_pddl_with(domain, problem, None, opts, hooks)
}

/// Memory one planning run may use when its caller sets no budget: grounding charges what it
/// keeps, and search gets the rest. Below the 1 GB a hostile task must never pass, with room
/// for what the estimates leave out.
pub const PLAN_MEMORY_BYTES: usize = 512 << 20;

/// Plans a parsed PDDL task; `lifted` is the task's [`experience::Lifted`] when the caller
/// already has it (from retrieval), worked out here when precedents need it.
pub fn plan_pddl_with(
    domain: &Domain,
    problem: &Problem,
    lifted: Option<&experience::Lifted>,
    opts: &PlanOptions,
    hooks: Hooks,
) -> Result<Plan, EngineError> {
    let budget = Budget::new(
        opts.time_limit,
        hooks.cancel,
        Some(opts.memory_limit.unwrap_or(PLAN_MEMORY_BYTES)),
    );
    plan_pddl_in(domain, problem, lifted, opts, hooks, &budget)
}

/// The plan of a run whose budget ran out before it had one: `timeout` (by time or memory)
/// or `cancelled`, with `stats.stopped_by` saying which.
pub fn stopped_plan(domain: &str, problem: &str, why: Exhausted, budget: &Budget) -> Plan {
    let (status, by, explanation) = match why {
        Exhausted::Time => (
            PlanStatus::Timeout,
            "time",
            "No plan within the time limit.".to_string(),
        ),
        Exhausted::Cancelled => (PlanStatus::Cancelled, "cancel", "Planning was cancelled.".to_string()),
        Exhausted::Memory { .. } => (
            PlanStatus::Timeout,
            "memory",
            format!("No plan within the memory limit: {why}."),
        ),
    };
    Plan {
        status,
        kind: TaskKind::Pddl,
        domain: domain.to_string(),
        problem: problem.to_string(),
        steps: vec![],
        subplans: vec![],
        explanation,
        stats: PlanStats {
            planning_ms: budget.elapsed().as_secs_f64() * 1000.0,
            stopped_by: Some(by.into()),
            ..Default::default()
        },
        coalition: None,
    }
}

/// [`plan_pddl_with`] under the caller's budget (its deadline, cancel flag and memory
/// allowance hold for every phase: grounding, search, validation, explanation). A budget
/// that runs out gives a `timeout` or `cancelled` plan, never an error.
pub fn plan_pddl_in(
    domain: &Domain,
    problem: &Problem,
    lifted: Option<&experience::Lifted>,
    opts: &PlanOptions,
    hooks: Hooks,
    budget: &Budget,
) -> Result<Plan, EngineError> {
    let run = Run {
        domain,
        problem,
        opts,
        budget,
    };
    match plan_budgeted(run, lifted, hooks) {
        Err(EngineError::Pddl(PddlError::Stopped(why))) => Ok(stopped_plan(&domain.name, &problem.name, why, budget)),
        r => r,
    }
}

/// What one PDDL planning run reads throughout: the task, the options and the budget.
#[derive(Clone, Copy)]
struct Run<'a> {
    domain: &'a Domain,
    problem: &'a Problem,
    opts: &'a PlanOptions,
    budget: &'a Budget<'a>,
}

fn plan_budgeted(run: Run<'_>, lifted: Option<&experience::Lifted>, hooks: Hooks) -> Result<Plan, EngineError> {
    let Run {
        domain,
        problem,
        opts,
        budget,
    } = run;
    let t0 = budget.started();
    budget.check().map_err(PddlError::from)?;
    let own;
    let lifted = match lifted {
        Some(l) => Some(l),
        None if !opts.precedents.is_empty() => {
            own = experience::Lifted::new(domain, problem);
            Some(&own)
        }
        None => None,
    };
    if let Some(l) = lifted
        && let Some(plan) = reuse_without_grounding(run, l, t0)
    {
        return Ok(plan);
    }
    let mut task = ground_in(domain, problem, budget)?;
    let grounding_ms = t0.elapsed().as_secs_f64() * 1000.0;
    budget.check().map_err(PddlError::from)?;
    let mut reused = lifted.and_then(|l| reuse_grounded(domain, &task, l, opts));
    let (composed, mut prefix) = match (&reused, lifted) {
        (None, Some(l)) => compose_parts(&mut task, l, opts, budget, hooks.cancel),
        _ => (None, vec![]),
    };
    let outcome = match (&reused, composed) {
        (Some((_, plan)), _) => search::Outcome {
            status: Status::Solved,
            plan: plan.clone(),
            stats: Default::default(),
        },
        (None, Some(c)) => c,
        (None, None) => search::synthesize(
            &task,
            Limits {
                strategy: opts.strategy,
                companions: opts.companions.clone(),
                time: budget.remaining(),
                nodes: opts.node_limit,
                // What grounding left of the run's allowance.
                memory_bytes: Some(budget.memory_left()),
                cancel: hooks.cancel,
                progress: hooks.progress,
                // Expansions of a large task can take milliseconds each: a live view gets
                // an update every few expansions and throttles by time itself.
                progress_every: 64,
            },
        ),
    };
    let mut stats = search_stats(&outcome, grounding_ms, &task);
    let status = plan_status(outcome.status);
    if let Some((id, _)) = &reused {
        stats.reused = true;
        stats.precedents_used = vec![id.clone()];
    }
    for id in prefix.iter().flatten() {
        if !stats.precedents_used.contains(id) {
            stats.precedents_used.push(id.clone());
        }
    }
    stats.reused |= !prefix.is_empty();
    let solved = status == PlanStatus::Solved;
    let mut plan = outcome.plan;
    // Steps that came from parts keep their place, so improvement runs only on a plan made
    // entirely by search.
    if solved && opts.improve && prefix.is_empty() {
        stats.first_solution_ms = Some(t0.elapsed().as_secs_f64() * 1000.0);
        let work = improve_work(opts.improve_ms, outcome.stats.work, opts.time_limit);
        let first = plan.len();
        plan = improve_plan(&task, work, budget, hooks.cancel, plan, &mut stats);
        stats.improved_by = first.saturating_sub(plan.len());
    }
    // A coalition settles on who does what; the agent whose plan won speaks as I.
    let settled = (solved && task.agents.len() > 1)
        .then(|| {
            let mut courses = vec![plan.clone()];
            courses.extend(around_failures(&task, opts, budget, hooks.cancel));
            coalition::settle(&task, &courses, opts.seed, &opts.interactions)
        })
        .flatten();
    if let Some(c) = &settled {
        // Another course or other agents than the precedent's: its steps are no replay of it.
        if c.plan != plan {
            reused = None;
            prefix.clear();
        }
        plan = c.plan.clone();
        task.agents.retain(|&a| a != c.speaker);
        task.agents.insert(0, c.speaker);
    }
    if solved {
        stats.cost = Some(search::neighbourhood::cost_of(&task, &plan));
    }
    // Only a solved plan has explaining left to do under the budget; a search that ended by
    // its limit keeps its figures (a spent budget here would replace them with zeros).
    if solved {
        budget.check().map_err(PddlError::from)?;
    }
    let trace = solved.then(|| explain::Trace::from_ground(&task, &plan));
    let (mut steps, mut summary, subplans) = trace.as_ref().map(render).unwrap_or_default();
    if solved {
        budget.check().map_err(PddlError::from)?;
    }
    if let Some((id, _)) = &reused {
        for s in &mut steps {
            s.precedent = Some(id.clone());
        }
    }
    for (s, id) in steps.iter_mut().zip(&prefix) {
        s.precedent = id.clone();
    }
    let coalition = settled.map(|c| {
        name_the_agents(&task, &plan, &c, &mut steps);
        summary.push(' ');
        summary.push_str(&c.report.why);
        c.report
    });
    if solved {
        stats.makespan = Some(set_times(&task, &plan, &mut steps));
        check_plan(domain, problem, &mut task, &plan, &steps, budget)?;
    }
    let explanation = match status {
        PlanStatus::Solved => summary,
        _ => unsolved_explanation(status, &stats),
    };
    stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
    let mut plan = pddl_plan(run, status, (steps, explanation, subplans), stats);
    plan.coalition = coalition;
    Ok(plan)
}

/// A PDDL plan of the run's task from its steps, explanation and sub-plans (no coalition
/// report: a caller with one sets it).
fn pddl_plan(run: Run, status: PlanStatus, words: (Vec<Step>, String, Vec<Subplan>), stats: PlanStats) -> Plan {
    let (steps, explanation, subplans) = words;
    Plan {
        status,
        kind: TaskKind::Pddl,
        domain: run.domain.name.clone(),
        problem: run.problem.name.clone(),
        steps,
        subplans,
        explanation,
        stats,
        coalition: None,
    }
}

/// Activity spreads upward from the start situation to the precedents whose conditions it
/// includes: the first that replays to the goal, with its id. Grounded replay is for what
/// the lifted one left: coalitions' precedents, and goals that are not conjunctions of
/// literals.
fn reuse_grounded(
    domain: &Domain,
    task: &GroundTask,
    l: &experience::Lifted,
    opts: &PlanOptions,
) -> Option<(String, Vec<ActionId>)> {
    let index = experience::ActionIndex::new(task);
    let lifted_goal = l.atoms.is_some();
    let goal_preds: std::collections::BTreeSet<String> = task
        .goal
        .iter()
        .map(|&f| task.model.symbols.name(task.facts[f as usize].pred).to_string())
        .collect();
    opts.precedents
        .iter()
        .filter(|p| p.domain == l.fingerprint && p.keys().iter().all(|k| goal_preds.contains(k)))
        .filter(|p| p.has_agents() || domain.is_multi_agent() || !lifted_goal)
        .find_map(|p| experience::reuse(task, &index, p, &l.types).map(|plan| (experience::precedent_id(p), plan)))
}

/// No whole precedent fits: chain parts of earlier plans from the start situation, then
/// search on from where they lead. The plan, and for each of its steps the precedent it came
/// from (none for the searched ones).
fn compose_parts(
    task: &mut GroundTask,
    l: &experience::Lifted,
    opts: &PlanOptions,
    budget: &Budget,
    cancel: Option<&AtomicBool>,
) -> (Option<search::Outcome>, Vec<Option<String>>) {
    let parts: Vec<&Precedent> = opts
        .precedents
        .iter()
        .filter(|p| p.is_part() && p.domain == l.fingerprint)
        .map(|p| &**p)
        .collect();
    if parts.is_empty() {
        return (None, vec![]);
    }
    let index = experience::ActionIndex::new(task);
    let (steps, used) = experience::compose(task, &index, &parts, &l.types);
    // Parts that reach only a little of the goal tend to leave a situation that is no easier
    // than the start (a slower search, a longer plan): they are used only when they reach at
    // least half of the goal facts.
    let after = final_situation(task, &steps);
    let reached = task.goal.iter().filter(|f| after.binary_search(f).is_ok()).count();
    if steps.is_empty() || 2 * reached < task.goal.len() {
        return (None, vec![]);
    }
    let start = std::mem::replace(&mut task.init, after);
    let mut rest = search::synthesize(task, side_limits(opts, budget, None, cancel));
    if rest.status == Status::Solved && opts.improve {
        rest.plan = improve::eliminate_redundant(task, &rest.plan);
    }
    task.init = start;
    if rest.status != Status::Solved {
        return (None, vec![]);
    }
    let mut prefix = vec![];
    for (k, n) in used {
        prefix.extend(std::iter::repeat_n(Some(experience::precedent_id(parts[k])), n));
    }
    let mut plan = steps;
    plan.append(&mut rest.plan);
    rest.plan = plan;
    (Some(rest), prefix)
}

/// Drops the first plan's redundant steps, then looks for cheaper plans near it within the
/// improvement work (plan-neighbourhood search), and drops what became redundant; the
/// figures go to `stats`.
fn improve_plan(
    task: &GroundTask,
    work: u64,
    budget: &Budget,
    cancel: Option<&AtomicBool>,
    plan: Vec<ActionId>,
    stats: &mut PlanStats,
) -> Vec<ActionId> {
    // Elimination first: the neighbourhood of a plan without detours is smaller and closer.
    let mut plan = improve::eliminate_redundant(task, &plan);
    if work > 0 {
        // The work bound decides; the time is a backstop for a slow or busy machine.
        let backstop = Duration::from_millis(4 * work / search::portfolio::WORK_PER_MS + 20);
        let bounds = search::neighbourhood::Bounds {
            work,
            until: Instant::now() + budget.remaining().map_or(backstop, |r| r.min(backstop)),
            cancel,
            memory_bytes: budget.memory_left().min(IMPROVE_MEMORY_BYTES),
        };
        let index = search::ActivationIndex::new(task);
        let short = search::neighbourhood::shorten(task, &index, plan, &bounds);
        stats.improvements = short.improvements;
        stats.expanded += short.expanded;
        // The plan was irredundant already unless a cheaper one replaced it.
        plan = if short.improvements > 0 {
            improve::eliminate_redundant(task, &short.plan)
        } else {
            short.plan
        };
    }
    plan
}

/// The search's figures and the task's size.
fn search_stats(outcome: &search::Outcome, grounding_ms: f64, task: &GroundTask) -> PlanStats {
    let s = &outcome.stats;
    PlanStats {
        grounding_ms,
        search_ms: s.search_ms,
        expanded: s.expanded,
        generated: s.generated,
        evaluated: s.evaluated,
        heuristic_calls: s.heuristic_calls,
        agenda_entries: s.agenda_entries,
        agenda_solved: s.agenda_solved,
        fallback_used: s.fallback_used,
        facts: task.facts.len(),
        actions: task.actions.len(),
        stopped_by: match outcome.status {
            Status::Timeout => Some("time".into()),
            Status::NodeLimit => Some("nodes".into()),
            Status::MemoryLimit => Some("memory".into()),
            _ => None,
        },
        ..Default::default()
    }
}

/// A plan's status from the search's: any limit is a timeout.
fn plan_status(s: Status) -> PlanStatus {
    match s {
        Status::Solved => PlanStatus::Solved,
        Status::Unsolvable => PlanStatus::Unsolvable,
        Status::Timeout | Status::NodeLimit | Status::MemoryLimit => PlanStatus::Timeout,
        Status::Cancelled => PlanStatus::Cancelled,
    }
}

/// A coalition's plan: each step names the agent doing it, and the plan ends with the
/// speaker's message to the others.
fn name_the_agents(task: &GroundTask, plan: &[ActionId], c: &coalition::Settled, steps: &mut Vec<Step>) {
    let sy = &task.model.symbols;
    let visible: Vec<ActionId> = plan
        .iter()
        .copied()
        .filter(|&a| !task.actions[a as usize].hidden)
        .collect();
    for (st, &a) in steps.iter_mut().zip(&visible) {
        if let Some(g) = task.actions[a as usize].agent {
            st.agent = sy.name(g).to_string();
        }
    }
    let speaker = sy.name(c.speaker).to_string();
    steps.push(Step {
        index: steps.len() + 1,
        action: c.report.communication.clone(),
        args: c.report.agents.iter().filter(|a| **a != speaker).cloned().collect(),
        agent: speaker,
        kind: StepKind::Communicate,
        level: 0,
        precedent: None,
        explanation: coalition::message(task, &visible, c.speaker),
        state: None,
        t: None,
    });
}

/// Each step's earliest time when independent steps run together (a coalition's message
/// comes after them all); the plan's makespan.
fn set_times(task: &GroundTask, plan: &[ActionId], steps: &mut [Step]) -> u32 {
    let times = schedule::earliest_times(task, plan);
    let visible = plan
        .iter()
        .zip(&times)
        .filter(|(a, _)| !task.actions[**a as usize].hidden)
        .map(|(_, &t)| t);
    let (actions, said): (Vec<&mut Step>, Vec<&mut Step>) =
        steps.iter_mut().partition(|s| s.kind != StepKind::Communicate);
    let mut span = 0;
    for (st, t) in actions.into_iter().zip(visible) {
        st.t = Some(t);
        span = span.max(t + 1);
    }
    for st in said {
        st.t = Some(span);
    }
    span
}

/// Every plan is checked by the independent simulator before anyone sees it, and by the
/// sign model's own goal test: the final situation's meaning includes the goal's.
fn check_plan(
    domain: &Domain,
    problem: &Problem,
    task: &mut GroundTask,
    plan: &[ActionId],
    steps: &[Step],
    budget: &Budget,
) -> Result<(), EngineError> {
    let refs = validate::action_steps(steps);
    let report = validate::validate_in(domain, problem, &refs, budget).map_err(PddlError::from)?;
    if let Some(f) = report.failure {
        return Err(EngineError::InvalidPlan(format!(
            "{}: {} {}",
            f.step.map_or("the goal".to_string(), |s| format!("step {s}")),
            f.reason,
            f.unsatisfied.join(" ")
        )));
    }
    let end = final_situation(task, plan);
    let m = task.situation_meaning(&format!("situation-final-{}", problem.name), end);
    if !task.model.includes(m, task.goal_situation) {
        return Err(EngineError::InvalidPlan(
            "the final situation does not include the goal situation".into(),
        ));
    }
    Ok(())
}

/// The explanation of a run that found no plan.
fn unsolved_explanation(status: PlanStatus, stats: &PlanStats) -> String {
    match status {
        PlanStatus::Unsolvable => {
            "The goal cannot be reached from the start situation: every way of spreading activity from it was tried."
                .into()
        }
        PlanStatus::Cancelled => "Planning was cancelled.".into(),
        _ => format!(
            "No plan within the {} limit ({} situations expanded).",
            stats.stopped_by.as_deref().unwrap_or("time"),
            stats.expanded
        ),
    }
}

/// The limits of a search beside the main one (after parts of plans, around failures):
/// the caller's options, what is left of the budget (at most `time`), no live progress.
fn side_limits<'a>(
    opts: &PlanOptions,
    budget: &Budget,
    time: Option<Duration>,
    cancel: Option<&'a AtomicBool>,
) -> Limits<'a> {
    let left = budget.remaining();
    Limits {
        strategy: opts.strategy,
        companions: opts.companions.clone(),
        time: match (left, time) {
            (Some(l), Some(t)) => Some(l.min(t)),
            (l, t) => l.or(t),
        },
        nodes: opts.node_limit,
        memory_bytes: Some(budget.memory_left()),
        cancel,
        progress: None,
        progress_every: 1000,
    }
}

/// A course of actions that leaves out the roles agents failed at last time (the actions
/// of those agents), when the task has such roles and can be solved without them.
fn around_failures(
    task: &GroundTask,
    opts: &PlanOptions,
    budget: &Budget,
    cancel: Option<&AtomicBool>,
) -> Option<Vec<ActionId>> {
    let failed = coalition::failed_actions(task, &opts.interactions);
    if failed.is_empty() {
        return None;
    }
    let keep: Vec<ActionId> = (0..task.actions.len() as ActionId)
        .filter(|a| failed.binary_search(a).is_err())
        .collect();
    let mut without = task.clone();
    without.actions = keep.iter().map(|&a| task.actions[a as usize].clone()).collect();
    let half = budget.remaining().map(|t| t / 2);
    let mut out = search::synthesize(&without, side_limits(opts, budget, half, cancel));
    if out.status != Status::Solved {
        return None;
    }
    if opts.improve {
        out.plan = improve::eliminate_redundant(&without, &out.plan);
    }
    Some(out.plan.iter().map(|&a| keep[a as usize]).collect())
}

fn final_situation(task: &GroundTask, plan: &[ActionId]) -> Vec<u32> {
    use super::search::situation::{apply, from_facts, true_facts, words_for};
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut next = vec![];
    for &a in plan {
        apply(task, &s, &task.actions[a as usize], &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    true_facts(&s).collect()
}

/// The plan's steps, its summary and its sub-plans, from its trace.
fn render(trace: &explain::Trace) -> (Vec<Step>, String, Vec<Subplan>) {
    let e = explain::explain_all(trace);
    let steps = trace
        .steps
        .iter()
        .map(|st| (st.action.clone(), st.args.clone(), st.actor.clone()));
    let (steps, subplans) = assemble(steps, e.steps, e.parts);
    (steps, e.summary, subplans)
}

/// Plan steps from (action, args, agent) and their sentences, and top-level sub-plans from
/// (from, to, label): what both a fresh explanation and a precedent's words give.
fn assemble(
    steps: impl Iterator<Item = (String, Vec<String>, String)>,
    sentences: Vec<String>,
    parts: Vec<(usize, usize, String)>,
) -> (Vec<Step>, Vec<Subplan>) {
    let steps = steps
        .zip(sentences)
        .enumerate()
        .map(|(i, ((action, args, agent), explanation))| Step {
            index: i + 1,
            action,
            args,
            agent,
            kind: StepKind::Action,
            level: 0,
            precedent: None,
            explanation,
            state: None,
            // One actor, one step at a time; a coalition's plan gets its times later.
            t: Some(i as u32),
        })
        .collect();
    let subplans = parts
        .into_iter()
        .map(|(from, to, label)| Subplan {
            from,
            to,
            level: 0,
            label,
            precedent: None,
        })
        .collect();
    (steps, subplans)
}

/// Case-based planning without grounding: the first precedent whose roles bind to this
/// task and whose replay in the validator reaches the goal is the plan. Single-agent
/// precedents only (a coalition's plan needs the grounded agents).
fn reuse_without_grounding(run: Run, lifted: &experience::Lifted, t0: Instant) -> Option<Plan> {
    let Run {
        domain, problem, opts, ..
    } = run;
    if opts.precedents.is_empty() || domain.is_multi_agent() {
        return None;
    }
    let atoms = lifted.atoms.as_ref()?;
    let (id, replayed) = opts
        .precedents
        .iter()
        .filter(|p| p.domain == lifted.fingerprint && !p.has_agents())
        .find_map(|p| experience::reuse_lifted(domain, problem, atoms, p).map(|r| (experience::precedent_id(p), r)))?;
    debug_assert!(replayed.report.valid);
    let (mut steps, explanation, subplans) = match (replayed.words, &replayed.trace) {
        (Some((sentences, summary, parts)), _) => {
            let steps = replayed
                .steps
                .into_iter()
                .map(|st| (st.action, st.args, "I".to_string()));
            let (steps, subplans) = assemble(steps, sentences, parts);
            (steps, summary, subplans)
        }
        (None, Some(trace)) => render(trace),
        (None, None) => return None,
    };
    for s in &mut steps {
        s.precedent = Some(id.clone());
    }
    let stats = PlanStats {
        reused: true,
        makespan: Some(steps.len() as u32),
        precedents_used: vec![id],
        planning_ms: t0.elapsed().as_secs_f64() * 1000.0,
        ..Default::default()
    };
    Some(pddl_plan(
        run,
        PlanStatus::Solved,
        (steps, explanation, subplans),
        stats,
    ))
}

/// The validator's trace of a valid single-agent plan (all a precedent needs).
fn trace_of(domain: &Domain, problem: &Problem, plan: &Plan) -> Option<explain::Trace> {
    match validate::validate_traced(domain, problem, &validate::action_steps(&plan.steps)) {
        (r, Some(trace)) if r.valid => Some(trace),
        _ => None,
    }
}

/// The precedents a solved plan leaves: the whole plan, and each of its sub-plans that
/// achieves goal facts (so that a later task can reuse part of it).
pub fn precedents_of(domain: &Domain, problem: &Problem, plan: &Plan) -> Result<Vec<Precedent>, EngineError> {
    if domain.is_multi_agent() || plan.status != PlanStatus::Solved || plan.steps.is_empty() {
        return Ok(precedent_of(domain, problem, plan)?.into_iter().collect());
    }
    let Some(trace) = trace_of(domain, problem, plan) else {
        return Ok(vec![]);
    };
    let fingerprint = experience::domain_fingerprint(domain);
    let types = experience::object_types(domain, problem);
    let Some(whole) = Precedent::from_trace(&trace, &fingerprint, &types) else {
        return Ok(vec![]);
    };
    let ranges: Vec<(usize, usize, String)> = plan.subplans.iter().map(|s| (s.from, s.to, s.label.clone())).collect();
    let mut out = vec![whole];
    out.extend(Precedent::parts_of(&trace, &ranges, &fingerprint, &types));
    Ok(out)
}

/// The precedent a solved plan leaves behind: the plan generalised into a complex-action sign.
pub fn precedent_of(domain: &Domain, problem: &Problem, plan: &Plan) -> Result<Option<Precedent>, EngineError> {
    if plan.status != PlanStatus::Solved || plan.steps.is_empty() {
        return Ok(None);
    }
    let fingerprint = experience::domain_fingerprint(domain);
    let types = experience::object_types(domain, problem);
    if !domain.is_multi_agent() {
        return Ok(trace_of(domain, problem, plan).and_then(|t| Precedent::from_trace(&t, &fingerprint, &types)));
    }
    let task = ground(domain, problem)?;
    let index = experience::ActionIndex::new(&task);
    let ids: Option<Vec<ActionId>> = plan
        .steps
        .iter()
        .filter(|s| s.kind == StepKind::Action)
        .map(|s| index.get(&s.action, &s.args))
        .collect();
    let Some(ids) = ids else { return Ok(None) };
    // A coalition's precedent keeps the message that closed its plan.
    match plan.steps.iter().find(|s| s.kind == StepKind::Communicate) {
        Some(m) => {
            let told = experience::Message {
                action: m.action.clone(),
                speaker: m.agent.clone(),
                recipients: m.args.clone(),
            };
            Ok(Precedent::from_plan_told(&task, &ids, &fingerprint, &types, &told))
        }
        None => Ok(Precedent::from_plan(&task, &ids, &fingerprint, &types)),
    }
}
