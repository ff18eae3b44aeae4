//! How a plan went, as a user reports it, turned into interactions — one per agent and
//! action it concerns — that later role assignment in the same domain reads (the paper's
//! "information about the success/failure of interaction with other members of the
//! coalition"). Used by `POST /api/plans/{id}/feedback` and `hiermap feedback`.

use crate::engine::coalition::select::Outcome;
use crate::engine::plan::{Plan, StepKind};
use serde::{Deserialize, Serialize};

/// How a plan went when it was carried out.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = FeedbackRequest, example = json!({"outcome": "failure", "step": 2, "agent": "a2", "note": "dropped the block"}))]
pub struct Report {
    pub outcome: Verdict,
    /// The step (1-based, as the plan numbers them) the report is about: its agent at its
    /// action. Without it, `agent` alone means each of that agent's actions; neither, every
    /// agent's actions (a success) or no role in particular (a failure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1)]
    pub step: Option<usize>,
    /// The agent the report is about (with `step`: the agent doing it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agent: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_length = 4096)]
    pub note: Option<String>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = FeedbackOutcome)]
pub enum Verdict {
    Success,
    Failure,
}

/// The longest note kept.
pub const NOTE_LIMIT: usize = 4096;

/// A report that does not fit its plan.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FeedbackError {
    #[error("step {step}: the plan has {steps} step(s)")]
    NoSuchStep { step: usize, steps: usize },
    #[error("step {0} is a message, not an action: report on the actions")]
    NotAnAction(usize),
    #[error("step {step} is done by {by}, not {agent}")]
    OtherAgent { step: usize, by: String, agent: String },
    #[error("agent {agent} does no step of this plan (its agents: {agents})")]
    NoSuchAgent { agent: String, agents: String },
    #[error("the note is longer than {NOTE_LIMIT} bytes")]
    NoteTooLong,
    #[error("the plan is not solved: there is nothing it did to report on")]
    NotSolved,
}

/// The interactions a report records, for a solved plan: a step names its agent's action;
/// an agent alone, each of its actions; neither, every agent's actions (a success) or no
/// one in particular (a failure of the whole plan blames no role). Steps done by no named
/// agent (a single agent's "I") record nothing.
pub fn interactions(plan: &Plan, r: &Report) -> Result<Vec<Outcome>, FeedbackError> {
    if plan.status != crate::engine::plan::PlanStatus::Solved {
        return Err(FeedbackError::NotSolved);
    }
    if r.note.as_ref().is_some_and(|n| n.len() > NOTE_LIMIT) {
        return Err(FeedbackError::NoteTooLong);
    }
    let success = r.outcome == Verdict::Success;
    let outcome = |s: &crate::engine::plan::Step| Outcome {
        agent: s.agent.clone(),
        action: s.action.clone(),
        success,
        what: std::iter::once(s.action.as_str())
            .chain(s.args.iter().map(String::as_str).filter(|a| *a != s.agent))
            .collect::<Vec<_>>()
            .join(" "),
    };
    // Steps of named agents (a coalition's); a single agent is "I".
    let acted = |s: &&crate::engine::plan::Step| s.kind == StepKind::Action && s.agent != "I";
    if let Some(k) = r.step {
        let s = plan.steps.get(k.wrapping_sub(1)).ok_or(FeedbackError::NoSuchStep {
            step: k,
            steps: plan.steps.len(),
        })?;
        if s.kind != StepKind::Action {
            return Err(FeedbackError::NotAnAction(k));
        }
        if let Some(a) = &r.agent
            && *a != s.agent
        {
            return Err(FeedbackError::OtherAgent {
                step: k,
                by: s.agent.clone(),
                agent: a.clone(),
            });
        }
        return Ok(if acted(&s) { vec![outcome(s)] } else { vec![] });
    }
    let mut out: Vec<Outcome> = vec![];
    match &r.agent {
        Some(a) => {
            let mine: Vec<&crate::engine::plan::Step> =
                plan.steps.iter().filter(acted).filter(|s| s.agent == *a).collect();
            if mine.is_empty() {
                let mut agents: Vec<&str> = plan.steps.iter().filter(acted).map(|s| s.agent.as_str()).collect();
                agents.sort_unstable();
                agents.dedup();
                return Err(FeedbackError::NoSuchAgent {
                    agent: a.clone(),
                    agents: if agents.is_empty() {
                        "none".into()
                    } else {
                        agents.join(", ")
                    },
                });
            }
            for s in mine {
                push(&mut out, outcome(s));
            }
        }
        None if success => {
            for s in plan.steps.iter().filter(acted) {
                push(&mut out, outcome(s));
            }
        }
        None => {}
    }
    Ok(out)
}

/// Each agent and action once.
fn push(out: &mut Vec<Outcome>, o: Outcome) {
    if !out.iter().any(|x| x.agent == o.agent && x.action == o.action) {
        out.push(o);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::plan::{Step, StepKind};

    fn step(i: usize, agent: &str, action: &str, args: &[&str], kind: StepKind) -> Step {
        Step {
            index: i,
            action: action.into(),
            args: args.iter().map(|s| s.to_string()).collect(),
            agent: agent.into(),
            kind,
            level: 0,
            precedent: None,
            explanation: String::new(),
            state: None,
            t: None,
        }
    }

    fn plan() -> Plan {
        Plan {
            status: crate::engine::plan::PlanStatus::Solved,
            kind: crate::engine::plan::TaskKind::Pddl,
            domain: "blocks".into(),
            problem: "p".into(),
            steps: vec![
                step(1, "a2", "pick-up", &["a2", "c"], StepKind::Action),
                step(2, "a2", "stack", &["a2", "c", "b"], StepKind::Action),
                step(3, "a3", "pick-up", &["a3", "d"], StepKind::Action),
                step(4, "a3", "notify", &["a2"], StepKind::Communicate),
            ],
            subplans: vec![],
            explanation: String::new(),
            stats: Default::default(),
            coalition: None,
        }
    }

    fn report(outcome: Verdict, step: Option<usize>, agent: Option<&str>) -> Report {
        Report {
            outcome,
            step,
            agent: agent.map(str::to_string),
            note: None,
        }
    }

    #[test]
    fn a_failed_step_blames_its_agent_at_its_action() {
        let got = interactions(&plan(), &report(Verdict::Failure, Some(2), None)).unwrap();
        assert_eq!(
            got,
            vec![Outcome {
                agent: "a2".into(),
                action: "stack".into(),
                success: false,
                what: "stack c b".into()
            }]
        );
        assert_eq!(
            interactions(&plan(), &report(Verdict::Failure, Some(2), Some("a2"))).unwrap(),
            got
        );
    }

    #[test]
    fn an_agent_alone_covers_its_actions_and_a_success_covers_everyone() {
        let a2 = interactions(&plan(), &report(Verdict::Failure, None, Some("a2"))).unwrap();
        assert_eq!(
            a2.iter().map(|o| o.action.as_str()).collect::<Vec<_>>(),
            ["pick-up", "stack"]
        );
        let all = interactions(&plan(), &report(Verdict::Success, None, None)).unwrap();
        assert_eq!(all.len(), 3);
        assert!(all.iter().all(|o| o.success));
        // A failure of the whole plan blames no role.
        assert!(
            interactions(&plan(), &report(Verdict::Failure, None, None))
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn reports_that_do_not_fit_the_plan_are_refused() {
        let p = plan();
        assert_eq!(
            interactions(&p, &report(Verdict::Failure, Some(9), None)),
            Err(FeedbackError::NoSuchStep { step: 9, steps: 4 })
        );
        assert_eq!(
            interactions(&p, &report(Verdict::Failure, Some(0), None)),
            Err(FeedbackError::NoSuchStep { step: 0, steps: 4 })
        );
        assert_eq!(
            interactions(&p, &report(Verdict::Failure, Some(4), None)),
            Err(FeedbackError::NotAnAction(4))
        );
        assert!(matches!(
            interactions(&p, &report(Verdict::Failure, Some(2), Some("a3"))),
            Err(FeedbackError::OtherAgent { .. })
        ));
        assert_eq!(
            interactions(&p, &report(Verdict::Failure, None, Some("a9"))),
            Err(FeedbackError::NoSuchAgent {
                agent: "a9".into(),
                agents: "a2, a3".into()
            })
        );
        let mut long = report(Verdict::Success, None, None);
        long.note = Some("x".repeat(NOTE_LIMIT + 1));
        assert_eq!(interactions(&p, &long), Err(FeedbackError::NoteTooLong));
    }
}
