//! Experience: a solved plan kept as the sign of a complex action — a *precedent* — and
//! reused by later tasks whose situations include its conditions.
//!
//! A precedent is generalised: the objects of the plan become roles typed by their declared
//! types (`block?0`, `block?1`), so it applies to any consistent binding. Its conditions are
//! the start facts the plan relied on, its effects the goal facts it achieved, its columns
//! the ordered actions. Reuse binds the roles by matching the effects against the new goal
//! and the conditions against the new start situation, then replays the columns, checking
//! every step against the situation as it goes.

use super::task::{ActionId, FactId, GroundTask};
use crate::engine::explain::causal_links;
use crate::engine::search::situation::{applicable, apply, from_facts, has, words_for};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// One atom over roles: a predicate and role indices.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
pub struct RoleAtom {
    pub pred: String,
    pub roles: Vec<u32>,
}

/// One column of a precedent's image: an action over roles.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Column {
    pub action: String,
    pub roles: Vec<u32>,
}

/// The sign of a complex action, stored structurally.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Precedent {
    /// The domain's fingerprint (its predicates and actions); only tasks of that domain use it.
    pub domain: String,
    /// Role types, by role index (the object's declared type).
    pub roles: Vec<String>,
    /// Meaning, cause part: the start facts the plan used.
    pub conditions: Vec<RoleAtom>,
    /// Meaning, effect part: the goal facts the plan achieved.
    pub effects: Vec<RoleAtom>,
    /// Image: the ordered actions.
    pub columns: Vec<Column>,
}

/// Typing information the generaliser needs: each object's declared type.
pub type ObjectTypes = FxHashMap<String, String>;

impl Precedent {
    /// Generalises a solved plan of `task` into a precedent.
    pub fn from_plan(task: &GroundTask, plan: &[ActionId], domain: &str, types: &ObjectTypes) -> Option<Self> {
        if plan.is_empty() || plan.iter().any(|&a| task.actions[a as usize].hidden) {
            return None;
        }
        let sy = &task.model.symbols;
        let mut role_of: FxHashMap<String, u32> = FxHashMap::default();
        let mut roles: Vec<String> = vec![];
        let role = |name: &str, role_of: &mut FxHashMap<String, u32>, roles: &mut Vec<String>| -> u32 {
            *role_of.entry(name.to_string()).or_insert_with(|| {
                roles.push(types.get(name).cloned().unwrap_or_else(|| "object".into()));
                roles.len() as u32 - 1
            })
        };
        let columns: Vec<Column> = plan
            .iter()
            .map(|&a| {
                let act = &task.actions[a as usize];
                Column {
                    action: sy.name(act.name).to_string(),
                    roles: act
                        .args
                        .iter()
                        .map(|&x| role(sy.name(x), &mut role_of, &mut roles))
                        .collect(),
                }
            })
            .collect();
        let links = causal_links(task, plan);
        let atom = |f: FactId, role_of: &mut FxHashMap<String, u32>, roles: &mut Vec<String>| {
            let fact = &task.facts[f as usize];
            RoleAtom {
                pred: sy.name(fact.pred).to_string(),
                roles: fact.args.iter().map(|&x| role(sy.name(x), role_of, roles)).collect(),
            }
        };
        let mut conditions: Vec<RoleAtom> = links
            .supports
            .iter()
            .flatten()
            .filter(|(_, p)| p.is_none())
            .map(|&(f, _)| atom(f, &mut role_of, &mut roles))
            .collect();
        conditions.sort();
        conditions.dedup();
        let mut effects: Vec<RoleAtom> = task.goal.iter().map(|&f| atom(f, &mut role_of, &mut roles)).collect();
        effects.sort();
        effects.dedup();
        Some(Precedent {
            domain: domain.to_string(),
            roles,
            conditions,
            effects,
            columns,
        })
    }

    /// The signs its conditions and effects name (for the retrieval index).
    pub fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self.effects.iter().map(|a| a.pred.clone()).collect();
        k.sort();
        k.dedup();
        k
    }
}

/// A stable short id of a precedent (FNV-1a over its JSON form).
pub fn precedent_id(p: &Precedent) -> String {
    let text = serde_json::to_string(p).expect("precedents serialise");
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("p{h:016x}")
}

/// The fingerprint of a domain: its predicates and actions with their arities, so that a
/// precedent only meets tasks of the same domain.
pub fn domain_fingerprint(d: &crate::engine::pddl::Domain) -> String {
    let mut parts: Vec<String> = d
        .predicates
        .iter()
        .map(|p| format!("{}/{}", p.name, p.params.len()))
        .collect();
    parts.extend(d.actions.iter().map(|a| format!("{}:{}", a.name, a.params.len())));
    parts.sort();
    format!("{}[{}]", d.name, parts.join(","))
}

/// Declared object types of a task (constants and objects).
pub fn object_types(d: &crate::engine::pddl::Domain, p: &crate::engine::pddl::Problem) -> ObjectTypes {
    d.constants
        .iter()
        .chain(&p.objects)
        .map(|o| (o.name.clone(), o.ty.join("|")))
        .collect()
}

/// Most role bindings tried (and replayed) per precedent.
const BINDING_BUDGET: i64 = 64;

/// Ground actions by (name, args), so a column bound to objects finds its action.
pub struct ActionIndex(FxHashMap<(String, Vec<String>), ActionId>);

impl ActionIndex {
    pub fn new(task: &GroundTask) -> Self {
        let sy = &task.model.symbols;
        ActionIndex(
            task.actions
                .iter()
                .enumerate()
                .filter(|(_, a)| !a.hidden)
                .map(|(i, a)| {
                    (
                        (
                            sy.name(a.name).to_string(),
                            a.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                        ),
                        i as ActionId,
                    )
                })
                .collect(),
        )
    }
}

impl ActionIndex {
    pub fn get(&self, action: &str, args: &[String]) -> Option<ActionId> {
        self.0.get(&(action.to_string(), args.to_vec())).copied()
    }
}

/// Tries to apply `p` to `task`: binds its roles and replays its columns, checking each step.
/// Returns the plan when the replay reaches the task's goal.
pub fn reuse(task: &GroundTask, index: &ActionIndex, p: &Precedent, types: &ObjectTypes) -> Option<Vec<ActionId>> {
    let sy = &task.model.symbols;
    let fact_atom = |f: FactId| {
        let fa = &task.facts[f as usize];
        (
            sy.name(fa.pred).to_string(),
            fa.args.iter().map(|&x| sy.name(x).to_string()).collect::<Vec<_>>(),
        )
    };
    let goal: Vec<(String, Vec<String>)> = task.goal.iter().map(|&f| fact_atom(f)).collect();
    let start: std::collections::HashSet<(String, Vec<String>)> = task.init.iter().map(|&f| fact_atom(f)).collect();
    // Every goal fact must be one of the precedent's effects under the binding: a cheap test
    // on predicate counts first, so most precedents are turned away before any binding.
    if goal.len() > p.effects.len() || p.conditions.len() > start.len() {
        return None;
    }
    let mut need: FxHashMap<&str, i64> = FxHashMap::default();
    for (pred, _) in &goal {
        *need.entry(pred.as_str()).or_default() += 1;
    }
    for e in &p.effects {
        if let Some(n) = need.get_mut(e.pred.as_str()) {
            *n -= 1;
        }
    }
    if need.values().any(|&n| n > 0) {
        return None;
    }
    let mut budget = BINDING_BUDGET;
    let mut binding: Vec<Option<String>> = vec![None; p.roles.len()];
    let words = words_for(task.facts.len());
    let mut result = None;
    let steps = std::cell::Cell::new(0u32);
    bind_goals(&steps, &goal, 0, p, types, &mut binding, &mut |b| {
        // Roles not fixed by the goal: bind through the conditions.
        bind_conditions(&steps, &start, p, 0, types, b, &mut |b| {
            // Each full binding costs a replay; give up on a precedent after a few.
            budget -= 1;
            if budget < 0 {
                return true;
            }
            let mut s = from_facts(&task.init, words);
            let mut next = vec![];
            let mut plan = vec![];
            for c in &p.columns {
                let args: Option<Vec<String>> = c.roles.iter().map(|&r| b[r as usize].clone()).collect();
                let Some(&a) = args.and_then(|args| index.0.get(&(c.action.clone(), args))) else {
                    return false;
                };
                let act = &task.actions[a as usize];
                if !applicable(&s, act) {
                    return false;
                }
                apply(&s, act, &mut next);
                std::mem::swap(&mut s, &mut next);
                plan.push(a);
            }
            let ok = task.goal.iter().all(|&f| has(&s, f)) && task.goal_neg.iter().all(|&f| !has(&s, f));
            if ok {
                result = Some(plan);
            }
            ok
        })
    });
    result
}

/// Most matching steps per precedent: past it the precedent is given up (returns "stop").
const MATCH_BUDGET: u32 = 2_000;

fn tick(steps: &std::cell::Cell<u32>) -> bool {
    steps.set(steps.get() + 1);
    steps.get() > MATCH_BUDGET
}

fn fits(types: &ObjectTypes, p: &Precedent, role: usize, obj: &str) -> bool {
    types.get(obj).is_some_and(|t| *t == p.roles[role])
}

fn bind_goals(
    steps: &std::cell::Cell<u32>,
    goal: &[(String, Vec<String>)],
    i: usize,
    p: &Precedent,
    types: &ObjectTypes,
    b: &mut Vec<Option<String>>,
    done: &mut dyn FnMut(&mut Vec<Option<String>>) -> bool,
) -> bool {
    if i == goal.len() {
        return done(b);
    }
    if tick(steps) {
        return true;
    }
    let (pred, args) = &goal[i];
    for e in p
        .effects
        .iter()
        .filter(|e| &e.pred == pred && e.roles.len() == args.len())
    {
        let saved = b.clone();
        if unify(e, args, p, types, b) && bind_goals(steps, goal, i + 1, p, types, b, done) {
            return true;
        }
        *b = saved;
    }
    false
}

fn unify(a: &RoleAtom, args: &[String], p: &Precedent, types: &ObjectTypes, b: &mut [Option<String>]) -> bool {
    for (&r, obj) in a.roles.iter().zip(args) {
        match &b[r as usize] {
            Some(x) if x != obj => return false,
            Some(_) => {}
            None => {
                // Distinct roles stand for distinct objects.
                if !fits(types, p, r as usize, obj) || b.iter().flatten().any(|x| x == obj) {
                    return false;
                }
                b[r as usize] = Some(obj.clone());
            }
        }
    }
    true
}

fn bind_conditions(
    steps: &std::cell::Cell<u32>,
    start: &std::collections::HashSet<(String, Vec<String>)>,
    p: &Precedent,
    i: usize,
    types: &ObjectTypes,
    b: &mut Vec<Option<String>>,
    done: &mut dyn FnMut(&[Option<String>]) -> bool,
) -> bool {
    if i == p.conditions.len() {
        return b.iter().all(Option::is_some) && done(b);
    }
    if tick(steps) {
        return true;
    }
    let c = &p.conditions[i];
    if c.roles.iter().all(|&r| b[r as usize].is_some()) {
        let args: Vec<String> = c.roles.iter().map(|&r| b[r as usize].clone().unwrap()).collect();
        return start.contains(&(c.pred.clone(), args)) && bind_conditions(steps, start, p, i + 1, types, b, done);
    }
    let candidates: Vec<&(String, Vec<String>)> = start
        .iter()
        .filter(|(pr, a)| *pr == c.pred && a.len() == c.roles.len())
        .collect();
    let mut sorted = candidates;
    sorted.sort();
    for (_, args) in sorted {
        let saved = b.clone();
        if unify(c, args, p, types, b) && bind_conditions(steps, start, p, i + 1, types, b, done) {
            return true;
        }
        *b = saved;
    }
    false
}
