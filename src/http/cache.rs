//! Finished plans' response bodies kept in memory for `GET /api/plans/{id}`: a finished plan
//! never changes (it can only be deleted, which removes it here).

use axum::body::Bytes;
use rustc_hash::FxHashMap;
use std::collections::VecDeque;

/// At most `cap` bodies of at most `max_bytes` in all; the oldest put goes first. One
/// eviction per put keeps each put short (emptying a full map at once stalled every request
/// waiting on its lock).
pub(crate) struct BodyCache {
    cap: usize,
    max_bytes: usize,
    bytes: usize,
    map: FxHashMap<i64, Bytes>,
    /// Ids in the order they were put (some may have been removed since).
    order: VecDeque<i64>,
}

impl BodyCache {
    pub fn new(cap: usize) -> Self {
        Self::with_bytes(cap, usize::MAX)
    }

    /// A cache bounded in bytes too (a body larger than `max_bytes` is not kept).
    pub fn with_bytes(cap: usize, max_bytes: usize) -> Self {
        BodyCache {
            cap: cap.max(1),
            max_bytes,
            bytes: 0,
            map: FxHashMap::default(),
            order: VecDeque::new(),
        }
    }

    pub fn get(&self, id: i64) -> Option<&Bytes> {
        self.map.get(&id)
    }

    pub fn put(&mut self, id: i64, body: Bytes) {
        if body.len() > self.max_bytes {
            return;
        }
        self.bytes += body.len();
        match self.map.insert(id, body) {
            None => self.order.push_back(id),
            Some(old) => self.bytes -= old.len(),
        }
        while self.map.len() > self.cap || self.bytes > self.max_bytes {
            match self.order.pop_front() {
                Some(old) => self.remove(old),
                None => break,
            }
        }
        // Ids removed by deletes linger in `order`: drop them before it outgrows the map.
        if self.order.len() > 2 * self.cap {
            let map = &self.map;
            self.order.retain(|id| map.contains_key(id));
        }
    }

    pub fn remove(&mut self, id: i64) {
        if let Some(b) = self.map.remove(&id) {
            self.bytes -= b.len();
        }
    }

    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.map.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_and_forgets_removed() {
        let mut c = BodyCache::new(3);
        for id in 1..=5 {
            c.put(id, Bytes::from(id.to_string()));
        }
        assert_eq!(c.len(), 3);
        assert!(c.get(1).is_none() && c.get(2).is_none());
        assert_eq!(c.get(5).map(|b| b.as_ref()), Some(&b"5"[..]));
        c.remove(4);
        assert!(c.get(4).is_none());
        // A put again of a kept id does not count twice.
        c.put(5, Bytes::from("5"));
        c.put(6, Bytes::from("6"));
        assert_eq!(c.len(), 3);
        assert!(c.get(3).is_some() && c.get(5).is_some() && c.get(6).is_some());
        // Many deletes: the order list stays bounded.
        for id in 100..200 {
            c.put(id, Bytes::new());
            c.remove(id);
        }
        assert!(c.order.len() <= 6, "{}", c.order.len());
    }

    #[test]
    fn the_byte_bound_evicts_the_oldest_and_skips_what_is_larger() {
        let mut c = BodyCache::with_bytes(10, 10);
        c.put(1, Bytes::from(vec![0; 4]));
        c.put(2, Bytes::from(vec![0; 4]));
        c.put(3, Bytes::from(vec![0; 4]));
        assert!(c.get(1).is_none() && c.get(2).is_some() && c.get(3).is_some());
        assert_eq!(c.bytes, 8);
        c.put(4, Bytes::from(vec![0; 11]));
        assert!(c.get(4).is_none());
        c.put(3, Bytes::from(vec![0; 1]));
        c.remove(2);
        assert_eq!(c.bytes, 1);
    }
}
