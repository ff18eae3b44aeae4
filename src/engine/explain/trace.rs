//! A plan's trace: for each step what it needed, what it changes and what actually changed
//! when it was simulated. Explanations, causal links and precedents are made from a trace,
//! so a plan gets the same explanation whether it came from a grounded search or from a
//! precedent replayed on the parsed task without grounding.

use crate::engine::search::situation::{apply, from_facts, has, words_for};
use crate::engine::task::{ActionId, FactId, GroundTask};
use rustc_hash::FxHashMap;

/// A fact by name: predicate and arguments.
pub type Atom = (String, Vec<String>);

#[derive(Clone, Debug, Default, PartialEq)]
pub struct TraceStep {
    pub action: String,
    pub args: Vec<String>,
    /// `I`, or the acting agent's name.
    pub actor: String,
    /// Index of the argument that names the actor (left out of the phrase).
    pub actor_arg: Option<usize>,
    /// Fluent conditions (true / false) and the static effect lists.
    pub pre: Vec<FactId>,
    pub pre_neg: Vec<FactId>,
    pub add: Vec<FactId>,
    pub del: Vec<FactId>,
    /// What the simulation changed (conditional effects resolved, no-op adds left out).
    pub made_true: Vec<FactId>,
    pub made_false: Vec<FactId>,
}

/// The trace of a plan. Fact ids index `names`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    pub names: Vec<Atom>,
    pub steps: Vec<TraceStep>,
    /// Facts the goal wants true / false (for a compiled disjunctive goal, the alternative reached).
    pub goal: Vec<FactId>,
    pub goal_neg: Vec<FactId>,
    /// For a trace of a grounded task: each local fact's id in the task.
    pub origin: Vec<FactId>,
}

/// Local fact ids for atoms given by name, in order of first mention.
#[derive(Default)]
pub struct FactTable {
    ids: FxHashMap<Atom, FactId>,
    pub names: Vec<Atom>,
}

impl FactTable {
    pub fn id(&mut self, a: &Atom) -> FactId {
        if let Some(&i) = self.ids.get(a) {
            return i;
        }
        let i = self.names.len() as FactId;
        self.ids.insert(a.clone(), i);
        self.names.push(a.clone());
        i
    }
}

impl Trace {
    /// The trace of the visible steps of `plan` on a grounded task.
    pub fn from_ground(task: &GroundTask, plan: &[ActionId]) -> Self {
        let (visible, goal, goal_neg) = super::visible_plan(task, plan);
        let sy = &task.model.symbols;
        // Task facts are renumbered densely in order of mention, so a trace stays small.
        let mut local: FxHashMap<FactId, FactId> = FxHashMap::default();
        let mut names: Vec<Atom> = vec![];
        let mut origin: Vec<FactId> = vec![];
        let mut id = |f: FactId| -> FactId {
            *local.entry(f).or_insert_with(|| {
                let fa = &task.facts[f as usize];
                origin.push(f);
                names.push((
                    sy.name(fa.pred).to_string(),
                    fa.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                ));
                names.len() as FactId - 1
            })
        };
        let words = words_for(task.facts.len());
        let mut s = from_facts(&task.init, words);
        let mut next = vec![];
        let mut steps = Vec::with_capacity(visible.len());
        for &a in &visible {
            let act = &task.actions[a as usize];
            apply(task, &s, act, &mut next);
            // Only facts an effect names, and derived facts, can change: look at those, not
            // every fact.
            let touched = act
                .add
                .iter()
                .chain(&act.del)
                .chain(act.cond.iter().flat_map(|c| c.add.iter().chain(&c.del)))
                .chain(task.axioms.derived());
            let (mut made_true, mut made_false) = (vec![], vec![]);
            for &f in touched {
                match (has(&s, f), has(&next, f)) {
                    (false, true) => made_true.push(f),
                    (true, false) => made_false.push(f),
                    _ => {}
                }
            }
            made_true.sort_unstable();
            made_true.dedup();
            made_false.sort_unstable();
            made_false.dedup();
            steps.push(TraceStep {
                action: sy.name(act.name).to_string(),
                args: act.args.iter().map(|&x| sy.name(x).to_string()).collect(),
                actor: super::actor(task, a),
                actor_arg: act.agent.and_then(|ag| act.args.iter().position(|&x| x == ag)),
                pre: act.pre.iter().map(|&f| id(f)).collect(),
                pre_neg: act.pre_neg.iter().map(|&f| id(f)).collect(),
                add: act.add.iter().map(|&f| id(f)).collect(),
                del: act.del.iter().map(|&f| id(f)).collect(),
                made_true: made_true.into_iter().map(&mut id).collect(),
                made_false: made_false.into_iter().map(&mut id).collect(),
            });
            std::mem::swap(&mut s, &mut next);
        }
        let goal = goal.iter().map(|&f| id(f)).collect();
        let goal_neg = goal_neg.iter().map(|&f| id(f)).collect();
        Trace {
            names,
            steps,
            goal,
            goal_neg,
            origin,
        }
    }

    /// "unstack b a": the action's words and its arguments, the actor's own name left out.
    pub fn phrase(&self, i: usize) -> String {
        let st = &self.steps[i];
        let mut s = st.action.replace('-', " ");
        for (k, x) in st.args.iter().enumerate() {
            if Some(k) != st.actor_arg {
                s.push(' ');
                s.push_str(x);
            }
        }
        s
    }

    pub fn fact(&self, f: FactId) -> String {
        let (pred, args) = &self.names[f as usize];
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        super::fact_phrase(pred, &args)
    }

    /// Every fact's phrase, each predicate's words worked out once.
    pub fn phrases(&self) -> Vec<String> {
        let mut shapes: FxHashMap<(&str, usize), super::words::Shape> = FxHashMap::default();
        self.names
            .iter()
            .map(|(pred, args)| {
                shapes
                    .entry((pred.as_str(), args.len()))
                    .or_insert_with(|| super::words::Shape::of(pred, args.len()))
                    .render(args)
            })
            .collect()
    }
}
