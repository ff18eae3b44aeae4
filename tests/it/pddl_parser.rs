//! The PDDL front end: the s-expression reader's positions, the typed converter's model,
//! and the exact line:column of every refusal.

use crate::common::{fixture, load};
use hiermap::engine::pddl::ast::{CostExpr, Effect, Formula, Term};
use hiermap::engine::pddl::sexpr::{SExpr, read_all};
use hiermap::engine::pddl::{PddlError, PddlFile, Pos, parse_domain, parse_problem};

fn pos(line: u32, col: u32) -> Option<Pos> {
    Some(Pos::at(line, col))
}

/// A place in the problem file.
fn ppos(line: u32, col: u32) -> Option<Pos> {
    Some(Pos::at(line, col).in_problem())
}

fn domain_err(rel: &str) -> PddlError {
    match parse_domain(&fixture(rel)) {
        Ok(d) => panic!("{rel} parsed as domain '{}'", d.name),
        Err(e) => e,
    }
}

/// Which error a file is refused with.
#[derive(Debug)]
enum Kind {
    Syntax,
    Invalid,
    Unsupported,
}

/// The error of the domain file `rel`: of the kind `kind`, at line:column `at`, its message
/// saying `says`.
fn domain_refused(rel: &str, kind: Kind, at: (u32, u32), says: &str) -> PddlError {
    let e = domain_err(rel);
    match kind {
        Kind::Syntax => assert!(matches!(e, PddlError::Syntax { .. }), "{rel}: {e:?}"),
        Kind::Invalid => assert!(matches!(e, PddlError::Invalid { .. }), "{rel}: {e:?}"),
        Kind::Unsupported => assert!(matches!(e, PddlError::Unsupported { .. }), "{rel}: {e:?}"),
    }
    assert_eq!(e.pos(), pos(at.0, at.1), "{rel}");
    assert!(e.message().contains(says), "{rel}: {}", e.message());
    e
}

/// The error of the gripper problem file `rel`: at line:column `at` of the problem, its
/// message saying `says`.
fn problem_refused(rel: &str, at: (u32, u32), says: &str) {
    let e = problem_err("gripper/domain.pddl", rel);
    assert_eq!(e.pos(), ppos(at.0, at.1), "{rel}");
    assert!(e.message().contains(says), "{rel}: {}", e.message());
}

fn problem_err(domain: &str, rel: &str) -> PddlError {
    let d = parse_domain(&fixture(domain)).expect("the domain parses");
    match parse_problem(&fixture(rel), &d) {
        Ok(p) => panic!("{rel} parsed as problem '{}'", p.name),
        Err(e) => e,
    }
}

fn inline_domain_err(text: &str) -> PddlError {
    match parse_domain(text) {
        Ok(d) => panic!("parsed as domain '{}'", d.name),
        Err(e) => e,
    }
}

const TINY_DOMAIN: &str = "(define (domain tiny)\n  (:requirements :strips)\n  (:predicates (p) (q ?x))\n  (:action a :parameters (?x) :precondition (p) :effect (q ?x)))\n";

fn inline_problem_err(text: &str) -> PddlError {
    let d = parse_domain(TINY_DOMAIN).expect("tiny domain parses");
    match parse_problem(text, &d) {
        Ok(p) => panic!("parsed as problem '{}'", p.name),
        Err(e) => e,
    }
}

// ---------------------------------------------------------------- the s-expression reader

#[test]
fn reader_positions_are_one_based_and_count_characters() {
    let text = "(a bc\n  (d) ;; comment (ignored\n\teé f)\n";
    let e = read_all(text).unwrap();
    assert_eq!(e.len(), 1);
    let l = e[0].list().unwrap();
    assert_eq!(e[0].pos(), Pos::at(1, 1));
    assert_eq!(l[0], SExpr::Atom("a".into(), Pos::at(1, 2)));
    assert_eq!(l[1], SExpr::Atom("bc".into(), Pos::at(1, 4)));
    assert_eq!(l[2].pos(), Pos::at(2, 3));
    assert_eq!(l[2].head(), Some("d"));
    // A tab is one column; a non-ASCII character is one column.
    assert_eq!(l[3], SExpr::Atom("eé".into(), Pos::at(3, 2)));
    assert_eq!(l[4], SExpr::Atom("f".into(), Pos::at(3, 5)));
    assert_eq!(l.len(), 5, "the comment's '(' is not read");
}

#[test]
fn reader_lower_cases_atoms_and_reads_several_expressions() {
    let e = read_all("(DEFINE Foo)\r\n(Bar)  baz").unwrap();
    assert_eq!(e.len(), 3);
    assert_eq!(e[0].head(), Some("define"));
    assert_eq!(e[0].list().unwrap()[1].atom(), Some("foo"));
    // CRLF: the '\r' is whitespace, the line still advances once.
    assert_eq!(e[1].pos(), Pos::at(2, 1));
    assert_eq!(e[2], SExpr::Atom("baz".into(), Pos::at(2, 8)));
    assert!(read_all("").unwrap().is_empty());
    assert!(read_all("; only a comment").unwrap().is_empty());
    assert_eq!(read_all("()").unwrap()[0], SExpr::List(vec![], Pos::at(1, 1)));
}

#[test]
fn reader_atoms_end_at_parentheses_and_comments() {
    let e = read_all("(a(b)c;x\nd)").unwrap();
    let l = e[0].list().unwrap();
    assert_eq!(l.len(), 4);
    assert_eq!(l[0].atom(), Some("a"));
    assert_eq!(l[1].pos(), Pos::at(1, 3));
    assert_eq!(l[2], SExpr::Atom("c".into(), Pos::at(1, 6)));
    assert_eq!(l[3], SExpr::Atom("d".into(), Pos::at(2, 1)));
}

#[test]
fn a_question_mark_always_starts_a_variable() {
    // As VAL and Fast Downward read it: `(aircraft?a)` is `(aircraft ?a)`.
    let e = read_all("(aircraft?a ?b?c)").unwrap();
    let l = e[0].list().unwrap();
    let atoms: Vec<&str> = l.iter().filter_map(SExpr::atom).collect();
    assert_eq!(atoms, ["aircraft", "?a", "?b", "?c"]);
    assert_eq!(l[1], SExpr::Atom("?a".into(), Pos::at(1, 10)));
    assert_eq!(l[3], SExpr::Atom("?c".into(), Pos::at(1, 15)));
    let d = parse_domain(
        "(define (domain air) (:requirements :typing) (:types plane)
           (:predicates (aircraft ?a - plane) (up ?a - plane))
           (:action fly :parameters (?a - plane) :precondition (aircraft?a) :effect (up?a)))",
    )
    .unwrap();
    assert_eq!(d.actions[0].name, "fly");
}

#[test]
fn reader_reports_the_innermost_unclosed_parenthesis() {
    let err = read_all("(a\n  (b (c)\n").unwrap_err();
    assert!(matches!(err, PddlError::Syntax { .. }), "{err:?}");
    assert_eq!(err.pos(), pos(2, 3));
    let err = read_all("(a) (b))").unwrap_err();
    assert_eq!(err.pos(), pos(1, 8));
    assert!(err.message().contains("')'"), "{}", err.message());
}

// ---------------------------------------------------------------- domains

#[test]
fn typed_gripper_domain_is_read_completely() {
    let d = parse_domain(&fixture("gripper/domain.pddl")).unwrap();
    assert_eq!(d.name, "gripper-typed");
    assert_eq!(d.requirements, vec![":strips", ":typing"]);
    let types: Vec<(&str, Vec<String>)> = d.types.iter().map(|t| (t.name.as_str(), t.parents.clone())).collect();
    assert_eq!(
        types,
        vec![
            ("room", vec!["object".to_string()]),
            ("ball", vec!["object".to_string()]),
            ("gripper", vec!["object".to_string()])
        ]
    );
    let preds: Vec<(&str, usize)> = d.predicates.iter().map(|p| (p.name.as_str(), p.params.len())).collect();
    assert_eq!(
        preds,
        vec![("at-robby", 1), ("at", 2), ("free", 1), ("carry", 2), ("door", 2)]
    );
    let door = &d.predicates[4];
    assert_eq!(door.params[0].name, "?from");
    assert_eq!(door.params[1].ty, vec!["room"]);
    assert_eq!(door.pos, Pos::at(9, 16));
    assert_eq!(d.actions.len(), 3);
    let mv = &d.actions[0];
    assert_eq!(mv.name, "move");
    assert_eq!(mv.pos, Pos::at(10, 3));
    assert_eq!(mv.agent_param, None);
    let params: Vec<(&str, &str)> = mv.params.iter().map(|p| (p.name.as_str(), p.ty[0].as_str())).collect();
    assert_eq!(params, vec![("?from", "room"), ("?to", "room")]);
    let Formula::And(conds) = &mv.precondition else {
        panic!("{:?}", mv.precondition)
    };
    assert_eq!(conds.len(), 2);
    let Formula::Atom(a) = &conds[1] else { panic!() };
    assert_eq!(a.pred, "door");
    assert_eq!(a.args, vec![Term::Var("?from".into()), Term::Var("?to".into())]);
    assert_eq!(a.pos, Pos::at(12, 41));
    let Effect::And(effs) = &mv.effect else { panic!() };
    assert!(matches!(&effs[0], Effect::Add(a) if a.pred == "at-robby" && a.args == vec![Term::Var("?to".into())]));
    assert!(matches!(&effs[1], Effect::Del(a) if a.pred == "at-robby" && a.args == vec![Term::Var("?from".into())]));
    assert!(!d.is_multi_agent());
}

#[test]
fn workshop_domain_reads_adl_constructs() {
    let d = parse_domain(&fixture("workshop/domain.pddl")).unwrap();
    assert_eq!(d.requirements.len(), 8);
    // Type hierarchy: tool and part are items, item is an object.
    assert!(d.is_subtype("tool", "item"));
    assert!(d.is_subtype("part", "item"));
    assert!(d.is_subtype("part", "object"));
    assert!(!d.is_subtype("item", "part"));
    assert!(!d.is_subtype("robot", "item"));
    assert!(d.fits(&vec!["part".into()], &vec!["robot".into(), "item".into()]));
    assert!(!d.fits(&vec!["station".into()], &vec!["robot".into(), "item".into()]));
    // Constants with their types.
    let consts: Vec<(&str, &str)> = d
        .constants
        .iter()
        .map(|c| (c.name.as_str(), c.ty[0].as_str()))
        .collect();
    assert_eq!(consts, vec![("hammer", "tool"), ("bench", "station")]);
    // Either types in predicates and parameters.
    assert_eq!(d.predicates[0].params[0].ty, vec!["item", "robot"]);
    let pick = d.actions.iter().find(|a| a.name == "pick").unwrap();
    assert_eq!(pick.params[1].ty, vec!["part", "tool"]);

    // move: (not (= ?a ?b)).
    let mv = &d.actions[0];
    let Formula::And(c) = &mv.precondition else { panic!() };
    assert!(
        matches!(&c[1], Formula::Not(inner) if matches!(**inner, Formula::Eq(Term::Var(ref x), Term::Var(ref y), _) if x == "?a" && y == "?b"))
    );

    // repair: a constant in an atom and an existential.
    let repair = d.actions.iter().find(|a| a.name == "repair").unwrap();
    let Formula::And(c) = &repair.precondition else {
        panic!()
    };
    assert!(matches!(&c[1], Formula::Atom(a) if a.args == vec![Term::Var("?r".into()), Term::Const("hammer".into())]));
    let Formula::Exists(vars, body) = &c[2] else {
        panic!("{:?}", c[2])
    };
    assert_eq!(vars.len(), 1);
    assert_eq!(
        (vars[0].name.as_str(), vars[0].ty.clone()),
        ("?s", vec!["station".to_string()])
    );
    assert!(matches!(**body, Formula::And(ref xs) if xs.len() == 2));

    // paint: or and imply.
    let paint = d.actions.iter().find(|a| a.name == "paint").unwrap();
    let Formula::And(c) = &paint.precondition else { panic!() };
    assert!(matches!(&c[4], Formula::Or(xs) if xs.len() == 2));
    assert!(
        matches!(&c[5], Formula::Imply(a, b) if matches!(**a, Formula::Atom(ref x) if x.pred == "fragile") && matches!(**b, Formula::Atom(ref y) if y.pred == "lit"))
    );
    assert!(matches!(&paint.effect, Effect::Add(a) if a.pred == "painted"));

    // switch-on: forall / when effect.
    let sw = d.actions.iter().find(|a| a.name == "switch-on").unwrap();
    let Effect::And(e) = &sw.effect else { panic!() };
    let Effect::Forall(vars, inner) = &e[1] else {
        panic!("{:?}", e[1])
    };
    assert_eq!(vars[0].name, "?t");
    let Effect::When(cond, eff) = &**inner else { panic!() };
    assert!(matches!(cond, Formula::And(xs) if xs.len() == 2));
    assert!(matches!(&**eff, Effect::Del(a) if a.pred == "lit" && a.args == vec![Term::Var("?t".into())]));

    // cleanup: a universal precondition over parts.
    let cl = d.actions.iter().find(|a| a.name == "cleanup").unwrap();
    let Formula::And(c) = &cl.precondition else { panic!() };
    assert!(
        matches!(&c[2], Formula::Forall(vs, body) if vs[0].ty == vec!["part"] && matches!(**body, Formula::Imply(..)))
    );
}

#[test]
fn names_are_case_insensitive() {
    let text = fixture("gripper/domain.pddl").to_uppercase();
    let d = parse_domain(&text).unwrap();
    assert_eq!(d.name, "gripper-typed");
    assert_eq!(d.actions[1].name, "pick");
    assert_eq!(d.actions[1].params[0].name, "?b");
    let p = parse_problem(&fixture("gripper/p01.pddl").to_uppercase(), &d).unwrap();
    assert_eq!(p.domain, "gripper-typed");
    assert_eq!(p.objects[0].name, "rooma");
}

#[test]
fn ma_pddl_agent_parameter_comes_first_and_private_blocks_are_read() {
    let (d, p) = load("ma-logistics/domain.pddl", "ma-logistics/p01.pddl");
    assert!(d.is_multi_agent());
    let drive = &d.actions[0];
    assert_eq!(drive.agent_param, Some(0));
    let params: Vec<(&str, &str)> = drive
        .params
        .iter()
        .map(|x| (x.name.as_str(), x.ty[0].as_str()))
        .collect();
    assert_eq!(params, vec![("?t", "truck"), ("?a", "location"), ("?b", "location")]);
    // The private predicate is declared like any other.
    let road = d
        .predicates
        .iter()
        .find(|x| x.name == "road")
        .expect("private predicate road");
    assert_eq!(road.params.len(), 3);
    assert_eq!(d.predicates.len(), 3);
    // Objects: private packages know their owner.
    let owner = |n: &str| {
        p.objects
            .iter()
            .find(|o| o.name == n)
            .map(|o| (o.ty.clone(), o.private_to.clone()))
    };
    assert_eq!(owner("p1"), Some((vec!["package".to_string()], Some("t1".to_string()))));
    assert_eq!(owner("p2"), Some((vec!["package".to_string()], Some("t2".to_string()))));
    assert_eq!(owner("t1"), Some((vec!["truck".to_string()], None)));
    assert_eq!(owner("l2"), Some((vec!["location".to_string()], None)));
    assert_eq!(p.objects.len(), 7);
}

#[test]
fn agent_keyword_also_accepts_a_parenthesised_variable() {
    let text = "(define (domain ag)\n (:requirements :typing :multi-agent)\n (:types robot)\n (:predicates (done ?r - robot))\n (:action work :agent (?r - robot) :parameters () :precondition () :effect (done ?r)))";
    let d = parse_domain(text).unwrap();
    assert_eq!(d.actions[0].agent_param, Some(0));
    assert_eq!(d.actions[0].params.len(), 1);
    assert_eq!(d.actions[0].precondition, Formula::True);
    let err = inline_domain_err(
        "(define (domain ag)\n (:types robot)\n (:predicates (done ?r - robot))\n (:action work :agent (?r ?s - robot) :parameters () :effect (done ?r)))",
    );
    assert!(matches!(err, PddlError::Syntax { .. }));
    assert_eq!(err.pos(), pos(4, 23));
}

#[test]
fn prototype_capability_constraints_are_read_from_the_problem() {
    let (d, p) = load("blocks-ma/domain.pddl", "blocks-ma/p01.pddl");
    assert!(d.is_multi_agent());
    assert!(d.actions.iter().all(|a| a.agent_param.is_none()));
    assert_eq!(p.capabilities.len(), 2);
    let c = &p.capabilities[0];
    assert_eq!(c.pred, "holding");
    assert_eq!(c.agent, "a1");
    assert_eq!(c.agent_pos, 0);
    assert_eq!(c.args, vec![Term::Const("a1".into()), Term::Var("?x".into())]);
    assert_eq!(c.vars.len(), 1);
    assert_eq!(
        (c.vars[0].name.as_str(), c.vars[0].ty.clone()),
        ("?x", vec!["block".to_string()])
    );
    assert!(
        matches!(&c.cond, Formula::Atom(a) if a.pred == "blocktype" && a.args == vec![Term::Const("big".into()), Term::Var("?x".into())])
    );
    assert_eq!(c.pos, Pos::at(14, 5).in_problem());
    assert_eq!(p.capabilities[1].agent, "a2");
    assert_eq!(p.init.len(), 14);
    let Formula::And(g) = &p.goal else { panic!() };
    assert_eq!(g.len(), 3);
}

#[test]
fn other_pddl3_constraints_are_refused() {
    let d = parse_domain(&fixture("blocks-ma/domain.pddl")).unwrap();
    let text = "(define (problem x) (:domain blocks-ma)\n (:objects a - block)\n (:init)\n (:goal (ontable a))\n (:constraints (sometime (ontable a))))";
    let err = parse_problem(text, &d).unwrap_err();
    assert!(matches!(err, PddlError::Unsupported { .. }), "{err:?}");
    assert_eq!(err.pos(), ppos(5, 16));
    let text = "(define (problem x) (:domain blocks-ma)\n (:objects a - block a1 - agent)\n (:init)\n (:goal (ontable a))\n (:constraints (always (ontable a))))";
    let err = parse_problem(text, &d).unwrap_err();
    assert!(matches!(err, PddlError::Unsupported { .. }), "{err:?}");
    assert_eq!(err.pos(), ppos(5, 16));
}

#[test]
fn problem_sections_are_read() {
    let (_, p) = load("gripper/domain.pddl", "gripper/p01.pddl");
    assert_eq!(p.name, "gripper-two");
    assert_eq!(p.domain, "gripper-typed");
    let objs: Vec<(&str, &str)> = p.objects.iter().map(|o| (o.name.as_str(), o.ty[0].as_str())).collect();
    assert_eq!(
        objs,
        vec![
            ("rooma", "room"),
            ("roomb", "room"),
            ("cellar", "room"),
            ("ball1", "ball"),
            ("ball2", "ball"),
            ("left", "gripper"),
            ("right", "gripper")
        ]
    );
    assert_eq!(p.init.len(), 7);
    assert_eq!(p.init[0].pred, "at-robby");
    assert_eq!(p.init[0].args, vec!["rooma"]);
    assert_eq!(p.init[0].pos, Pos::at(7, 10).in_problem());
    let Formula::And(g) = &p.goal else { panic!() };
    assert!(
        matches!(&g[1], Formula::Atom(a) if a.args == vec![Term::Const("ball2".into()), Term::Const("roomb".into())])
    );
    assert!(p.capabilities.is_empty());
}

#[test]
fn action_costs_are_read() {
    let dt = "(define (domain costly)\n (:requirements :strips :action-costs)\n (:predicates (p) (q))\n (:functions (total-cost) - number)\n (:action a :parameters () :precondition (p) :effect (and (q) (increase (total-cost) 1))))";
    let d = parse_domain(dt).unwrap();
    assert_eq!(
        d.actions[0].effect,
        Effect::And(vec![
            Effect::Add(hiermap::engine::pddl::ast::Atom {
                pred: "q".into(),
                args: vec![],
                pos: Pos::at(5, 59)
            }),
            Effect::Cost(CostExpr::Number(1, Pos::at(5, 86)))
        ])
    );
    assert!(d.functions.is_empty(), "total-cost is not a cost table");
    let pt = "(define (problem c) (:domain costly) (:init (p) (= (total-cost) 0) (not (q))) (:goal (q)) (:metric minimize (total-cost)))";
    let p = parse_problem(pt, &d).unwrap();
    assert_eq!(p.init.len(), 1, "(= (total-cost) 0) and negative facts add nothing");
    assert!(p.minimize_cost);
}

/// A cost function over a parameter pair, and a step of a fixed cost.
const ROADS: &str = "costs/roads.pddl";

#[test]
fn cost_functions_and_their_values_are_read() {
    let d = parse_domain(&fixture(ROADS)).unwrap();
    assert_eq!(d.functions.len(), 1);
    assert_eq!(d.functions[0].name, "length");
    assert_eq!(d.functions[0].params.len(), 2);
    let Effect::And(es) = &d.actions[0].effect else {
        panic!()
    };
    assert!(matches!(&es[2], Effect::Cost(CostExpr::Function { name, args, .. })
            if name == "length" && args == &vec![Term::Var("?a".into()), Term::Var("?b".into())]));
    let pt = "(define (problem r) (:domain roads) (:objects x y z - place)
      (:init (at x) (road x y) (road y z) (= (length x y) 7) (= (LENGTH y z) 3) (= (total-cost) 0))
      (:goal (at z)) (:metric minimize (total-cost)))";
    let p = parse_problem(pt, &d).unwrap();
    let values: Vec<(&str, Vec<&str>, u64)> = p
        .function_values
        .iter()
        .map(|v| (v.name.as_str(), v.args.iter().map(String::as_str).collect(), v.value))
        .collect();
    assert_eq!(values, [("length", vec!["x", "y"], 7), ("length", vec!["y", "z"], 3)]);
}

#[test]
fn faults_in_action_costs_are_refused_at_their_place() {
    let domain = |effect: &str| fixture(ROADS).replace("(increase (total-cost) (length ?a ?b))", effect);
    let e = inline_domain_err(&domain("(increase (total-cost) (width ?a ?b))"));
    assert!(e.message().contains("unknown function 'width'"), "{}", e.message());
    assert_eq!(e.pos(), pos(7, 63));
    let e = inline_domain_err(&domain("(increase (total-cost) (length ?a))"));
    assert!(e.message().contains("takes 2 argument(s), found 1"), "{}", e.message());
    let e = inline_domain_err(&domain("(increase (total-cost) 2.5)"));
    assert!(e.message().contains("non-negative integer"), "{}", e.message());
    let e = inline_domain_err(&domain("(increase (total-cost) -1)"));
    assert!(e.message().contains("non-negative integer"), "{}", e.message());
    let e = inline_domain_err(&domain("(when (at ?b) (increase (total-cost) 1))"));
    assert!(e.message().contains("under forall or when"), "{}", e.message());
    let e = inline_domain_err(&domain("(increase (total-cost) (+ (length ?a ?b) 1))"));
    assert!(e.message().contains("cost arithmetic"), "{}", e.message());
    let e = inline_domain_err(&domain("(decrease (total-cost) 1)"));
    assert!(e.message().contains("numeric effect (decrease"), "{}", e.message());
    let e =
        inline_domain_err(&fixture(ROADS).replace("(length ?a ?b - place) - number", "(length ?a ?b - place) - place"));
    assert!(e.message().contains("object fluents"), "{}", e.message());

    let d = parse_domain(&fixture(ROADS)).unwrap();
    let problem = |init: &str, metric: &str| {
        format!(
            "(define (problem r) (:domain roads) (:objects x y - place) (:init (at x) (road x y) {init}) (:goal (at y)) {metric})"
        )
    };
    let err = |text: String| parse_problem(&text, &d).unwrap_err();
    let e = err(problem("(= (length x y) 1) (= (length x y) 2)", ""));
    assert!(e.message().contains("given a value twice"), "{}", e.message());
    let e = err(problem("(= (width x y) 1)", ""));
    assert!(e.message().contains("unknown function 'width'"), "{}", e.message());
    let e = err(problem("(= (length x w) 1)", ""));
    assert!(e.message().contains("unknown object 'w'"), "{}", e.message());
    let e = err(problem("(= (length x y) 1.5)", ""));
    assert!(e.message().contains("non-negative integer"), "{}", e.message());
    let e = err(problem("", "(:metric maximize (total-cost))"));
    assert!(e.message().contains("metric other than"), "{}", e.message());
}

// ---------------------------------------------------------------- refusals of the fixture files

#[test]
fn unbalanced_parentheses_point_at_the_unclosed_list() {
    let e = domain_refused("bad/unbalanced.pddl", Kind::Syntax, (6, 19), "never closed");
    assert!(e.to_string().starts_with("6:19: syntax error:"), "{e}");
}

#[test]
fn an_extra_closing_parenthesis_is_named() {
    domain_refused("bad/extra-paren.pddl", Kind::Syntax, (3, 65), "");
}

#[test]
fn unknown_predicate_names_its_atom() {
    let e = domain_refused(
        "bad/unknown-predicate.pddl",
        Kind::Invalid,
        (6, 28),
        "unknown predicate 'r'",
    );
    assert!(e.message().contains("in a"), "the action is named: {}", e.message());
    assert_eq!(e.to_string(), format!("6:28: {}", e.message()));
}

#[test]
fn wrong_arity_names_its_atom() {
    domain_refused(
        "bad/wrong-arity.pddl",
        Kind::Invalid,
        (8, 13),
        "'on' takes 2 argument(s), found 1",
    );
}

#[test]
fn durative_actions_are_refused_where_they_start() {
    let e = domain_refused("bad/durative.pddl", Kind::Unsupported, (4, 3), "durative");
    assert!(e.to_string().starts_with("4:3: unsupported:"), "{e}");
}

#[test]
fn numeric_fluents_requirement_is_refused_at_its_name() {
    domain_refused(
        "bad/numeric-fluents.pddl",
        Kind::Unsupported,
        (3, 18),
        ":numeric-fluents",
    );
}

#[test]
fn unknown_requirement_is_refused_at_its_name() {
    domain_refused(
        "bad/unknown-requirement.pddl",
        Kind::Unsupported,
        (3, 26),
        "unknown requirement :teleportation",
    );
}

#[test]
fn unbound_variable_names_its_atom() {
    domain_refused(
        "bad/unbound-variable.pddl",
        Kind::Invalid,
        (9, 23),
        "unbound variable '?y'",
    );
}

#[test]
fn problem_with_an_unknown_object_in_init() {
    problem_refused("bad/problem-unknown-object.pddl", (5, 10), "unknown object 'ball9'");
}

#[test]
fn problem_for_another_domain() {
    let e = problem_err("gripper/domain.pddl", "bad/problem-wrong-domain.pddl");
    assert_eq!(e.pos(), ppos(2, 12));
    assert!(
        e.message().contains("'logistics'") && e.message().contains("'gripper-typed'"),
        "{}",
        e.message()
    );
}

#[test]
fn problem_with_an_undeclared_type() {
    problem_refused("bad/problem-undeclared-type.pddl", (3, 26), "'sphere'");
}

#[test]
fn problem_without_a_goal() {
    problem_refused("bad/problem-no-goal.pddl", (2, 1), "no (:goal");
}

#[test]
fn problem_goal_with_an_unknown_predicate() {
    problem_refused(
        "bad/problem-unknown-goal-predicate.pddl",
        (6, 15),
        "unknown predicate 'at-ball'",
    );
}

// ---------------------------------------------------------------- refusals written inline

#[test]
fn every_refused_requirement_is_refused() {
    for req in [
        ":durative-actions",
        ":duration-inequalities",
        ":continuous-effects",
        ":numeric-fluents",
        ":fluents",
        ":object-fluents",
        ":timed-initial-literals",
        ":preferences",
    ] {
        let e = inline_domain_err(&format!("(define (domain r)\n (:requirements {req}))"));
        assert!(matches!(e, PddlError::Unsupported { .. }), "{req}: {e:?}");
        assert_eq!(e.pos(), pos(2, 17), "{req}");
        assert!(e.message().contains(req), "{req}: {}", e.message());
    }
}

#[test]
fn every_supported_requirement_is_accepted() {
    let all = ":strips :typing :negative-preconditions :equality :disjunctive-preconditions :existential-preconditions :universal-preconditions :quantified-preconditions :conditional-effects :adl :action-costs :multi-agent :unfactored-privacy :factored-privacy :constraints :derived-predicates";
    let d = parse_domain(&format!("(define (domain r) (:requirements {all}) (:predicates (p)))")).unwrap();
    assert_eq!(d.requirements.len(), 16);
    // Requirements are case-insensitive like everything else.
    assert!(parse_domain("(define (domain r) (:requirements :STRIPS :Typing))").is_ok());
}

#[test]
fn numeric_conditions_and_effects_are_refused() {
    let cases = [
        (
            "(define (domain n)\n (:predicates (p))\n (:action a :parameters () :precondition (> (fuel) 3) :effect (p)))",
            (3, 42),
        ),
        (
            "(define (domain n)\n (:predicates (p))\n (:action a :parameters () :precondition (= (fuel) 3) :effect (p)))",
            (3, 42),
        ),
        (
            "(define (domain n)\n (:predicates (p))\n (:action a :parameters () :precondition (p) :effect (decrease (fuel) 1)))",
            (3, 54),
        ),
        (
            "(define (domain n)\n (:predicates (p))\n (:action a :parameters () :precondition (p) :effect (increase (fuel) 1)))",
            (3, 54),
        ),
    ];
    for (text, (l, c)) in cases {
        let e = inline_domain_err(text);
        assert!(matches!(e, PddlError::Unsupported { .. }), "{text}: {e:?}");
        assert_eq!(e.pos(), pos(l, c), "{text}");
        assert!(e.message().contains("numeric"), "{}", e.message());
    }
}

#[test]
fn temporal_constructs_are_refused() {
    let cases = [
        (
            "(define (domain t)\n (:predicates (p))\n (:action a :parameters () :precondition (at start (p)) :effect (p)))",
            (3, 42),
            "durative",
        ),
        (
            "(define (domain t)\n (:predicates (p))\n (:action a :parameters () :precondition (p) :effect (at end (p))))",
            (3, 54),
            "durative",
        ),
        (
            "(define (domain t)\n (:predicates (p))\n (:constraints (always (p))))",
            (3, 2),
            "constraints",
        ),
        (
            "(define (domain t)\n (:predicates (p))\n (:action a :parameters () :precondition (always (p)) :effect (p)))",
            (3, 42),
            "always",
        ),
    ];
    for (text, (l, c), word) in cases {
        let e = inline_domain_err(text);
        assert!(matches!(e, PddlError::Unsupported { .. }), "{text}: {e:?}");
        assert_eq!(e.pos(), pos(l, c), "{text}");
        assert!(e.message().contains(word), "{}", e.message());
    }
}

#[test]
fn structural_syntax_errors_name_the_place() {
    let cases = [
        ("", (1, 1)),
        ("(define (domain a))\n(define (domain b))", (2, 1)),
        ("(define (problem a))", (1, 9)),
        ("(foo (domain a))", (1, 1)),
        ("(define (domain a)\n  (:bogus x))", (2, 3)),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters () :when (p)))",
            (3, 29),
        ),
        ("(define (domain a)\n  (:types - t))", (2, 11)),
        ("(define (domain a)\n  (:predicates (p x)))", (2, 19)),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters (x) :effect (p)))",
            (3, 27),
        ),
        ("(define (domain a)\n  (:constants ?c))", (2, 15)),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters () :precondition (not (p) (p)) :effect (p)))",
            (3, 43),
        ),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters () :precondition (p) :effect (not)))",
            (3, 55),
        ),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters () :precondition (p) :effect (when (p))))",
            (3, 55),
        ),
        (
            "(define (domain a)\n  (:predicates (p))\n  (:action a :parameters () :precondition (p) :effect))",
            (3, 47),
        ),
        ("(define (domain a)\n  (:types t - (oneof a b)))", (2, 15)),
    ];
    for (text, (l, c)) in cases {
        let e = inline_domain_err(text);
        assert!(matches!(e, PddlError::Syntax { .. }), "{text:?}: {e:?}");
        assert_eq!(e.pos(), pos(l, c), "{text:?}: {e}");
    }
}

#[test]
fn unknown_constant_in_an_action_is_invalid() {
    let e = inline_domain_err(
        "(define (domain a)\n  (:predicates (p ?x))\n  (:action a :parameters () :precondition (p nowhere) :effect (p nowhere)))",
    );
    assert!(matches!(e, PddlError::Invalid { .. }), "{e:?}");
    assert_eq!(e.pos(), pos(3, 43));
    assert!(e.message().contains("unknown constant 'nowhere'"), "{}", e.message());
}

#[test]
fn variables_bound_by_quantifiers_are_in_scope_only_inside() {
    // Inside forall the variable is bound.
    let ok = "(define (domain q)\n (:predicates (p ?x) (r))\n (:action a :parameters () :precondition (forall (?x) (p ?x)) :effect (forall (?y) (when (p ?y) (not (p ?y))))))";
    assert!(parse_domain(ok).is_ok());
    // After it, not.
    let bad = "(define (domain q)\n (:predicates (p ?x) (r))\n (:action a :parameters () :precondition (and (exists (?x) (p ?x)) (p ?x)) :effect (r)))";
    let e = inline_domain_err(bad);
    assert_eq!(e.pos(), pos(3, 68));
    assert!(e.message().contains("unbound variable '?x'"), "{}", e.message());
    // An unbound variable in an equality is named too.
    let bad = "(define (domain q)\n (:predicates (p ?x))\n (:action a :parameters (?x) :precondition (= ?x ?z) :effect (p ?x)))";
    let e = inline_domain_err(bad);
    assert_eq!(e.pos(), pos(3, 44));
    assert!(e.message().contains("'?z'"), "{}", e.message());
}

#[test]
fn problem_level_refusals_name_the_place() {
    let cases: [(&str, (u32, u32), &str); 8] = [
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (q o o))\n (:goal (p)))",
            (3, 9),
            "'q' takes 1 argument(s), found 2",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (zz o))\n (:goal (p)))",
            (3, 9),
            "unknown predicate 'zz' in :init",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (p))\n (:goal (q nobody)))",
            (4, 9),
            "unknown object 'nobody' in the goal",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (p))\n (:goal (q)))",
            (4, 9),
            "'q' takes 1 argument(s), found 0",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (at 10 (p)))\n (:goal (p)))",
            (3, 9),
            "timed initial literals",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (= (fuel) 3))\n (:goal (p)))",
            (3, 9),
            "unknown function 'fuel'",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (= (fuel) (fuel)))\n (:goal (p)))",
            (3, 9),
            "numeric",
        ),
        (
            "(define (problem x) (:domain tiny)\n (:objects o)\n (:init (p))\n (:goal (p))\n (:extra))",
            (5, 2),
            "unknown problem section",
        ),
    ];
    for (text, (l, c), msg) in cases {
        let e = inline_problem_err(text);
        assert_eq!(e.pos(), ppos(l, c), "{text}: {e}");
        assert!(e.message().contains(msg), "{text}: {}", e.message());
    }
}

#[test]
fn problem_goal_may_quantify_over_objects() {
    let d = parse_domain(TINY_DOMAIN).unwrap();
    let p = parse_problem(
        "(define (problem x) (:domain tiny) (:objects o1 o2) (:init (p)) (:goal (forall (?o) (q ?o))))",
        &d,
    )
    .unwrap();
    assert!(matches!(p.goal, Formula::Forall(ref v, _) if v.len() == 1));
    let e = parse_problem(
        "(define (problem x) (:domain tiny) (:objects o1 o2) (:init (p)) (:goal (q ?o)))",
        &d,
    )
    .unwrap_err();
    assert!(e.message().contains("unbound variable '?o'"), "{}", e.message());
}

// ---------------------------------------------------------------- derived predicates

const DERIVED_DOMAIN: &str = "(define (domain lights) (:requirements :adl :derived-predicates)
  (:types node)
  (:predicates (wire ?a ?b - node) (on ?a - node) (source ?a - node) (powered ?a - node) (dark ?a - node))
  (:derived (dark ?x - node) (not (powered ?x)))
  (:derived (powered ?x) (and (source ?x) (on ?x)))
  (:derived (powered ?x - node) (exists (?y - node) (and (powered ?y) (wire ?y ?x) (on ?x))))
  (:action flip :parameters (?x - node) :precondition (not (on ?x)) :effect (on ?x)))";

#[test]
fn derived_predicates_are_read_typed_and_ordered_by_stratum() {
    let d = parse_domain(DERIVED_DOMAIN).unwrap();
    assert_eq!(d.axioms.len(), 3);
    // `dark` reads `powered` negated: a stratum above it, listed after both rules of it.
    let order: Vec<(&str, u32)> = d.axioms.iter().map(|a| (a.pred.as_str(), a.stratum)).collect();
    assert_eq!(order, [("powered", 0), ("powered", 0), ("dark", 1)]);
    // A head without types takes the declared ones.
    assert_eq!(d.axioms[0].params[0].ty, ["node"]);
    assert!(d.is_derived("powered") && !d.is_derived("on"));
}

#[test]
fn derived_predicate_faults_name_their_place() {
    let cases = [
        // A cycle through a negation has no meaning.
        (
            "(define (domain c) (:predicates (p) (q))\n (:derived (p) (not (q)))\n (:derived (q) (and (p)))\n (:action a :parameters () :precondition (and) :effect (and)))",
            "not stratified",
        ),
        // An effect may not change a derived predicate.
        (
            "(define (domain c) (:predicates (p) (q))\n (:derived (p) (q))\n (:action a :parameters () :precondition (q) :effect (p)))",
            "derived predicate",
        ),
        // The head must be declared, with its arity.
        (
            "(define (domain c) (:predicates (q))\n (:derived (p) (q)))",
            "not declared",
        ),
        (
            "(define (domain c) (:predicates (p ?x) (q))\n (:derived (p) (q)))",
            "takes 1 argument",
        ),
        // The body's variables are the head's (or quantified).
        (
            "(define (domain c) (:predicates (p ?x) (q ?x))\n (:derived (p ?x) (q ?y)))",
            "unbound variable '?y'",
        ),
    ];
    for (text, word) in cases {
        let e = inline_domain_err(text);
        assert!(e.message().contains(word), "{text}: {e}");
        let p = e.pos().unwrap();
        assert!(p.line >= 2, "{text}: {e}");
    }
    // A cycle through negation is refused at the negated atom's place.
    let e = inline_domain_err(cases[0].0);
    assert_eq!(e.pos(), pos(2, 21), "{e}");
}

#[test]
fn a_derived_predicate_in_init_is_refused_in_the_problem_file() {
    let d = parse_domain(DERIVED_DOMAIN).unwrap();
    let text = "(define (problem p) (:domain lights) (:objects a - node)\n (:init (source a) (powered a))\n (:goal (powered a)))";
    let e = parse_problem(text, &d).unwrap_err();
    assert!(e.message().contains("derived predicate"), "{e}");
    assert_eq!(e.pos(), Some(Pos::at(2, 20).in_problem()), "{e}");
    assert_eq!(e.file(), Some(PddlFile::Problem));
}
