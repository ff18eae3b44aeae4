//! A plan's stats as its row keeps them: only the fields that differ from a default
//! [`PlanStats`]. A reused plan's counters are all zero, and written whole its stats are
//! most of its row; read back, the stats are whole again, field for field and in their order.

use crate::engine::plan::PlanStats;
use serde_json::{Map, Value};
use std::borrow::Cow;
use std::sync::LazyLock;

/// A default `PlanStats` as JSON: what a stored field that is missing stands for.
static DEFAULTS: LazyLock<Map<String, Value>> = LazyLock::new(|| object(PlanStats::default()));

/// Every field `PlanStats` writes (the optional ones too): stats with any other field are
/// not `PlanStats` (an import's, from another version) and are kept as they are.
static FIELDS: LazyLock<Map<String, Value>> = LazyLock::new(|| {
    object(PlanStats {
        cost: Some(0),
        stopped_by: Some(String::new()),
        peak_rss_kb: Some(0),
        ..PlanStats::default()
    })
});

fn object(stats: PlanStats) -> Map<String, Value> {
    match serde_json::to_value(stats) {
        Ok(Value::Object(m)) => m,
        _ => unreachable!("stats serialise as an object"),
    }
}

/// The stored form of the stats JSON `full`: without its default fields, when it reads back
/// as exactly `full` ([`expand`]); else `full` itself.
pub(crate) fn compact(full: &str) -> String {
    let Ok(Value::Object(mut m)) = serde_json::from_str::<Value>(full) else {
        return full.to_string();
    };
    m.retain(|k, v| DEFAULTS.get(k) != Some(v));
    let short = Value::Object(m).to_string();
    if expand(&short) == full {
        short
    } else {
        full.to_string()
    }
}

/// The whole stats JSON from its stored form (see [`compact`]). Stats that are not
/// `PlanStats`' are given back as they were stored.
pub(crate) fn expand(stored: &str) -> Cow<'_, str> {
    let Ok(Value::Object(m)) = serde_json::from_str::<Value>(stored) else {
        return Cow::Borrowed(stored);
    };
    if m.keys().any(|k| !FIELDS.contains_key(k)) {
        return Cow::Borrowed(stored);
    }
    let mut whole = DEFAULTS.clone();
    whole.extend(m);
    match serde_json::from_value::<PlanStats>(Value::Object(whole)) {
        Ok(stats) => Cow::Owned(serde_json::to_string(&stats).expect("stats serialise")),
        Err(_) => Cow::Borrowed(stored),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(s: &PlanStats) -> String {
        serde_json::to_string(s).unwrap()
    }

    #[test]
    fn a_reused_plans_stats_keep_only_what_is_not_default_and_read_back_whole() {
        let s = PlanStats {
            planning_ms: 4.072577,
            reused: true,
            precedents_used: vec!["p1".into()],
            retrieval_ms: 0.33463699999999996,
            precedents_offered: 8,
            ..PlanStats::default()
        };
        let short = compact(&text(&s));
        assert_eq!(
            short,
            r#"{"planning_ms":4.072577,"reused":true,"precedents_used":["p1"],"retrieval_ms":0.33463699999999996,"precedents_offered":8}"#
        );
        assert_eq!(expand(&short), text(&s));
        assert!(short.len() * 2 < text(&s).len(), "{short}");
    }

    #[test]
    fn optional_fields_and_a_default_plan_round_trip() {
        for s in [
            PlanStats::default(),
            PlanStats {
                cost: Some(0),
                stopped_by: Some("time".into()),
                peak_rss_kb: Some(12),
                expanded: 7,
                ..PlanStats::default()
            },
        ] {
            let short = compact(&text(&s));
            assert_eq!(expand(&short), text(&s), "{short}");
        }
        assert_eq!(compact(&text(&PlanStats::default())), "{}");
    }

    #[test]
    fn other_stats_are_kept_as_they_are() {
        for odd in [
            r#"{"a":1}"#,
            r#"{"planning_ms":"slow"}"#,
            "[1,2]",
            "null",
            "not json",
            r#"{"expanded":-1}"#,
        ] {
            assert_eq!(compact(odd), odd);
            assert_eq!(expand(odd), odd);
        }
        // Stats with fields missing (an import's) are kept, and read back with the defaults.
        let partial = r#"{"reused":true,"planning_ms":1.0}"#;
        assert_eq!(compact(partial), partial);
        let whole: PlanStats = serde_json::from_str(&expand(partial)).unwrap();
        assert_eq!(
            whole,
            PlanStats {
                reused: true,
                planning_ms: 1.0,
                ..PlanStats::default()
            }
        );
    }
}
