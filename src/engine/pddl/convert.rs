//! Typed converter: s-expressions → [`Domain`] / [`Problem`], refusing what is not supported
//! with the requirement's name and its line:column.

use super::ast::*;
use super::error::{PddlError, Pos};
use super::sexpr::SExpr;

pub(super) type R<T> = Result<T, PddlError>;

const SUPPORTED_REQUIREMENTS: &[&str] = &[
    ":strips",
    ":typing",
    ":negative-preconditions",
    ":equality",
    ":disjunctive-preconditions",
    ":existential-preconditions",
    ":universal-preconditions",
    ":quantified-preconditions",
    ":conditional-effects",
    ":adl",
    ":action-costs",
    ":multi-agent",
    ":unfactored-privacy",
    ":factored-privacy",
    ":constraints",
    ":derived-predicates",
];

const REFUSED_REQUIREMENTS: &[(&str, &str)] = &[
    (":durative-actions", "durative actions (temporal planning)"),
    (":duration-inequalities", "duration inequalities (temporal planning)"),
    (":continuous-effects", "continuous effects"),
    (
        ":numeric-fluents",
        "numeric fluents (only total-cost action costs are read)",
    ),
    (":fluents", "numeric fluents (only total-cost action costs are read)"),
    (":object-fluents", "object fluents"),
    (":timed-initial-literals", "timed initial literals"),
    (":preferences", "preferences"),
];

pub(super) fn atom_of<'a>(e: &'a SExpr, what: &str) -> R<&'a str> {
    e.atom()
        .ok_or_else(|| PddlError::syntax(e.pos(), format!("expected {what}, found a list")))
}

pub(super) fn list_of<'a>(e: &'a SExpr, what: &str) -> R<&'a [SExpr]> {
    e.list().ok_or_else(|| {
        PddlError::syntax(
            e.pos(),
            format!("expected {what} in parentheses, found '{}'", e.atom().unwrap_or("")),
        )
    })
}

/// A section `(:keyword body…)` of a domain or problem (`what`): its keyword ("" when it has
/// none), its items and its body (the items after the keyword).
type Section<'a> = (&'a str, &'a [SExpr], &'a [SExpr]);
fn section<'a>(e: &'a SExpr, what: &str) -> R<Section<'a>> {
    let items = list_of(e, what)?;
    let head = items
        .first()
        .map(|h| atom_of(h, "a section keyword"))
        .transpose()?
        .unwrap_or("");
    Ok((head, items, &items[1.min(items.len())..]))
}

/// `(define (domain NAME) …)` or `(define (problem NAME) …)`: returns the name and sections.
fn define<'a>(e: &'a SExpr, kind: &str) -> R<(String, &'a [SExpr])> {
    let items = list_of(e, "(define …)")?;
    if items.first().and_then(SExpr::atom) != Some("define") {
        return Err(PddlError::syntax(e.pos(), "expected (define …)"));
    }
    let header = items
        .get(1)
        .ok_or_else(|| PddlError::syntax(e.pos(), format!("expected ({kind} NAME) after define")))?;
    let h = list_of(header, &format!("({kind} NAME)"))?;
    if h.first().and_then(SExpr::atom) != Some(kind) || h.len() != 2 {
        return Err(PddlError::syntax(header.pos(), format!("expected ({kind} NAME)")));
    }
    Ok((atom_of(&h[1], "a name")?.to_string(), &items[2..]))
}

/// The single expression a file must hold.
fn single<'a>(exprs: &'a [SExpr], kind: &str) -> R<&'a SExpr> {
    match exprs {
        [e] => Ok(e),
        [] => Err(PddlError::syntax(
            if kind == "problem" {
                Pos::at(1, 1).in_problem()
            } else {
                Pos::at(1, 1)
            },
            format!("empty file: expected (define ({kind} …) …)"),
        )),
        [_, second, ..] => Err(PddlError::syntax(
            second.pos(),
            "unexpected text after the (define …) expression",
        )),
    }
}

fn type_ref(e: &SExpr) -> R<TypeRef> {
    match e {
        SExpr::Atom(a, _) => Ok(vec![a.clone()]),
        SExpr::List(items, pos) => {
            if items.first().and_then(SExpr::atom) != Some("either") || items.len() < 2 {
                return Err(PddlError::syntax(*pos, "expected a type name or (either T1 T2 …)"));
            }
            items[1..]
                .iter()
                .map(|t| atom_of(t, "a type name").map(str::to_string))
                .collect()
        }
    }
}

/// `a b - t c - (either u v) d`, with MA-PDDL `(:private AGENT …)` groups allowed inside.
pub(super) fn typed_list(items: &[SExpr], vars: bool) -> R<Vec<TypedName>> {
    let mut out = Vec::new();
    typed_list_into(items, vars, None, &mut out)?;
    Ok(out)
}

fn typed_list_into(items: &[SExpr], vars: bool, private_to: Option<&str>, out: &mut Vec<TypedName>) -> R<()> {
    let mut pending: Vec<(String, Pos)> = Vec::new();
    let mut i = 0;
    while i < items.len() {
        let it = &items[i];
        if it.head() == Some(":private") {
            let l = it.list().unwrap_or_default();
            let owner = l
                .get(1)
                .ok_or_else(|| PddlError::syntax(it.pos(), "(:private …) needs the agent it belongs to"))?;
            let (owner, rest) = match owner {
                SExpr::Atom(a, _) => (a.clone(), &l[2..]),
                // MA-PDDL domains write (:private ?agent - type …): the owner is a typed variable.
                SExpr::List(..) => return Err(PddlError::syntax(owner.pos(), "expected the agent's name")),
            };
            let (owner, rest) = if owner.starts_with('?') && rest.len() >= 2 && rest[0].atom() == Some("-") {
                (owner, &rest[2..])
            } else {
                (owner, rest)
            };
            flush(&mut pending, vec!["object".into()], private_to, out);
            typed_list_into(rest, vars, Some(&owner), out)?;
            i += 1;
            continue;
        }
        match it {
            SExpr::Atom(a, pos) if a == "-" => {
                let t = items
                    .get(i + 1)
                    .ok_or_else(|| PddlError::syntax(*pos, "'-' must be followed by a type"))?;
                if pending.is_empty() {
                    return Err(PddlError::syntax(*pos, "'-' with no names before it"));
                }
                flush(&mut pending, type_ref(t)?, private_to, out);
                i += 2;
            }
            SExpr::Atom(a, pos) => {
                if vars && !a.starts_with('?') {
                    return Err(PddlError::syntax(
                        *pos,
                        format!("expected a variable (?name), found '{a}'"),
                    ));
                }
                if !vars && a.starts_with('?') {
                    return Err(PddlError::syntax(
                        *pos,
                        format!("expected a name, found the variable '{a}'"),
                    ));
                }
                pending.push((a.clone(), *pos));
                i += 1;
            }
            SExpr::List(_, pos) => {
                return Err(PddlError::syntax(*pos, "expected a name, found a list"));
            }
        }
    }
    flush(&mut pending, vec!["object".into()], private_to, out);
    Ok(())
}

fn flush(pending: &mut Vec<(String, Pos)>, ty: TypeRef, private_to: Option<&str>, out: &mut Vec<TypedName>) {
    for (name, pos) in pending.drain(..) {
        out.push(TypedName {
            name,
            ty: ty.clone(),
            pos,
            private_to: private_to.map(str::to_string),
        });
    }
}

fn term(e: &SExpr) -> R<Term> {
    let a = atom_of(e, "a variable or an object name")?;
    Ok(if a.starts_with('?') {
        Term::Var(a.to_string())
    } else {
        Term::Const(a.to_string())
    })
}

fn atom(items: &[SExpr], pos: Pos) -> R<Atom> {
    let pred = atom_of(&items[0], "a predicate name")?.to_string();
    let args = items[1..].iter().map(term).collect::<R<_>>()?;
    Ok(Atom { pred, args, pos })
}

fn numeric_refusal(pos: Pos, what: &str) -> PddlError {
    PddlError::unsupported(
        pos,
        format!(
            "{what}: numeric fluents (requirement :numeric-fluents) are not supported; only action costs are read ((increase (total-cost) N) or (increase (total-cost) (FUNCTION …)) with the function's values in :init)"
        ),
    )
}

pub(super) fn formula(e: &SExpr) -> R<Formula> {
    let items = list_of(e, "a condition")?;
    let pos = e.pos();
    let Some(head) = items.first() else {
        return Ok(Formula::True);
    };
    let h = atom_of(head, "a connective or predicate name")?;
    let arity = |n: usize| -> R<()> {
        if items.len() != n + 1 {
            Err(PddlError::syntax(
                pos,
                format!("({h} …) takes {n} argument(s), found {}", items.len() - 1),
            ))
        } else {
            Ok(())
        }
    };
    Ok(match h {
        "and" => Formula::And(items[1..].iter().map(formula).collect::<R<_>>()?),
        "or" => Formula::Or(items[1..].iter().map(formula).collect::<R<_>>()?),
        "not" => {
            arity(1)?;
            Formula::Not(Box::new(formula(&items[1])?))
        }
        "imply" | "implies" => {
            arity(2)?;
            Formula::Imply(Box::new(formula(&items[1])?), Box::new(formula(&items[2])?))
        }
        "forall" | "exists" => {
            arity(2)?;
            let vars = typed_list(list_of(&items[1], "the quantified variables")?, true)?;
            let body = Box::new(formula(&items[2])?);
            if h == "forall" {
                Formula::Forall(vars, body)
            } else {
                Formula::Exists(vars, body)
            }
        }
        "=" => {
            arity(2)?;
            if items[1].list().is_some() || items[2].list().is_some() {
                return Err(numeric_refusal(pos, "numeric comparison"));
            }
            Formula::Eq(term(&items[1])?, term(&items[2])?, pos)
        }
        "<" | ">" | "<=" | ">=" => return Err(numeric_refusal(pos, "numeric comparison")),
        "at" | "over" if matches!(items.get(1).and_then(SExpr::atom), Some("start" | "end" | "all")) => {
            return Err(PddlError::unsupported(
                pos,
                format!("timed condition ({h} …) (requirement :durative-actions) is not supported"),
            ));
        }
        "always" | "sometime" | "at-most-once" | "sometime-after" | "sometime-before" | "within" | "preference" => {
            return Err(PddlError::unsupported(
                pos,
                format!(
                    "'{h}' (requirement :constraints/:preferences or :durative-actions) is not supported in conditions"
                ),
            ));
        }
        _ => Formula::Atom(atom(items, pos)?),
    })
}

fn effect(e: &SExpr) -> R<Effect> {
    let items = list_of(e, "an effect")?;
    let pos = e.pos();
    let Some(head) = items.first() else {
        return Ok(Effect::And(vec![]));
    };
    let h = atom_of(head, "an effect")?;
    Ok(match h {
        "and" => Effect::And(items[1..].iter().map(effect).collect::<R<_>>()?),
        "not" => {
            if items.len() != 2 {
                return Err(PddlError::syntax(pos, "(not …) takes one atom"));
            }
            let inner = list_of(&items[1], "an atom")?;
            if inner.is_empty() {
                return Err(PddlError::syntax(items[1].pos(), "empty atom"));
            }
            Effect::Del(atom(inner, items[1].pos())?)
        }
        "forall" => {
            if items.len() != 3 {
                return Err(PddlError::syntax(pos, "(forall (VARS) EFFECT)"));
            }
            let vars = typed_list(list_of(&items[1], "the quantified variables")?, true)?;
            Effect::Forall(vars, Box::new(effect(&items[2])?))
        }
        "when" => {
            if items.len() != 3 {
                return Err(PddlError::syntax(pos, "(when CONDITION EFFECT)"));
            }
            Effect::When(formula(&items[1])?, Box::new(effect(&items[2])?))
        }
        "increase" | "decrease" | "assign" | "scale-up" | "scale-down" => {
            let is_total_cost = items.get(1).and_then(SExpr::head) == Some("total-cost");
            if h == "increase" && is_total_cost && items.len() == 3 {
                Effect::Cost(cost_expr(&items[2])?)
            } else {
                return Err(numeric_refusal(pos, &format!("numeric effect ({h} …)")));
            }
        }
        "at" if matches!(items.get(1).and_then(SExpr::atom), Some("start" | "end")) => {
            return Err(PddlError::unsupported(
                pos,
                "timed effects (requirement :durative-actions) are not supported",
            ));
        }
        _ => Effect::Add(atom(items, pos)?),
    })
}

/// The amount of `(increase (total-cost) X)`: a non-negative integer, or `(FUNCTION ARGS…)`.
fn cost_expr(e: &SExpr) -> R<CostExpr> {
    match e {
        SExpr::Atom(a, pos) => Ok(CostExpr::Number(cost_number(a, *pos)?, *pos)),
        SExpr::List(items, pos) => {
            let Some(name) = items.first().and_then(SExpr::atom) else {
                return Err(PddlError::syntax(*pos, "a cost: a number or (FUNCTION ARGS…)"));
            };
            if name == "total-cost" {
                return Err(numeric_refusal(*pos, "a cost that reads (total-cost)"));
            }
            if matches!(name, "+" | "-" | "*" | "/") {
                return Err(numeric_refusal(*pos, &format!("cost arithmetic ({name} …)")));
            }
            let args = items[1..].iter().map(term).collect::<R<_>>()?;
            Ok(CostExpr::Function {
                name: name.to_string(),
                args,
                pos: *pos,
            })
        }
    }
}

/// Action costs are non-negative integers (as in every IPC domain, and Fast Downward).
fn cost_number(text: &str, pos: Pos) -> R<u64> {
    let bad = || {
        PddlError::invalid(
            pos,
            format!("a cost must be a non-negative integer (at most {MAX_COST}), found '{text}'"),
        )
    };
    let v: f64 = text.parse().map_err(|_| bad())?;
    if !(0.0..=MAX_COST as f64).contains(&v) || v.fract() != 0.0 {
        return Err(bad());
    }
    Ok(v as u64)
}

/// The largest action cost read: sums of a plan's costs stay far from overflow.
pub const MAX_COST: u64 = 1 << 32;

/// `(:functions (total-cost) - number (road-length ?a ?b - loc) - number …)`.
fn functions(body: &[SExpr]) -> R<Vec<FunctionDecl>> {
    let mut out = vec![];
    let mut i = 0;
    while i < body.len() {
        match &body[i] {
            SExpr::List(l, pos) => {
                let name = l
                    .first()
                    .ok_or_else(|| PddlError::syntax(*pos, "(FUNCTION ?PARAM … ) needs a name"))
                    .and_then(|n| atom_of(n, "a function name"))?;
                if name != "total-cost" {
                    out.push(FunctionDecl {
                        name: name.to_string(),
                        params: typed_list(&l[1..], true)?,
                        pos: *pos,
                    });
                }
                i += 1;
            }
            SExpr::Atom(a, pos) if a == "-" => {
                match body.get(i + 1).and_then(SExpr::atom) {
                    Some("number") => {}
                    Some(t) => {
                        return Err(PddlError::unsupported(
                            *pos,
                            format!("functions of type '{t}' (object fluents)"),
                        ));
                    }
                    None => return Err(PddlError::syntax(*pos, "'-' needs a type after it")),
                }
                i += 2;
            }
            SExpr::Atom(a, pos) => {
                return Err(PddlError::syntax(
                    *pos,
                    format!("'{a}' in :functions: expected (FUNCTION ?PARAM …)"),
                ));
            }
        }
    }
    Ok(out)
}

fn check_requirements(items: &[SExpr]) -> R<Vec<String>> {
    let mut out = Vec::new();
    for r in items {
        let name = atom_of(r, "a requirement")?;
        if let Some((_, why)) = REFUSED_REQUIREMENTS.iter().find(|(n, _)| *n == name) {
            return Err(PddlError::unsupported(
                r.pos(),
                format!("requirement {name} ({why}) is not supported"),
            ));
        }
        if !SUPPORTED_REQUIREMENTS.contains(&name) {
            return Err(PddlError::unsupported(r.pos(), format!("unknown requirement {name}")));
        }
        out.push(name.to_string());
    }
    Ok(out)
}

/// Parses a domain file's expressions.
pub fn domain(exprs: &[SExpr]) -> R<Domain> {
    let top = single(exprs, "domain")?;
    let (name, sections) = define(top, "domain")?;
    let mut d = Domain {
        name,
        requirements: vec![],
        types: vec![],
        constants: vec![],
        predicates: vec![],
        functions: vec![],
        actions: vec![],
        axioms: vec![],
        pos: top.pos(),
    };
    for s in sections {
        let (head, items, body) = section(s, "a domain section")?;
        match head {
            ":requirements" => d.requirements = check_requirements(body)?,
            ":types" => {
                for t in typed_list(body, false)? {
                    d.types.push(TypeDecl {
                        name: t.name,
                        parents: t.ty,
                        pos: t.pos,
                    });
                }
            }
            ":constants" => d.constants.extend(typed_list(body, false)?),
            ":predicates" => {
                for p in body {
                    predicates_into(p, &mut d.predicates)?;
                }
            }
            ":functions" => d.functions.extend(functions(body)?),
            ":action" => d.actions.push(action(s, items)?),
            ":durative-action" => {
                return Err(PddlError::unsupported(
                    s.pos(),
                    "durative actions (requirement :durative-actions) are not supported",
                ));
            }
            ":derived" => d.axioms.push(super::derived::axiom(s, items)?),
            ":constraints" => {
                return Err(PddlError::unsupported(
                    s.pos(),
                    "domain-level :constraints are not supported (capability constraints belong in the problem)",
                ));
            }
            other => {
                return Err(PddlError::syntax(s.pos(), format!("unknown domain section '{other}'")));
            }
        }
    }
    check_domain(&d)?;
    super::derived::check(&mut d)?;
    Ok(d)
}

fn predicates_into(p: &SExpr, out: &mut Vec<PredicateDecl>) -> R<()> {
    let l = list_of(p, "a predicate declaration")?;
    if p.head() == Some(":private") {
        // (:private ?agent - type (pred …) …): the predicates are private to each agent.
        for inner in l[1..].iter().filter(|e| e.list().is_some()) {
            predicates_into(inner, out)?;
        }
        return Ok(());
    }
    if l.is_empty() {
        return Err(PddlError::syntax(p.pos(), "empty predicate declaration"));
    }
    out.push(PredicateDecl {
        name: atom_of(&l[0], "a predicate name")?.to_string(),
        params: typed_list(&l[1..], true)?,
        pos: p.pos(),
    });
    Ok(())
}

fn action(s: &SExpr, items: &[SExpr]) -> R<ActionSchema> {
    let name = items
        .get(1)
        .ok_or_else(|| PddlError::syntax(s.pos(), "(:action NAME …) needs a name"))
        .and_then(|n| atom_of(n, "the action's name"))?
        .to_string();
    let mut params = vec![];
    let mut agent = vec![];
    let mut precondition = Formula::True;
    let mut eff = Effect::And(vec![]);
    let mut i = 2;
    while i < items.len() {
        let key = atom_of(&items[i], "an action keyword (:parameters, :precondition, :effect)")?;
        match key {
            ":agent" => {
                // ":agent ?a - t" (three atoms) or ":agent (?a - t)".
                if let Some(l) = items.get(i + 1).and_then(SExpr::list) {
                    agent = typed_list(l, true)?;
                    i += 2;
                } else {
                    let end = (i + 4).min(items.len());
                    agent = typed_list(&items[i + 1..end], true)?;
                    i = end;
                }
                if agent.len() != 1 {
                    return Err(PddlError::syntax(items[i - 1].pos(), ":agent takes one typed variable"));
                }
                continue;
            }
            ":parameters" | ":precondition" | ":effect" => {
                let v = items
                    .get(i + 1)
                    .ok_or_else(|| PddlError::syntax(items[i].pos(), format!("{key} needs a value")))?;
                match key {
                    ":parameters" => params = typed_list(list_of(v, "the parameter list")?, true)?,
                    ":precondition" => precondition = formula(v)?,
                    _ => eff = effect(v)?,
                }
                i += 2;
            }
            other => {
                return Err(PddlError::syntax(
                    items[i].pos(),
                    format!("unknown action keyword '{other}'"),
                ));
            }
        }
    }
    let agent_param = (!agent.is_empty()).then_some(0);
    agent.extend(params);
    Ok(ActionSchema {
        name,
        params: agent,
        agent_param,
        precondition,
        effect: eff,
        pos: s.pos(),
    })
}

/// Checks that every atom names a declared predicate with the right arity and every variable
/// is bound, so that grounding never meets an unknown name.
fn check_domain(d: &Domain) -> R<()> {
    // A type may be listed again with another parent (IPC storage: `area - object` and
    // `area crate - surface`): its parents are all of them, so types are not checked here.
    unique(d.predicates.iter().map(|p| (p.name.as_str(), p.pos)), "predicate")?;
    unique(d.actions.iter().map(|a| (a.name.as_str(), a.pos)), "action")?;
    one_type_each(&d.constants, "constant")?;
    for p in &d.predicates {
        unique(p.params.iter().map(|v| (v.name.as_str(), v.pos)), "parameter")?;
    }
    for a in &d.actions {
        unique(a.params.iter().map(|v| (v.name.as_str(), v.pos)), "parameter")?;
        formula_vars_unique(&a.precondition)?;
        effect_vars_unique(&a.effect)?;
    }
    for p in &d.predicates {
        check_types(d, &p.params)?;
    }
    check_types(d, &d.constants)?;
    for a in &d.actions {
        check_types(d, &a.params)?;
        check_formula_types(d, &a.precondition)?;
        check_effect_types(d, &a.effect)?;
    }
    let ix = Index::of(d);
    for a in &d.actions {
        let mut scope: Vec<&str> = a.params.iter().map(|p| p.name.as_str()).collect();
        scope_fits(&scope, &a.params)?;
        check_formula(&ix, &a.precondition, &mut scope, &a.name)?;
        check_effect(&ix, &a.effect, &mut scope, &a.name)?;
    }
    Ok(())
}

/// Most variables in scope at one place (an action's parameters and the quantifiers around
/// it): the validator and grounding recurse once per variable, so this, with the reader's
/// depth limit, bounds their stacks. Real domains use fewer than 20.
pub const MAX_VARIABLES: usize = 256;

/// Refuses a scope grown past [`MAX_VARIABLES`] at the first variable too many.
fn scope_fits(scope: &[&str], vs: &[TypedName]) -> R<()> {
    if scope.len() > MAX_VARIABLES {
        let k = vs.len().saturating_sub(scope.len() - MAX_VARIABLES);
        let pos = vs.get(k).or(vs.last()).map_or(Pos::default(), |v| v.pos);
        return Err(PddlError::invalid(
            pos,
            format!("more than {MAX_VARIABLES} variables in scope here"),
        ));
    }
    Ok(())
}

/// The domain's predicates and constants by name: checks look names up, never scan.
pub(super) struct Index<'a> {
    preds: std::collections::HashMap<&'a str, &'a PredicateDecl>,
    functions: std::collections::HashMap<&'a str, &'a FunctionDecl>,
    consts: std::collections::HashSet<&'a str>,
}

impl<'a> Index<'a> {
    pub(super) fn of(d: &'a Domain) -> Self {
        Index {
            preds: d.predicates.iter().map(|p| (p.name.as_str(), p)).collect(),
            functions: d.functions.iter().map(|f| (f.name.as_str(), f)).collect(),
            consts: d.constants.iter().map(|c| c.name.as_str()).collect(),
        }
    }
}

/// A cost under `forall` or `when` is refused: a ground action's cost is one number.
fn no_cost_inside(e: &Effect) -> R<()> {
    match e {
        Effect::And(es) => es.iter().try_for_each(no_cost_inside),
        Effect::Forall(_, x) | Effect::When(_, x) => no_cost_inside(x),
        Effect::Add(_) | Effect::Del(_) => Ok(()),
        Effect::Cost(c) => {
            let pos = match c {
                CostExpr::Number(_, pos) | CostExpr::Function { pos, .. } => *pos,
            };
            Err(PddlError::unsupported(pos, "an action cost under forall or when"))
        }
    }
}

/// Each name declared once: a second declaration is refused at its place.
pub(super) fn unique<'a>(names: impl Iterator<Item = (&'a str, Pos)>, what: &str) -> R<()> {
    let mut seen: std::collections::HashMap<&str, Pos> = Default::default();
    for (n, pos) in names {
        if let Some(first) = seen.insert(n, pos) {
            return Err(PddlError::invalid(
                pos,
                format!("{what} '{n}' is declared twice (first at {first})"),
            ));
        }
    }
    Ok(())
}

/// Objects and constants may be listed again (MA-PDDL repeats them in private blocks), but
/// always with the same type.
fn one_type_each<'a>(names: impl IntoIterator<Item = &'a TypedName>, what: &str) -> R<()> {
    let mut seen: std::collections::HashMap<&str, &TypedName> = Default::default();
    for n in names {
        match seen.get(n.name.as_str()) {
            Some(first) if first.ty != n.ty && first.ty != ["object"] && n.ty != ["object"] => {
                return Err(PddlError::invalid(
                    n.pos,
                    format!(
                        "{what} '{}' is declared with type {} here and with type {} at {}",
                        n.name,
                        n.ty.join("|"),
                        first.ty.join("|"),
                        first.pos
                    ),
                ));
            }
            Some(_) => {}
            None => {
                seen.insert(&n.name, n);
            }
        }
    }
    Ok(())
}

pub(super) fn formula_vars_unique(f: &Formula) -> R<()> {
    match f {
        Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
            unique(vs.iter().map(|v| (v.name.as_str(), v.pos)), "variable")?;
            formula_vars_unique(g)
        }
        Formula::Not(g) => formula_vars_unique(g),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().try_for_each(formula_vars_unique),
        Formula::Imply(a, b) => {
            formula_vars_unique(a)?;
            formula_vars_unique(b)
        }
        Formula::True | Formula::Atom(_) | Formula::Eq(..) => Ok(()),
    }
}

fn effect_vars_unique(e: &Effect) -> R<()> {
    match e {
        Effect::And(es) => es.iter().try_for_each(effect_vars_unique),
        Effect::Forall(vs, x) => {
            unique(vs.iter().map(|v| (v.name.as_str(), v.pos)), "variable")?;
            effect_vars_unique(x)
        }
        Effect::When(c, x) => {
            formula_vars_unique(c)?;
            effect_vars_unique(x)
        }
        Effect::Add(_) | Effect::Del(_) | Effect::Cost(_) => Ok(()),
    }
}

/// Every type named must be declared (as a type or a parent) or be `object`.
pub(super) fn check_types(d: &Domain, names: &[TypedName]) -> R<()> {
    for n in names {
        for t in &n.ty {
            let declared = t == "object" || d.types.iter().any(|x| &x.name == t || x.parents.contains(t));
            if !declared {
                return Err(PddlError::invalid(
                    n.pos,
                    format!("'{}' has undeclared type '{t}'", n.name),
                ));
            }
        }
    }
    Ok(())
}

pub(super) fn check_formula_types(d: &Domain, f: &Formula) -> R<()> {
    match f {
        Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
            check_types(d, vs)?;
            check_formula_types(d, g)
        }
        Formula::Not(g) => check_formula_types(d, g),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().try_for_each(|g| check_formula_types(d, g)),
        Formula::Imply(a, b) => {
            check_formula_types(d, a)?;
            check_formula_types(d, b)
        }
        Formula::True | Formula::Atom(_) | Formula::Eq(..) => Ok(()),
    }
}

fn check_effect_types(d: &Domain, e: &Effect) -> R<()> {
    match e {
        Effect::And(es) => es.iter().try_for_each(|x| check_effect_types(d, x)),
        Effect::Forall(vs, x) => {
            check_types(d, vs)?;
            check_effect_types(d, x)
        }
        Effect::When(c, x) => {
            check_formula_types(d, c)?;
            check_effect_types(d, x)
        }
        Effect::Add(_) | Effect::Del(_) | Effect::Cost(_) => Ok(()),
    }
}

fn arity_error(pos: Pos, ctx: &str, pred: &str, want: usize, got: usize) -> PddlError {
    PddlError::invalid(pos, format!("{ctx}'{pred}' takes {want} argument(s), found {got}"))
}

fn check_atom(d: &Index, at: &Atom, scope: &[&str], ctx: &str) -> R<()> {
    let Some(p) = d.preds.get(at.pred.as_str()) else {
        return Err(PddlError::invalid(
            at.pos,
            format!("in {ctx}: unknown predicate '{}'", at.pred),
        ));
    };
    if p.params.len() != at.args.len() {
        return Err(arity_error(
            at.pos,
            &format!("in {ctx}: "),
            &at.pred,
            p.params.len(),
            at.args.len(),
        ));
    }
    check_terms(d, at.args.iter(), scope, at.pos, ctx)
}

fn check_terms<'a>(d: &Index, terms: impl Iterator<Item = &'a Term>, scope: &[&str], pos: Pos, ctx: &str) -> R<()> {
    for t in terms {
        match t {
            Term::Var(v) if !scope.contains(&v.as_str()) => {
                return Err(PddlError::invalid(pos, format!("in {ctx}: unbound variable '{v}'")));
            }
            Term::Const(c) if !d.consts.contains(c.as_str()) && !ctx.starts_with("problem") => {
                return Err(PddlError::invalid(pos, format!("in {ctx}: unknown constant '{c}'")));
            }
            _ => {}
        }
    }
    Ok(())
}

pub(super) fn check_formula<'a>(d: &Index, f: &'a Formula, scope: &mut Vec<&'a str>, ctx: &str) -> R<()> {
    each_leaf(f, scope, &mut |leaf, scope| match leaf {
        Formula::Atom(a) => check_atom(d, a, scope, ctx),
        Formula::Eq(x, y, pos) => check_terms(d, [x, y].into_iter(), scope, *pos, ctx),
        _ => Ok(()),
    })
}

/// Calls `leaf` on each atom and equality of `f` with the variables in scope there (those of
/// `scope`, then of each quantifier around it, which must not shadow one another).
fn each_leaf<'a>(
    f: &'a Formula,
    scope: &mut Vec<&'a str>,
    leaf: &mut dyn FnMut(&'a Formula, &[&'a str]) -> R<()>,
) -> R<()> {
    match f {
        Formula::True => Ok(()),
        Formula::Atom(_) | Formula::Eq(..) => leaf(f, scope),
        Formula::Not(g) => each_leaf(g, scope, leaf),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().try_for_each(|g| each_leaf(g, scope, leaf)),
        Formula::Imply(a, b) => {
            each_leaf(a, scope, leaf)?;
            each_leaf(b, scope, leaf)
        }
        Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
            let n = scope.len();
            scope.extend(vs.iter().map(|v| v.name.as_str()));
            scope_fits(scope, vs)?;
            let r = each_leaf(g, scope, leaf);
            scope.truncate(n);
            r
        }
    }
}

fn check_effect<'a>(d: &Index, e: &'a Effect, scope: &mut Vec<&'a str>, ctx: &str) -> R<()> {
    match e {
        Effect::And(es) => es.iter().try_for_each(|g| check_effect(d, g, scope, ctx)),
        Effect::Add(a) | Effect::Del(a) => check_atom(d, a, scope, ctx),
        Effect::Forall(vs, g) => {
            no_cost_inside(g)?;
            let n = scope.len();
            scope.extend(vs.iter().map(|v| v.name.as_str()));
            scope_fits(scope, vs)?;
            let r = check_effect(d, g, scope, ctx);
            scope.truncate(n);
            r
        }
        Effect::When(c, g) => {
            no_cost_inside(g)?;
            check_formula(d, c, scope, ctx)?;
            check_effect(d, g, scope, ctx)
        }
        Effect::Cost(CostExpr::Number(..)) => Ok(()),
        Effect::Cost(CostExpr::Function { name, args, pos }) => {
            let Some(f) = d.functions.get(name.as_str()) else {
                return Err(PddlError::invalid(
                    *pos,
                    format!("in {ctx}: unknown function '{name}' (declare it in :functions)"),
                ));
            };
            if f.params.len() != args.len() {
                return Err(arity_error(
                    *pos,
                    &format!("in {ctx}: "),
                    name,
                    f.params.len(),
                    args.len(),
                ));
            }
            check_terms(d, args.iter(), scope, *pos, ctx)
        }
    }
}

/// Parses a problem file's expressions against its domain.
pub fn problem(exprs: &[SExpr], d: &Domain) -> R<Problem> {
    let top = single(exprs, "problem")?;
    let (name, sections) = define(top, "problem")?;
    let mut p = Problem {
        name,
        domain: String::new(),
        objects: vec![],
        init: vec![],
        goal: Formula::True,
        capabilities: vec![],
        function_values: vec![],
        minimize_cost: false,
        pos: top.pos(),
    };
    let mut saw_goal = false;
    for s in sections {
        let (head, _, body) = section(s, "a problem section")?;
        match head {
            ":domain" => {
                let dn = body
                    .first()
                    .ok_or_else(|| PddlError::syntax(s.pos(), "(:domain NAME)"))?;
                p.domain = atom_of(dn, "the domain's name")?.to_string();
                if p.domain != d.name {
                    return Err(PddlError::invalid(
                        dn.pos(),
                        format!(
                            "the problem is for domain '{}', but the domain file defines '{}'",
                            p.domain, d.name
                        ),
                    ));
                }
            }
            ":requirements" => {
                check_requirements(body)?;
            }
            ":objects" => p.objects.extend(typed_list(body, false)?),
            ":init" => {
                for a in body {
                    init_atom(a, &mut p.init, &mut p.function_values)?;
                }
            }
            ":goal" => {
                let g = body
                    .first()
                    .ok_or_else(|| PddlError::syntax(s.pos(), "(:goal CONDITION)"))?;
                p.goal = formula(g)?;
                saw_goal = true;
            }
            ":constraints" => {
                let c = body
                    .first()
                    .ok_or_else(|| PddlError::syntax(s.pos(), "(:constraints …)"))?;
                capabilities(c, &mut p.capabilities)?;
            }
            ":metric" => {
                // Plans are judged by cost only as `(:metric minimize (total-cost))`.
                match (
                    body.first().and_then(SExpr::atom),
                    body.get(1).and_then(SExpr::head),
                    body.len(),
                ) {
                    (Some("minimize"), Some("total-cost"), 2) => p.minimize_cost = true,
                    _ => {
                        return Err(PddlError::unsupported(
                            s.pos(),
                            "a metric other than (:metric minimize (total-cost))",
                        ));
                    }
                }
            }
            other => return Err(PddlError::syntax(s.pos(), format!("unknown problem section '{other}'"))),
        }
    }
    if !saw_goal {
        return Err(PddlError::invalid(top.pos(), "the problem has no (:goal …)"));
    }
    check_problem(d, &p)?;
    Ok(p)
}

fn init_atom(a: &SExpr, out: &mut Vec<GroundAtom>, values: &mut Vec<FunctionValue>) -> R<()> {
    let l = list_of(a, "an initial fact")?;
    match a.head() {
        Some(":private") => {
            // (:private AGENT fact …): the facts hold like any other.
            for inner in l.iter().skip(2) {
                init_atom(inner, out, values)?;
            }
            Ok(())
        }
        Some("=") => {
            // (= (total-cost) 0) says nothing; (= (FUNCTION OBJ…) N) is a cost function's value.
            let (Some(SExpr::List(f, fpos)), Some(SExpr::Atom(n, npos)), 3) = (l.get(1), l.get(2), l.len()) else {
                return Err(numeric_refusal(a.pos(), "numeric initial value"));
            };
            let name = f
                .first()
                .ok_or_else(|| PddlError::syntax(*fpos, "(= (FUNCTION OBJECT…) NUMBER)"))
                .and_then(|x| atom_of(x, "a function name"))?;
            let value = cost_number(n, *npos)?;
            if name != "total-cost" {
                let args = f[1..]
                    .iter()
                    .map(|x| atom_of(x, "an object").map(str::to_string))
                    .collect::<R<_>>()?;
                values.push(FunctionValue {
                    name: name.to_string(),
                    args,
                    value,
                    pos: a.pos(),
                });
            }
            Ok(())
        }
        Some("not") => Ok(()), // closed world: a negative initial fact says nothing new
        Some("at") if l.get(1).and_then(SExpr::atom).is_some_and(|t| t.parse::<f64>().is_ok()) => {
            Err(PddlError::unsupported(
                a.pos(),
                "timed initial literals (requirement :timed-initial-literals) are not supported",
            ))
        }
        _ => {
            if l.is_empty() {
                return Err(PddlError::syntax(a.pos(), "empty initial fact"));
            }
            let pred = atom_of(&l[0], "a predicate name")?.to_string();
            let args = l[1..]
                .iter()
                .map(|x| atom_of(x, "an object name").map(str::to_string))
                .collect::<R<_>>()?;
            out.push(GroundAtom {
                pred,
                args,
                pos: a.pos(),
            });
            Ok(())
        }
    }
}

fn capabilities(c: &SExpr, out: &mut Vec<Capability>) -> R<()> {
    let l = list_of(c, "a constraint")?;
    match c.head() {
        Some("and") => l[1..].iter().try_for_each(|x| capabilities(x, out)),
        Some("always") => {
            let unsupported = || {
                PddlError::unsupported(
                    c.pos(),
                    "only capability constraints (always (forall (VARS) (implies COND (PRED … AGENT …)))) are supported",
                )
            };
            let g = l.get(1).ok_or_else(unsupported)?;
            let gl = g.list().ok_or_else(unsupported)?;
            if g.head() != Some("forall") || gl.len() != 3 {
                return Err(unsupported());
            }
            let vars = typed_list(list_of(&gl[1], "the variables")?, true)?;
            let imp = gl[2].list().ok_or_else(unsupported)?;
            if !matches!(gl[2].head(), Some("implies" | "imply")) || imp.len() != 3 {
                return Err(unsupported());
            }
            let cond = formula(&imp[1])?;
            let Formula::Atom(conc) = formula(&imp[2])? else {
                return Err(unsupported());
            };
            let consts: Vec<usize> = conc
                .args
                .iter()
                .enumerate()
                .filter(|(_, t)| matches!(t, Term::Const(_)))
                .map(|(i, _)| i)
                .collect();
            let [agent_pos] = consts[..] else {
                return Err(unsupported());
            };
            out.push(Capability {
                vars,
                cond,
                pred: conc.pred.clone(),
                agent: conc.args[agent_pos].name().to_string(),
                args: conc.args,
                agent_pos,
                pos: c.pos(),
            });
            Ok(())
        }
        _ => Err(PddlError::unsupported(
            c.pos(),
            "only (always …) capability constraints are supported (PDDL3 :constraints otherwise)",
        )),
    }
}

fn check_problem(d: &Domain, p: &Problem) -> R<()> {
    one_type_each(d.constants.iter().chain(&p.objects), "object")?;
    // Sets, not scans: a problem may list tens of thousands of objects and facts.
    let names: std::collections::HashSet<&str> =
        p.objects.iter().chain(&d.constants).map(|o| o.name.as_str()).collect();
    let known = |n: &str| names.contains(n);
    let declared: std::collections::HashSet<&str> = d
        .types
        .iter()
        .flat_map(|x| std::iter::once(&x.name).chain(&x.parents))
        .map(String::as_str)
        .collect();
    for o in &p.objects {
        for t in &o.ty {
            if t != "object" && !declared.contains(t.as_str()) {
                return Err(PddlError::invalid(
                    o.pos,
                    format!("object '{}' has undeclared type '{t}'", o.name),
                ));
            }
        }
    }
    let ix = Index::of(d);
    for a in &p.init {
        let Some(decl) = ix.preds.get(a.pred.as_str()) else {
            return Err(PddlError::invalid(
                a.pos,
                format!("unknown predicate '{}' in :init", a.pred),
            ));
        };
        if decl.params.len() != a.args.len() {
            return Err(arity_error(a.pos, "", &a.pred, decl.params.len(), a.args.len()));
        }
        if let Some(x) = a.args.iter().find(|x| !known(x)) {
            return Err(PddlError::invalid(a.pos, format!("unknown object '{x}' in :init")));
        }
        if d.is_derived(&a.pred) {
            return Err(PddlError::invalid(
                a.pos,
                format!(
                    "'{}' is a derived predicate: its rules decide it, :init cannot list it",
                    a.pred
                ),
            ));
        }
    }
    let mut seen: std::collections::HashMap<(&str, &[String]), Pos> = Default::default();
    for v in &p.function_values {
        let Some(f) = ix.functions.get(v.name.as_str()) else {
            return Err(PddlError::invalid(
                v.pos,
                format!(
                    "unknown function '{}' in :init (declare it in the domain's :functions)",
                    v.name
                ),
            ));
        };
        if f.params.len() != v.args.len() {
            return Err(arity_error(v.pos, "", &v.name, f.params.len(), v.args.len()));
        }
        if let Some(x) = v.args.iter().find(|x| !known(x)) {
            return Err(PddlError::invalid(v.pos, format!("unknown object '{x}' in :init")));
        }
        if let Some(first) = seen.insert((v.name.as_str(), v.args.as_slice()), v.pos) {
            return Err(PddlError::invalid(
                v.pos,
                format!(
                    "({} {}) is given a value twice (first at {first})",
                    v.name,
                    v.args.join(" ")
                ),
            ));
        }
    }
    let mut scope = vec![];
    formula_vars_unique(&p.goal)?;
    check_goal(&ix, &names, &p.goal, &mut scope)
}

fn check_goal<'a>(
    d: &Index,
    names: &std::collections::HashSet<&str>,
    f: &'a Formula,
    scope: &mut Vec<&'a str>,
) -> R<()> {
    each_leaf(f, scope, &mut |leaf, scope| {
        let Formula::Atom(a) = leaf else { return Ok(()) };
        check_atom(d, a, scope, "problem goal")?;
        if let Some(Term::Const(c)) = a
            .args
            .iter()
            .find(|t| matches!(t, Term::Const(c) if !names.contains(c.as_str())))
        {
            return Err(PddlError::invalid(a.pos, format!("unknown object '{c}' in the goal")));
        }
        Ok(())
    })
}
