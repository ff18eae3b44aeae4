//! Reuse without grounding: a precedent replayed on the parsed task gives the same plan,
//! explanations and sub-plans as the search that made it; spatial precedents replay in the
//! agent's terms on the same map, with renamed objects, and with start and goal shifted
//! together over the same local structure.

use crate::common::{fixture, load};
use hiermap::engine::experience::NO_PRECEDENTS;
use hiermap::engine::generate::{BLOCKS_DOMAIN, blocks_problem};
use hiermap::engine::pddl::{parse_domain, parse_problem};
use hiermap::engine::plan::{Plan, PlanStatus};
use hiermap::engine::planner::precedent_of;
use hiermap::engine::spatial::{load as load_spatial, plan_spatial_with};
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};

/// A plan as a person reads it: (action, args, explanation) per step, (from, to, label) per
/// sub-plan, the summary.
type Story = (Vec<(String, Vec<String>, String)>, Vec<(usize, usize, String)>, String);

fn story(p: &Plan) -> Story {
    (
        p.steps
            .iter()
            .map(|s| (s.action.clone(), s.args.clone(), s.explanation.clone()))
            .collect(),
        p.subplans.iter().map(|s| (s.from, s.to, s.label.clone())).collect(),
        p.explanation.clone(),
    )
}

fn cold_then_warm(d: &hiermap::engine::pddl::Domain, p: &hiermap::engine::pddl::Problem) -> (Plan, Plan) {
    let cold = plan_pddl(d, p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(cold.status, PlanStatus::Solved);
    let precedent = precedent_of(d, p, &cold).unwrap().expect("a precedent");
    let opts = PlanOptions {
        precedents: vec![precedent.into()],
        ..PlanOptions::default()
    };
    let warm = plan_pddl(d, p, &opts, Hooks::default()).unwrap();
    (cold, warm)
}

#[test]
fn a_precedents_own_words_are_the_words_a_fresh_explanation_gives() {
    // The same precedent replayed with its stored words and without them (explained afresh
    // from the replay's trace): on the same task, on the task with its objects renamed, and
    // on the task with one more block the goal does not mention.
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    for seed in 1..=8 {
        let text = blocks_problem(9, seed);
        let p = parse_problem(&text, &d).unwrap();
        let cold = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
        let with = precedent_of(&d, &p, &cold).unwrap().unwrap();
        assert!(with.words.is_some(), "a single agent's whole plan keeps its words");
        let mut without = with.clone();
        without.words = None;
        let renamed = (1..=9).rev().fold(text.clone(), |t, i| {
            t.replace(&format!("b{i}"), &format!("k{}", 10 - i))
        });
        let extra = text
            .replace(" - block)", " extra - block)")
            .replace("(:init (handempty)", "(:init (handempty) (ontable extra) (clear extra)");
        for variant in [text.clone(), renamed, extra] {
            let v = parse_problem(&variant, &d).unwrap();
            let run = |pr: &hiermap::engine::experience::Precedent| {
                let opts = PlanOptions {
                    precedents: vec![pr.clone().into()],
                    ..PlanOptions::default()
                };
                plan_pddl(&d, &v, &opts, Hooks::default()).unwrap()
            };
            let (a, b) = (run(&with), run(&without));
            assert!(a.stats.reused && b.stats.reused, "seed {seed}: {variant}");
            assert_eq!(story(&a), story(&b), "seed {seed}: {variant}");
        }
    }
}

#[test]
fn a_replayed_precedent_reads_exactly_like_the_search_that_made_it() {
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    for seed in 1..=6 {
        let p = parse_problem(&blocks_problem(8, seed), &d).unwrap();
        let (cold, warm) = cold_then_warm(&d, &p);
        assert!(warm.stats.reused, "seed {seed}");
        // Nothing was grounded for the warm run: the replay ran on the parsed task.
        assert_eq!((warm.stats.facts, warm.stats.actions), (0, 0), "seed {seed}");
        assert_eq!(story(&cold), story(&warm), "seed {seed}");
    }
    // A domain with negative preconditions.
    let (d, p) = load("lamp/domain.pddl", "lamp/p01.pddl");
    let (cold, warm) = cold_then_warm(&d, &p);
    assert!(warm.stats.reused);
    assert_eq!(story(&cold), story(&warm));
    // Gripper's balls and grippers are interchangeable: the binding may swap them, so the
    // warm plan is the cold one up to renaming (static predicates stay out of the conditions).
    let (d, p) = load("gripper/domain.pddl", "gripper/p01.pddl");
    let (cold, warm) = cold_then_warm(&d, &p);
    assert!(warm.stats.reused);
    assert_eq!(cold.steps.len(), warm.steps.len());
    let actions = |p: &Plan| p.steps.iter().map(|s| s.action.clone()).collect::<Vec<_>>();
    assert_eq!(actions(&cold), actions(&warm));
}

fn spatial(task_text: &str) -> hiermap::engine::spatial::SpatialTask {
    load_spatial(&fixture("../../examples/spatial/domain.json"), task_text).unwrap()
}

#[test]
fn spatial_precedents_replay_on_the_same_renamed_and_shifted_task() {
    for file in ["../../examples/spatial/two-rooms.json", "spatial/open_hall.json"] {
        let text = fixture(file);
        let task = spatial(&text);
        let (cold, left) = plan_spatial_with(&task, None, None, None, NO_PRECEDENTS).unwrap();
        assert_eq!(cold.status, PlanStatus::Solved, "{file}");
        let precedent = left.expect("a solved spatial plan leaves a precedent");
        assert_eq!(precedent.columns.len(), cold.steps.len());
        let ps = vec![precedent];
        let (warm, none) = plan_spatial_with(&task, None, None, None, &ps).unwrap();
        assert!(warm.stats.reused && none.is_none(), "{file}");
        assert_eq!(story(&cold), story(&warm), "{file}");
        assert!(
            warm.steps
                .iter()
                .all(|s| s.precedent == Some(warm.stats.precedents_used[0].clone()))
        );
        // Objects renamed: roles bind to the new names.
        // (Kinds come from the name's prefix: a table stays "table-…", a block "block-…".)
        let renamed = text.replace("table-1", "table-west").replace("block-a", "block-z");
        let (again, _) = plan_spatial_with(&spatial(&renamed), None, None, None, &ps).unwrap();
        assert!(again.stats.reused, "{file} renamed");
        assert_eq!(again.steps.len(), cold.steps.len());
    }
    // Start and goal shifted together in the open hall: the same moves, elsewhere.
    let text = fixture("spatial/open_hall.json");
    let (_, left) = plan_spatial_with(&spatial(&text), None, None, None, NO_PRECEDENTS).unwrap();
    let ps = vec![left.unwrap()];
    let shifted = text
        .replace("\"x\": 120, \"y\": 120", "\"x\": 60, \"y\": 90")
        .replace("\"x\": 420, \"y\": 440", "\"x\": 360, \"y\": 410");
    let (moved, _) = plan_spatial_with(&spatial(&shifted), None, None, None, &ps).unwrap();
    assert_eq!(moved.status, PlanStatus::Solved);
    assert!(moved.stats.reused, "{}", moved.explanation);
    // A goal elsewhere (not shifted with the start) is not reached by the old moves: the
    // replay fails and the task is planned by search.
    let elsewhere = text.replace("\"x\": 420, \"y\": 440", "\"x\": 60, \"y\": 560");
    let (fresh, _) = plan_spatial_with(&spatial(&elsewhere), None, None, None, &ps).unwrap();
    assert_eq!(fresh.status, PlanStatus::Solved);
    assert!(!fresh.stats.reused);
}

/// The task with start and goal moved together by (dx, dy), over the same layout.
fn moved(task: &hiermap::engine::spatial::SpatialTask, dx: f64, dy: f64) -> hiermap::engine::spatial::SpatialTask {
    let mut v = task.clone();
    v.objects[0].pos += nalgebra::Vector2::new(dx, dy);
    v.goal_point = task.goal_point.map(|g| g + nalgebra::Vector2::new(dx, dy));
    v
}

#[test]
fn a_spatial_precedent_blocked_on_a_moved_task_is_reused_in_part() {
    use hiermap::engine::spatial::precedent;
    use hiermap::engine::spatial::search::Space;
    // The way between the tables grazes one of them once start and goal move 8 to the
    // right: the whole replay fails, the precedent is followed where its steps apply.
    let task = spatial(&fixture("spatial/three_tables.json"));
    let (cold, left) = plan_spatial_with(&task, None, None, None, NO_PRECEDENTS).unwrap();
    assert_eq!(cold.status, PlanStatus::Solved);
    let p = left.expect("a precedent");
    let id = hiermap::engine::experience::precedent_id(&p);
    let v = moved(&task, 8.0, 0.0);
    let space = Space::for_replay(&v).unwrap();
    assert!(
        precedent::replay(&space, &space.start(), &p).is_none(),
        "the test needs a precedent that does not replay whole"
    );
    let (from_scratch, _) = plan_spatial_with(&v, None, None, None, NO_PRECEDENTS).unwrap();
    let (warm, left) = plan_spatial_with(&v, None, None, None, std::slice::from_ref(&p)).unwrap();
    assert_eq!(warm.status, PlanStatus::Solved, "{}", warm.explanation);
    assert!(warm.stats.reused);
    assert_eq!(warm.stats.precedents_used, vec![id.clone()]);
    // Some steps are the precedent's (and say so), some were found around what blocks it.
    let ours = warm
        .steps
        .iter()
        .filter(|s| s.precedent.as_deref() == Some(id.as_str()))
        .count();
    assert!(
        ours > 0 && ours < warm.steps.len(),
        "{ours} of {} steps",
        warm.steps.len()
    );
    assert!(
        warm.steps
            .iter()
            .all(|s| s.precedent.is_none() || s.precedent.as_deref() == Some(&id))
    );
    // The precedent's steps come in its order: a subsequence of its columns.
    let mut cols = p.columns.iter();
    for s in warm.steps.iter().filter(|s| s.precedent.is_some()) {
        assert!(
            cols.any(|c| c.action == s.action),
            "step {} {} is not the precedent's",
            s.index,
            s.action
        );
    }
    // Valid by the independent checker, and no longer than planning from scratch by more
    // than a detour's turns.
    hiermap::engine::validate::spatial::validate_spatial(&v, &warm).unwrap();
    assert!(
        warm.steps.len() <= from_scratch.steps.len() + 2,
        "{} vs {}",
        warm.steps.len(),
        from_scratch.steps.len()
    );
    // A sub-plan is the precedent's only when all its steps are.
    for sp in warm.subplans.iter().filter(|sp| sp.precedent.is_some()) {
        assert!(warm.steps[sp.from - 1..sp.to].iter().all(|s| s.precedent.is_some()));
    }
    // The plan leaves its own precedent, which replays whole on the moved task.
    let again = left.expect("a partly reused plan leaves a precedent");
    let (twice, _) = plan_spatial_with(&v, None, None, None, &[again]).unwrap();
    assert!(twice.stats.reused && twice.steps.iter().all(|s| s.precedent.is_some()));
    assert_eq!(twice.steps.len(), warm.steps.len());
}

#[test]
fn partial_spatial_reuse_is_deterministic_and_claims_only_its_own_steps() {
    let task = spatial(&fixture("spatial/three_tables.json"));
    let (_, left) = plan_spatial_with(&task, None, None, None, NO_PRECEDENTS).unwrap();
    let ps = vec![left.unwrap()];
    let v = moved(&task, 8.0, 0.0);
    let a = plan_spatial_with(&v, None, None, None, &ps).unwrap().0;
    let b = plan_spatial_with(&v, None, None, None, &ps).unwrap().0;
    assert_eq!(story(&a), story(&b));
    let flags = |p: &Plan| p.steps.iter().map(|s| s.precedent.is_some()).collect::<Vec<_>>();
    assert_eq!(flags(&a), flags(&b));
    // Only the start moved: the precedent's last move, onto the goal point, still ends at
    // the goal, so its way is followed in part or not at all; either way the plan is valid
    // and claims the precedent only for steps that are its.
    let mut start_only = task.clone();
    start_only.objects[0].pos.y += 60.0;
    let (other, _) = plan_spatial_with(&start_only, None, None, None, &ps).unwrap();
    assert_eq!(other.status, PlanStatus::Solved);
    hiermap::engine::validate::spatial::validate_spatial(&start_only, &other).unwrap();
    let claimed = other.steps.iter().any(|s| s.precedent.is_some());
    assert_eq!(claimed, other.stats.reused);
    assert_eq!(claimed, !other.stats.precedents_used.is_empty());
}
