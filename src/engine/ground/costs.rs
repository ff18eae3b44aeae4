//! Action costs (`:action-costs`): what each ground action adds to `total-cost`, from the
//! numbers and static cost functions of its `(increase (total-cost) …)` effects and the
//! function values of the problem's `:init`. A task without `(:metric minimize
//! (total-cost))` is unit cost (each step costs 1), as Fast Downward reads it.

use super::Objects;
use crate::engine::pddl::ast::{CostExpr, Domain, Effect, Problem, Term};
use rustc_hash::FxHashMap;

/// One term of a schema's cost, with its arguments resolved to parameter slots or objects.
enum Part {
    Number(u64),
    Function { f: u32, args: Vec<Arg> },
}

enum Arg {
    Param(usize),
    Object(u32),
}

/// The cost of every ground action of one task.
pub(super) struct ActionCosts {
    unit: bool,
    /// Per schema: the sum of these is its ground action's cost.
    parts: Vec<Vec<Part>>,
    /// Per function: its values by argument objects.
    values: Vec<FxHashMap<Box<[u32]>, u64>>,
    /// The arguments of the function being read (reused: no allocation per ground action).
    key: Vec<u32>,
}

impl ActionCosts {
    pub(super) fn new(domain: &Domain, problem: &Problem, objects: &Objects) -> ActionCosts {
        let unit = !problem.minimize_cost;
        let fn_index: FxHashMap<&str, u32> = domain
            .functions
            .iter()
            .enumerate()
            .map(|(i, f)| (f.name.as_str(), i as u32))
            .collect();
        let parts = domain
            .actions
            .iter()
            .map(|a| {
                let mut out = vec![];
                collect(&a.effect, &mut |c| match c {
                    CostExpr::Number(n, _) => out.push(Part::Number(*n)),
                    CostExpr::Function { name, args, .. } => {
                        // The converter checked the name, the arity and every term's scope.
                        let Some(&f) = fn_index.get(name.as_str()) else { return };
                        let args = args
                            .iter()
                            .map(|t| match t {
                                Term::Var(v) => a
                                    .params
                                    .iter()
                                    .position(|p| &p.name == v)
                                    .map(Arg::Param)
                                    .unwrap_or(Arg::Object(u32::MAX)),
                                Term::Const(c) => Arg::Object(objects.index.get(c).copied().unwrap_or(u32::MAX)),
                            })
                            .collect();
                        out.push(Part::Function { f, args });
                    }
                });
                out
            })
            .collect();
        let mut values = vec![FxHashMap::default(); domain.functions.len()];
        for v in &problem.function_values {
            // The converter checked every name.
            let Some(&f) = fn_index.get(v.name.as_str()) else {
                continue;
            };
            let args: Option<Box<[u32]>> = v.args.iter().map(|a| objects.index.get(a).copied()).collect();
            if let Some(args) = args {
                values[f as usize].insert(args, v.value);
            }
        }
        ActionCosts {
            unit,
            parts,
            values,
            key: vec![],
        }
    }

    /// The cost of `schema` with its parameters bound to `args` (objects), or `None` when a
    /// function it reads has no value for them: such an action can never be applied (VAL
    /// rejects a plan that reads an undefined function), so it is left out.
    pub(super) fn of(&mut self, schema: u32, args: &[u32]) -> Option<u64> {
        if self.unit {
            return Some(1);
        }
        let mut sum = 0u64;
        for part in &self.parts[schema as usize] {
            sum = sum.saturating_add(match part {
                Part::Number(n) => *n,
                Part::Function { f, args: slots } => {
                    self.key.clear();
                    self.key.extend(slots.iter().map(|a| match a {
                        Arg::Param(i) => args.get(*i).copied().unwrap_or(u32::MAX),
                        Arg::Object(o) => *o,
                    }));
                    *self.values[*f as usize].get(self.key.as_slice())?
                }
            });
        }
        Some(sum)
    }
}

/// Every cost of an effect (the converter refuses them under `forall` and `when`).
fn collect(e: &Effect, out: &mut impl FnMut(&CostExpr)) {
    match e {
        Effect::And(es) => es.iter().for_each(|x| collect(x, out)),
        Effect::Cost(c) => out(c),
        Effect::Add(_) | Effect::Del(_) | Effect::Forall(..) | Effect::When(..) => {}
    }
}
