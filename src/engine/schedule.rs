//! When each step of a plan can start if independent steps run together: the coalition's
//! course of actions in time, not only in sequence.
//!
//! A step waits for every earlier step it interferes with — one that makes or breaks a fact
//! it reads, one that reads or writes a fact it writes — and for its agent's previous step
//! (an agent does one thing at a time; steps without an agent are all mine). So steps given
//! the same time touch no common fact that either writes, any order of them is the plan's
//! order in effect, and every ordering by time is as valid as the plan. Each fact keeps the
//! time of its last writer and its latest reader, which makes this one pass over the steps.
//! No action writes a derived fact (the task's rules recompute them after each step), so a
//! step that reads one reads the facts it is derived from.

use crate::engine::task::{ActionId, FactId, GroundTask};
use std::collections::{BTreeSet, HashMap};

/// For each derived fact, the facts no rule derives that it depends on, through any chain of
/// rules (conditions and negated conditions alike).
fn derived_from(task: &GroundTask) -> HashMap<FactId, Vec<FactId>> {
    let mut deps: HashMap<FactId, BTreeSet<FactId>> = HashMap::new();
    for (head, pos, neg) in task.axioms.rules() {
        deps.entry(head).or_default().extend(pos.chain(neg.iter().copied()));
    }
    // To a fixpoint: a derived condition brings in what it depends on (rules may recurse).
    loop {
        let mut changed = false;
        let heads: Vec<FactId> = deps.keys().copied().collect();
        for h in heads {
            let inner: Vec<FactId> = deps[&h].iter().filter(|f| deps.contains_key(f)).copied().collect();
            let mut add = BTreeSet::new();
            for f in inner {
                add.extend(deps[&f].iter().copied());
            }
            let set = deps.get_mut(&h).expect("a head");
            let before = set.len();
            set.extend(add);
            changed |= set.len() != before;
        }
        if !changed {
            break;
        }
    }
    let derived: BTreeSet<FactId> = deps.keys().copied().collect();
    deps.into_iter()
        .map(|(h, set)| (h, set.into_iter().filter(|f| !derived.contains(f)).collect()))
        .collect()
}

/// Each step's earliest time (0 for the first), in plan order.
pub fn earliest_times(task: &GroundTask, plan: &[ActionId]) -> Vec<u32> {
    // The time after the last write of a fact, and after its latest read (0: none yet).
    let mut written_by = vec![0u32; task.facts.len()];
    let mut read_by = vec![0u32; task.facts.len()];
    let mut agent_free = HashMap::new();
    let mut times = Vec::with_capacity(plan.len());
    let derived = derived_from(task);
    for &a in plan {
        let act = &task.actions[a as usize];
        let reads = act
            .pre
            .iter()
            .chain(&act.pre_neg)
            .chain(act.cond.iter().flat_map(|c| c.pre.iter().chain(&c.pre_neg)))
            .flat_map(|f| derived.get(f).map_or(std::slice::from_ref(f), Vec::as_slice));
        let writes = || {
            act.add
                .iter()
                .chain(&act.del)
                .chain(act.cond.iter().flat_map(|c| c.add.iter().chain(&c.del)))
        };
        // A step without an agent is the first agent's (I): one actor, one thing at a time.
        let agent = act.agent.or(task.agents.first().copied());
        let mut t = *agent_free.get(&agent).unwrap_or(&0);
        for &f in reads.clone() {
            t = t.max(written_by[f as usize]);
        }
        for &f in writes() {
            t = t.max(written_by[f as usize]).max(read_by[f as usize]);
        }
        for &f in reads {
            read_by[f as usize] = read_by[f as usize].max(t + 1);
        }
        for &f in writes() {
            written_by[f as usize] = t + 1;
        }
        agent_free.insert(agent, t + 1);
        times.push(t);
    }
    times
}

/// How many time steps the plan takes when independent steps run together.
pub fn makespan(times: &[u32]) -> u32 {
    times.iter().max().map_or(0, |t| t + 1)
}
