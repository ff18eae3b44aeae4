//! Live progress of `hiermap plan` on a terminal: one line on stderr, redrawn a few times a
//! second once a run has taken a second, and wiped when it ends.

use crate::engine::search::Progress;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Runs shorter than this show nothing.
const QUIET_FOR: Duration = Duration::from_secs(1);
/// Time between two redraws.
const EVERY: Duration = Duration::from_millis(250);

pub struct LiveProgress {
    on: bool,
    start: Instant,
    last: Option<Instant>,
    /// Situations expanded by the searches that ended (a fallback or an agenda step starts
    /// its count again): the line shows the run's total.
    done: u64,
    seen: u64,
}

impl LiveProgress {
    /// Shown only when stderr is a terminal and `quiet` is not asked.
    pub fn new(quiet: bool) -> Self {
        LiveProgress {
            on: !quiet && std::io::stderr().is_terminal(),
            start: Instant::now(),
            last: None,
            done: 0,
            seen: 0,
        }
    }

    pub fn tell(&mut self, p: &Progress) {
        if p.expanded < self.seen {
            self.done += self.seen;
        }
        self.seen = p.expanded;
        if !self.on || self.start.elapsed() < QUIET_FOR || self.last.is_some_and(|l| l.elapsed() < EVERY) {
            return;
        }
        self.last = Some(Instant::now());
        let mut line = format!(
            "{:.1} s  expanded {}  best closeness {}",
            self.start.elapsed().as_secs_f64(),
            self.done + p.expanded,
            p.best_distance
        );
        if let Some(g) = p.goals_open {
            line.push_str(&format!("  goal facts open {g}"));
        }
        if let Some(l) = p.level {
            line.push_str(&format!("  level {l}"));
        }
        // \r and "erase line": the next redraw (or the end) replaces it.
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r\x1b[2K{line}");
        let _ = err.flush();
    }
}

impl Drop for LiveProgress {
    fn drop(&mut self) {
        if self.last.is_some() {
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r\x1b[2K");
            let _ = err.flush();
        }
    }
}
