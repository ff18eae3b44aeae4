//! A plan's status: the one type the store keeps in its rows, the service reports and the
//! API documents (as `PlanState`).

use crate::engine::plan::PlanStatus;
use serde::{Deserialize, Serialize};

/// A plan's status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = PlanState)]
pub enum Status {
    Queued,
    Running,
    Solved,
    Unsolvable,
    Timeout,
    Cancelled,
    Failed,
    /// The server stopped (or died) before the plan was done.
    Interrupted,
    /// Imported as solved, but the validator could not pass its steps here (the record
    /// lacked its task's text, or its steps fail): never served as `solved`.
    Unverified,
}

impl Status {
    pub const ALL: [Status; 9] = [
        Status::Queued,
        Status::Running,
        Status::Solved,
        Status::Unsolvable,
        Status::Timeout,
        Status::Cancelled,
        Status::Failed,
        Status::Interrupted,
        Status::Unverified,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Status::Queued => "queued",
            Status::Running => "running",
            Status::Solved => "solved",
            Status::Unsolvable => "unsolvable",
            Status::Timeout => "timeout",
            Status::Cancelled => "cancelled",
            Status::Failed => "failed",
            Status::Interrupted => "interrupted",
            Status::Unverified => "unverified",
        }
    }

    pub fn parse(s: &str) -> Option<Status> {
        Status::ALL.into_iter().find(|x| x.name() == s)
    }

    /// Finished: neither queued nor running.
    pub fn is_final(self) -> bool {
        !matches!(self, Status::Queued | Status::Running)
    }

    /// The status of a plan the engine returned.
    pub fn of_plan(s: PlanStatus) -> Status {
        match s {
            PlanStatus::Solved => Status::Solved,
            PlanStatus::Unsolvable => Status::Unsolvable,
            PlanStatus::Timeout => Status::Timeout,
            PlanStatus::Cancelled => Status::Cancelled,
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

text_column!(Status, "plan status");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_serialise_as_themselves() {
        for s in Status::ALL {
            assert_eq!(Status::parse(s.name()), Some(s));
            assert_eq!(serde_json::to_value(s).unwrap(), s.name());
            assert_eq!(s.to_string(), s.name());
        }
        assert_eq!(Status::parse("done"), None);
    }

    /// The web page's status filter offers every status there is.
    #[test]
    fn the_page_lists_every_status() {
        let app = include_str!("../../web/app.js");
        let line = app
            .lines()
            .find(|l| l.starts_with("const STATUSES = ["))
            .expect("web/app.js has its STATUSES list");
        let listed: Vec<&str> = line
            .trim_start_matches("const STATUSES = [")
            .trim_end_matches("];")
            .split(',')
            .map(|s| s.trim().trim_matches('"'))
            .collect();
        let all: Vec<&str> = Status::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(listed, all, "web/app.js STATUSES and store::Status::ALL differ");
    }
}
