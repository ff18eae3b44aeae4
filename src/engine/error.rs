//! The engine's error type.

use super::pddl::PddlError;

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// Bad input: the message names the place.
    #[error(transparent)]
    Pddl(#[from] PddlError),
    /// Valid input the engine cannot plan yet.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The search returned a plan the independent validator rejects: a bug, never a plan.
    #[error("internal error: the plan found fails validation at {0}")]
    InvalidPlan(String),
}
