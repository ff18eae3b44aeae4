//! The grounded task the search runs on: every fact and action keeps the sign-model matrix
//! it stands for, so explanations and precedents can always go back to signs.

use super::axioms::Axioms;
use super::sign::{EventSpec, Link, MatrixId, Network, SignKind, WorldModel};
use super::symbol::Sym;

/// Dense index of a fluent ground fact (an event "on b a").
pub type FactId = u32;
/// Dense index of a ground action (an action sign's meaning for one binding of its roles).
pub type ActionId = u32;

#[derive(Clone, Debug)]
pub struct Fact {
    pub pred: Sym,
    pub args: Box<[Sym]>,
    /// The fact's personal-meaning matrix (of its predicate sign).
    pub matrix: MatrixId,
}

/// An effect that happens only when its extra condition holds (from `when`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CondEffect {
    pub pre: Vec<FactId>,
    pub pre_neg: Vec<FactId>,
    pub add: Vec<FactId>,
    pub del: Vec<FactId>,
}

#[derive(Clone, Debug)]
pub struct GroundAction {
    /// Index of the schema in the domain's action list.
    pub schema: u32,
    pub name: Sym,
    pub args: Box<[Sym]>,
    /// The acting agent (multi-agent tasks), else `None` (= I).
    pub agent: Option<Sym>,
    pub pre: Vec<FactId>,
    pub pre_neg: Vec<FactId>,
    pub add: Vec<FactId>,
    pub del: Vec<FactId>,
    pub cond: Vec<CondEffect>,
    /// The action's personal-meaning matrix.
    pub matrix: MatrixId,
    /// Compiled helper (disjunctive goal); never shown in a plan.
    pub hidden: bool,
    /// What the action adds to the plan's cost: its `total-cost` increase under
    /// `(:metric minimize (total-cost))`, else 1 (hidden helpers: 0).
    pub cost: u64,
}

#[derive(Clone, Debug)]
pub struct GroundTask {
    pub domain: String,
    pub problem: String,
    pub model: WorldModel,
    pub facts: Vec<Fact>,
    pub actions: Vec<GroundAction>,
    /// Fluent facts of the start situation, sorted.
    pub init: Vec<FactId>,
    /// Facts the goal requires true / false.
    pub goal: Vec<FactId>,
    pub goal_neg: Vec<FactId>,
    /// The start and goal situations as meaning matrices.
    pub start_situation: MatrixId,
    pub goal_situation: MatrixId,
    /// Agents of a multi-agent task, in declaration order; the first is `I`.
    pub agents: Vec<Sym>,
    /// The goal can be proven unreachable during grounding.
    pub trivially_unsolvable: bool,
    pub static_facts: usize,
    /// Rules of the derived predicates (none for most tasks).
    pub axioms: Axioms,
}

impl GroundTask {
    pub fn fact_name(&self, f: FactId) -> String {
        let fact = &self.facts[f as usize];
        let mut s = format!("({}", self.model.symbols.name(fact.pred));
        for a in fact.args.iter() {
            s.push(' ');
            s.push_str(self.model.symbols.name(*a));
        }
        s.push(')');
        s
    }

    pub fn action_name(&self, a: ActionId) -> String {
        let act = &self.actions[a as usize];
        let mut s = format!("({}", self.model.symbols.name(act.name));
        for x in act.args.iter() {
            s.push(' ');
            s.push_str(self.model.symbols.name(*x));
        }
        s.push(')');
        s
    }

    /// Materialises a situation (a set of true facts) as the meaning of a new situation sign,
    /// one event per fact, so that sign operations (`includes`) can be applied to it.
    pub fn situation_meaning(&mut self, name: &str, facts: impl IntoIterator<Item = FactId>) -> MatrixId {
        let sign = self.model.add_sign(name, SignKind::Situation);
        let events: Vec<EventSpec> = facts
            .into_iter()
            .map(|f| {
                let m = self.facts[f as usize].matrix;
                EventSpec::of(vec![Link::to(self.model.matrix(m).sign, m)])
            })
            .collect();
        self.model.add_matrix(sign, Network::Meaning, &events, &[])
    }

    pub fn is_multi_agent(&self) -> bool {
        !self.agents.is_empty()
    }
}
