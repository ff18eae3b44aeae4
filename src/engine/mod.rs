//! The HierMAP planning engine: a pure library (no I/O, no global state).

pub mod axioms;
pub mod budget;
pub mod coalition;
pub mod error;
pub mod explain;
pub mod ground;
pub mod pddl;
pub mod plan;
pub mod planner;
pub mod schedule;
pub mod search;
pub mod sign;
pub mod symbol;
pub mod task;
pub mod validate;

pub use budget::{Budget, Exhausted};
pub use error::EngineError;
pub use plan::Plan;
pub use planner::{Hooks, PlanOptions, plan_pddl};
pub mod experience;
pub mod generate;
pub mod spatial;
