//! Builds the sign world model of a grounded task: type, object, role, predicate and action
//! signs with their significances, then fact, action and situation meanings.

use super::capabilities::Caps;
use super::normal::{Env, LAtom, Lit, T, dnf};
use super::{Atoms, Ctx, Objects, Pending, PendingAxiom, Variant, to_cond};
use crate::engine::axioms::{AxiomRule, Axioms};
use crate::engine::pddl::PddlError;
use crate::engine::pddl::ast::{ActionSchema, Domain, Effect, Problem, Term};
use crate::engine::search::situation::{from_facts, true_facts, words_for};
use crate::engine::sign::{EventSpec, Link, MatrixId, Network, SignId, SignKind, WorldModel};
use crate::engine::task::{Fact, GroundAction, GroundTask};
use rustc_hash::{FxHashMap, FxHashSet};

/// The fact a disjunctive goal's alternatives achieve, and their hidden action.
const GOAL_REACHED: &str = "goal reached";
const REACH_GOAL: &str = "reach the goal";

pub(crate) struct Builder {
    pub wm: WorldModel,
    obj_signs: Vec<SignId>,
    pred_signs: Vec<SignId>,
    /// Lifted atom matrices (significances of predicate signs) → predicate and terms.
    atom_terms: FxHashMap<MatrixId, (u32, Vec<T>)>,
    /// Per schema: role sign → parameter index.
    role_var: Vec<FxHashMap<SignId, u32>>,
    action_signs: Vec<SignId>,
}

fn type_name(t: &[String]) -> String {
    if t.len() == 1 {
        t[0].clone()
    } else {
        format!("either-{}", t.join("-"))
    }
}

impl Builder {
    pub fn new(domain: &Domain, objects: &Objects) -> Self {
        let mut wm = WorldModel::new();
        // Types: class–subclass links on the significance network.
        let object_t = wm.add_sign("object", SignKind::Type);
        wm.add_matrix(object_t, Network::Significance, &[], &[]);
        for t in &domain.types {
            let s = wm.add_sign(&t.name, SignKind::Type);
            let parents: Vec<Link> = t
                .parents
                .iter()
                .map(|p| Link::any(wm.add_sign(p, SignKind::Type)))
                .collect();
            wm.add_matrix(s, Network::Significance, &[EventSpec::of(parents)], &[]);
        }
        let mut obj_signs = vec![];
        for (name, ty) in objects.names.iter().zip(&objects.types) {
            let s = wm.add_sign(name, SignKind::Object);
            let types: Vec<Link> = ty.iter().map(|t| Link::any(wm.add_sign(t, SignKind::Type))).collect();
            wm.add_matrix(s, Network::Significance, &[EventSpec::of(types)], &[]);
            obj_signs.push(s);
        }
        let mut pred_signs = vec![];
        for p in &domain.predicates {
            let s = wm.add_sign(&p.name, SignKind::Predicate);
            let roles: Vec<EventSpec> = p
                .params
                .iter()
                .map(|v| {
                    let r = wm.add_sign(&format!("{}{}", type_name(&v.ty), v.name), SignKind::Role);
                    EventSpec::of(vec![Link::any(r)])
                })
                .collect();
            wm.add_matrix(s, Network::Significance, &roles, &[]);
            pred_signs.push(s);
        }
        Builder {
            wm,
            obj_signs,
            pred_signs,
            atom_terms: Default::default(),
            role_var: vec![Default::default(); domain.actions.len()],
            action_signs: vec![SignId(0); domain.actions.len()],
        }
    }

    /// The planning agent's sign links to `I`, the others' to `They` (whose meaning lists them).
    pub fn agents(&mut self, agents: &[u32]) {
        let (i, they) = (self.wm.i, self.wm.they);
        for (k, &a) in agents.iter().enumerate() {
            let who = if k == 0 { i } else { they };
            self.wm.add_matrix(
                self.obj_signs[a as usize],
                Network::Meaning,
                &[EventSpec::of(vec![Link::any(who)])],
                &[],
            );
        }
        if agents.len() > 1 {
            let others: Vec<EventSpec> = agents[1..]
                .iter()
                .map(|&a| EventSpec::of(vec![Link::any(self.obj_signs[a as usize])]))
                .collect();
            self.wm.add_matrix(they, Network::Meaning, &others, &[]);
        }
    }

    fn lifted_atom(&mut self, a: &LAtom, roles: &[SignId]) -> Link {
        let events: Vec<EventSpec> = a
            .args
            .iter()
            .map(|t| match *t {
                T::Var(v) => EventSpec::of(vec![Link::any(roles[v as usize])]),
                T::Obj(o) => EventSpec::of(vec![Link::any(self.obj_signs[o as usize])]),
            })
            .collect();
        let ps = self.pred_signs[a.pred as usize];
        let m = self.wm.add_matrix(ps, Network::Significance, &events, &[]);
        self.atom_terms.insert(m, (a.pred, a.args.clone()));
        Link::to(ps, m)
    }

    /// The significance of an action sign for one disjunct of its precondition: a scenario
    /// whose roles are the parameters, cause = the conditions, effect = the plain effects.
    pub fn action_significance(
        &mut self,
        a: &ActionSchema,
        si: usize,
        lits: &[Lit],
        vars: &[Vec<String>],
        ctx: &Ctx,
    ) -> MatrixId {
        let sign = self.wm.add_sign(&a.name, SignKind::Action);
        self.action_signs[si] = sign;
        let mut roles = vec![];
        for (i, ty) in vars.iter().enumerate() {
            let vname = a
                .params
                .get(i)
                .map(|p| p.name.clone())
                .unwrap_or_else(|| format!("?e{i}"));
            let r = self.wm.add_sign(&format!("{}{}", type_name(ty), vname), SignKind::Role);
            if i < a.params.len() {
                self.role_var[si].insert(r, i as u32);
            }
            roles.push(r);
        }
        let mut cause = vec![EventSpec::of(
            roles[..a.params.len()].iter().map(|&r| Link::any(r)).collect(),
        )];
        for l in lits {
            match l {
                Lit::Pos(at) => cause.push(EventSpec::of(vec![self.lifted_atom(at, &roles)])),
                Lit::Neg(at) => cause.push(EventSpec::not(vec![self.lifted_atom(at, &roles)])),
                Lit::Eq(..) | Lit::Neq(..) => {}
            }
        }
        let mut effect = vec![];
        let plain: Vec<&Effect> = match &a.effect {
            Effect::And(es) => es.iter().collect(),
            e => vec![e],
        };
        let scope: Vec<(String, u32)> = a
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| (p.name.clone(), i as u32))
            .collect();
        for e in plain {
            if let Effect::Add(at) | Effect::Del(at) = e {
                let Some(pred) = ctx.preds.get(&at.pred).copied() else {
                    continue;
                };
                let args: Option<Vec<T>> = at
                    .args
                    .iter()
                    .map(|t| match t {
                        Term::Var(v) => scope.iter().find(|(n, _)| n == v).map(|(_, i)| T::Var(*i)),
                        Term::Const(c) => ctx.objects.index.get(c).map(|&o| T::Obj(o)),
                    })
                    .collect();
                let Some(args) = args else { continue };
                let link = self.lifted_atom(&LAtom { pred, args }, &roles);
                effect.push(EventSpec {
                    links: vec![link],
                    negated: matches!(e, Effect::Del(_)),
                });
            }
        }
        self.wm.add_matrix(sign, Network::Significance, &cause, &effect)
    }

    /// The action significances that mention predicate `pred`: activity spread upward.
    pub fn action_significances_using(&self, pred: u32) -> Vec<MatrixId> {
        self.wm
            .spread_up(self.pred_signs[pred as usize], Network::Significance, 1)
            .matrices
            .into_iter()
            .filter(|&m| self.wm.sign(self.wm.matrix(m).sign).kind == SignKind::Action)
            .collect()
    }

    fn fact_meaning(&mut self, pred: u32, args: &[u32]) -> MatrixId {
        let events: Vec<EventSpec> = args
            .iter()
            .map(|&o| EventSpec::of(vec![Link::any(self.obj_signs[o as usize])]))
            .collect();
        self.wm
            .add_matrix(self.pred_signs[pred as usize], Network::Meaning, &events, &[])
    }
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble(
    mut b: Builder,
    domain: &Domain,
    problem: &Problem,
    ctx: &Ctx,
    atoms: &Atoms,
    init_atoms: &[u32],
    fluent: &[bool],
    variants: &[Variant],
    pending: Vec<Pending>,
    pending_axioms: Vec<PendingAxiom>,
    agents: Vec<u32>,
    caps: &Caps,
) -> Result<GroundTask, PddlError> {
    let init_set: FxHashSet<u32> = init_atoms.iter().copied().collect();
    // Fact meanings: every reachable atom of a fluent predicate is a fact with an id; static
    // atoms of the start situation get a meaning too (the start situation names them).
    let mut fact_of_atom: Vec<Option<u32>> = vec![None; atoms.list.len()];
    let mut meaning_of_atom: FxHashMap<u32, MatrixId> = Default::default();
    let mut facts = vec![];
    let mut fact_pred: Vec<u32> = vec![];
    let mut static_facts = 0;
    for (i, (pred, args)) in atoms.list.iter().enumerate() {
        ctx.budget.tick()?;
        if !atoms.reachable[i] {
            continue;
        }
        if fluent[*pred as usize] {
            let m = b.fact_meaning(*pred, args);
            meaning_of_atom.insert(i as u32, m);
            fact_of_atom[i] = Some(facts.len() as u32);
            fact_pred.push(*pred);
            facts.push(Fact {
                pred: b.wm.symbols.intern(&domain.predicates[*pred as usize].name),
                args: args
                    .iter()
                    .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
                    .collect(),
                matrix: m,
            });
        } else if init_set.contains(&(i as u32)) {
            static_facts += 1;
            let m = b.fact_meaning(*pred, args);
            meaning_of_atom.insert(i as u32, m);
        }
    }
    let fid = |a: u32| fact_of_atom[a as usize];
    let axioms = axioms_of(domain, ctx, &pending_axioms, &fid, &fact_pred);

    // Goal: a conjunction, or (for disjunctive goals) hidden goal actions.
    let mut scratch = vec![];
    let mut env = Env {
        scope: vec![],
        vars: &mut scratch,
        lift: false,
    };
    let mut disjuncts: Vec<(Vec<u32>, Vec<u32>)> = vec![];
    for d in dnf(&problem.goal, false, &mut env, ctx, problem.pos)? {
        let (mut pos, mut neg) = (vec![], vec![]);
        let mut possible = true;
        for l in &d {
            match l {
                Lit::Pos(a) | Lit::Neg(a) => {
                    let args: Vec<u32> = a.args.iter().map(|t| if let T::Obj(o) = t { *o } else { 0 }).collect();
                    let positive = matches!(l, Lit::Pos(_));
                    let atom = atoms.get(a.pred, &args);
                    if fluent[a.pred as usize] {
                        match (atom.and_then(fid), positive) {
                            (Some(f), true) => pos.push(f),
                            (Some(f), false) => neg.push(f),
                            (None, true) => possible = false,
                            (None, false) => {}
                        }
                    } else {
                        possible &= atom.is_some_and(|i| init_set.contains(&i)) == positive;
                    }
                }
                Lit::Eq(..) | Lit::Neq(..) => {}
            }
        }
        if possible {
            pos.sort_unstable();
            pos.dedup();
            neg.sort_unstable();
            neg.dedup();
            disjuncts.push((pos, neg));
        }
    }
    let trivially_unsolvable = disjuncts.is_empty();

    let mut costs = super::costs::ActionCosts::new(domain, problem, &ctx.objects);
    let mut actions: Vec<GroundAction> = vec![];
    type Key = (u32, Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>);
    let mut seen_actions: FxHashSet<Key> = FxHashSet::default();
    for p in pending {
        ctx.budget.tick()?;
        let v = &variants[p.variant as usize];
        let schema = &domain.actions[v.schema as usize];
        let pre: Option<Vec<u32>> = p.pre.iter().map(|&a| fid(a)).collect();
        let Some(mut pre) = pre else { continue };
        pre.sort_unstable();
        pre.dedup();
        let mut pre_neg: Vec<u32> = p.pre_neg.iter().filter_map(|&a| fid(a)).collect();
        pre_neg.sort_unstable();
        pre_neg.dedup();
        if pre.iter().any(|f| pre_neg.binary_search(f).is_ok()) {
            continue; // contradictory condition
        }
        // A conditional effect whose condition static facts decided true (maintenance's
        // `(when (at ?plane ?day ?airport) (done ?plane))`) is an effect like the others: kept
        // conditional it would cost a test at every step and keep mutexes and the agenda away.
        let (always, cond): (Vec<_>, Vec<_>) = p
            .cond
            .iter()
            .filter_map(|c| to_cond(c, &fid))
            .partition(|c| c.pre.is_empty() && c.pre_neg.is_empty());
        let mut add: Vec<u32> = p.add.iter().filter_map(|&a| fid(a)).collect();
        add.extend(always.iter().flat_map(|c| c.add.iter().copied()));
        add.sort_unstable();
        add.dedup();
        let mut del: Vec<u32> = p.del.iter().filter_map(|&a| fid(a)).collect();
        del.extend(always.iter().flat_map(|c| c.del.iter().copied()));
        del.sort_unstable();
        del.dedup();
        // Deletes come before adds, so an atom both deleted and added stays true.
        del.retain(|f| add.binary_search(f).is_err());
        // Adding what the condition already requires changes nothing — unless a conditional
        // effect deletes it, which the add (applied after deletes) must override.
        add.retain(|f| pre.binary_search(f).is_err() || cond.iter().any(|c| c.del.contains(f)));
        if add.is_empty() && del.is_empty() && cond.iter().all(|c| c.add.is_empty() && c.del.is_empty()) {
            continue;
        }
        if cond.is_empty()
            && !seen_actions.insert((
                v.schema,
                p.args.clone(),
                pre.clone(),
                pre_neg.clone(),
                add.clone(),
                del.clone(),
            ))
        {
            continue; // the same ground action from another disjunct of the precondition
        }
        // A cost function without a value for these objects: never validly applied.
        let Some(cost) = costs.of(v.schema, &p.args) else {
            continue;
        };
        if !caps.is_empty() {
            let mut broken = false;
            for &a in p.add.iter().chain(p.cond.iter().flat_map(|c| c.2.iter())) {
                let (pr, args) = &atoms.list[a as usize];
                broken |= caps.forbids(problem, ctx, atoms, &init_set, *pr, args)?;
            }
            if broken {
                continue;
            }
        }
        let agent = match schema.agent_param {
            Some(i) => Some(p.args[i]),
            None => p.args.iter().copied().find(|o| agents.contains(o)),
        };
        // The meaning: the variant's significance with roles bound to objects and lifted
        // atoms bound to fact meanings.
        let si = v.schema as usize;
        let binding = &p.args;
        let matrix = {
            let atom_terms = &b.atom_terms;
            let role_var = &b.role_var[si];
            let obj_signs = &b.obj_signs;
            let mut unresolved: Vec<(u32, Vec<u32>)> = vec![];
            let mut links: FxHashMap<Link, Link> = Default::default();
            let sig_links: Vec<Link> =
                b.wm.cause(v.matrix)
                    .chain(b.wm.effect(v.matrix))
                    .flat_map(|(ls, _)| ls.iter().copied())
                    .collect();
            for l in sig_links {
                let to = if let Some(m) = l.matrix {
                    let (pred, terms) = &atom_terms[&m];
                    let args: Vec<u32> = terms
                        .iter()
                        .map(|t| match *t {
                            T::Obj(o) => o,
                            T::Var(x) => binding.get(x as usize).copied().unwrap_or(u32::MAX),
                        })
                        .collect();
                    match atoms.get(*pred, &args).and_then(|a| meaning_of_atom.get(&a)) {
                        Some(&fm) => Link::to(l.sign, fm),
                        None => {
                            unresolved.push((*pred, args));
                            Link::any(l.sign)
                        }
                    }
                } else {
                    match role_var.get(&l.sign) {
                        Some(&x) => Link::any(obj_signs[binding[x as usize] as usize]),
                        None => l,
                    }
                };
                links.insert(l, to);
            }
            let owner = b.action_signs[si];
            b.wm.instantiate(v.matrix, owner, |l| links.get(l).copied().unwrap_or(*l))
        };
        let name = b.wm.symbols.intern(&schema.name);
        let args: Box<[_]> = p
            .args
            .iter()
            .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
            .collect();
        let agent = agent.map(|o| b.wm.symbols.intern(&ctx.objects.names[o as usize]));
        actions.push(GroundAction {
            schema: v.schema,
            name,
            args,
            agent,
            pre,
            pre_neg,
            add,
            del,
            cond,
            matrix,
            hidden: false,
            cost,
        });
    }

    let (goal, goal_neg) = if disjuncts.len() == 1 {
        disjuncts.pop().unwrap()
    } else if disjuncts.is_empty() {
        (vec![], vec![])
    } else {
        // A disjunctive goal: one hidden action per alternative achieves a "goal" fact. Their
        // names hold a space, so no PDDL name (an atom ends at a space) can be theirs.
        let gs = b.wm.add_sign(GOAL_REACHED, SignKind::Predicate);
        let gm = b.wm.add_matrix(gs, Network::Meaning, &[], &[]);
        let g = facts.len() as u32;
        let gsym = b.wm.symbols.intern(GOAL_REACHED);
        facts.push(Fact {
            pred: gsym,
            args: Box::new([]),
            matrix: gm,
        });
        let reach = b.wm.add_sign(REACH_GOAL, SignKind::Action);
        for (pos, neg) in disjuncts {
            let m =
                b.wm.add_matrix(reach, Network::Meaning, &[], &[EventSpec::of(vec![Link::to(gs, gm)])]);
            actions.push(GroundAction {
                schema: u32::MAX,
                name: b.wm.symbols.intern(REACH_GOAL),
                args: Box::new([]),
                agent: None,
                pre: pos,
                pre_neg: neg,
                add: vec![g],
                del: vec![],
                cond: vec![],
                matrix: m,
                hidden: true,
                cost: 0,
            });
        }
        (vec![g], vec![])
    };

    let mut init: Vec<u32> = init_atoms.iter().filter_map(|&a| fid(a)).collect();
    if !axioms.is_empty() {
        let mut bits = from_facts(&init, words_for(facts.len()));
        axioms.derive(&mut bits);
        init = true_facts(&bits).collect();
    }
    init.sort_unstable();
    init.dedup();
    let start_sign =
        b.wm.add_sign(&format!("situation-start-{}", problem.name), SignKind::Situation);
    let mut start_events: Vec<EventSpec> = vec![];
    let mut seen_atoms = FxHashSet::default();
    for &a in init_atoms {
        if seen_atoms.insert(a) {
            let (pred, _) = &atoms.list[a as usize];
            if let Some(&m) = meaning_of_atom.get(&a) {
                start_events.push(EventSpec::of(vec![Link::to(b.pred_signs[*pred as usize], m)]));
            }
        }
    }
    let start_situation = b.wm.add_matrix(start_sign, Network::Meaning, &start_events, &[]);
    let goal_sign =
        b.wm.add_sign(&format!("situation-goal-{}", problem.name), SignKind::Situation);
    let goal_events: Vec<EventSpec> = goal
        .iter()
        .map(|&f| {
            EventSpec::of(vec![Link::to(
                b.wm.matrix(facts[f as usize].matrix).sign,
                facts[f as usize].matrix,
            )])
        })
        .chain(goal_neg.iter().map(|&f| {
            EventSpec::not(vec![Link::to(
                b.wm.matrix(facts[f as usize].matrix).sign,
                facts[f as usize].matrix,
            )])
        }))
        .collect();
    let goal_situation = b.wm.add_matrix(goal_sign, Network::Meaning, &goal_events, &[]);
    let agent_syms = agents
        .iter()
        .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
        .collect();
    Ok(GroundTask {
        domain: domain.name.clone(),
        problem: problem.name.clone(),
        model: b.wm,
        facts,
        actions,
        init,
        goal,
        goal_neg,
        start_situation,
        goal_situation,
        agents: agent_syms,
        trivially_unsolvable,
        static_facts,
        axioms,
    })
}

/// The ground rules with fact ids (a rule whose condition can never hold is dropped), each
/// derived fact at its predicate's stratum.
fn axioms_of(
    domain: &Domain,
    ctx: &Ctx,
    pending: &[PendingAxiom],
    fid: &dyn Fn(u32) -> Option<u32>,
    fact_pred: &[u32],
) -> Axioms {
    if pending.is_empty() {
        return Axioms::default();
    }
    let mut stratum: Vec<Option<u32>> = vec![None; domain.predicates.len()];
    for ax in &domain.axioms {
        if let Some(&p) = ctx.preds.get(&ax.pred) {
            stratum[p as usize] = Some(ax.stratum);
        }
    }
    let rules: Vec<AxiomRule> = pending
        .iter()
        .filter_map(|p| {
            Some(AxiomRule {
                head: fid(p.head)?,
                pre: p.pre.iter().map(|&a| fid(a)).collect::<Option<Vec<u32>>>()?,
                pre_neg: p.pre_neg.iter().filter_map(|&a| fid(a)).collect(),
            })
        })
        .collect();
    Axioms::new(rules, &|f| stratum[fact_pred[f as usize] as usize], fact_pred.len())
}
