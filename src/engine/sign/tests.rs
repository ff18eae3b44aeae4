//! Unit tests of the sign world model: signs, causal matrices, resonance and inclusion,
//! instantiation of significances, and spreading of activity; and, on grounded tasks, the
//! agreement of the sign-model goal test with the bitset goal test of the search.

use super::*;
use crate::engine::generate::{BLOCKS_DOMAIN, Rng, blocks_problem};
use crate::engine::ground::ground;
use crate::engine::pddl::{parse_domain, parse_problem};
use crate::engine::search::situation::{applicable, apply, from_facts, has, true_facts, words_for};
use crate::engine::search::{Limits, Status, synthesize};
use crate::engine::task::GroundTask;

/// A small world: objects a, b, c of type block; predicates on/2 and clear/1 with role
/// significances; fact meanings built on demand.
struct World {
    wm: WorldModel,
    block: SignId,
    objs: Vec<SignId>,
    on: SignId,
    clear: SignId,
    role_x: SignId,
    role_y: SignId,
}

impl World {
    fn new() -> Self {
        let mut wm = WorldModel::new();
        let block = wm.add_sign("block", SignKind::Type);
        wm.add_matrix(block, Network::Significance, &[], &[]);
        let objs: Vec<SignId> = ["a", "b", "c"]
            .iter()
            .map(|n| {
                let s = wm.add_sign(n, SignKind::Object);
                wm.add_matrix(s, Network::Significance, &[EventSpec::of(vec![Link::any(block)])], &[]);
                s
            })
            .collect();
        let role_x = wm.add_sign("block?x", SignKind::Role);
        let role_y = wm.add_sign("block?y", SignKind::Role);
        let on = wm.add_sign("on", SignKind::Predicate);
        wm.add_matrix(
            on,
            Network::Significance,
            &[
                EventSpec::of(vec![Link::any(role_x)]),
                EventSpec::of(vec![Link::any(role_y)]),
            ],
            &[],
        );
        let clear = wm.add_sign("clear", SignKind::Predicate);
        wm.add_matrix(
            clear,
            Network::Significance,
            &[EventSpec::of(vec![Link::any(role_x)])],
            &[],
        );
        World {
            wm,
            block,
            objs,
            on,
            clear,
            role_x,
            role_y,
        }
    }

    /// A fresh meaning of `pred(args…)` (a new matrix every call).
    fn fact(&mut self, pred: SignId, args: &[usize]) -> MatrixId {
        let events: Vec<EventSpec> = args
            .iter()
            .map(|&o| EventSpec::of(vec![Link::any(self.objs[o])]))
            .collect();
        self.wm.add_matrix(pred, Network::Meaning, &events, &[])
    }

    /// An event linking to one fact meaning.
    fn ev(&self, m: MatrixId) -> EventSpec {
        EventSpec::of(vec![Link::to(self.wm.matrix(m).sign, m)])
    }

    fn not_ev(&self, m: MatrixId) -> EventSpec {
        EventSpec::not(vec![Link::to(self.wm.matrix(m).sign, m)])
    }

    fn situation(&mut self, events: Vec<EventSpec>) -> MatrixId {
        let s = self.wm.add_sign("situation", SignKind::Situation);
        self.wm.add_matrix(s, Network::Meaning, &events, &[])
    }
}

// ---------------------------------------------------------------- signs and matrices

#[test]
fn i_and_they_always_exist() {
    let wm = WorldModel::new();
    assert_eq!(wm.sign_count(), 2);
    assert_eq!(wm.sign_named(SignKind::Agent, "I"), Some(wm.i));
    assert_eq!(wm.sign_named(SignKind::Agent, "They"), Some(wm.they));
    assert_eq!(
        wm.sign_named(SignKind::Agent, "they"),
        Some(wm.they),
        "names are case-insensitive"
    );
    assert_ne!(wm.i, wm.they);
    assert_eq!(wm.sign(wm.i).kind, SignKind::Agent);
    assert_eq!(wm.sign(wm.they).kind, SignKind::Agent);
    assert_eq!(wm.matrix_count(), 0);
    let d = WorldModel::default();
    assert_eq!((d.i, d.they), (wm.i, wm.they));
    // With an existing interner the two agents are still added.
    let mut sy = crate::engine::symbol::Interner::new();
    sy.intern("block");
    let w = WorldModel::with_symbols(sy);
    assert_eq!(w.sign_count(), 2);
    assert!(w.symbols.get("block").is_some());
    assert_eq!(
        w.sign_named(SignKind::Type, "block"),
        None,
        "a symbol alone is not a sign"
    );
    assert_eq!(w.sign_named(SignKind::Agent, "I"), Some(w.i));
    // Every grounded task has them too, I as the first agent's meaning.
    let t = blocks_task(3, 1);
    assert!(
        t.model.sign_named(SignKind::Agent, "I").is_some() && t.model.sign_named(SignKind::Agent, "They").is_some()
    );
}

#[test]
fn signs_are_added_once_per_kind_and_name() {
    let mut wm = WorldModel::new();
    let a = wm.add_sign("Block", SignKind::Type);
    assert_eq!(wm.add_sign("block", SignKind::Type), a, "names are case-insensitive");
    assert_eq!(wm.name(a), "block");
    // A type and an object, a predicate and an action, an object and the agent I: two signs
    // each, whatever their names.
    let b = wm.add_sign("block", SignKind::Object);
    assert_ne!(a, b);
    assert_eq!((wm.sign(a).kind, wm.sign(b).kind), (SignKind::Type, SignKind::Object));
    let p = wm.add_sign("next", SignKind::Predicate);
    let q = wm.add_sign("next", SignKind::Action);
    assert_ne!(p, q);
    assert_ne!(wm.add_sign("i", SignKind::Object), wm.i);
    assert_eq!(wm.sign_named(SignKind::Action, "NEXT"), Some(q));
    assert_eq!(wm.sign_named(SignKind::Predicate, "next"), Some(p));
    assert_eq!(wm.sign_named(SignKind::Role, "next"), None);
    assert_eq!(wm.sign_count(), 7);
    let ids: Vec<SignId> = wm.signs().collect();
    assert_eq!(ids, (0..7).map(SignId).collect::<Vec<_>>());
}

#[test]
fn matrices_record_their_events_and_back_links() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let m = w.wm.matrix(on_ab).clone();
    assert_eq!(m.sign, w.on);
    assert_eq!(m.network, Network::Meaning);
    assert!(!m.is_causal());
    assert!(w.wm.sign(w.on).matrices[Network::Meaning as usize].contains(&on_ab));
    let events: Vec<(Vec<Link>, bool)> = w.wm.cause(on_ab).map(|(l, n)| (l.to_vec(), n)).collect();
    assert_eq!(
        events,
        vec![(vec![Link::any(w.objs[0])], false), (vec![Link::any(w.objs[1])], false)]
    );
    assert_eq!(w.wm.effect(on_ab).count(), 0);
    // Back-links: a and b are used in on_ab on the meaning network, c is not.
    assert!(w.wm.sign(w.objs[0]).used_in[Network::Meaning as usize].contains(&on_ab));
    assert!(w.wm.sign(w.objs[1]).used_in[Network::Meaning as usize].contains(&on_ab));
    assert!(!w.wm.sign(w.objs[2]).used_in[Network::Meaning as usize].contains(&on_ab));
    assert!(!w.wm.sign(w.objs[0]).used_in[Network::Significance as usize].contains(&on_ab));
    // A sign linked twice by one matrix is recorded once.
    let on_aa = w.fact(w.on, &[0, 0]);
    let uses = w.wm.sign(w.objs[0]).used_in[Network::Meaning as usize]
        .iter()
        .filter(|&&x| x == on_aa)
        .count();
    assert_eq!(uses, 1);
    // A procedural matrix has effects, negated ones kept as such.
    let act = w.wm.add_sign("unstack", SignKind::Action);
    let clear_a = w.fact(w.clear, &[0]);
    let pm =
        w.wm.add_matrix(act, Network::Meaning, &[w.ev(on_ab), w.ev(clear_a)], &[w.not_ev(on_ab)]);
    assert!(w.wm.matrix(pm).is_causal());
    let eff: Vec<bool> = w.wm.effect(pm).map(|(_, n)| n).collect();
    assert_eq!(eff, vec![true]);
    assert_eq!(w.wm.cause(pm).count(), 2);
    assert!(w.wm.sign(w.on).used_in[Network::Meaning as usize].contains(&pm));
}

// ---------------------------------------------------------------- resonance and inclusion

#[test]
fn resonance_of_links_and_events() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let on_ab2 = w.fact(w.on, &[0, 1]);
    let on_ba = w.fact(w.on, &[1, 0]);
    let clear_a = w.fact(w.clear, &[0]);
    let (on, clear) = (w.on, w.clear);
    let wm = &w.wm;
    // Equal matrices resonate; structurally equal ones too.
    assert!(wm.resonate(&[Link::to(on, on_ab)], &[Link::to(on, on_ab)]));
    assert!(wm.resonate(&[Link::to(on, on_ab)], &[Link::to(on, on_ab2)]));
    // Different arguments (order matters) do not.
    assert!(!wm.resonate(&[Link::to(on, on_ab)], &[Link::to(on, on_ba)]));
    // "Any matrix" links resonate with every matrix of their sign, on either side.
    assert!(wm.resonate(&[Link::any(on)], &[Link::to(on, on_ba)]));
    assert!(wm.resonate(&[Link::to(on, on_ba)], &[Link::any(on)]));
    assert!(!wm.resonate(&[Link::any(clear)], &[Link::to(on, on_ab)]));
    assert!(!wm.resonate(&[Link::to(clear, clear_a)], &[Link::to(on, on_ab)]));
    // Events must have the same size.
    assert!(!wm.resonate(&[Link::any(on), Link::any(clear)], &[Link::any(on)]));
    assert!(wm.resonate(&[Link::any(on), Link::any(clear)], &[Link::any(clear), Link::any(on)]));
    assert!(wm.resonate(&[], &[]));
}

#[test]
fn resonance_looks_into_linked_matrices() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let on_ab2 = w.fact(w.on, &[0, 1]);
    let on_ba = w.fact(w.on, &[1, 0]);
    // Two situations made of structurally equal facts resonate through them.
    let s1 = w.situation(vec![w.ev(on_ab)]);
    let s2 = w.situation(vec![w.ev(on_ab2)]);
    let s3 = w.situation(vec![w.ev(on_ba)]);
    let s4 = w.situation(vec![w.not_ev(on_ab2)]);
    let sit = w.wm.sign_named(SignKind::Situation, "situation").unwrap();
    assert!(w.wm.resonate(&[Link::to(sit, s1)], &[Link::to(sit, s2)]));
    assert!(!w.wm.resonate(&[Link::to(sit, s1)], &[Link::to(sit, s3)]));
    assert!(
        !w.wm.resonate(&[Link::to(sit, s1)], &[Link::to(sit, s4)]),
        "negation is part of the structure"
    );
    // Matrices of different signs never resonate, even when their events are alike.
    let other = w.wm.add_sign("above", SignKind::Predicate);
    let events: Vec<EventSpec> = [0usize, 1]
        .iter()
        .map(|&o| EventSpec::of(vec![Link::any(w.objs[o])]))
        .collect();
    let above_ab = w.wm.add_matrix(other, Network::Meaning, &events, &[]);
    assert!(!w.wm.resonate(&[Link::to(w.on, on_ab)], &[Link::to(other, above_ab)]));
    // A fact meaning does not resonate with one of another arity.
    let on_a = w.fact(w.on, &[0]);
    assert!(!w.wm.resonate(&[Link::to(w.on, on_ab)], &[Link::to(w.on, on_a)]));
}

/// All facts of the small world: on(x, y) for x ≠ y and clear(x).
fn all_facts(w: &World) -> Vec<(SignId, Vec<usize>)> {
    let mut v = vec![];
    for x in 0..3 {
        for y in 0..3 {
            if x != y {
                v.push((w.on, vec![x, y]));
            }
        }
        v.push((w.clear, vec![x]));
    }
    v
}

#[test]
fn inclusion_of_ground_situations_is_the_subset_relation() {
    let mut w = World::new();
    let facts = all_facts(&w);
    let mut rng = Rng::new(42);
    for round in 0..300 {
        let pick = |rng: &mut Rng| -> Vec<usize> { (0..facts.len()).filter(|_| rng.below(3) == 0).collect() };
        let a: Vec<usize> = pick(&mut rng);
        // Half of the time b is drawn from a (a subset), else at random.
        let b: Vec<usize> = if round % 2 == 0 {
            a.iter().copied().filter(|_| rng.below(2) == 0).collect()
        } else {
            pick(&mut rng)
        };
        // Fresh fact meanings for each situation: inclusion works by resonance, not identity.
        let events = |w: &mut World, picked: &[usize]| -> Vec<EventSpec> {
            picked
                .iter()
                .map(|&i| {
                    let m = w.fact(facts[i].0, &facts[i].1);
                    w.ev(m)
                })
                .collect()
        };
        let (ea, eb) = (events(&mut w, &a), events(&mut w, &b));
        let sa = w.situation(ea);
        let sb = w.situation(eb);
        let subset = b.iter().all(|x| a.contains(x));
        assert_eq!(w.wm.includes(sa, sb), subset, "round {round}: a={a:?} b={b:?}");
        let superset = a.iter().all(|x| b.contains(x));
        assert_eq!(w.wm.includes(sb, sa), superset, "round {round}");
        assert!(w.wm.includes(sa, sa));
    }
}

#[test]
fn inclusion_with_any_matrix_links() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let clear_c = w.fact(w.clear, &[2]);
    let s = w.situation(vec![w.ev(on_ab), w.ev(clear_c)]);
    // "Something is on something": an any-matrix link of the predicate.
    let some_on = w.situation(vec![EventSpec::of(vec![Link::any(w.on)])]);
    assert!(w.wm.includes(s, some_on));
    let clear_only = w.situation(vec![w.ev(clear_c)]);
    assert!(!w.wm.includes(clear_only, some_on));
    // A situation that only knows "some on-fact" includes any specific on-fact goal.
    let on_ba = w.fact(w.on, &[1, 0]);
    let goal = w.situation(vec![w.ev(on_ba)]);
    assert!(w.wm.includes(some_on, goal));
    assert!(!w.wm.includes(s, goal));
    // The empty goal is included in everything; only the empty goal is in the empty situation.
    let empty = w.situation(vec![]);
    assert!(w.wm.includes(s, empty));
    assert!(w.wm.includes(empty, empty));
    assert!(!w.wm.includes(empty, goal));
}

#[test]
fn inclusion_with_negated_events() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let on_ab2 = w.fact(w.on, &[0, 1]);
    let clear_a = w.fact(w.clear, &[0]);
    let not_on_ab = w.situation(vec![w.not_ev(on_ab2)]);
    let with = w.situation(vec![w.ev(on_ab), w.ev(clear_a)]);
    let without = w.situation(vec![w.ev(clear_a)]);
    // "on a b must not hold": refused where it holds, granted where it does not.
    assert!(!w.wm.includes(with, not_on_ab));
    assert!(w.wm.includes(without, not_on_ab));
    // A situation's own negated events never count as facts that hold.
    let says_not = w.situation(vec![w.not_ev(on_ab), w.ev(clear_a)]);
    assert!(w.wm.includes(says_not, not_on_ab));
    let goal_on = w.situation(vec![w.ev(on_ab2)]);
    assert!(!w.wm.includes(says_not, goal_on));
    // Mixed goal: clear a, and not on a b.
    let mixed = w.situation(vec![w.ev(clear_a), w.not_ev(on_ab2)]);
    assert!(w.wm.includes(without, mixed));
    assert!(!w.wm.includes(with, mixed));
    let nothing = w.situation(vec![]);
    assert!(!w.wm.includes(nothing, mixed), "clear a is missing");
    assert!(w.wm.includes(nothing, not_on_ab));
}

#[test]
fn inclusion_ignores_events_about_the_agent_itself() {
    let mut w = World::new();
    let clear_a = w.fact(w.clear, &[0]);
    let s = w.situation(vec![w.ev(clear_a)]);
    let i = w.wm.i;
    let goal = w.situation(vec![w.ev(clear_a), EventSpec::of(vec![Link::any(i)])]);
    assert!(w.wm.includes(s, goal));
    let they = w.wm.they;
    let goal = w.situation(vec![w.ev(clear_a), EventSpec::of(vec![Link::any(they)])]);
    assert!(!w.wm.includes(s, goal), "They is not the agent itself");
}

// ---------------------------------------------------------------- instantiation

#[test]
fn instantiate_binds_roles_to_objects() {
    let mut w = World::new();
    // unstack(?x ?y): roles; cause on(?x ?y), clear(?x); effect clear(?y), not on(?x ?y).
    let act = w.wm.add_sign("unstack", SignKind::Action);
    let (rx, ry, on, clear) = (w.role_x, w.role_y, w.on, w.clear);
    let on_xy = w.wm.add_matrix(
        on,
        Network::Significance,
        &[EventSpec::of(vec![Link::any(rx)]), EventSpec::of(vec![Link::any(ry)])],
        &[],
    );
    let clear_x =
        w.wm.add_matrix(clear, Network::Significance, &[EventSpec::of(vec![Link::any(rx)])], &[]);
    let clear_y =
        w.wm.add_matrix(clear, Network::Significance, &[EventSpec::of(vec![Link::any(ry)])], &[]);
    let sig = w.wm.add_matrix(
        act,
        Network::Significance,
        &[
            EventSpec::of(vec![Link::any(rx), Link::any(ry)]),
            EventSpec::of(vec![Link::to(on, on_xy)]),
            EventSpec::of(vec![Link::to(clear, clear_x)]),
        ],
        &[
            EventSpec::of(vec![Link::to(clear, clear_y)]),
            EventSpec::not(vec![Link::to(on, on_xy)]),
        ],
    );
    // Bind ?x = a, ?y = b; lifted atoms to fact meanings.
    let (a, b) = (w.objs[0], w.objs[1]);
    let on_ab = w.fact(on, &[0, 1]);
    let clear_a = w.fact(clear, &[0]);
    let clear_b = w.fact(clear, &[1]);
    let before = w.wm.matrix_count();
    let m = w.wm.instantiate(sig, act, |l| match (l.sign, l.matrix) {
        (s, None) if s == rx => Link::any(a),
        (s, None) if s == ry => Link::any(b),
        (_, Some(x)) if x == on_xy => Link::to(on, on_ab),
        (_, Some(x)) if x == clear_x => Link::to(clear, clear_a),
        (_, Some(x)) if x == clear_y => Link::to(clear, clear_b),
        _ => *l,
    });
    assert_eq!(w.wm.matrix_count(), before + 1);
    let mm = w.wm.matrix(m);
    assert_eq!((mm.sign, mm.network), (act, Network::Meaning));
    assert!(mm.is_causal());
    assert!(w.wm.sign(act).matrices[Network::Meaning as usize].contains(&m));
    let cause: Vec<(Vec<Link>, bool)> = w.wm.cause(m).map(|(l, n)| (l.to_vec(), n)).collect();
    assert_eq!(
        cause,
        vec![
            (vec![Link::any(a), Link::any(b)], false),
            (vec![Link::to(on, on_ab)], false),
            (vec![Link::to(clear, clear_a)], false)
        ]
    );
    let effect: Vec<(Vec<Link>, bool)> = w.wm.effect(m).map(|(l, n)| (l.to_vec(), n)).collect();
    assert_eq!(
        effect,
        vec![
            (vec![Link::to(clear, clear_b)], false),
            (vec![Link::to(on, on_ab)], true)
        ]
    );
    // The significance itself is untouched.
    let sig_cause: Vec<Vec<Link>> = w.wm.cause(sig).map(|(l, _)| l.to_vec()).collect();
    assert_eq!(sig_cause[0], vec![Link::any(rx), Link::any(ry)]);
    // The meaning's objects now know it (back-links on the meaning network).
    assert!(w.wm.sign(a).used_in[Network::Meaning as usize].contains(&m));
    assert!(!w.wm.sign(rx).used_in[Network::Meaning as usize].contains(&m));
    // An identity binding copies the significance onto the meaning network.
    let copy = w.wm.instantiate(sig, act, |l| *l);
    let c1: Vec<(Vec<Link>, bool)> = w.wm.cause(copy).map(|(l, n)| (l.to_vec(), n)).collect();
    let c2: Vec<(Vec<Link>, bool)> = w.wm.cause(sig).map(|(l, n)| (l.to_vec(), n)).collect();
    assert_eq!(c1, c2);
    assert_eq!(w.wm.matrix(copy).network, Network::Meaning);
    // A copy of the newest matrix (whose last event ends the arena) keeps every event, the
    // negated delete last.
    let again = w.wm.instantiate(copy, act, |l| *l);
    let e1: Vec<(Vec<Link>, bool)> = w.wm.effect(again).map(|(l, n)| (l.to_vec(), n)).collect();
    let e2: Vec<(Vec<Link>, bool)> = w.wm.effect(sig).map(|(l, n)| (l.to_vec(), n)).collect();
    assert_eq!(e1, e2);
    assert_eq!(e1.last().map(|e| e.1), Some(true));
}

// ---------------------------------------------------------------- spreading activity

#[test]
fn spread_down_reaches_the_signs_a_matrix_is_made_of() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let clear_c = w.fact(w.clear, &[2]);
    let s = w.situation(vec![w.ev(on_ab), w.ev(clear_c)]);
    assert!(w.wm.spread_down(s, 0).signs.is_empty());
    // Depth 1: the predicate signs and their linked fact meanings.
    let d1 = w.wm.spread_down(s, 1);
    assert_eq!(d1.signs, vec![w.on, w.clear]);
    assert_eq!(d1.matrices, vec![on_ab, clear_c]);
    // Depth 2: the objects of the facts, and their significances ("any matrix" links).
    let d2 = w.wm.spread_down(s, 2);
    assert_eq!(d2.signs, vec![w.on, w.clear, w.objs[0], w.objs[1], w.objs[2]]);
    let sig = |x: SignId| w.wm.sign(x).matrices[Network::Significance as usize][0];
    assert_eq!(
        d2.matrices,
        vec![on_ab, clear_c, sig(w.objs[0]), sig(w.objs[1]), sig(w.objs[2])]
    );
    // Depth 3: the type the objects are of.
    let d3 = w.wm.spread_down(s, 3);
    assert_eq!(d3.signs.last(), Some(&w.block));
    assert_eq!(d3.signs.len(), 6, "each sign once");
    assert_eq!(*d3.matrices.last().unwrap(), sig(w.block));
    // Deeper changes nothing: everything below was reached.
    let d9 = w.wm.spread_down(s, 9);
    assert_eq!(d9.signs, d3.signs);
    assert_eq!(d9.matrices, d3.matrices);
}

#[test]
fn spread_up_reaches_the_matrices_that_use_a_sign() {
    let mut w = World::new();
    let on_ab = w.fact(w.on, &[0, 1]);
    let clear_b = w.fact(w.clear, &[1]);
    let s = w.situation(vec![w.ev(on_ab), w.ev(clear_b)]);
    let sit = w.wm.sign_named(SignKind::Situation, "situation").unwrap();
    let b = w.objs[1];
    assert!(w.wm.spread_up(b, Network::Meaning, 0).matrices.is_empty());
    // Depth 1: b is used by the two fact meanings, whose signs are the predicates.
    let up1 = w.wm.spread_up(b, Network::Meaning, 1);
    assert_eq!(up1.matrices, vec![on_ab, clear_b]);
    assert_eq!(up1.signs, vec![w.on, w.clear]);
    // Depth 2: the predicates are used by the situation.
    let up2 = w.wm.spread_up(b, Network::Meaning, 2);
    assert_eq!(up2.matrices, vec![on_ab, clear_b, s]);
    assert_eq!(up2.signs, vec![w.on, w.clear, sit]);
    // On the significance network b is used by nothing.
    assert!(w.wm.spread_up(b, Network::Significance, 3).matrices.is_empty());
    // The type block is used by every object's significance.
    let up = w.wm.spread_up(w.block, Network::Significance, 1);
    assert_eq!(up.signs, w.objs);
    assert_eq!(up.matrices.len(), 3);
    // Roles are used by the predicate significances.
    let up = w.wm.spread_up(w.role_x, Network::Significance, 1);
    assert_eq!(up.signs, vec![w.on, w.clear]);
}

#[test]
fn spread_up_finds_action_significances_of_a_grounded_task() {
    let t = blocks_task(4, 2);
    let wm = &t.model;
    let holding = wm.sign_named(SignKind::Predicate, "holding").unwrap();
    let up = wm.spread_up(holding, Network::Significance, 1);
    let mut actions: Vec<&str> = up
        .signs
        .iter()
        .filter(|&&s| wm.sign(s).kind == SignKind::Action)
        .map(|&s| wm.name(s))
        .collect();
    actions.sort_unstable();
    assert_eq!(actions, vec!["pick-up", "put-down", "stack", "unstack"]);
    // From a ground action's meaning activity spreads down to its objects and facts.
    let a = &t.actions[0];
    let down = wm.spread_down(a.matrix, 1);
    for &x in a.args.iter() {
        let s = wm.sign_named(SignKind::Object, wm.symbols.name(x)).unwrap();
        assert!(down.signs.contains(&s));
    }
    for &f in &a.pre {
        assert!(down.matrices.contains(&t.facts[f as usize].matrix));
    }
}

// ---------------------------------------------------------------- grounded tasks

fn blocks_task(n: usize, seed: u64) -> GroundTask {
    let d = parse_domain(BLOCKS_DOMAIN).unwrap();
    let p = parse_problem(&blocks_problem(n, seed), &d).unwrap();
    ground(&d, &p).unwrap()
}

fn fixture_task(domain: &str, problem: &str) -> GroundTask {
    let d = parse_domain(domain).unwrap();
    let p = parse_problem(problem, &d).unwrap();
    ground(&d, &p).unwrap()
}

/// A situation matrix with one event per true fact, linking that fact's meaning.
fn situation_matrix(t: &mut GroundTask, s: &[u64]) -> MatrixId {
    let sign = t.model.add_sign("situation-test", SignKind::Situation);
    let events: Vec<EventSpec> = true_facts(s)
        .map(|f| {
            let m = t.facts[f as usize].matrix;
            EventSpec::of(vec![Link::to(t.model.matrix(m).sign, m)])
        })
        .collect();
    t.model.add_matrix(sign, Network::Meaning, &events, &[])
}

/// The same, with freshly built fact meanings (resonance instead of identity).
fn rebuilt_situation_matrix(t: &mut GroundTask, s: &[u64]) -> MatrixId {
    let sign = t.model.add_sign("situation-rebuilt", SignKind::Situation);
    let mut events = vec![];
    for f in true_facts(s).collect::<Vec<_>>() {
        let fact = t.facts[f as usize].clone();
        let pred = t.model.matrix(fact.matrix).sign;
        let args: Vec<EventSpec> = fact
            .args
            .iter()
            .map(|&a| {
                EventSpec::of(vec![Link::any(
                    t.model.sign_named(SignKind::Object, t.model.symbols.name(a)).unwrap(),
                )])
            })
            .collect();
        let m = t.model.add_matrix(pred, Network::Meaning, &args, &[]);
        events.push(EventSpec::of(vec![Link::to(pred, m)]));
    }
    t.model.add_matrix(sign, Network::Meaning, &events, &[])
}

fn bitset_goal(t: &GroundTask, s: &[u64]) -> bool {
    t.goal.iter().all(|&f| has(s, f)) && t.goal_neg.iter().all(|&f| !has(s, f))
}

/// Situations met on random walks from the start, plus the end of a plan found by search.
fn situations(t: &GroundTask, seed: u64) -> Vec<Vec<u64>> {
    let words = words_for(t.facts.len());
    let mut out = vec![];
    let mut rng = Rng::new(seed);
    for _ in 0..6 {
        let mut s = from_facts(&t.init, words);
        out.push(s.clone());
        for _ in 0..20 {
            let app: Vec<usize> = (0..t.actions.len())
                .filter(|&a| applicable(&s, &t.actions[a]))
                .collect();
            if app.is_empty() {
                break;
            }
            let mut next = vec![];
            apply(t, &s, &t.actions[app[rng.below(app.len())]], &mut next);
            s = next;
            out.push(s.clone());
        }
    }
    let found = synthesize(t, Limits::default());
    assert_eq!(found.status, Status::Solved, "{}", t.problem);
    let mut s = from_facts(&t.init, words);
    for &a in &found.plan {
        let mut next = vec![];
        apply(t, &s, &t.actions[a as usize], &mut next);
        s = next;
    }
    assert!(bitset_goal(t, &s));
    out.push(s);
    out
}

/// A file of the test fixtures, as text compiled in.
macro_rules! fixture {
    ($path:literal) => {
        include_str!(concat!("../../../tests/fixtures/", $path))
    };
}

#[test]
fn sign_goal_test_agrees_with_the_bitset_goal_test() {
    let gripper = (fixture!("gripper/domain.pddl"), fixture!("gripper/p04-six.pddl"));
    let workshop = (fixture!("workshop/domain.pddl"), fixture!("workshop/p01.pddl"));
    let lights = (
        fixture!("workshop/domain.pddl"),
        fixture!("workshop/p04-lights-off.pddl"),
    );
    let either = (fixture!("workshop/domain.pddl"), fixture!("workshop/p02-or.pddl"));
    let mut tasks: Vec<GroundTask> = vec![blocks_task(4, 1), blocks_task(6, 9)];
    for (d, p) in [gripper, workshop, lights, either] {
        tasks.push(fixture_task(d, p));
    }
    for (k, mut t) in tasks.into_iter().enumerate() {
        let mut goals = 0;
        for s in situations(&t, k as u64 + 3) {
            let want = bitset_goal(&t, &s);
            goals += usize::from(want);
            let m = situation_matrix(&mut t, &s);
            assert_eq!(
                t.model.includes(m, t.goal_situation),
                want,
                "{}: {:?}",
                t.problem,
                true_facts(&s).map(|f| t.fact_name(f)).collect::<Vec<_>>()
            );
            let r = rebuilt_situation_matrix(&mut t, &s);
            assert_eq!(
                t.model.includes(r, t.goal_situation),
                want,
                "{} (rebuilt meanings)",
                t.problem
            );
            // A situation includes itself and the start situation's fluent part iff it holds.
            assert!(t.model.includes(m, m));
            assert!(t.model.includes(r, m) && t.model.includes(m, r));
        }
        assert!(goals >= 1, "{}: no goal situation was tested", t.problem);
    }
}
