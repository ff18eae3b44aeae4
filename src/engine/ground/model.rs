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
use crate::engine::symbol::Sym;
use crate::engine::task::{Fact, GroundAction, GroundTask};
use rustc_hash::{FxHashMap, FxHashSet};
use smallvec::SmallVec;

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

/// What grounding found: the input of [`assemble`].
pub(crate) struct Grounded<'g> {
    pub atoms: &'g Atoms,
    pub init_atoms: &'g [u32],
    pub variants: &'g [Variant],
    pub pending: Vec<Pending>,
    pub pending_axioms: Vec<PendingAxiom>,
    pub agents: Vec<u32>,
    pub caps: &'g Caps,
}

/// The facts of a task: every reachable atom of a fluent predicate is a fact with an id;
/// static atoms of the start situation get a meaning too (the start situation names them).
struct FactTable {
    fact_of_atom: Vec<Option<u32>>,
    meaning_of_atom: FxHashMap<u32, MatrixId>,
    facts: Vec<Fact>,
    fact_pred: Vec<u32>,
    static_facts: usize,
}

impl FactTable {
    fn fact(&self, atom: u32) -> Option<u32> {
        self.fact_of_atom[atom as usize]
    }
}

/// What every phase of assembling reads.
struct Assembly<'a> {
    domain: &'a Domain,
    problem: &'a Problem,
    ctx: &'a Ctx<'a>,
    g: &'a Grounded<'a>,
    init_set: FxHashSet<u32>,
}

/// Builds the ground task: its facts, rules, goal, actions and situations, with their
/// meanings in the world model of `b`.
pub(crate) fn assemble(
    mut b: Builder,
    domain: &Domain,
    problem: &Problem,
    ctx: &Ctx,
    mut g: Grounded,
) -> Result<GroundTask, PddlError> {
    let pending = std::mem::take(&mut g.pending);
    let asm = Assembly {
        domain,
        problem,
        ctx,
        g: &g,
        init_set: g.init_atoms.iter().copied().collect(),
    };
    let mut table = asm.facts(&mut b)?;
    let fid = |a: u32| table.fact_of_atom[a as usize];
    let axioms = axioms_of(domain, ctx, &g.pending_axioms, &fid, &table.fact_pred);
    let disjuncts = asm.goal_disjuncts(&table)?;
    let trivially_unsolvable = disjuncts.is_empty();
    let mut actions = asm.actions(&mut b, &table, pending)?;
    let (goal, goal_neg) = goal_facts(&mut b, &mut table.facts, &mut actions, disjuncts);
    let mut init: Vec<u32> = g.init_atoms.iter().filter_map(|&a| table.fact(a)).collect();
    if !axioms.is_empty() {
        let mut bits = from_facts(&init, words_for(table.facts.len()));
        axioms.derive(&mut bits);
        init = true_facts(&bits).collect();
    }
    init.sort_unstable();
    init.dedup();
    let (start_situation, goal_situation) = asm.situations(&mut b, &table, &goal, &goal_neg);
    let agents = g
        .agents
        .iter()
        .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
        .collect();
    Ok(GroundTask {
        domain: domain.name.clone(),
        problem: problem.name.clone(),
        model: b.wm,
        facts: table.facts,
        actions,
        init,
        goal,
        goal_neg,
        start_situation,
        goal_situation,
        agents,
        trivially_unsolvable,
        static_facts: table.static_facts,
        axioms,
    })
}

impl Assembly<'_> {
    fn facts(&self, b: &mut Builder) -> Result<FactTable, PddlError> {
        let (domain, ctx, atoms) = (self.domain, self.ctx, self.g.atoms);
        let mut t = FactTable {
            fact_of_atom: vec![None; atoms.list.len()],
            meaning_of_atom: Default::default(),
            facts: vec![],
            fact_pred: vec![],
            static_facts: 0,
        };
        for (i, (pred, args)) in atoms.list.iter().enumerate() {
            ctx.budget.tick()?;
            if !atoms.is_reached(i as u32) {
                continue;
            }
            if ctx.fluent[*pred as usize] {
                let m = b.fact_meaning(*pred, args);
                t.meaning_of_atom.insert(i as u32, m);
                t.fact_of_atom[i] = Some(t.facts.len() as u32);
                t.fact_pred.push(*pred);
                t.facts.push(Fact {
                    pred: b.wm.symbols.intern(&domain.predicates[*pred as usize].name),
                    args: args
                        .iter()
                        .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
                        .collect(),
                    matrix: m,
                });
            } else if self.init_set.contains(&(i as u32)) {
                t.static_facts += 1;
                let m = b.fact_meaning(*pred, args);
                t.meaning_of_atom.insert(i as u32, m);
            }
        }
        Ok(t)
    }

    /// The goal's alternatives (one for a conjunction) as positive and negative facts; an
    /// alternative no reachable fact can meet is left out.
    fn goal_disjuncts(&self, table: &FactTable) -> Result<Vec<Alternative>, PddlError> {
        let (ctx, atoms) = (self.ctx, self.g.atoms);
        let mut scratch = vec![];
        let mut env = Env {
            scope: vec![],
            vars: &mut scratch,
            lift: false,
        };
        let mut disjuncts = vec![];
        for d in dnf(&self.problem.goal, false, &mut env, ctx, self.problem.pos)? {
            let (mut pos, mut neg) = (vec![], vec![]);
            let mut possible = true;
            for l in &d {
                let (Lit::Pos(a) | Lit::Neg(a)) = l else { continue };
                let args: Vec<u32> = a.args.iter().map(|t| if let T::Obj(o) = t { *o } else { 0 }).collect();
                let positive = matches!(l, Lit::Pos(_));
                let atom = atoms.get(a.pred, &args);
                if ctx.fluent[a.pred as usize] {
                    match (atom.and_then(|a| table.fact(a)), positive) {
                        (Some(f), true) => pos.push(f),
                        (Some(f), false) => neg.push(f),
                        (None, true) => possible = false,
                        (None, false) => {}
                    }
                } else {
                    possible &= atom.is_some_and(|i| self.init_set.contains(&i)) == positive;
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
        Ok(disjuncts)
    }

    /// The ground actions of the pending instances, each once.
    fn actions(
        &self,
        b: &mut Builder,
        table: &FactTable,
        mut pending: Vec<Pending>,
    ) -> Result<Vec<GroundAction>, PddlError> {
        let mut costs = super::costs::ActionCosts::new(self.domain, self.problem, &self.ctx.objects);
        let mut actions: Vec<GroundAction> = vec![];
        let mut seen = Seen::default();
        // Taken from the back so the pending list's room is given back as the actions grow
        // (on tasks with half a million actions it is tens of megabytes).
        pending.reverse();
        while let Some(p) = pending.pop() {
            self.ctx.budget.tick()?;
            if let Some(a) = self.action(b, table, &mut costs, &mut seen, &actions, &p)? {
                actions.push(a);
            }
            if pending.capacity() > 1024 && pending.len() < pending.capacity() / 4 {
                pending.shrink_to_fit();
            }
        }
        Ok(actions)
    }

    /// The ground action of `p`; `None` when it can never apply, changes nothing, is one
    /// already seen, or breaks an agent's capabilities.
    fn action(
        &self,
        b: &mut Builder,
        table: &FactTable,
        costs: &mut super::costs::ActionCosts,
        seen: &mut Seen,
        actions: &[GroundAction],
        p: &Pending,
    ) -> Result<Option<GroundAction>, PddlError> {
        let (problem, ctx, atoms) = (self.problem, self.ctx, self.g.atoms);
        let fid = |a: u32| table.fact(a);
        let v = &self.g.variants[p.variant as usize];
        let schema = &self.domain.actions[v.schema as usize];
        let pre: Option<Vec<u32>> = p.pre.iter().map(|&a| fid(a)).collect();
        let Some(mut pre) = pre else { return Ok(None) };
        pre.sort_unstable();
        pre.dedup();
        let mut pre_neg: Vec<u32> = p.pre_neg.iter().filter_map(|&a| fid(a)).collect();
        pre_neg.sort_unstable();
        pre_neg.dedup();
        if pre.iter().any(|f| pre_neg.binary_search(f).is_ok()) {
            return Ok(None); // contradictory condition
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
            return Ok(None);
        }
        // A cost function without a value for these objects: never validly applied.
        let Some(cost) = costs.of(v.schema, &p.args) else {
            return Ok(None);
        };
        let caps = self.g.caps;
        if !caps.is_empty() {
            for &a in p.add.iter().chain(p.cond.iter().flat_map(|c| c.2.iter())) {
                let (pr, args) = &atoms.list[a as usize];
                if caps.forbids(problem, ctx, atoms, &self.init_set, *pr, args)? {
                    return Ok(None);
                }
            }
        }
        let agent = match schema.agent_param {
            Some(i) => Some(p.args[i]),
            None => p.args.iter().copied().find(|o| self.g.agents.contains(o)),
        };
        let args: Box<[_]> = p
            .args
            .iter()
            .map(|&o| b.wm.symbols.intern(&ctx.objects.names[o as usize]))
            .collect();
        // The same ground action from another disjunct of the precondition is made once.
        if cond.is_empty() && !seen.insert((v.schema, &args, &pre, &pre_neg, &add, &del), actions) {
            return Ok(None);
        }
        let matrix = self.action_meaning(b, table, v, &p.args);
        Ok(Some(GroundAction {
            schema: v.schema,
            name: b.wm.symbols.intern(&schema.name),
            args,
            agent: agent.map(|o| b.wm.symbols.intern(&ctx.objects.names[o as usize])),
            pre,
            pre_neg,
            add,
            del,
            cond,
            matrix,
            hidden: false,
            cost,
        }))
    }

    /// The meaning of a ground action: the variant's significance with roles bound to
    /// objects and lifted atoms bound to fact meanings.
    fn action_meaning(&self, b: &mut Builder, table: &FactTable, v: &Variant, binding: &[u32]) -> MatrixId {
        let si = v.schema as usize;
        let atom_terms = &b.atom_terms;
        let role_var = &b.role_var[si];
        let obj_signs = &b.obj_signs;
        let owner = b.action_signs[si];
        let (atoms, facts) = (self.g.atoms, table);
        let bind = |l: &Link| -> Link {
            if let Some(m) = l.matrix {
                let (pred, terms) = &atom_terms[&m];
                let args: SmallVec<[u32; 8]> = terms
                    .iter()
                    .map(|t| match *t {
                        T::Obj(o) => o,
                        T::Var(x) => binding.get(x as usize).copied().unwrap_or(u32::MAX),
                    })
                    .collect();
                match atoms.get(*pred, &args).and_then(|a| facts.meaning_of_atom.get(&a)) {
                    Some(&fm) => Link::to(l.sign, fm),
                    None => Link::any(l.sign),
                }
            } else {
                match role_var.get(&l.sign) {
                    Some(&x) => Link::any(obj_signs[binding[x as usize] as usize]),
                    None => *l,
                }
            }
        };
        b.wm.instantiate(v.matrix, owner, bind)
    }

    /// The start and goal situations' meanings.
    fn situations(&self, b: &mut Builder, table: &FactTable, goal: &[u32], goal_neg: &[u32]) -> (MatrixId, MatrixId) {
        let problem = self.problem;
        let start_sign =
            b.wm.add_sign(&format!("situation-start-{}", problem.name), SignKind::Situation);
        let mut start_events: Vec<EventSpec> = vec![];
        let mut seen_atoms = FxHashSet::default();
        for &a in self.g.init_atoms {
            if seen_atoms.insert(a) {
                let (pred, _) = &self.g.atoms.list[a as usize];
                if let Some(&m) = table.meaning_of_atom.get(&a) {
                    start_events.push(EventSpec::of(vec![Link::to(b.pred_signs[*pred as usize], m)]));
                }
            }
        }
        let start = b.wm.add_matrix(start_sign, Network::Meaning, &start_events, &[]);
        let goal_sign =
            b.wm.add_sign(&format!("situation-goal-{}", problem.name), SignKind::Situation);
        let facts = &table.facts;
        let event = |b: &Builder, f: u32| {
            let m = facts[f as usize].matrix;
            vec![Link::to(b.wm.matrix(m).sign, m)]
        };
        let goal_events: Vec<EventSpec> = goal
            .iter()
            .map(|&f| EventSpec::of(event(b, f)))
            .chain(goal_neg.iter().map(|&f| EventSpec::not(event(b, f))))
            .collect();
        let goal = b.wm.add_matrix(goal_sign, Network::Meaning, &goal_events, &[]);
        (start, goal)
    }
}

/// One alternative of the goal: the facts that must hold and those that must not.
type Alternative = (Vec<u32>, Vec<u32>);

/// The ground actions made so far, by their identity (schema, arguments, conditions and
/// effects): the table holds each action's hash and index; the identity is read from the
/// action.
#[derive(Default)]
struct Seen(hashbrown::HashTable<(u64, u32)>);

/// What makes two ground actions the same one.
type ActionKey<'a> = (u32, &'a [Sym], &'a [u32], &'a [u32], &'a [u32], &'a [u32]);

impl Seen {
    fn key(a: &GroundAction) -> ActionKey<'_> {
        (a.schema, &a.args, &a.pre, &a.pre_neg, &a.add, &a.del)
    }

    /// Records the action `key` names, which will be `actions[actions.len()]`; false if an
    /// equal one is among `actions` already.
    fn insert(&mut self, key: ActionKey, actions: &[GroundAction]) -> bool {
        use std::hash::{Hash, Hasher};
        let mut h = rustc_hash::FxHasher::default();
        key.hash(&mut h);
        let hash = h.finish();
        let same = |&(h, i): &(u64, u32)| h == hash && Self::key(&actions[i as usize]) == key;
        match self.0.entry(hash, same, |&(h, _)| h) {
            hashbrown::hash_table::Entry::Occupied(_) => false,
            hashbrown::hash_table::Entry::Vacant(v) => {
                v.insert((hash, actions.len() as u32));
                true
            }
        }
    }
}

/// The goal's facts. A disjunctive goal gets one hidden action per alternative, each
/// achieving a "goal" fact, which is then the goal.
fn goal_facts(
    b: &mut Builder,
    facts: &mut Vec<Fact>,
    actions: &mut Vec<GroundAction>,
    mut disjuncts: Vec<Alternative>,
) -> Alternative {
    if disjuncts.len() == 1 {
        return disjuncts.pop().expect("one alternative");
    }
    if disjuncts.is_empty() {
        return (vec![], vec![]);
    }
    // Their names hold a space, so no PDDL name (an atom ends at a space) can be theirs.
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
