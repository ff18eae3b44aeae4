//! `hiermap bench experience` on the real binary, in its quick mode: every section is printed,
//! the Fig. 2 chart and the JSON figures are written, and `--strict` turns missed targets into
//! exit 1. The benchmark data must be there whenever ../shared is (CI has it); where ../shared
//! is not beside the repository, the command must say so and fail rather than skip silently.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn hiermap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hiermap"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
}

fn quick(svg: &Path, json: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "bench",
        "experience",
        "--quick",
        "--pairs",
        "1",
        "--precedents",
        "200",
        "--svg",
        svg.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    hiermap(&args)
}

#[test]
fn a_quick_run_prints_every_section_and_writes_the_figure() {
    let dir = tempfile::tempdir().unwrap();
    let (svg, json) = (dir.path().join("out/fig2.svg"), dir.path().join("figures.json"));
    let o = quick(&svg, &json, &[]);
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    if !shared().exists() {
        // No ../shared beside the repository: a clear message and a failure, not a silent skip.
        assert_eq!(o.status.code(), Some(1), "{out}{err}");
        assert!(
            err.contains("no benchmark data at") && err.contains("--shared"),
            "{err}"
        );
        assert!(!svg.exists());
        return;
    }
    assert_eq!(o.status.code(), Some(0), "stdout:\n{out}\nstderr:\n{err}");
    for section in [
        "== 1. same task twice",
        "== 2. similar tasks",
        "== 3. retrieval at scale",
        "== 4. Fig. 2 of the paper",
        "same task twice: ",
        "similar tasks: ",
        "retrieval p99 ",
        "with the big base / with the empty one",
        "summary: ",
    ] {
        assert!(out.contains(section), "no {section:?} in:\n{out}");
    }
    // Every sort of variant was generated.
    for variant in ["(a) blocks", "(b) blocks", "(c) spatial", "(d) spatial", "(e) spatial"] {
        assert!(out.contains(variant), "no {variant:?} row in:\n{out}");
    }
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
    // Blocks tasks planned twice reuse their precedent on the warm run.
    let blocks: Vec<&Value> = figures["same_task"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["set"] == "blocks")
        .collect();
    assert!(!blocks.is_empty());
    assert!(blocks.iter().all(|r| r["reused"] == 1 && r["warm_not_longer"] == true));
    assert!(!out.contains("error:"), "{out}");
    // The temporary folder of the bases is gone.
    let tmp = out
        .lines()
        .next()
        .and_then(|l| l.split(" under ").nth(1))
        .and_then(|l| l.split(',').next())
        .expect("the first line names the temporary folder");
    assert!(
        tmp.contains("hiermap-bench-experience-") && !Path::new(tmp).exists(),
        "{tmp}"
    );

    // --strict: exit 1 exactly when a target of that run was missed (timings differ from
    // run to run, so its own figures tell).
    let strict_json = dir.path().join("strict.json");
    let strict = quick(&svg, &strict_json, &["--strict"]);
    let strict_figures: Value = serde_json::from_str(&std::fs::read_to_string(&strict_json).unwrap()).unwrap();
    let missed = !strict_figures["missed"].as_array().unwrap().is_empty();
    assert_eq!(
        strict.status.code(),
        Some(i32::from(missed)),
        "{}",
        text(&strict.stdout)
    );
}

#[test]
fn without_the_benchmark_data_it_says_so_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let nowhere = dir.path().join("nowhere");
    let o = hiermap(&[
        "bench",
        "experience",
        "--quick",
        "--shared",
        nowhere.to_str().unwrap(),
        "--svg",
        dir.path().join("fig2.svg").to_str().unwrap(),
    ]);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no benchmark data at") && err.contains(nowhere.to_str().unwrap()),
        "{err}"
    );
    assert!(!dir.path().join("fig2.svg").exists());
}
