//! Coalitions of agents (section 3 of the paper). Every agent of a multi-agent task plans for
//! the whole coalition from its own model — itself as `I`, the others as `They` — giving each
//! action to an agent able to do it; each ranks the plans it found by the paper's rules
//! ([`select`]); the coalition settles on one by a vote; and the agent whose plan won tells
//! the others (Notify for two agents, Broadcast for more).
//!
//! The course of actions comes from the search (or a precedent); the agents' models differ
//! only in who is `I`, which the search does not read, so it runs once. What each agent adds
//! is its own role assignment ([`assign`]): a depth-first walk over who does each step that
//! tries, at every step, the agent of the previous step first (long uninterrupted runs),
//! then itself, and an agent that failed at that action last time only after every other.
//! The agents work in parallel, one thread each, and the result does not depend on timing.

pub mod assign;
pub mod select;

use crate::engine::symbol::Sym;
use crate::engine::task::{ActionId, GroundTask};
use select::{Figures, Outcome, Rule, Shape};
use serde::{Deserialize, Serialize};

/// Bounds on each agent's role assignment.
const BOUNDS: assign::Bounds = assign::Bounds {
    solutions: 12,
    nodes: 20_000,
};

/// How the coalition settled on its plan, as the plan JSON records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Coalition {
    /// The coalition's agents, in declaration order.
    pub agents: Vec<String>,
    /// An agent whose choice won (the first that takes part in the plan): it speaks as `I`
    /// in the plan and sends the message.
    pub speaker: String,
    /// "notify" (two agents) or "broadcast" (more).
    pub communication: String,
    pub candidates: Vec<Candidate>,
    /// Each agent's choice, in agent order.
    pub choices: Vec<Choice>,
    /// Votes per candidate (by candidate id).
    pub votes: Vec<usize>,
    /// The winning candidate's id.
    pub winner: usize,
    /// Several candidates had the most votes; the rules and the seed settled it.
    pub tie_broken: bool,
    /// The seed of the tie-breaks.
    pub seed: u64,
    /// Why this plan won, in words.
    pub why: String,
}

/// A plan one or more agents found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = CoalitionCandidate)]
pub struct Candidate {
    pub id: usize,
    pub found_by: Vec<String>,
    pub length: usize,
    pub longest_run: usize,
    pub agents: usize,
    /// Steps given to an agent that failed at that action last time.
    pub failed_roles: usize,
    /// Steps given to an agent that succeeded at that action before.
    pub proven_roles: usize,
    /// Who does what: "a1: pick-up a1 c huge".
    pub steps: Vec<String>,
}

/// One agent's choice.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = CoalitionChoice)]
pub struct Choice {
    pub agent: String,
    pub candidate: usize,
    /// The rule that set it above the agent's next best plan (none: it found only this one).
    pub rule: Option<Rule>,
    pub reason: String,
}

/// The plan the coalition settled on: its actions and the report.
pub struct Settled {
    pub plan: Vec<ActionId>,
    pub speaker: Sym,
    pub report: Coalition,
}

fn shape(task: &GroundTask, plan: &[ActionId]) -> Shape {
    let sy = &task.model.symbols;
    Shape {
        actors: plan
            .iter()
            .map(|&a| task.actions[a as usize].agent.map(|g| sy.name(g).to_string()))
            .collect(),
        actions: plan
            .iter()
            .map(|&a| sy.name(task.actions[a as usize].name).to_string())
            .collect(),
        args: plan
            .iter()
            .map(|&a| {
                let args: Vec<&str> = task.actions[a as usize].args.iter().map(|&x| sy.name(x)).collect();
                args.join(" ")
            })
            .collect(),
    }
}

/// The candidate plans agent `me` finds for the course of actions `found`: `found` itself,
/// then its role assignments in the agent's order of preference.
fn reflect(
    task: &GroundTask,
    roles: &assign::Roles,
    found: &[ActionId],
    me: Sym,
    outcomes: &[Outcome],
) -> Vec<Vec<ActionId>> {
    let sy = &task.model.symbols;
    let failed = |a: ActionId| {
        let act = &task.actions[a as usize];
        act.agent
            .is_some_and(|g| select::latest(outcomes, sy.name(g), sy.name(act.name)).is_some_and(|o| !o.success))
    };
    let order = |i: usize, prev: Option<Sym>, alts: &mut Vec<ActionId>| {
        let original = task.actions[found[i] as usize].agent;
        alts.sort_by_key(|&a| {
            let g = task.actions[a as usize].agent;
            (
                failed(a),
                g != prev,
                g != Some(me),
                g != original,
                g.map(|s| sy.name(s).to_string()),
            )
        });
    };
    let mut out = vec![found.to_vec()];
    for p in assign::assignments(task, roles, found, &order, BOUNDS) {
        if !out.contains(&p) {
            out.push(p);
        }
    }
    out
}

/// The ground actions of agents whose latest outcome at that action was a failure: a course
/// of actions planned without them is one that avoids those agents in those roles.
pub fn failed_actions(task: &GroundTask, outcomes: &[Outcome]) -> Vec<ActionId> {
    if outcomes.is_empty() {
        return vec![];
    }
    let outcomes = &select::latest_only(outcomes);
    let sy = &task.model.symbols;
    (0..task.actions.len() as ActionId)
        .filter(|&a| {
            let act = &task.actions[a as usize];
            !act.hidden
                && act.agent.is_some_and(|g| {
                    select::latest(outcomes, sy.name(g), sy.name(act.name)).is_some_and(|o| !o.success)
                })
        })
        .collect()
}

/// Settles a coalition on a plan for the courses of actions `courses` (valid plans of
/// `task`: the search's, and one planned around earlier failures when there is one).
/// `None` when the task has fewer than two agents or no course.
pub fn settle(task: &GroundTask, courses: &[Vec<ActionId>], seed: u64, outcomes: &[Outcome]) -> Option<Settled> {
    if task.agents.len() < 2 || courses.is_empty() {
        return None;
    }
    let outcomes = &select::latest_only(outcomes);
    let sy = &task.model.symbols;
    let roles = assign::Roles::new(task);
    let plans_of = |me: Sym| {
        let mut mine: Vec<Vec<ActionId>> = vec![];
        for found in courses {
            for p in reflect(task, &roles, found, me, outcomes) {
                if !mine.contains(&p) {
                    mine.push(p);
                }
            }
        }
        mine
    };
    // Agents work in parallel, a worker per core at most (agent k on worker k mod W); the
    // results go back in agent order, whatever finishes first.
    let workers = std::thread::available_parallelism()
        .map_or(2, |n| n.get())
        .min(task.agents.len());
    let mut found_by_agent: Vec<Vec<Vec<ActionId>>> = vec![vec![]; task.agents.len()];
    std::thread::scope(|s| {
        let plans_of = &plans_of;
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                s.spawn(move || {
                    (w..task.agents.len())
                        .step_by(workers)
                        .map(|k| (k, plans_of(task.agents[k])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (k, plans) in h.join().expect("a role assignment worker panicked") {
                found_by_agent[k] = plans;
            }
        }
    });
    // The union of every agent's plans, each once, in order of first finding.
    let mut plans: Vec<Vec<ActionId>> = vec![];
    let mut found_by: Vec<Vec<String>> = vec![];
    let mut own: Vec<Vec<usize>> = vec![];
    for (k, list) in found_by_agent.iter().enumerate() {
        let mut mine = vec![];
        for p in list {
            let id = match plans.iter().position(|q| q == p) {
                Some(id) => id,
                None => {
                    plans.push(p.clone());
                    found_by.push(vec![]);
                    plans.len() - 1
                }
            };
            found_by[id].push(sy.name(task.agents[k]).to_string());
            mine.push(id);
        }
        own.push(mine);
    }
    let all: Vec<(Shape, Figures)> = plans
        .iter()
        .map(|p| {
            let s = shape(task, p);
            let f = Figures::of(&s, outcomes);
            (s, f)
        })
        .collect();
    let names: Vec<String> = task.agents.iter().map(|&a| sy.name(a).to_string()).collect();
    let d = decide(&names, &all, &own, seed)?;
    let winner = d.winner;
    // The speaker: the first agent that voted for the plan and takes part in it (else the
    // first that voted for it).
    let voters: Vec<usize> = (0..names.len()).filter(|&k| d.picked[k] == winner).collect();
    let speaker_k = *voters
        .iter()
        .find(|&&k| Figures::involves(&all[winner].0, &names[k]))
        .or(voters.first())?;
    let speaker = task.agents[speaker_k];
    let communication = if names.len() == 2 { "notify" } else { "broadcast" };
    let why = format!(
        "{}{}",
        d.sentence(&names, ""),
        failures_heeded(task, &all, outcomes, &plans[winner])
    );
    let candidates = plans
        .iter()
        .zip(&all)
        .enumerate()
        .map(|(id, (p, (_, f)))| Candidate {
            id,
            found_by: found_by[id].clone(),
            length: f.length,
            longest_run: f.longest_run,
            agents: f.agents,
            failed_roles: f.failed_roles,
            proven_roles: f.proven_roles,
            steps: p.iter().map(|&a| step_text(task, a)).collect(),
        })
        .collect();
    Some(Settled {
        plan: plans[winner].clone(),
        speaker,
        report: d.into_report(
            names.clone(),
            sy.name(speaker).to_string(),
            communication,
            candidates,
            seed,
            why,
        ),
    })
}

/// "a1: pick-up a1 c huge".
fn step_text(task: &GroundTask, a: ActionId) -> String {
    let act = &task.actions[a as usize];
    let sy = &task.model.symbols;
    let mut s = act.agent.map_or_else(String::new, |g| format!("{}: ", sy.name(g)));
    s.push_str(sy.name(act.name));
    for &x in act.args.iter() {
        s.push(' ');
        s.push_str(sy.name(x));
    }
    s
}

/// What a coalition decided: each agent's choice, the votes and the winner.
pub struct Decision {
    pub choices: Vec<Choice>,
    /// Each agent's choice (a candidate id), in agent order.
    pub picked: Vec<usize>,
    pub winner: usize,
    pub votes: Vec<usize>,
    pub tie_broken: bool,
}

impl Decision {
    /// The plan JSON's record of this decision, with the rest of what it says.
    pub fn into_report(
        self,
        agents: Vec<String>,
        speaker: String,
        communication: &str,
        candidates: Vec<Candidate>,
        seed: u64,
        why: String,
    ) -> Coalition {
        Coalition {
            agents,
            speaker,
            communication: communication.into(),
            candidates,
            choices: self.choices,
            votes: self.votes,
            winner: self.winner,
            tie_broken: self.tie_broken,
            seed,
            why,
        }
    }
}

/// Each agent (`names[k]`) chooses among its own candidates (`own[k]`, ids into `all`) by
/// the rules; then the vote.
pub fn decide(names: &[String], all: &[(Shape, Figures)], own: &[Vec<usize>], seed: u64) -> Option<Decision> {
    let mut choices = vec![];
    let mut picked = vec![];
    for (k, name) in names.iter().enumerate() {
        let (c, rule) = select::choose(name, seed, all, &own[k])?;
        picked.push(c);
        choices.push(Choice {
            agent: name.clone(),
            candidate: c,
            rule,
            reason: match rule {
                Some(r) => format!(
                    "of the {} plans {name} found, it chose plan {c}: {}",
                    own[k].len(),
                    r.describe()
                ),
                None => format!("{name} found only plan {c}"),
            },
        });
    }
    let (winner, votes, tie_broken) = select::vote(seed, all, &picked)?;
    Some(Decision {
        choices,
        picked,
        winner,
        votes,
        tie_broken,
    })
}

impl Decision {
    /// "The coalition of … chose plan W`detail` with V of N votes (… chose it); RULE."
    pub fn sentence(&self, names: &[String], detail: &str) -> String {
        let w = self.winner;
        let voters: Vec<String> = self
            .choices
            .iter()
            .filter(|c| c.candidate == w)
            .map(|c| c.agent.clone())
            .collect();
        let mut s = format!(
            "The coalition of {} chose plan {w}{detail} with {} of {} votes ({} chose it)",
            crate::engine::explain::list(names),
            self.votes[w],
            names.len(),
            crate::engine::explain::list(&voters)
        );
        if self.tie_broken {
            s.push_str(", a tie settled by the selection rules and the seed");
        }
        if let Some(r) = self.choices.iter().find(|c| c.candidate == w).and_then(|c| c.rule) {
            s.push_str(&format!("; {}", r.describe()));
        }
        s.push('.');
        s
    }
}

/// What earlier failures changed: a sentence for each failure some candidate would repeat.
fn failures_heeded(task: &GroundTask, all: &[(Shape, Figures)], outcomes: &[Outcome], plan: &[ActionId]) -> String {
    let mut s = String::new();
    // What the recorded interactions changed: each failure someone's plan would repeat.
    let sy = &task.model.symbols;
    let mut told: Vec<(String, String)> = vec![];
    for o in outcomes.iter().rev() {
        if told.iter().any(|(a, x)| *a == o.agent && *x == o.action) {
            continue;
        }
        told.push((o.agent.clone(), o.action.clone()));
        if o.success || select::latest(outcomes, &o.agent, &o.action) != Some(o) {
            continue;
        }
        let relevant = all.iter().any(|(sh, _)| {
            sh.actors
                .iter()
                .zip(&sh.actions)
                .any(|(a, x)| a.as_deref() == Some(&o.agent) && *x == o.action)
        });
        if !relevant {
            continue;
        }
        let doers: Vec<String> = plan
            .iter()
            .map(|&a| &task.actions[a as usize])
            .filter(|act| sy.name(act.name) == o.action)
            .filter_map(|act| act.agent.map(|g| sy.name(g).to_string()))
            .fold(vec![], |mut v, g| {
                if !v.contains(&g) {
                    v.push(g);
                }
                v
            });
        let what = if o.what.is_empty() {
            o.action.clone()
        } else {
            o.what.clone()
        };
        if doers.contains(&o.agent) {
            s.push_str(&format!(
                " {} failed to {what} last time, but no other agent can do it here, so {} does it again.",
                o.agent, o.agent
            ));
        } else if !doers.is_empty() {
            s.push_str(&format!(
                " {} failed to {what} last time; {} {} it.",
                o.agent,
                crate::engine::explain::list(&doers),
                if doers.len() == 1 { "does" } else { "do" }
            ));
        }
    }
    s
}

/// The third person of a phrase's first word ("stack b a" → "stacks b a").
pub fn third_person(phrase: &str) -> String {
    let (verb, rest) = phrase.split_once(' ').unwrap_or((phrase, ""));
    let verb = if verb.ends_with('s') || verb.ends_with("sh") || verb.ends_with("ch") || verb.ends_with('x') {
        format!("{verb}es")
    } else if verb.ends_with('y') && !verb.ends_with("ay") && !verb.ends_with("ey") && !verb.ends_with("oy") {
        format!("{}ies", &verb[..verb.len() - 1])
    } else {
        format!("{verb}s")
    };
    if rest.is_empty() {
        verb
    } else {
        format!("{verb} {rest}")
    }
}

/// The message the speaker sends: "I, a1, made a plan: I pick up c, a2 picks up b, …; a2,
/// please do steps 2 and 3." (the steps of the plan, 1-based, as shown).
pub fn message(task: &GroundTask, plan: &[ActionId], speaker: Sym) -> String {
    let sy = &task.model.symbols;
    let phrases: Vec<String> = plan
        .iter()
        .map(|&a| {
            let act = &task.actions[a as usize];
            let p = crate::engine::explain::action_phrase(task, a);
            match act.agent {
                Some(g) if g != speaker => format!("{} {}", sy.name(g), third_person(&p)),
                _ => format!("I {p}"),
            }
        })
        .collect();
    let mut s = format!("I, {}, made a plan: {}", sy.name(speaker), phrases.join(", "));
    let mut asks = vec![];
    for &g in task.agents.iter().filter(|&&g| g != speaker) {
        let mine: Vec<String> = plan
            .iter()
            .enumerate()
            .filter(|(_, a)| task.actions[**a as usize].agent == Some(g))
            .map(|(i, _)| (i + 1).to_string())
            .collect();
        asks.push(match mine.len() {
            0 => format!("{}, nothing is needed of you this time", sy.name(g)),
            1 => format!("{}, please do step {}", sy.name(g), mine[0]),
            _ => format!(
                "{}, please do steps {}",
                sy.name(g),
                crate::engine::explain::list(&mine)
            ),
        });
    }
    if !asks.is_empty() {
        s.push_str("; ");
        s.push_str(&asks.join("; "));
    }
    s.push('.');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn third_person_of_action_verbs() {
        assert_eq!(third_person("stack b a"), "stacks b a");
        assert_eq!(third_person("pick up c"), "picks up c");
        assert_eq!(third_person("push box"), "pushes box");
        assert_eq!(third_person("fly plane"), "flies plane");
        assert_eq!(third_person("load truck p t1"), "loads truck p t1");
        assert_eq!(third_person("play"), "plays");
    }
}
