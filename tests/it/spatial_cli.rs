//! The real binary on spatial tasks of the project's own: plan JSON with states, SVG, and
//! bad input named by file and JSON path.

use crate::common::bin::hiermap;

const DOMAIN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/spatial/domain.json");
const TASK: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/spatial/two-rooms.json");

#[test]
fn plan_json_carries_the_state_after_every_step() {
    let o = hiermap(&["plan", DOMAIN, TASK, "--format", "json"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "solved");
    assert_eq!(v["kind"], "spatial");
    let steps = v["steps"].as_array().unwrap();
    assert!(!steps.is_empty());
    for s in steps {
        let st = &s["state"];
        for k in ["x", "y", "orientation", "cell", "region", "level"] {
            assert!(!st[k].is_null(), "step {} lacks state.{k}", s["index"]);
        }
        assert_eq!(s["level"], st["level"]);
        assert!(s["explanation"].as_str().unwrap().starts_with("I am in region-"));
    }
    let actions: Vec<&str> = steps.iter().map(|s| s["action"].as_str().unwrap()).collect();
    assert!(actions.contains(&"pick-up") && actions.contains(&"put-down") && actions.contains(&"clarify"));
    assert!(
        v["subplans"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["label"].as_str().unwrap().contains("block-a"))
    );
}

#[test]
fn svg_draws_the_map_and_the_path() {
    let o = hiermap(&["plan", DOMAIN, TASK, "--format", "svg"]);
    assert_eq!(o.status.code(), Some(0));
    let svg = String::from_utf8(o.stdout).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("<polyline") && svg.contains("region-4") && svg.contains("table-2"));
}

#[test]
fn bad_spatial_input_names_the_file_and_json_path() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        r#"{"map": {"wall": [[0, 0, 10]], "map_size": [100, 100]}, "start": {}, "finish": {}}"#,
    )
    .unwrap();
    let o = hiermap(&["plan", DOMAIN, bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.json: $.map.wall[0]:"), "{err}");
    let o = hiermap(&["plan", DOMAIN, TASK, "--format", "json", "--node-limit", "1"]);
    assert_eq!(o.status.code(), Some(1), "one expansion is not enough: no plan");
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["status"], "timeout");
}
