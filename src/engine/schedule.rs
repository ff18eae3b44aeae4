//! When each step of a plan can start if independent steps run together: the coalition's
//! course of actions in time, not only in sequence.
//!
//! A step waits for every earlier step it interferes with — one that makes or breaks a fact
//! it reads, one that reads or writes a fact it writes — and for its agent's previous step
//! (an agent does one thing at a time; steps without an agent are all mine). So steps given
//! the same time touch no common fact that either writes, any order of them is the plan's
//! order in effect, and every ordering by time is as valid as the plan. Each fact keeps the
//! time of its last writer and its latest reader, which makes this one pass over the steps.

use crate::engine::task::{ActionId, GroundTask};
use std::collections::HashMap;

/// Each step's earliest time (0 for the first), in plan order.
pub fn earliest_times(task: &GroundTask, plan: &[ActionId]) -> Vec<u32> {
    // The time after the last write of a fact, and after its latest read (0: none yet).
    let mut written_by = vec![0u32; task.facts.len()];
    let mut read_by = vec![0u32; task.facts.len()];
    let mut agent_free = HashMap::new();
    let mut times = Vec::with_capacity(plan.len());
    for &a in plan {
        let act = &task.actions[a as usize];
        let reads = act
            .pre
            .iter()
            .chain(&act.pre_neg)
            .chain(act.cond.iter().flat_map(|c| c.pre.iter().chain(&c.pre_neg)));
        let writes = || {
            act.add
                .iter()
                .chain(&act.del)
                .chain(act.cond.iter().flat_map(|c| c.add.iter().chain(&c.del)))
        };
        let mut t = *agent_free.get(&act.agent).unwrap_or(&0);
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
        agent_free.insert(act.agent, t + 1);
        times.push(t);
    }
    times
}

/// How many time steps the plan takes when independent steps run together.
pub fn makespan(times: &[u32]) -> u32 {
    times.iter().max().map_or(0, |t| t + 1)
}
