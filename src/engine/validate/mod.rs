//! An independent plan validator: a plain simulator of PDDL semantics over the parsed
//! model, with direct formula evaluation. It shares no code path with grounding or search,
//! so a bug there cannot hide here. Names are interned once per run (predicates, objects,
//! constants), so a state is a set of small id arrays and checking an atom allocates nothing.

mod compiled;
mod quantifier;
pub mod spatial;

use crate::engine::budget::{Budget, Exhausted};
use crate::engine::explain::{Trace, TraceStep};
use crate::engine::pddl::ast::{ActionSchema, Capability, Domain, Effect, Formula, Problem, Term, TypeRef, TypedName};
use compiled::Compiled;
use rustc_hash::{FxHashMap, FxHashSet};
use std::cell::{Cell, RefCell};

type Id = u32;
/// A name the task never declared: it matches nothing.
const UNKNOWN: Id = u32::MAX;
/// An atom: predicate id, then argument ids (inline up to three arguments, the common
/// case, so applying an effect allocates nothing).
type Key = smallvec::SmallVec<[Id; 4]>;

/// Interned names of one run.
#[derive(Default)]
struct Names<'a> {
    id: FxHashMap<&'a str, Id>,
    name: Vec<&'a str>,
}

impl<'a> Names<'a> {
    fn intern(&mut self, s: &'a str) -> Id {
        if let Some(&i) = self.id.get(s) {
            return i;
        }
        let i = self.name.len() as Id;
        self.id.insert(s, i);
        self.name.push(s);
        i
    }

    fn get(&self, s: &str) -> Id {
        self.id.get(s).copied().unwrap_or(UNKNOWN)
    }

    fn of(&self, i: Id) -> &'a str {
        self.name.get(i as usize).copied().unwrap_or("?")
    }

    fn formula(&mut self, f: &'a Formula) {
        match f {
            Formula::True => {}
            Formula::Atom(a) => self.atom(&a.pred, &a.args),
            Formula::Eq(x, y, _) => {
                self.term(x);
                self.term(y)
            }
            Formula::Not(g) | Formula::Forall(_, g) | Formula::Exists(_, g) => self.formula(g),
            Formula::And(gs) | Formula::Or(gs) => gs.iter().for_each(|g| self.formula(g)),
            Formula::Imply(x, y) => {
                self.formula(x);
                self.formula(y)
            }
        }
    }

    fn effect(&mut self, e: &'a Effect) {
        match e {
            Effect::And(es) => es.iter().for_each(|x| self.effect(x)),
            Effect::Add(a) | Effect::Del(a) => self.atom(&a.pred, &a.args),
            Effect::Forall(_, x) => self.effect(x),
            Effect::When(c, x) => {
                self.formula(c);
                self.effect(x)
            }
            Effect::Cost(_) => {}
        }
    }

    fn atom(&mut self, pred: &'a str, args: &'a [Term]) {
        self.intern(pred);
        args.iter().for_each(|t| self.term(t));
    }

    fn term(&mut self, t: &'a Term) {
        if let Term::Const(c) = t {
            self.intern(c);
        }
    }
}

/// The true atoms.
#[derive(Default)]
struct State {
    set: FxHashSet<Key>,
    scratch: RefCell<Vec<Id>>,
}

impl State {
    fn has(&self, pred: Id, args: impl Iterator<Item = Id>) -> bool {
        let mut buf = self.scratch.borrow_mut();
        buf.clear();
        buf.push(pred);
        buf.extend(args);
        self.set.contains(buf.as_slice())
    }

    fn contains(&self, k: &[Id]) -> bool {
        self.set.contains(k)
    }

    /// Every true atom, in a fixed order (for messages that must not depend on hashing).
    fn sorted(&self) -> Vec<&Key> {
        let mut v: Vec<&Key> = self.set.iter().collect();
        v.sort();
        v
    }
}

/// Variable bindings: the latest binding of a name wins (quantifiers push and pop).
type Binding<'a> = Vec<(&'a str, Id)>;

/// One step to check: an action name and its arguments.
#[derive(Clone, Debug, PartialEq)]
pub struct StepRef {
    pub action: String,
    pub args: Vec<String>,
}

/// The action steps of a plan as the validator reads them (a message between agents is no
/// action).
pub fn action_steps(steps: &[crate::engine::plan::Step]) -> Vec<StepRef> {
    steps
        .iter()
        .filter(|s| s.kind == crate::engine::plan::StepKind::Action)
        .map(|s| StepRef {
            action: s.action.clone(),
            args: s.args.clone(),
        })
        .collect()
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
    names: Names<'a>,
    /// Declared type of each object or constant, by id.
    types: FxHashMap<Id, &'a TypeRef>,
    /// Objects and constants, sorted by name (the order quantifiers go through them).
    objects: Vec<Id>,
    budget: &'a Budget<'a>,
    /// Set when the budget ran out inside a quantifier: the check is abandoned, its
    /// answer meaningless, and the run stops at the step.
    stopped: Cell<Option<Exhausted>>,
    of_type: RefCell<FxHashMap<TypeRef, std::rc::Rc<[Id]>>>,
    /// Quantified formulas made ready for the join, by address (the domain and problem
    /// outlive the run).
    quantifiers: RefCell<FxHashMap<usize, std::rc::Rc<quantifier::Quantified<'a>>>>,
    /// The derived predicates, and their rules made ready for the join (in stratum order).
    derived: FxHashSet<Id>,
    rules: Vec<quantifier::Quantified<'a>>,
}

impl<'a> Sim<'a> {
    fn new(d: &'a Domain, p: &'a Problem, budget: &'a Budget<'a>) -> Self {
        // Sized up front: growing the tables costs more than a replay's checks.
        let objects = d.constants.len() + p.objects.len();
        let mut names = Names {
            id: FxHashMap::with_capacity_and_hasher(objects + d.predicates.len() + 8, Default::default()),
            name: Vec::with_capacity(objects + d.predicates.len() + 8),
        };
        let mut types = FxHashMap::with_capacity_and_hasher(objects, Default::default());
        // Problem objects shadow domain constants of the same name.
        for o in d.constants.iter().chain(&p.objects) {
            let i = names.intern(&o.name);
            types.insert(i, &o.ty);
        }
        for pr in &d.predicates {
            names.intern(&pr.name);
        }
        for a in &d.actions {
            names.formula(&a.precondition);
            names.effect(&a.effect);
        }
        for ax in &d.axioms {
            names.formula(&ax.body);
        }
        for a in &p.init {
            names.intern(&a.pred);
            a.args.iter().for_each(|x| {
                names.intern(x);
            });
        }
        names.formula(&p.goal);
        for c in &p.capabilities {
            names.intern(&c.pred);
            names.intern(&c.agent);
            names.formula(&c.cond);
            c.args.iter().for_each(|t| names.term(t));
        }
        let mut objects: Vec<Id> = types.keys().copied().collect();
        objects.sort_unstable_by_key(|&i| names.of(i));
        Sim {
            d,
            types,
            objects,
            budget,
            stopped: Cell::new(None),
            of_type: Default::default(),
            quantifiers: Default::default(),
            derived: d.axioms.iter().map(|a| names.get(&a.pred)).collect(),
            rules: d
                .axioms
                .iter()
                .map(|a| quantifier::Quantified::rule(&a.params, &a.body))
                .collect(),
            names,
        }
    }

    /// Ticks the budget; false (and `stopped` set) once it has run out.
    fn go_on(&self) -> bool {
        if self.stopped.get().is_some() {
            return false;
        }
        match self.budget.tick() {
            Ok(()) => true,
            Err(x) => {
                self.stopped.set(Some(x));
                false
            }
        }
    }

    fn term(&self, t: &Term, b: &Binding) -> Id {
        match t {
            Term::Var(v) => b
                .iter()
                .rev()
                .find(|(n, _)| n == v)
                .map_or_else(|| self.names.get(v), |&(_, i)| i),
            Term::Const(c) => self.names.get(c),
        }
    }

    fn key(&self, pred: &str, args: &[Term], b: &Binding) -> Key {
        std::iter::once(self.names.get(pred))
            .chain(args.iter().map(|t| self.term(t, b)))
            .collect()
    }

    fn show_key(&self, k: &[Id]) -> String {
        let words: Vec<&str> = k.iter().map(|&i| self.names.of(i)).collect();
        format!("({})", words.join(" "))
    }

    fn show(&self, f: &Formula, b: &Binding) -> String {
        match f {
            Formula::True => "true".into(),
            Formula::Atom(a) => self.show_key(&self.key(&a.pred, &a.args, b)),
            Formula::Eq(x, y, _) => format!(
                "(= {} {})",
                self.names.of(self.term(x, b)),
                self.names.of(self.term(y, b))
            ),
            Formula::Not(g) => format!("(not {})", self.show(g, b)),
            Formula::And(gs) => format!("(and {})", self.show_all(gs, b)),
            Formula::Or(gs) => format!("(or {})", self.show_all(gs, b)),
            Formula::Imply(x, y) => format!("(imply {} {})", self.show(x, b), self.show(y, b)),
            Formula::Forall(..) => "(forall …)".into(),
            Formula::Exists(..) => "(exists …)".into(),
        }
    }

    fn show_all(&self, gs: &[Formula], b: &Binding) -> String {
        gs.iter().map(|g| self.show(g, b)).collect::<Vec<_>>().join(" ")
    }

    /// The objects of a type, worked out once per type (quantifiers ask for them per binding).
    fn objects_of(&self, ty: &TypeRef) -> std::rc::Rc<[Id]> {
        if let Some(v) = self.of_type.borrow().get(ty) {
            return v.clone();
        }
        let v: std::rc::Rc<[Id]> = self
            .objects
            .iter()
            .copied()
            .filter(|o| self.d.fits(self.types[o], ty))
            .collect();
        self.of_type.borrow_mut().insert(ty.clone(), v.clone());
        v
    }

    fn holds(&self, f: &'a Formula, s: &State, b: &mut Binding<'a>) -> bool {
        match f {
            Formula::True => true,
            Formula::Atom(a) => s.has(self.names.get(&a.pred), a.args.iter().map(|t| self.term(t, b))),
            Formula::Eq(x, y, _) => self.term(x, b) == self.term(y, b),
            Formula::Not(g) => !self.holds(g, s, b),
            Formula::And(gs) => gs.iter().all(|g| self.holds(g, s, b)),
            Formula::Or(gs) => gs.iter().any(|g| self.holds(g, s, b)),
            Formula::Imply(x, y) => !self.holds(x, s, b) || self.holds(y, s, b),
            Formula::Forall(..) | Formula::Exists(..) => self.quantified(f, s, b),
        }
    }

    /// Replaces the derived atoms of `s` by those the rules give: stratum by stratum, every
    /// binding of a rule's head under which its body holds (found by the join) is added, until
    /// a round adds nothing (a plain fixpoint, as the semantics says, sharing nothing with the
    /// search's evaluator).
    fn derive(&self, s: &mut State) {
        if self.d.axioms.is_empty() {
            return;
        }
        s.set.retain(|k| !self.derived.contains(&k[0]));
        let (axioms, rules) = (&self.d.axioms, &self.rules);
        let mut lo = 0;
        while lo < axioms.len() {
            let hi = lo
                + axioms[lo..]
                    .iter()
                    .take_while(|a| a.stratum == axioms[lo].stratum)
                    .count();
            loop {
                let mut new: FxHashSet<Key> = FxHashSet::default();
                for (ax, rule) in axioms[lo..hi].iter().zip(&rules[lo..hi]) {
                    let head = self.names.get(&ax.pred);
                    self.join(rule, 0, s, &mut vec![], &mut |b| {
                        let key: Key = std::iter::once(head).chain(b.iter().map(|&(_, o)| o)).collect();
                        if !s.contains(&key) {
                            new.insert(key);
                        }
                        false
                    });
                }
                if new.is_empty() || self.stopped.get().is_some() {
                    break;
                }
                s.set.extend(new);
            }
            lo = hi;
        }
    }

    fn effects(&self, e: &'a Effect, s: &State, b: &mut Binding<'a>, out: &mut Change) {
        match e {
            Effect::And(es) => es.iter().for_each(|x| self.effects(x, s, b, out)),
            Effect::Add(a) => out.add.push(self.key(&a.pred, &a.args, b)),
            Effect::Del(a) => out.del.push(self.key(&a.pred, &a.args, b)),
            Effect::Forall(vs, x) => {
                let vs: Vec<&TypedName> = vs.iter().collect();
                self.forall_effects(&vs, 0, x, s, b, out)
            }
            Effect::When(c, x) => {
                if self.holds(c, s, b) {
                    self.effects(x, s, b, out)
                }
            }
            Effect::Cost(_) => {}
        }
    }

    fn forall_effects(
        &self,
        vs: &[&'a TypedName],
        i: usize,
        e: &'a Effect,
        s: &State,
        b: &mut Binding<'a>,
        out: &mut Change,
    ) {
        if i == vs.len() {
            return self.effects(e, s, b, out);
        }
        for &o in self.objects_of(&vs[i].ty).iter() {
            if !self.go_on() {
                return;
            }
            b.push((&vs[i].name, o));
            self.forall_effects(vs, i + 1, e, s, b, out);
            b.pop();
        }
    }

    /// The first capability constraint `s` breaks, as text.
    fn broken_capability(&self, caps: &'a [Capability], s: &State) -> Option<String> {
        if caps.is_empty() {
            return None;
        }
        for atom in s.sorted() {
            if !self.go_on() {
                return None;
            }
            let (pred, args) = (atom[0], &atom[1..]);
            let mut allowed: Vec<(usize, &str)> = vec![];
            for c in caps
                .iter()
                .filter(|c| self.names.get(&c.pred) == pred && c.args.len() == args.len())
            {
                let (holder, agent) = (args[c.agent_pos], self.names.get(&c.agent));
                if self.types.get(&holder) != self.types.get(&agent) {
                    continue;
                }
                let mut b: Binding = vec![];
                let mut fits = true;
                for (k, t) in c.args.iter().enumerate() {
                    if let Term::Var(v) = t {
                        if let Some(decl) = c.vars.iter().find(|x| &x.name == v) {
                            fits &= self.types.get(&args[k]).is_some_and(|ot| self.d.fits(ot, &decl.ty));
                        }
                        b.push((v, args[k]));
                    }
                }
                if !fits {
                    continue;
                }
                let free: Vec<&TypedName> = c.vars.iter().filter(|v| !b.iter().any(|(n, _)| *n == v.name)).collect();
                let q = quantifier::Quantified::exists(free, &c.cond);
                if self.join(&q, 0, s, &mut b, &mut |_| true) {
                    allowed.push((c.agent_pos, c.agent.as_str()));
                }
            }
            if !allowed.is_empty() && allowed.iter().all(|(p, a)| args[*p] != self.names.get(a)) {
                let mut names: Vec<&str> = allowed.iter().map(|(_, a)| *a).collect();
                names.sort_unstable();
                names.dedup();
                return Some(format!("{} but only {} may", self.show_key(atom), names.join(", ")));
            }
        }
        None
    }
}

/// PDDL names ignore case; the parser lowers them, so a plan's names usually are already.
fn lower(s: &str) -> std::borrow::Cow<'_, str> {
    if s.bytes().any(|b| b.is_ascii_uppercase()) {
        std::borrow::Cow::Owned(s.to_ascii_lowercase())
    } else {
        std::borrow::Cow::Borrowed(s)
    }
}

fn conjuncts(f: &Formula) -> Vec<&Formula> {
    match f {
        Formula::And(gs) => gs.iter().flat_map(conjuncts).collect(),
        g => vec![g],
    }
}

/// Reads plan JSON (`steps` with `action`, `args`; `communicate` steps skipped) or IPC text.
pub fn read_plan_steps(text: &str) -> Result<Vec<StepRef>, String> {
    let t = text.trim_start();
    if t.starts_with('{') {
        let v: serde_json::Value = serde_json::from_str(t).map_err(|e| format!("plan JSON: {e}"))?;
        let steps = v
            .get("steps")
            .and_then(|s| s.as_array())
            .ok_or("plan JSON: no \"steps\" array")?;
        let mut out = vec![];
        for (i, s) in steps.iter().enumerate() {
            if s.get("kind").and_then(|k| k.as_str()) == Some("communicate") {
                continue;
            }
            let action = s
                .get("action")
                .and_then(|a| a.as_str())
                .ok_or_else(|| format!("plan JSON: $.steps[{i}].action is missing"))?;
            let args = s
                .get("args")
                .and_then(|a| a.as_array())
                .map(|a| a.iter().map(|x| x.as_str().unwrap_or_default().to_string()).collect())
                .unwrap_or_default();
            out.push(StepRef {
                action: action.to_string(),
                args,
            });
        }
        return Ok(out);
    }
    let mut out = vec![];
    for (n, line) in text.lines().enumerate() {
        let line = line.split(';').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let inner = line
            .strip_prefix('(')
            .and_then(|l| l.strip_suffix(')'))
            .ok_or_else(|| format!("plan line {}: expected (action arg …)", n + 1))?;
        let mut parts = inner.split_whitespace().map(str::to_string);
        let action = parts.next().ok_or_else(|| format!("plan line {}: empty step", n + 1))?;
        out.push(StepRef {
            action,
            args: parts.collect(),
        });
    }
    Ok(out)
}

/// Simulates `plan` from the problem's initial state and checks every step and the goal.
pub fn validate(d: &Domain, p: &Problem, plan: &[StepRef]) -> Report {
    // No deadline and no cancel flag: the run cannot stop early.
    validate_in(d, p, plan, &Budget::unlimited()).unwrap_or_else(|x| stopped_report(plan.len(), x))
}

/// [`validate`] under a budget: its clock and cancel flag are read at every step and inside
/// quantifiers, and a spent budget ends the check with why.
pub fn validate_in(d: &Domain, p: &Problem, plan: &[StepRef], budget: &Budget) -> Result<Report, Exhausted> {
    run(d, p, plan, None, budget)
}

fn stopped_report(steps: usize, x: Exhausted) -> Report {
    Report {
        valid: false,
        steps,
        failure: Some(Failure {
            step: None,
            reason: format!("not checked to the end: {x}"),
            unsatisfied: vec![],
        }),
    }
}

/// Validates `plan` and, when it is valid, records its trace for explanations: each step's
/// fluent conditions (the atoms among the precondition's conjuncts), its effects and what
/// changed. The goal must be a conjunction of literals for the trace to name its facts.
pub fn validate_traced(d: &Domain, p: &Problem, plan: &[StepRef]) -> (Report, Option<Trace>) {
    validate_traced_in(d, p, plan, &Budget::unlimited()).unwrap_or_else(|x| (stopped_report(plan.len(), x), None))
}

/// [`validate_traced`] under a budget.
pub fn validate_traced_in(
    d: &Domain,
    p: &Problem,
    plan: &[StepRef],
    budget: &Budget,
) -> Result<(Report, Option<Trace>), Exhausted> {
    let mut rec = Recorder::default();
    let report = run(d, p, plan, Some(&mut rec), budget)?;
    if !report.valid {
        return Ok((report, None));
    }
    Ok((
        report,
        rec.goal.map(|(goal, goal_neg)| Trace {
            names: rec.names,
            steps: rec.steps,
            goal,
            goal_neg,
            origin: vec![],
        }),
    ))
}

/// The derived atoms of `s`, sorted.
fn derived_atoms(sim: &Sim, s: &State) -> Vec<Key> {
    let mut v: Vec<Key> = s.set.iter().filter(|k| sim.derived.contains(&k[0])).cloned().collect();
    v.sort();
    v
}

fn effect_preds<'a>(e: &'a Effect, out: &mut Vec<&'a str>) {
    match e {
        Effect::And(es) => es.iter().for_each(|x| effect_preds(x, out)),
        Effect::Add(a) | Effect::Del(a) => out.push(a.pred.as_str()),
        Effect::Forall(_, x) | Effect::When(_, x) => effect_preds(x, out),
        Effect::Cost(_) => {}
    }
}

/// What `validate_traced` keeps: the trace's facts by name and its steps.
#[derive(Default)]
struct Recorder {
    ids: FxHashMap<Key, u32>,
    names: Vec<(String, Vec<String>)>,
    steps: Vec<TraceStep>,
    /// The goal's facts (true, false), when the goal is a conjunction of literals.
    goal: Option<(Vec<u32>, Vec<u32>)>,
    /// The predicates steps can change: only their atoms are in the trace.
    fluent: FxHashSet<Id>,
}

impl Recorder {
    fn id(&mut self, sim: &Sim, k: &Key) -> u32 {
        if let Some(&i) = self.ids.get(k) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push((
            sim.names.of(k[0]).to_string(),
            k[1..].iter().map(|&x| sim.names.of(x).to_string()).collect(),
        ));
        self.ids.insert(k.clone(), i);
        i
    }
}

fn run(
    d: &Domain,
    p: &Problem,
    plan: &[StepRef],
    rec: Option<&mut Recorder>,
    budget: &Budget,
) -> Result<Report, Exhausted> {
    run_with(d, p, plan, rec, true, budget)
}

/// `lowered`: check steps of STRIPS-shaped schemas on their lowered form (else always by
/// interpreting the formulas; the two must agree, which a test checks).
fn run_with(
    d: &Domain,
    p: &Problem,
    plan: &[StepRef],
    mut rec: Option<&mut Recorder>,
    lowered: bool,
    budget: &Budget,
) -> Result<Report, Exhausted> {
    budget.check()?;
    let sim = Sim::new(d, p, budget);
    // Schemas by name, looked up once per step.
    let by_name: FxHashMap<&str, usize> = d
        .actions
        .iter()
        .enumerate()
        .rev()
        .map(|(i, a)| (a.name.as_str(), i))
        .collect();
    if let Some(r) = rec.as_deref_mut() {
        r.fluent = fluent_preds(d, &sim);
    }
    let mut s = start_state(&sim, p);
    // A verdict reached after the budget ran out inside a check is no verdict.
    let fail = |step: Option<usize>, reason: String, unsatisfied: Vec<String>| match sim.stopped.get() {
        Some(x) => Err(x),
        None => Ok(Report {
            valid: false,
            steps: plan.len(),
            failure: Some(Failure {
                step,
                reason,
                unsatisfied,
            }),
        }),
    };
    let mut change = Change::default();
    // Schemas lowered on first use (`None` inside: left to the interpreter).
    let mut compiled: Vec<Option<Option<Compiled>>> = vec![None; d.actions.len()];
    for (i, st) in plan.iter().enumerate() {
        budget.tick()?;
        if let Some(x) = sim.stopped.get() {
            return Err(x);
        }
        let n = i + 1;
        let name = lower(&st.action);
        let Some(&ai) = by_name.get(&*name) else {
            return fail(Some(n), format!("unknown action '{}'", st.action), vec![]);
        };
        let a = &d.actions[ai];
        let mut b = match sim.bind(a, st) {
            Ok(b) => b,
            Err(why) => return fail(Some(n), why, vec![]),
        };
        let ids: smallvec::SmallVec<[Id; 8]> = b.iter().map(|&(_, o)| o).collect();
        let fast = compiled[ai]
            .get_or_insert_with(|| Compiled::of(a, &sim.names).filter(|_| lowered))
            .as_ref();
        let holds = match fast {
            Some(c) => c.holds(&s, &ids),
            None => sim.holds(&a.precondition, &s, &mut b),
        };
        if !holds {
            return fail(
                Some(n),
                format!("({} {}): precondition not satisfied", a.name, st.args.join(" ")),
                sim.unsatisfied(&a.precondition, &s, &b),
            );
        }
        change.add.clear();
        change.del.clear();
        match fast {
            Some(c) => c.effects(&ids, &mut change.add, &mut change.del),
            None => sim.effects(&a.effect, &s, &mut b, &mut change),
        }
        if let Some(r) = rec.as_deref_mut() {
            let mut t = TraceStep {
                action: a.name.clone(),
                args: st.args.iter().map(|x| x.to_ascii_lowercase()).collect(),
                actor: "I".into(),
                ..Default::default()
            };
            (t.pre, t.pre_neg) = r.conditions(&sim, &a.precondition, &b);
            r.effects(&sim, &s, &change, &mut t);
            r.steps.push(t);
        }
        for x in &change.del {
            s.set.remove(x);
        }
        for x in change.add.drain(..) {
            s.set.insert(x);
        }
        if !d.axioms.is_empty() {
            let before: Vec<Key> = if rec.is_some() { derived_atoms(&sim, &s) } else { vec![] };
            sim.derive(&mut s);
            if let Some(r) = rec.as_deref_mut() {
                r.derived(&sim, &before, &derived_atoms(&sim, &s));
            }
        }
        if let Some(why) = sim.broken_capability(&p.capabilities, &s) {
            return fail(Some(n), format!("capability constraint broken: {why}"), vec![]);
        }
    }
    let b: Binding = vec![];
    if !sim.holds(&p.goal, &s, &mut b.clone()) {
        let unsat = sim.unsatisfied(&p.goal, &s, &b);
        return fail(None, format!("goal not reached after {} step(s)", plan.len()), unsat);
    }
    if let Some(r) = rec {
        r.goal(&sim, &p.goal);
    }
    if let Some(x) = sim.stopped.get() {
        return Err(x);
    }
    Ok(Report {
        valid: true,
        steps: plan.len(),
        failure: None,
    })
}

/// What a step adds and deletes.
#[derive(Default)]
struct Change {
    add: Vec<Key>,
    del: Vec<Key>,
}

/// Predicates some effect names (and the derived ones): the others are static and left out
/// of a trace.
fn fluent_preds(d: &Domain, sim: &Sim) -> FxHashSet<Id> {
    let mut v = vec![];
    d.actions.iter().for_each(|a| effect_preds(&a.effect, &mut v));
    v.extend(d.axioms.iter().map(|a| a.pred.as_str()));
    v.into_iter().map(|x| sim.names.get(x)).collect()
}

/// The start situation, with its derived atoms.
fn start_state(sim: &Sim, p: &Problem) -> State {
    let mut s = State {
        set: FxHashSet::with_capacity_and_hasher(2 * p.init.len() + 8, Default::default()),
        scratch: Default::default(),
    };
    for a in &p.init {
        let k: Key = std::iter::once(sim.names.get(&a.pred))
            .chain(a.args.iter().map(|x| sim.names.get(x)))
            .collect();
        s.set.insert(k);
    }
    sim.derive(&mut s);
    s
}

impl<'a> Sim<'a> {
    /// The step's arguments bound to `a`'s parameters, or why they do not fit.
    fn bind(&self, a: &'a ActionSchema, st: &StepRef) -> Result<Binding<'a>, String> {
        if a.params.len() != st.args.len() {
            return Err(format!(
                "{} takes {} argument(s), got {}",
                a.name,
                a.params.len(),
                st.args.len()
            ));
        }
        let mut b: Binding = Vec::with_capacity(a.params.len());
        for (prm, arg) in a.params.iter().zip(&st.args) {
            let arg = lower(arg);
            let o = self.names.get(&arg);
            let Some(ty) = self.types.get(&o) else {
                return Err(format!("unknown object '{arg}'"));
            };
            if !self.d.fits(ty, &prm.ty) {
                return Err(format!("'{arg}' is not of type {}", prm.ty.join(" or ")));
            }
            b.push((&prm.name, o));
        }
        Ok(b)
    }

    /// The conjuncts of `f` that do not hold in `s`, as text.
    fn unsatisfied(&self, f: &'a Formula, s: &State, b: &Binding<'a>) -> Vec<String> {
        conjuncts(f)
            .into_iter()
            .filter(|c| !self.holds(c, s, &mut b.clone()))
            .map(|c| self.show(c, b))
            .collect()
    }
}

impl Recorder {
    /// The fluent literals of a precondition, as the trace's facts (true, false).
    fn conditions(&mut self, sim: &Sim, pre: &Formula, b: &Binding) -> (Vec<u32>, Vec<u32>) {
        let (mut pos, mut neg) = (vec![], vec![]);
        for c in conjuncts(pre) {
            let (atom, negated) = match c {
                Formula::Atom(x) => (x, false),
                Formula::Not(g) => match &**g {
                    Formula::Atom(x) => (x, true),
                    _ => continue,
                },
                _ => continue,
            };
            if !self.fluent.contains(&sim.names.get(&atom.pred)) {
                continue;
            }
            let f = self.id(sim, &sim.key(&atom.pred, &atom.args, b));
            if negated { neg.push(f) } else { pos.push(f) }
        }
        (pos, neg)
    }

    /// A step's effects in `s` (before the step): what it adds and deletes, and what it
    /// makes true and false.
    fn effects(&mut self, sim: &Sim, s: &State, change: &Change, t: &mut TraceStep) {
        for x in &change.add {
            let f = self.id(sim, x);
            t.add.push(f);
            if !s.contains(x) {
                t.made_true.push(f);
            }
        }
        for x in &change.del {
            let f = self.id(sim, x);
            t.del.push(f);
            if s.contains(x) && !change.add.contains(x) {
                t.made_false.push(f);
            }
        }
    }

    /// The derived atoms the last step made true or false (`before` and `after` sorted).
    fn derived(&mut self, sim: &Sim, before: &[Key], after: &[Key]) {
        let made_true: Vec<u32> = after
            .iter()
            .filter(|k| before.binary_search(k).is_err())
            .map(|k| self.id(sim, k))
            .collect();
        let made_false: Vec<u32> = before
            .iter()
            .filter(|k| after.binary_search(k).is_err())
            .map(|k| self.id(sim, k))
            .collect();
        if let Some(t) = self.steps.last_mut() {
            t.made_true.extend(made_true);
            t.made_false.extend(made_false);
        }
    }

    /// The goal's facts, when it is a conjunction of literals.
    fn goal(&mut self, sim: &Sim, goal: &Formula) {
        let b: Binding = vec![];
        let (mut pos, mut neg) = (vec![], vec![]);
        let mut simple = true;
        for c in conjuncts(goal) {
            match c {
                Formula::Atom(a) => pos.push(self.id(sim, &sim.key(&a.pred, &a.args, &b))),
                Formula::Not(g) => match &**g {
                    Formula::Atom(a) => neg.push(self.id(sim, &sim.key(&a.pred, &a.args, &b))),
                    _ => simple = false,
                },
                Formula::True => {}
                _ => simple = false,
            }
        }
        self.goal = simple.then_some((pos, neg));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
    use crate::engine::pddl::{parse_domain, parse_problem};

    /// Random step sequences (mostly applicable, some not) in the blocks domain and in a
    /// domain with equality, constants and negative preconditions: the lowered schemas and
    /// the interpreter give the same report and the same trace.
    #[test]
    fn lowered_schemas_agree_with_the_interpreter() {
        const EQ_DOMAIN: &str =
            "(define (domain rooms) (:requirements :strips :typing :equality :negative-preconditions)
            (:types room key) (:constants hall - room)
            (:predicates (at ?r - room) (open ?r - room) (has ?k - key) (fits ?k - key ?r - room))
            (:action move :parameters (?a ?b - room)
               :precondition (and (at ?a) (open ?b) (not (= ?a ?b)))
               :effect (and (not (at ?a)) (at ?b)))
            (:action unlock :parameters (?k - key ?r - room)
               :precondition (and (has ?k) (fits ?k ?r) (not (open ?r)))
               :effect (open ?r))
            (:action home :parameters (?a - room)
               :precondition (and (at ?a) (not (= ?a hall)))
               :effect (and (not (at ?a)) (at hall))))";
        const EQ_PROBLEM: &str = "(define (problem p) (:domain rooms) (:objects r1 r2 r3 - room k1 k2 - key)
            (:init (at hall) (open hall) (has k1) (fits k1 r1) (fits k2 r2) (fits k1 r3))
            (:goal (and (at r3) (open r1))))";
        let mut cases = vec![(parse_domain(EQ_DOMAIN).unwrap(), EQ_PROBLEM.to_string())];
        for seed in 0..6 {
            cases.push((
                parse_domain(BLOCKS_DOMAIN).unwrap(),
                blocks_problem(4 + seed as usize, seed),
            ));
        }
        let mut rng = Rng::new(7);
        let (mut compared, mut applied) = (0, 0);
        for (d, text) in &cases {
            let p = parse_problem(text, d).unwrap();
            let objects: Vec<String> = d.constants.iter().chain(&p.objects).map(|o| o.name.clone()).collect();
            let random_step = |rng: &mut Rng| {
                let a = &d.actions[rng.below(d.actions.len())];
                StepRef {
                    action: a.name.clone(),
                    args: a
                        .params
                        .iter()
                        .map(|_| objects[rng.below(objects.len())].clone())
                        .collect(),
                }
            };
            for _ in 0..8 {
                // Grow a plan step by step, keeping the steps that apply: every candidate
                // (applicable or not) is checked both ways.
                let mut plan: Vec<StepRef> = vec![];
                for _ in 0..12 {
                    for _ in 0..40 {
                        plan.push(random_step(&mut rng));
                        let (mut r1, mut r2) = (Recorder::default(), Recorder::default());
                        let b = Budget::unlimited();
                        let fast = run_with(d, &p, &plan, Some(&mut r1), true, &b).unwrap();
                        let slow = run_with(d, &p, &plan, Some(&mut r2), false, &b).unwrap();
                        assert_eq!(format!("{fast:?}"), format!("{slow:?}"), "{plan:?}");
                        assert_eq!(r1.names, r2.names);
                        assert_eq!(format!("{:?}", r1.steps), format!("{:?}", r2.steps));
                        compared += 1;
                        if fast.failure.as_ref().is_none_or(|f| f.step.is_none()) {
                            applied += 1;
                            break;
                        }
                        plan.pop();
                    }
                }
            }
        }
        assert!(
            applied > 300 && compared > applied,
            "{compared} plans compared, {applied} steps applied"
        );
    }
}
