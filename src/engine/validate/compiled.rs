//! Action schemas of the common STRIPS shape — preconditions that are conjunctions of
//! literals and equalities, effects that are add and delete lists — lowered to ids once per
//! run, so checking a step looks up no names. Schemas of any other shape (quantifiers,
//! disjunctions, conditional effects) are left to the interpreter in the parent module.
//! The lowering reads the parsed schema directly: no code is shared with grounding.

use super::{Id, Key, Names, State};
use crate::engine::pddl::ast::{ActionSchema, Effect, Formula, Term};
use smallvec::SmallVec;

/// An argument of a lowered atom: the step's k-th argument or a fixed object.
#[derive(Clone, Copy, Debug)]
enum Arg {
    Param(u8),
    Obj(Id),
}

#[derive(Clone, Debug)]
struct Lit {
    pred: Id,
    args: SmallVec<[Arg; 3]>,
}

/// A schema lowered to ids: what must be true, false and equal, and what it adds and
/// deletes.
#[derive(Clone, Debug)]
pub(super) struct Compiled {
    pos: Vec<Lit>,
    neg: Vec<Lit>,
    /// (x, y, must be equal).
    eqs: Vec<(Arg, Arg, bool)>,
    add: Vec<Lit>,
    del: Vec<Lit>,
}

fn arg(a: &ActionSchema, names: &Names, t: &Term) -> Option<Arg> {
    match t {
        Term::Var(v) => a.params.iter().position(|p| &p.name == v).map(|i| Arg::Param(i as u8)),
        Term::Const(c) => Some(Arg::Obj(names.get(c))),
    }
}

fn lit(a: &ActionSchema, names: &Names, pred: &str, args: &[Term]) -> Option<Lit> {
    Some(Lit {
        pred: names.get(pred),
        args: args.iter().map(|t| arg(a, names, t)).collect::<Option<_>>()?,
    })
}

impl Compiled {
    /// `a` lowered, or `None` when its shape needs the interpreter.
    pub(super) fn of(a: &ActionSchema, names: &Names) -> Option<Self> {
        if a.params.len() > u8::MAX as usize {
            return None;
        }
        let mut c = Compiled {
            pos: vec![],
            neg: vec![],
            eqs: vec![],
            add: vec![],
            del: vec![],
        };
        c.condition(a, names, &a.precondition, false)?;
        c.effect(a, names, &a.effect)?;
        Some(c)
    }

    fn condition(&mut self, a: &ActionSchema, names: &Names, f: &Formula, negated: bool) -> Option<()> {
        match (f, negated) {
            (Formula::True, false) => {}
            (Formula::And(gs), false) => {
                for g in gs {
                    self.condition(a, names, g, false)?;
                }
            }
            (Formula::Atom(x), _) => {
                let l = lit(a, names, &x.pred, &x.args)?;
                if negated { self.neg.push(l) } else { self.pos.push(l) }
            }
            (Formula::Eq(x, y, _), _) => self.eqs.push((arg(a, names, x)?, arg(a, names, y)?, !negated)),
            (Formula::Not(g), false) => self.condition(a, names, g, true)?,
            _ => return None,
        }
        Some(())
    }

    fn effect(&mut self, a: &ActionSchema, names: &Names, e: &Effect) -> Option<()> {
        match e {
            Effect::And(es) => {
                for x in es {
                    self.effect(a, names, x)?;
                }
            }
            Effect::Add(x) => self.add.push(lit(a, names, &x.pred, &x.args)?),
            Effect::Del(x) => self.del.push(lit(a, names, &x.pred, &x.args)?),
            Effect::Cost(_) => {}
            Effect::Forall(..) | Effect::When(..) => return None,
        }
        Some(())
    }

    fn key(l: &Lit, args: &[Id]) -> Key {
        let mut k = Key::with_capacity(l.args.len() + 1);
        k.push(l.pred);
        k.extend(l.args.iter().map(|&x| value(x, args)));
        k
    }

    /// Does the precondition hold in `s` for a step with these argument ids?
    pub(super) fn holds(&self, s: &State, args: &[Id]) -> bool {
        let has = |l: &Lit| s.has(l.pred, l.args.iter().map(|&x| value(x, args)));
        self.eqs
            .iter()
            .all(|&(x, y, equal)| (value(x, args) == value(y, args)) == equal)
            && self.pos.iter().all(has)
            && !self.neg.iter().any(has)
    }

    /// The atoms the step adds and deletes.
    pub(super) fn effects(&self, args: &[Id], add: &mut Vec<Key>, del: &mut Vec<Key>) {
        add.extend(self.add.iter().map(|l| Self::key(l, args)));
        del.extend(self.del.iter().map(|l| Self::key(l, args)));
    }
}

fn value(a: Arg, args: &[Id]) -> Id {
    match a {
        Arg::Param(i) => args[i as usize],
        Arg::Obj(o) => o,
    }
}
