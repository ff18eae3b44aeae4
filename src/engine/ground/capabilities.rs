//! Capability constraints of multi-agent tasks, read as `validate_pddl.py` states: whenever
//! an atom of PRED holds and COND holds for it, the agent at PRED's agent place must be one
//! the constraints name. Grounding drops the actions that would break one.

use super::normal::{Env, Lit, Names, T, dnf};
use super::{Atoms, Ctx};
use crate::engine::pddl::PddlError;
use crate::engine::pddl::ast::{Problem, Term};
use rustc_hash::FxHashSet;

pub(crate) struct Caps {
    /// Per atom id (lazily): the agents allowed at the constrained place, if constrained.
    rules: Vec<Rule>,
}

struct Rule {
    pred: u32,
    arity: usize,
    agent_pos: usize,
    agent: u32,
    /// For each argument place, the variable name it binds (None for the agent constant).
    places: Vec<Option<String>>,
    index: usize,
}

impl Caps {
    pub fn new(problem: &Problem, ctx: &Ctx) -> Result<Self, PddlError> {
        let mut rules = vec![];
        for (index, c) in problem.capabilities.iter().enumerate() {
            let pred = ctx.pred(&c.pred, c.pos)?;
            let agent = ctx.object(&c.agent, c.pos)?;
            rules.push(Rule {
                pred,
                arity: c.args.len(),
                agent_pos: c.agent_pos,
                agent,
                places: c
                    .args
                    .iter()
                    .map(|t| if let Term::Var(v) = t { Some(v.clone()) } else { None })
                    .collect(),
                index,
            });
        }
        Ok(Caps { rules })
    }

    pub fn is_empty(&self) -> bool {
        self.rules.is_empty()
    }

    /// Would an atom `pred(args)` break a capability constraint (its condition evaluated on
    /// the start situation's facts, which is exact for the static conditions these tasks use)?
    pub fn forbids(
        &self,
        problem: &Problem,
        ctx: &Ctx,
        atoms: &Atoms,
        init: &FxHashSet<u32>,
        pred: u32,
        args: &[u32],
    ) -> Result<bool, PddlError> {
        let mut allowed: Vec<(usize, u32)> = vec![];
        for r in self.rules.iter().filter(|r| r.pred == pred && r.arity == args.len()) {
            // A constraint restricts only objects of the named agent's own type.
            if ctx.objects.types[args[r.agent_pos] as usize] != ctx.objects.types[r.agent as usize] {
                continue;
            }
            let c = &problem.capabilities[r.index];
            let mut scope: Vec<(String, T)> = vec![];
            let mut typed_ok = true;
            for (k, place) in r.places.iter().enumerate() {
                if let Some(v) = place {
                    if let Some(decl) = c.vars.iter().find(|d| &d.name == v) {
                        typed_ok &= ctx.domain.fits(&ctx.objects.types[args[k] as usize], &decl.ty);
                    }
                    scope.push((v.clone(), T::Obj(args[k])));
                }
            }
            if !typed_ok {
                continue;
            }
            let free: Vec<_> = c
                .vars
                .iter()
                .filter(|d| !scope.iter().any(|(n, _)| n == &d.name))
                .cloned()
                .collect();
            let cond = if free.is_empty() {
                c.cond.clone()
            } else {
                crate::engine::pddl::ast::Formula::Exists(free, Box::new(c.cond.clone()))
            };
            let mut scratch = vec![];
            let mut env = Env {
                scope,
                vars: &mut scratch,
                lift: false,
            };
            let holds = dnf(&cond, false, &mut env, ctx, c.pos)?.iter().any(|d| {
                d.iter().all(|l| match l {
                    Lit::Pos(a) | Lit::Neg(a) => {
                        let ga: Vec<u32> = a
                            .args
                            .iter()
                            .map(|t| if let T::Obj(o) = t { *o } else { u32::MAX })
                            .collect();
                        let inn = atoms.get(a.pred, &ga).is_some_and(|i| init.contains(&i));
                        inn == matches!(l, Lit::Pos(_))
                    }
                    Lit::Eq(x, y) => x == y,
                    Lit::Neq(x, y) => x != y,
                })
            });
            if holds {
                allowed.push((r.agent_pos, r.agent));
            }
        }
        Ok(!allowed.is_empty() && allowed.iter().all(|&(pos, ag)| args[pos] != ag))
    }
}
