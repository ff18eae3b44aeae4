//! Ground rules of derived predicates and their evaluation in a situation.
//!
//! A derived fact is never set by an action: after every step, all derived facts are
//! recomputed from the other facts, stratum by stratum, to the least fixpoint of the rules.
//! Within a stratum, each rule counts its conditions of that same stratum still false and
//! fires when the count reaches zero (as a relaxed-reachability pass, but exact: every other
//! condition is already final), so one evaluation costs the rules' total size.

use crate::engine::search::situation::{Bits, clear, has, set};
use crate::engine::task::FactId;

/// One ground rule: `head` holds when every fact of `pre` holds and none of `pre_neg`.
#[derive(Clone, Debug, PartialEq)]
pub struct AxiomRule {
    pub head: FactId,
    pub pre: Vec<FactId>,
    pub pre_neg: Vec<FactId>,
}

/// The derived facts' rules, ready for evaluation.
#[derive(Clone, Debug, Default)]
pub struct Axioms {
    /// Rules ordered by stratum; `strata[k]..strata[k + 1]` is stratum k.
    rules: Vec<Rule>,
    strata: Vec<u32>,
    /// Every derived fact, sorted: cleared before each evaluation.
    derived: Vec<FactId>,
    /// Conditions in the rules' own stratum: CSR fact → rules waiting for it.
    wait_start: Vec<u32>,
    wait: Vec<u32>,
}

#[derive(Clone, Debug)]
struct Rule {
    head: FactId,
    /// Conditions already final when the rule's stratum is evaluated (basic facts, lower
    /// strata), and those of its own stratum.
    fixed: Vec<FactId>,
    own: Vec<FactId>,
    neg: Vec<FactId>,
}

impl Axioms {
    /// Builds the evaluator; `stratum_of(f)` is the stratum of derived fact `f`'s predicate
    /// (`None` for a basic fact), and `facts` the number of facts of the task.
    pub fn new(rules: Vec<AxiomRule>, stratum_of: &dyn Fn(FactId) -> Option<u32>, facts: usize) -> Self {
        let mut rules: Vec<(u32, AxiomRule)> = rules
            .into_iter()
            .map(|r| (stratum_of(r.head).unwrap_or(0), r))
            .collect();
        rules.sort_by_key(|(s, _)| *s);
        let levels = rules.last().map_or(0, |(s, _)| *s + 1);
        let mut strata = vec![0u32; levels as usize + 1];
        for (s, _) in &rules {
            strata[*s as usize + 1] += 1;
        }
        for k in 1..strata.len() {
            strata[k] += strata[k - 1];
        }
        let mut derived: Vec<FactId> = rules.iter().map(|(_, r)| r.head).collect();
        derived.sort_unstable();
        derived.dedup();
        let rules: Vec<Rule> = rules
            .into_iter()
            .map(|(s, mut r)| {
                r.pre.sort_unstable();
                r.pre.dedup();
                r.pre_neg.sort_unstable();
                r.pre_neg.dedup();
                let (own, fixed) = r.pre.iter().partition(|&&f| stratum_of(f) == Some(s));
                Rule {
                    head: r.head,
                    fixed,
                    own,
                    neg: r.pre_neg,
                }
            })
            .collect();
        let mut count = vec![0u32; facts + 1];
        for r in &rules {
            for &f in &r.own {
                count[f as usize + 1] += 1;
            }
        }
        for i in 1..count.len() {
            count[i] += count[i - 1];
        }
        let mut fill = count.clone();
        let mut wait = vec![0u32; count[facts] as usize];
        for (k, r) in rules.iter().enumerate() {
            for &f in &r.own {
                wait[fill[f as usize] as usize] = k as u32;
                fill[f as usize] += 1;
            }
        }
        Axioms {
            rules,
            strata,
            derived,
            wait_start: if facts > 0 && !wait.is_empty() { count } else { vec![] },
            wait,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.rules.is_empty()
    }

    pub fn len(&self) -> usize {
        self.rules.len()
    }

    /// Every derived fact, sorted.
    pub fn derived(&self) -> &[FactId] {
        &self.derived
    }

    /// Each rule as (head, conditions, negated conditions), for the relaxation.
    pub fn rules(&self) -> impl Iterator<Item = (FactId, impl Iterator<Item = FactId> + '_, &[FactId])> + '_ {
        self.rules
            .iter()
            .map(|r| (r.head, r.fixed.iter().chain(&r.own).copied(), r.neg.as_slice()))
    }

    /// Replaces the derived facts of `s` by those its other facts imply.
    pub fn derive(&self, s: &mut Bits) {
        if self.rules.is_empty() {
            return;
        }
        for &f in &self.derived {
            clear(s, f);
        }
        // The conditions of lower strata and basic facts are final while a stratum is
        // evaluated, so a rule is tested on them when its own conditions have all become true.
        let holds = |s: &Bits, r: &Rule| r.fixed.iter().all(|&f| has(s, f)) && r.neg.iter().all(|&f| !has(s, f));
        let mut missing: Vec<u32> = self.rules.iter().map(|r| r.own.len() as u32).collect();
        let mut queue: Vec<FactId> = vec![];
        for k in 0..self.strata.len().saturating_sub(1) {
            let (lo, hi) = (self.strata[k] as usize, self.strata[k + 1] as usize);
            for r in &self.rules[lo..hi] {
                if r.own.is_empty() && holds(s, r) {
                    queue.push(r.head);
                }
            }
            while let Some(f) = queue.pop() {
                if has(s, f) {
                    continue;
                }
                set(s, f);
                if self.wait_start.is_empty() {
                    continue;
                }
                let (a, b) = (
                    self.wait_start[f as usize] as usize,
                    self.wait_start[f as usize + 1] as usize,
                );
                for &r in &self.wait[a..b] {
                    let r = r as usize;
                    missing[r] -= 1;
                    if missing[r] == 0 && holds(s, &self.rules[r]) {
                        queue.push(self.rules[r].head);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::search::situation::{from_facts, true_facts};

    fn rule(head: FactId, pre: &[FactId], pre_neg: &[FactId]) -> AxiomRule {
        AxiomRule {
            head,
            pre: pre.to_vec(),
            pre_neg: pre_neg.to_vec(),
        }
    }

    fn derive(ax: &Axioms, facts: &[FactId]) -> Vec<FactId> {
        let mut s = from_facts(facts, 1);
        ax.derive(&mut s);
        true_facts(&s).collect()
    }

    #[test]
    fn recursion_reaches_the_least_fixpoint() {
        // Facts 0..3 are edges 0→1, 1→2, 2→3 (basic); 10..13 "reachable from 0" (derived).
        // reach(0); reach(j) ← reach(i) ∧ edge(i, j). A cycle 13 → 13 must not make itself true.
        let rules = vec![
            rule(10, &[], &[]),
            rule(11, &[10, 0], &[]),
            rule(12, &[11, 1], &[]),
            rule(13, &[12, 2], &[]),
            rule(13, &[13], &[]),
        ];
        let ax = Axioms::new(rules, &|f| (f >= 10).then_some(0), 20);
        assert_eq!(derive(&ax, &[0, 1, 2]), vec![0, 1, 2, 10, 11, 12, 13]);
        assert_eq!(derive(&ax, &[0, 2]), vec![0, 2, 10, 11]);
        // Derived facts left over from an earlier situation are recomputed, not kept.
        assert_eq!(derive(&ax, &[2, 12, 13]), vec![2, 10]);
    }

    #[test]
    fn negation_reads_the_finished_lower_stratum() {
        // 10 ← 0 (stratum 0); 11 ← 1 ∧ ¬10 (stratum 1); 12 ← 11 (stratum 1).
        // Listing the higher stratum first must not matter.
        let rules = vec![rule(12, &[11], &[]), rule(11, &[1], &[10]), rule(10, &[0], &[])];
        let ax = Axioms::new(
            rules,
            &|f| match f {
                10 => Some(0),
                11 | 12 => Some(1),
                _ => None,
            },
            20,
        );
        assert_eq!(derive(&ax, &[1]), vec![1, 11, 12]);
        assert_eq!(derive(&ax, &[0, 1]), vec![0, 1, 10]);
        assert_eq!(derive(&ax, &[]), Vec::<FactId>::new());
    }
}
