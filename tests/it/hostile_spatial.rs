//! The spatial path under hostile input: every bad file is refused with the JSON
//! path of its fault, every run stops at its time limit (+ 1 s at most) or its cancel flag,
//! and nothing from the file reaches an SVG picture unescaped. The maps are the project's own,
//! built here.

use crate::common::bin::hiermap;
use hiermap::engine::budget::{Budget, Exhausted};
use hiermap::engine::experience::NO_PRECEDENTS;
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::spatial::generate::DOMAIN_JSON;
use hiermap::engine::spatial::search::Space;
use hiermap::engine::spatial::task::{MAX_WALLS, load_within};
use hiermap::engine::spatial::{LoadError, load, plan_spatial, plan_spatial_within};
use serde_json::{Value, json};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// A 600×600 room with a wall across the middle (a gap on the right), the agent top left,
/// a block on a table top right to be carried to a table bottom left, and a goal point bottom
/// right.
fn room() -> Value {
    json!({
        "task-name": "hostile base",
        "agents": ["I"],
        "map": {
            "wall": [[-20, -20, 620, -20], [-20, -20, -20, 620], [-20, 620, 620, 620], [620, -20, 620, 620],
                     [0, 290, 480, 310]],
            "map_size": [600, 600]
        },
        "start": {
            "agent-actuator": {"handempty": {"cause": [], "effect": []}},
            "agent-orientation": "below",
            "objects": {
                "agent": {"x": 60, "y": 60, "r": 10},
                "table-1": {"x": 500, "y": 100, "r": 20},
                "table-2": {"x": 100, "y": 500, "r": 20},
                "block-a": {"x": 500, "y": 100, "r": 8}
            }
        },
        "finish": {
            "agent-orientation": "below",
            "objects": {
                "agent": {"x": 500, "y": 500, "r": 10},
                "block-a": {"x": 100, "y": 500, "r": 8}
            }
        }
    })
}

/// The base room with its top-level field `key` set to `v`.
fn top(key: &str, v: Value) -> Value {
    let mut t = room();
    t[key] = v;
    t
}

/// The JSON path of the loader's refusal of `task`.
fn refused(task: &Value) -> String {
    match load(DOMAIN_JSON, &task.to_string()) {
        Ok(_) => panic!("accepted: {task}"),
        Err(e) => {
            assert!(!e.message.is_empty());
            e.path
        }
    }
}

/// `task` with the value at the JSON pointer `at` replaced by `v`.
fn with(at: &str, v: Value) -> Value {
    let mut t = room();
    *t.pointer_mut(at).unwrap_or_else(|| panic!("no {at}")) = v;
    t
}

/// `n` small walls scattered (seeded) over the room's lower right quarter, off the agent's
/// start, the tables and the goal.
fn scattered(n: usize) -> Value {
    let mut t = room();
    let walls = t["map"]["wall"].as_array_mut().unwrap();
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    while walls.len() < n {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let (x, y) = (
            320.0 + (s % 2000) as f64 / 10.0,
            320.0 + ((s >> 20) % 1300) as f64 / 10.0,
        );
        walls.push(json!([x, y, x + 0.5, y + 0.5]));
    }
    t
}

/// Writes the domain and `task` into a fresh folder; their paths.
fn files(name: &str, task: &str) -> (String, String) {
    let dir = std::env::temp_dir().join(format!("hiermap-hostile-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (d, t) = (dir.join("domain.json"), dir.join("task.json"));
    std::fs::write(&d, DOMAIN_JSON).unwrap();
    std::fs::write(&t, task).unwrap();
    (d.display().to_string(), t.display().to_string())
}

#[test]
fn the_base_room_plans() {
    let t = load(DOMAIN_JSON, &room().to_string()).unwrap();
    let plan = plan_spatial(&t, Some(Duration::from_secs(20)), None, None).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved, "{}", plan.explanation);
}

#[test]
fn a_hundred_thousand_walls_are_refused_at_once_by_the_binary() {
    let task = scattered(100_000).to_string();
    let (d, t) = files("walls", &task);
    let t0 = Instant::now();
    let o = hiermap(&["plan", &d, &t, "--format", "json", "--time-limit-ms", "100"]);
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("$.map.wall") && err.contains(&MAX_WALLS.to_string()),
        "{err}"
    );
    assert!(took < Duration::from_millis(1100), "refused in {took:?}");
    eprintln!("100,000 walls: refused in {took:?}");
}

#[test]
fn walls_up_to_the_cap_plan_or_stop_within_the_limit() {
    let t = load(DOMAIN_JSON, &scattered(MAX_WALLS).to_string()).unwrap();
    for limit in [100u64, 400] {
        let t0 = Instant::now();
        let plan = plan_spatial(&t, Some(Duration::from_millis(limit)), None, None).unwrap();
        let took = t0.elapsed();
        assert!(
            matches!(plan.status, PlanStatus::Solved | PlanStatus::Timeout),
            "{:?}: {}",
            plan.status,
            plan.explanation
        );
        assert!(
            took < Duration::from_millis(limit + 1000),
            "{limit} ms limit: {:?} after {took:?}",
            plan.status
        );
        eprintln!("{MAX_WALLS} walls, {limit} ms limit: {:?} in {took:?}", plan.status);
    }
}

#[test]
fn a_huge_map_is_refused_and_the_largest_one_builds_a_bounded_grid_fast() {
    assert_eq!(
        refused(&with("/map/map_size", json!([1e300, 1e300]))),
        "$.map.map_size[0]"
    );
    assert_eq!(refused(&with("/map/map_size", json!([200000, 600]))), "$.map.map_size");
    assert_eq!(refused(&with("/map/map_size", json!([600, -1]))), "$.map.map_size");
    // The largest map, square or long and thin, with a tiny agent: the grid stays bounded.
    for size in [json!([100000, 100000]), json!([100000, 700]), json!([100000, 0.001])] {
        let mut task = with("/map/map_size", size.clone());
        task["start"]["objects"]["agent"]["r"] = json!(0.0001);
        task["finish"]["objects"]["agent"] = json!({"x": 30, "y": 0.0005, "r": 0.0001});
        task["start"]["objects"]["agent"]["y"] = json!(0.0005);
        task["map"]["wall"] = json!([]);
        let t = load(DOMAIN_JSON, &task.to_string()).unwrap();
        let t0 = Instant::now();
        let plan = plan_spatial(&t, Some(Duration::from_millis(300)), None, None).unwrap();
        let took = t0.elapsed();
        assert!(took < Duration::from_millis(1300), "{size}: {took:?}");
        assert!(plan.status != PlanStatus::Unsolvable || !plan.explanation.is_empty());
        eprintln!("map {size}: {:?} in {took:?}", plan.status);
    }
}

#[test]
fn numbers_out_of_range_are_refused_with_their_path() {
    for (at, v, path) in [
        ("/start/objects/agent/x", json!(1e308), "$.start.objects.agent.x"),
        ("/start/objects/agent/y", json!(-1e7), "$.start.objects.agent.y"),
        ("/start/objects/agent/r", json!(1e6), "$.start.objects.agent.r"),
        ("/start/objects/table-1/r", json!(0), "$.start.objects.table-1.r"),
        ("/finish/objects/agent/x", json!(f64::MAX), "$.finish.objects.agent.x"),
        ("/map/wall/4/2", json!(-1e300), "$.map.wall[4][2]"),
    ] {
        assert_eq!(refused(&with(at, v.clone())), path, "{at} = {v}");
    }
    assert_eq!(refused(&top("goal-tolerance", json!(1e9))), "$.goal-tolerance");
}

#[test]
fn infinite_or_unreadable_numbers_are_refused_with_their_place() {
    // JSON has no NaN or infinity: such text is no JSON, refused with its line and column.
    for bad in ["NaN", "Infinity", "1e400", "-1e999"] {
        let text = room().to_string().replace("\"r\":10", &format!("\"r\":{bad}"));
        let e = load(DOMAIN_JSON, &text).unwrap_err();
        assert_eq!(e.path, "$", "{bad}: {e}");
        assert!(e.message.contains("line 1 column"), "{bad}: {e}");
        assert_eq!(e.message.matches("column").count(), 1, "the place said twice: {e}");
    }
    // Nesting deep enough to overflow a recursive reader is refused, not a crash.
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    let task = room()
        .to_string()
        .replacen("\"map\"", &format!("\"deep\":{deep},\"map\""), 1);
    assert_eq!(load(DOMAIN_JSON, &task).unwrap_err().path, "$");
}

#[test]
fn a_finish_that_is_not_an_object_is_refused() {
    let mut t = room();
    let finish = t.as_object_mut().unwrap().remove("finish").unwrap();
    for v in [json!(true), json!(1), json!("x"), json!([finish]), json!(null)] {
        t["global-finish"] = v.clone();
        assert_eq!(refused(&t), "$.global-finish", "{v}");
    }
    for v in [json!(true), json!([])] {
        assert_eq!(refused(&with("/start", v)), "$.start");
    }
}

#[test]
fn wrong_typed_fields_are_refused_with_their_path() {
    let cases: Vec<(Value, &str)> = vec![
        (with("/task-name", json!(5)), "$.task-name"),
        (with("/agents", json!("I")), "$.agents"),
        (with("/agents", json!([1])), "$.agents[0]"),
        (with("/map", json!([])), "$.map"),
        (with("/map/wall", json!({"a": 1})), "$.map.wall"),
        (with("/map/wall/0", json!("wall")), "$.map.wall[0]"),
        (top("goal-tolerance", json!("far")), "$.goal-tolerance"),
        (top("capabilities", json!([])), "$.capabilities"),
        (with("/start/objects", json!([])), "$.start.objects"),
        (
            with("/start/objects/table-1", json!([500, 100])),
            "$.start.objects.table-1",
        ),
        (
            with("/start/objects/table-1/x", json!("500")),
            "$.start.objects.table-1.x",
        ),
        (with("/start/agent-orientation", json!(3)), "$.start.agent-orientation"),
        (with("/start/agent-actuator", json!([])), "$.start.agent-actuator"),
        (
            with("/start/agent-actuator", json!({"holding": 1})),
            "$.start.agent-actuator.holding",
        ),
        (
            with("/start/agent-actuator", json!({"holding": {"cause": "block-a"}})),
            "$.start.agent-actuator.holding.cause",
        ),
        (
            with("/start/agent-actuator", json!({"holding": {"cause": [7]}})),
            "$.start.agent-actuator.holding.cause[0]",
        ),
        (with("/finish/objects", json!(5)), "$.finish.objects"),
        (
            with("/finish/objects/agent", json!([500, 500])),
            "$.finish.objects.agent",
        ),
        (
            with("/finish/objects/block-a/y", json!(null)),
            "$.finish.objects.block-a.y",
        ),
        (
            with("/finish/agent-orientation", json!({})),
            "$.finish.agent-orientation",
        ),
    ];
    let mut more = cases;
    let mut t = room();
    t["map"]["vanished"] = json!(3);
    more.push((t.clone(), "$.map.vanished"));
    t["map"]["vanished"] = json!({"wall": "x"});
    more.push((t.clone(), "$.map.vanished.wall"));
    let mut t = room();
    t["map"]["locations"] = json!([]);
    more.push((t.clone(), "$.map.locations"));
    t["map"]["locations"] = json!({"kitchen": 3});
    more.push((t, "$.map.locations.kitchen"));
    let mut t = room();
    t["map"]["non-movable"] = json!([]);
    more.push((t.clone(), "$.map.non-movable"));
    t["map"]["non-movable"] = json!({"table-9": "here"});
    more.push((t, "$.map.non-movable.table-9"));
    let mut t = room();
    t["map"]["table-9"] = json!(true);
    more.push((t, "$.map.table-9"));
    // A goal naming what is not on the map, or moving what cannot move.
    let mut t = room();
    t["finish"]["objects"]["ghost"] = json!({"x": 1, "y": 1, "r": 1});
    more.push((t, "$.finish.objects.ghost"));
    let mut t = room();
    t["finish"]["objects"]["table-1"] = json!({"x": 300, "y": 100, "r": 20});
    more.push((t, "$.finish.objects.table-1"));
    for (task, path) in &more {
        assert_eq!(&refused(task), path, "{task}");
    }
    // A coalition's per-agent entry that is not an object.
    let two = json!({
        "agents": ["ag1", "ag2"],
        "map": {"wall": [], "map-size": [600, 600]},
        "global-start": {"ag1": 5, "ag2": {}, "objects": {"ag1": {"x": 50, "y": 50}, "ag2": {"x": 550, "y": 50}}},
        "global-finish": {"objects": {"ag1": {"x": 50, "y": 550}, "ag2": {"x": 550, "y": 550}}}
    });
    assert_eq!(refused(&two), "$.global-start.ag1");
    // The domain's faults are the domain's.
    for (domain, path) in [
        (r#"{"types": []}"#, "$.types"),
        (r#"{"types": {"table": "t1"}}"#, "$.types.table"),
        (r#"{"types": {"block": [1]}}"#, "$.types.block[0]"),
        (r#"{"domain-name": 7}"#, "$.domain-name"),
    ] {
        let e = load(domain, &room().to_string()).unwrap_err();
        assert_eq!(e.path, path, "{domain}: {e}");
        assert!(e.message.starts_with("domain: "), "{e}");
    }
}

#[test]
fn too_many_objects_or_agents_are_refused() {
    let mut t = room();
    for i in 0..40 {
        t["start"]["objects"][format!("block-{i}")] = json!({"x": 100 + i, "y": 150, "r": 1});
    }
    assert!(refused(&t).starts_with("$.start.objects.block-"));
    let mut t = room();
    for i in 0..300 {
        t["start"]["objects"][format!("pillar-{i}")] = json!({"x": 10 + i, "y": 590, "r": 0.1});
    }
    assert_eq!(refused(&t), "$.start.objects");
    let names: Vec<String> = (0..9).map(|i| format!("ag{i}")).collect();
    assert_eq!(refused(&with("/agents", json!(names))), "$.agents");
}

#[test]
fn an_agent_or_object_in_a_wall_is_refused_with_its_start() {
    // The agent's disc overlapping the middle wall (its centre outside it).
    let mut t = with("/start/objects/agent", json!({"x": 200, "y": 282, "r": 10}));
    assert_eq!(refused(&t), "$.start.objects.agent");
    // Touching is fine.
    t["start"]["objects"]["agent"] = json!({"x": 200, "y": 280, "r": 10});
    load(DOMAIN_JSON, &t.to_string()).unwrap();
    assert_eq!(
        refused(&with("/start/objects/agent", json!({"x": -50, "y": 60, "r": 10}))),
        "$.start.objects.agent"
    );
    assert_eq!(
        refused(&with("/start/objects/agent", json!({"x": 500, "y": 110, "r": 10}))),
        "$.start.objects.agent",
        "on a table"
    );
    assert_eq!(
        refused(&with("/start/objects/table-2", json!({"x": 100, "y": 300, "r": 20}))),
        "$.start.objects.table-2"
    );
    let mut t = with("/start/objects/block-a", json!({"x": 100, "y": 300, "r": 8}));
    assert_eq!(refused(&t), "$.start.objects.block-a");
    // A fixed object under the map, too.
    t = room();
    t["map"]["table-3"] = json!({"x": 240, "y": 300, "r": 15});
    assert_eq!(refused(&t), "$.map.table-3");
    // A goal point where the disc cannot be, even within the tolerance.
    let mut t = with("/finish/objects/agent", json!({"x": 200, "y": 300, "r": 10}));
    t["goal-tolerance"] = json!(5);
    assert_eq!(refused(&t), "$.finish.objects.agent");
    // Within the tolerance of a free place it is a goal.
    t["goal-tolerance"] = json!(25);
    load(DOMAIN_JSON, &t.to_string()).unwrap();
}

#[test]
fn a_cancel_set_before_planning_cancels_at_once() {
    let t = load(DOMAIN_JSON, &scattered(MAX_WALLS).to_string()).unwrap();
    let flag = AtomicBool::new(true);
    let t0 = Instant::now();
    let plan = plan_spatial(&t, None, None, Some(&flag)).unwrap();
    assert_eq!(plan.status, PlanStatus::Cancelled);
    assert!(plan.steps.is_empty());
    assert!(t0.elapsed() < Duration::from_millis(50), "{:?}", t0.elapsed());
    // A coalition too, and the loader.
    let two = json!({
        "agents": ["ag1", "ag2"],
        "map": {"wall": [], "map-size": [600, 600]},
        "global-start": {"objects": {"ag1": {"x": 50, "y": 50}, "ag2": {"x": 550, "y": 50}}},
        "global-finish": {"objects": {"ag1": {"x": 50, "y": 550}, "ag2": {"x": 550, "y": 550}}}
    });
    let team = load(DOMAIN_JSON, &two.to_string()).unwrap();
    let plan = plan_spatial(&team, None, None, Some(&flag)).unwrap();
    assert_eq!(plan.status, PlanStatus::Cancelled);
    let budget = Budget::new(None, Some(&flag), None);
    assert_eq!(
        load_within(DOMAIN_JSON, &two.to_string(), &budget).unwrap_err(),
        LoadError::Exhausted(Exhausted::Cancelled)
    );
}

#[test]
fn a_spent_time_limit_is_a_timeout_and_memory_is_refused_before_it_is_taken() {
    let t = load(DOMAIN_JSON, &room().to_string()).unwrap();
    let plan = plan_spatial(&t, Some(Duration::ZERO), None, None).unwrap();
    assert_eq!(plan.status, PlanStatus::Timeout);
    assert_eq!(plan.stats.stopped_by.as_deref(), Some("time"));
    // An allowance smaller than the distance grid: refused before it is built.
    let budget = Budget::new(None, None, Some(64 << 10));
    let (plan, _) = plan_spatial_within(&t, None, &budget, None, None, NO_PRECEDENTS).unwrap();
    assert_eq!(plan.status, PlanStatus::Timeout);
    assert_eq!(plan.stats.stopped_by.as_deref(), Some("memory"), "{}", plan.explanation);
    assert!(Space::within(&t, &budget).is_err());
    // The same within the default allowance plans.
    let (plan, _) = plan_spatial_within(&t, None, &Budget::unlimited(), None, None, NO_PRECEDENTS).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved);
}

#[test]
fn names_reach_the_svg_only_escaped() {
    let mut t = room();
    t["task-name"] = json!("<script>alert('task')</script>");
    let table = t["start"]["objects"]["table-1"].take();
    t["start"]["objects"].as_object_mut().unwrap().remove("table-1");
    t["start"]["objects"]["table-\"><script>alert(1)</script>"] = table;
    let (d, f) = files("svg", &t.to_string());
    let o = hiermap(&["plan", &d, &f, "--format", "svg", "--time-limit-ms", "20000"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = String::from_utf8(o.stdout).unwrap();
    assert!(svg.starts_with("<svg"), "{svg}");
    assert!(!svg.contains("<script"), "{svg}");
    assert!(
        svg.contains("&lt;script&gt;alert(&#39;task&#39;)&lt;/script&gt;"),
        "{svg}"
    );
    assert!(
        svg.contains("table-&quot;&gt;&lt;script&gt;alert(1)&lt;/script&gt;"),
        "{svg}"
    );
}

#[test]
fn the_binary_names_the_path_of_a_bad_spatial_file_and_exits_2() {
    let mut t = room();
    t.as_object_mut().unwrap().remove("finish");
    t["global-finish"] = json!(true);
    let (d, f) = files("finish", &t.to_string());
    let o = hiermap(&["plan", &d, &f, "--format", "json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("$.global-finish"), "{err}");
    let (d, f) = files(
        "overlap",
        &with("/start/objects/agent", json!({"x": 200, "y": 290, "r": 10})).to_string(),
    );
    let o = hiermap(&["plan", &d, &f, "--format", "json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("$.start.objects.agent"), "{err}");
}
