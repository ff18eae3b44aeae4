//! Differential test of "unsolvable": random small STRIPS tasks (2–4 predicates and actions,
//! 3–6 objects, typed, some negative preconditions) whose names are drawn from one small pool,
//! so that predicates, actions, types, objects and the domain share names and differ in case.
//! Some tasks have derived predicates: one whose rules may be recursive and read other facts
//! negated, and a second, a stratum above, that reads the first negated; the search below
//! recomputes them after every step by its own fixpoint.
//! A blind breadth-first search written here decides each task; hiermap's answer must agree:
//! never `unsolvable` for a task this search solves, and every plan it returns must reach the
//! goal step by step in this test's own model of the task.
//!
//! `HIERMAP_DIFF_CASES` (default 400) and `HIERMAP_DIFF_SEED` run more or other tasks.

use hiermap::engine::pddl::{parse_domain, parse_problem};
use hiermap::engine::plan::PlanStatus;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl};
use std::collections::{HashMap, HashSet, VecDeque};
use std::time::Duration;

/// Names every kind draws from: collisions across kinds are the point.
const POOL: [&str; 10] = ["next", "at", "up", "cell", "free", "on", "move", "left", "thing", "a"];

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        // xorshift64*
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn chance(&mut self, percent: u64) -> bool {
        self.next() % 100 < percent
    }
    /// `k` distinct names from the pool (and `extra` beyond it when the pool is short).
    fn names(&mut self, k: usize, extra: &str) -> Vec<String> {
        let mut pool: Vec<String> = POOL.iter().map(|s| s.to_string()).collect();
        pool.extend((1..=6).map(|i| format!("{extra}{i}")));
        let mut out = vec![];
        while out.len() < k {
            let n = pool.swap_remove(self.below(pool.len()));
            out.push(n);
        }
        out
    }
    /// `name` as written: PDDL is case-insensitive, so some places shout.
    fn cased(&mut self, name: &str) -> String {
        if self.chance(20) {
            name.to_ascii_uppercase()
        } else {
            name.to_string()
        }
    }
}

#[derive(Clone, Debug)]
struct Atom {
    pred: usize,
    /// Indices of action parameters (in a schema) or of objects (ground).
    args: Vec<usize>,
}

struct Schema {
    name: String,
    params: Vec<usize>,
    pre: Vec<Atom>,
    pre_neg: Vec<Atom>,
    add: Vec<Atom>,
    del: Vec<Atom>,
}

/// A derived predicate's rule: `head` over the first variables, `vars` their types (the
/// head's, then existentials), the body's atoms indexing `vars`.
struct Rule {
    head: usize,
    vars: Vec<usize>,
    pos: Vec<Atom>,
    neg: Vec<Atom>,
    stratum: usize,
}

struct Task {
    /// Derived predicates (never in an effect or in the start) and their rules.
    derived: Vec<usize>,
    rules: Vec<Rule>,
    domain_name: String,
    /// Types; 0 is `object`.
    types: Vec<String>,
    preds: Vec<(String, Vec<usize>)>,
    schemas: Vec<Schema>,
    objects: Vec<(String, usize)>,
    init: Vec<Atom>,
    goal: Vec<Atom>,
    negative: bool,
}

fn fits(slot: usize, ty: usize) -> bool {
    slot == 0 || slot == ty
}

/// Gives each of `names`, `percent` of the time, a name of `from` it does not hold yet.
fn steal(rng: &mut Rng, names: &mut [String], from: &[String], percent: u64) {
    for i in 0..names.len() {
        if rng.chance(percent) {
            let free: Vec<&String> = from.iter().filter(|n| !names.contains(n)).collect();
            if !free.is_empty() {
                names[i] = free[rng.below(free.len())].clone();
            }
        }
    }
}

fn random_task(rng: &mut Rng) -> Task {
    let domain_name = rng.names(1, "d").remove(0);
    let mut types = vec!["object".to_string()];
    let k = 1 + rng.below(2);
    types.extend(rng.names(k, "t"));
    let ntypes = types.len();
    let k = 2 + rng.below(3);
    let pred_names = rng.names(k, "p");
    // Types, objects and actions often take a predicate's (or each other's) name.
    let mut taken: Vec<String> = pred_names.clone();
    steal(rng, &mut types[1..], &taken, 40);
    taken.extend(types[1..].iter().cloned());
    let preds: Vec<(String, Vec<usize>)> = pred_names
        .into_iter()
        .map(|n| {
            let arity = rng.below(3);
            (n, (0..arity).map(|_| rng.below(ntypes)).collect())
        })
        .collect();
    let k = 3 + rng.below(4);
    let mut object_names = rng.names(k, "o");
    steal(rng, &mut object_names, &taken, 40);
    let objects: Vec<(String, usize)> = object_names
        .into_iter()
        .map(|n| (n, 1 + rng.below(ntypes - 1)))
        .collect();
    let negative = rng.chance(30);
    // The last predicate (and, some of the time, the one before) are derived.
    let mut derived = vec![];
    if preds.len() >= 3 && rng.chance(60) {
        derived.push(preds.len() - 1);
        if preds.len() >= 4 && rng.chance(50) {
            derived.push(preds.len() - 2);
        }
    }
    let basic: Vec<usize> = (0..preds.len()).filter(|p| !derived.contains(p)).collect();
    // An atom of `pred` over the action's parameters, where their types fit.
    let atom = |rng: &mut Rng, params: &[usize], pred: usize| -> Option<Atom> {
        let slots = &preds[pred].1;
        let mut args = vec![];
        for &slot in slots {
            let ok: Vec<usize> = (0..params.len()).filter(|&i| fits(slot, params[i])).collect();
            if ok.is_empty() {
                return None;
            }
            args.push(ok[rng.below(ok.len())]);
        }
        Some(Atom { pred, args })
    };
    let k = 2 + rng.below(3);
    let mut action_names = rng.names(k, "act");
    let pred_names: Vec<String> = preds.iter().map(|p| p.0.clone()).collect();
    steal(rng, &mut action_names, &pred_names, 50);
    let schemas = action_names
        .into_iter()
        .map(|name| {
            let params: Vec<usize> = (0..rng.below(3)).map(|_| rng.below(ntypes)).collect();
            let some = |rng: &mut Rng, n: usize| -> Vec<Atom> {
                (0..n)
                    .filter_map(|_| {
                        let pred = rng.below(preds.len());
                        atom(rng, &params, pred)
                    })
                    .collect()
            };
            // Effects never touch a derived predicate.
            let effect = |rng: &mut Rng, n: usize| -> Vec<Atom> {
                (0..n)
                    .filter_map(|_| {
                        let pred = basic[rng.below(basic.len())];
                        atom(rng, &params, pred)
                    })
                    .collect()
            };
            let n = 1 + rng.below(3);
            let mut pre = some(rng, n);
            // An action named like a predicate that it also needs (a grid world's `up`).
            if let Some(same) = preds.iter().position(|p| p.0 == name)
                && rng.chance(70)
                && let Some(a) = atom(rng, &params, same)
            {
                pre.push(a);
            }
            let n = rng.below(2);
            let pre_neg = if negative { some(rng, n) } else { vec![] };
            let n = 1 + rng.below(2);
            let add = effect(rng, n);
            let n = rng.below(3);
            let del = effect(rng, n);
            Schema {
                name,
                params,
                pre,
                pre_neg,
                add,
                del,
            }
        })
        .collect();
    // Rules: the first derived predicate reads basic facts (some negated) and itself
    // (recursion); the second reads the first negated, a stratum above.
    let mut rules = vec![];
    for (k, &d) in derived.iter().enumerate() {
        for _ in 0..1 + rng.below(2) {
            let mut vars = preds[d].1.clone();
            if rng.chance(50) {
                vars.push(rng.below(ntypes));
            }
            let mut pos = vec![];
            let mut neg = vec![];
            for _ in 0..1 + rng.below(2) {
                let pred = if k == 0 && rng.chance(30) {
                    d
                } else {
                    basic[rng.below(basic.len())]
                };
                pos.extend(atom(rng, &vars, pred));
            }
            if rng.chance(60) {
                let pred = basic[rng.below(basic.len())];
                neg.extend(atom(rng, &vars, pred));
            }
            if k == 1 && rng.chance(80) {
                neg.extend(atom(rng, &vars, derived[0]));
            }
            rules.push(Rule {
                head: d,
                vars,
                pos,
                neg,
                stratum: k,
            });
        }
    }
    let mut t = Task {
        derived,
        rules,
        domain_name,
        types,
        preds,
        schemas,
        objects,
        init: vec![],
        goal: vec![],
        negative,
    };
    let atoms = all_ground_atoms(&t);
    t.init = atoms
        .iter()
        .filter(|a| !t.derived.contains(&a.pred))
        .filter(|_| rng.chance(30))
        .cloned()
        .collect();
    if atoms.is_empty() {
        return t;
    }
    let k = 1 + rng.below(3);
    if rng.chance(30) {
        // Any atoms: often out of reach.
        t.goal = (0..k).map(|_| atoms[rng.below(atoms.len())].clone()).collect();
        return t;
    }
    // Atoms true after a random walk from the start (those it made true first): in reach.
    let g = ground(&t);
    let mut s = start_state(&t, &g);
    let start = s.clone();
    for _ in 0..1 + rng.below(8) {
        let next: Vec<State> = (0..g.actions.len()).filter_map(|a| apply(&g, &s, a)).collect();
        if next.is_empty() {
            break;
        }
        s = next[rng.below(next.len())].clone();
    }
    let made: Vec<&Atom> = atoms.iter().filter(|a| s[g.fact[&(a.pred, a.args.clone())]]).collect();
    let new: Vec<&Atom> = made
        .iter()
        .copied()
        .filter(|a| !start[g.fact[&(a.pred, a.args.clone())]])
        .collect();
    let from = if new.is_empty() { &made } else { &new };
    if !from.is_empty() {
        t.goal = (0..k).map(|_| from[rng.below(from.len())].clone()).collect();
    }
    // Most tasks with rules want a derived fact: one the walk reached, or any.
    let derived_atoms: Vec<&Atom> = atoms.iter().filter(|a| t.derived.contains(&a.pred)).collect();
    if !derived_atoms.is_empty() && rng.chance(70) {
        let reached: Vec<&&Atom> = derived_atoms
            .iter()
            .filter(|a| s[g.fact[&(a.pred, a.args.clone())]])
            .collect();
        let pick = if !reached.is_empty() && rng.chance(70) {
            (*reached[rng.below(reached.len())]).clone()
        } else {
            derived_atoms[rng.below(derived_atoms.len())].clone()
        };
        t.goal.push(pick);
    }
    t
}

/// Every ground atom of the task (objects fitting each predicate's types).
fn all_ground_atoms(t: &Task) -> Vec<Atom> {
    let mut out = vec![];
    for (p, (_, slots)) in t.preds.iter().enumerate() {
        for args in tuples(t, slots) {
            out.push(Atom { pred: p, args });
        }
    }
    out
}

/// Object tuples fitting `slots`.
fn tuples(t: &Task, slots: &[usize]) -> Vec<Vec<usize>> {
    let mut out = vec![vec![]];
    for &slot in slots {
        let mut next = vec![];
        for prefix in &out {
            for (o, (_, ty)) in t.objects.iter().enumerate() {
                if fits(slot, *ty) {
                    let mut v = prefix.clone();
                    v.push(o);
                    next.push(v);
                }
            }
        }
        out = next;
    }
    out
}

fn write_atom(rng: &mut Rng, t: &Task, a: &Atom, arg: &dyn Fn(usize) -> String) -> String {
    let mut s = format!("({}", rng.cased(&t.preds[a.pred].0));
    for &x in &a.args {
        s.push(' ');
        s.push_str(&arg(x));
    }
    s + ")"
}

/// ` A … (not B) …`: the atoms `pos`, then `neg` negated.
fn literals(rng: &mut Rng, t: &Task, pos: &[Atom], neg: &[Atom], arg: &dyn Fn(usize) -> String) -> String {
    let mut out = String::new();
    for a in pos {
        out += &format!(" {}", write_atom(rng, t, a, arg));
    }
    for a in neg {
        out += &format!(" (not {})", write_atom(rng, t, a, arg));
    }
    out
}

fn pddl(rng: &mut Rng, t: &Task) -> (String, String) {
    let mut d = format!(
        "(define (domain {}) (:requirements :strips :typing{}{})\n  (:types {} - object)\n  (:predicates",
        rng.cased(&t.domain_name),
        if t.negative { " :negative-preconditions" } else { "" },
        if t.derived.is_empty() {
            ""
        } else {
            " :derived-predicates"
        },
        t.types[1..].join(" ")
    );
    for (name, slots) in &t.preds {
        d += &format!(" ({}", rng.cased(name));
        for (i, &s) in slots.iter().enumerate() {
            d += &format!(" ?x{i} - {}", t.types[s]);
        }
        d += ")";
    }
    d += ")\n";
    let var = |i: usize| format!("?x{i}");
    for r in &t.rules {
        let arity = t.preds[r.head].1.len();
        d += &format!("  (:derived ({}", rng.cased(&t.preds[r.head].0));
        for i in 0..arity {
            d += &format!(" ?x{i} - {}", t.types[r.vars[i]]);
        }
        d += ") ";
        let body = format!("(and{})", literals(rng, t, &r.pos, &r.neg, &var));
        if r.vars.len() > arity {
            d += &format!("(exists (?x{arity} - {}) {body})", t.types[r.vars[arity]]);
        } else {
            d += &body;
        }
        d += ")\n";
    }
    let param = |i: usize| format!("?v{i}");
    for s in &t.schemas {
        d += &format!("  (:action {}\n    :parameters (", rng.cased(&s.name));
        for (i, &ty) in s.params.iter().enumerate() {
            d += &format!(" ?v{i} - {}", rng.cased(&t.types[ty]));
        }
        d += ")\n    :precondition (and";
        d += &literals(rng, t, &s.pre, &s.pre_neg, &param);
        d += ")\n    :effect (and";
        d += &literals(rng, t, &s.add, &s.del, &param);
        d += "))\n";
    }
    d += ")\n";
    let names: Vec<String> = t.objects.iter().map(|(n, _)| n.clone()).collect();
    let object = |rng: &mut Rng, o: usize| rng.cased(&names[o]);
    let mut p = format!(
        "(define (problem {}) (:domain {})\n  (:objects",
        rng.cased(&t.schemas[0].name),
        t.domain_name
    );
    for (o, (_, ty)) in t.objects.iter().enumerate() {
        p += &format!(" {} - {}", object(rng, o), t.types[*ty]);
    }
    p += ")\n  (:init";
    // Object names are written once each way below: `cased` draws per use.
    for a in &t.init {
        let upper = rng.chance(20);
        let arg = |o: usize| {
            if upper {
                names[o].to_ascii_uppercase()
            } else {
                names[o].clone()
            }
        };
        p += " ";
        p += &write_atom(rng, t, a, &arg);
    }
    p += ")\n  (:goal (and";
    for a in &t.goal {
        let arg = |o: usize| names[o].clone();
        p += " ";
        p += &write_atom(rng, t, a, &arg);
    }
    p += ")))\n";
    (d, p)
}

/// A ground action's facts: needed, needed false, added, deleted.
struct GroundAction {
    pre: Vec<usize>,
    pre_neg: Vec<usize>,
    add: Vec<usize>,
    del: Vec<usize>,
}

/// A ground rule: head, conditions, negated conditions, stratum.
type GroundRule = (usize, Vec<usize>, Vec<usize>, usize);

/// The ground task: fact ids, and actions by (schema, binding).
struct Ground {
    fact: HashMap<(usize, Vec<usize>), usize>,
    actions: Vec<GroundAction>,
    rules: Vec<GroundRule>,
    derived: Vec<usize>,
    by_step: HashMap<(String, Vec<String>), usize>,
}

/// The fact ids of `atoms` (over variables) under `binding`.
fn fact_ids(fact: &HashMap<(usize, Vec<usize>), usize>, atoms: &[Atom], binding: &[usize]) -> Vec<usize> {
    atoms
        .iter()
        .map(|a| fact[&(a.pred, a.args.iter().map(|&i| binding[i]).collect::<Vec<_>>())])
        .collect()
}

fn ground(t: &Task) -> Ground {
    let mut fact = HashMap::new();
    for a in all_ground_atoms(t) {
        let n = fact.len();
        fact.insert((a.pred, a.args), n);
    }
    let mut actions = vec![];
    let mut by_step = HashMap::new();
    for s in &t.schemas {
        for binding in tuples(t, &s.params) {
            let ids = |atoms: &[Atom]| fact_ids(&fact, atoms, &binding);
            let key = (
                s.name.clone(),
                binding.iter().map(|&o| t.objects[o].0.clone()).collect(),
            );
            by_step.insert(key, actions.len());
            actions.push(GroundAction {
                pre: ids(&s.pre),
                pre_neg: ids(&s.pre_neg),
                add: ids(&s.add),
                del: ids(&s.del),
            });
        }
    }
    let mut rules = vec![];
    for r in &t.rules {
        for binding in tuples(t, &r.vars) {
            let ids = |atoms: &[Atom]| fact_ids(&fact, atoms, &binding);
            let arity = t.preds[r.head].1.len();
            let head = fact[&(r.head, binding[..arity].to_vec())];
            rules.push((head, ids(&r.pos), ids(&r.neg), r.stratum));
        }
    }
    let derived = fact
        .iter()
        .filter(|((p, _), _)| t.derived.contains(p))
        .map(|(_, &f)| f)
        .collect();
    Ground {
        fact,
        actions,
        rules,
        derived,
        by_step,
    }
}

/// Recomputes the derived facts of `s`: cleared, then each stratum's rules applied until
/// nothing changes.
fn derive(g: &Ground, s: &mut State) {
    for &f in &g.derived {
        s[f] = false;
    }
    for stratum in 0..2 {
        loop {
            let mut changed = false;
            for (head, pos, neg, k) in &g.rules {
                if *k == stratum && !s[*head] && pos.iter().all(|&f| s[f]) && neg.iter().all(|&f| !s[f]) {
                    s[*head] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }
}

type State = Vec<bool>;

fn apply(g: &Ground, s: &State, a: usize) -> Option<State> {
    let GroundAction { pre, pre_neg, add, del } = &g.actions[a];
    if !pre.iter().all(|&f| s[f]) || pre_neg.iter().any(|&f| s[f]) {
        return None;
    }
    let mut n = s.clone();
    // PDDL: deletes first, then adds (an atom both added and deleted holds).
    for &f in del {
        n[f] = false;
    }
    for &f in add {
        n[f] = true;
    }
    derive(g, &mut n);
    Some(n)
}

enum Verdict {
    Solvable(usize),
    Unsolvable,
    Undecided,
}

const STATE_CAP: usize = 200_000;

fn bfs(t: &Task, g: &Ground) -> Verdict {
    let start = start_state(t, g);
    let goal: Vec<usize> = goal_facts(t, g);
    let done = |s: &State| goal.iter().all(|&f| s[f]);
    if done(&start) {
        return Verdict::Solvable(0);
    }
    let mut seen: HashSet<State> = HashSet::from([start.clone()]);
    let mut queue = VecDeque::from([(start, 0usize)]);
    while let Some((s, d)) = queue.pop_front() {
        for a in 0..g.actions.len() {
            if let Some(n) = apply(g, &s, a) {
                if done(&n) {
                    return Verdict::Solvable(d + 1);
                }
                if seen.insert(n.clone()) {
                    if seen.len() > STATE_CAP {
                        return Verdict::Undecided;
                    }
                    queue.push_back((n, d + 1));
                }
            }
        }
    }
    Verdict::Unsolvable
}

fn start_state(t: &Task, g: &Ground) -> State {
    let mut s = vec![false; g.fact.len()];
    for a in &t.init {
        s[g.fact[&(a.pred, a.args.clone())]] = true;
    }
    derive(g, &mut s);
    s
}

fn goal_facts(t: &Task, g: &Ground) -> Vec<usize> {
    t.goal.iter().map(|a| g.fact[&(a.pred, a.args.clone())]).collect()
}

#[test]
fn unsolvable_only_when_breadth_first_search_agrees_and_every_plan_reaches_the_goal() {
    let cases: u64 = std::env::var("HIERMAP_DIFF_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(400);
    let seed: u64 = std::env::var("HIERMAP_DIFF_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x5eed_d1ff);
    let opts = PlanOptions {
        time_limit: Some(Duration::from_secs(10)),
        ..PlanOptions::default()
    };
    let (mut solvable, mut unsolvable, mut undecided, mut with_rules) = (0, 0, 0, 0);
    let (mut derived_goal, mut negated) = (0, 0);
    for case in 0..cases {
        let mut rng = Rng(seed ^ (case + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let t = random_task(&mut rng);
        with_rules += usize::from(!t.rules.is_empty());
        derived_goal += usize::from(t.goal.iter().any(|a| t.derived.contains(&a.pred)));
        negated += usize::from(t.rules.iter().any(|r| !r.neg.is_empty()));
        let (dt, pt) = pddl(&mut rng, &t);
        let g = ground(&t);
        let verdict = bfs(&t, &g);
        let show = || format!("case {case} (seed {seed:#x}):\n{dt}\n{pt}");
        let d = parse_domain(&dt).unwrap_or_else(|e| panic!("{}\n{e}", show()));
        let p = parse_problem(&pt, &d).unwrap_or_else(|e| panic!("{}\n{e}", show()));
        let plan = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap_or_else(|e| panic!("{}\n{e}", show()));
        match verdict {
            Verdict::Solvable(len) => {
                solvable += 1;
                assert_eq!(
                    plan.status,
                    PlanStatus::Solved,
                    "{}\nbreadth-first search finds a {len}-step plan; hiermap: {}",
                    show(),
                    plan.explanation
                );
            }
            Verdict::Unsolvable => {
                unsolvable += 1;
                assert_ne!(plan.status, PlanStatus::Solved, "{}\nno plan exists", show());
                assert_eq!(
                    plan.status,
                    PlanStatus::Unsolvable,
                    "{}\na tiny unsolvable task: {}",
                    show(),
                    plan.explanation
                );
            }
            Verdict::Undecided => undecided += 1,
        }
        if plan.status == PlanStatus::Solved {
            // The plan, step by step, in this test's own model.
            let mut s = start_state(&t, &g);
            for step in &plan.steps {
                let key = (
                    step.action.to_ascii_lowercase(),
                    step.args.iter().map(|a| a.to_ascii_lowercase()).collect(),
                );
                let a = *g.by_step.get(&key).unwrap_or_else(|| {
                    panic!(
                        "{}\nstep {} {:?} is no action of the task",
                        show(),
                        step.action,
                        step.args
                    )
                });
                s = apply(&g, &s, a)
                    .unwrap_or_else(|| panic!("{}\nstep {} {:?} is not applicable", show(), step.action, step.args));
            }
            assert!(
                goal_facts(&t, &g).iter().all(|&f| s[f]),
                "{}\nthe plan ends short of the goal",
                show()
            );
        }
    }
    println!(
        "{cases} tasks: {solvable} solvable, {unsolvable} unsolvable, {undecided} undecided, {with_rules} with derived predicates ({derived_goal} in the goal, {negated} with a negated condition)"
    );
    assert!(
        with_rules as u64 >= cases / 10,
        "only {with_rules} tasks with derived predicates"
    );
    // The generator must make both kinds, and breadth-first search must decide nearly all.
    assert!(solvable >= cases / 10, "only {solvable} solvable of {cases}");
    assert!(unsolvable >= cases / 20, "only {unsolvable} unsolvable of {cases}");
    assert!(undecided <= cases / 20, "{undecided} of {cases} undecided");
}

/// The minimal case: an action named like a predicate (grid worlds name both `up`).
#[test]
fn an_action_named_like_a_predicate_is_still_an_action() {
    let d = parse_domain(
        "(define (domain corridor) (:requirements :strips :typing) (:types cell)
           (:predicates (at ?c - cell) (next ?a ?b - cell) (free ?c - cell))
           (:action next :parameters (?a ?b - cell)
             :precondition (and (at ?a) (next ?a ?b) (free ?b))
             :effect (and (at ?b) (not (at ?a)) (free ?a) (not (free ?b)))))",
    )
    .unwrap();
    let p = parse_problem(
        "(define (problem three) (:domain corridor) (:objects c0 c1 c2 - cell)
           (:init (at c0) (free c1) (free c2) (next c0 c1) (next c1 c2)) (:goal (at c2)))",
        &d,
    )
    .unwrap();
    let plan = plan_pddl(&d, &p, &PlanOptions::default(), Hooks::default()).unwrap();
    assert_eq!(plan.status, PlanStatus::Solved, "{}", plan.explanation);
    let steps: Vec<String> = plan
        .steps
        .iter()
        .map(|s| format!("{} {}", s.action, s.args.join(" ")))
        .collect();
    assert_eq!(steps, ["next c0 c1", "next c1 c2"]);
}
