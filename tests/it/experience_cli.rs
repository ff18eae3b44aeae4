//! `hiermap experience …` on the real binary and real SQLite files: list, show, export and
//! import (into an empty base, twice), malformed documents, prune, delete, unknown ids.

use crate::common::bin::{code, hiermap, hiermap_stdin, stderr, stdout};
use crate::common::fixture_path;
use hiermap::engine::generate::BLOCKS_DOMAIN;
use serde_json::Value;
use std::path::{Path, PathBuf};
use tempfile::TempDir;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs and expects exit 0.
fn ok(args: &[&str]) -> String {
    let o = hiermap(args);
    assert_eq!(code(&o), 0, "{args:?}: {}{}", stdout(&o), stderr(&o));
    stdout(&o)
}

fn json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

/// a from b onto c: unstack, stack.
const ONE_MOVE: &str = "(define (problem one-move) (:domain blocks) (:objects a b c - block)
  (:init (handempty) (on a b) (ontable b) (ontable c) (clear a) (clear c))
  (:goal (on a c)))";

/// b, under a, onto c: unstack a, put it down, pick up b, stack it.
const FREE_THE_BOTTOM: &str = "(define (problem free-the-bottom) (:domain blocks) (:objects a b c - block)
  (:init (handempty) (on a b) (ontable b) (ontable c) (clear a) (clear c))
  (:goal (on b c)))";

/// A temporary folder with the blocks domain, two blocks problems and a base URL.
struct Bench {
    dir: TempDir,
    domain: PathBuf,
    p1: PathBuf,
    p2: PathBuf,
}

impl Bench {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let domain = dir.path().join("domain.pddl");
        std::fs::write(&domain, BLOCKS_DOMAIN).unwrap();
        // Two tasks whose plans are each one sub-plan (a single goal fact, reached by the
        // last step), so that each leaves exactly one precedent: the whole plan's.
        let p1 = dir.path().join("p1.pddl");
        std::fs::write(&p1, ONE_MOVE).unwrap();
        let p2 = dir.path().join("p2.pddl");
        std::fs::write(&p2, FREE_THE_BOTTOM).unwrap();
        Bench { dir, domain, p1, p2 }
    }

    fn url(&self, name: &str) -> String {
        format!("sqlite://{}", self.dir.path().join(name).display())
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `plan --db URL --format json` of a problem: the plan JSON.
    fn plan(&self, url: &str, problem: &Path) -> Value {
        json(&ok(&[
            "plan",
            s(&self.domain),
            s(problem),
            "--db",
            url,
            "--format",
            "json",
        ]))
    }

    /// A base where p1 and p2 were planned and p1 planned again (reusing its precedent):
    /// returns (p1's precedent id, p2's precedent id).
    fn fed(&self, url: &str) -> (String, String) {
        let first = self.plan(url, &self.p1);
        assert_eq!(first["stats"]["reused"], false);
        let second = self.plan(url, &self.p2);
        assert_eq!(second["stats"]["reused"], false);
        let ids = ids(url);
        assert_eq!(ids.len(), 2, "two tasks, two precedents");
        let again = self.plan(url, &self.p1);
        assert_eq!(again["stats"]["reused"], true, "{again}");
        let used = again["stats"]["precedents_used"][0].as_str().unwrap().to_string();
        let other = ids.into_iter().find(|i| *i != used).unwrap();
        (used, other)
    }
}

/// `list --format json` of a base, with more flags.
fn list_page(url: &str, flags: &[&str]) -> Value {
    let mut args = vec!["experience", "--db", url, "list", "--format", "json"];
    args.extend_from_slice(flags);
    json(&ok(&args))
}

/// `list --format json` of a base.
fn list(url: &str) -> Vec<Value> {
    let v = list_page(url, &[]);
    assert_eq!(v["next_cursor"], Value::Null);
    v["precedents"].as_array().unwrap().clone()
}

fn ids(url: &str) -> Vec<String> {
    list(url)
        .iter()
        .map(|p| p["id"].as_str().unwrap().to_string())
        .collect()
}

fn counters(url: &str, id: &str) -> (i64, i64) {
    let p = list(url).into_iter().find(|p| p["id"] == id).unwrap();
    (p["saved"].as_i64().unwrap(), p["used"].as_i64().unwrap())
}

#[test]
fn list_and_show_describe_the_stored_precedents() {
    let b = Bench::new();
    let url = b.url("a.db");
    let (used, other) = b.fed(&url);
    let all = list(&url);
    let mut sorted = vec![used.clone(), other.clone()];
    sorted.sort();
    assert_eq!(ids(&url), sorted, "id order");
    for p in &all {
        assert!(p["domain"].as_str().unwrap().starts_with("blocks["), "{p}");
        assert!(p["role_count"].as_i64().unwrap() > 0);
        assert!(p["column_count"].as_i64().unwrap() > 0);
        assert!(p["created_at"].as_str().unwrap().ends_with('Z'));
    }
    assert_eq!(counters(&url, &used), (1, 1));
    assert_eq!(counters(&url, &other), (1, 0));
    let text = ok(&["experience", "--db", &url, "list"]);
    assert!(text.contains(&used) && text.contains(&other), "{text}");
    assert!(text.contains("2 precedent(s)"), "{text}");
    // Pages: one at a time, the cursor leads to the next; the domain filter by name.
    let page = list_page(&url, &["--limit", "1"]);
    assert_eq!(page["precedents"].as_array().unwrap().len(), 1);
    let cursor = page["next_cursor"].as_str().unwrap().to_string();
    assert_eq!(cursor, sorted[0]);
    let next = list_page(&url, &["--limit", "1", "--cursor", &cursor]);
    assert_eq!(next["precedents"][0]["id"], sorted[1].as_str());
    assert_eq!(next["next_cursor"], Value::Null);
    let text = ok(&["experience", "--db", &url, "list", "--limit", "1"]);
    assert!(text.contains(&format!("--cursor {cursor}")), "{text}");
    let blocks = list_page(&url, &["--domain", "blocks"]);
    assert_eq!(blocks["precedents"].as_array().unwrap().len(), 2);
    let full = all[0]["domain"].as_str().unwrap();
    let same = list_page(&url, &["--domain", full]);
    assert_eq!(same["precedents"].as_array().unwrap().len(), 2);
    let none = list_page(&url, &["--domain", "block"]);
    assert!(none["precedents"].as_array().unwrap().is_empty());
    // A gripper task joins the base under its own domain.
    let g = ok(&[
        "plan",
        s(&fixture_path("gripper/domain.pddl")),
        s(&fixture_path("gripper/p01.pddl")),
        "--db",
        &url,
        "--format",
        "json",
    ]);
    assert_eq!(json(&g)["status"], "solved");
    let gripper = list_page(&url, &["--domain", "gripper-typed"]);
    // The gripper plan leaves its whole plan's precedent and those of its sub-plans.
    let listed = gripper["precedents"].as_array().unwrap();
    assert!(!listed.is_empty());
    assert!(
        listed
            .iter()
            .all(|p| p["domain"].as_str().unwrap().starts_with("gripper-typed["))
    );
    // show: what it applies to, what it achieves, its steps over roles, its counters.
    let text = ok(&["experience", "--db", &url, "show", &used]);
    for part in [
        format!("precedent {used}"),
        "applies when".into(),
        "achieves".into(),
        "steps".into(),
        "block?0".into(),
        "saved 1 time(s), reused 1 time(s)".into(),
        "reused by plans: #3 (one-move".into(),
    ] {
        assert!(text.contains(&part), "{part:?} missing from:\n{text}");
    }
    assert!(text.contains("(on block?"), "{text}");
    assert!(
        text.contains("1. (unstack block?") || text.contains("1. (pick-up block?"),
        "{text}"
    );
    let v = json(&ok(&["experience", "--db", &url, "show", &used, "--format", "json"]));
    assert_eq!(v["id"], used.as_str());
    assert_eq!(v["used"], 1);
    assert_eq!(v["saved"], 1);
    assert!(
        v["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .all(|a| a["pred"].is_string())
    );
    assert!(!v["effects"].as_array().unwrap().is_empty());
    assert_eq!(
        v["columns"].as_array().unwrap().len() as i64,
        all.iter().find(|p| p["id"] == used.as_str()).unwrap()["column_count"]
            .as_i64()
            .unwrap()
    );
    assert_eq!(v["used_by"][0]["plan"], 3);
    let other_text = ok(&["experience", "--db", &url, "show", &other]);
    assert!(other_text.contains("reused by no stored plan"), "{other_text}");
}

#[test]
fn an_exported_base_imported_into_an_empty_one_is_reused_and_merges_on_reimport() {
    let b = Bench::new();
    let a = b.url("a.db");
    let (used, other) = b.fed(&a);
    let file = b.path("export.json");
    let said = ok(&["experience", "--db", &a, "export", s(&file)]);
    assert!(said.contains("exported 2 precedent(s)"), "{said}");
    let doc = json(&std::fs::read_to_string(&file).unwrap());
    assert_eq!(doc["format"], "hiermap-experience");
    assert_eq!(doc["version"], 1);
    assert!(doc.get("plans").is_none(), "plans only with --plans");
    assert_eq!(doc["precedents"].as_array().unwrap().len(), 2);
    // `-` writes the same document to stdout.
    let to_stdout = json(&ok(&["experience", "--db", &a, "export", "-"]));
    assert_eq!(to_stdout["precedents"], doc["precedents"]);

    // Into an empty base (the file does not exist yet).
    let fresh = b.url("fresh.db");
    let said = ok(&["experience", "--db", &fresh, "import", s(&file)]);
    assert!(said.contains("imported 2 precedent(s), merged 0"), "{said}");
    assert_eq!(ids(&fresh), ids(&a));
    assert_eq!(counters(&fresh, &used), (1, 1));
    assert_eq!(counters(&fresh, &other), (1, 0));
    // The same task on the new base reuses the imported precedent.
    let plan = b.plan(&fresh, &b.p1);
    assert_eq!(plan["stats"]["reused"], true, "{plan}");
    assert_eq!(plan["stats"]["precedents_used"], serde_json::json!([used]));
    assert_eq!(counters(&fresh, &used), (1, 2));

    // Again, from stdin: counters are added, nothing is duplicated.
    let o = hiermap_stdin(
        &["experience", "--db", &fresh, "import", "-"],
        &std::fs::read_to_string(&file).unwrap(),
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(
        stdout(&o).contains("imported 0 precedent(s), merged 2"),
        "{}",
        stdout(&o)
    );
    assert_eq!(ids(&fresh).len(), 2);
    assert_eq!(counters(&fresh, &used), (2, 3));
    assert_eq!(counters(&fresh, &other), (2, 0));
    let again = b.plan(&fresh, &b.p1);
    assert_eq!(again["stats"]["reused"], true, "the retrieval keys survive the merge");

    // With plans: they travel too, and a second import skips them.
    let with_plans = b.path("with-plans.json");
    let said = ok(&["experience", "--db", &a, "export", s(&with_plans), "--plans"]);
    assert!(said.contains("and 3 plan(s)"), "{said}");
    let third = b.url("third.db");
    let said = ok(&["experience", "--db", &third, "import", s(&with_plans)]);
    assert!(said.contains("plans: 3 added, 0 already present"), "{said}");
    let said = ok(&["experience", "--db", &third, "import", s(&with_plans)]);
    assert!(said.contains("plans: 0 added, 3 already present"), "{said}");
    let show = ok(&["experience", "--db", &third, "show", &used]);
    assert!(show.contains("reused by plans: #3 (one-move"), "{show}");

    // A precedent whose id in the file is not the id of its structure is re-keyed.
    let mut edited = doc.clone();
    edited["precedents"][0]["id"] = Value::from("pwrong");
    let o = hiermap_stdin(
        &["experience", "--db", &b.url("rekey.db"), "import", "-"],
        &edited.to_string(),
    );
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(stdout(&o).contains("(re-keyed 1)"), "{}", stdout(&o));
    assert!(stderr(&o).contains("pwrong re-keyed to"), "{}", stderr(&o));
    assert_eq!(ids(&b.url("rekey.db")), ids(&a));
}

#[test]
fn malformed_documents_exit_2_with_the_json_path_and_change_nothing() {
    let b = Bench::new();
    let a = b.url("a.db");
    b.fed(&a);
    let doc = json(&ok(&["experience", "--db", &a, "export", "-"]));
    let target = b.url("target.db");
    let import = |text: &str| hiermap_stdin(&["experience", "--db", &target, "import", "-"], text);

    // Each a document edited at one place, and what the refusal says.
    type Edit = fn(&mut Value);
    let edits: [(Edit, &str); 4] = [
        (
            |d| d["precedents"][1]["columns"][0]["action"] = Value::from(5),
            "stdin: $.precedents[1].columns[0].action: invalid type: integer `5`, expected a string",
        ),
        (
            |d| {
                d["precedents"][0].as_object_mut().unwrap().remove("roles");
            },
            "precedents[0]: missing field `roles`",
        ),
        (
            |d| d["precedents"][0]["effects"][0]["roles"][0] = Value::from(99),
            "precedents[0].effects[0].roles[0]: role 99",
        ),
        (
            |d| d["version"] = Value::from(99),
            "version: this hiermap reads version 1",
        ),
    ];
    for (edit, said) in edits {
        let mut bad = doc.clone();
        edit(&mut bad);
        let o = import(&bad.to_string());
        assert_eq!(code(&o), 2, "{}", stderr(&o));
        assert!(stderr(&o).contains(said), "{}", stderr(&o));
        assert!(stdout(&o).is_empty());
        assert!(!b.path("target.db").exists(), "a refused document creates no base");
    }

    let o = import("{\"format\": \"hiermap-experience\", \"version\": 1, \"precedents\": {}}");
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("precedents: expected an array"), "{}", stderr(&o));

    let o = import("not json");
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("$: not JSON"), "{}", stderr(&o));

    let missing = b.path("missing.json");
    let o = hiermap(&["experience", "--db", &target, "import", s(&missing)]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("missing.json"), "{}", stderr(&o));

    // A good document after all that: the base holds exactly its precedents.
    let o = import(&doc.to_string());
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(ids(&target), ids(&a));
}

#[test]
fn prune_removes_what_meets_every_criterion() {
    let b = Bench::new();
    let a = b.url("a.db");
    let (used, other) = b.fed(&a);
    // At least one criterion.
    let o = hiermap(&["experience", "--db", &a, "prune"]);
    assert_eq!(code(&o), 2);
    assert_eq!(ids(&a).len(), 2);
    let doc = json(&ok(&["experience", "--db", &a, "export", "-"]));
    // Nothing is older than a day.
    let said = ok(&["experience", "--db", &a, "prune", "--unused", "--older-than-days", "1"]);
    assert!(said.contains("removed 0 precedent(s), 2 kept"), "{said}");
    // keep-top 2 of 2 keeps both.
    let said = ok(&["experience", "--db", &a, "prune", "--keep-top", "2"]);
    assert!(said.contains("removed 0 precedent(s)"), "{said}");
    let said = ok(&["experience", "--db", &a, "prune", "--unused"]);
    assert!(said.contains("removed 1 precedent(s), 1 kept"), "{said}");
    assert_eq!(ids(&a), vec![used.clone()]);
    // The reused precedent still serves its task.
    assert_eq!(b.plan(&a, &b.p1)["stats"]["reused"], true);

    // keep-top 1 keeps the most reused one.
    let k = b.url("keep.db");
    let o = hiermap_stdin(&["experience", "--db", &k, "import", "-"], &doc.to_string());
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let said = ok(&["experience", "--db", &k, "prune", "--keep-top", "1"]);
    assert!(said.contains("removed 1 precedent(s), 1 kept"), "{said}");
    assert_eq!(ids(&k), vec![used.clone()]);

    // Age: a precedent created in 2020 is older than 30 days; with --unused as well, only
    // if it was never reused.
    let mut old = doc.clone();
    for p in old["precedents"].as_array_mut().unwrap() {
        p["created_at"] = Value::from("2020-01-31T12:00:00Z");
    }
    let o_url = b.url("old.db");
    let o = hiermap_stdin(&["experience", "--db", &o_url, "import", "-"], &old.to_string());
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(
        list(&o_url)
            .iter()
            .all(|p| p["created_at"] == "2020-01-31T12:00:00.000Z"),
        "times are kept in the base's form"
    );
    let said = ok(&[
        "experience",
        "--db",
        &o_url,
        "prune",
        "--older-than-days",
        "30",
        "--unused",
    ]);
    assert!(said.contains("removed 1 precedent(s), 1 kept"), "{said}");
    assert_eq!(ids(&o_url), vec![used.clone()]);
    let said = ok(&["experience", "--db", &o_url, "prune", "--older-than-days", "30"]);
    assert!(said.contains("removed 1 precedent(s), 0 kept"), "{said}");
    assert!(ids(&o_url).is_empty());
    let _ = other;
}

#[test]
fn unknown_ids_missing_bases_and_broken_files() {
    let b = Bench::new();
    let a = b.url("a.db");
    let (used, _) = b.fed(&a);
    let o = hiermap(&["experience", "--db", &a, "show", "pdeadbeefdeadbeef"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("no precedent pdeadbeefdeadbeef"), "{}", stderr(&o));
    assert!(stdout(&o).is_empty());
    let o = hiermap(&["experience", "--db", &a, "delete", "pdeadbeefdeadbeef"]);
    assert_eq!(code(&o), 2);
    // delete removes one.
    let said = ok(&["experience", "--db", &a, "delete", &used]);
    assert!(said.contains(&format!("removed {used}")), "{said}");
    assert_eq!(ids(&a).len(), 1);
    let o = hiermap(&["experience", "--db", &a, "show", &used]);
    assert_eq!(code(&o), 2);
    // A base that is not there is not created by reading it.
    let nowhere = b.url("nowhere.db");
    for args in [
        vec!["list"],
        vec!["show", "p1"],
        vec!["export", "-"],
        vec!["prune", "--unused"],
    ] {
        let mut full = vec!["experience", "--db", &nowhere];
        full.extend(args.iter());
        let o = hiermap(&full);
        assert_eq!(code(&o), 2, "{args:?}");
        assert!(stderr(&o).contains("does not exist"), "{}", stderr(&o));
    }
    assert!(!b.path("nowhere.db").exists());
    // Not a SQLite URL: bad input; not a database: a storage failure.
    let o = hiermap(&["experience", "--db", "hiermap.db", "list"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("expected a SQLite URL"), "{}", stderr(&o));
    let junk = b.path("junk.db");
    std::fs::write(
        &junk,
        "this is not a database, just text long enough to be read as a header",
    )
    .unwrap();
    let o = hiermap(&["experience", "--db", &format!("sqlite://{}", s(&junk)), "list"]);
    assert_eq!(code(&o), 3, "{}", stderr(&o));
    assert!(stderr(&o).contains("not a database"), "{}", stderr(&o));
    // An unwritable export target is bad input.
    let o = hiermap(&["experience", "--db", &a, "export", "/nonexistent/dir/x.json"]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    // --db after the subcommand works as well.
    let text = ok(&["experience", "list", "--db", &a]);
    assert!(text.contains("1 precedent(s)"), "{text}");
}

/// The text of the first fenced block (opened by `fence`) after `marker` in `doc`.
fn fenced_after(doc: &str, marker: &str, fence: &str) -> String {
    let from = doc.find(marker).unwrap_or_else(|| panic!("no {marker:?}")) + marker.len();
    let start = from + doc[from..].find(fence).unwrap() + fence.len();
    let end = start + doc[start..].find("\n```\n").unwrap();
    doc[start..end].to_string() + "\n"
}

#[test]
fn the_documented_example_imports_and_shows_as_documented() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/experience-format.md")).unwrap();
    let example = fenced_after(&doc, "## Example", "```json\n");
    let b = Bench::new();
    let url = b.url("example.db");
    let o = hiermap_stdin(&["experience", "--db", &url, "import", "-"], &example);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert_eq!(
        stdout(&o),
        "imported 1 precedent(s), merged 0 (re-keyed 0); plans: 1 added, 0 already present\n"
    );
    let shown = ok(&["experience", "--db", &url, "show", "p837728c2f8431487"]);
    assert_eq!(shown, fenced_after(&doc, "prints the same precedent as text:", "```\n"));
}

#[test]
fn the_streamed_export_is_the_document_the_store_builds_and_a_failed_one_leaves_no_file() {
    let b = Bench::new();
    let a = b.url("a.db");
    b.fed(&a);
    let file = b.path("streamed.json");
    let said = ok(&["experience", "--db", &a, "export", s(&file), "--plans"]);
    assert!(said.contains("and 3 plan(s)"), "{said}");
    let streamed = json(&std::fs::read_to_string(&file).unwrap());
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let store = rt.block_on(hiermap::store::Store::open(&a)).unwrap();
    let mut built = rt.block_on(store.export(true)).unwrap().to_json();
    // The same moment is not the same millisecond: compare the rest (both read back from
    // text, as serde_json's float reading is not always exact to the last bit).
    built["exported_at"] = streamed["exported_at"].clone();
    assert_eq!(streamed, json(&built.to_string()));
    // Gathered in memory, chunk by chunk, it is the same text again, and it reads back.
    let mut bytes = Vec::new();
    let n = rt.block_on(store.export_to(true, &mut bytes)).unwrap();
    assert_eq!((n.precedents, n.plans, n.bytes), (2, 3, bytes.len() as u64));
    let doc = hiermap::store::ExperienceDoc::parse(std::str::from_utf8(&bytes).unwrap()).unwrap();
    assert_eq!(doc.precedents.len(), 2);
    assert_eq!(doc.plans.as_ref().map(Vec::len), Some(3));
    // A target that cannot be written: exit 2, and neither it nor its partial file is left.
    let dir = b.path("no-such-dir");
    let target = dir.join("x.json");
    let o = hiermap(&["experience", "--db", &a, "export", s(&target)]);
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    assert!(!target.exists() && !dir.join("x.json.partial").exists());
    // Over an existing file: replaced whole.
    std::fs::write(&file, "old").unwrap();
    ok(&["experience", "--db", &a, "export", s(&file)]);
    assert_eq!(
        json(&std::fs::read_to_string(&file).unwrap())["precedents"],
        streamed["precedents"]
    );
    assert!(!b.path("streamed.json.partial").exists());
}
