//! A task's kind: the one type the store keeps in its rows and the API documents (as
//! `JobKind`).

use serde::{Deserialize, Serialize};

/// The kind of a planned task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "kebab-case")]
#[schema(as = JobKind)]
pub enum PlanKind {
    Pddl,
    Spatial,
    MultiAgent,
}

impl PlanKind {
    pub const ALL: [PlanKind; 3] = [PlanKind::Pddl, PlanKind::Spatial, PlanKind::MultiAgent];

    pub fn name(self) -> &'static str {
        match self {
            PlanKind::Pddl => "pddl",
            PlanKind::Spatial => "spatial",
            PlanKind::MultiAgent => "multi-agent",
        }
    }

    pub fn parse(s: &str) -> Option<PlanKind> {
        PlanKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

text_column!(PlanKind, "task kind");

#[cfg(test)]
mod tests {
    use super::PlanKind;

    #[test]
    fn names_parse_back_and_serialise_as_themselves() {
        let back = |k: PlanKind| PlanKind::parse(k.name()) == Some(k) && serde_json::to_value(k).unwrap() == k.name();
        assert!(PlanKind::ALL.into_iter().all(back));
        assert_eq!(PlanKind::parse("PDDL"), None);
    }
}
