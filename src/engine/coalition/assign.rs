//! Role assignment: one course of actions with its steps given to other agents able to do
//! them. An agent's alternative of a ground action is the same action with another agent in
//! the agent's place; grounding has already dropped the actions a capability constraint
//! forbids, so every alternative is one that agent may perform. Assignments are checked step
//! by step from the start situation and must reach the goal.

use crate::engine::search::situation::{applicable, apply, at_goal, from_facts, words_for};
use crate::engine::symbol::Sym;
use crate::engine::task::{ActionId, GroundTask};
use rustc_hash::FxHashMap;

/// The ground actions of each (action, arguments but the agent): who may do it.
pub struct Roles {
    by_key: FxHashMap<(Sym, Box<[Sym]>), Vec<ActionId>>,
}

/// The agent's place among an action's arguments (its first mention).
fn agent_place(task: &GroundTask, a: ActionId) -> Option<usize> {
    let act = &task.actions[a as usize];
    let ag = act.agent?;
    act.args.iter().position(|&x| x == ag)
}

fn key(task: &GroundTask, a: ActionId) -> Option<(Sym, Box<[Sym]>)> {
    let act = &task.actions[a as usize];
    let at = agent_place(task, a)?;
    let mut args = act.args.clone();
    args[at] = Sym(u32::MAX);
    Some((act.name, args))
}

impl Roles {
    pub fn new(task: &GroundTask) -> Roles {
        let mut by_key: FxHashMap<(Sym, Box<[Sym]>), Vec<ActionId>> = FxHashMap::default();
        for a in 0..task.actions.len() as ActionId {
            if task.actions[a as usize].hidden {
                continue;
            }
            if let Some(k) = key(task, a) {
                by_key.entry(k).or_default().push(a);
            }
        }
        Roles { by_key }
    }

    /// `a` and the same action by each other agent able to do it, in action order.
    pub fn alternatives(&self, task: &GroundTask, a: ActionId) -> Vec<ActionId> {
        key(task, a)
            .and_then(|k| self.by_key.get(&k))
            .cloned()
            .unwrap_or_else(|| vec![a])
    }
}

/// Sorts a step's alternatives into the order they are tried: gets the step's index, the
/// previous step's agent and the alternatives.
pub type Order<'a> = &'a dyn Fn(usize, Option<Sym>, &mut Vec<ActionId>);

/// Bounds on one enumeration.
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    pub solutions: usize,
    pub nodes: usize,
}

/// Assignments of `plan`'s steps that are valid from the start and reach the goal, in the
/// order a depth-first walk finds them when each step's alternatives are tried as `order`
/// sorts them (it gets the step, the previous step's agent and the alternatives).
pub fn assignments(
    task: &GroundTask,
    roles: &Roles,
    plan: &[ActionId],
    order: Order,
    bounds: Bounds,
) -> Vec<Vec<ActionId>> {
    let words = words_for(task.facts.len());
    let n = plan.len();
    let mut out = vec![];
    if n == 0 {
        return out;
    }
    // states[i]: the situation before step i.
    let mut states: Vec<Vec<u64>> = vec![from_facts(&task.init, words)];
    states.resize(n + 1, vec![0; words]);
    let mut choice: Vec<Vec<ActionId>> = Vec::with_capacity(n);
    let mut next: Vec<usize> = Vec::with_capacity(n);
    let mut chosen: Vec<ActionId> = Vec::with_capacity(n);
    let mut nodes = 0usize;
    let options = |i: usize, prev: Option<Sym>, s: &[u64]| {
        let mut alts: Vec<ActionId> = roles
            .alternatives(task, plan[i])
            .into_iter()
            .filter(|&a| applicable(s, &task.actions[a as usize]))
            .collect();
        order(i, prev, &mut alts);
        alts
    };
    choice.push(options(0, None, &states[0]));
    next.push(0);
    let mut scratch = vec![];
    while let Some(depth) = choice.len().checked_sub(1) {
        if nodes >= bounds.nodes || out.len() >= bounds.solutions {
            break;
        }
        let k = next[depth];
        if k >= choice[depth].len() {
            choice.pop();
            next.pop();
            chosen.pop();
            continue;
        }
        next[depth] += 1;
        nodes += 1;
        let a = choice[depth][k];
        chosen.truncate(depth);
        chosen.push(a);
        apply(task, &states[depth], &task.actions[a as usize], &mut scratch);
        std::mem::swap(&mut states[depth + 1], &mut scratch);
        if depth + 1 == n {
            let end = &states[n];
            if at_goal(task, end) {
                out.push(chosen.clone());
            }
            continue;
        }
        let prev = task.actions[a as usize].agent;
        let alts = options(depth + 1, prev, &states[depth + 1]);
        choice.push(alts);
        next.push(0);
    }
    out
}
