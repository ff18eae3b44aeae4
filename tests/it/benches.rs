//! The experience benchmark (`cargo bench --bench experience`) in its quick mode, run in this
//! process: the Fig. 2 chart and the JSON figures of every section are written, and
//! `--strict` turns missed targets into exit 1. It reads the benchmark data of ../shared;
//! where that folder is not beside the repository, the program must say so and fail, and the
//! test says on stderr that its full run was skipped.

use crate::bench_experience::{ExperienceBenchArgs, run};
use crate::common::items;
use clap::Parser;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

fn quick(shared: &Path, svg: &Path, json: &Path, extra: &[&str]) -> i32 {
    let mut args = vec![
        "experience",
        "--quick",
        "--pairs",
        "1",
        "--precedents",
        "200",
        "--shared",
        shared.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(ExperienceBenchArgs::parse_from(args))
}

#[test]
fn a_quick_run_writes_every_section_and_the_figure() {
    let dir = tempfile::tempdir().unwrap();
    let (svg, json) = (dir.path().join("out/fig2.svg"), dir.path().join("figures.json"));
    let code = quick(&shared(), &svg, &json, &[]);
    if !shared().exists() {
        eprintln!("SKIPPED: the experience benchmark's full run needs ../shared beside the repository");
        assert_eq!(code, 1, "no data must be a failure of the program");
        assert!(!svg.exists());
        return;
    }
    assert_eq!(code, 0);
    let picture = std::fs::read_to_string(&svg).expect("the figure is written (its folder created)");
    assert!(picture.starts_with("<svg"), "{picture}");
    assert!(picture.trim_end().ends_with("</svg>"), "{picture}");
    assert!(picture.contains("HierMAP Fig. 2 reproduced"));
    assert_eq!(picture.matches("<svg").count(), 1);

    let figures: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(!figures["same_task"].as_array().unwrap().is_empty());
    assert!(!figures["similar"].as_array().unwrap().is_empty());
    assert_eq!(figures["scale"]["precedents"], 200);
    assert_eq!(figures["fig2"]["rows"].as_array().unwrap().len(), 5);
    // Every sort of variant was generated.
    let similar = figures["similar"].to_string();
    for variant in ["(a) blocks", "(b) blocks", "(c) spatial", "(d) spatial", "(e) spatial"] {
        assert!(similar.contains(variant), "no {variant:?} row in {similar}");
    }
    // Blocks tasks planned twice reuse their precedent on the warm run.
    let blocks: Vec<&Value> = items(&figures["same_task"]).filter(|r| r["set"] == "blocks").collect();
    assert!(!blocks.is_empty());
    assert!(blocks.iter().all(|r| r["reused"] == 1 && r["warm_not_longer"] == true));

    // --strict: exit 1 exactly when a target of that run was missed (timings differ from
    // run to run, so its own figures tell).
    let strict_json = dir.path().join("strict.json");
    let strict = quick(&shared(), &svg, &strict_json, &["--strict"]);
    let strict_figures: Value = serde_json::from_str(&std::fs::read_to_string(&strict_json).unwrap()).unwrap();
    let missed = !strict_figures["missed"].as_array().unwrap().is_empty();
    assert_eq!(strict, i32::from(missed));
}

#[test]
fn without_the_benchmark_data_the_program_fails() {
    let dir = tempfile::tempdir().unwrap();
    let nowhere = dir.path().join("nowhere");
    let svg = dir.path().join("fig2.svg");
    let code = quick(&nowhere, &svg, &dir.path().join("figures.json"), &[]);
    assert_eq!(code, 1);
    assert!(!svg.exists());
}
