//! Loading every variant of the spatial task format, refusing bad files with the JSON path
//! of the fault, and planning small maps of the project's own.

use crate::common::has_step;
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::spatial::focus::{focus, region_of};
use hiermap::engine::spatial::generate::DOMAIN_JSON;
use hiermap::engine::spatial::search::Space;
use hiermap::engine::spatial::task::Kind;
use hiermap::engine::spatial::{load, plan_spatial};
use hiermap::engine::validate::spatial::validate_spatial;
use std::time::Duration;

const NEW_STYLE: &str = r#"{
  "task-name": "new style", "agents": ["I"],
  "map": { "wall": [[-20,-20,749,-20],[-20,-20,-20,749],[-20,749,749,749],[749,-20,749,749]],
           "vanished": {"wall": [300, 300, 400, 400]}, "map-size": [729, 729],
           "non-movable": {"table-1": {"x": 600, "y": 600, "r": 15}}, "table-7": {"x": 100, "y": 600, "r": 12} },
  "global-start": { "agent-actuator": {"handempty": {"cause": [], "effect": []}}, "agent-orientation": "right",
                    "objects": {"agent": {"x": 100, "y": 100, "r": 10}, "block-c": {"x": 600, "y": 600, "r": 8}} },
  "global-finish": { "agent-actuator": {"handempty": {"cause": [], "effect": []}}, "agent-orientation": "left",
                     "objects": {"agent": {"x": 300, "y": 650, "r": 10}, "block-c": {"x": 100, "y": 600, "r": 8}} }
}"#;

const OLD_STYLE: &str = r#"{
  "task-name": "old style",
  "map": { "wall": [[-20,-20,220,-20],[-20,-20,-20,220],[-20,220,220,220],[220,-20,220,220],[0,90,120,110]],
           "map_size": [200, 200] },
  "start": { "agent-orientation": "below", "objects": {"agent": {"x": 30, "y": 30, "r": 10}} },
  "finish": { "agent-orientation": "below", "objects": {"agent": {"x": 30, "y": 170, "r": 10}} }
}"#;

#[test]
fn both_format_generations_load() {
    let t = load(DOMAIN_JSON, NEW_STYLE).unwrap();
    assert_eq!(t.size.x, 729.0);
    assert_eq!(t.walls.len(), 5, "four borders and the vanished wall");
    assert_eq!(t.vanished, 1);
    let kind = |n: &str| t.objects[t.index_of(n).unwrap()].kind;
    assert_eq!(kind("table-1"), Kind::Table, "non-movable objects load");
    assert_eq!(
        kind("table-7"),
        Kind::Table,
        "a table under the map is typed by its name"
    );
    assert_eq!(kind("block-c"), Kind::Block);
    assert_eq!(t.goal_blocks.len(), 1);
    assert_eq!(t.tolerance, 20.0, "the default tolerance is the agent's diameter");
    let o = load(DOMAIN_JSON, OLD_STYLE).unwrap();
    assert_eq!(o.size.y, 200.0);
    assert_eq!(o.agent_name, "I");
}

#[test]
fn bad_files_name_the_json_path() {
    let cases: &[(&str, &str)] = &[
        (r#"{"start": {}, "finish": {}}"#, "$"),
        (
            r#"{"map": {"wall": [[0,0,1]], "map_size": [10,10]}, "start": {"objects": {"agent": {"x":1,"y":1}}}, "finish": {}}"#,
            "$.map.wall[0]",
        ),
        (
            r#"{"map": {"wall": [[0,0,1,1],[0,0,1,"a"]], "map_size": [10,10]}, "start": {"objects": {"agent": {"x":1,"y":1}}}, "finish": {}}"#,
            "$.map.wall[1][3]",
        ),
        (
            r#"{"map": {"map_size": [10]}, "start": {}, "finish": {}}"#,
            "$.map.map_size",
        ),
        (
            r#"{"map": {"map_size": [10,10]}, "start": {"objects": {"agent": {"x":1,"y":1}}, "agent-orientation": "up"}, "finish": {}}"#,
            "$.start.agent-orientation",
        ),
        (
            r#"{"map": {"map_size": [10,10]}, "start": {"objects": {"agent": {"x":1,"y":1,"r":-2}}}, "finish": {}}"#,
            "$.start.objects.agent.r",
        ),
        (
            r#"{"map": {"map_size": [10,10]}, "start": {"objects": {"agent": {"x":1}}}, "finish": {}}"#,
            "$.start.objects.agent.y",
        ),
        (r#"{"map": {"map_size": [10,10]}, "start": {"objects": {}}}"#, "$"),
        ("not json", "$"),
    ];
    for (text, path) in cases {
        let e = load(DOMAIN_JSON, text).unwrap_err();
        assert_eq!(&e.path, path, "{text}: {e}");
    }
}

#[test]
fn regions_focus_and_levels() {
    let t = load(DOMAIN_JSON, NEW_STYLE).unwrap();
    let space = Space::new(&t).unwrap();
    assert_eq!(space.cell[0].x, 243.0);
    assert_eq!(space.cell[1].x, 81.0, "clarify divides the cell side by 3");
    assert_eq!(region_of(t.size, &t.agent().pos), 0);
    let s = space.start();
    let f = focus(&space, &s);
    assert_eq!(f.region, 0);
    // The centre cell is centred on the agent and as large as a region at level 0.
    assert!((f.cells[4].center() - t.agent().pos).norm() < 1e-9);
    assert!((f.cells[4].max.x - f.cells[4].min.x - 243.0).abs() < 1e-9);
}

#[test]
fn plans_pass_around_walls_and_carry_blocks() {
    for text in [OLD_STYLE, NEW_STYLE] {
        let t = load(DOMAIN_JSON, text).unwrap();
        let plan = plan_spatial(&t, Some(Duration::from_secs(5)), None, None).unwrap();
        assert_eq!(plan.status, PlanStatus::Solved, "{}: {}", t.name, plan.explanation);
        validate_spatial(&t, &plan).unwrap();
        assert!(
            plan.steps
                .iter()
                .all(|s| s.state.is_some() && !s.explanation.is_empty())
        );
        assert!(!plan.subplans.is_empty());
    }
    let t = load(DOMAIN_JSON, NEW_STYLE).unwrap();
    let plan = plan_spatial(&t, Some(Duration::from_secs(5)), None, None).unwrap();
    assert!(has_step(&plan, "pick-up", &["block-c"]));
    assert!(has_step(&plan, "put-down", &["block-c", "table-7"]));
}

#[test]
fn a_goal_block_off_every_table_is_unsolvable_with_a_reason() {
    let text = NEW_STYLE.replace(
        r#""block-c": {"x": 100, "y": 600, "r": 8}} }"#,
        r#""block-c": {"x": 400, "y": 50, "r": 8}} }"#,
    );
    let t = load(DOMAIN_JSON, &text).unwrap();
    let plan = plan_spatial(&t, Some(Duration::from_secs(5)), None, None).unwrap();
    assert_eq!(plan.status, PlanStatus::Unsolvable);
    assert!(plan.explanation.contains("no table"), "{}", plan.explanation);
}

#[test]
fn the_swept_disc_meets_walls_tables_and_floor_blocks() {
    let text = r#"{
      "map": { "wall": [[100, 0, 120, 100]], "map_size": [300, 300] },
      "start": { "objects": {"agent": {"x": 50, "y": 150, "r": 10}, "table-1": {"x": 200, "y": 200, "r": 10},
                             "block-a": {"x": 50, "y": 250, "r": 10}} },
      "finish": { "objects": {"agent": {"x": 250, "y": 150, "r": 10}} }
    }"#;
    let t = load(DOMAIN_JSON, text).unwrap();
    let space = Space::new(&t).unwrap();
    let s = space.start();
    let p = |x: f64, y: f64| nalgebra::Point2::new(x, y);
    // Passing 10.5 below the wall's lower end (y = 100): free; 9.5: the disc touches it.
    assert!(space.free_move(&s, &p(50.0, 110.5), &p(200.0, 110.5)));
    assert!(!space.free_move(&s, &p(50.0, 109.5), &p(200.0, 109.5)));
    // A diagonal sweep that clips the wall's corner is refused although both ends are free.
    assert!(!space.free_move(&s, &p(90.0, 85.0), &p(135.0, 120.0)));
    // The table and a block on the floor are obstacles: centres 20 apart is the limit.
    assert!(!space.free_move(&s, &p(150.0, 215.0), &p(250.0, 215.0)));
    assert!(space.free_move(&s, &p(150.0, 179.5), &p(250.0, 179.5)));
    assert!(!space.free_move(&s, &p(20.0, 240.0), &p(80.0, 240.0)));
    // Leaving the map is never a move.
    assert!(!space.free_move(&s, &p(50.0, 150.0), &p(-5.0, 150.0)));
}
