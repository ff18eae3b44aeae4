//! Normal forms for conditions: negation pushed to atoms, quantifiers expanded or lifted,
//! and the result as a disjunction of conjunctions of literals (DNF).

use super::super::budget::{Budget, Exhausted};
use super::super::pddl::ast::{Formula, Term, TypedName};
use super::super::pddl::{PddlError, Pos};
use rustc_hash::FxHashSet;

/// A term once names are resolved: a variable of the action variant, or an object.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum T {
    Var(u32),
    Obj(u32),
}

#[derive(Clone, PartialEq, Eq, Hash, Debug)]
pub struct LAtom {
    pub pred: u32,
    pub args: Vec<T>,
}

#[derive(Clone, PartialEq, Eq, Hash, Debug)]
pub enum Lit {
    Pos(LAtom),
    Neg(LAtom),
    Eq(T, T),
    Neq(T, T),
}

/// Most disjuncts one condition may expand to; beyond it the task is refused, not hung.
pub const MAX_DISJUNCTS: usize = 4096;

/// The words of [`too_many`]'s refusal, the limit after them.
const TOO_MANY: &str = "the condition expands to more than";

/// Is `e` the refusal of [`too_many`]?
pub fn is_too_many(e: &PddlError) -> bool {
    matches!(e, PddlError::Unsupported { message, .. } if message.starts_with(TOO_MANY))
}

/// The refusal of a condition past [`MAX_DISJUNCTS`], at `pos`.
pub fn too_many(pos: Pos) -> PddlError {
    PddlError::unsupported(pos, format!("{TOO_MANY} {MAX_DISJUNCTS} alternatives"))
}

/// What normalisation needs to know of the task.
pub trait Names {
    fn pred(&self, name: &str, pos: Pos) -> Result<u32, PddlError>;
    fn object(&self, name: &str, pos: Pos) -> Result<u32, PddlError>;
    fn objects_of(&self, ty: &[String]) -> Vec<u32>;
    /// The run's budget: expansion ticks it and estimates sizes against it.
    fn budget(&self) -> &Budget<'_>;
    /// Whether a ground atom of a static predicate (one no action changes) holds; `None`
    /// for fluent predicates. Static atoms are decided as the condition is expanded, so a
    /// quantifier over a static relation (`(forall (?l) (imply (in-config ?c ?l) …))`)
    /// leaves only the instances that matter.
    fn static_truth(&self, _pred: u32, _args: &[u32]) -> Option<bool> {
        None
    }
}

/// Rough bytes of one literal in a conjunction (the enum and its argument vector).
const LIT_BYTES: usize = std::mem::size_of::<Lit>() + 16;

/// Scoped variable environment: name → term; `vars` collects the types of lifted variables.
pub struct Env<'a> {
    pub scope: Vec<(String, T)>,
    pub vars: &'a mut Vec<Vec<String>>,
    /// Lift `exists` (and negated `forall`) into fresh variables instead of expanding them.
    pub lift: bool,
}

impl Env<'_> {
    /// `f` with the variables `vs` bound to the objects `objs` in scope.
    fn with_objects<R>(&mut self, vs: &[TypedName], objs: &[u32], f: impl FnOnce(&mut Self) -> R) -> R {
        let n = self.scope.len();
        for (v, o) in vs.iter().zip(objs) {
            self.scope.push((v.name.clone(), T::Obj(*o)));
        }
        let r = f(self);
        self.scope.truncate(n);
        r
    }

    fn lookup(&self, t: &Term, names: &dyn Names, pos: Pos) -> Result<T, PddlError> {
        match t {
            Term::Var(v) => self
                .scope
                .iter()
                .rev()
                .find(|(n, _)| n == v)
                .map(|(_, t)| *t)
                .ok_or_else(|| PddlError::invalid(pos, format!("unbound variable '{v}'"))),
            Term::Const(c) => Ok(T::Obj(names.object(c, pos)?)),
        }
    }
}

fn and(parts: Vec<Vec<Vec<Lit>>>, pos: Pos, budget: &Budget) -> Result<Vec<Vec<Lit>>, PddlError> {
    let mut acc: Vec<Vec<Lit>> = vec![vec![]];
    // Literals held in `acc`, for the memory estimate.
    let mut total = 0usize;
    for p in parts {
        budget.tick()?;
        if p.is_empty() {
            return Ok(vec![]); // a false conjunct
        }
        if let [only] = &p[..] {
            // One alternative: every conjunction grows in place (copying them for each
            // conjunct would be quadratic in a long conjunction).
            total = total.saturating_add(acc.len().saturating_mul(only.len()));
            budget.fits(total.saturating_mul(LIT_BYTES))?;
            for a in &mut acc {
                a.extend(only.iter().cloned());
            }
            continue;
        }
        let next_len = acc.len().saturating_mul(p.len());
        if next_len > MAX_DISJUNCTS {
            return Err(too_many(pos));
        }
        let lits = acc.iter().map(Vec::len).max().unwrap_or(0) + p.iter().map(Vec::len).max().unwrap_or(0);
        budget.fits(next_len.saturating_mul(lits.saturating_mul(LIT_BYTES)))?;
        let mut next = Vec::with_capacity(next_len);
        for a in &acc {
            for b in &p {
                budget.tick()?;
                let mut c = a.clone();
                c.extend(b.iter().cloned());
                next.push(c);
            }
        }
        acc = next;
        total = acc.iter().map(Vec::len).sum();
    }
    // The same literal twice in a conjunction says nothing more: kept once, in first place.
    for c in &mut acc {
        dedupe(c);
    }
    Ok(acc)
}

/// Removes repeated literals, keeping the first of each.
/// A disjunction with an empty (always true) alternative.
fn always(d: &[Vec<Lit>]) -> bool {
    d.iter().any(Vec::is_empty)
}

/// Adds the alternatives `part` to the disjunction `out`, within its limit; true when one of
/// them always holds (and so does the disjunction).
fn add_alternatives(out: &mut Vec<Vec<Lit>>, part: Vec<Vec<Lit>>, pos: Pos) -> Result<bool, PddlError> {
    if always(&part) {
        return Ok(true);
    }
    out.extend(part);
    if out.len() > MAX_DISJUNCTS {
        return Err(too_many(pos));
    }
    Ok(false)
}

fn dedupe(c: &mut Vec<Lit>) {
    if c.len() < 2 {
        return;
    }
    let mut seen: FxHashSet<Lit> = FxHashSet::default();
    c.retain(|l| seen.insert(l.clone()));
}

/// DNF of `f` (negated if `neg`).
pub fn dnf(f: &Formula, neg: bool, env: &mut Env, names: &dyn Names, pos: Pos) -> Result<Vec<Vec<Lit>>, PddlError> {
    names.budget().tick()?;
    Ok(match (f, neg) {
        (Formula::True, false) => vec![vec![]],
        (Formula::True, true) => vec![],
        (Formula::Atom(a), _) => {
            let pred = names.pred(&a.pred, a.pos)?;
            let args: Vec<T> = a
                .args
                .iter()
                .map(|t| env.lookup(t, names, a.pos))
                .collect::<Result<_, _>>()?;
            let ground: Option<Vec<u32>> = args
                .iter()
                .map(|t| match *t {
                    T::Obj(o) => Some(o),
                    T::Var(_) => None,
                })
                .collect();
            match ground.and_then(|g| names.static_truth(pred, &g[..])) {
                Some(holds) if holds != neg => vec![vec![]],
                Some(_) => vec![],
                None => {
                    let at = LAtom { pred, args };
                    vec![vec![if neg { Lit::Neg(at) } else { Lit::Pos(at) }]]
                }
            }
        }
        (Formula::Eq(x, y, p), _) => {
            let (x, y) = (env.lookup(x, names, *p)?, env.lookup(y, names, *p)?);
            match (x, y) {
                (T::Obj(a), T::Obj(b)) => {
                    if (a == b) != neg {
                        vec![vec![]]
                    } else {
                        vec![]
                    }
                }
                _ => vec![vec![if neg { Lit::Neq(x, y) } else { Lit::Eq(x, y) }]],
            }
        }
        (Formula::Not(g), _) => dnf(g, !neg, env, names, pos)?,
        (Formula::And(gs), false) | (Formula::Or(gs), true) => {
            let parts = gs
                .iter()
                .map(|g| dnf(g, neg, env, names, pos))
                .collect::<Result<Vec<_>, _>>()?;
            and(parts, pos, names.budget())?
        }
        (Formula::Or(gs), false) | (Formula::And(gs), true) => {
            let mut out = vec![];
            for g in gs {
                if add_alternatives(&mut out, dnf(g, neg, env, names, pos)?, pos)? {
                    return Ok(vec![vec![]]);
                }
            }
            out
        }
        (Formula::Imply(a, b), false) => {
            // a → b  ≡  ¬a ∨ b
            let mut out = dnf(a, true, env, names, pos)?;
            if always(&out) {
                return Ok(vec![vec![]]);
            }
            let then = dnf(b, false, env, names, pos)?;
            if always(&then) {
                return Ok(vec![vec![]]);
            }
            out.extend(then);
            out
        }
        (Formula::Imply(a, b), true) => {
            let parts = vec![dnf(a, false, env, names, pos)?, dnf(b, true, env, names, pos)?];
            and(parts, pos, names.budget())?
        }
        (Formula::Forall(vs, g), false) | (Formula::Exists(vs, g), true) => {
            // Universal: one conjunct per combination of objects.
            let mut parts = vec![];
            let mut held = 0usize;
            for combo in combos(vs, names)? {
                let r = env.with_objects(vs, &combo, |env| dnf(g, neg, env, names, pos))?;
                // The parts are all held before they are joined: their size is what counts.
                held = held.saturating_add(r.iter().map(Vec::len).sum::<usize>());
                names.budget().fits(held.saturating_mul(LIT_BYTES))?;
                parts.push(r);
            }
            and(parts, pos, names.budget())?
        }
        (Formula::Exists(vs, g), false) | (Formula::Forall(vs, g), true) => {
            if env.lift {
                // Over a type with no objects an existential is false: no disjunct (a variable
                // no literal reads is never bound, so the join would not notice).
                if vs.iter().any(|v| names.objects_of(&v.ty).is_empty()) {
                    return Ok(vec![]);
                }
                let n = env.scope.len();
                for v in vs {
                    let id = env.vars.len() as u32;
                    env.vars.push(v.ty.clone());
                    env.scope.push((v.name.clone(), T::Var(id)));
                }
                let r = dnf(g, neg, env, names, pos);
                env.scope.truncate(n);
                r?
            } else {
                let mut out = vec![];
                for combo in combos(vs, names)? {
                    let r = env.with_objects(vs, &combo, |env| dnf(g, neg, env, names, pos))?;
                    if add_alternatives(&mut out, r, pos)? {
                        return Ok(vec![vec![]]);
                    }
                }
                out
            }
        }
    })
}

/// Every combination of objects for typed variables, in declaration order; refused before
/// it is built when the product of the types' sizes does not fit the budget.
pub fn combos(vs: &[TypedName], names: &dyn Names) -> Result<Vec<Vec<u32>>, Exhausted> {
    let sets: Vec<Vec<u32>> = vs.iter().map(|v| names.objects_of(&v.ty)).collect();
    let count = sets.iter().fold(1usize, |n, s| n.saturating_mul(s.len()));
    let each = std::mem::size_of::<Vec<u32>>() + 16 + 4 * vs.len();
    names.budget().fits(count.saturating_mul(each))?;
    let mut acc: Vec<Vec<u32>> = vec![vec![]];
    for objs in &sets {
        let mut next = Vec::with_capacity(acc.len() * objs.len());
        for a in &acc {
            for &o in objs {
                names.budget().tick()?;
                let mut c = a.clone();
                c.push(o);
                next.push(c);
            }
        }
        acc = next;
    }
    Ok(acc)
}
