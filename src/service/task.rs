//! A posted task read into the engine's terms: a PDDL domain and problem (texts) or a
//! spatial domain and task (JSON objects), with the place of any fault.

use crate::engine::pddl::{self, Domain, PddlError, Problem};
use crate::engine::spatial::{self, SpatialTask};
use serde::Serialize;
use serde_json::Value;

/// A task the engine can plan.
pub enum Parsed {
    Pddl { domain: Domain, problem: Problem },
    Spatial(SpatialTask),
}

impl Parsed {
    /// `pddl`, `multi-agent` or `spatial` (multi-agent: an MA-PDDL domain, a coalition's
    /// capabilities, or several agents on a map).
    pub fn kind(&self) -> &'static str {
        match self {
            Parsed::Pddl { domain, problem } if domain.is_multi_agent() || !problem.capabilities.is_empty() => {
                "multi-agent"
            }
            Parsed::Pddl { .. } => "pddl",
            Parsed::Spatial(t) if t.agents.len() > 1 => "multi-agent",
            Parsed::Spatial(_) => "spatial",
        }
    }

    /// The domain's and the problem's names.
    pub fn names(&self) -> (String, String) {
        match self {
            Parsed::Pddl { domain, problem } => (domain.name.clone(), problem.name.clone()),
            Parsed::Spatial(t) => ("spatial".into(), t.name.clone()),
        }
    }
}

/// Where a posted task is wrong.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[error("{field}{}: {message}", place(.line, .column, .path))]
pub struct TaskError {
    /// `domain` or `problem`.
    pub field: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub column: Option<u32>,
    /// For JSON (spatial) input: the JSON path of the fault inside the field.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    pub message: String,
}

fn place(line: &Option<u32>, column: &Option<u32>, path: &Option<String>) -> String {
    match (line, column, path) {
        (Some(l), Some(c), _) => format!(" {l}:{c}"),
        (_, _, Some(p)) => format!(" {p}"),
        _ => String::new(),
    }
}

fn pddl_error(field: &'static str, e: &PddlError) -> TaskError {
    let (pos, message) = match e {
        PddlError::Syntax { pos, message } => (pos, format!("syntax error: {message}")),
        PddlError::Invalid { pos, message } => (pos, message.clone()),
        PddlError::Unsupported { pos, message } => (pos, format!("unsupported: {message}")),
    };
    TaskError {
        field,
        line: Some(pos.line),
        column: Some(pos.col),
        path: None,
        message,
    }
}

/// Reads a posted (domain, problem) pair: two strings are PDDL, two objects a spatial task.
pub fn parse(domain: &Value, problem: &Value) -> Result<Parsed, TaskError> {
    let bad = |field: &'static str, message: &str| TaskError {
        field,
        line: None,
        column: None,
        path: None,
        message: message.to_string(),
    };
    match (domain, problem) {
        (Value::String(d), Value::String(p)) => {
            let domain = pddl::parse_domain(d).map_err(|e| pddl_error("domain", &e))?;
            let problem = pddl::parse_problem(p, &domain).map_err(|e| pddl_error("problem", &e))?;
            Ok(Parsed::Pddl { domain, problem })
        }
        (Value::Object(_), Value::Object(_)) => {
            let t = spatial::task::load(&domain.to_string(), &problem.to_string()).map_err(|e| {
                // The loader names domain faults "domain: …" at "$".
                let (field, message) = match e.message.strip_prefix("domain: ") {
                    Some(m) => ("domain", m.to_string()),
                    None => ("problem", e.message.clone()),
                };
                TaskError {
                    field,
                    line: None,
                    column: None,
                    path: Some(e.path.clone()),
                    message,
                }
            })?;
            Ok(Parsed::Spatial(t))
        }
        (Value::String(_), _) => Err(bad(
            "problem",
            "expected PDDL text (a string), as the domain is PDDL text",
        )),
        (Value::Object(_), _) => Err(bad(
            "problem",
            "expected a spatial task (a JSON object), as the domain is a spatial domain object",
        )),
        _ => Err(bad(
            "domain",
            "expected PDDL text (a string) or a spatial domain (a JSON object)",
        )),
    }
}
