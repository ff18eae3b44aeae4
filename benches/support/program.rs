//! What every benchmark program shares: its command line without Cargo's `--bench`, its
//! exit codes, and the paper's Fig. 2 tasks that the spatial benchmarks post.

// Each program uses part of it.
#![allow(dead_code)]

use std::ffi::OsString;

/// `cargo bench` passes `--bench` to a program of its own harness: not one of ours.
pub fn args() -> impl Iterator<Item = OsString> {
    std::env::args_os().filter(|a| a != "--bench")
}

/// A benchmark that could not run: a wrong flag (exit 2), or data or files it could not
/// read or write (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error("{0}")]
    Usage(String),
    #[error("{0}")]
    Data(String),
    #[error("{0}")]
    Io(String),
}

impl BenchError {
    pub fn exit_code(&self) -> i32 {
        match self {
            BenchError::Usage(_) => 2,
            BenchError::Data(_) | BenchError::Io(_) => 1,
        }
    }
}

/// An I/O fault, named by what was being read or written.
pub fn io_error(what: &str) -> impl Fn(std::io::Error) -> BenchError + '_ {
    move |e| BenchError::Io(format!("{what}: {e}"))
}

/// The exit code of a run that ended with `missed` targets missed: 1 under `--strict` when
/// any was, the error's code when it could not run.
pub fn exit_code(name: &str, run: Result<usize, BenchError>, strict: bool) -> i32 {
    match run {
        Ok(missed) if strict && missed > 0 => 1,
        Ok(_) => 0,
        Err(e) => {
            eprintln!("bench {name}: {e}");
            e.exit_code()
        }
    }
}

pub const FIG2_DOMAIN: &str = include_str!("../../examples/fig2/domain.json");

/// The five tasks of the paper's Fig. 2: a short name, what the task asks, its JSON.
pub const FIG2: [(&str, &str, &str); 5] = [
    (
        "fig2-1",
        "around a table",
        include_str!("../../examples/fig2/task1.json"),
    ),
    (
        "fig2-2",
        "several obstacles",
        include_str!("../../examples/fig2/task2.json"),
    ),
    (
        "fig2-3",
        "out of a corridor into a large room",
        include_str!("../../examples/fig2/task3.json"),
    ),
    (
        "fig2-4",
        "through a corridor into a small room",
        include_str!("../../examples/fig2/task4.json"),
    ),
    (
        "fig2-5",
        "a block from table to table",
        include_str!("../../examples/fig2/task5.json"),
    ),
];

/// A target of a benchmark: what is measured, what is wanted, what was measured, and
/// whether it was met.
#[derive(Debug, serde::Serialize)]
pub struct Target {
    pub what: String,
    pub target: String,
    pub measured: String,
    pub met: bool,
}

impl Target {
    pub fn new(what: &str, target: impl std::fmt::Display, measured: impl std::fmt::Display, met: bool) -> Target {
        Target {
            what: what.to_string(),
            target: target.to_string(),
            measured: measured.to_string(),
            met,
        }
    }

    /// A figure that must reach `target` (shown with `decimals` places).
    pub fn at_least(what: &str, target: f64, measured: f64, decimals: usize) -> Target {
        Target::new(
            what,
            format!(">= {target:.0}"),
            format!("{measured:.decimals$}"),
            measured >= target,
        )
    }

    /// A figure that must stay within `target` (shown with `decimals` places).
    pub fn at_most(what: &str, target: f64, measured: f64, decimals: usize) -> Target {
        Target::new(
            what,
            format!("<= {target:.0}"),
            format!("{measured:.decimals$}"),
            measured <= target,
        )
    }
}
