//! The typed PDDL model the converter produces. Names are lower-cased strings; interning
//! happens in grounding, so this model is also what the independent validator reads.

use super::error::Pos;

/// A type reference: one type, or the members of `(either …)`.
pub type TypeRef = Vec<String>;

#[derive(Clone, Debug, PartialEq)]
pub struct TypedName {
    pub name: String,
    pub ty: TypeRef,
    pub pos: Pos,
    /// MA-PDDL `(:private AGENT …)`: the agent this object or predicate is private to.
    pub private_to: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Term {
    Var(String),
    Const(String),
}

impl Term {
    pub fn name(&self) -> &str {
        match self {
            Term::Var(s) | Term::Const(s) => s,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Atom {
    pub pred: String,
    pub args: Vec<Term>,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Formula {
    True,
    Atom(Atom),
    Eq(Term, Term, Pos),
    Not(Box<Formula>),
    And(Vec<Formula>),
    Or(Vec<Formula>),
    Imply(Box<Formula>, Box<Formula>),
    Forall(Vec<TypedName>, Box<Formula>),
    Exists(Vec<TypedName>, Box<Formula>),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Effect {
    And(Vec<Effect>),
    Add(Atom),
    Del(Atom),
    Forall(Vec<TypedName>, Box<Effect>),
    When(Formula, Box<Effect>),
    /// `(increase (total-cost) X)` (`:action-costs`): what the action adds to the plan's cost.
    Cost(CostExpr),
}

/// The amount of an `(increase (total-cost) …)`: a number, or a static function of the
/// action's parameters and constants whose values the problem's `:init` gives.
#[derive(Clone, Debug, PartialEq)]
pub enum CostExpr {
    Number(u64, Pos),
    Function { name: String, args: Vec<Term>, pos: Pos },
}

/// A declared function (`:functions`) other than `total-cost`: a static cost table.
#[derive(Clone, Debug, PartialEq)]
pub struct FunctionDecl {
    pub name: String,
    pub params: Vec<TypedName>,
    pub pos: Pos,
}

/// A function's value in the problem's `:init`: `(= (road-length c1 c2) 7)`.
#[derive(Clone, Debug, PartialEq)]
pub struct FunctionValue {
    pub name: String,
    pub args: Vec<String>,
    pub value: u64,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PredicateDecl {
    pub name: String,
    pub params: Vec<TypedName>,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ActionSchema {
    pub name: String,
    /// Parameters in plan order; an MA-PDDL `:agent` parameter comes first.
    pub params: Vec<TypedName>,
    /// Index in `params` of the acting agent (MA-PDDL `:agent`), if declared.
    pub agent_param: Option<usize>,
    pub precondition: Formula,
    pub effect: Effect,
    pub pos: Pos,
}

/// A derived predicate's rule (`:derived`, PDDL 2.2): the head holds in a situation exactly
/// when some rule for it has its body true there, evaluated to a fixpoint stratum by stratum.
#[derive(Clone, Debug, PartialEq)]
pub struct Axiom {
    pub pred: String,
    /// The head's variables, in the predicate's argument order.
    pub params: Vec<TypedName>,
    pub body: Formula,
    /// Rules of a lower stratum are evaluated first: a derived predicate read negated in a
    /// body is always of a lower stratum than the head (checked when the domain is read).
    pub stratum: u32,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TypeDecl {
    pub name: String,
    pub parents: TypeRef,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Domain {
    pub name: String,
    pub requirements: Vec<String>,
    pub types: Vec<TypeDecl>,
    pub constants: Vec<TypedName>,
    pub predicates: Vec<PredicateDecl>,
    /// Cost functions (`total-cost` itself is not listed).
    pub functions: Vec<FunctionDecl>,
    pub actions: Vec<ActionSchema>,
    /// Rules of the derived predicates, ordered by stratum.
    pub axioms: Vec<Axiom>,
    pub pos: Pos,
}

impl Domain {
    /// Is `pred` a derived predicate (the head of some rule)?
    pub fn is_derived(&self, pred: &str) -> bool {
        self.axioms.iter().any(|a| a.pred == pred)
    }

    pub fn is_multi_agent(&self) -> bool {
        self.requirements.iter().any(|r| r == ":multi-agent") || self.actions.iter().any(|a| a.agent_param.is_some())
    }

    /// Direct parents of `ty` (`object` when undeclared).
    pub fn parents_of(&self, ty: &str) -> Vec<&str> {
        let mut out: Vec<&str> = self
            .types
            .iter()
            .filter(|t| t.name == ty)
            .flat_map(|t| t.parents.iter().map(String::as_str))
            .collect();
        if out.is_empty() && ty != "object" {
            out.push("object");
        }
        out
    }

    /// Is type `ty` (transitively) a subtype of `want`?
    pub fn is_subtype(&self, ty: &str, want: &str) -> bool {
        if want == "object" || ty == want {
            return true;
        }
        let mut seen = vec![ty.to_string()];
        let mut frontier = vec![ty.to_string()];
        while let Some(t) = frontier.pop() {
            for p in self.parents_of(&t) {
                if p == want {
                    return true;
                }
                if !seen.iter().any(|s| s == p) {
                    seen.push(p.to_string());
                    frontier.push(p.to_string());
                }
            }
        }
        false
    }

    /// Does an object declared with `have` fit a slot of type `want` (either-lists on both)?
    pub fn fits(&self, have: &TypeRef, want: &TypeRef) -> bool {
        have.iter().all(|h| want.iter().any(|w| self.is_subtype(h, w)))
    }
}

/// A ground atom of the initial situation.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundAtom {
    pub pred: String,
    pub args: Vec<String>,
    pub pos: Pos,
}

/// The prototype's capability constraint
/// `(always (forall (VARS) (implies COND (PRED … AGENT …))))`: whenever an atom of PRED holds
/// and COND holds for it, the agent at `agent_pos` must be one the constraints allow.
#[derive(Clone, Debug, PartialEq)]
pub struct Capability {
    pub vars: Vec<TypedName>,
    pub cond: Formula,
    pub pred: String,
    /// PRED's arguments; the one at `agent_pos` is the constant `agent`.
    pub args: Vec<Term>,
    pub agent_pos: usize,
    pub agent: String,
    pub pos: Pos,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub name: String,
    pub domain: String,
    pub objects: Vec<TypedName>,
    pub init: Vec<GroundAtom>,
    pub goal: Formula,
    pub capabilities: Vec<Capability>,
    /// Values of the domain's cost functions.
    pub function_values: Vec<FunctionValue>,
    /// `(:metric minimize (total-cost))`: plans are judged by their cost, not their length.
    pub minimize_cost: bool,
    pub pos: Pos,
}
