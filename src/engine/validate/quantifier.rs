//! Quantified conditions, checked as a join: each conjunct is tested as soon as the variables
//! it reads are bound, so `(exists (?q ?m ?n) (and (activate ?p ?t) …))` looks at no `?q`
//! when `(activate ?p ?t)` is false, and a universal one is the negated existential of its
//! negated body. The order of the objects and the verdicts are those of plain enumeration.

use super::{Binding, Sim, State};
use crate::engine::pddl::ast::{Formula, Term, TypedName};
use std::rc::Rc;

/// A quantifier chain made ready for the join.
pub(super) struct Quantified<'a> {
    vars: Vec<&'a TypedName>,
    /// Conjuncts, each with "must be false" (the negated parts of a universal's body).
    conj: Vec<(&'a Formula, bool)>,
    /// Per conjunct: 1 + the index of the last of `vars` it reads (0: none).
    level: Vec<usize>,
    universal: bool,
}

impl<'a> Quantified<'a> {
    /// `f` is a `forall` or `exists`; nested quantifiers of the same kind join the chain.
    fn of(f: &'a Formula) -> Self {
        let universal = matches!(f, Formula::Forall(..));
        let mut vars: Vec<&'a TypedName> = vec![];
        let mut body = f;
        loop {
            match body {
                Formula::Forall(vs, g) if universal => {
                    vars.extend(vs);
                    body = g;
                }
                Formula::Exists(vs, g) if !universal => {
                    vars.extend(vs);
                    body = g;
                }
                _ => break,
            }
        }
        let mut conj = vec![];
        if universal {
            // ∀x. F  ≡  ¬∃x. ¬F, and ¬F is a conjunction when F is a disjunction or an
            // implication.
            match body {
                Formula::Or(ds) => ds.iter().for_each(|d| conj.push((d, true))),
                Formula::Imply(x, y) => {
                    and_parts(x, false, &mut conj);
                    conj.push((&**y, true));
                }
                Formula::Not(g) => and_parts(g, false, &mut conj),
                other => conj.push((other, true)),
            }
        } else {
            and_parts(body, false, &mut conj);
        }
        Quantified::new(vars, conj, universal)
    }

    fn new(vars: Vec<&'a TypedName>, conj: Vec<(&'a Formula, bool)>, universal: bool) -> Self {
        let level = conj
            .iter()
            .map(|(c, _)| {
                (0..vars.len())
                    .rev()
                    .find(|&i| reads(c, &vars[i].name))
                    .map_or(0, |i| i + 1)
            })
            .collect();
        Quantified {
            vars,
            conj,
            level,
            universal,
        }
    }

    /// A rule's body over its head's variables, for enumerating every binding that holds.
    pub(super) fn rule(params: &'a [TypedName], body: &'a Formula) -> Self {
        Quantified::exists(params.iter().collect(), body)
    }

    /// `body` under an existential over `vars`.
    pub(super) fn exists(vars: Vec<&'a TypedName>, body: &'a Formula) -> Self {
        let mut conj = vec![];
        and_parts(body, false, &mut conj);
        Quantified::new(vars, conj, false)
    }
}

fn and_parts<'a>(f: &'a Formula, negated: bool, out: &mut Vec<(&'a Formula, bool)>) {
    match f {
        Formula::And(gs) => gs.iter().for_each(|g| and_parts(g, negated, out)),
        other => out.push((other, negated)),
    }
}

/// Does `f` read the variable `v` (anywhere, even where an inner quantifier rebinds it:
/// testing later than needed is never wrong)?
fn reads(f: &Formula, v: &str) -> bool {
    let term = |t: &Term| matches!(t, Term::Var(x) if x == v);
    match f {
        Formula::True => false,
        Formula::Atom(a) => a.args.iter().any(term),
        Formula::Eq(x, y, _) => term(x) || term(y),
        Formula::Not(g) | Formula::Forall(_, g) | Formula::Exists(_, g) => reads(g, v),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().any(|g| reads(g, v)),
        Formula::Imply(x, y) => reads(x, v) || reads(y, v),
    }
}

impl<'a> Sim<'a> {
    /// The truth of a `forall` or `exists` formula.
    pub(super) fn quantified(&self, f: &'a Formula, s: &State, b: &mut Binding<'a>) -> bool {
        let key = f as *const Formula as usize;
        let q = self.quantifiers.borrow().get(&key).cloned();
        let q = q.unwrap_or_else(|| {
            let q = Rc::new(Quantified::of(f));
            self.quantifiers.borrow_mut().insert(key, q.clone());
            q
        });
        let found = self.join(&q, 0, s, b, &mut |_| true);
        found != q.universal
    }

    /// Binds `q`'s variables from the `i`-th on, testing each conjunct as soon as it can be,
    /// and calls `found` with every binding under which all hold; true once `found` asks to
    /// stop (or the budget ran out, when the answer is meaningless and `stopped` says so).
    pub(super) fn join(
        &self,
        q: &Quantified<'a>,
        i: usize,
        s: &State,
        b: &mut Binding<'a>,
        found: &mut dyn FnMut(&Binding<'a>) -> bool,
    ) -> bool {
        for (&(c, negated), &l) in q.conj.iter().zip(&q.level) {
            if l == i && self.holds(c, s, b) == negated {
                return false;
            }
        }
        if i == q.vars.len() {
            return found(b);
        }
        for &o in self.objects_of(&q.vars[i].ty).iter() {
            if !self.go_on() {
                return true;
            }
            b.push((&q.vars[i].name, o));
            let stop = self.join(q, i + 1, s, b, found);
            b.pop();
            if stop {
                return true;
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Binding, Sim, State};
    use crate::engine::budget::Budget;
    use crate::engine::generate::Rng;
    use crate::engine::pddl::ast::{Formula, Term, TypedName};
    use crate::engine::pddl::{Pos, parse_domain, parse_problem};

    const OBJECTS: [&str; 3] = ["a", "b", "c"];

    fn var(i: usize) -> String {
        format!("?v{i}")
    }

    /// A random formula over `p/1` and `q/2` whose free variables are among `?v0..?v{bound}`.
    fn formula(rng: &mut Rng, bound: usize, depth: usize) -> Formula {
        let term = |rng: &mut Rng| {
            if bound == 0 || rng.below(4) == 0 {
                Term::Const(OBJECTS[rng.below(3)].into())
            } else {
                Term::Var(var(rng.below(bound)))
            }
        };
        let atom = |rng: &mut Rng| {
            let (pred, n) = if rng.below(2) == 0 { ("p", 1) } else { ("q", 2) };
            Formula::Atom(crate::engine::pddl::ast::Atom {
                pred: pred.into(),
                args: (0..n).map(|_| term(rng)).collect(),
                pos: Pos::default(),
            })
        };
        if depth == 0 {
            return atom(rng);
        }
        let sub = |rng: &mut Rng, bound| Box::new(formula(rng, bound, depth - 1));
        match rng.below(8) {
            0 => atom(rng),
            1 => Formula::Not(sub(rng, bound)),
            2 => Formula::And((0..1 + rng.below(3)).map(|_| formula(rng, bound, depth - 1)).collect()),
            3 => Formula::Or((0..1 + rng.below(3)).map(|_| formula(rng, bound, depth - 1)).collect()),
            4 => Formula::Imply(sub(rng, bound), sub(rng, bound)),
            5 => Formula::Eq(term(rng), term(rng), Pos::default()),
            k => {
                let n = 1 + rng.below(2);
                let vs = (bound..bound + n)
                    .map(|i| TypedName {
                        name: var(i),
                        ty: vec!["object".into()],
                        pos: Pos::default(),
                        private_to: None,
                    })
                    .collect();
                if k == 6 {
                    Formula::Forall(vs, sub(rng, bound + n))
                } else {
                    Formula::Exists(vs, sub(rng, bound + n))
                }
            }
        }
    }

    /// The semantics, enumerated plainly.
    fn naive<'a>(sim: &Sim<'a>, f: &'a Formula, s: &State, b: &mut Binding<'a>) -> bool {
        match f {
            Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
                let universal = matches!(f, Formula::Forall(..));
                fn go<'a>(
                    sim: &Sim<'a>,
                    vs: &'a [TypedName],
                    g: &'a Formula,
                    s: &State,
                    b: &mut Binding<'a>,
                    u: bool,
                ) -> bool {
                    let Some((v, rest)) = vs.split_first() else {
                        return naive(sim, g, s, b);
                    };
                    for &o in sim.objects_of(&v.ty).iter() {
                        b.push((&v.name, o));
                        let r = go(sim, rest, g, s, b, u);
                        b.pop();
                        if r != u {
                            return r;
                        }
                    }
                    u
                }
                go(sim, vs, g, s, b, universal)
            }
            Formula::Not(g) => !naive(sim, g, s, b),
            Formula::And(gs) => gs.iter().all(|g| naive(sim, g, s, b)),
            Formula::Or(gs) => gs.iter().any(|g| naive(sim, g, s, b)),
            Formula::Imply(x, y) => !naive(sim, x, s, b) || naive(sim, y, s, b),
            other => sim.holds(other, s, b),
        }
    }

    /// Random quantified formulas in random situations: the join gives the plain verdict.
    #[test]
    fn the_join_agrees_with_plain_enumeration() {
        let d = parse_domain("(define (domain f) (:predicates (p ?x) (q ?x ?y)))").unwrap();
        let p = parse_problem(
            "(define (problem f) (:domain f) (:objects a b c) (:init) (:goal (and)))",
            &d,
        )
        .unwrap();
        let budget = Budget::unlimited();
        let sim = Sim::new(&d, &p, &budget);
        let mut rng = Rng::new(11);
        let formulas: Vec<Formula> = (0..400)
            .map(|_| {
                let vs = vec![TypedName {
                    name: var(0),
                    ty: vec!["object".into()],
                    pos: Pos::default(),
                    private_to: None,
                }];
                if rng.below(2) == 0 {
                    Formula::Forall(vs, Box::new(formula(&mut rng, 1, 3)))
                } else {
                    Formula::Exists(vs, Box::new(formula(&mut rng, 1, 3)))
                }
            })
            .collect();
        let ids: Vec<u32> = OBJECTS.iter().map(|o| sim.names.get(o)).collect();
        let (pp, qq) = (sim.names.get("p"), sim.names.get("q"));
        let (mut yes, mut no) = (0, 0);
        for f in &formulas {
            for _ in 0..4 {
                let mut s = State {
                    set: Default::default(),
                    scratch: Default::default(),
                };
                for &x in &ids {
                    if rng.below(2) == 0 {
                        s.set.insert([pp, x].into_iter().collect());
                    }
                    for &y in &ids {
                        if rng.below(3) == 0 {
                            s.set.insert([qq, x, y].into_iter().collect());
                        }
                    }
                }
                let want = naive(&sim, f, &s, &mut vec![]);
                assert_eq!(sim.holds(f, &s, &mut vec![]), want, "{f:?}");
                if want { yes += 1 } else { no += 1 }
            }
        }
        assert!(yes > 200 && no > 200, "{yes} true, {no} false");
    }
}
