//! Universal conditions too large to expand become derived predicates (as Fast Downward's
//! translator compiles them): `(forall (?x) F)` in a condition is `(not (P …))` for a new
//! derived predicate `P` of the condition's free variables with the rule
//! `P ← (exists (?x) (not F))`, so the condition is one literal and the search evaluates the
//! rule in each situation instead of grounding every alternative of `F` for every `?x`.
//! A negated existential is the same case.

use crate::engine::pddl::ast::{Atom, Axiom, Domain, Formula, PredicateDecl, Problem, Term, TypedName};
use crate::engine::pddl::{PddlError, Pos};

/// The task with the condition at `pos` (an action's precondition, a rule's body or the
/// goal) compiled; `None` when nothing there is a universal to compile.
pub(super) fn compile_at(d: &Domain, p: &Problem, pos: Pos) -> Result<Option<(Domain, Problem)>, PddlError> {
    let mut d = d.clone();
    let mut p = p.clone();
    let mut c = Compiler {
        made: vec![],
        next: d.axioms.len() + d.predicates.len(),
    };
    // Nothing made: no universal there to compile, and the task is unchanged.
    if let Some(a) = d.actions.iter_mut().find(|a| a.pos == pos) {
        let mut scope = a.params.clone();
        a.precondition = c.go(&a.precondition, true, &mut scope, a.pos);
    } else if let Some(ax) = d.axioms.iter_mut().find(|x| x.pos == pos) {
        let mut scope = ax.params.clone();
        ax.body = c.go(&ax.body, true, &mut scope, pos);
    } else if p.pos == pos {
        p.goal = c.go(&p.goal, true, &mut vec![], pos);
    }
    if c.made.is_empty() {
        return Ok(None);
    }
    for (decl, ax) in c.made {
        d.predicates.push(decl);
        d.axioms.push(ax);
    }
    crate::engine::pddl::stratify(&mut d)?;
    Ok(Some((d, p)))
}

struct Compiler {
    made: Vec<(PredicateDecl, Axiom)>,
    next: usize,
}

impl Compiler {
    /// `f` with each universal (at `positive` polarity; existential under a negation)
    /// replaced by a derived literal.
    fn go(&mut self, f: &Formula, positive: bool, scope: &mut Vec<TypedName>, pos: Pos) -> Formula {
        match f {
            Formula::Forall(vs, g) if positive => {
                // ∀x. G  ≡  ¬P with P ← ∃x. ¬G.
                let body = Formula::Exists(vs.clone(), Box::new(Formula::Not(g.clone())));
                Formula::Not(Box::new(self.aux(f, body, scope, pos)))
            }
            Formula::Exists(vs, g) if !positive => {
                // Under a negation: ¬∃x. G stays ¬P with P ← ∃x. G.
                let body = Formula::Exists(vs.clone(), g.clone());
                self.aux(f, body, scope, pos)
            }
            Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
                let n = scope.len();
                scope.extend(vs.iter().cloned());
                let inner = self.go(g, positive, scope, pos);
                scope.truncate(n);
                if matches!(f, Formula::Forall(..)) {
                    Formula::Forall(vs.clone(), Box::new(inner))
                } else {
                    Formula::Exists(vs.clone(), Box::new(inner))
                }
            }
            Formula::Not(g) => Formula::Not(Box::new(self.go(g, !positive, scope, pos))),
            Formula::And(gs) => Formula::And(gs.iter().map(|g| self.go(g, positive, scope, pos)).collect()),
            Formula::Or(gs) => Formula::Or(gs.iter().map(|g| self.go(g, positive, scope, pos)).collect()),
            Formula::Imply(x, y) => Formula::Imply(
                Box::new(self.go(x, !positive, scope, pos)),
                Box::new(self.go(y, positive, scope, pos)),
            ),
            other => other.clone(),
        }
    }

    /// A new derived predicate over the variables of `scope` that `whole` reads, defined by
    /// `body` (itself compiled: a universal nested in it gets a predicate of its own); the
    /// atom that stands for it here.
    fn aux(&mut self, whole: &Formula, body: Formula, scope: &[TypedName], pos: Pos) -> Formula {
        let mut params: Vec<TypedName> = vec![];
        for v in scope.iter().rev() {
            if reads(whole, &v.name) && !params.iter().any(|x| x.name == v.name) {
                params.push(v.clone());
            }
        }
        params.reverse();
        self.next += 1;
        // A space: no PDDL name can be this one.
        let name = format!("for all #{}", self.next);
        let mut inner_scope = params.clone();
        let body = self.go(&body, true, &mut inner_scope, pos);
        self.made.push((
            PredicateDecl {
                name: name.clone(),
                params: params.clone(),
                pos,
            },
            Axiom {
                pred: name.clone(),
                params: params.clone(),
                body,
                stratum: 0,
                pos,
            },
        ));
        Formula::Atom(Atom {
            pred: name,
            args: params.iter().map(|v| Term::Var(v.name.clone())).collect(),
            pos,
        })
    }
}

/// Does `f` read the variable `v` free (not rebound by a quantifier inside)?
fn reads(f: &Formula, v: &str) -> bool {
    match f {
        Formula::True => false,
        Formula::Atom(a) => a.args.iter().any(|t| matches!(t, Term::Var(x) if x == v)),
        Formula::Eq(x, y, _) => [x, y].iter().any(|t| matches!(t, Term::Var(x) if x == v)),
        Formula::Not(g) => reads(g, v),
        Formula::Forall(vs, g) | Formula::Exists(vs, g) => !vs.iter().any(|x| x.name == v) && reads(g, v),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().any(|g| reads(g, v)),
        Formula::Imply(x, y) => reads(x, v) || reads(y, v),
    }
}
