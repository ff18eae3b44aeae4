//! Planning against an experience base: fetch the precedents a task may reuse, plan with
//! the engine, and keep the plan and the precedent it leaves. One flow for the CLI, the
//! benchmarks and the server, so that all of them reuse and feed the base the same way.
//!
//! The engine stays pure: this layer does the storage around it.

use crate::engine::experience::{Lifted, Precedent};
use crate::engine::pddl::{Domain, Problem};
use crate::engine::plan::{Plan, PlanStatus};
use crate::engine::spatial::{self, SpatialTask};
use crate::engine::{EngineError, Hooks, PlanOptions, planner};
use crate::store::{Store, StoreError, Wanted};
use std::time::{Duration, Instant};

/// Precedents fetched per task: the most used of its goal's shape.
pub const CANDIDATES: u32 = 8;

#[derive(Debug, thiserror::Error)]
pub enum PlanningError {
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// A parsed task of either kind.
pub enum Task<'a> {
    Pddl { domain: &'a Domain, problem: &'a Problem },
    Spatial(&'a SpatialTask),
}

/// What the caller wants of the experience base for one run.
#[derive(Clone, Copy, Debug)]
pub struct Use {
    pub reuse: bool,
    pub save: bool,
}

impl Default for Use {
    fn default() -> Self {
        Use {
            reuse: true,
            save: true,
        }
    }
}

/// The experience base of a caller that plans on plain threads: the store and a handle to
/// the runtime its connections live on (store calls block the calling thread, never an
/// async worker). Retrieval reads on the calling thread itself
/// ([`Store::candidates`]); saves go through the runtime. The runtime must be a multi-thread one: `Handle::block_on` cannot drive
/// a current-thread runtime's I/O, and a store call would wait for ever.
#[derive(Clone)]
pub struct Experience {
    pub store: Store,
    pub rt: tokio::runtime::Handle,
}

impl Experience {
    fn block<T>(&self, f: impl std::future::Future<Output = T>) -> T {
        self.rt.block_on(f)
    }

    /// Candidate precedents for a PDDL task: those whose effects have its goal's shape.
    pub fn candidates(&self, domain: &Domain, problem: &Problem) -> Result<Vec<std::sync::Arc<Precedent>>, StoreError> {
        self.candidates_of(&Lifted::new(domain, problem))
    }

    /// [`Experience::candidates`] of a task whose [`Lifted`] form the caller has.
    pub fn candidates_of(&self, lifted: &Lifted) -> Result<Vec<std::sync::Arc<Precedent>>, StoreError> {
        let Some(atoms) = &lifted.atoms else {
            return Ok(vec![]);
        };
        let mut keys = atoms.goal_preds();
        keys.sort();
        keys.dedup();
        self.store.candidates(Wanted {
            domain: &lifted.fingerprint,
            goal_key: &atoms.goal_key(),
            start_key: None,
            goal_keys: &keys,
            limit: CANDIDATES,
        })
    }
}

/// Plans `task`, reusing and feeding `base` as `usage` says.
pub fn plan_task(
    base: Option<&Experience>,
    task: Task,
    opts: PlanOptions,
    usage: Use,
    hooks: Hooks,
) -> Result<Plan, PlanningError> {
    plan_and_keep(base, task, opts, usage, hooks).map(|(plan, _)| plan)
}

/// [`plan_task`], with the id the base gave the plan when it was saved.
pub fn plan_and_keep(
    base: Option<&Experience>,
    task: Task,
    opts: PlanOptions,
    usage: Use,
    hooks: Hooks,
) -> Result<(Plan, Option<i64>), PlanningError> {
    let kind = match task {
        Task::Pddl { .. } => "pddl",
        Task::Spatial(_) => "spatial",
    };
    let Learned { plan, precedents } = plan_learning(base.filter(|_| usage.reuse), task, opts, hooks)?;
    let mut id = None;
    if let Some(x) = base.filter(|_| usage.save) {
        id = Some(x.block(x.store.save_all(kind, &plan, &precedents))?);
    }
    Ok((plan, id))
}

/// A plan and the precedents it leaves for the experience base.
pub struct Learned {
    pub plan: Plan,
    /// Empty when the plan was replayed whole from a precedent (saving it raises that
    /// precedent's counters instead) or was not solved.
    pub precedents: Vec<Precedent>,
}

/// Plans `task` with the precedents `base` offers (none without a base), and says what the
/// plan would leave in the base; saving is the caller's.
pub fn plan_learning(
    base: Option<&Experience>,
    task: Task,
    mut opts: PlanOptions,
    hooks: Hooks,
) -> Result<Learned, PlanningError> {
    match task {
        Task::Pddl { domain, problem } => {
            let mut retrieval = Duration::ZERO;
            let mut lifted = None;
            if let Some(x) = base {
                let t0 = Instant::now();
                let l = Lifted::new(domain, problem);
                opts.precedents = x.candidates_of(&l)?;
                lifted = Some(l);
                // A coalition assigns roles by how its agents fared in the domain before.
                if domain.is_multi_agent() {
                    opts.interactions = x.block(x.store.interactions(&domain.name))?;
                }
                retrieval = t0.elapsed();
            }
            let offered = opts.precedents.len();
            let mut plan = planner::plan_pddl_with(domain, problem, lifted.as_ref(), &opts, hooks)?;
            plan.stats.retrieval_ms = retrieval.as_secs_f64() * 1000.0;
            plan.stats.precedents_offered = offered;
            // A plan replayed whole raises its precedent's counters; any other solved plan
            // leaves its precedents (the whole plan and its parts).
            let whole_reuse = plan.stats.reused
                && plan
                    .steps
                    .iter()
                    .filter(|s| s.kind == crate::engine::plan::StepKind::Action)
                    .all(|s| s.precedent.is_some());
            let precedents = if whole_reuse || plan.status != PlanStatus::Solved {
                vec![]
            } else {
                planner::precedents_of(domain, problem, &plan)?
            };
            Ok(Learned { plan, precedents })
        }
        Task::Spatial(t) if t.team.len() > 1 => {
            // A coalition on one map: the base is asked for each agent's part as that agent
            // sees the map then (the parts' starts are known only as the plan unfolds).
            let mut retrieval = Duration::ZERO;
            let mut failed: Option<StoreError> = None;
            let mut ask =
                |space: &spatial::search::Space| -> Vec<std::sync::Arc<crate::engine::experience::Precedent>> {
                    let Some(x) = base else { return vec![] };
                    if failed.is_some() {
                        return vec![];
                    }
                    let t0 = Instant::now();
                    let found = x.store.candidates(Wanted {
                        domain: &spatial::precedent::domain_of(space.task),
                        goal_key: &spatial::precedent::goal_key(space),
                        start_key: Some(&spatial::precedent::start_key(space, &space.start())),
                        goal_keys: &[],
                        limit: CANDIDATES,
                    });
                    retrieval += t0.elapsed();
                    found.unwrap_or_else(|e| {
                        failed = Some(e);
                        vec![]
                    })
                };
            let (mut plan, precedents) = spatial::plan_team(
                t,
                opts.time_limit,
                opts.node_limit,
                hooks.cancel,
                opts.seed,
                Some(&mut ask),
            )?;
            if let Some(e) = failed {
                return Err(e.into());
            }
            // The base was asked while the coalition planned: that time is retrieval's, and
            // planning_ms leaves it out, as it does for every other task.
            plan.stats.retrieval_ms = retrieval.as_secs_f64() * 1000.0;
            plan.stats.planning_ms = (plan.stats.planning_ms - plan.stats.retrieval_ms).max(0.0);
            Ok(Learned { plan, precedents })
        }
        Task::Spatial(t) => {
            let mut candidates = vec![];
            let mut retrieval = Duration::ZERO;
            let mut replay_space = None;
            if let Some(x) = base
                && let Ok(space) = spatial::search::Space::for_replay(t)
            {
                let t0 = Instant::now();
                let key = spatial::precedent::goal_key(&space);
                let start = spatial::precedent::start_key(&space, &space.start());
                candidates = x.store.candidates(Wanted {
                    domain: &spatial::precedent::domain_of(t),
                    goal_key: &key,
                    start_key: Some(&start),
                    goal_keys: &[],
                    limit: CANDIDATES,
                })?;
                replay_space = Some(space);
                retrieval = t0.elapsed();
            }
            let (mut plan, left) = spatial::plan_spatial_in(
                t,
                replay_space,
                opts.time_limit,
                opts.node_limit,
                hooks.cancel,
                hooks.progress,
                &candidates,
            )?;
            plan.stats.retrieval_ms = retrieval.as_secs_f64() * 1000.0;
            plan.stats.precedents_offered = candidates.len();
            Ok(Learned {
                plan,
                precedents: left.into_iter().collect(),
            })
        }
    }
}
