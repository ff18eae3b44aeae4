//! The PDDL front end's error type: every error carries the line:column it is about.

use crate::engine::budget::Exhausted;
use std::fmt;

/// Which of a task's two PDDL files a place is in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PddlFile {
    #[default]
    Domain,
    Problem,
}

impl PddlFile {
    pub fn name(self) -> &'static str {
        match self {
            PddlFile::Domain => "domain",
            PddlFile::Problem => "problem",
        }
    }
}

/// A place in a PDDL file, 1-based. Grounding meets both files' places, so each says
/// which file it is in: an error names the file that holds the fault.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Pos {
    pub line: u32,
    pub col: u32,
    pub file: PddlFile,
}

impl Pos {
    /// A place in the domain file.
    pub const fn at(line: u32, col: u32) -> Self {
        Pos {
            line,
            col,
            file: PddlFile::Domain,
        }
    }

    /// The same place in the problem file.
    pub const fn in_problem(self) -> Self {
        Pos {
            file: PddlFile::Problem,
            ..self
        }
    }
}

impl fmt::Display for Pos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.line, self.col)
    }
}

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum PddlError {
    #[error("{pos}: syntax error: {message}")]
    Syntax { pos: Pos, message: String },
    #[error("{pos}: {message}")]
    Invalid { pos: Pos, message: String },
    #[error("{pos}: unsupported: {message}")]
    Unsupported { pos: Pos, message: String },
    /// The run's budget (time, cancel, memory) ran out while the task was read or grounded:
    /// not a fault of the input, so it has no place; the planner answers it with a plan
    /// whose status says why it stopped.
    #[error("stopped: {0}")]
    Stopped(#[from] Exhausted),
}

impl PddlError {
    pub fn syntax(pos: Pos, message: impl Into<String>) -> Self {
        Self::Syntax {
            pos,
            message: message.into(),
        }
    }
    pub fn invalid(pos: Pos, message: impl Into<String>) -> Self {
        Self::Invalid {
            pos,
            message: message.into(),
        }
    }
    pub fn unsupported(pos: Pos, message: impl Into<String>) -> Self {
        Self::Unsupported {
            pos,
            message: message.into(),
        }
    }
    pub fn pos(&self) -> Option<Pos> {
        match self {
            Self::Syntax { pos, .. } | Self::Invalid { pos, .. } | Self::Unsupported { pos, .. } => Some(*pos),
            Self::Stopped(_) => None,
        }
    }
    /// The file the fault is in (`None` for a spent budget).
    pub fn file(&self) -> Option<PddlFile> {
        self.pos().map(|p| p.file)
    }

    pub fn message(&self) -> &str {
        match self {
            Self::Syntax { message, .. } | Self::Invalid { message, .. } | Self::Unsupported { message, .. } => message,
            Self::Stopped(Exhausted::Time) => "the time limit was reached",
            Self::Stopped(Exhausted::Cancelled) => "the run was cancelled",
            Self::Stopped(Exhausted::Memory { .. }) => "the memory budget would be passed",
        }
    }
}
