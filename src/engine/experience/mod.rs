//! Experience: a solved plan kept as the sign of a complex action — a *precedent* — and
//! reused by later tasks whose situations include its conditions.
//!
//! A precedent is generalised: the objects of the plan become roles typed by their declared
//! types (`block?0`, `block?1`), so it applies to any consistent binding. Its conditions are
//! the start facts the plan relied on, its effects the goal facts it achieved, its columns
//! the ordered actions. Reuse binds the roles by matching the effects against the new goal
//! and the conditions against the new start situation, then replays the columns, checking
//! every step against the situation as it goes.

mod key;

pub use key::{goal_key, shape_key};

use super::task::{ActionId, GroundTask};
use crate::engine::explain::{self, Trace};
use crate::engine::pddl::ast::{Domain, Formula, Problem, Term};
use crate::engine::search::situation::{applicable, apply, from_facts, has, words_for};
use crate::engine::validate::{self, Report, StepRef};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// One atom over roles: a predicate and role indices.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
pub struct RoleAtom {
    pub pred: String,
    pub roles: Vec<u32>,
}

/// One column of a precedent's image: an action over roles.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Column {
    pub action: String,
    pub roles: Vec<u32>,
    /// The role of the acting agent (multi-agent tasks); none = I.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<u32>,
    /// Literal parameters in the agent's own terms (spatial: the direction of a move or a
    /// turn, "goal" for a move onto the goal point).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub params: Vec<String>,
}

/// The sign of a complex action, stored structurally.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Precedent {
    /// The domain's fingerprint (its predicates and actions); only tasks of that domain use it.
    pub domain: String,
    /// Role types, by role index (the object's declared type).
    pub roles: Vec<String>,
    /// Meaning, cause part: the start facts the plan used.
    pub conditions: Vec<RoleAtom>,
    /// Meaning, effect part: the goal facts the plan achieved.
    pub effects: Vec<RoleAtom>,
    /// Image: the ordered actions.
    pub columns: Vec<Column>,
    /// For a precedent of part of a plan (a sub-plan), what that part achieves; empty for a
    /// whole plan.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    /// The plan's explanation in role terms (part of its image), for replays that meet the
    /// facts it touches as the original did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub words: Option<Words>,
}

/// A whole plan's explanation with roles for objects: its sentences, its summary and its
/// sub-plans' labels, each a [`Template`]. It holds for a replay whose start situation agrees
/// with the original's on every fact the plan touches (`touched`, with the truth each had at
/// the start): the replay then runs through the same situations, up to the renaming, and its
/// causal links and so its words are the same.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Words {
    pub steps: Vec<Template>,
    pub summary: Template,
    pub parts: Vec<(usize, usize, Template)>,
    pub touched: Vec<(RoleAtom, bool)>,
}

/// Text with roles in it: `["I unstack ", 0, " ", 1, "."]` (a number is a role's index).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Template(pub Vec<Piece>);

#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Piece {
    Text(String),
    Role(u32),
}

/// Marks around a role's index while a template is being written (control characters, which
/// no name or phrase holds).
const OPEN: char = '\u{1}';
const CLOSE: char = '\u{2}';

/// Role k written into text that becomes a template.
fn placeholder(k: u32) -> String {
    format!("{OPEN}{k}{CLOSE}")
}

impl Template {
    /// The template of text holding [`placeholder`]s.
    fn parse(text: &str) -> Self {
        let mut pieces = vec![];
        let mut parts = text.split(OPEN);
        if let Some(first) = parts.next().filter(|t| !t.is_empty()) {
            pieces.push(Piece::Text(first.to_string()));
        }
        for part in parts {
            let (k, rest) = part.split_once(CLOSE).unwrap_or(("", part));
            if let Ok(k) = k.parse::<u32>() {
                pieces.push(Piece::Role(k));
            }
            if !rest.is_empty() {
                pieces.push(Piece::Text(rest.to_string()));
            }
        }
        Template(pieces)
    }

    /// The text with each role's object.
    pub fn fill(&self, binding: &[String]) -> String {
        let mut out = String::with_capacity(128);
        for piece in &self.0 {
            match piece {
                Piece::Text(t) => out.push_str(t),
                Piece::Role(k) => out.push_str(binding.get(*k as usize).map_or("?", String::as_str)),
            }
        }
        out
    }
}

/// A precedent's words filled for a binding: sentences, summary, sub-plans (from, to, label).
pub type Filled = (Vec<String>, String, Vec<(usize, usize, String)>);

impl Words {
    /// The explanation of `p` for a binding: (sentences, summary, sub-plans). The summary's
    /// goal list is made from the effects, ordered as a fresh explanation orders it.
    pub fn fill(&self, p: &Precedent, binding: &[String]) -> Filled {
        let mut first: Vec<Option<usize>> = vec![None; p.roles.len()];
        let mut n = 0;
        for &r in p.columns.iter().flat_map(|c| c.roles.iter()) {
            if first[r as usize].is_none() {
                first[r as usize] = Some(n);
                n += 1;
            }
        }
        let goals: Vec<(String, String)> = p
            .effects
            .iter()
            .map(|e| {
                let args: Vec<&str> = e.roles.iter().map(|&r| binding[r as usize].as_str()).collect();
                (
                    explain::place_key(&e.pred, e.roles.iter().map(|&r| first[r as usize])),
                    explain::fact_phrase(&e.pred, &args),
                )
            })
            .collect();
        (
            self.steps.iter().map(|t| t.fill(binding)).collect(),
            self.summary
                .fill(binding)
                .replace(explain::GOALS, &explain::goal_list(goals)),
            self.parts.iter().map(|(a, b, t)| (*a, *b, t.fill(binding))).collect(),
        )
    }
}

/// Each fact's truth at the start of a trace, as far as the steps reveal it (a goal fact no
/// step touches held all along).
fn start_truth(trace: &Trace) -> Vec<bool> {
    let mut known: Vec<Option<bool>> = vec![None; trace.names.len()];
    let mut set = |f: u32, v: bool| {
        let k = &mut known[f as usize];
        if k.is_none() {
            *k = Some(v);
        }
    };
    for st in &trace.steps {
        st.pre.iter().for_each(|&f| set(f, true));
        st.pre_neg.iter().for_each(|&f| set(f, false));
        // Changed by the step: it was the opposite before; named but unchanged: as named.
        st.made_true.iter().for_each(|&f| set(f, false));
        st.made_false.iter().for_each(|&f| set(f, true));
        st.add.iter().for_each(|&f| set(f, true));
        st.del.iter().for_each(|&f| set(f, false));
    }
    known.into_iter().map(|k| k.unwrap_or(true)).collect()
}

/// Typing information the generaliser needs: each object's declared type.
pub type ObjectTypes = FxHashMap<String, String>;

impl Precedent {
    /// Generalises a solved plan of `task` into a precedent.
    pub fn from_plan(task: &GroundTask, plan: &[ActionId], domain: &str, types: &ObjectTypes) -> Option<Self> {
        if plan.iter().any(|&a| task.actions[a as usize].hidden) {
            return None;
        }
        Self::from_trace(&Trace::from_ground(task, plan), domain, types)
    }

    /// Generalises a plan's trace: objects become roles in order of first mention.
    pub fn from_trace(trace: &Trace, domain: &str, types: &ObjectTypes) -> Option<Self> {
        if trace.steps.is_empty() {
            return None;
        }
        let mut role_of: FxHashMap<String, u32> = FxHashMap::default();
        let mut roles: Vec<String> = vec![];
        let mut role = |name: &str| -> u32 {
            *role_of.entry(name.to_string()).or_insert_with(|| {
                roles.push(types.get(name).cloned().unwrap_or_else(|| "object".into()));
                roles.len() as u32 - 1
            })
        };
        let columns: Vec<Column> = trace
            .steps
            .iter()
            .map(|st| Column {
                action: st.action.clone(),
                roles: st.args.iter().map(|x| role(x)).collect(),
                agent: st.actor_arg.map(|k| role(&st.args[k])),
                params: vec![],
            })
            .collect();
        let links = explain::links(trace);
        let mut atom = |f: u32| {
            let (pred, args) = &trace.names[f as usize];
            RoleAtom {
                pred: pred.clone(),
                roles: args.iter().map(|x| role(x)).collect(),
            }
        };
        let mut conditions: Vec<RoleAtom> = links
            .supports
            .iter()
            .flatten()
            .filter(|(_, p)| p.is_none())
            .map(|&(f, _)| atom(f))
            .collect();
        conditions.sort();
        conditions.dedup();
        let mut effects: Vec<RoleAtom> = trace.goal.iter().map(|&f| atom(f)).collect();
        effects.sort();
        effects.dedup();
        // The explanation in role terms, for a single agent's plan (a coalition's names its
        // agents, which the replay binds differently).
        let touched_atoms: Vec<RoleAtom> = (0..trace.names.len() as u32).map(&mut atom).collect();
        let words = trace
            .steps
            .iter()
            .all(|st| st.actor_arg.is_none() && st.actor == "I")
            .then(|| {
                let truth = start_truth(trace);
                let touched = touched_atoms.into_iter().zip(truth).collect();
                let placeholder = |x: &String| placeholder(role_of[x]);
                let role_trace = Trace {
                    names: trace
                        .names
                        .iter()
                        .map(|(p, args)| (p.clone(), args.iter().map(placeholder).collect()))
                        .collect(),
                    steps: trace
                        .steps
                        .iter()
                        .map(|st| explain::TraceStep {
                            args: st.args.iter().map(placeholder).collect(),
                            ..st.clone()
                        })
                        .collect(),
                    goal: trace.goal.clone(),
                    goal_neg: trace.goal_neg.clone(),
                    origin: vec![],
                };
                let e = explain::explain_all(&role_trace);
                Words {
                    steps: e.steps.iter().map(|t| Template::parse(t)).collect(),
                    summary: Template::parse(&e.frame),
                    parts: e.parts.iter().map(|(a, b, t)| (*a, *b, Template::parse(t))).collect(),
                    touched,
                }
            });
        Some(Precedent {
            domain: domain.to_string(),
            roles,
            conditions,
            effects,
            columns,
            label: String::new(),
            words: if trace.goal_neg.is_empty() { words } else { None },
        })
    }

    /// Precedents of the parts of a plan: each range of steps (1-based, inclusive) with the
    /// goal facts it achieves; its conditions are what it used of the situation before it.
    pub fn parts_of(trace: &Trace, ranges: &[(usize, usize, String)], domain: &str, types: &ObjectTypes) -> Vec<Self> {
        let links = explain::links(trace);
        ranges
            .iter()
            .filter(|(from, to, _)| {
                *from >= 1 && from < to && *to <= trace.steps.len() && to - from + 1 < trace.steps.len()
            })
            .filter_map(|(from, to, label)| {
                let goal: Vec<u32> = (from - 1..*to)
                    .flat_map(|i| links.achieves[i].iter().copied())
                    .collect();
                if goal.is_empty() {
                    return None;
                }
                let part = Trace {
                    names: trace.names.clone(),
                    steps: trace.steps[from - 1..*to].to_vec(),
                    goal,
                    goal_neg: vec![],
                    origin: vec![],
                };
                let mut p = Self::from_trace(&part, domain, types)?;
                p.label = label.clone();
                p.words = None;
                Some(p)
            })
            .collect()
    }

    /// Is this the precedent of a part of a plan?
    pub fn is_part(&self) -> bool {
        !self.label.is_empty()
    }

    /// The signs its effects name (for the retrieval index).
    pub fn keys(&self) -> Vec<String> {
        let mut k: Vec<String> = self.effects.iter().map(|a| a.pred.clone()).collect();
        k.sort();
        k.dedup();
        k
    }

    /// The shape of its effects, invariant under renaming (see [`goal_key`]).
    pub fn goal_key(&self) -> String {
        let atoms: Vec<(&str, Vec<u32>)> = self
            .effects
            .iter()
            .map(|a| (a.pred.as_str(), a.roles.clone()))
            .collect();
        shape_key(&atoms, |r| self.roles[r as usize].as_str())
    }

    /// Does any column name an acting agent?
    pub fn has_agents(&self) -> bool {
        self.columns.iter().any(|c| c.agent.is_some())
    }
}

/// A stable short id of a precedent (FNV-1a over its JSON form).
pub fn precedent_id(p: &Precedent) -> String {
    /// The precedent's structure: everything but its words (an explanation of the same
    /// complex action, which a newer engine may phrase differently). Same JSON as before
    /// words existed, so ids stay what they were.
    #[derive(Serialize)]
    struct Structure<'a> {
        domain: &'a str,
        roles: &'a [String],
        conditions: &'a [RoleAtom],
        effects: &'a [RoleAtom],
        columns: &'a [Column],
        #[serde(skip_serializing_if = "str::is_empty")]
        label: &'a str,
    }
    /// Hashes the JSON bytes as they are written, without building the text.
    struct Fnv(u64);
    impl std::io::Write for Fnv {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            for &b in buf {
                self.0 ^= b as u64;
                self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
            }
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let structure = Structure {
        domain: &p.domain,
        roles: &p.roles,
        conditions: &p.conditions,
        effects: &p.effects,
        columns: &p.columns,
        label: &p.label,
    };
    serde_json::to_writer(&mut h, &structure).expect("precedents serialise");
    format!("p{:016x}", h.0)
}

/// The fingerprint of a domain: its predicates and actions with their arities, so that a
/// precedent only meets tasks of the same domain.
pub fn domain_fingerprint(d: &Domain) -> String {
    let mut parts: Vec<String> = d
        .predicates
        .iter()
        .map(|p| format!("{}/{}", p.name, p.params.len()))
        .collect();
    parts.extend(d.actions.iter().map(|a| format!("{}:{}", a.name, a.params.len())));
    parts.sort();
    format!("{}[{}]", d.name, parts.join(","))
}

/// Declared object types of a task (constants and objects).
pub fn object_types(d: &Domain, p: &Problem) -> ObjectTypes {
    d.constants
        .iter()
        .chain(&p.objects)
        .map(|o| (o.name.clone(), o.ty.join("|")))
        .collect()
}

/// Most role bindings tried (and replayed) per precedent.
const BINDING_BUDGET: i64 = 64;

/// Ground actions by (name, args), so a column bound to objects finds its action.
pub struct ActionIndex(FxHashMap<(String, Vec<String>), ActionId>);

impl ActionIndex {
    pub fn new(task: &GroundTask) -> Self {
        let sy = &task.model.symbols;
        ActionIndex(
            task.actions
                .iter()
                .enumerate()
                .filter(|(_, a)| !a.hidden)
                .map(|(i, a)| {
                    (
                        (
                            sy.name(a.name).to_string(),
                            a.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                        ),
                        i as ActionId,
                    )
                })
                .collect(),
        )
    }
}

impl ActionIndex {
    pub fn get(&self, action: &str, args: &[String]) -> Option<ActionId> {
        self.0.get(&(action.to_string(), args.to_vec())).copied()
    }
}

/// A task as the binder sees it: objects by dense id with their types, goal atoms, and the
/// start atoms grouped by predicate (sorted, for a deterministic order of candidates).
pub struct TaskAtoms {
    ids: FxHashMap<String, u32>,
    /// Negative literals of the goal (they bind nothing; the replay checks them).
    goal_neg: usize,
    objects: Vec<String>,
    obj_types: Vec<String>,
    goal: Vec<(String, Vec<u32>)>,
    start: FxHashMap<String, Vec<Vec<u32>>>,
    start_len: usize,
}

impl TaskAtoms {
    pub(crate) fn build<'a>(
        types: &ObjectTypes,
        goal: impl Iterator<Item = (String, Vec<&'a str>)>,
        start: impl Iterator<Item = (String, Vec<&'a str>)>,
    ) -> Self {
        let mut t = TaskAtoms {
            ids: FxHashMap::default(),
            goal_neg: 0,
            objects: vec![],
            obj_types: vec![],
            goal: vec![],
            start: FxHashMap::default(),
            start_len: 0,
        };
        let mut ids: FxHashMap<&str, u32> = FxHashMap::default();
        let mut id = |t: &mut TaskAtoms, name: &'a str| -> u32 {
            *ids.entry(name).or_insert_with(|| {
                t.objects.push(name.to_string());
                t.obj_types
                    .push(types.get(name).cloned().unwrap_or_else(|| "object".into()));
                t.objects.len() as u32 - 1
            })
        };
        for (pred, args) in goal {
            let args = args.into_iter().map(|a| id(&mut t, a)).collect();
            t.goal.push((pred, args));
        }
        for (pred, args) in start {
            let args = args.into_iter().map(|a| id(&mut t, a)).collect();
            t.start.entry(pred).or_default().push(args);
            t.start_len += 1;
        }
        for v in t.start.values_mut() {
            v.sort_unstable();
            v.dedup();
        }
        t.ids = ids.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
        t
    }

    /// Does the start situation hold this atom (by object names)?
    fn start_has(&self, pred: &str, args: &[&str]) -> bool {
        let ids: Option<Vec<u32>> = args.iter().map(|a| self.ids.get(*a).copied()).collect();
        ids.is_some_and(|ids| self.in_start(pred, &ids))
    }

    /// From a parsed problem; `None` when the goal is not a conjunction of literals (only
    /// its positive atoms bind roles; the replay checks the rest).
    pub fn of_problem(p: &Problem, types: &ObjectTypes) -> Option<Self> {
        let mut goal = vec![];
        let mut neg = 0;
        for c in conjuncts(&p.goal) {
            match c {
                Formula::Atom(a) => goal.push((
                    a.pred.clone(),
                    a.args
                        .iter()
                        .map(|t| match t {
                            Term::Var(v) | Term::Const(v) => v.as_str(),
                        })
                        .collect(),
                )),
                Formula::Not(g) if matches!(**g, Formula::Atom(_)) => neg += 1,
                Formula::True => {}
                _ => return None,
            }
        }
        let start = p
            .init
            .iter()
            .map(|a| (a.pred.clone(), a.args.iter().map(String::as_str).collect()));
        let mut t = Self::build(types, goal.into_iter(), start);
        t.goal_neg = neg;
        Some(t)
    }

    fn of_ground(task: &GroundTask, types: &ObjectTypes) -> Self {
        let sy = &task.model.symbols;
        let fact_atom = |f: &u32| {
            let fa = &task.facts[*f as usize];
            (
                sy.name(fa.pred).to_string(),
                fa.args.iter().map(|&x| sy.name(x)).collect::<Vec<_>>(),
            )
        };
        Self::build(types, task.goal.iter().map(fact_atom), task.init.iter().map(fact_atom))
    }

    /// The predicates the goal names.
    pub fn goal_preds(&self) -> Vec<String> {
        self.goal.iter().map(|(p, _)| p.clone()).collect()
    }

    /// The renaming-invariant shape of the goal's positive atoms (matches [`Precedent::goal_key`]).
    pub fn goal_key(&self) -> String {
        let atoms: Vec<(&str, Vec<u32>)> = self.goal.iter().map(|(p, a)| (p.as_str(), a.clone())).collect();
        shape_key(&atoms, |o| self.obj_types[o as usize].as_str())
    }

    fn in_start(&self, pred: &str, args: &[u32]) -> bool {
        self.start
            .get(pred)
            .is_some_and(|v| v.binary_search_by(|x| x.as_slice().cmp(args)).is_ok())
    }
}

fn conjuncts(f: &Formula) -> Vec<&Formula> {
    match f {
        Formula::And(gs) => gs.iter().flat_map(conjuncts).collect(),
        g => vec![g],
    }
}

/// Calls `replay` with each consistent binding of `p`'s roles to objects of the task (goal
/// atoms first, then start atoms for the roles the goal leaves open), until it returns true
/// or the budgets run out.
fn for_each_binding(p: &Precedent, t: &TaskAtoms, replay: &mut dyn FnMut(&[String]) -> bool) {
    // Every goal fact must be one of the precedent's effects under the binding: a cheap test
    // on predicate counts first, so most precedents are turned away before any binding.
    if t.goal.len() > p.effects.len() || p.conditions.len() > t.start_len {
        return;
    }
    let mut need: FxHashMap<&str, i64> = FxHashMap::default();
    for (pred, _) in &t.goal {
        *need.entry(pred.as_str()).or_default() += 1;
    }
    for e in &p.effects {
        if let Some(n) = need.get_mut(e.pred.as_str()) {
            *n -= 1;
        }
    }
    if need.values().any(|&n| n > 0) {
        return;
    }
    let mut b = Binder {
        p,
        t,
        steps: 0,
        budget: BINDING_BUDGET,
        role_obj: vec![None; p.roles.len()],
        obj_used: vec![false; t.objects.len()],
        replay,
    };
    b.goals(0);
}

/// Like [`for_each_binding`] for a part: each of `p`'s effects must bind to one of the
/// task's goal atoms (the part achieves some of the goal), its conditions to the situation.
fn for_each_part_binding(p: &Precedent, t: &TaskAtoms, replay: &mut dyn FnMut(&[String]) -> bool) {
    if p.effects.len() > t.goal.len() || p.conditions.len() > t.start_len {
        return;
    }
    let mut b = Binder {
        p,
        t,
        steps: 0,
        budget: BINDING_BUDGET,
        role_obj: vec![None; p.roles.len()],
        obj_used: vec![false; t.objects.len()],
        replay,
    };
    b.effects_into_goal(0);
}

/// The search for a binding: roles to distinct objects of the right type.
struct Binder<'a> {
    p: &'a Precedent,
    t: &'a TaskAtoms,
    steps: u32,
    budget: i64,
    role_obj: Vec<Option<u32>>,
    obj_used: Vec<bool>,
    replay: &'a mut dyn FnMut(&[String]) -> bool,
}

impl Binder<'_> {
    /// Counts a matching step; true = out of budget (stop).
    fn tick(&mut self) -> bool {
        self.steps += 1;
        self.steps > MATCH_BUDGET
    }

    /// Binds the roles of `a` to `args`; returns the roles newly bound, or None on a clash.
    fn unify(&mut self, roles: &[u32], args: &[u32]) -> Option<Vec<u32>> {
        let mut fresh = vec![];
        for (&r, &o) in roles.iter().zip(args) {
            match self.role_obj[r as usize] {
                Some(x) if x != o => {
                    self.undo(&fresh);
                    return None;
                }
                Some(_) => {}
                None => {
                    // Distinct roles stand for distinct objects, of the role's type.
                    if self.obj_used[o as usize] || self.t.obj_types[o as usize] != self.p.roles[r as usize] {
                        self.undo(&fresh);
                        return None;
                    }
                    self.role_obj[r as usize] = Some(o);
                    self.obj_used[o as usize] = true;
                    fresh.push(r);
                }
            }
        }
        Some(fresh)
    }

    fn undo(&mut self, fresh: &[u32]) {
        for &r in fresh {
            if let Some(o) = self.role_obj[r as usize].take() {
                self.obj_used[o as usize] = false;
            }
        }
    }

    fn goals(&mut self, i: usize) -> bool {
        if i == self.t.goal.len() {
            return self.conditions(0);
        }
        if self.tick() {
            return true;
        }
        let (pred, args) = &self.t.goal[i];
        let p = self.p;
        for e in p
            .effects
            .iter()
            .filter(|e| &e.pred == pred && e.roles.len() == args.len())
        {
            if let Some(fresh) = self.unify(&e.roles, args) {
                if self.goals(i + 1) {
                    return true;
                }
                self.undo(&fresh);
            }
        }
        false
    }

    fn effects_into_goal(&mut self, i: usize) -> bool {
        let p = self.p;
        if i == p.effects.len() {
            return self.conditions(0);
        }
        if self.tick() {
            return true;
        }
        let e = &p.effects[i];
        let t = self.t;
        for (_, args) in t
            .goal
            .iter()
            .filter(|(pred, a)| *pred == e.pred && a.len() == e.roles.len())
        {
            if let Some(fresh) = self.unify(&e.roles, args) {
                if self.effects_into_goal(i + 1) {
                    return true;
                }
                self.undo(&fresh);
            }
        }
        false
    }

    fn conditions(&mut self, i: usize) -> bool {
        let p = self.p;
        if i == p.conditions.len() {
            return self.rest(0);
        }
        if self.tick() {
            return true;
        }
        let c = &p.conditions[i];
        let bound: Option<Vec<u32>> = c.roles.iter().map(|&r| self.role_obj[r as usize]).collect();
        if let Some(args) = bound {
            return self.t.in_start(&c.pred, &args) && self.conditions(i + 1);
        }
        let Some(cands) = self.t.start.get(&c.pred) else {
            return false;
        };
        for args in cands.iter().filter(|a| a.len() == c.roles.len()) {
            if let Some(fresh) = self.unify(&c.roles, args) {
                if self.conditions(i + 1) {
                    return true;
                }
                self.undo(&fresh);
            }
        }
        false
    }

    /// Roles neither the goal nor the conditions fix: any unused object of their type.
    fn rest(&mut self, r: usize) -> bool {
        if r == self.role_obj.len() {
            // Each full binding costs a replay; give up on a precedent after a few.
            self.budget -= 1;
            if self.budget < 0 {
                return true;
            }
            let names: Vec<String> = self
                .role_obj
                .iter()
                .map(|o| self.t.objects[o.expect("bound") as usize].clone())
                .collect();
            return (self.replay)(&names);
        }
        if self.role_obj[r].is_some() {
            return self.rest(r + 1);
        }
        if self.tick() {
            return true;
        }
        for o in 0..self.t.objects.len() as u32 {
            if let Some(fresh) = self.unify(&[r as u32], &[o]) {
                if self.rest(r + 1) {
                    return true;
                }
                self.undo(&fresh);
            }
        }
        false
    }
}

/// The precedent's columns with its roles bound.
fn bound_steps(p: &Precedent, b: &[String]) -> Vec<StepRef> {
    p.columns
        .iter()
        .map(|c| StepRef {
            action: c.action.clone(),
            args: c.roles.iter().map(|&r| b[r as usize].clone()).collect(),
        })
        .collect()
}

/// A precedent replayed on a parsed task: its steps, the validator's report and the trace.
pub struct Replayed {
    pub steps: Vec<StepRef>,
    pub report: Report,
    /// The precedent's words filled for this binding (sentences, summary, sub-plans), or
    /// the replay's trace to explain it afresh.
    pub words: Option<Filled>,
    pub trace: Option<Trace>,
}

/// Tries to apply `p` to a parsed task without grounding it: binds the roles and replays the
/// columns in the independent validator, which checks every step against the situation as
/// it goes. Returns the replay when it reaches the goal.
pub fn reuse_lifted(d: &Domain, prob: &Problem, t: &TaskAtoms, p: &Precedent) -> Option<Replayed> {
    let mut out = None;
    for_each_binding(p, t, &mut |b| {
        let steps = bound_steps(p, b);
        // The precedent's own words hold when the start agrees with the original's on every
        // fact the plan touches and the goal is the precedent's: then only the check of every
        // step is left to do.
        if let Some(w) = p
            .words
            .as_ref()
            .filter(|_| t.goal.len() == p.effects.len() && t.goal_neg == 0)
            && w.touched.iter().all(|(a, was)| {
                let args: Vec<&str> = a.roles.iter().map(|&r| b[r as usize].as_str()).collect();
                t.start_has(&a.pred, &args) == *was
            })
        {
            let report = validate::validate(d, prob, &steps);
            if report.valid {
                out = Some(Replayed {
                    steps,
                    report,
                    words: Some(w.fill(p, b)),
                    trace: None,
                });
            }
            return out.is_some();
        }
        let (report, trace) = validate::validate_traced(d, prob, &steps);
        match trace {
            Some(trace) if report.valid => {
                out = Some(Replayed {
                    steps,
                    report,
                    words: None,
                    trace: Some(trace),
                });
                true
            }
            _ => false,
        }
    });
    out
}

/// Tries to apply `p` to a grounded task: binds its roles and replays its columns, checking
/// each step. Returns the plan when the replay reaches the task's goal.
pub fn reuse(task: &GroundTask, index: &ActionIndex, p: &Precedent, types: &ObjectTypes) -> Option<Vec<ActionId>> {
    let t = TaskAtoms::of_ground(task, types);
    let words = words_for(task.facts.len());
    let mut result = None;
    for_each_binding(p, &t, &mut |b| {
        let mut s = from_facts(&task.init, words);
        let mut next = vec![];
        let mut plan = vec![];
        for st in bound_steps(p, b) {
            let Some(a) = index.get(&st.action, &st.args) else {
                return false;
            };
            let act = &task.actions[a as usize];
            if !applicable(&s, act) {
                return false;
            }
            apply(&s, act, &mut next);
            std::mem::swap(&mut s, &mut next);
            plan.push(a);
        }
        let ok = task.goal.iter().all(|&f| has(&s, f)) && task.goal_neg.iter().all(|&f| !has(&s, f));
        if ok {
            result = Some(plan);
        }
        ok
    });
    result
}

/// Parts of earlier plans chained from the start situation of a grounded task: each part
/// whose conditions the current situation includes and whose effects are goal facts not yet
/// true is replayed (every step checked); goal facts already reached must stay true. Returns
/// the steps and, per part used, its index in `parts` and how many steps it gave.
pub fn compose(
    task: &GroundTask,
    index: &ActionIndex,
    parts: &[&Precedent],
    types: &ObjectTypes,
) -> (Vec<ActionId>, Vec<(usize, usize)>) {
    let words = words_for(task.facts.len());
    let mut s = from_facts(&task.init, words);
    let mut plan: Vec<ActionId> = vec![];
    let mut used: Vec<(usize, usize)> = vec![];
    let sy = &task.model.symbols;
    let atom = |f: u32| {
        let fa = &task.facts[f as usize];
        (
            sy.name(fa.pred).to_string(),
            fa.args.iter().map(|&x| sy.name(x)).collect::<Vec<_>>(),
        )
    };
    loop {
        let open_goal: Vec<u32> = task.goal.iter().copied().filter(|&f| !has(&s, f)).collect();
        if open_goal.is_empty() {
            break;
        }
        let reached: Vec<u32> = task.goal.iter().copied().filter(|&f| has(&s, f)).collect();
        let now: Vec<u32> = crate::engine::search::situation::true_facts(&s).collect();
        let t = TaskAtoms::build(types, open_goal.iter().map(|&f| atom(f)), now.iter().map(|&f| atom(f)));
        let mut progressed = false;
        for (k, p) in parts.iter().enumerate() {
            if used.iter().any(|&(u, _)| u == k) {
                continue;
            }
            let mut got: Option<(Vec<ActionId>, Vec<u64>)> = None;
            for_each_part_binding(p, &t, &mut |b| {
                let mut cur = s.clone();
                let mut next = vec![];
                let mut steps = vec![];
                for st in bound_steps(p, b) {
                    let Some(a) = index.get(&st.action, &st.args) else {
                        return false;
                    };
                    let act = &task.actions[a as usize];
                    if !applicable(&cur, act) {
                        return false;
                    }
                    apply(&cur, act, &mut next);
                    std::mem::swap(&mut cur, &mut next);
                    steps.push(a);
                }
                let gained = open_goal.iter().any(|&f| has(&cur, f));
                let kept = reached.iter().all(|&f| has(&cur, f));
                if gained && kept {
                    got = Some((steps, cur));
                }
                gained && kept
            });
            if let Some((steps, cur)) = got {
                used.push((k, steps.len()));
                plan.extend(steps);
                s = cur;
                progressed = true;
                break;
            }
        }
        if !progressed {
            break;
        }
    }
    (plan, used)
}

/// Most matching steps per precedent: past it the precedent is given up.
const MATCH_BUDGET: u32 = 2_000;
