//! An open list ordered by (key, tie-breaker), equal pairs by insertion order (first in,
//! first out, or newest first): one queue per pair instead of one heap of entries.
//!
//! Deferred evaluation gives every child its parent's distance, so a search holds millions
//! of entries under a few thousand pairs: here each costs its item alone (8 bytes) instead
//! of a heap entry with its key and order (24), and taking one out touches one queue
//! instead of sifting through a heap of millions.

use std::collections::{BTreeMap, VecDeque};

pub struct OpenList<T> {
    queues: BTreeMap<(u32, u32), VecDeque<T>>,
    newest_first: bool,
    len: usize,
    /// Items the queues have room for (what they hold in memory).
    capacity: usize,
}

impl<T> OpenList<T> {
    pub fn new(newest_first: bool) -> Self {
        OpenList {
            queues: BTreeMap::new(),
            newest_first,
            len: 0,
            capacity: 0,
        }
    }

    pub fn push(&mut self, key: u32, tie: u32, item: T) {
        let q = self.queues.entry((key, tie)).or_default();
        let before = q.capacity();
        q.push_back(item);
        self.capacity += q.capacity() - before;
        self.len += 1;
    }

    /// The item of the least (key, tie), the oldest (or newest) of them.
    pub fn pop(&mut self) -> Option<T> {
        let mut e = self.queues.first_entry()?;
        let q = e.get_mut();
        let item = if self.newest_first { q.pop_back() } else { q.pop_front() };
        if q.is_empty() {
            self.capacity -= q.capacity();
            e.remove();
        }
        self.len -= 1;
        item
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Memory the queues hold.
    pub fn bytes(&self) -> usize {
        self.capacity * std::mem::size_of::<T>() + self.queues.len() * 64
    }
}

#[cfg(test)]
mod tests {
    use super::OpenList;

    #[test]
    fn least_pair_first_then_insertion_order() {
        for newest_first in [false, true] {
            let mut o = OpenList::new(newest_first);
            for (i, (k, t)) in [(2, 0), (1, 5), (1, 3), (1, 3), (2, 0), (1, 5)].into_iter().enumerate() {
                o.push(k, t, i);
            }
            assert_eq!(o.len(), 6);
            let order: Vec<usize> = std::iter::from_fn(|| o.pop()).collect();
            let want = if newest_first {
                [3, 2, 5, 1, 4, 0]
            } else {
                [2, 3, 1, 5, 0, 4]
            };
            assert_eq!(order, want, "newest_first {newest_first}");
            assert!(o.is_empty());
            assert_eq!(o.bytes(), 0);
        }
    }
}
