//! The JSON shapes of the API as OpenAPI schemas.
//!
//! The engine's types (plans, precedents, their words), the store's (a plan's status and
//! kind, a stored precedent, an exported plan) and the service's progress derive their
//! schemas where they are defined; the API's shapes here are made of them instead of copying
//! them. The tests below serialise real values, read them back into the documented types
//! (those here deny unknown fields) and write them again, so the document cannot drift from
//! what the server sends.

pub use crate::engine::experience::{Column, RoleAtom};
pub use crate::engine::experience::{Piece, Template, Words};
use crate::engine::plan;
pub use crate::engine::plan::Plan as EnginePlan;
pub use crate::engine::spatial::map::MapView;
pub use crate::feedback::{Report as FeedbackRequest, Verdict as FeedbackOutcome};
pub use crate::service::Progress;
pub use crate::store::InteractionRow as Interaction;
pub use crate::store::PlanKind as JobKind;
pub use crate::store::PlanSummaryRow as PlanSummary;
pub use crate::store::Status as PlanState;
pub use crate::store::{
    PlanRecord, PlanUse, PrecedentDetail, PrecedentPage as PrecedentList, PrecedentSummary,
    StoredPrecedent as Precedent,
};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, Schema, Type};

// ---------------------------------------------------------------------------------------
// Errors

/// Every failure: `{"error": {"code", "message", "details"?}}`.
#[derive(Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ErrorDetail {
    pub code: ErrorCode,
    /// What went wrong, for people.
    pub message: String,
    /// Where it went wrong: `{"path"}` for JSON of the wrong shape, the task's fault
    /// (`field`, `line`, `column`, `path`, `message`) for a task the engine cannot read,
    /// `{"retry_after_s"}` when the service is busy, `{"error_id"}` of an internal error
    /// (the server's log line with its details carries the same id).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<Object>, additional_properties)]
    pub details: Option<Value>,
}

/// The machine-readable kind of an error.
#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    MalformedJson,
    InvalidJson,
    InvalidTask,
    BadRequest,
    Unprocessable,
    PayloadTooLarge,
    NotFound,
    MethodNotAllowed,
    Conflict,
    Unauthorized,
    UnsupportedMediaType,
    Unavailable,
    Timeout,
    MisdirectedRequest,
    Forbidden,
    Internal,
}

// ---------------------------------------------------------------------------------------
// Requests

/// A string or an object, each described (the API's fields that take either).
fn string_or_object(string: &'static str, object: &'static str) -> impl Into<RefOr<Schema>> {
    let item = |t: Type, d: &'static str| ObjectBuilder::new().schema_type(t).description(Some(d));
    OneOfBuilder::new()
        .item(item(Type::String, string))
        .item(item(Type::Object, object))
}

/// PDDL text, or a spatial domain or task object.
pub(crate) fn task_text_or_object() -> impl Into<RefOr<Schema>> {
    string_or_object("PDDL text", "A spatial domain or task (docs/spatial-format.md)")
}

/// Plan JSON (an object with `steps`), or IPC text (one `(action args…)` per line).
pub(crate) fn plan_json_or_ipc() -> impl Into<RefOr<Schema>> {
    string_or_object(
        "IPC text: one `(action arg …)` per line",
        "Plan JSON: an object with `steps` (the shape of a `Plan`)",
    )
}

/// A small blocks task: the example of the API document.
pub(crate) const EXAMPLE_DOMAIN: &str = "(define (domain blocks)\n  (:requirements :strips :typing)\n  (:types block)\n  (:predicates (on ?x - block ?y - block) (ontable ?x - block) (clear ?x - block)\n               (handempty) (holding ?x - block))\n  (:action pick-up\n    :parameters (?x - block)\n    :precondition (and (clear ?x) (ontable ?x) (handempty))\n    :effect (and (holding ?x) (not (ontable ?x)) (not (clear ?x)) (not (handempty))))\n  (:action put-down\n    :parameters (?x - block)\n    :precondition (holding ?x)\n    :effect (and (ontable ?x) (clear ?x) (handempty) (not (holding ?x))))\n  (:action stack\n    :parameters (?x - block ?y - block)\n    :precondition (and (holding ?x) (clear ?y))\n    :effect (and (on ?x ?y) (clear ?x) (handempty) (not (holding ?x)) (not (clear ?y))))\n  (:action unstack\n    :parameters (?x - block ?y - block)\n    :precondition (and (on ?x ?y) (clear ?x) (handempty))\n    :effect (and (holding ?x) (clear ?y) (not (on ?x ?y)) (not (clear ?x)) (not (handempty)))))";
pub(crate) const EXAMPLE_PROBLEM: &str = "(define (problem blocks-3-1)\n  (:domain blocks)\n  (:objects b1 b2 b3 - block)\n  (:init (handempty)\n    (ontable b3) (clear b2) (on b2 b3)\n    (ontable b1) (clear b1))\n  (:goal (and (on b1 b3) (ontable b2))))";
pub(crate) const EXAMPLE_PLAN: &str = "(unstack b2 b3)\n(put-down b2)\n(pick-up b1)\n(stack b1 b3)\n";

pub(crate) fn task_example() -> Value {
    serde_json::json!({
        "domain": EXAMPLE_DOMAIN,
        "problem": EXAMPLE_PROBLEM,
        "name": "blocks example",
        "options": { "time_limit_ms": 5000, "wait_ms": 2000 },
    })
}

pub(crate) fn validate_example() -> Value {
    serde_json::json!({ "domain": EXAMPLE_DOMAIN, "problem": EXAMPLE_PROBLEM, "plan": EXAMPLE_PLAN })
}

// ---------------------------------------------------------------------------------------
// Plans

/// A plan with its engine JSON (the CLI's `--format json`) and the fields the API adds:
/// `id`, `name`, `created_at`, `status`, and when known `finished_at`, `error`, `progress`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub id: i64,
    pub name: String,
    pub created_at: String,
    pub status: PlanState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finished_at: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<Progress>,
    // The engine plan's fields but its `status`, which the API's replaces.
    pub kind: plan::TaskKind,
    pub domain: String,
    pub problem: String,
    pub steps: Vec<plan::Step>,
    pub subplans: Vec<plan::Subplan>,
    pub explanation: String,
    pub stats: plan::PlanStats,
    /// Multi-agent tasks: how the coalition settled on this plan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coalition: Option<crate::engine::coalition::Coalition>,
}

/// A report as kept, with the interactions it records (what later role assignment reads).
// The store's `FeedbackRow` with its report's fields inline (a flattened report would
// document it as allOf a schema that denies the other fields).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FeedbackRecord {
    pub id: i64,
    pub plan_id: i64,
    pub created_at: String,
    pub outcome: FeedbackOutcome,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    pub interactions: Vec<Interaction>,
}

/// A plan without engine JSON yet (queued or running), or without any (failed,
/// interrupted): what is known of it.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanPending {
    pub id: i64,
    pub name: String,
    pub created_at: String,
    pub status: PlanState,
    pub kind: JobKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finished_at: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<Progress>,
}

/// A plan as `GET /api/plans/{id}` and `POST /api/tasks` answer it.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(untagged)]
pub enum PlanResult {
    Plan(Box<Plan>),
    Pending(PlanPending),
}

/// A page of plans, newest first.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanList {
    pub plans: Vec<PlanSummary>,
    /// The `cursor` of the next page; null on the last.
    #[schema(required)]
    pub next_cursor: Option<String>,
}

/// A cancellation asked for: the plan's status now (it ends `cancelled` soon after).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CancelAccepted {
    pub id: i64,
    pub status: PlanState,
}

/// One server-sent event of `GET /api/plans/{id}/events`.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SseEvent {
    pub event: SseEventKind,
    /// JSON text: `{id, status, progress?}` for `state` and `progress`;
    /// `{id, status, length?, planning_ms?, reused?, error?}` for `done`.
    pub data: String,
}

#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SseEventKind {
    State,
    Progress,
    Done,
}

// ---------------------------------------------------------------------------------------
// Validation

/// What the validator found.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ValidateResult {
    pub valid: bool,
    /// Steps read from the plan.
    pub steps: u64,
    /// 1-based number of the first step that does not apply; null when all apply.
    #[schema(required)]
    pub failed_step: Option<u64>,
    #[schema(required)]
    pub reason: Option<String>,
    /// The conditions (or goal parts) that do not hold, as PDDL text.
    pub unsatisfied: Vec<String>,
}

// ---------------------------------------------------------------------------------------
// Precedents and the experience base

#[derive(Serialize, Deserialize, ToSchema, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    #[serde(rename = "hiermap-experience")]
    HiermapExperience,
}

/// The experience base in the export format (docs/experience-format.md): an export holds
/// whole precedents ([`ExperienceExport`]); an import may leave out their ids, counters and
/// creation times ([`ExperienceImport`]).
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct ExperienceDocument<P> {
    pub format: ExportFormat,
    #[schema(minimum = 1, maximum = 1)]
    pub version: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exported_at: Option<String>,
    pub precedents: Vec<P>,
    /// Left out with `plans=false`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plans: Option<Vec<PlanRecord>>,
}

/// The experience base as `GET /api/experience/export` answers it.
pub type ExperienceExport = ExperienceDocument<Precedent>;
/// An export document to add to this base.
pub type ExperienceImport = ExperienceDocument<ImportPrecedent>;

/// An exported precedent to import: its structure, and optionally its id (recomputed from
/// the structure), counters and creation time.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
pub struct ImportPrecedent {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// Default 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 9007199254740991_i64)]
    pub saved: Option<u64>,
    /// Default 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(maximum = 9007199254740991_i64)]
    pub used: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(pattern = r"^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\.[0-9]+)?Z$")]
    pub created_at: Option<String>,
    #[serde(flatten)]
    pub precedent: crate::engine::experience::Precedent,
}

/// What an import did.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImportResult {
    /// Precedents new to the base.
    pub imported: u64,
    /// Precedents already present, whose counters were added.
    pub merged: u64,
    pub plans_added: u64,
    /// Plans already present (same task and body), skipped.
    pub plans_present: u64,
    /// Precedents whose id in the file was not the id of their structure.
    pub rekeyed: u64,
}

/// The precedents a plan left, its whole plan first.
#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlanPrecedents {
    pub precedents: Vec<LeftPrecedent>,
}

#[derive(Serialize, Deserialize, ToSchema, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LeftPrecedent {
    pub id: String,
    /// What a part of the plan achieves; empty for the whole plan.
    pub label: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::{Hooks, PlanOptions, generate, pddl, spatial};
    use crate::planning::{self, Learned};
    use crate::service::{Progress as ServiceProgress, Snapshot, Status};
    use crate::store::{PlanRecord as StorePlanRecord, PlanRow, PlanSummaryRow, PrecedentPage, StoredPrecedent};
    use serde::de::DeserializeOwned;
    use serde_json::json;
    use std::sync::Arc;
    use std::time::Duration;

    /// `value` reads into `T` (which denies unknown fields) and writes back unchanged.
    fn round_trips<T: DeserializeOwned + Serialize>(value: &Value) {
        let name = std::any::type_name::<T>();
        let typed: T = serde_path_to_error::deserialize(value.clone())
            .unwrap_or_else(|e| panic!("it does not read as {name}: {e}\n{value:#}"));
        let back = serde_json::to_value(&typed).unwrap();
        assert_eq!(&back, value, "{name} does not write it back the same");
    }

    fn opts() -> PlanOptions {
        PlanOptions {
            time_limit: Some(Duration::from_secs(20)),
            ..PlanOptions::default()
        }
    }

    /// Real plans with the precedents they leave: a blocks task and a spatial one.
    fn learned() -> Vec<Learned> {
        let d = pddl::parse_domain(generate::BLOCKS_DOMAIN).unwrap();
        let p = pddl::parse_problem(&generate::blocks_problem(5, 3), &d).unwrap();
        let blocks = planning::plan_learning(
            None,
            planning::Task::Pddl {
                domain: &d,
                problem: &p,
            },
            opts(),
            Hooks::default(),
        )
        .unwrap();
        let t = spatial::load(
            include_str!("../../examples/spatial/domain.json"),
            include_str!("../../examples/spatial/two-rooms.json"),
        )
        .unwrap();
        let room = planning::plan_learning(None, planning::Task::Spatial(&t), opts(), Hooks::default()).unwrap();
        assert!(room.plan.steps.iter().any(|s| s.state.is_some()));
        assert!(!blocks.precedents.is_empty() && !room.precedents.is_empty());
        assert!(blocks.precedents.iter().any(|p| p.words.is_some()));
        vec![blocks, room]
    }

    #[test]
    fn plans_match_their_schemas() {
        let progress = ServiceProgress {
            expanded: 10,
            generated: 30,
            best_distance: 2,
            level: Some(1),
            elapsed_ms: 1.5,
            goals_open: Some(2),
        };
        for l in learned() {
            let mut plan = l.plan.clone();
            round_trips::<EnginePlan>(&json!(plan));
            plan.stats.stopped_by = Some("time".into());
            plan.stats.peak_rss_kb = Some(1000);
            round_trips::<EnginePlan>(&json!(plan));
            // A finished plan, as the store gives it back.
            for (finished_at, error) in [(None, None), (Some("2026-01-31T12:00:01.000Z"), Some("why"))] {
                let row = PlanRow {
                    id: 7,
                    name: "n".into(),
                    kind: JobKind::Pddl,
                    status: Status::Solved,
                    created_at: "2026-01-31T12:00:00.000Z".into(),
                    finished_at: finished_at.map(str::to_string),
                    error: error.map(str::to_string),
                    body: Some(serde_json::to_string(&plan).unwrap()),
                    request: String::new(),
                };
                let v = super::super::plans::row_json(&row).unwrap();
                round_trips::<Plan>(&v);
                round_trips::<PlanResult>(&v);
            }
            // A plan just finished, and one still planning, as the service holds them.
            for (status, with_plan) in [
                (Status::Solved, true),
                (Status::Running, false),
                (Status::Queued, false),
            ] {
                let snap = Snapshot {
                    status,
                    progress: Some(progress),
                    plan: with_plan.then(|| Arc::new(plan.clone())),
                    error: None,
                };
                let v = super::super::plans::snapshot_json(3, "n", "2026-01-31T12:00:00.000Z", "multi-agent", &snap);
                // The body written straight to text is the tree's text, field for field.
                let bytes =
                    super::super::plans::snapshot_bytes(3, "n", "2026-01-31T12:00:00.000Z", "multi-agent", &snap);
                assert_eq!(String::from_utf8(bytes).unwrap(), v.to_string());
                let failed = Snapshot {
                    status: Status::Timeout,
                    error: Some("it's over <time>".into()),
                    ..snap.clone()
                };
                assert_eq!(
                    String::from_utf8(super::super::plans::snapshot_bytes(4, "m\"", "t", "pddl", &failed)).unwrap(),
                    super::super::plans::snapshot_json(4, "m\"", "t", "pddl", &failed).to_string()
                );
                if with_plan {
                    round_trips::<Plan>(&v);
                } else {
                    round_trips::<PlanPending>(&v);
                }
                round_trips::<PlanResult>(&v);
            }
        }
        // A failed plan has no engine JSON.
        let row = PlanRow {
            id: 8,
            name: "n".into(),
            kind: JobKind::Spatial,
            status: Status::Failed,
            created_at: "2026-01-31T12:00:00.000Z".into(),
            finished_at: Some("2026-01-31T12:00:00.000Z".into()),
            error: Some("boom".into()),
            body: None,
            request: String::new(),
        };
        round_trips::<PlanPending>(&super::super::plans::row_json(&row).unwrap());
        round_trips::<Progress>(&json!(progress));
        for s in Status::ALL {
            round_trips::<PlanState>(&json!(s));
            round_trips::<CancelAccepted>(&json!({ "id": 1, "status": s }));
        }
        let summary = PlanSummaryRow {
            id: 1,
            name: "n".into(),
            kind: JobKind::MultiAgent,
            status: Status::Timeout,
            created_at: "2026-01-31T12:00:00.000Z".into(),
            length: 3,
            planning_ms: 1.25,
            reused: true,
        };
        round_trips::<PlanList>(&json!({ "plans": [summary], "next_cursor": "1" }));
        round_trips::<PlanList>(&json!({ "plans": [], "next_cursor": null }));
    }

    #[test]
    fn precedents_and_the_export_match_their_schemas() {
        let mut stored = vec![];
        let mut records = vec![];
        for l in learned() {
            for (k, p) in l.precedents.into_iter().enumerate() {
                stored.push(StoredPrecedent {
                    id: crate::engine::experience::structure_id(&p),
                    precedent: p,
                    saved: 1 + k as i64,
                    used: k as i64,
                    created_at: "2026-01-31T12:00:00.000Z".into(),
                });
            }
            records.push(StorePlanRecord {
                kind: "spatial".into(),
                domain: l.plan.domain.clone(),
                problem: l.plan.problem.clone(),
                created_at: "2026-01-31T12:00:00.000Z".into(),
                status: "solved".into(),
                length: l.plan.steps.len() as i64,
                planning_ms: l.plan.stats.planning_ms,
                reused: false,
                body: json!(l.plan),
            });
        }
        for sp in &stored {
            round_trips::<Precedent>(&sp.to_json());
            round_trips::<ImportPrecedent>(&sp.to_json());
            let mut v = sp.to_json();
            v["used_by"] = json!([crate::store::PlanUse {
                plan: 1,
                problem: "p".into(),
                created_at: "2026-01-31T12:00:00.000Z".into(),
            }]);
            round_trips::<PrecedentDetail>(&v);
        }
        let page = PrecedentPage {
            precedents: vec![crate::store::PrecedentSummary {
                id: "x".into(),
                domain: "d".into(),
                role_count: 2,
                column_count: 3,
                saved: 1,
                used: 0,
                created_at: "2026-01-31T12:00:00.000Z".into(),
            }],
            next_cursor: Some("x".into()),
        };
        round_trips::<PrecedentList>(&json!(page));
        for plans in [None, Some(records)] {
            let doc = crate::store::ExperienceDoc {
                exported_at: Some("2026-01-31T12:00:00.000Z".into()),
                precedents: stored.clone(),
                plans,
                rekeyed: vec![],
            };
            round_trips::<ExperienceExport>(&doc.to_json());
            round_trips::<ExperienceImport>(&doc.to_json());
        }
    }

    #[test]
    fn error_bodies_match_their_schema() {
        use crate::http::ApiError;
        use crate::service::task;
        let task_error = task::parse(&json!("(define"), &json!("")).err().unwrap();
        for e in [
            ApiError::InvalidJson {
                path: "$.a".into(),
                message: "m".into(),
            },
            ApiError::InvalidTask(task_error),
            ApiError::NotFound("x".into()),
            ApiError::Unauthorized,
            ApiError::Unavailable {
                message: "busy".into(),
                retry_after_s: 1,
            },
        ] {
            round_trips::<ErrorBody>(&e.body());
        }
    }
}
