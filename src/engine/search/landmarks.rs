//! Landmarks: facts every plan makes true at some point, and the closeness they give.
//!
//! The goal's facts are landmarks. Working back from each landmark `l` not true at the
//! start: activity spreads from the start through the relaxed significance network with `l`
//! held back; the actions that could then bring `l` about are its first achievers, and the
//! conditions they all share must hold just before `l` is first reached — landmarks ordered
//! before `l` (greedy-necessary orderings, as in LAMA's backchaining). A search counts the
//! landmarks its path has not reached yet plus those reached but lost and needed again (a
//! goal, or the condition of a landmark still to come): LAMA's landmark count, a second
//! closeness beside the relaxed-plan one that sees progress the other misses on plateaus.

use super::closeness::Closeness;
use super::situation::{Bits, became_true, has, true_facts};
use crate::engine::task::{FactId, GroundTask};

/// Discovery stops when it has walked this much (the closeness's relaxed actions, their
/// conditions and effects, once a landmark): about a tenth of a second on any task. Fewer
/// landmarks only weaken the count; every one found is still a landmark.
pub const DISCOVERY_WORK: u64 = 25_000_000;
/// At most this many landmarks (their bits are kept with every search node).
pub const MAX_LANDMARKS: usize = 1024;
const NONE: u32 = u32::MAX;

pub struct Landmarks {
    /// Landmark → its fact.
    fact: Vec<FactId>,
    /// Fact → its landmark, or `NONE`.
    of_fact: Vec<u32>,
    /// Landmarks `0..goals` are the goal's facts.
    goals: usize,
    /// CSR landmark → the landmarks ordered right before it.
    before_start: Vec<u32>,
    before: Vec<u32>,
    /// CSR landmark → the landmarks it is ordered right before.
    after_start: Vec<u32>,
    after: Vec<u32>,
}

impl Landmarks {
    /// The landmarks of reaching `task`'s goal from its start; `closeness` gives the relaxed
    /// actions (for the task's goal).
    pub fn discover(task: &GroundTask, closeness: &Closeness) -> Landmarks {
        let nf = task.facts.len();
        let mut init = vec![false; nf];
        for &f in &task.init {
            init[f as usize] = true;
        }
        // Fact → relaxed actions adding it.
        let (adders_start, adders) = csr(
            nf,
            (0..closeness.ops()).flat_map(|k| closeness.op_add(k).iter().map(move |&f| (f, k as u32))),
        );

        let mut fact: Vec<FactId> = vec![];
        let mut of_fact = vec![NONE; nf];
        let mut orderings: Vec<(u32, u32)> = vec![];
        for &g in &task.goal {
            if of_fact[g as usize] == NONE && fact.len() < MAX_LANDMARKS {
                of_fact[g as usize] = fact.len() as u32;
                fact.push(g);
            }
        }
        let goals = fact.len();
        let mut reach = Reach::new(closeness, nf);
        let per_pass = closeness.size().max(1);
        let mut work = 0u64;
        let mut next = 0;
        while next < fact.len() && work + per_pass <= DISCOVERY_WORK {
            let l = fact[next];
            let li = next as u32;
            next += 1;
            if init[l as usize] {
                continue;
            }
            work += per_pass;
            reach.without(closeness, &task.init, l);
            // The conditions every first achiever shares.
            let mut shared: Option<Vec<u32>> = None;
            let (a, b) = (adders_start[l as usize] as usize, adders_start[l as usize + 1] as usize);
            for &k in &adders[a..b] {
                let pre = closeness.op_pre(k as usize);
                if !pre.iter().all(|&p| reach.reached[p as usize]) {
                    continue;
                }
                shared = Some(match shared {
                    None => pre.to_vec(),
                    Some(s) => s.into_iter().filter(|p| pre.binary_search(p).is_ok()).collect(),
                });
                if shared.as_ref().is_some_and(Vec::is_empty) {
                    break;
                }
            }
            for p in shared.unwrap_or_default() {
                let pi = match of_fact[p as usize] {
                    NONE if fact.len() < MAX_LANDMARKS => {
                        of_fact[p as usize] = fact.len() as u32;
                        fact.push(p);
                        fact.len() as u32 - 1
                    }
                    NONE => continue,
                    pi => pi,
                };
                if pi != li {
                    orderings.push((pi, li));
                }
            }
        }
        orderings.sort_unstable();
        orderings.dedup();
        let n = fact.len();
        let (after_start, after) = csr(n, orderings.iter().copied());
        let (before_start, before) = csr(n, orderings.iter().map(|&(a, b)| (b, a)));
        Landmarks {
            fact,
            of_fact,
            goals,
            before_start,
            before,
            after_start,
            after,
        }
    }

    /// The landmarks' facts: the goal's first.
    pub fn facts(&self) -> &[FactId] {
        &self.fact
    }

    /// The landmarks ordered right before landmark `l` (indices into [`Landmarks::facts`]).
    pub fn before(&self, l: usize) -> &[u32] {
        &self.before[self.before_start[l] as usize..self.before_start[l + 1] as usize]
    }

    pub fn len(&self) -> usize {
        self.fact.len()
    }

    pub fn is_empty(&self) -> bool {
        self.fact.is_empty()
    }

    /// Words of a set of landmarks (one bit each).
    pub fn words(&self) -> usize {
        self.fact.len().div_ceil(64).max(1)
    }

    /// The landmarks reached by a path to `s` that reached `parent` before (`None`: `s` is
    /// the start), written to `out`.
    pub fn reached(&self, parent: Option<(&Bits, &[u64])>, s: &Bits, out: &mut Vec<u64>) {
        out.clear();
        match parent {
            None => {
                out.resize(self.words(), 0);
                for f in true_facts(s) {
                    self.mark(f, out);
                }
            }
            Some((before, reached)) => {
                out.extend_from_slice(reached);
                // Only facts that became true can be landmarks newly reached.
                for f in became_true(before, s) {
                    self.mark(f, out);
                }
            }
        }
    }

    #[inline]
    fn mark(&self, f: FactId, out: &mut [u64]) {
        let l = self.of_fact[f as usize];
        if l != NONE {
            out[(l >> 6) as usize] |= 1 << (l & 63);
        }
    }

    /// The landmark count of `s` reached along a path that reached `reached`: landmarks not
    /// reached yet, and those reached, false in `s` and needed again.
    pub fn count(&self, s: &Bits, reached: &[u64]) -> u32 {
        (0..self.fact.len())
            .filter(|&l| !is_set(reached, l) || self.needed_again(s, reached, l))
            .count() as u32
    }

    /// Whether the step from `before` (reached along a path that reached `reached`) to `s`
    /// makes a landmark true that is to be reached next: not reached yet with every landmark
    /// ordered before it reached, or needed again.
    pub fn reaches_next(&self, before: &Bits, s: &Bits, reached: &[u64]) -> bool {
        became_true(before, s).any(|f| self.progresses(f, s, reached))
    }

    fn progresses(&self, f: FactId, s: &Bits, reached: &[u64]) -> bool {
        let l = self.of_fact[f as usize];
        if l == NONE {
            return false;
        }
        let l = l as usize;
        if is_set(reached, l) {
            return self.needed_again(s, reached, l);
        }
        let (a, b) = (self.before_start[l] as usize, self.before_start[l + 1] as usize);
        self.before[a..b].iter().all(|&p| is_set(reached, p as usize))
    }

    /// Reached landmark `l` is false in `s` but a goal or a condition of one still to come.
    fn needed_again(&self, s: &Bits, reached: &[u64], l: usize) -> bool {
        if has(s, self.fact[l]) {
            return false;
        }
        if l < self.goals {
            return true;
        }
        let (a, b) = (self.after_start[l] as usize, self.after_start[l + 1] as usize);
        self.after[a..b].iter().any(|&c| !is_set(reached, c as usize))
    }
}

#[inline]
fn is_set(bits: &[u64], i: usize) -> bool {
    bits[i >> 6] >> (i & 63) & 1 == 1
}

/// CSR of `pairs` (from, to) sorted by `from` within `n` rows.
fn csr(n: usize, pairs: impl Iterator<Item = (u32, u32)>) -> (Vec<u32>, Vec<u32>) {
    let mut pairs: Vec<(u32, u32)> = pairs.collect();
    pairs.sort_unstable();
    let mut start = vec![0u32; n + 1];
    for &(a, _) in &pairs {
        start[a as usize + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    (start, pairs.into_iter().map(|(_, b)| b).collect())
}

/// Relaxed reachability from the start with one fact held back (scratch reused per pass).
struct Reach {
    reached: Vec<bool>,
    unsat: Vec<u32>,
    queue: Vec<u32>,
}

impl Reach {
    fn new(closeness: &Closeness, nf: usize) -> Self {
        Reach {
            reached: vec![false; nf],
            unsat: vec![0; closeness.ops()],
            queue: vec![],
        }
    }

    fn without(&mut self, c: &Closeness, init: &[FactId], held: FactId) {
        self.reached.fill(false);
        for k in 0..c.ops() {
            self.unsat[k] = c.op_pre(k).len() as u32;
        }
        self.queue.clear();
        for &f in init {
            if f != held && !self.reached[f as usize] {
                self.reached[f as usize] = true;
                self.queue.push(f);
            }
        }
        for &k in c.ops_without_pre() {
            self.fire(c, k as usize, held);
        }
        while let Some(f) = self.queue.pop() {
            for &k in c.op_uses(f) {
                let k = k as usize;
                self.unsat[k] -= 1;
                if self.unsat[k] == 0 {
                    self.fire(c, k, held);
                }
            }
        }
    }

    fn fire(&mut self, c: &Closeness, k: usize, held: FactId) {
        for &e in c.op_add(k) {
            if e != held && !self.reached[e as usize] {
                self.reached[e as usize] = true;
                self.queue.push(e);
            }
        }
    }
}
