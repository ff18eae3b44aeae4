//! Derived predicates (`:derived`, PDDL 2.2): reading the rules, checking them against the
//! domain and ordering them into strata.

use super::ast::{Atom, Axiom, Domain, Effect, Formula};
use super::convert::{Index, R, atom_of, check_formula, check_types, formula_vars_unique, list_of, typed_list};
use super::error::{PddlError, Pos};
use super::sexpr::SExpr;

/// `(:derived (PRED ?x - t …) BODY)`.
pub(super) fn axiom(s: &SExpr, items: &[SExpr]) -> R<Axiom> {
    let (Some(head), Some(body), None) = (items.get(1), items.get(2), items.get(3)) else {
        return Err(PddlError::syntax(
            s.pos(),
            "(:derived (PREDICATE ?x …) CONDITION) takes a head and one condition",
        ));
    };
    let h = list_of(head, "the derived predicate's head (PREDICATE ?x …)")?;
    let Some(name) = h.first() else {
        return Err(PddlError::syntax(head.pos(), "the derived predicate's head is empty"));
    };
    Ok(Axiom {
        pred: atom_of(name, "the derived predicate's name")?.to_string(),
        params: typed_list(&h[1..], true)?,
        body: super::convert::formula(body)?,
        stratum: 0,
        pos: s.pos(),
    })
}

/// Checks the rules (declared heads of the right arity, bound variables, derived predicates
/// never changed by an effect), takes the declared argument types where a head leaves them
/// out, and sorts the rules by stratum.
pub(super) fn check(d: &mut Domain) -> R<()> {
    if d.axioms.is_empty() {
        return Ok(());
    }
    for ax in &mut d.axioms {
        let Some(decl) = d.predicates.iter().find(|p| p.name == ax.pred) else {
            return Err(PddlError::invalid(
                ax.pos,
                format!("derived predicate '{}' is not declared in :predicates", ax.pred),
            ));
        };
        if decl.params.len() != ax.params.len() {
            return Err(PddlError::invalid(
                ax.pos,
                format!(
                    "derived predicate '{}' takes {} argument(s), its rule's head has {}",
                    ax.pred,
                    decl.params.len(),
                    ax.params.len()
                ),
            ));
        }
        for (v, p) in ax.params.iter_mut().zip(&decl.params) {
            if v.ty == ["object"] {
                v.ty = p.ty.clone();
            }
        }
    }
    let ix = Index::of(d);
    for ax in &d.axioms {
        super::convert::unique(ax.params.iter().map(|v| (v.name.as_str(), v.pos)), "parameter")?;
        check_types(d, &ax.params)?;
        formula_vars_unique(&ax.body)?;
        super::convert::check_formula_types(d, &ax.body)?;
        let mut scope: Vec<&str> = ax.params.iter().map(|p| p.name.as_str()).collect();
        check_formula(&ix, &ax.body, &mut scope, &format!("derived predicate '{}'", ax.pred))?;
    }
    for a in &d.actions {
        if let Some(at) = changed_derived(&a.effect, d) {
            return Err(PddlError::invalid(
                at.pos,
                format!(
                    "in {}: '{}' is a derived predicate; its rules decide it, an effect cannot change it",
                    a.name, at.pred
                ),
            ));
        }
    }
    stratify(d)
}

fn changed_derived<'a>(e: &'a Effect, d: &Domain) -> Option<&'a Atom> {
    match e {
        Effect::And(es) => es.iter().find_map(|x| changed_derived(x, d)),
        Effect::Add(a) | Effect::Del(a) => d.is_derived(&a.pred).then_some(a),
        Effect::Forall(_, x) | Effect::When(_, x) => changed_derived(x, d),
        Effect::Cost(_) => None,
    }
}

/// Every atom of `f` with its polarity (true: under an odd number of negations).
fn polarity<'a>(f: &'a Formula, neg: bool, out: &mut Vec<(&'a Atom, bool)>) {
    match f {
        Formula::True | Formula::Eq(..) => {}
        Formula::Atom(a) => out.push((a, neg)),
        Formula::Not(g) => polarity(g, !neg, out),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().for_each(|g| polarity(g, neg, out)),
        Formula::Imply(x, y) => {
            polarity(x, !neg, out);
            polarity(y, neg, out);
        }
        Formula::Forall(_, g) | Formula::Exists(_, g) => polarity(g, neg, out),
    }
}

/// Strata: a head is at least as high as each derived predicate its body reads, and higher
/// than each it reads negated. A rise past the number of derived predicates means a cycle
/// through a negation, which has no meaning, so the domain is refused at that rule.
pub fn stratify(d: &mut Domain) -> R<()> {
    let mut heads: Vec<&str> = d.axioms.iter().map(|a| a.pred.as_str()).collect();
    heads.sort_unstable();
    heads.dedup();
    let of = |p: &str| heads.binary_search(&p).ok();
    let mut deps: Vec<(usize, usize, bool, Pos, &str)> = vec![];
    for ax in &d.axioms {
        let h = of(&ax.pred).unwrap_or(0);
        let mut atoms = vec![];
        polarity(&ax.body, false, &mut atoms);
        for (at, neg) in atoms {
            if let Some(q) = of(&at.pred) {
                deps.push((h, q, neg, at.pos, &ax.pred));
            }
        }
    }
    let mut stratum = vec![0u32; heads.len()];
    loop {
        let mut changed = false;
        for &(h, q, neg, pos, name) in &deps {
            let want = stratum[q] + u32::from(neg);
            if stratum[h] < want {
                if want as usize > heads.len() {
                    return Err(PddlError::invalid(
                        pos,
                        format!("derived predicates are not stratified: '{name}' depends on itself through a negation"),
                    ));
                }
                stratum[h] = want;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let strata: Vec<u32> = d.axioms.iter().map(|a| stratum[of(&a.pred).unwrap_or(0)]).collect();
    for (ax, s) in d.axioms.iter_mut().zip(strata) {
        ax.stratum = s;
    }
    d.axioms.sort_by_key(|a| a.stratum);
    Ok(())
}
