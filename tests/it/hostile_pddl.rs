//! Hostile PDDL: bombs meant to crash, hang or take gigabytes get a clear
//! input error with its place (exit 2) or a `timeout`/`cancelled` plan within their limit
//! plus a second, and stay under 1 GB. The CLI cases run the real binary and read its peak
//! memory from the kernel (wait4's rusage).

use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use hiermap::engine::pddl::{PddlError, Pos, parse_domain, parse_problem, text_of};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::validate::{StepRef, validate_in};
use hiermap::engine::{Budget, Exhausted, Hooks, PlanOptions, plan_pddl};
use serde_json::Value;
use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// What one run of the binary did.
struct Run {
    code: i32,
    stdout: String,
    stderr: String,
    elapsed: Duration,
    /// Peak resident memory of the child, in KiB.
    peak_kb: u64,
}

// The child is reaped by wait4 (for its rusage), which clippy cannot see.
#[allow(clippy::zombie_processes)]
fn hiermap(args: &[&str], env: &[(&str, &str)]) -> Run {
    let t0 = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_hiermap"))
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = String::new();
        out.read_to_string(&mut s).unwrap();
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = String::new();
        err.read_to_string(&mut s).unwrap();
        s
    });
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value to be filled in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: the pid is our own child's, not reaped yet; both pointers are to live locals.
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as libc::pid_t, "wait4");
    let elapsed = t0.elapsed();
    assert!(libc::WIFEXITED(status), "the binary died: status {status}");
    Run {
        code: libc::WEXITSTATUS(status),
        stdout: t_out.join().unwrap(),
        stderr: t_err.join().unwrap(),
        elapsed,
        peak_kb: usage.ru_maxrss as u64,
    }
}

/// A scratch directory for generated files.
fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("hiermap-hostile-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(d: &std::path::Path, name: &str, text: impl AsRef<[u8]>) -> String {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

const GB_KB: u64 = 1 << 20;

/// A bomb planned under `limit_ms` ends as a timeout plan in time and under 1 GB.
fn assert_timeout_in_time(r: &Run, limit_ms: u64, what: &str) -> Value {
    assert_eq!(r.code, 1, "{what}: exit code; stderr: {}", r.stderr);
    let plan: Value =
        serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{what}: plan JSON: {e}: {}", r.stdout));
    assert_eq!(plan["status"], "timeout", "{what}: {plan}");
    assert!(
        r.elapsed <= Duration::from_millis(limit_ms + 1000),
        "{what}: took {:?} under a {limit_ms} ms limit",
        r.elapsed
    );
    assert!(r.peak_kb < GB_KB, "{what}: peak RSS {} KiB", r.peak_kb);
    plan
}

const OBJ_DOMAIN_HEAD: &str = "(define (domain bomb) (:requirements :strips :typing :universal-preconditions)
  (:types obj)
  (:predicates (p ?a ?b ?c ?d ?e ?f - obj) (r ?a ?b ?c ?d - obj) (goal-reached))";

fn objects_problem(n: usize) -> String {
    let objs: String = (0..n).map(|i| format!("o{i} ")).collect();
    format!("(define (problem bomb) (:domain bomb) (:objects {objs}- obj) (:init) (:goal (goal-reached)))")
}

#[test]
fn deep_nesting_is_an_input_error_with_the_place_of_the_first_too_deep_paren() {
    let d = dir("deep");
    let dom = write(&d, "domain.pddl", BLOCKS_DOMAIN);
    for (open, n) in [("(and ", 10_000), ("(not ", 12_800), ("(or ", 50_000)] {
        let goal = format!("{}(holding a){}", open.repeat(n), ")".repeat(n));
        let prob = write(
            &d,
            "problem.pddl",
            format!(
                "(define (problem p) (:domain blocks) (:objects a - block)\n(:init (clear a) (ontable a) (handempty))\n(:goal {goal}))"
            ),
        );
        let r = hiermap(&["plan", &dom, &prob, "--format", "json"], &[]);
        assert_eq!(r.code, 2, "{open}×{n}: {}", r.stderr);
        // The goal's parens start at column 8 of line 3, its first at level 3 (inside
        // define and :goal): level 257 is the first refused.
        let col = 8 + open.len() * (hiermap::engine::pddl::sexpr::MAX_DEPTH - 2);
        assert!(
            r.stderr.contains(&format!("problem.pddl:3:{col}:")) && r.stderr.contains("nested deeper than 256"),
            "{open}×{n}: {}",
            r.stderr
        );
        // The library (what the server calls) refuses the same text, on a small stack too.
        let text = std::fs::read_to_string(&prob).unwrap();
        let domain = parse_domain(BLOCKS_DOMAIN).unwrap();
        let e = std::thread::Builder::new()
            .stack_size(256 << 10)
            .spawn(move || parse_problem(&text, &domain).unwrap_err())
            .unwrap()
            .join()
            .expect("no stack overflow");
        assert_eq!(e.pos(), Some(Pos::at(3, col as u32).in_problem()), "{e}");
    }
}

/// The plan of the objects domain with `action` over 200 objects, which must stop within
/// its 2 s (named `name`).
fn over_200_objects(name: &str, action: &str) -> Value {
    let d = dir(name);
    let dom = write(&d, "domain.pddl", format!("{OBJ_DOMAIN_HEAD}\n  {action})"));
    let prob = write(&d, "problem.pddl", objects_problem(200));
    let r = hiermap(
        &["plan", &dom, &prob, "--format", "json", "--time-limit-ms", "2000"],
        &[],
    );
    assert_timeout_in_time(&r, 2000, name)
}

#[test]
fn six_parameters_over_200_objects_stop_in_time_and_memory() {
    let plan = over_200_objects(
        "six",
        "(:action six :parameters (?a ?b ?c ?d ?e ?f - obj) :precondition (and) :effect (p ?a ?b ?c ?d ?e ?f))",
    );
    assert!(
        matches!(plan["stats"]["stopped_by"].as_str(), Some("memory" | "time")),
        "{plan}"
    );
}

#[test]
fn a_four_variable_forall_over_200_objects_stops_in_time_and_memory() {
    let plan = over_200_objects(
        "forall",
        "(:action all :parameters () :precondition (forall (?a ?b ?c ?d - obj) (r ?a ?b ?c ?d)) :effect (goal-reached))",
    );
    assert_eq!(plan["stats"]["stopped_by"], "memory", "{plan}");
}

#[test]
fn four_hundred_blocks_stop_at_half_a_second() {
    let d = dir("blocks400");
    let dom = write(&d, "domain.pddl", BLOCKS_DOMAIN);
    let prob = write(&d, "problem.pddl", blocks_problem(400, 7));
    let r = hiermap(
        &["plan", &dom, &prob, "--format", "json", "--time-limit-ms", "500"],
        &[],
    );
    assert_timeout_in_time(&r, 500, "400 blocks");
}

#[test]
fn thirty_thousand_identical_goal_conjuncts_are_one() {
    let d = dir("dupgoal");
    let dom = write(&d, "domain.pddl", BLOCKS_DOMAIN);
    let goal = "(on a b) ".repeat(30_000);
    let prob = write(
        &d,
        "problem.pddl",
        format!(
            "(define (problem p) (:domain blocks) (:objects a b - block)
  (:init (clear a) (clear b) (ontable a) (ontable b) (handempty)) (:goal (and {goal})))"
        ),
    );
    let r = hiermap(
        &["plan", &dom, &prob, "--format", "json", "--time-limit-ms", "2000"],
        &[],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let plan: Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(plan["status"], "solved");
    assert_eq!(plan["steps"].as_array().unwrap().len(), 2, "{plan}");
    assert!(r.elapsed <= Duration::from_millis(3000), "took {:?}", r.elapsed);
}

#[test]
fn a_run_cancelled_before_it_starts_is_cancelled_at_once() {
    let domain = parse_domain(BLOCKS_DOMAIN).unwrap();
    let problem = parse_problem(&blocks_problem(200, 3), &domain).unwrap();
    let cancel = AtomicBool::new(true);
    let t0 = Instant::now();
    let plan = plan_pddl(
        &domain,
        &problem,
        &PlanOptions::default(),
        Hooks {
            cancel: Some(&cancel),
            progress: None,
        },
    )
    .expect("a cancelled run is a plan, not an error");
    assert_eq!(plan.status, PlanStatus::Cancelled);
    assert_eq!(plan.stats.stopped_by.as_deref(), Some("cancel"));
    assert!(t0.elapsed() < Duration::from_secs(1), "took {:?}", t0.elapsed());
}

/// A domain whose one action checks a 3-variable universal over 200 objects: each step of a
/// plan costs millions of checks.
fn slow_validation_task(d: &std::path::Path) -> (String, String) {
    let dom = write(
        d,
        "domain.pddl",
        "(define (domain slow) (:requirements :strips :typing :universal-preconditions :negative-preconditions)
  (:types obj) (:predicates (bad ?a ?b ?c - obj) (ticked))
  (:action tick :parameters () :precondition (forall (?a ?b ?c - obj) (not (bad ?a ?b ?c))) :effect (ticked)))",
    );
    let objs: String = (0..200).map(|i| format!("o{i} ")).collect();
    let prob = write(
        d,
        "problem.pddl",
        format!("(define (problem slow) (:domain slow) (:objects {objs}- obj) (:init) (:goal (ticked)))"),
    );
    (dom, prob)
}

#[test]
fn the_validator_stops_at_its_time_limit_and_refuses_an_overlong_plan() {
    let d = dir("validate");
    let (dom, prob) = slow_validation_task(&d);
    let plan = write(&d, "plan.txt", "(tick)\n".repeat(10_000));
    let r = hiermap(&["validate", &dom, &prob, &plan, "--time-limit-ms", "1000"], &[]);
    assert_eq!(r.code, 1, "{}", r.stderr);
    assert!(r.stdout.starts_with("TIMEOUT"), "{}", r.stdout);
    assert!(r.elapsed <= Duration::from_millis(2000), "took {:?}", r.elapsed);
    assert!(r.peak_kb < GB_KB, "peak RSS {} KiB", r.peak_kb);
    let r = hiermap(&["validate", &dom, &prob, &plan, "--max-steps", "100"], &[]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(r.stderr.contains("more than the 100"), "{}", r.stderr);

    // In the library: a cancel flag set (as /api/validate sets it when it answers 408)
    // stops the check.
    let domain = parse_domain(&std::fs::read_to_string(&dom).unwrap()).unwrap();
    let problem = parse_problem(&std::fs::read_to_string(&prob).unwrap(), &domain).unwrap();
    let steps = vec![
        StepRef {
            action: "tick".into(),
            args: vec![],
        };
        1000
    ];
    let cancel = AtomicBool::new(true);
    let t0 = Instant::now();
    let r = validate_in(&domain, &problem, &steps, &Budget::new(None, Some(&cancel), None));
    assert_eq!(r, Err(Exhausted::Cancelled));
    assert!(t0.elapsed() < Duration::from_secs(1));
}

/// An input error from the CLI: exit 2 and `file:line:col` on stderr.
fn assert_input_error(dom_text: &str, prob_text: &str, place: &str, words: &str) {
    let d = dir(&format!("input-{}", place.replace([':', '.'], "-")));
    let dom = write(&d, "domain.pddl", dom_text);
    let prob = write(&d, "problem.pddl", prob_text);
    let r = hiermap(&["plan", &dom, &prob], &[]);
    assert_eq!(r.code, 2, "{place}: {}", r.stderr);
    assert!(
        r.stderr.contains(place) && r.stderr.contains(words),
        "{place}: {}",
        r.stderr
    );
}

const SMALL_PROBLEM: &str = "(define (problem p) (:domain d) (:objects a - t) (:init) (:goal (q a)))";

#[test]
fn duplicate_declarations_are_input_errors_with_their_place() {
    let dom = |body: &str| format!("(define (domain d) (:requirements :strips :typing) (:types t)\n{body})");
    assert_input_error(
        &dom(
            "(:predicates (q ?x - t))\n(:action go :parameters (?x - t) :effect (q ?x))\n(:action go :parameters (?x - t) :effect (q ?x))",
        ),
        SMALL_PROBLEM,
        "domain.pddl:4:1:",
        "action 'go' is declared twice",
    );
    assert_input_error(
        &dom("(:predicates (q ?x - t))\n(:action go :parameters (?x ?x - t) :effect (q ?x))"),
        SMALL_PROBLEM,
        "domain.pddl:3:29:",
        "parameter '?x' is declared twice",
    );
    assert_input_error(
        &dom("(:predicates (q ?x - t)\n (q ?y - t))"),
        SMALL_PROBLEM,
        "domain.pddl:3:2:",
        "predicate 'q' is declared twice",
    );
    let two_types = "(define (domain d) (:requirements :strips :typing) (:types t u)
(:predicates (q ?x - t)) (:action go :parameters (?x - t) :effect (q ?x)))";
    assert_input_error(
        two_types,
        "(define (problem p) (:domain d) (:objects a - t\n  a - u) (:init) (:goal (q a)))",
        "problem.pddl:2:3:",
        "object 'a' is declared with type u here and with type t",
    );
}

#[test]
fn a_bom_does_not_shift_places_and_bad_bytes_are_placed() {
    let dom = "(define (domain d) (:requirements :strips)\n(:predicates (q))\n(:action go :parameters () :effect (q)))";
    let mut with_bom = b"\xef\xbb\xbf".to_vec();
    with_bom.extend_from_slice(b"(define (problem p) (:domain d) (:init) (:goal (r)))");
    let d = dir("bom");
    let dp = write(&d, "domain.pddl", dom);
    let pp = write(&d, "problem.pddl", &with_bom);
    let r = hiermap(&["plan", &dp, &pp], &[]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    // (r) opens at column 48 whether or not the file starts with a BOM.
    assert!(r.stderr.contains("problem.pddl:1:48:"), "{}", r.stderr);

    let pp = write(
        &d,
        "bad.pddl",
        b"(define (problem p)\n  (:domain d) \xc3\x28 (:goal (q)))",
    );
    let r = hiermap(&["plan", &dp, &pp], &[]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("bad.pddl:2:15:") && r.stderr.contains("not UTF-8"),
        "{}",
        r.stderr
    );
    let e = text_of(b"ab\n\xe2\x82").unwrap_err();
    assert!(
        matches!(e, PddlError::Syntax { pos, .. } if pos == Pos::at(2, 1)),
        "{e:?}"
    );
}

#[test]
fn inputs_over_the_size_cap_are_refused() {
    let d = dir("cap");
    let dom = write(&d, "domain.pddl", BLOCKS_DOMAIN);
    let prob = write(&d, "problem.pddl", blocks_problem(5, 1));
    let r = hiermap(&["plan", &dom, &prob], &[("HIERMAP_MAX_INPUT_BYTES", "100")]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    assert!(
        r.stderr.contains("larger than the input limit of 100 bytes"),
        "{}",
        r.stderr
    );
    let r = hiermap(&["plan", &dom, &prob], &[("HIERMAP_MAX_INPUT_BYTES", "lots")]);
    assert_eq!(r.code, 2, "{}", r.stderr);
    let r = hiermap(&["plan", &dom, &prob], &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
}
