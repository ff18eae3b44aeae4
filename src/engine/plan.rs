//! The plan JSON contract shared by the CLI, the server and the conformance tools. The
//! types derive their OpenAPI schemas (`ToSchema`: data about the JSON, no HTTP) so that the
//! API's document is made from them, not from copies.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// How planning ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = EnginePlanStatus)]
pub enum PlanStatus {
    Solved,
    Unsolvable,
    Timeout,
    Cancelled,
}

/// The kind of task a plan's engine JSON reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = PlanKind)]
pub enum TaskKind {
    Pddl,
    Spatial,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum StepKind {
    Action,
    Communicate,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Step {
    pub index: usize,
    pub action: String,
    pub args: Vec<String>,
    pub agent: String,
    pub kind: StepKind,
    pub level: u32,
    /// The precedent the step was replayed from.
    #[schema(required)]
    pub precedent: Option<String>,
    pub explanation: String,
    /// Spatial tasks: the acting agent's state after the step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state: Option<StepState>,
    /// PDDL plans: the earliest time the step can start (0 first) when independent steps
    /// run together — an agent does one thing at a time, and a step waits for the steps
    /// that make or break what it needs. Steps of one time may run in any order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t: Option<u32>,
}

/// The agent's state after a spatial step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct StepState {
    pub x: f64,
    pub y: f64,
    /// Null while the task has not said where the agent faces and it has not turned yet.
    #[schema(required)]
    pub orientation: Option<String>,
    #[schema(required)]
    pub holding: Option<String>,
    /// The focus centre cell [x1, y1, x2, y2].
    pub cell: [f64; 4],
    pub region: String,
    pub level: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Subplan {
    pub from: usize,
    pub to: usize,
    pub level: u32,
    pub label: String,
    #[schema(required)]
    pub precedent: Option<String>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PlanStats {
    /// Whole planning time: grounding, search, improvement, validation, explanation.
    pub planning_ms: f64,
    pub grounding_ms: f64,
    pub search_ms: f64,
    pub expanded: u64,
    pub generated: u64,
    pub evaluated: u64,
    pub heuristic_calls: u64,
    pub facts: usize,
    pub actions: usize,
    /// Steps fewer than the search's first plan, after improvement.
    pub improved_by: usize,
    /// Planning time when the first plan was found, before improvement (null when
    /// no search found one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_solution_ms: Option<f64>,
    /// How many times improvement found a cheaper plan than the one before.
    #[serde(default)]
    pub improvements: u32,
    /// A solved PDDL plan's cost: the sum of its actions' `total-cost` increases under
    /// `(:metric minimize (total-cost))`, else its length.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost: Option<u64>,
    /// A solved PDDL plan's time steps when independent steps run together (see
    /// [`Step::t`]; the step count for one agent, fewer when a coalition's agents act at once).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub makespan: Option<u32>,
    /// Groups of the goal agenda, when the goals had a useful order (0 otherwise).
    pub agenda_entries: usize,
    pub agenda_solved: bool,
    /// The plan came from a companion of the lead search strategy (eager evaluation, or the
    /// plateau strategy), not from the lead.
    pub fallback_used: bool,
    pub reused: bool,
    pub precedents_used: Vec<String>,
    /// Time spent fetching candidate precedents from the experience base (outside
    /// `planning_ms`), and how many it offered.
    #[serde(default)]
    #[schema(required)]
    pub retrieval_ms: f64,
    #[serde(default)]
    #[schema(required)]
    pub precedents_offered: usize,
    /// For a `timeout`: which bound stopped the search ("time", "nodes" or "memory").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped_by: Option<String>,
    /// Peak resident memory of the process, when the caller measured it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_kb: Option<u64>,
}

/// The engine's plan JSON (the CLI's `--format json`), as the experience export keeps it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = EnginePlan)]
pub struct Plan {
    pub status: PlanStatus,
    pub kind: TaskKind,
    pub domain: String,
    pub problem: String,
    pub steps: Vec<Step>,
    pub subplans: Vec<Subplan>,
    pub explanation: String,
    pub stats: PlanStats,
    /// Multi-agent tasks: the candidates, each agent's choice and the vote.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coalition: Option<crate::engine::coalition::Coalition>,
}

impl Plan {
    /// IPC text: one `(action arg …)` per line (communication steps are left out).
    pub fn to_ipc(&self) -> String {
        self.steps
            .iter()
            .filter(|s| s.kind == StepKind::Action)
            .map(|s| {
                if s.args.is_empty() {
                    format!("({})\n", s.action)
                } else {
                    format!("({} {})\n", s.action, s.args.join(" "))
                }
            })
            .collect()
    }

    /// A readable text rendering.
    pub fn to_text(&self) -> String {
        let mut s = format!("{} / {}: {:?}", self.domain, self.problem, self.status).to_lowercase();
        let cost = self.stats.cost.map_or(String::new(), |c| format!(", cost {c}"));
        s.push_str(&format!(
            " — {} step(s){cost}, {:.1} ms, {} expanded, {} generated\n",
            self.steps.len(),
            self.stats.planning_ms,
            self.stats.expanded,
            self.stats.generated
        ));
        for sp in &self.subplans {
            s.push_str(&format!("  [{}–{}] {}\n", sp.from, sp.to, sp.label));
            for st in self.steps.iter().filter(|st| st.index >= sp.from && st.index <= sp.to) {
                let call = if st.args.is_empty() {
                    st.action.clone()
                } else {
                    format!("{} {}", st.action, st.args.join(" "))
                };
                s.push_str(&format!("    {:>3}. ({call})\n         {}\n", st.index, st.explanation));
            }
        }
        s.push_str(&self.explanation);
        s.push('\n');
        s
    }
}
