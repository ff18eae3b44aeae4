//! One budget for a whole planning run: a deadline, a cancel flag and a memory allowance,
//! checked by every phase (reading, normalising, grounding, axioms, search, validation,
//! explanation, spatial loading), so `time_limit_ms` and cancel hold from the first byte.
//!
//! The engine stays pure: the budget is a value the caller makes and passes in; nothing here
//! reads a clock the caller did not start or a global.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Why a phase stopped before it was done.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Exhausted {
    #[error("the time limit was reached")]
    Time,
    #[error("the run was cancelled")]
    Cancelled,
    /// The estimate (or the tally) in bytes that would have passed the allowance.
    #[error("the memory budget of {limit} MB would be passed (about {wanted} MB needed)", limit = .limit >> 20, wanted = .wanted >> 20)]
    Memory { wanted: usize, limit: usize },
}

/// The default memory allowance of one run when the caller sets none.
pub const DEFAULT_MEMORY_BYTES: usize = 1 << 30;

/// A deadline, a cancel flag and a memory allowance. Cheap to copy around by reference; the
/// memory tally is per budget (one run on one thread), so it needs no atomics.
#[derive(Debug)]
pub struct Budget<'a> {
    started: Instant,
    deadline: Option<Instant>,
    cancel: Option<&'a AtomicBool>,
    memory_limit: usize,
    /// Bytes charged so far by phases that keep what they allocate (the grounded task, say).
    charged: Cell<usize>,
    /// Calls to [`Budget::tick`] since the clock was last read.
    ticks: Cell<u32>,
}

/// How many [`Budget::tick`] calls pass between two reads of the clock: reading it costs
/// ~20 ns, a tick ~1 ns, and a phase's inner loop does far less than a microsecond a call.
const TICKS_PER_CHECK: u32 = 256;

impl<'a> Budget<'a> {
    /// No deadline, no cancel flag, the default memory allowance.
    pub fn unlimited() -> Budget<'static> {
        Budget::new(None, None, None)
    }

    /// A budget starting now.
    pub fn new(time_limit: Option<Duration>, cancel: Option<&'a AtomicBool>, memory_bytes: Option<usize>) -> Self {
        let started = Instant::now();
        Budget {
            started,
            deadline: time_limit.map(|t| {
                started
                    .checked_add(t)
                    .unwrap_or(started + Duration::from_secs(86_400 * 365))
            }),
            cancel,
            memory_limit: memory_bytes.unwrap_or(DEFAULT_MEMORY_BYTES),
            charged: Cell::new(0),
            ticks: Cell::new(0),
        }
    }

    /// A budget for a side task: the same cancel flag and memory allowance, at most `time`
    /// of what is left.
    pub fn sub(&self, time: Option<Duration>) -> Budget<'a> {
        let left = self.remaining();
        let time = match (left, time) {
            (Some(l), Some(t)) => Some(l.min(t)),
            (l, t) => l.or(t),
        };
        let b = Budget::new(time, self.cancel, Some(self.memory_limit));
        b.charged.set(self.charged.get());
        b
    }

    /// When the run started.
    pub fn started(&self) -> Instant {
        self.started
    }

    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    /// Time left before the deadline (`None`: no deadline).
    pub fn remaining(&self) -> Option<Duration> {
        self.deadline.map(|d| d.saturating_duration_since(Instant::now()))
    }

    pub fn cancel_flag(&self) -> Option<&'a AtomicBool> {
        self.cancel
    }

    pub fn memory_limit(&self) -> usize {
        self.memory_limit
    }

    /// Checks the cancel flag and the clock now.
    pub fn check(&self) -> Result<(), Exhausted> {
        if self.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(Exhausted::Cancelled);
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(Exhausted::Time);
        }
        Ok(())
    }

    /// For inner loops: checks the cancel flag and the clock every few hundred calls.
    #[inline]
    pub fn tick(&self) -> Result<(), Exhausted> {
        let n = self.ticks.get() + 1;
        if n < TICKS_PER_CHECK {
            self.ticks.set(n);
            return Ok(());
        }
        self.ticks.set(0);
        self.check()
    }

    /// Refuses, before allocating, a structure estimated at `bytes` on top of what was
    /// charged: the estimate is not kept (see [`Budget::charge`]).
    pub fn fits(&self, bytes: usize) -> Result<(), Exhausted> {
        let wanted = self.charged.get().saturating_add(bytes);
        if wanted > self.memory_limit {
            return Err(Exhausted::Memory {
                wanted,
                limit: self.memory_limit,
            });
        }
        Ok(())
    }

    /// Charges `bytes` that the run keeps (refused, uncharged, when they do not fit).
    pub fn charge(&self, bytes: usize) -> Result<(), Exhausted> {
        self.fits(bytes)?;
        self.charged.set(self.charged.get() + bytes);
        Ok(())
    }

    /// Bytes charged so far.
    pub fn charged(&self) -> usize {
        self.charged.get()
    }

    /// What the search may still use, in bytes.
    pub fn memory_left(&self) -> usize {
        self.memory_limit.saturating_sub(self.charged.get())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cancel_and_deadline_stop_a_phase() {
        let flag = AtomicBool::new(false);
        let b = Budget::new(Some(Duration::from_secs(3600)), Some(&flag), None);
        assert_eq!(b.check(), Ok(()));
        flag.store(true, Ordering::Relaxed);
        assert_eq!(b.check(), Err(Exhausted::Cancelled));
        let b = Budget::new(Some(Duration::ZERO), None, None);
        assert_eq!(b.check(), Err(Exhausted::Time));
        // tick reads the clock only every TICKS_PER_CHECK calls, but does read it.
        assert!((0..=TICKS_PER_CHECK).any(|_| b.tick().is_err()));
    }

    #[test]
    fn memory_is_refused_before_it_is_taken() {
        let b = Budget::new(None, None, Some(1000));
        assert_eq!(b.charge(600), Ok(()));
        assert_eq!(b.fits(400), Ok(()));
        assert!(matches!(
            b.charge(401),
            Err(Exhausted::Memory {
                wanted: 1001,
                limit: 1000
            })
        ));
        assert_eq!(b.charged(), 600);
        assert_eq!(b.memory_left(), 400);
        let side = b.sub(Some(Duration::from_secs(1)));
        assert_eq!(side.charged(), 600);
        assert!(side.remaining().unwrap() <= Duration::from_secs(1));
    }

    #[test]
    fn a_huge_time_limit_does_not_overflow() {
        let b = Budget::new(Some(Duration::from_secs(u64::MAX)), None, None);
        assert_eq!(b.check(), Ok(()));
    }
}
