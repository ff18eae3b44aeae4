//! Situations as bitsets over fact ids, stored in one flat arena with a hash table on top
//! for duplicate detection: no per-node allocation, no cloning of the world model.

use crate::engine::task::{ActionId, FactId, GroundAction, GroundTask};
use hashbrown::HashTable;
use std::hash::Hasher;

/// A borrowed situation: the fact bits.
pub type Bits = [u64];

pub fn words_for(facts: usize) -> usize {
    facts.div_ceil(64).max(1)
}

#[inline]
pub fn has(bits: &Bits, f: FactId) -> bool {
    bits[(f >> 6) as usize] >> (f & 63) & 1 == 1
}

#[inline]
pub fn set(bits: &mut Bits, f: FactId) {
    bits[(f >> 6) as usize] |= 1 << (f & 63);
}

#[inline]
pub fn clear(bits: &mut Bits, f: FactId) {
    bits[(f >> 6) as usize] &= !(1 << (f & 63));
}

pub fn from_facts(facts: &[FactId], words: usize) -> Vec<u64> {
    let mut b = vec![0; words];
    for &f in facts {
        set(&mut b, f);
    }
    b
}

/// Whether `s` holds every fact of `pos` and none of `neg`.
#[inline]
pub fn meets(s: &Bits, pos: &[FactId], neg: &[FactId]) -> bool {
    pos.iter().all(|&f| has(s, f)) && neg.iter().all(|&f| !has(s, f))
}

/// Whether `s` is a goal situation of `task`.
#[inline]
pub fn at_goal(task: &GroundTask, s: &Bits) -> bool {
    meets(s, &task.goal, &task.goal_neg)
}

/// The actions on the path from a search tree's root to node `id`, in order; `step` gives a
/// node's parent and the action that led to it, `None` at the root.
pub fn path_to(mut id: u32, step: impl Fn(u32) -> Option<(u32, ActionId)>) -> Vec<ActionId> {
    let mut plan = vec![];
    while let Some((parent, action)) = step(id) {
        plan.push(action);
        id = parent;
    }
    plan.reverse();
    plan
}

/// Is `a` applicable in `s` (all positive conditions true, all negative ones false)?
#[inline]
pub fn applicable(s: &Bits, a: &GroundAction) -> bool {
    a.pre.iter().all(|&f| has(s, f)) && a.pre_neg.iter().all(|&f| !has(s, f))
}

/// The predicted next situation: `out` = result of applying `a` (an action of `task`) in `s`,
/// with the task's derived facts recomputed.
#[inline]
pub fn apply(task: &GroundTask, s: &Bits, a: &GroundAction, out: &mut Vec<u64>) {
    apply_effects(s, a, out);
    task.axioms.derive(out);
}

/// `a`'s own effects on `s` (deletes before adds; conditional effects evaluated in `s`).
pub fn apply_effects(s: &Bits, a: &GroundAction, out: &mut Vec<u64>) {
    out.clear();
    out.extend_from_slice(s);
    if a.cond.is_empty() {
        for &f in &a.del {
            clear(out, f);
        }
        for &f in &a.add {
            set(out, f);
        }
        return;
    }
    let fire: Vec<bool> = a
        .cond
        .iter()
        .map(|c| c.pre.iter().all(|&f| has(s, f)) && c.pre_neg.iter().all(|&f| !has(s, f)))
        .collect();
    // Deletes before adds: an add wins over a delete of the same fact.
    for &f in &a.del {
        clear(out, f);
    }
    for (c, _) in a.cond.iter().zip(&fire).filter(|(_, on)| **on) {
        c.del.iter().for_each(|&f| clear(out, f));
    }
    for &f in &a.add {
        set(out, f);
    }
    for (c, _) in a.cond.iter().zip(&fire).filter(|(_, on)| **on) {
        c.add.iter().for_each(|&f| set(out, f));
    }
}

/// The facts true in `now` and not in `before`.
pub fn became_true<'a>(before: &'a Bits, now: &'a Bits) -> impl Iterator<Item = FactId> + 'a {
    set_bits(now.iter().zip(before).map(|(&n, &b)| n & !b))
}

pub fn true_facts(s: &Bits) -> impl Iterator<Item = FactId> + '_ {
    set_bits(s.iter().copied())
}

/// The positions of the bits set in a sequence of words.
fn set_bits(words: impl Iterator<Item = u64>) -> impl Iterator<Item = FactId> {
    words.enumerate().flat_map(|(w, word)| {
        let mut x = word;
        std::iter::from_fn(move || {
            if x == 0 {
                return None;
            }
            let t = x.trailing_zeros();
            x &= x - 1;
            Some((w as u32) * 64 + t)
        })
    })
}

/// The search space's memory: every situation reached, each once, by node id.
///
/// The table keeps each situation's 32-bit hash beside its id: growing the table then moves
/// entries without reading the situations again (millions of them: otherwise a rehash takes
/// a second of cache misses that no time limit can interrupt), and a lookup compares the
/// situation's bits only when the hashes agree.
pub struct SituationStore {
    words: usize,
    bits: Vec<u64>,
    table: HashTable<(u32, u32)>,
}

/// A situation's 64-bit hash (the store keeps it folded to 32 bits).
pub fn fingerprint(s: &Bits) -> u64 {
    let mut h = rustc_hash::FxHasher::default();
    for &w in s {
        h.write_u64(w);
    }
    h.finish()
}

/// The table's 64-bit hash from a stored 32-bit one (the table needs well-mixed high bits).
fn spread(h: u32) -> u64 {
    u64::from(h).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

impl SituationStore {
    pub fn new(words: usize) -> Self {
        SituationStore {
            words,
            bits: vec![],
            table: HashTable::new(),
        }
    }

    fn hash(&self, s: &Bits) -> u32 {
        let h = fingerprint(s);
        (h ^ (h >> 32)) as u32
    }

    pub fn get(&self, id: u32) -> &Bits {
        let i = id as usize * self.words;
        &self.bits[i..i + self.words]
    }

    pub fn len(&self) -> usize {
        self.bits.len() / self.words
    }

    pub fn is_empty(&self) -> bool {
        self.bits.is_empty()
    }

    pub fn contains(&self, s: &Bits) -> bool {
        let h = self.hash(s);
        let words = self.words;
        self.table
            .find(spread(h), |&(id, hh)| {
                hh == h && &self.bits[id as usize * words..(id as usize + 1) * words] == s
            })
            .is_some()
    }

    /// Inserts `s` unless present; returns (id, newly inserted).
    pub fn insert(&mut self, s: &Bits) -> (u32, bool) {
        let h = self.hash(s);
        let words = self.words;
        let bits = &self.bits;
        let eq = |&(id, hh): &(u32, u32)| hh == h && &bits[id as usize * words..(id as usize + 1) * words] == s;
        if let Some(&(id, _)) = self.table.find(spread(h), eq) {
            return (id, false);
        }
        let id = self.len() as u32;
        self.bits.extend_from_slice(s);
        self.table.insert_unique(spread(h), (id, h), |&(_, hh)| spread(hh));
        (id, true)
    }

    pub fn bytes(&self) -> usize {
        self.bits.len() * 8 + self.table.capacity() * 8
    }

    /// Forgets every situation and keeps the memory for the next ones (fresh pages cost a
    /// fault each: more than the situations' making on a search that starts over often).
    pub fn clear(&mut self) {
        self.bits.clear();
        self.table.clear();
    }
}
