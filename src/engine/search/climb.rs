//! The paper's own loop, made safe: from the current situation, take the actions activated
//! by the goal, predict the next situations, and move to the first one that comes closer to
//! the goal (enforced hill-climbing: breadth-first across plateaus). Fast when it works; when
//! it meets a dead end or an exhausted plateau it gives up and the complete best-first
//! search takes over.

use super::closeness::{Closeness, INFINITE};
use super::situation::{SituationStore, applicable, apply, at_goal, from_facts, words_for};
use super::{ActivationIndex, Limits, Stats, Status};
use crate::engine::task::{ActionId, GroundTask};
use std::collections::VecDeque;
use std::time::Instant;

pub enum Climb {
    Solved(Vec<ActionId>),
    /// Stuck (dead end or plateau beyond the budget): try the complete search.
    Stuck,
    /// A limit or the cancel flag stopped it, with the status that says which.
    Stopped(Status),
}

/// Most situations one plateau search may visit before the climb gives up.
const PLATEAU_BUDGET: usize = 20_000;

pub fn climb(
    task: &GroundTask,
    index: &ActivationIndex,
    closeness: &mut Closeness,
    limits: &Limits,
    deadline: Option<Instant>,
    stats: &mut Stats,
) -> Climb {
    let words = words_for(task.facts.len());
    let is_goal = |s: &[u64]| at_goal(task, s);
    let mut current = from_facts(&task.init, words);
    let mut preferred = vec![];
    let mut h = closeness.estimate(&current, &mut preferred);
    stats.evaluated += 1;
    if h == INFINITE {
        return Climb::Stuck;
    }
    let mut plan: Vec<ActionId> = vec![];
    // Situations already on the plan: never return to them (no oscillation).
    let mut on_plan = SituationStore::new(words);
    on_plan.insert(&current);
    let mut next = Vec::with_capacity(words);
    let mut succ = vec![];
    while !is_goal(&current) {
        // Breadth-first over goal-activated successors until something is closer.
        let mut local = SituationStore::new(words);
        let mut parent: Vec<(u32, ActionId)> = vec![(u32::MAX, 0)];
        let mut prefs: Vec<Vec<ActionId>> = vec![preferred.clone()];
        local.insert(&current);
        let mut queue = VecDeque::from([0u32]);
        let mut found: Option<(u32, u32, Vec<ActionId>)> = None;
        'bfs: while let Some(nid) = queue.pop_front() {
            stats.expanded += 1;
            if let Some(st) = limits.interrupted(deadline) {
                return Climb::Stopped(st);
            }
            if limits.nodes.is_some_and(|n| stats.expanded >= n) {
                return Climb::Stopped(Status::NodeLimit);
            }
            let s = local.get(nid).to_vec();
            let acts = std::mem::take(&mut prefs[nid as usize]);
            let acts = if acts.is_empty() {
                index.applicable(task, &s, &mut succ);
                succ.clone()
            } else {
                acts
            };
            for a in acts {
                // Goal-activated actions come from the relaxation, which ignores negative
                // conditions: check the real ones.
                if !applicable(&s, &task.actions[a as usize]) {
                    continue;
                }
                apply(task, &s, &task.actions[a as usize], &mut next);
                if on_plan.contains(&next) {
                    continue;
                }
                let (cid, fresh) = local.insert(&next);
                if !fresh {
                    continue;
                }
                stats.generated += 1;
                parent.push((nid, a));
                // Each child is evaluated: one evaluation can take milliseconds.
                if let Some(st) = limits.interrupted(deadline) {
                    return Climb::Stopped(st);
                }
                let mut p = vec![];
                let hc = if is_goal(&next) {
                    0
                } else {
                    closeness.estimate(&next, &mut p)
                };
                stats.evaluated += 1;
                prefs.push(p.clone());
                if hc < h {
                    found = Some((cid, hc, p));
                    break 'bfs;
                }
                if hc != INFINITE {
                    queue.push_back(cid);
                }
            }
            if local.len() > PLATEAU_BUDGET {
                return Climb::Stuck;
            }
        }
        let Some((cid, hc, p)) = found else { return Climb::Stuck };
        let mut path = vec![];
        let mut x = cid;
        while parent[x as usize].0 != u32::MAX {
            path.push(parent[x as usize].1);
            x = parent[x as usize].0;
        }
        path.reverse();
        // Keep every situation on the path, so the climb never comes back to it.
        let mut s = current.clone();
        for &a in &path {
            apply(task, &s, &task.actions[a as usize], &mut next);
            std::mem::swap(&mut s, &mut next);
            on_plan.insert(&s);
        }
        plan.extend(path);
        current = s;
        h = hc;
        preferred = p;
    }
    Climb::Solved(plan)
}
