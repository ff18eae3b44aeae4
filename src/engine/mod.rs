//! The HierMAP planning engine: a pure library (no I/O, no global state).

pub mod pddl;
pub mod symbol;
pub mod ground;
pub mod sign;
pub mod task;
pub mod search;
pub mod validate;
pub mod explain;
pub mod error;
pub mod plan;
pub mod planner;

pub use error::EngineError;
pub use plan::Plan;
pub use planner::{plan_pddl, Hooks, PlanOptions};
pub mod generate;
