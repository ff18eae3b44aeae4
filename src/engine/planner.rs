//! The engine's front door: task in, validated and explained plan out.

use super::error::EngineError;
use super::experience::{self, Precedent};
use super::explain;
use super::ground::ground;
use super::pddl::{Domain, Problem};
use super::plan::{Plan, PlanStats, PlanStatus, Step, StepKind, Subplan, TaskKind};
use super::search::{self, Limits, Progress, Status, improve};
use super::task::{ActionId, GroundTask};
use super::validate::{self, StepRef};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// What a caller may set for one planning run.
#[derive(Clone, Debug)]
pub struct PlanOptions {
    pub time_limit: Option<Duration>,
    pub node_limit: Option<u64>,
    /// Remove redundant steps after search (on by default).
    pub improve: bool,
    pub strategy: search::Strategy,
    pub fallback: Option<search::Strategy>,
    /// Precedents to try before searching (the caller's experience base).
    pub precedents: Vec<Precedent>,
}

impl Default for PlanOptions {
    fn default() -> Self {
        PlanOptions {
            time_limit: Some(Duration::from_secs(60)),
            node_limit: None,
            improve: true,
            strategy: search::Strategy::default(),
            fallback: Some(search::Strategy::fallback()),
            precedents: vec![],
        }
    }
}

/// Hooks a caller may pass: a cancel flag and a progress callback.
#[derive(Default)]
pub struct Hooks<'a> {
    pub cancel: Option<&'a AtomicBool>,
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
}

/// Plans a parsed PDDL task.
pub fn plan_pddl(domain: &Domain, problem: &Problem, opts: &PlanOptions, hooks: Hooks) -> Result<Plan, EngineError> {
    let t0 = Instant::now();
    let mut task = ground(domain, problem)?;
    let grounding_ms = t0.elapsed().as_secs_f64() * 1000.0;
    // Activity spreads upward from the start situation to the precedents whose conditions
    // it includes: the first that replays to the goal is the plan.
    let mut reused: Option<(String, Vec<ActionId>)> = None;
    if !opts.precedents.is_empty() {
        let fingerprint = experience::domain_fingerprint(domain);
        let types = experience::object_types(domain, problem);
        let index = experience::ActionIndex::new(&task);
        let goal_preds: std::collections::BTreeSet<String> = task
            .goal
            .iter()
            .map(|&f| task.model.symbols.name(task.facts[f as usize].pred).to_string())
            .collect();
        for p in opts
            .precedents
            .iter()
            .filter(|p| p.domain == fingerprint && p.keys().iter().all(|k| goal_preds.contains(k)))
        {
            if let Some(plan) = experience::reuse(&task, &index, p, &types) {
                reused = Some((experience::precedent_id(p), plan));
                break;
            }
        }
    }
    let remaining = opts.time_limit.map(|t| t.saturating_sub(t0.elapsed()));
    let outcome = match &reused {
        Some((_, plan)) => search::Outcome {
            status: Status::Solved,
            plan: plan.clone(),
            stats: Default::default(),
        },
        None => search::synthesize(
            &task,
            Limits {
                strategy: opts.strategy,
                fallback: opts.fallback,
                time: remaining,
                nodes: opts.node_limit,
                memory_bytes: Some(search::DEFAULT_MEMORY_BYTES),
                cancel: hooks.cancel,
                progress: hooks.progress,
                progress_every: 1000,
            },
        ),
    };
    let mut stats = PlanStats {
        grounding_ms,
        search_ms: outcome.stats.search_ms,
        expanded: outcome.stats.expanded,
        generated: outcome.stats.generated,
        evaluated: outcome.stats.evaluated,
        heuristic_calls: outcome.stats.heuristic_calls,
        agenda_entries: outcome.stats.agenda_entries,
        agenda_solved: outcome.stats.agenda_solved,
        fallback_used: outcome.stats.fallback_used,
        facts: task.facts.len(),
        actions: task.actions.len(),
        ..Default::default()
    };
    let status = match outcome.status {
        Status::Solved => PlanStatus::Solved,
        Status::Unsolvable => PlanStatus::Unsolvable,
        Status::Timeout | Status::NodeLimit | Status::MemoryLimit => PlanStatus::Timeout,
        Status::Cancelled => PlanStatus::Cancelled,
    };
    stats.stopped_by = match outcome.status {
        Status::Timeout => Some("time".into()),
        Status::NodeLimit => Some("nodes".into()),
        Status::MemoryLimit => Some("memory".into()),
        _ => None,
    };
    if let Some((id, _)) = &reused {
        stats.reused = true;
        stats.precedents_used = vec![id.clone()];
    }
    let mut plan = outcome.plan;
    if status == PlanStatus::Solved && opts.improve {
        let better = improve::eliminate_redundant(&task, &plan);
        stats.improved_by = plan.len() - better.len();
        plan = better;
    }
    let mut steps = if status == PlanStatus::Solved {
        render(&task, &plan)
    } else {
        vec![]
    };
    if let Some((id, _)) = &reused {
        for s in &mut steps {
            s.precedent = Some(id.clone());
        }
    }
    if status == PlanStatus::Solved {
        // Every plan is checked by the independent simulator before anyone sees it.
        let refs: Vec<StepRef> = steps
            .iter()
            .map(|s| StepRef {
                action: s.action.clone(),
                args: s.args.clone(),
            })
            .collect();
        let report = validate::validate(domain, problem, &refs);
        if let Some(f) = report.failure {
            return Err(EngineError::InvalidPlan(format!(
                "{}: {} {}",
                f.step.map_or("the goal".to_string(), |s| format!("step {s}")),
                f.reason,
                f.unsatisfied.join(" ")
            )));
        }
    }
    if status == PlanStatus::Solved {
        // The sign model's own goal test: the final situation's meaning includes the goal's.
        let end = final_situation(&task, &plan);
        let m = task.situation_meaning(&format!("situation-final-{}", problem.name), end);
        if !task.model.includes(m, task.goal_situation) {
            return Err(EngineError::InvalidPlan(
                "the final situation does not include the goal situation".into(),
            ));
        }
    }
    let subplans = if status == PlanStatus::Solved {
        segments(&task, &plan)
    } else {
        vec![]
    };
    let explanation = match status {
        PlanStatus::Solved => explain::explain(&task, &plan).1,
        PlanStatus::Unsolvable => {
            "The goal cannot be reached from the start situation: every way of spreading activity from it was tried."
                .into()
        }
        PlanStatus::Timeout => format!(
            "No plan within the {} limit ({} situations expanded).",
            stats.stopped_by.as_deref().unwrap_or("time"),
            stats.expanded
        ),
        PlanStatus::Cancelled => "Planning was cancelled.".into(),
    };
    stats.planning_ms = t0.elapsed().as_secs_f64() * 1000.0;
    Ok(Plan {
        status,
        kind: TaskKind::Pddl,
        domain: domain.name.clone(),
        problem: problem.name.clone(),
        steps,
        subplans,
        explanation,
        stats,
    })
}

fn final_situation(task: &GroundTask, plan: &[ActionId]) -> Vec<u32> {
    use super::search::situation::{apply, from_facts, true_facts, words_for};
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut next = vec![];
    for &a in plan {
        apply(&s, &task.actions[a as usize], &mut next);
        std::mem::swap(&mut s, &mut next);
    }
    true_facts(&s).collect()
}

fn render(task: &GroundTask, plan: &[ActionId]) -> Vec<Step> {
    let (sentences, _) = explain::explain(task, plan);
    let (visible, _, _) = explain::visible_plan(task, plan);
    let sy = &task.model.symbols;
    visible
        .iter()
        .zip(sentences)
        .enumerate()
        .map(|(i, (&a, explanation))| {
            let act = &task.actions[a as usize];
            Step {
                index: i + 1,
                action: sy.name(act.name).to_string(),
                args: act.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                agent: explain::actor(task, a),
                kind: StepKind::Action,
                level: 0,
                precedent: None,
                explanation,
                state: None,
            }
        })
        .collect()
}

/// Readable segments: each ends at a step that achieves goal facts.
fn segments(task: &GroundTask, plan: &[ActionId]) -> Vec<Subplan> {
    let links = explain::causal_links(task, plan);
    let n = links.achieves.len();
    let phrase = |f: u32| {
        let fa = &task.facts[f as usize];
        let args: Vec<&str> = fa.args.iter().map(|&x| task.model.symbols.name(x)).collect();
        explain::fact_phrase(task.model.symbols.name(fa.pred), &args)
    };
    let mut out = vec![];
    let mut from = 1;
    for i in 0..n {
        let names: Vec<String> = links.achieves[i]
            .iter()
            .map(|&f| phrase(f))
            .chain(links.achieves_neg[i].iter().map(|&f| explain::negate(&phrase(f))))
            .collect();
        if names.is_empty() {
            continue;
        }
        out.push(Subplan {
            from,
            to: i + 1,
            level: 0,
            label: format!("so that {}", names.join(" and ")),
            precedent: None,
        });
        from = i + 2;
    }
    if from <= n {
        out.push(Subplan {
            from,
            to: n,
            level: 0,
            label: "finish: the remaining steps keep the goal true".into(),
            precedent: None,
        });
    }
    out
}

/// The precedent a solved plan leaves behind: the plan generalised into a complex-action sign.
pub fn precedent_of(domain: &Domain, problem: &Problem, plan: &Plan) -> Result<Option<Precedent>, EngineError> {
    if plan.status != PlanStatus::Solved || plan.steps.is_empty() {
        return Ok(None);
    }
    let task = ground(domain, problem)?;
    let index = experience::ActionIndex::new(&task);
    let ids: Option<Vec<ActionId>> = plan.steps.iter().map(|s| index.get(&s.action, &s.args)).collect();
    let Some(ids) = ids else { return Ok(None) };
    let types = experience::object_types(domain, problem);
    Ok(Precedent::from_plan(
        &task,
        &ids,
        &experience::domain_fingerprint(domain),
        &types,
    ))
}
