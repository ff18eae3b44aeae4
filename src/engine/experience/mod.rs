//! Experience: a solved plan kept as the sign of a complex action — a *precedent* — and
//! reused by later tasks whose situations include its conditions.
//!
//! A precedent is generalised: the objects of the plan become roles typed by their declared
//! types (`block?0`, `block?1`), so it applies to any consistent binding. Its conditions are
//! the start facts the plan relied on, its effects the goal facts it achieved, its columns
//! the ordered actions. Reuse binds the roles by matching the effects against the new goal
//! and the conditions against the new start situation, then replays the columns, checking
//! every step against the situation as it goes.

mod bind;
mod check;
mod key;
mod replay;
mod words;

pub use bind::TaskAtoms;
pub use check::{Fault, MAX_ITEMS};
pub use key::{goal_key, shape_key};
pub use replay::{ActionIndex, Replayed, compose, reuse, reuse_lifted};
pub use words::{Filled, Piece, Template, Words};

use super::task::{ActionId, GroundTask};
use crate::engine::explain::{self, Trace};
use crate::engine::pddl::ast::{Domain, Problem};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};
use words::{placeholder, start_truth};

/// One atom over roles: a predicate and role indices.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord, utoipa::ToSchema)]
pub struct RoleAtom {
    pub pred: String,
    pub roles: Vec<u32>,
}

/// One column of a precedent's image: an action over roles.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Column {
    pub action: String,
    pub roles: Vec<u32>,
    /// The role of the acting agent (multi-agent tasks); null: I.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<u32>,
    /// Literal parameters in the agent's own terms (spatial: the direction of a move or a
    /// turn, "goal" for a move onto the goal point).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub params: Vec<String>,
    /// A coalition's message (notify or broadcast) from the `agent` role to the `roles`:
    /// kept with the plan it tells of, never replayed as an action.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub communicate: bool,
}

/// The sign of a complex action, stored structurally.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = PrecedentStructure)]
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
    /// Its id, when whoever made it already knew it (the store, which keys rows by id), so
    /// a replay need not hash the structure again. Not part of the structure.
    #[serde(skip)]
    pub known_id: KnownId,
}

/// Equality and hashing that ignore the value: for what a precedent carries beside its
/// structure (two precedents of one structure are equal whatever their marks say).
macro_rules! ignored_by_comparison {
    ($t:ty) => {
        impl PartialEq for $t {
            fn eq(&self, _: &Self) -> bool {
                true
            }
        }
        impl Eq for $t {}
        impl std::hash::Hash for $t {
            fn hash<H: std::hash::Hasher>(&self, _: &mut H) {}
        }
    };
}

/// What is known of a precedent's words: made by the engine from the plan's trace (they
/// fit), or read from outside and not yet compared with a fresh explanation (unknown), or
/// compared once on a replay (the answer). Words are used for a replay only once known to
/// fit; until then a replay is explained afresh from its trace, and the first such replay
/// settles it, so a base read again pays the comparison once per precedent, not per replay.
/// Ignored by comparison and hashing, like [`KnownId`].
#[derive(Clone, Debug, Default)]
pub struct WordsFit(std::sync::OnceLock<bool>);

impl WordsFit {
    /// Words the engine made itself from the plan's trace.
    pub fn made() -> Self {
        let w = WordsFit::default();
        let _ = w.0.set(true);
        w
    }

    /// Known to fit (made by the engine, or compared and found equal).
    pub fn fits(&self) -> bool {
        self.0.get() == Some(&true)
    }

    pub(crate) fn known(&self) -> Option<bool> {
        self.0.get().copied()
    }

    pub(crate) fn settle(&self, fits: bool) {
        let _ = self.0.set(fits);
    }
}

ignored_by_comparison!(WordsFit);

/// A precedent's id as its maker knew it: ignored by comparison and hashing, so two
/// precedents of the same structure are equal whether or not one knows its id.
#[derive(Clone, Debug, Default)]
pub struct KnownId(Option<String>);

impl KnownId {
    /// The id of a precedent with this structure, as stored (see [`precedent_id`]).
    pub fn new(id: String) -> Self {
        KnownId(Some(id))
    }
}

ignored_by_comparison!(KnownId);

/// No precedents, for a call that offers none (a slice of a type the planners accept).
pub const NO_PRECEDENTS: &[Precedent] = &[];

/// A coalition's message as a precedent keeps it: notify or broadcast, who sent it, to whom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    pub action: String,
    pub speaker: String,
    pub recipients: Vec<String>,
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

    /// [`Precedent::from_plan`] of a coalition's plan, with the message its speaker sent.
    pub fn from_plan_told(
        task: &GroundTask,
        plan: &[ActionId],
        domain: &str,
        types: &ObjectTypes,
        message: &Message,
    ) -> Option<Self> {
        if plan.iter().any(|&a| task.actions[a as usize].hidden) {
            return None;
        }
        Self::from_trace_told(&Trace::from_ground(task, plan), domain, types, Some(message))
    }

    /// Generalises a plan's trace: objects become roles in order of first mention.
    pub fn from_trace(trace: &Trace, domain: &str, types: &ObjectTypes) -> Option<Self> {
        Self::from_trace_told(trace, domain, types, None)
    }

    /// [`Precedent::from_trace`], its image ending with a coalition's message when there is one.
    fn from_trace_told(trace: &Trace, domain: &str, types: &ObjectTypes, message: Option<&Message>) -> Option<Self> {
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
        let mut columns: Vec<Column> = trace
            .steps
            .iter()
            .map(|st| Column {
                action: st.action.clone(),
                roles: st.args.iter().map(|x| role(x)).collect(),
                agent: st.actor_arg.map(|k| role(&st.args[k])),
                ..Default::default()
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
        if let Some(m) = message {
            columns.push(Column {
                action: m.action.clone(),
                roles: m.recipients.iter().map(|x| role(x)).collect(),
                agent: Some(role(&m.speaker)),
                communicate: true,
                ..Default::default()
            });
        }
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
                    goal_order: vec![],
                    fit: WordsFit::made(),
                }
            });
        let mut p = Precedent {
            domain: domain.to_string(),
            roles,
            conditions,
            effects,
            columns,
            label: String::new(),
            words: if trace.goal_neg.is_empty() { words } else { None },
            known_id: Default::default(),
        };
        let order = words::goal_order(&p);
        if let Some(w) = &mut p.words
            && !order.is_empty()
        {
            // The order holds for every binding, so the goal list can be written into the
            // summary with roles in it: a replay then fills one template, no phrases.
            w.summary = words::with_goals(&w.summary, &p.effects, &order);
        }
        Some(p)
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
        self.key_of(&self.effects)
    }

    /// The shape of some of its atoms, in its roles' types.
    fn key_of(&self, atoms: &[RoleAtom]) -> String {
        let atoms: Vec<(&str, Vec<u32>)> = atoms.iter().map(|a| (a.pred.as_str(), a.roles.clone())).collect();
        shape_key(&atoms, |r| self.role_type(r))
    }

    /// The type of role `r` (`?` for an index past the roles, which [`Precedent::check`]
    /// refuses: a key is still computed, it matches no task).
    fn role_type(&self, r: u32) -> &str {
        self.roles.get(r as usize).map_or("?", String::as_str)
    }

    /// The shape of its conditions, invariant under renaming: a task whose start has this
    /// shape in the same terms is likely the same situation (see [`shape_key`]).
    pub fn start_key(&self) -> String {
        self.key_of(&self.conditions)
    }

    /// Does any column name an acting agent?
    pub fn has_agents(&self) -> bool {
        self.columns.iter().any(|c| c.agent.is_some())
    }
}

/// A stable short id of a precedent (FNV-1a over its JSON form).
pub fn precedent_id(p: &Precedent) -> String {
    if let Some(id) = &p.known_id.0 {
        return id.clone();
    }
    structure_id(p)
}

/// The id computed from the structure, whatever id the precedent says it has.
pub fn structure_id(p: &Precedent) -> String {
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
    use std::fmt::Write;
    // "name/arity" of each predicate and "name:arity" of each action, sorted; written into
    // one buffer (every planning call with experience computes it).
    let mut buf = String::with_capacity(16 * (d.predicates.len() + d.actions.len()));
    let mut spans = Vec::with_capacity(d.predicates.len() + d.actions.len());
    for (name, sep, arity) in d
        .predicates
        .iter()
        .map(|p| (&p.name, '/', p.params.len()))
        .chain(d.actions.iter().map(|a| (&a.name, ':', a.params.len())))
    {
        let from = buf.len();
        let _ = write!(buf, "{name}{sep}{arity}");
        spans.push(from..buf.len());
    }
    spans.sort_by(|a, b| buf[a.clone()].cmp(&buf[b.clone()]));
    let mut out = String::with_capacity(d.name.len() + buf.len() + spans.len() + 2);
    out.push_str(&d.name);
    out.push('[');
    for (k, span) in spans.into_iter().enumerate() {
        if k > 0 {
            out.push(',');
        }
        out.push_str(&buf[span]);
    }
    out.push(']');
    out
}

/// What experience reads of a parsed PDDL task, worked out once per task: retrieval takes
/// its keys from it and reuse binds precedents to it (each is a walk over the task's text).
pub struct Lifted {
    pub fingerprint: String,
    pub types: ObjectTypes,
    /// `None` when the goal is not a conjunction of literals (no lifted binding).
    pub atoms: Option<TaskAtoms>,
}

impl Lifted {
    pub fn new(d: &Domain, p: &Problem) -> Self {
        let types = object_types(d, p);
        Lifted {
            fingerprint: domain_fingerprint(d),
            atoms: TaskAtoms::of_problem(p, &types),
            types,
        }
    }
}

/// Declared object types of a task (constants and objects).
pub fn object_types(d: &Domain, p: &Problem) -> ObjectTypes {
    d.constants
        .iter()
        .chain(&p.objects)
        .map(|o| (o.name.clone(), o.ty.join("|")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::pddl::parse_domain;

    /// Words read from outside (JSON) are unknown until a replay compares them with its fresh
    /// explanation: the engine's own are then confirmed (later replays use them), words
    /// that say something else are refused (every replay is explained afresh).
    #[test]
    fn words_from_outside_are_used_only_once_a_replay_confirms_them() {
        use crate::engine::validate::{StepRef, validate_traced};
        let d = parse_domain(crate::engine::generate::BLOCKS_DOMAIN).unwrap();
        let text = "(define (problem p) (:domain blocks) (:objects a b c - block)
            (:init (handempty) (on a b) (ontable b) (ontable c) (clear a) (clear c)) (:goal (and (on b c) (on a b))))";
        let p = crate::engine::pddl::parse_problem(text, &d).unwrap();
        let step = |a: &str, args: &[&str]| StepRef {
            action: a.into(),
            args: args.iter().map(|x| x.to_string()).collect(),
        };
        let plan = [
            step("unstack", &["a", "b"]),
            step("put-down", &["a"]),
            step("pick-up", &["b"]),
            step("stack", &["b", "c"]),
            step("pick-up", &["a"]),
            step("stack", &["a", "b"]),
        ];
        let (report, trace) = validate_traced(&d, &p, &plan);
        assert!(report.valid);
        let made = Precedent::from_trace(&trace.unwrap(), &domain_fingerprint(&d), &object_types(&d, &p)).unwrap();
        assert!(made.words.as_ref().unwrap().fit.fits(), "the engine's own words");
        let lifted = Lifted::new(&d, &p);
        let atoms = lifted.atoms.as_ref().unwrap();
        let read: Precedent = serde_json::from_value(serde_json::to_value(&made).unwrap()).unwrap();
        assert_eq!(read.words.as_ref().unwrap().fit.known(), None);
        let first = reuse_lifted(&d, &p, atoms, &read).unwrap();
        assert!(first.words.is_none() && first.trace.is_some(), "explained afresh");
        assert!(read.words.as_ref().unwrap().fit.fits(), "confirmed by the first replay");
        let second = reuse_lifted(&d, &p, atoms, &read).unwrap();
        assert_eq!(second.steps, plan.to_vec());
        let (sentences, _, _) = second.words.expect("the confirmed words");
        assert_eq!(sentences.len(), plan.len());
        // Words that say anything else: never confirmed, never used.
        let mut json = serde_json::to_value(&made).unwrap();
        json["words"]["steps"][1] = serde_json::json!(["I teleport ", 0, " to the moon."]);
        let lying: Precedent = serde_json::from_value(json).unwrap();
        assert!(lying.check().is_ok(), "well-formed");
        for _ in 0..2 {
            let r = reuse_lifted(&d, &p, atoms, &lying).unwrap();
            assert!(r.words.is_none() && r.trace.is_some());
            assert_eq!(r.steps, plan.to_vec());
        }
        assert_eq!(lying.words.as_ref().unwrap().fit.known(), Some(false));
    }

    /// Stored precedents name their domain by its fingerprint: the text must stay what it
    /// was (predicates and actions with their arities, sorted as text).
    #[test]
    fn the_fingerprint_is_the_sorted_list_of_signatures() {
        let d = parse_domain(
            "(define (domain dock) (:predicates (on-table ?x) (on ?x ?y) (clear ?x) (at ?x ?y ?z))
               (:action on :parameters (?x) :precondition (clear ?x) :effect (on-table ?x))
               (:action move-to :parameters (?x ?y ?z) :precondition (clear ?x) :effect (on ?x ?y)))",
        )
        .unwrap();
        assert_eq!(
            domain_fingerprint(&d),
            "dock[at/3,clear/1,move-to:3,on-table/1,on/2,on:1]"
        );
        let blocks = parse_domain(crate::engine::generate::BLOCKS_DOMAIN).unwrap();
        let mut parts: Vec<String> = blocks
            .predicates
            .iter()
            .map(|p| format!("{}/{}", p.name, p.params.len()))
            .chain(blocks.actions.iter().map(|a| format!("{}:{}", a.name, a.params.len())))
            .collect();
        parts.sort();
        assert_eq!(
            domain_fingerprint(&blocks),
            format!("{}[{}]", blocks.name, parts.join(","))
        );
    }
}
