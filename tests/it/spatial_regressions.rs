//! Regressions from a review of the spatial planner: each fixture (under
//! tests/fixtures/spatial, made for these tests) once gave a wrong answer. Every plan is
//! checked step by step; an unsolvable answer must say why.

use crate::common::has_step;
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::spatial::generate::DOMAIN_JSON;
use hiermap::engine::spatial::{load, plan_spatial};
use hiermap::engine::validate::spatial::validate_spatial;
use std::time::Duration;

fn plan(name: &str) -> (hiermap::engine::spatial::SpatialTask, hiermap::engine::plan::Plan) {
    let path = format!("{}/tests/fixtures/spatial/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let task = load(DOMAIN_JSON, &std::fs::read_to_string(path).unwrap()).unwrap();
    let plan = plan_spatial(&task, Some(Duration::from_secs(5)), None, None).unwrap();
    (task, plan)
}

fn solved(name: &str) -> hiermap::engine::plan::Plan {
    let (task, p) = plan(name);
    assert_eq!(p.status, PlanStatus::Solved, "{name}: {}", p.explanation);
    validate_spatial(&task, &p).unwrap_or_else(|e| panic!("{name}: {e}"));
    p
}

#[test]
fn a_block_that_the_goal_does_not_name_can_be_moved_out_of_the_way() {
    let p = solved("nongoal2");
    assert!(has_step(&p, "pick-up", &["block-x"]));
}

#[test]
fn equally_near_tables_are_taken_in_file_order() {
    let p = solved("tie");
    let put = p.steps.iter().find(|s| s.action == "put-down").unwrap();
    assert_eq!(put.args, ["block-a", "table-a"]);
}

#[test]
fn names_without_a_dash_are_typed_by_their_beginning() {
    let p = solved("nodash");
    assert!(has_step(&p, "put-down", &["block1", "table1"]));
}

#[test]
fn a_block_already_on_its_goal_table_stays_there() {
    let p = solved("alreadyon_box");
    assert!(p.steps.iter().all(|s| s.action != "pick-up"));
}

#[test]
fn a_goal_may_hold_a_block() {
    let p = solved("holdend");
    assert_eq!(
        p.steps.last().unwrap().state.as_ref().unwrap().holding.as_deref(),
        Some("block-a")
    );
}

#[test]
fn an_orientation_only_goal_rotates_on_the_spot() {
    let p = solved("boxedrot2");
    assert_eq!(p.steps.len(), 1);
    assert_eq!(p.steps[0].action, "rotate");
}

#[test]
fn a_missing_start_orientation_is_unknown_not_assumed() {
    let p = solved("noorient0");
    assert_eq!(p.steps.len(), 1, "one rotate to face the goal's orientation");
    assert_eq!(p.steps[0].state.as_ref().unwrap().orientation.as_deref(), Some("above"));
}

#[test]
fn goal_points_off_the_cells_lattice_are_reached() {
    solved("tol200");
    solved("rect4");
}

#[test]
fn a_sealed_goal_is_unsolvable_with_the_reason() {
    let (_, p) = plan("sealed200");
    assert_eq!(p.status, PlanStatus::Unsolvable);
    assert!(p.explanation.contains("cut the agent off"), "{}", p.explanation);
}

#[test]
fn an_agent_of_the_coalition_without_a_place_on_the_map_is_refused_where_it_is_missing() {
    let text = std::fs::read_to_string(format!(
        "{}/tests/fixtures/spatial/tol200.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .replace(r#""agents": ["#, r#""agents": ["ag2", "#);
    let e = load(DOMAIN_JSON, &text).unwrap_err().to_string();
    assert!(e.contains("objects") && e.contains("ag2"), "{e}");
    // An agent named twice is refused at its place in the list.
    let twice = std::fs::read_to_string(format!(
        "{}/tests/fixtures/spatial/two-agents-cross.json",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .replace(r#""agents": ["r1", "r2"]"#, r#""agents": ["r1", "r2", "r1"]"#);
    let e = load(DOMAIN_JSON, &twice).unwrap_err().to_string();
    assert!(e.contains("$.agents[2]") && e.contains("named twice"), "{e}");
}

#[test]
fn absurd_sizes_and_tolerances_are_refused() {
    let base: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!(
            "{}/tests/fixtures/spatial/tol200.json",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap(),
    )
    .unwrap();
    let mut huge = base.clone();
    huge["map"]["map-size"] = serde_json::json!([1_000_000, 1_000_000]);
    assert_eq!(load(DOMAIN_JSON, &huge.to_string()).unwrap_err().path, "$.map.map-size");
    let mut negative = base.clone();
    negative["goal-tolerance"] = serde_json::json!(-1);
    assert_eq!(
        load(DOMAIN_JSON, &negative.to_string()).unwrap_err().path,
        "$.goal-tolerance"
    );
    let mut list = base;
    list["global-finish"]["objects"] = serde_json::json!([]);
    assert_eq!(
        load(DOMAIN_JSON, &list.to_string()).unwrap_err().path,
        "$.global-finish.objects"
    );
}
