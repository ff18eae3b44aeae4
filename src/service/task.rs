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
        // Reading here has no budget of its own; should one run out, the fault has no place.
        PddlError::Stopped(x) => {
            return TaskError {
                field,
                line: None,
                column: None,
                path: None,
                message: x.to_string(),
            };
        }
    };
    TaskError {
        field,
        line: Some(pos.line),
        column: Some(pos.col),
        path: None,
        message,
    }
}

/// Most ground instances the action schemas may have over the task's objects (each
/// parameter over the objects of its type) before grounding is tried: above it, a task would
/// take the server's memory rather than be planned, and is refused at once. Grounding keeps
/// only the reachable instances and has its own, lower, limit on those.
pub const MAX_GROUND_BOUND: u128 = 50_000_000;

/// Σ over schemas of Π over parameters of the objects fitting the parameter's type.
pub fn ground_bound(d: &Domain, p: &Problem) -> u128 {
    let objects: Vec<&crate::engine::pddl::ast::TypedName> = d.constants.iter().chain(&p.objects).collect();
    d.actions
        .iter()
        .map(|a| {
            a.params.iter().fold(1u128, |n, prm| {
                let fits = objects.iter().filter(|o| d.fits(&o.ty, &prm.ty)).count() as u128;
                n.saturating_mul(fits)
            })
        })
        .fold(0u128, u128::saturating_add)
}

/// A posted field, as read: PDDL text, a JSON object's text, or anything else.
enum Field<'a> {
    Text(std::borrow::Cow<'a, str>),
    Object(std::borrow::Cow<'a, str>),
    Other,
}

impl<'a> Field<'a> {
    fn of_value(v: &'a Value) -> Self {
        match v {
            Value::String(s) => Field::Text(s.as_str().into()),
            Value::Object(_) => Field::Object(v.to_string().into()),
            _ => Field::Other,
        }
    }

    /// From the field's JSON text as posted: an object's text goes to the spatial loader as
    /// it is, without a detour through a JSON tree.
    fn of_raw(v: &'a serde_json::value::RawValue) -> Self {
        let text = v.get();
        match text.as_bytes().first() {
            Some(b'{') => Field::Object(text.into()),
            Some(b'"') => serde_json::from_str::<std::borrow::Cow<'a, str>>(text).map_or(Field::Other, Field::Text),
            _ => Field::Other,
        }
    }
}

/// Reads a posted (domain, problem) pair: two strings are PDDL, two objects a spatial task.
pub fn parse(domain: &Value, problem: &Value) -> Result<Parsed, TaskError> {
    parse_fields(Field::of_value(domain), Field::of_value(problem))
}

/// [`parse`] of the two fields' JSON texts as posted.
pub fn parse_raw(
    domain: &serde_json::value::RawValue,
    problem: &serde_json::value::RawValue,
) -> Result<Parsed, TaskError> {
    parse_fields(Field::of_raw(domain), Field::of_raw(problem))
}

fn parse_fields(domain: Field, problem: Field) -> Result<Parsed, TaskError> {
    let bad = |field: &'static str, message: &str| TaskError {
        field,
        line: None,
        column: None,
        path: None,
        message: message.to_string(),
    };
    match (domain, problem) {
        (Field::Text(d), Field::Text(p)) => {
            let domain = pddl::parse_domain(&d).map_err(|e| pddl_error("domain", &e))?;
            let problem = pddl::parse_problem(&p, &domain).map_err(|e| pddl_error("problem", &e))?;
            let bound = ground_bound(&domain, &problem);
            if bound > MAX_GROUND_BOUND {
                return Err(TaskError {
                    field: "problem",
                    line: Some(problem.pos.line),
                    column: Some(problem.pos.col),
                    path: None,
                    message: format!(
                        "too large: its action schemas have up to {bound} ground instances over its objects \
                         (the limit is {MAX_GROUND_BOUND}); split the task or use fewer objects"
                    ),
                });
            }
            Ok(Parsed::Pddl { domain, problem })
        }
        (Field::Object(d), Field::Object(p)) => {
            let t = spatial::task::load(&d, &p).map_err(|e| {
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
        (Field::Text(_), _) => Err(bad(
            "problem",
            "expected PDDL text (a string), as the domain is PDDL text",
        )),
        (Field::Object(_), _) => Err(bad(
            "problem",
            "expected a spatial task (a JSON object), as the domain is a spatial domain object",
        )),
        _ => Err(bad(
            "domain",
            "expected PDDL text (a string) or a spatial domain (a JSON object)",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
    use serde_json::json;

    #[test]
    fn pddl_faults_name_their_field_line_and_column() {
        let e = parse(&json!(BLOCKS_DOMAIN), &json!("(define (problem p)\n  (:domain blocks)\n  (:objects a - block)\n  (:init (ontable a) (clear a) (handempty))\n  (:goal (holding b)))"))
            .err()
            .expect("an unknown object is refused");
        assert_eq!((e.field, e.line, e.column), ("problem", Some(5), Some(10)), "{e}");
        assert!(e.message.contains('b'), "{e}");
        let e = parse(&json!("(define (domain d)"), &json!(""))
            .err()
            .expect("unbalanced");
        assert_eq!(e.field, "domain");
        assert!(e.line.is_some() && e.column.is_some(), "{e}");
    }

    #[test]
    fn spatial_faults_name_their_json_path_and_kinds_must_match() {
        let e = parse(&json!({"types": {}}), &json!({"map": {"map-size": [10]}}))
            .err()
            .expect("a bad map size");
        assert_eq!(e.field, "problem");
        assert!(e.path.as_deref().is_some_and(|p| p.starts_with("$.map")), "{e}");
        let e = parse(&json!(BLOCKS_DOMAIN), &json!({})).err().expect("mixed kinds");
        assert_eq!(e.field, "problem");
        let e = parse(&json!(3), &json!("x")).err().expect("a number is no domain");
        assert_eq!(e.field, "domain");
    }

    #[test]
    fn a_task_too_large_to_ground_is_refused_before_planning() {
        let ok = parse(&json!(BLOCKS_DOMAIN), &json!(blocks_problem(10, 1))).expect("ten blocks");
        assert_eq!(ok.kind(), "pddl");
        let d = pddl::parse_domain(BLOCKS_DOMAIN).unwrap();
        let small = pddl::parse_problem(&blocks_problem(10, 1), &d).unwrap();
        // pick-up, put-down: 10 each; stack, unstack: 10 × 10 each.
        assert_eq!(ground_bound(&d, &small), 220);
        let objects: String = (0..8000).map(|i| format!("o{i} ")).collect();
        let huge = format!(
            "(define (problem big) (:domain blocks) (:objects {objects}- block) (:init (handempty)) (:goal (holding o1)))"
        );
        let e = parse(&json!(BLOCKS_DOMAIN), &json!(huge)).err().expect("too large");
        assert!(e.message.starts_with("too large"), "{e}");
    }
}
