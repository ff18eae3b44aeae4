//! Plan selection in a coalition: each agent ranks the candidate plans it found by the
//! paper's rules, in order — the shortest; the longest uninterrupted run of one agent's
//! actions (a communication channel may not be stable); the fewest agents; the planning
//! agent involved — then a deterministic seeded tie-break; and the coalition settles on one
//! plan by a vote over each agent's choice (the "auction").
//!
//! Before the paper's rules comes what the coalition learnt from earlier interactions: a
//! plan that gives an action to an agent whose latest outcome at that action was a failure
//! is set aside while another plan avoids it; among the rest, ties go to the plan whose
//! agents succeeded at their actions before.

use serde::{Deserialize, Serialize};
use std::cmp::Ordering;

/// What the rules read of a candidate plan: who does each step (`None`: an action of no
/// agent), the action of each step, and its arguments (so that the seeded tie-break tells
/// apart plans alike but for their objects).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Shape {
    pub actors: Vec<Option<String>>,
    pub actions: Vec<String>,
    /// Each step's arguments, space-separated.
    pub args: Vec<String>,
}

/// The figures each rule compares.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Figures {
    pub length: usize,
    /// The longest run of consecutive steps by one agent.
    pub longest_run: usize,
    pub agents: usize,
    /// Steps given to an agent whose latest outcome at that action was a failure.
    pub failed_roles: usize,
    /// Steps given to an agent whose latest outcome at that action was a success.
    pub proven_roles: usize,
}

/// How an agent fared at an action, as the experience base recorded it (latest last).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Outcome {
    pub agent: String,
    pub action: String,
    pub success: bool,
    /// The step as it was done ("stack c b"), for the explanation.
    pub what: String,
}

/// The latest outcome of each agent at each action, oldest first: what the rules read, and
/// a list as short as the pairs (a base may hold thousands of reports).
pub fn latest_only(outcomes: &[Outcome]) -> Vec<Outcome> {
    let mut seen: rustc_hash::FxHashSet<(&str, &str)> = Default::default();
    let mut out: Vec<Outcome> = outcomes
        .iter()
        .rev()
        .filter(|o| seen.insert((o.agent.as_str(), o.action.as_str())))
        .cloned()
        .collect();
    out.reverse();
    out
}

/// The latest outcome of `agent` at `action`, if any.
pub fn latest<'a>(outcomes: &'a [Outcome], agent: &str, action: &str) -> Option<&'a Outcome> {
    outcomes.iter().rev().find(|o| o.agent == agent && o.action == action)
}

impl Figures {
    pub fn of(s: &Shape, outcomes: &[Outcome]) -> Figures {
        let mut longest = 0;
        let mut run = 0;
        let mut prev: Option<&str> = None;
        for a in &s.actors {
            match (a.as_deref(), prev) {
                (Some(x), Some(p)) if x == p => run += 1,
                (Some(_), _) => run = 1,
                (None, _) => run = 0,
            }
            longest = longest.max(run);
            prev = a.as_deref();
        }
        let mut agents: Vec<&str> = s.actors.iter().flatten().map(String::as_str).collect();
        agents.sort_unstable();
        agents.dedup();
        let role = |want: bool| {
            s.actors
                .iter()
                .zip(&s.actions)
                .filter(|(a, act)| {
                    a.as_deref()
                        .and_then(|a| latest(outcomes, a, act))
                        .is_some_and(|o| o.success == want)
                })
                .count()
        };
        Figures {
            length: s.actions.len(),
            longest_run: longest,
            agents: agents.len(),
            failed_roles: role(false),
            proven_roles: role(true),
        }
    }

    pub fn involves(s: &Shape, agent: &str) -> bool {
        s.actors.iter().flatten().any(|a| a == agent)
    }
}

/// The rule that put one candidate before another in a ranking (for the explanation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = SelectionRule)]
pub enum Rule {
    /// Fewer steps given to agents that failed at them last time.
    AvoidsFailures,
    Shortest,
    LongestRun,
    FewestAgents,
    PlannerInvolved,
    /// More steps given to agents that succeeded at them before.
    ProvenAgents,
    TieBreak,
}

impl Rule {
    pub fn describe(self) -> &'static str {
        match self {
            Rule::AvoidsFailures => "it avoids the agents that failed at their actions last time",
            Rule::Shortest => "it is the shortest",
            Rule::LongestRun => "it has the longest uninterrupted run of one agent's actions",
            Rule::FewestAgents => "it needs the fewest agents",
            Rule::PlannerInvolved => "the planning agent takes part in it",
            Rule::ProvenAgents => "its agents succeeded at their actions before",
            Rule::TieBreak => "the seeded tie-break chose it among equals",
        }
    }
}

/// A deterministic tie-break key: FNV-1a over the seed, the ranking agent and the plan.
pub fn tie_key(seed: u64, agent: &str, s: &Shape) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    };
    eat(agent.as_bytes());
    for ((a, act), args) in s.actors.iter().zip(&s.actions).zip(&s.args) {
        eat(a.as_deref().unwrap_or("").as_bytes());
        eat(act.as_bytes());
        eat(args.as_bytes());
    }
    h
}

/// Compares two candidates as `agent` ranks them; `Less` = `a` first. Returns the rule that
/// decided (`None` only for two identical plans).
pub fn compare(agent: &str, seed: u64, a: (&Shape, &Figures), b: (&Shape, &Figures)) -> (Ordering, Option<Rule>) {
    let steps: [(Rule, Ordering); 6] = [
        (Rule::AvoidsFailures, a.1.failed_roles.cmp(&b.1.failed_roles)),
        (Rule::Shortest, a.1.length.cmp(&b.1.length)),
        (Rule::LongestRun, b.1.longest_run.cmp(&a.1.longest_run)),
        (Rule::FewestAgents, a.1.agents.cmp(&b.1.agents)),
        (
            Rule::PlannerInvolved,
            Figures::involves(b.0, agent).cmp(&Figures::involves(a.0, agent)),
        ),
        (Rule::ProvenAgents, b.1.proven_roles.cmp(&a.1.proven_roles)),
    ];
    for (rule, o) in steps {
        if o != Ordering::Equal {
            return (o, Some(rule));
        }
    }
    match tie_key(seed, agent, a.0).cmp(&tie_key(seed, agent, b.0)) {
        Ordering::Equal => (Ordering::Equal, None),
        o => (o, Some(Rule::TieBreak)),
    }
}

/// One agent's choice among `candidates` (indices into `all`): the best by [`compare`], and
/// the rule that set it above the runner-up (`None` when it was the only candidate).
pub fn choose(agent: &str, seed: u64, all: &[(Shape, Figures)], candidates: &[usize]) -> Option<(usize, Option<Rule>)> {
    let mut order: Vec<usize> = candidates.to_vec();
    order.sort_by(|&x, &y| {
        let (o, _) = compare(agent, seed, (&all[x].0, &all[x].1), (&all[y].0, &all[y].1));
        o.then(x.cmp(&y))
    });
    order.dedup();
    let best = *order.first()?;
    let why = order
        .get(1)
        .and_then(|&r| compare(agent, seed, (&all[best].0, &all[best].1), (&all[r].0, &all[r].1)).1);
    Some((best, why))
}

/// The vote: each agent's choice counts once; the most chosen plan wins. A tie between
/// equally chosen plans is settled by the same rules with no agent's preference (the
/// planning-agent rule compares nothing) and the seed, then by the lower index.
/// Returns the winner, the votes per candidate, and whether a tie was broken.
pub fn vote(seed: u64, all: &[(Shape, Figures)], choices: &[usize]) -> Option<(usize, Vec<usize>, bool)> {
    let mut votes = vec![0usize; all.len()];
    for &c in choices {
        votes[c] += 1;
    }
    let most = *votes.iter().max()?;
    if most == 0 {
        return None;
    }
    let tied: Vec<usize> = (0..all.len()).filter(|&i| votes[i] == most).collect();
    let winner = *tied.iter().min_by(|&&x, &&y| {
        let (o, _) = compare("", seed, (&all[x].0, &all[x].1), (&all[y].0, &all[y].1));
        o.then(x.cmp(&y))
    })?;
    Some((winner, votes, tied.len() > 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(steps: &[(&str, &str)]) -> Shape {
        Shape {
            actors: steps
                .iter()
                .map(|(a, _)| (!a.is_empty()).then(|| a.to_string()))
                .collect(),
            actions: steps.iter().map(|(_, x)| x.to_string()).collect(),
            args: steps.iter().map(|_| String::new()).collect(),
        }
    }

    /// An outcome of `agent` at `action` (what was done left empty: the rules do not read it).
    fn o(agent: &str, action: &str, success: bool) -> Outcome {
        Outcome {
            agent: agent.into(),
            action: action.into(),
            success,
            what: String::new(),
        }
    }

    fn set(shapes: Vec<Shape>, outcomes: &[Outcome]) -> Vec<(Shape, Figures)> {
        shapes
            .into_iter()
            .map(|s| {
                let f = Figures::of(&s, outcomes);
                (s, f)
            })
            .collect()
    }

    #[test]
    fn figures_count_runs_agents_and_roles() {
        let s = shape(&[
            ("a1", "pick"),
            ("a1", "stack"),
            ("a2", "pick"),
            ("", "tick"),
            ("a2", "stack"),
        ]);
        let f = Figures::of(&s, &[o("a2", "stack", false), o("a1", "pick", true)]);
        assert_eq!(
            (f.length, f.longest_run, f.agents, f.failed_roles, f.proven_roles),
            (5, 2, 2, 1, 1)
        );
    }

    #[test]
    fn only_the_latest_outcome_of_each_agent_at_each_action_is_kept() {
        let all = vec![
            o("a2", "stack", false),
            o("a3", "stack", true),
            o("a2", "stack", true),
            o("a2", "pick", false),
        ];
        assert_eq!(latest_only(&all), vec![all[1].clone(), all[2].clone(), all[3].clone()]);
        for (a, x) in [("a2", "stack"), ("a3", "stack"), ("a2", "pick")] {
            assert_eq!(latest(&latest_only(&all), a, x), latest(&all, a, x));
        }
    }

    /// Each rule decides where the rules before it tie: (the agent choosing, the two plans,
    /// the winner and the rule that picked it).
    #[test]
    fn the_rules_decide_in_their_order() {
        type Case<'a> = (&'a str, [&'a [(&'a str, &'a str)]; 2], (usize, Rule));
        let cases: [Case; 5] = [
            // The shortest plan first.
            (
                "a1",
                [&[("a1", "x"), ("a2", "y"), ("a1", "z")], &[("a2", "x"), ("a1", "y")]],
                (1, Rule::Shortest),
            ),
            // Among equally short plans, the longest run of one agent.
            (
                "a1",
                [
                    &[("a1", "x"), ("a2", "y"), ("a1", "z")],
                    &[("a2", "x"), ("a2", "y"), ("a1", "z")],
                ],
                (1, Rule::LongestRun),
            ),
            // Then the fewest agents.
            (
                "a3",
                [
                    &[("a1", "x"), ("a1", "y"), ("a2", "z"), ("a3", "w")],
                    &[("a1", "x"), ("a1", "y"), ("a2", "z"), ("a2", "w")],
                ],
                (1, Rule::FewestAgents),
            ),
            // Then a plan the planning agent takes part in.
            (
                "a1",
                [&[("a2", "x"), ("a2", "y")], &[("a1", "x"), ("a1", "y")]],
                (1, Rule::PlannerInvolved),
            ),
            (
                "a2",
                [&[("a2", "x"), ("a2", "y")], &[("a1", "x"), ("a1", "y")]],
                (0, Rule::PlannerInvolved),
            ),
        ];
        for (agent, plans, (winner, rule)) in cases {
            let all = set(plans.iter().map(|p| shape(p)).collect(), &[]);
            assert_eq!(
                choose(agent, 0, &all, &[0, 1]),
                Some((winner, Some(rule))),
                "{agent} {plans:?}"
            );
        }
    }

    #[test]
    fn then_the_seeded_tie_break_which_is_deterministic() {
        let all = set(
            vec![shape(&[("a1", "x"), ("a2", "y")]), shape(&[("a2", "x"), ("a1", "y")])],
            &[],
        );
        let picks: Vec<usize> = (0..32)
            .map(|seed| {
                let (c, why) = choose("a1", seed, &all, &[0, 1]).unwrap();
                assert_eq!(why, Some(Rule::TieBreak));
                assert_eq!(
                    choose("a1", seed, &all, &[1, 0]).unwrap().0,
                    c,
                    "order of the candidates"
                );
                c
            })
            .collect();
        // Some seeds pick each: the tie-break is the seed's, not a fixed preference.
        assert!(picks.contains(&0) && picks.contains(&1), "{picks:?}");
        // Plans alike but for their objects are told apart by the seed as well.
        let mut a = shape(&[("a1", "pick-up"), ("a2", "stack")]);
        let mut b = a.clone();
        a.args = vec!["c".into(), "b a".into()];
        b.args = vec!["b".into(), "c a".into()];
        let all = set(vec![a, b], &[]);
        let picks: Vec<usize> = (0..32)
            .map(|seed| {
                let (c, why) = choose("a1", seed, &all, &[0, 1]).unwrap();
                assert_eq!(why, Some(Rule::TieBreak));
                c
            })
            .collect();
        assert!(picks.contains(&0) && picks.contains(&1), "{picks:?}");
    }

    #[test]
    fn a_failed_role_is_avoided_before_any_other_rule_and_proven_agents_break_ties() {
        let failed = [o("a2", "stack", false)];
        // The plan avoiding a2's stack is longer, and still chosen.
        let all = set(
            vec![
                shape(&[("a2", "pick"), ("a2", "stack")]),
                shape(&[("a3", "pick"), ("a3", "move"), ("a3", "stack")]),
            ],
            &failed,
        );
        assert_eq!(choose("a2", 0, &all, &[0, 1]), Some((1, Some(Rule::AvoidsFailures))));
        // A later success at the same action wins the agent back.
        let again = [failed[0].clone(), o("a2", "stack", true)];
        let all = set(
            vec![
                shape(&[("a2", "pick"), ("a2", "stack")]),
                shape(&[("a3", "pick"), ("a3", "stack")]),
            ],
            &again,
        );
        assert_eq!(choose("a1", 0, &all, &[0, 1]), Some((0, Some(Rule::ProvenAgents))));
    }

    #[test]
    fn the_vote_takes_the_majority_and_breaks_ties_by_the_rules() {
        let all = set(
            vec![
                shape(&[("a1", "x"), ("a1", "y"), ("a1", "z")]),
                shape(&[("a2", "x"), ("a2", "y")]),
                shape(&[("a3", "x"), ("a3", "y")]),
            ],
            &[],
        );
        assert_eq!(vote(0, &all, &[0, 0, 1]), Some((0, vec![2, 1, 0], false)));
        // One vote each: the shortest two tie on every rule but the seed.
        let (w, votes, tie) = vote(7, &all, &[0, 1, 2]).unwrap();
        assert_eq!((votes, tie), (vec![1, 1, 1], true));
        assert!(w == 1 || w == 2);
        assert_eq!(vote(7, &all, &[2, 1, 0]).unwrap().0, w, "order of the votes");
        assert_eq!(vote(0, &all, &[]), None);
    }
}
