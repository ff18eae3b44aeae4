//! Binding a precedent's roles to a task's objects: through its effects to the goal and
//! through its conditions to the situation, distinct objects of the roles' types, within
//! budgets.

use super::{ObjectTypes, Precedent, shape_key};
use crate::engine::pddl::ast::{Formula, Problem, Term};
use crate::engine::task::GroundTask;
use crate::engine::validate::StepRef;
use rustc_hash::FxHashMap;

/// Most role bindings tried (and replayed) per precedent.
const BINDING_BUDGET: i64 = 64;

/// A task as the binder sees it: objects by dense id with their types, goal atoms, and the
/// start atoms grouped by predicate (sorted, for a deterministic order of candidates).
pub struct TaskAtoms {
    /// Negative literals of the goal (they bind nothing; the replay checks them).
    pub(super) goal_neg: usize,
    objects: Vec<String>,
    obj_types: Vec<String>,
    pub(super) goal: Vec<(String, Vec<u32>)>,
    start: FxHashMap<String, Vec<Vec<u32>>>,
    start_len: usize,
}

impl TaskAtoms {
    pub(super) fn build<'a>(
        types: &ObjectTypes,
        goal: impl Iterator<Item = (String, Vec<&'a str>)>,
        start: impl Iterator<Item = (String, Vec<&'a str>)>,
    ) -> Self {
        let mut t = TaskAtoms {
            goal_neg: 0,
            objects: vec![],
            obj_types: vec![],
            goal: vec![],
            start: FxHashMap::default(),
            start_len: 0,
        };
        let mut ids: FxHashMap<&str, u32> = FxHashMap::default();
        let mut id = |t: &mut TaskAtoms, name: &'a str| -> u32 {
            *ids.entry(name).or_insert_with(|| {
                t.objects.push(name.to_string());
                t.obj_types
                    .push(types.get(name).cloned().unwrap_or_else(|| "object".into()));
                t.objects.len() as u32 - 1
            })
        };
        for (pred, args) in goal {
            let args = args.into_iter().map(|a| id(&mut t, a)).collect();
            t.goal.push((pred, args));
        }
        for (pred, args) in start {
            let args = args.into_iter().map(|a| id(&mut t, a)).collect();
            t.start.entry(pred).or_default().push(args);
            t.start_len += 1;
        }
        for v in t.start.values_mut() {
            v.sort_unstable();
            v.dedup();
        }
        t
    }

    /// From a parsed problem; `None` when the goal is not a conjunction of literals (only
    /// its positive atoms bind roles; the replay checks the rest).
    pub fn of_problem(p: &Problem, types: &ObjectTypes) -> Option<Self> {
        let mut goal = vec![];
        let mut neg = 0;
        for c in conjuncts(&p.goal) {
            match c {
                Formula::Atom(a) => goal.push((
                    a.pred.clone(),
                    a.args
                        .iter()
                        .map(|t| match t {
                            Term::Var(v) | Term::Const(v) => v.as_str(),
                        })
                        .collect(),
                )),
                Formula::Not(g) if matches!(**g, Formula::Atom(_)) => neg += 1,
                Formula::True => {}
                _ => return None,
            }
        }
        let start = p
            .init
            .iter()
            .map(|a| (a.pred.clone(), a.args.iter().map(String::as_str).collect()));
        let mut t = Self::build(types, goal.into_iter(), start);
        t.goal_neg = neg;
        Some(t)
    }

    pub(super) fn of_ground(task: &GroundTask, types: &ObjectTypes) -> Self {
        let sy = &task.model.symbols;
        let fact_atom = |f: &u32| {
            let fa = &task.facts[*f as usize];
            (
                sy.name(fa.pred).to_string(),
                fa.args.iter().map(|&x| sy.name(x)).collect::<Vec<_>>(),
            )
        };
        Self::build(types, task.goal.iter().map(fact_atom), task.init.iter().map(fact_atom))
    }

    /// The predicates the goal names.
    pub fn goal_preds(&self) -> Vec<String> {
        self.goal.iter().map(|(p, _)| p.clone()).collect()
    }

    /// The renaming-invariant shape of the goal's positive atoms (matches [`Precedent::goal_key`]).
    pub fn goal_key(&self) -> String {
        let atoms: Vec<(&str, Vec<u32>)> = self.goal.iter().map(|(p, a)| (p.as_str(), a.clone())).collect();
        shape_key(&atoms, |o| self.obj_types[o as usize].as_str())
    }

    /// Does the start situation hold this atom (by the objects' ids)?
    pub(super) fn in_start(&self, pred: &str, args: &[u32]) -> bool {
        self.start
            .get(pred)
            .is_some_and(|v| v.binary_search_by(|x| x.as_slice().cmp(args)).is_ok())
    }
}

fn conjuncts(f: &Formula) -> Vec<&Formula> {
    match f {
        Formula::And(gs) => gs.iter().flat_map(conjuncts).collect(),
        g => vec![g],
    }
}

/// Calls `replay` with each consistent binding of `p`'s roles to objects of the task (goal
/// atoms first, then start atoms for the roles the goal leaves open), until it returns true
/// or the budgets run out.
pub(super) fn for_each_binding(p: &Precedent, t: &TaskAtoms, replay: &mut dyn FnMut(&[String], &[u32]) -> bool) {
    // Every goal fact must be one of the precedent's effects under the binding: a cheap test
    // on predicate counts first, so most precedents are turned away before any binding.
    if t.goal.len() > p.effects.len() || p.conditions.len() > t.start_len {
        return;
    }
    let mut need: FxHashMap<&str, i64> = FxHashMap::default();
    for (pred, _) in &t.goal {
        *need.entry(pred.as_str()).or_default() += 1;
    }
    for e in &p.effects {
        if let Some(n) = need.get_mut(e.pred.as_str()) {
            *n -= 1;
        }
    }
    if need.values().any(|&n| n > 0) {
        return;
    }
    let mut b = Binder::new(p, t, replay);
    let fan: Vec<usize> = t
        .goal
        .iter()
        .map(|(pred, args)| {
            p.effects
                .iter()
                .filter(|e| &e.pred == pred && e.roles.len() == args.len())
                .count()
        })
        .collect();
    let mut done = vec![false; t.goal.len()];
    b.goals(&mut done, &fan, t.goal.len());
}

/// Like [`for_each_binding`] for a part: each of `p`'s effects must bind to one of the
/// task's goal atoms (the part achieves some of the goal), its conditions to the situation.
pub(super) fn for_each_part_binding(p: &Precedent, t: &TaskAtoms, replay: &mut dyn FnMut(&[String], &[u32]) -> bool) {
    if p.effects.len() > t.goal.len() || p.conditions.len() > t.start_len {
        return;
    }
    let mut b = Binder::new(p, t, replay);
    b.effects_into_goal(0);
}

/// The search for a binding: roles to distinct objects of the right type.
struct Binder<'a> {
    p: &'a Precedent,
    t: &'a TaskAtoms,
    steps: u32,
    budget: i64,
    role_obj: Vec<Option<u32>>,
    obj_used: Vec<bool>,
    replay: &'a mut dyn FnMut(&[String], &[u32]) -> bool,
}

impl<'a> Binder<'a> {
    /// No role bound yet, the whole budget ahead.
    fn new(p: &'a Precedent, t: &'a TaskAtoms, replay: &'a mut dyn FnMut(&[String], &[u32]) -> bool) -> Self {
        Binder {
            p,
            t,
            steps: 0,
            budget: BINDING_BUDGET,
            role_obj: vec![None; p.roles.len()],
            obj_used: vec![false; t.objects.len()],
            replay,
        }
    }
}

impl Binder<'_> {
    /// Counts a matching step; true = out of budget (stop).
    fn tick(&mut self) -> bool {
        self.steps += 1;
        self.steps > MATCH_BUDGET
    }

    /// Where a walk over a list of `len` items stands at item `i`: past its end it answers
    /// what `next` answers from its own start; out of steps it gives up (`true` ends the
    /// search); else `None`, go on with item `i`.
    fn walked(&mut self, i: usize, len: usize, next: fn(&mut Self, usize) -> bool) -> Option<bool> {
        if i == len {
            Some(next(self, 0))
        } else {
            self.tick().then_some(true)
        }
    }

    /// Binds the roles of `a` to `args`; returns the roles newly bound, or None on a clash.
    fn unify(&mut self, roles: &[u32], args: &[u32]) -> Option<Vec<u32>> {
        let mut fresh = vec![];
        for (&r, &o) in roles.iter().zip(args) {
            // Indices out of range (an unchecked precedent) clash: nothing binds.
            let (Some(&bound), Some(&used), Some(ty), Some(role_ty)) = (
                self.role_obj.get(r as usize),
                self.obj_used.get(o as usize),
                self.t.obj_types.get(o as usize),
                self.p.roles.get(r as usize),
            ) else {
                self.undo(&fresh);
                return None;
            };
            match bound {
                Some(x) if x != o => {
                    self.undo(&fresh);
                    return None;
                }
                Some(_) => {}
                None => {
                    // Distinct roles stand for distinct objects, of the role's type.
                    if used || ty != role_ty {
                        self.undo(&fresh);
                        return None;
                    }
                    self.role_obj[r as usize] = Some(o);
                    self.obj_used[o as usize] = true;
                    fresh.push(r);
                }
            }
        }
        Some(fresh)
    }

    /// Binds `roles` to `args` and goes on with `then`: true when `then` answers (the
    /// binding stays); otherwise the binding is undone.
    fn bind_then(&mut self, roles: &[u32], args: &[u32], then: impl FnOnce(&mut Self) -> bool) -> bool {
        let Some(fresh) = self.unify(roles, args) else {
            return false;
        };
        if then(self) {
            return true;
        }
        self.undo(&fresh);
        false
    }

    fn undo(&mut self, fresh: &[u32]) {
        for &r in fresh {
            if let Some(o) = self.role_obj[r as usize].take() {
                self.obj_used[o as usize] = false;
            }
        }
    }

    /// Binds the goal atoms not `done` (`left` of them) to effects, the most constrained
    /// atom first: the one with most objects already bound, then the one fewest effects
    /// could match (`fan`). Goals with many alike atoms (agents' empty hands, blocks' sizes)
    /// would otherwise be tried in every order before the atoms that decide (the tower).
    fn goals(&mut self, done: &mut Vec<bool>, fan: &[usize], left: usize) -> bool {
        if left == 0 {
            return self.conditions(0);
        }
        if self.tick() {
            return true;
        }
        let p = self.p;
        let t = self.t;
        let i = (0..t.goal.len()).filter(|&i| !done[i]).max_by_key(|&i| {
            let bound = t.goal[i].1.iter().filter(|&&o| self.obj_used[o as usize]).count();
            (bound, std::cmp::Reverse(fan[i]), std::cmp::Reverse(i))
        });
        let Some(i) = i else { return false };
        let (pred, args) = &t.goal[i];
        done[i] = true;
        for e in p
            .effects
            .iter()
            .filter(|e| &e.pred == pred && e.roles.len() == args.len())
        {
            if self.bind_then(&e.roles, args, |b| b.goals(done, fan, left - 1)) {
                return true;
            }
        }
        done[i] = false;
        false
    }

    fn effects_into_goal(&mut self, i: usize) -> bool {
        if let Some(answer) = self.walked(i, self.p.effects.len(), Self::conditions) {
            return answer;
        }
        let e = &self.p.effects[i];
        let t = self.t;
        for (_, args) in t
            .goal
            .iter()
            .filter(|(pred, a)| *pred == e.pred && a.len() == e.roles.len())
        {
            if self.bind_then(&e.roles, args, |b| b.effects_into_goal(i + 1)) {
                return true;
            }
        }
        false
    }

    fn conditions(&mut self, i: usize) -> bool {
        if let Some(answer) = self.walked(i, self.p.conditions.len(), Self::rest) {
            return answer;
        }
        let c = &self.p.conditions[i];
        let bound: Option<Vec<u32>> = c
            .roles
            .iter()
            .map(|&r| self.role_obj.get(r as usize).copied().flatten())
            .collect();
        if let Some(args) = bound {
            return self.t.in_start(&c.pred, &args) && self.conditions(i + 1);
        }
        let Some(cands) = self.t.start.get(&c.pred) else {
            return false;
        };
        for args in cands.iter().filter(|a| a.len() == c.roles.len()) {
            if self.bind_then(&c.roles, args, |b| b.conditions(i + 1)) {
                return true;
            }
        }
        false
    }

    /// Roles neither the goal nor the conditions fix: any unused object of their type.
    fn rest(&mut self, r: usize) -> bool {
        if r == self.role_obj.len() {
            // Each full binding costs a replay; give up on a precedent after a few.
            self.budget -= 1;
            if self.budget < 0 {
                return true;
            }
            // Every role is bound here (`rest` binds the last ones), every id an object's.
            let Some(ids) = self.role_obj.iter().copied().collect::<Option<Vec<u32>>>() else {
                return false;
            };
            let Some(names) = ids
                .iter()
                .map(|&o| self.t.objects.get(o as usize).cloned())
                .collect::<Option<Vec<String>>>()
            else {
                return false;
            };
            return (self.replay)(&names, &ids);
        }
        if self.role_obj[r].is_some() {
            return self.rest(r + 1);
        }
        if self.tick() {
            return true;
        }
        for o in 0..self.t.objects.len() as u32 {
            if self.bind_then(&[r as u32], &[o], |b| b.rest(r + 1)) {
                return true;
            }
        }
        false
    }
}

/// The precedent's columns with its roles bound (`None` where a column names a role the
/// binding lacks, which a checked precedent never does).
pub(super) fn bound_steps(p: &Precedent, b: &[String]) -> Option<Vec<StepRef>> {
    p.columns
        .iter()
        .filter(|c| !c.communicate)
        .map(|c| {
            Some(StepRef {
                action: c.action.clone(),
                args: c
                    .roles
                    .iter()
                    .map(|&r| b.get(r as usize).cloned())
                    .collect::<Option<_>>()?,
            })
        })
        .collect()
}

/// Most matching steps per precedent: past it the precedent is given up.
const MATCH_BUDGET: u32 = 2_000;
