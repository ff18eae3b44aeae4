//! An independent plan validator: a plain simulator of PDDL semantics over the parsed
//! model, with string states and direct formula evaluation. It shares no code path with
//! grounding or search, so a bug there cannot hide here.

pub mod spatial;

use crate::engine::pddl::ast::{Capability, Domain, Effect, Formula, Problem, Term, TypeRef};
use std::collections::{BTreeSet, HashMap};

type Atom = (String, Vec<String>);
type State = BTreeSet<Atom>;

/// One step to check: an action name and its arguments.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRef {
    pub action: String,
    pub args: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Failure {
    /// 1-based step number; `None` when every step applies but the goal is not reached.
    pub step: Option<usize>,
    pub reason: String,
    /// The conditions (or goal parts) that do not hold, as PDDL text.
    pub unsatisfied: Vec<String>,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Report {
    pub valid: bool,
    pub steps: usize,
    pub failure: Option<Failure>,
}

struct Sim<'a> {
    d: &'a Domain,
    objects: HashMap<&'a str, &'a TypeRef>,
}

fn show_atom(a: &Atom) -> String {
    if a.1.is_empty() {
        format!("({})", a.0)
    } else {
        format!("({} {})", a.0, a.1.join(" "))
    }
}

fn term<'b>(t: &'b Term, b: &'b HashMap<String, String>) -> &'b str {
    match t {
        Term::Var(v) => b.get(v).map(String::as_str).unwrap_or(v),
        Term::Const(c) => c,
    }
}

impl<'a> Sim<'a> {
    fn objects_of(&self, ty: &TypeRef) -> Vec<&'a str> {
        let mut v: Vec<&str> = self
            .objects
            .iter()
            .filter(|(_, t)| self.d.fits(t, ty))
            .map(|(n, _)| *n)
            .collect();
        v.sort_unstable();
        v
    }

    fn holds(&self, f: &Formula, s: &State, b: &mut HashMap<String, String>) -> bool {
        match f {
            Formula::True => true,
            Formula::Atom(a) => s.contains(&(a.pred.clone(), a.args.iter().map(|t| term(t, b).to_string()).collect())),
            Formula::Eq(x, y, _) => term(x, b) == term(y, b),
            Formula::Not(g) => !self.holds(g, s, b),
            Formula::And(gs) => gs.iter().all(|g| self.holds(g, s, b)),
            Formula::Or(gs) => gs.iter().any(|g| self.holds(g, s, b)),
            Formula::Imply(x, y) => !self.holds(x, s, b) || self.holds(y, s, b),
            Formula::Forall(vs, g) | Formula::Exists(vs, g) => {
                let universal = matches!(f, Formula::Forall(..));
                self.quantify(vs, 0, g, s, b, universal)
            }
        }
    }

    fn quantify(
        &self,
        vs: &[crate::engine::pddl::ast::TypedName],
        i: usize,
        g: &Formula,
        s: &State,
        b: &mut HashMap<String, String>,
        universal: bool,
    ) -> bool {
        if i == vs.len() {
            return self.holds(g, s, b);
        }
        let saved = b.get(&vs[i].name).cloned();
        let mut result = universal;
        for o in self.objects_of(&vs[i].ty) {
            b.insert(vs[i].name.clone(), o.to_string());
            let r = self.quantify(vs, i + 1, g, s, b, universal);
            if r != universal {
                result = r;
                break;
            }
        }
        match saved {
            Some(x) => b.insert(vs[i].name.clone(), x),
            None => b.remove(&vs[i].name),
        };
        result
    }

    fn effects(
        &self,
        e: &Effect,
        s: &State,
        b: &mut HashMap<String, String>,
        add: &mut Vec<Atom>,
        del: &mut Vec<Atom>,
    ) {
        match e {
            Effect::And(es) => es.iter().for_each(|x| self.effects(x, s, b, add, del)),
            Effect::Add(a) | Effect::Del(a) => {
                let atom = (a.pred.clone(), a.args.iter().map(|t| term(t, b).to_string()).collect());
                if matches!(e, Effect::Add(_)) {
                    add.push(atom)
                } else {
                    del.push(atom)
                }
            }
            Effect::Forall(vs, x) => self.forall_effects(vs, 0, x, s, b, add, del),
            Effect::When(c, x) => {
                if self.holds(c, s, b) {
                    self.effects(x, s, b, add, del)
                }
            }
            Effect::Cost => {}
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn forall_effects(
        &self,
        vs: &[crate::engine::pddl::ast::TypedName],
        i: usize,
        e: &Effect,
        s: &State,
        b: &mut HashMap<String, String>,
        add: &mut Vec<Atom>,
        del: &mut Vec<Atom>,
    ) {
        if i == vs.len() {
            return self.effects(e, s, b, add, del);
        }
        for o in self.objects_of(&vs[i].ty) {
            b.insert(vs[i].name.clone(), o.to_string());
            self.forall_effects(vs, i + 1, e, s, b, add, del);
        }
        b.remove(&vs[i].name);
    }

    /// The first capability constraint `s` breaks, as text.
    fn broken_capability(&self, caps: &[Capability], s: &State) -> Option<String> {
        for atom in s {
            let mut allowed: Vec<(usize, &str)> = vec![];
            for c in caps.iter().filter(|c| c.pred == atom.0 && c.args.len() == atom.1.len()) {
                let (holder, agent) = (&atom.1[c.agent_pos], c.agent.as_str());
                if self.objects.get(holder.as_str()) != self.objects.get(agent) {
                    continue;
                }
                let mut b = HashMap::new();
                let mut fits = true;
                for (k, t) in c.args.iter().enumerate() {
                    if let Term::Var(v) = t {
                        if let Some(decl) = c.vars.iter().find(|x| &x.name == v) {
                            fits &= self
                                .objects
                                .get(atom.1[k].as_str())
                                .is_some_and(|ot| self.d.fits(ot, &decl.ty));
                        }
                        b.insert(v.clone(), atom.1[k].clone());
                    }
                }
                if !fits {
                    continue;
                }
                let free: Vec<_> = c.vars.iter().filter(|v| !b.contains_key(&v.name)).cloned().collect();
                if self.quantify(&free, 0, &c.cond, s, &mut b, false) {
                    allowed.push((c.agent_pos, agent));
                }
            }
            if !allowed.is_empty() && allowed.iter().all(|(p, a)| atom.1[*p] != *a) {
                let mut names: Vec<&str> = allowed.iter().map(|(_, a)| *a).collect();
                names.sort_unstable();
                names.dedup();
                return Some(format!("{} but only {} may", show_atom(atom), names.join(", ")));
            }
        }
        None
    }
}

fn conjuncts(f: &Formula) -> Vec<&Formula> {
    match f {
        Formula::And(gs) => gs.iter().flat_map(conjuncts).collect(),
        g => vec![g],
    }
}

fn show(f: &Formula, b: &HashMap<String, String>) -> String {
    match f {
        Formula::True => "true".into(),
        Formula::Atom(a) => show_atom(&(a.pred.clone(), a.args.iter().map(|t| term(t, b).to_string()).collect())),
        Formula::Eq(x, y, _) => format!("(= {} {})", term(x, b), term(y, b)),
        Formula::Not(g) => format!("(not {})", show(g, b)),
        Formula::And(gs) => format!("(and {})", gs.iter().map(|g| show(g, b)).collect::<Vec<_>>().join(" ")),
        Formula::Or(gs) => format!("(or {})", gs.iter().map(|g| show(g, b)).collect::<Vec<_>>().join(" ")),
        Formula::Imply(x, y) => format!("(imply {} {})", show(x, b), show(y, b)),
        Formula::Forall(..) => "(forall …)".into(),
        Formula::Exists(..) => "(exists …)".into(),
    }
}

/// Simulates `plan` from the problem's initial state and checks every step and the goal.
pub fn validate(d: &Domain, p: &Problem, plan: &[StepRef]) -> Report {
    let objects: HashMap<&str, &TypeRef> = d
        .constants
        .iter()
        .chain(&p.objects)
        .rev()
        .map(|o| (o.name.as_str(), &o.ty))
        .collect();
    let sim = Sim { d, objects };
    let mut s: State = p.init.iter().map(|a| (a.pred.clone(), a.args.clone())).collect();
    let fail = |step: Option<usize>, reason: String, unsatisfied: Vec<String>| Report {
        valid: false,
        steps: plan.len(),
        failure: Some(Failure {
            step,
            reason,
            unsatisfied,
        }),
    };
    for (i, st) in plan.iter().enumerate() {
        let n = i + 1;
        let name = st.action.to_ascii_lowercase();
        let Some(a) = d.actions.iter().find(|a| a.name == name) else {
            return fail(Some(n), format!("unknown action '{}'", st.action), vec![]);
        };
        if a.params.len() != st.args.len() {
            return fail(
                Some(n),
                format!("{} takes {} argument(s), got {}", a.name, a.params.len(), st.args.len()),
                vec![],
            );
        }
        let mut b = HashMap::new();
        for (prm, arg) in a.params.iter().zip(&st.args) {
            let arg = arg.to_ascii_lowercase();
            let Some(ty) = sim.objects.get(arg.as_str()) else {
                return fail(Some(n), format!("unknown object '{arg}'"), vec![]);
            };
            if !d.fits(ty, &prm.ty) {
                return fail(
                    Some(n),
                    format!("'{arg}' is not of type {}", prm.ty.join(" or ")),
                    vec![],
                );
            }
            b.insert(prm.name.clone(), arg);
        }
        if !sim.holds(&a.precondition, &s, &mut b) {
            let unsat: Vec<String> = conjuncts(&a.precondition)
                .into_iter()
                .filter(|c| !sim.holds(c, &s, &mut b.clone()))
                .map(|c| show(c, &b))
                .collect();
            return fail(
                Some(n),
                format!("({} {}): precondition not satisfied", a.name, st.args.join(" ")),
                unsat,
            );
        }
        let (mut add, mut del) = (vec![], vec![]);
        sim.effects(&a.effect, &s, &mut b, &mut add, &mut del);
        for x in del {
            s.remove(&x);
        }
        s.extend(add);
        if let Some(why) = sim.broken_capability(&p.capabilities, &s) {
            return fail(Some(n), format!("capability constraint broken: {why}"), vec![]);
        }
    }
    let mut b = HashMap::new();
    if !sim.holds(&p.goal, &s, &mut b) {
        let unsat: Vec<String> = conjuncts(&p.goal)
            .into_iter()
            .filter(|c| !sim.holds(c, &s, &mut b.clone()))
            .map(|c| show(c, &b))
            .collect();
        return fail(None, format!("goal not reached after {} step(s)", plan.len()), unsat);
    }
    Report {
        valid: true,
        steps: plan.len(),
        failure: None,
    }
}
