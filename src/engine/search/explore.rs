//! Type-based exploration (Xie, Müller & Holte 2014): open situations grouped by
//! (distance, depth); a seeded generator picks a group, then a situation in it. Mixing these
//! picks into best-first search gets it off the long plateaus of the relaxed distance
//! without losing determinism (same input → same seed → same plan).

use super::best_first::Item;
use crate::engine::generate::Rng;
use rustc_hash::FxHashMap;

pub struct TypeBuckets {
    index: FxHashMap<(u32, u32), usize>,
    buckets: Vec<Vec<Item>>,
    len: usize,
    keys: Vec<(u32, u32)>,
    rng: Rng,
}

impl TypeBuckets {
    pub fn new(seed: u64) -> Self {
        TypeBuckets {
            index: Default::default(),
            buckets: vec![],
            len: 0,
            keys: vec![],
            rng: Rng::new(seed),
        }
    }

    pub fn push(&mut self, h: u32, g: u32, id: Item) {
        self.len += 1;
        let k = (h, g);
        let i = *self.index.entry(k).or_insert_with(|| {
            self.buckets.push(vec![]);
            self.keys.push(k);
            self.buckets.len() - 1
        });
        self.buckets[i].push(id);
    }

    pub fn is_empty(&self) -> bool {
        self.buckets.is_empty()
    }

    /// Situations held.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn pop(&mut self) -> Option<Item> {
        if self.buckets.is_empty() {
            return None;
        }
        self.len -= 1;
        let b = self.rng.below(self.buckets.len());
        let bucket = &mut self.buckets[b];
        let j = self.rng.below(bucket.len());
        let id = bucket.swap_remove(j);
        if bucket.is_empty() {
            // Remove the bucket, moving the last one into its place.
            self.index.remove(&self.keys[b]);
            self.buckets.swap_remove(b);
            self.keys.swap_remove(b);
            if b < self.keys.len() {
                self.index.insert(self.keys[b], b);
            }
        }
        Some(id)
    }
}
