//! Grounding: a PDDL task becomes a sign world model and a [`GroundTask`].
//!
//! Action meanings are instantiated only as activity spreading from the start situation
//! reaches them (relaxed reachability): an action variant is (re)considered only when one of
//! the predicate signs its significance links to gained new reachable facts, and its roles are
//! bound by joining those facts, never by a cartesian product over all objects.

mod costs;
mod model;
pub mod normal;
mod universals;

use super::budget::{Budget, Exhausted};
use super::pddl::ast::{ActionSchema, Domain, Effect, Formula, Problem, Term, TypedName};
use super::pddl::{PddlError, Pos};
use super::sign::MatrixId;
use super::task::{CondEffect, GroundTask};
use normal::{Env, LAtom, Lit, Names, T, dnf};
use rustc_hash::{FxHashMap, FxHashSet};
use smallvec::SmallVec;

/// Upper bound on ground actions; beyond it grounding stops with a clear error.
pub const MAX_GROUND_ACTIONS: usize = 2_000_000;

pub(crate) struct Objects {
    pub names: Vec<String>,
    pub types: Vec<Vec<String>>,
    pub index: FxHashMap<String, u32>,
}

struct Ctx<'a> {
    domain: &'a Domain,
    budget: &'a Budget<'a>,
    objects: Objects,
    preds: FxHashMap<String, u32>,
    type_cache: std::cell::RefCell<FxHashMap<Vec<String>, Vec<u32>>>,
    /// Per predicate: does some action change it.
    fluent: Vec<bool>,
    /// Per static predicate: the argument lists its start-situation atoms have.
    static_init: Vec<FxHashSet<Box<[u32]>>>,
}

impl Names for Ctx<'_> {
    fn pred(&self, name: &str, pos: Pos) -> Result<u32, PddlError> {
        self.preds
            .get(name)
            .copied()
            .ok_or_else(|| PddlError::invalid(pos, format!("unknown predicate '{name}'")))
    }
    fn object(&self, name: &str, pos: Pos) -> Result<u32, PddlError> {
        self.objects
            .index
            .get(name)
            .copied()
            .ok_or_else(|| PddlError::invalid(pos, format!("unknown object '{name}'")))
    }
    fn objects_of(&self, ty: &[String]) -> Vec<u32> {
        if let Some(v) = self.type_cache.borrow().get(ty) {
            return v.clone();
        }
        let want = ty.to_vec();
        let v: Vec<u32> = (0..self.objects.names.len() as u32)
            .filter(|&o| self.domain.fits(&self.objects.types[o as usize], &want))
            .collect();
        self.type_cache.borrow_mut().insert(want, v.clone());
        v
    }
    fn budget(&self) -> &Budget<'_> {
        self.budget
    }
    fn static_truth(&self, pred: u32, args: &[u32]) -> Option<bool> {
        if self.fluent.get(pred as usize).copied().unwrap_or(true) {
            return None;
        }
        Some(self.static_init[pred as usize].contains(args))
    }
}

/// One effect of a schema, flattened: under `forall` variables and a `when` condition.
struct FlatEffect {
    forall: Vec<TypedName>,
    cond: Vec<Formula>,
    add: bool,
    atom: super::pddl::ast::Atom,
}

fn flatten(e: &Effect, forall: &mut Vec<TypedName>, cond: &mut Vec<Formula>, out: &mut Vec<FlatEffect>) {
    match e {
        Effect::And(es) => es.iter().for_each(|x| flatten(x, forall, cond, out)),
        Effect::Add(a) | Effect::Del(a) => out.push(FlatEffect {
            forall: forall.clone(),
            cond: cond.clone(),
            add: matches!(e, Effect::Add(_)),
            atom: a.clone(),
        }),
        Effect::Forall(vs, x) => {
            let n = forall.len();
            forall.extend(vs.iter().cloned());
            flatten(x, forall, cond, out);
            forall.truncate(n);
        }
        Effect::When(c, x) => {
            cond.push(c.clone());
            flatten(x, forall, cond, out);
            cond.pop();
        }
        Effect::Cost(_) => {}
    }
}

/// Most bindings of a schema's parameters a too-large precondition is split into.
const MAX_SPLIT: usize = 4096;

/// A condition too large to expand lifted, expanded once per binding of the variables that
/// static atoms in it read (as Fast Downward's translator instantiates first): each binding
/// decides those atoms, so `(forall (?l) (imply (needs ?c ?l) (done ?l)))` becomes the few
/// `(done l)` of that `?c`. The variables are the `params` and the existentials at the top
/// of `body` (which become variables of the rule after the parameters). Each disjunct keeps
/// its binding as equalities. When no such variable reads a static atom, or there are too
/// many bindings, the lifted expansion's `refusal` stands.
fn split_on_static_params(
    params: &[TypedName],
    body: &Formula,
    pos: Pos,
    vars: &mut Vec<Vec<String>>,
    ctx: &Ctx,
    refusal: PddlError,
) -> Result<Vec<Vec<Lit>>, PddlError> {
    let (outer, core) = pull_exists(body, params);
    if outer.iter().any(|v| ctx.objects_of(&v.ty).is_empty()) {
        // An existential over an empty type at the top of the condition: it never holds.
        return Ok(vec![]);
    }
    let all: Vec<TypedName> = params.iter().chain(&outer).cloned().collect();
    vars.truncate(params.len());
    vars.extend(outer.iter().map(|v| v.ty.clone()));
    let scope: Vec<(String, T)> = all
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.clone(), T::Var(i as u32)))
        .collect();
    let mut read = FxHashSet::default();
    static_vars(&core, ctx, &mut read);
    let split: Vec<usize> = (0..all.len())
        .filter(|&i| read.contains(all[i].name.as_str()))
        .collect();
    let typed: Vec<TypedName> = split.iter().map(|&i| all[i].clone()).collect();
    let count = typed
        .iter()
        .map(|v| ctx.objects_of(&v.ty).len())
        .try_fold(1usize, |n, k| n.checked_mul(k));
    if split.is_empty() || count.is_none_or(|n| n > MAX_SPLIT) {
        return Err(refusal);
    }
    let combos = normal::combos(&typed, ctx)?;
    let mut out = vec![];
    for combo in combos {
        let mut scope = scope.clone();
        for (&i, &o) in split.iter().zip(&combo) {
            scope[i].1 = T::Obj(o);
        }
        let mut env = Env {
            scope,
            vars: &mut *vars,
            lift: true,
        };
        for mut lits in dnf(&core, false, &mut env, ctx, pos)? {
            for (&i, &o) in split.iter().zip(&combo) {
                lits.push(Lit::Eq(T::Var(i as u32), T::Obj(o)));
            }
            out.push(lits);
            if out.len() > normal::MAX_DISJUNCTS {
                return Err(normal::too_many(pos));
            }
        }
    }
    Ok(out)
}

/// `(and A (exists (?x) B))` as `?x` and `(and A B)`: the existentials at the top of a
/// condition, through conjunctions, with what they quantify. A variable named like one
/// already taken stays where it is.
fn pull_exists(f: &Formula, taken: &[TypedName]) -> (Vec<TypedName>, Formula) {
    fn go(f: &Formula, names: &mut Vec<String>, out: &mut Vec<TypedName>) -> Formula {
        match f {
            Formula::Exists(vs, g) if vs.iter().all(|v| !names.contains(&v.name)) => {
                names.extend(vs.iter().map(|v| v.name.clone()));
                out.extend(vs.iter().cloned());
                go(g, names, out)
            }
            Formula::And(gs) => Formula::And(gs.iter().map(|g| go(g, names, out)).collect()),
            other => other.clone(),
        }
    }
    let mut names: Vec<String> = taken.iter().map(|v| v.name.clone()).collect();
    let mut out = vec![];
    let core = go(f, &mut names, &mut out);
    (out, core)
}

/// Alternatives of a condition, each a conjunction of literals.
type Disjuncts = Vec<Vec<Lit>>;

/// A condition over `params` as disjuncts of literals, its existentials lifted to variables
/// after the parameters (their types are the first result); a condition too large for that
/// is split over the bindings its static atoms read.
fn lifted_disjuncts(
    params: &[TypedName],
    body: &Formula,
    pos: Pos,
    ctx: &Ctx,
) -> Result<(Vec<Vec<String>>, Disjuncts), PddlError> {
    let mut vars: Vec<Vec<String>> = params.iter().map(|p| p.ty.clone()).collect();
    let scope: Vec<(String, T)> = params
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.clone(), T::Var(i as u32)))
        .collect();
    let mut env = Env {
        scope,
        vars: &mut vars,
        lift: true,
    };
    let disjuncts = match dnf(body, false, &mut env, ctx, pos) {
        Ok(d) => d,
        Err(e @ PddlError::Unsupported { .. }) => split_on_static_params(params, body, pos, &mut vars, ctx, e)?,
        Err(e) => return Err(e),
    };
    Ok((vars, disjuncts))
}

/// The atoms of a variant's fluent literals under `binding`: (conditions, negated ones).
/// Static literals were decided when the binding was found.
fn fluent_conditions(lits: &[Lit], binding: &[u32], fluent: &[bool], atoms: &mut Atoms) -> (Vec<u32>, Vec<u32>) {
    let (mut pre, mut pre_neg) = (vec![], vec![]);
    for l in lits {
        let (Lit::Pos(a) | Lit::Neg(a)) = l else { continue };
        if !fluent[a.pred as usize] {
            continue;
        }
        let args: Vec<u32> = a
            .args
            .iter()
            .map(|&t| match t {
                T::Obj(o) => o,
                T::Var(x) => binding[x as usize],
            })
            .collect();
        let id = atoms.id(a.pred, &args);
        if matches!(l, Lit::Pos(_)) {
            pre.push(id);
        } else {
            pre_neg.push(id);
        }
    }
    (pre, pre_neg)
}

/// The variables that atoms of static predicates in `f` read.
fn static_vars<'a>(f: &'a Formula, ctx: &Ctx, out: &mut FxHashSet<&'a str>) {
    match f {
        Formula::Atom(at) => {
            if ctx.preds.get(&at.pred).is_some_and(|&p| !ctx.fluent[p as usize]) {
                for t in &at.args {
                    if let Term::Var(v) = t {
                        out.insert(v.as_str());
                    }
                }
            }
        }
        Formula::True | Formula::Eq(..) => {}
        Formula::Not(g) => static_vars(g, ctx, out),
        Formula::And(gs) | Formula::Or(gs) => gs.iter().for_each(|g| static_vars(g, ctx, out)),
        Formula::Imply(x, y) => {
            static_vars(x, ctx, out);
            static_vars(y, ctx, out);
        }
        Formula::Forall(_, g) | Formula::Exists(_, g) => static_vars(g, ctx, out),
    }
}

/// An action schema under one disjunct of its precondition.
struct Variant {
    schema: u32,
    /// Types of the variables: the schema's parameters first, then lifted existentials.
    vars: Vec<Vec<String>>,
    lits: Vec<Lit>,
    /// Significance matrix of the action sign for this variant.
    matrix: MatrixId,
}

/// A derived predicate's rule under one disjunct of its body.
struct AxiomVariant {
    axiom: u32,
    /// Types of the variables: the head's first, then lifted existentials.
    vars: Vec<Vec<String>>,
    lits: Vec<Lit>,
}

/// What the join reads of a variant or an axiom variant.
struct Rule<'a> {
    vars: &'a [Vec<String>],
    lits: &'a [Lit],
    /// Leading variables that are parameters (bound even when no condition reads them).
    nparams: usize,
}

impl Variant {
    fn rule<'a>(&'a self, domain: &Domain) -> Rule<'a> {
        Rule::of(
            &self.vars,
            &self.lits,
            domain.actions[self.schema as usize].params.len(),
        )
    }
}

impl AxiomVariant {
    fn rule<'a>(&'a self, domain: &Domain) -> Rule<'a> {
        Rule::of(&self.vars, &self.lits, domain.axioms[self.axiom as usize].params.len())
    }
}

impl<'a> Rule<'a> {
    fn of(vars: &'a [Vec<String>], lits: &'a [Lit], nparams: usize) -> Self {
        Rule { vars, lits, nparams }
    }
}

/// A ground rule found by reachability, before fact ids exist: atom ids.
struct PendingAxiom {
    head: u32,
    pre: Vec<u32>,
    pre_neg: Vec<u32>,
}

/// Atoms seen so far, reachable or not, with per-predicate lists of the reachable ones.
#[derive(Default)]
struct Atoms {
    /// Atom ids by key: the predicate followed by the arguments (one slice, so a lookup
    /// borrows a stack buffer instead of allocating a key).
    index: FxHashMap<Box<[u32]>, u32>,
    list: Vec<(u32, Box<[u32]>)>,
    /// Per atom: its place in the order atoms were reached ([`NOT_REACHED`] if not yet). A
    /// join knows from it whether a binding uses an atom reached since the last join.
    seq: Vec<u32>,
    reached: u32,
    by_pred: Vec<Vec<u32>>,
    /// The reachable atoms of (predicate, argument position, object), in the order they
    /// were reached: what a join scans when that argument is already bound.
    by_arg: FxHashMap<(u32, u32, u32), Vec<u32>>,
}

const NOT_REACHED: u32 = u32::MAX;

/// A lookup key for [`Atoms::index`], on the stack for the usual short atoms.
fn atom_key(pred: u32, args: &[u32]) -> SmallVec<[u32; 8]> {
    let mut k = SmallVec::with_capacity(args.len() + 1);
    k.push(pred);
    k.extend_from_slice(args);
    k
}

impl Atoms {
    fn id(&mut self, pred: u32, args: &[u32]) -> u32 {
        let key = atom_key(pred, args);
        if let Some(&i) = self.index.get(key.as_slice()) {
            return i;
        }
        let i = self.list.len() as u32;
        self.list.push((pred, args.into()));
        self.index.insert(key.as_slice().into(), i);
        self.seq.push(NOT_REACHED);
        i
    }
    fn get(&self, pred: u32, args: &[u32]) -> Option<u32> {
        self.index.get(atom_key(pred, args).as_slice()).copied()
    }
    fn is_reached(&self, atom: u32) -> bool {
        self.seq[atom as usize] != NOT_REACHED
    }
    /// When the atom was reached, if it was.
    fn reached_at(&self, pred: u32, args: &[u32]) -> Option<u32> {
        self.get(pred, args)
            .map(|i| self.seq[i as usize])
            .filter(|&q| q != NOT_REACHED)
    }
    /// Marks an atom reachable; true if it was not before.
    fn reach(&mut self, pred: u32, args: &[u32]) -> bool {
        let i = self.id(pred, args);
        if self.is_reached(i) {
            return false;
        }
        self.seq[i as usize] = self.reached;
        self.reached += 1;
        self.by_pred[pred as usize].push(i);
        for (k, &o) in args.iter().enumerate() {
            self.by_arg.entry((pred, k as u32, o)).or_default().push(i);
        }
        true
    }
    /// The reachable atoms of `pred` that can match a condition whose arguments are bound
    /// as `bound` says (`None` = free): the shortest per-argument list, or all of them.
    fn candidates(&self, pred: u32, bound: impl Iterator<Item = Option<u32>>) -> &[u32] {
        let mut best: &[u32] = &self.by_pred[pred as usize];
        for (k, o) in bound.enumerate() {
            if let Some(o) = o {
                let list = self.by_arg.get(&(pred, k as u32, o)).map_or(&[][..], Vec::as_slice);
                if list.len() < best.len() {
                    best = list;
                }
            }
        }
        best
    }
}

/// A ground action as found by reachability, before fact ids exist.
struct Pending {
    variant: u32,
    args: Vec<u32>,
    pre: Vec<u32>,
    pre_neg: Vec<u32>,
    add: Vec<u32>,
    del: Vec<u32>,
    cond: Vec<PendingCond>,
}

/// A conditional effect before fact ids exist: (condition, negative condition, adds, deletes).
type PendingCond = (Vec<u32>, Vec<u32>, Vec<u32>, Vec<u32>);

/// Rough bytes one binding of `n` variables takes while bindings are collected.
fn binding_bytes(n: usize) -> usize {
    std::mem::size_of::<Vec<u32>>() + 16 + 4 * n
}

/// Rough bytes a ground action found by reachability keeps until (and after) assembly.
fn pending_bytes(p: &Pending) -> usize {
    let conds: usize = p
        .cond
        .iter()
        .map(|c| 4 * (c.0.len() + c.1.len() + c.2.len() + c.3.len()) + 96)
        .sum();
    // The pending record, then its ground action (the dedupe key of assembly is freed with
    // the records).
    2 * (std::mem::size_of::<Pending>()
        + 4 * (p.args.len() + p.pre.len() + p.pre_neg.len() + p.add.len() + p.del.len())
        + conds)
}

/// Rough bytes one atom takes in the atom table (its key twice, its lists).
fn atom_bytes(arity: usize) -> usize {
    // The list and the index each hold the arguments; the by-argument index holds the id
    // once per argument (with its share of a list and a map entry).
    2 * (std::mem::size_of::<(u32, Box<[u32]>)>() + 16 + 4 * arity) + 16 + 48 * arity
}

/// Grounds a parsed task.
pub fn ground(domain: &Domain, problem: &Problem) -> Result<GroundTask, PddlError> {
    ground_in(domain, problem, &Budget::unlimited())
}

/// Grounds a parsed task under a budget: its clock and cancel flag are read as instances are
/// found, and what grounding keeps is charged to it (refused, as [`PddlError::Stopped`], before
/// it would pass the memory allowance).
pub fn ground_in(domain: &Domain, problem: &Problem, budget: &Budget) -> Result<GroundTask, PddlError> {
    let mut compiled: Option<(Domain, Problem)> = None;
    // Each round compiles one more condition (an action's, a rule's or the goal): at most
    // one per condition of the task.
    for _ in 0..=domain.actions.len() + domain.axioms.len() + 1 {
        let (d, p) = compiled.as_ref().map_or((domain, problem), |(d, p)| (d, p));
        match ground_once(d, p, budget) {
            Err(e) if normal::is_too_many(&e) => {
                let Some(at) = e.pos() else { return Err(e) };
                match universals::compile_at(d, p, at)? {
                    Some(next) => compiled = Some(next),
                    None => return Err(e),
                }
            }
            r => return r,
        }
    }
    Err(PddlError::unsupported(problem.pos, "conditions too large to compile"))
}

fn ground_once(domain: &Domain, problem: &Problem, budget: &Budget) -> Result<GroundTask, PddlError> {
    budget.check()?;
    let preds: FxHashMap<String, u32> = domain
        .predicates
        .iter()
        .enumerate()
        .map(|(i, p)| (p.name.clone(), i as u32))
        .collect();
    let mut ctx = Ctx {
        domain,
        budget,
        objects: objects_of(domain, problem),
        preds,
        type_cache: Default::default(),
        fluent: vec![],
        static_init: Default::default(),
    };
    let (fluent, flat_effects) = fluents(domain, &ctx)?;
    let (atoms, init_atoms, static_init) = start_atoms(problem, &ctx, &fluent)?;
    let init_set: FxHashSet<u32> = init_atoms.iter().copied().collect();
    ctx.fluent = fluent;
    ctx.static_init = static_init;

    let mut wm = model::Builder::new(domain, &ctx.objects);
    let agents = agents_of(domain, &ctx);
    wm.agents(&agents);
    // Variants: one per disjunct of each schema's precondition.
    let mut variants: Vec<Variant> = vec![];
    for (si, a) in domain.actions.iter().enumerate() {
        let (vars, disjuncts) = lifted_disjuncts(&a.params, &a.precondition, a.pos, &ctx)?;
        for lits in disjuncts {
            let matrix = wm.action_significance(a, si, &lits, &vars, &ctx);
            variants.push(Variant {
                schema: si as u32,
                vars: vars.clone(),
                lits,
                matrix,
            });
        }
    }
    let sources = Sources {
        ctx: &ctx,
        wm: &wm,
        variants: &variants,
        flat_effects: &flat_effects,
        init: &init_set,
    };
    let mut reach = Reachability::new(sources, atoms)?;
    reach.run(problem)?;
    let caps = capabilities::Caps::new(problem, &ctx)?;
    let grounded = model::Grounded {
        atoms: &reach.atoms,
        init_atoms: &init_atoms,
        variants: &variants,
        pending: reach.pending,
        pending_axioms: reach.pending_axioms,
        agents,
        caps: &caps,
    };
    model::assemble(wm, domain, problem, &ctx, grounded)
}

/// The domain's constants and the problem's objects, each once.
fn objects_of(domain: &Domain, problem: &Problem) -> Objects {
    let mut objects = Objects {
        names: vec![],
        types: vec![],
        index: Default::default(),
    };
    for o in domain.constants.iter().chain(&problem.objects) {
        if let Some(&i) = objects.index.get(&o.name) {
            // Declared twice (MA-PDDL repeats objects in private blocks): keep the first type
            // unless it was the default.
            if objects.types[i as usize] == ["object"] {
                objects.types[i as usize] = o.ty.clone();
            }
            continue;
        }
        objects.index.insert(o.name.clone(), objects.names.len() as u32);
        objects.names.push(o.name.clone());
        objects.types.push(o.ty.clone());
    }
    objects
}

/// Fluent predicates are those some action changes (and the derived ones, which change
/// whenever what their rules read does); the rest are static. With each schema's effects,
/// flattened.
fn fluents(domain: &Domain, ctx: &Ctx) -> Result<(Vec<bool>, Vec<Vec<FlatEffect>>), PddlError> {
    let mut fluent = vec![false; domain.predicates.len()];
    let mut flat_effects: Vec<Vec<FlatEffect>> = vec![];
    for a in &domain.actions {
        let mut out = vec![];
        flatten(&a.effect, &mut vec![], &mut vec![], &mut out);
        for e in &out {
            fluent[ctx.pred(&e.atom.pred, e.atom.pos)? as usize] = true;
        }
        flat_effects.push(out);
    }
    for ax in &domain.axioms {
        fluent[ctx.pred(&ax.pred, ax.pos)? as usize] = true;
    }
    Ok((fluent, flat_effects))
}

/// The atoms of the start situation, their ids, and the static atoms' arguments by predicate.
type StartAtoms = (Atoms, Vec<u32>, Vec<FxHashSet<Box<[u32]>>>);

/// The start situation's atoms (reached, with their ids), and per static predicate the
/// argument lists of its atoms: what normalisation decides static atoms by.
fn start_atoms(problem: &Problem, ctx: &Ctx, fluent: &[bool]) -> Result<StartAtoms, PddlError> {
    let npred = fluent.len();
    let mut atoms = Atoms {
        by_pred: vec![vec![]; npred],
        ..Default::default()
    };
    let mut init_atoms = vec![];
    let mut static_init: Vec<FxHashSet<Box<[u32]>>> = vec![Default::default(); npred];
    for g in &problem.init {
        let p = ctx.pred(&g.pred, g.pos)?;
        let args = g
            .args
            .iter()
            .map(|x| ctx.object(x, g.pos))
            .collect::<Result<Vec<_>, _>>()?;
        atoms.reach(p, &args);
        init_atoms.push(atoms.id(p, &args));
        if !fluent[p as usize] {
            static_init[p as usize].insert(args.into());
        }
    }
    Ok((atoms, init_atoms, static_init))
}

/// Whether a variant is to be instantiated this round, clearing its `active` mark: it was
/// woken, and a variant without positive conditions gains nothing after the first round.
fn due(active: &mut bool, first_round: bool, lits: &[Lit]) -> bool {
    let woken = std::mem::replace(active, false);
    woken && (first_round || lits.iter().any(|l| matches!(l, Lit::Pos(_))))
}

/// Relaxed reachability from the start situation: rounds of instantiating the action and
/// rule variants whose conditions gained facts, until no predicate gains one.
struct Reachability<'r> {
    src: Sources<'r>,
    atoms: Atoms,
    variant_of_matrix: FxHashMap<MatrixId, u32>,
    axiom_variants: Vec<AxiomVariant>,
    /// Per predicate: the rule variants whose conditions read it.
    axioms_using: Vec<Vec<u32>>,
    /// The variants to reconsider in the next round.
    active: Vec<bool>,
    axiom_active: Vec<bool>,
    pending: Vec<Pending>,
    pending_axioms: Vec<PendingAxiom>,
    /// Per variant: how many atoms were reached when its bindings were last enumerated
    /// (-1: never). A binding is new when one of its conditions' atoms was reached since.
    since: Vec<i64>,
    since_axioms: Vec<i64>,
    first_round: bool,
}

/// What the rounds of [`Reachability`] read and never change.
#[derive(Clone, Copy)]
struct Sources<'r> {
    ctx: &'r Ctx<'r>,
    wm: &'r model::Builder,
    variants: &'r [Variant],
    flat_effects: &'r [Vec<FlatEffect>],
    /// The start atoms.
    init: &'r FxHashSet<u32>,
}

impl<'r> Reachability<'r> {
    fn new(src: Sources<'r>, atoms: Atoms) -> Result<Self, PddlError> {
        let Sources { ctx, variants, .. } = src;
        let axiom_variants = axiom_variants(ctx.domain, ctx)?;
        let since_axioms = vec![-1; axiom_variants.len()];
        let mut axioms_using: Vec<Vec<u32>> = vec![vec![]; ctx.domain.predicates.len()];
        for (i, v) in axiom_variants.iter().enumerate() {
            for l in &v.lits {
                if let Lit::Pos(a) = l
                    && axioms_using[a.pred as usize].last() != Some(&(i as u32))
                {
                    axioms_using[a.pred as usize].push(i as u32);
                }
            }
        }
        Ok(Reachability {
            src,
            atoms,
            variant_of_matrix: variants.iter().enumerate().map(|(i, v)| (v.matrix, i as u32)).collect(),
            axiom_active: vec![true; axiom_variants.len()],
            axiom_variants,
            axioms_using,
            active: vec![true; variants.len()],
            pending: vec![],
            pending_axioms: vec![],
            since: vec![-1; variants.len()],
            since_axioms,
            first_round: true,
        })
    }

    fn run(&mut self, problem: &Problem) -> Result<(), PddlError> {
        loop {
            let before: Vec<usize> = self.atoms.by_pred.iter().map(Vec::len).collect();
            for vi in 0..self.src.variants.len() {
                self.action_round(vi, problem)?;
            }
            for xi in 0..self.axiom_variants.len() {
                self.axiom_round(xi)?;
            }
            self.first_round = false;
            if !self.wake(&before) {
                return Ok(());
            }
        }
    }

    /// Instantiates action variant `vi` on every new binding of its conditions.
    fn action_round(&mut self, vi: usize, problem: &Problem) -> Result<(), PddlError> {
        let (ctx, budget) = (self.src.ctx, self.src.ctx.budget);
        let domain = ctx.domain;
        let v = &self.src.variants[vi];
        if !due(&mut self.active[vi], self.first_round, &v.lits) {
            return Ok(());
        }
        let reached = i64::from(self.atoms.reached);
        let found = self.bindings_since(&v.rule(domain), self.since[vi])?;
        self.since[vi] = reached;
        for binding in found {
            budget.tick()?;
            let atoms_before = self.atoms.list.len();
            let p = instantiate(
                ctx,
                &mut self.atoms,
                self.src.init,
                v,
                &binding,
                &self.src.flat_effects[v.schema as usize],
                &domain.actions[v.schema as usize],
            )?;
            budget.charge(self.atom_bytes_since(atoms_before))?;
            if let Some(p) = p {
                budget.charge(pending_bytes(&p))?;
                for &a in p.add.iter().chain(p.cond.iter().flat_map(|c| c.2.iter())) {
                    let (pr, args) = self.atoms.list[a as usize].clone();
                    self.atoms.reach(pr, &args);
                }
                self.pending.push(Pending {
                    variant: vi as u32,
                    ..p
                });
            }
            if self.pending.len() > MAX_GROUND_ACTIONS {
                return Err(PddlError::unsupported(
                    problem.pos,
                    format!("the task grounds to more than {MAX_GROUND_ACTIONS} actions"),
                ));
            }
        }
        Ok(())
    }

    /// Grounds rule variant `xi` on every new binding of its body.
    fn axiom_round(&mut self, xi: usize) -> Result<(), PddlError> {
        let (ctx, budget) = (self.src.ctx, self.src.ctx.budget);
        let domain = ctx.domain;
        let v = &self.axiom_variants[xi];
        if !due(&mut self.axiom_active[xi], self.first_round, &v.lits) {
            return Ok(());
        }
        let rule = v.rule(domain);
        let reached = i64::from(self.atoms.reached);
        let found = self.bindings_since(&rule, self.since_axioms[xi])?;
        self.since_axioms[xi] = reached;
        for binding in found {
            budget.tick()?;
            let atoms_before = self.atoms.list.len();
            let p = ground_axiom(ctx, &mut self.atoms, v, &rule, &binding)?;
            let new_atoms = self.atom_bytes_since(atoms_before);
            budget.charge(new_atoms + 4 * (p.pre.len() + p.pre_neg.len()) + 64)?;
            let (pr, args) = self.atoms.list[p.head as usize].clone();
            self.atoms.reach(pr, &args);
            self.pending_axioms.push(p);
            if self.pending_axioms.len() > MAX_GROUND_ACTIONS {
                return Err(PddlError::unsupported(
                    domain.axioms[v.axiom as usize].pos,
                    format!("the derived predicates ground to more than {MAX_GROUND_ACTIONS} rules"),
                ));
            }
        }
        Ok(())
    }

    /// The bindings of `rule` that use an atom reached since `since` (-1: all of them).
    fn bindings_since(&self, rule: &Rule, since: i64) -> Result<Vec<Vec<u32>>, Exhausted> {
        let mut found = vec![];
        enumerate(self.src.ctx, &self.atoms, self.src.init, rule, since, &mut found)?;
        Ok(found)
    }

    /// The bytes of the atoms made since there were `before`.
    fn atom_bytes_since(&self, before: usize) -> usize {
        self.atoms.list[before..].iter().map(|(_, a)| atom_bytes(a.len())).sum()
    }

    /// Spreads activity upward from the predicate signs that gained facts (since the counts
    /// `before`) to the action significances that mention them: only those variants (and
    /// the rules that read them) are reconsidered. Whether any predicate gained one.
    fn wake(&mut self, before: &[usize]) -> bool {
        let mut any = false;
        for (p, &n) in before.iter().enumerate() {
            if self.atoms.by_pred[p].len() > n {
                any = true;
                for m in self.src.wm.action_significances_using(p as u32) {
                    if let Some(&vi) = self.variant_of_matrix.get(&m) {
                        self.active[vi as usize] = true;
                    }
                }
                for &xi in &self.axioms_using[p] {
                    self.axiom_active[xi as usize] = true;
                }
            }
        }
        any
    }
}

/// One variant per disjunct of each rule's body, its head's variables first.
fn axiom_variants(domain: &Domain, ctx: &Ctx) -> Result<Vec<AxiomVariant>, PddlError> {
    let mut out = vec![];
    for (i, ax) in domain.axioms.iter().enumerate() {
        let (vars, disjuncts) = lifted_disjuncts(&ax.params, &ax.body, ax.pos, ctx)?;
        for lits in disjuncts {
            out.push(AxiomVariant {
                axiom: i as u32,
                vars: vars.clone(),
                lits,
            });
        }
    }
    Ok(out)
}

/// The ground rule of one binding: its head and its fluent conditions (static ones were
/// decided by the join).
fn ground_axiom(
    ctx: &Ctx,
    atoms: &mut Atoms,
    v: &AxiomVariant,
    rule: &Rule,
    binding: &[u32],
) -> Result<PendingAxiom, PddlError> {
    let ax = &ctx.domain.axioms[v.axiom as usize];
    let head = atoms.id(ctx.pred(&ax.pred, ax.pos)?, &binding[..rule.nparams]);
    let (pre, pre_neg) = fluent_conditions(&v.lits, binding, &ctx.fluent, atoms);
    Ok(PendingAxiom { head, pre, pre_neg })
}

mod capabilities;

fn agents_of(domain: &Domain, ctx: &Ctx) -> Vec<u32> {
    if !domain.is_multi_agent() {
        return vec![];
    }
    let mut types: Vec<Vec<String>> = domain
        .actions
        .iter()
        .filter_map(|a| a.agent_param.map(|i| a.params[i].ty.clone()))
        .collect();
    if types.is_empty() {
        types.push(vec!["agent".into()]);
    }
    let mut out: Vec<u32> = vec![];
    for o in 0..ctx.objects.names.len() as u32 {
        if types.iter().any(|t| domain.fits(&ctx.objects.types[o as usize], t)) {
            out.push(o);
        }
    }
    out
}

/// All bindings of a variant's variables under which its positive conditions are reachable,
/// and (`since` ≥ 0) at least one of their atoms was reached as the `since`-th or later:
/// the bindings an earlier enumeration, when `since` atoms were reached, did not find.
fn enumerate(
    ctx: &Ctx,
    atoms: &Atoms,
    init: &FxHashSet<u32>,
    v: &Rule,
    since: i64,
    out: &mut Vec<Vec<u32>>,
) -> Result<(), Exhausted> {
    let pos: Vec<&LAtom> = v
        .lits
        .iter()
        .filter_map(|l| if let Lit::Pos(a) = l { Some(a) } else { None })
        .collect();
    let nobj = ctx.objects.names.len();
    // Which objects fit each variable's type.
    let fits: Vec<Vec<bool>> = v
        .vars
        .iter()
        .map(|t| {
            let mut f = vec![false; nobj];
            for o in ctx.objects_of(t) {
                f[o as usize] = true;
            }
            f
        })
        .collect();
    let used: Vec<bool> = (0..v.vars.len())
        .map(|i| i < v.nparams || v.lits.iter().any(|l| lit_vars(l).contains(&(i as u32))))
        .collect();
    if pos.is_empty() {
        // No condition joins the variables: every combination of objects of their types is
        // a binding, and their number is known before one is made.
        let count = (0..v.vars.len())
            .filter(|&i| used[i])
            .fold(1usize, |n, i| n.saturating_mul(ctx.objects_of(&v.vars[i]).len()));
        ctx.budget.fits(count.saturating_mul(binding_bytes(v.vars.len())))?;
    }
    let mut binding: Vec<Option<u32>> = vec![None; v.vars.len()];
    let mut done = vec![false; pos.len()];
    let join = Join {
        ctx,
        atoms,
        init,
        v,
        pos: &pos,
        fits: &fits,
        used: &used,
        since,
    };
    join.join(&mut done, &mut binding, -1, out)
}

fn lit_vars(l: &Lit) -> Vec<u32> {
    let ts: Vec<T> = match l {
        Lit::Pos(a) | Lit::Neg(a) => a.args.clone(),
        Lit::Eq(x, y) | Lit::Neq(x, y) => vec![*x, *y],
    };
    ts.into_iter()
        .filter_map(|t| if let T::Var(v) = t { Some(v) } else { None })
        .collect()
}

fn resolve(t: T, b: &[Option<u32>]) -> Option<u32> {
    match t {
        T::Obj(o) => Some(o),
        T::Var(v) => b[v as usize],
    }
}

/// What a join over one rule's conditions reads.
struct Join<'j> {
    ctx: &'j Ctx<'j>,
    atoms: &'j Atoms,
    init: &'j FxHashSet<u32>,
    v: &'j Rule<'j>,
    /// The rule's positive conditions.
    pos: &'j [&'j LAtom],
    /// Per variable, per object: does the object fit the variable's type.
    fits: &'j [Vec<bool>],
    /// Per variable: is it a parameter or read by a condition.
    used: &'j [bool],
    /// Only bindings using an atom reached this late or later are wanted.
    since: i64,
}

impl Join<'_> {
    /// Positive conditions whose arguments are all bound are checked in a loop here, so the
    /// recursion below goes one level per condition that binds a variable (at most one per
    /// variable), never one per condition: a precondition of thousands of atoms stays shallow.
    /// `newest`: the latest reach order among the atoms matched so far (-1: none).
    fn join(
        &self,
        done: &mut [bool],
        b: &mut Vec<Option<u32>>,
        mut newest: i64,
        out: &mut Vec<Vec<u32>>,
    ) -> Result<(), Exhausted> {
        let Join { ctx, atoms, pos, .. } = *self;
        ctx.budget.tick()?;
        let mut marked: SmallVec<[usize; 8]> = SmallVec::new();
        let mut holds = true;
        let mut args: SmallVec<[u32; 8]> = SmallVec::new();
        for (i, a) in pos.iter().enumerate() {
            if done[i] {
                continue;
            }
            args.clear();
            if a.args.iter().all(|&t| resolve(t, b).map(|o| args.push(o)).is_some()) {
                done[i] = true;
                marked.push(i);
                match atoms.reached_at(a.pred, &args) {
                    Some(q) => newest = newest.max(i64::from(q)),
                    None => {
                        holds = false;
                        break;
                    }
                }
            }
        }
        let r = if holds {
            self.join_open(done, b, newest, out)
        } else {
            Ok(())
        };
        for i in marked {
            done[i] = false;
        }
        r
    }

    /// [`Join::join`] once every pending condition has an unbound argument.
    fn join_open(
        &self,
        done: &mut [bool],
        b: &mut Vec<Option<u32>>,
        newest: i64,
        out: &mut Vec<Vec<u32>>,
    ) -> Result<(), Exhausted> {
        let Join {
            ctx,
            atoms,
            init,
            v,
            pos,
            fits,
            used,
            since,
        } = *self;
        let fluent = &ctx.fluent;
        // Pick the pending atom with the most bound arguments (then the fewest reachable facts).
        let next = (0..pos.len()).filter(|&i| !done[i]).max_by_key(|&i| {
            let bound = pos[i].args.iter().filter(|&&t| resolve(t, b).is_some()).count();
            (
                bound,
                usize::MAX - atoms.by_pred[pos[i].pred as usize].len(),
                usize::MAX - i,
            )
        });
        if let Some(i) = next {
            let a = pos[i];
            done[i] = true;
            let mut r = Ok(());
            let candidates = atoms.candidates(a.pred, a.args.iter().map(|&t| resolve(t, b)));
            // The variables this condition binds, unbound again after each candidate.
            let mut newly: SmallVec<[usize; 8]> = SmallVec::new();
            for &fid in candidates {
                let args = &atoms.list[fid as usize].1;
                let mut ok = true;
                for (k, &t) in a.args.iter().enumerate() {
                    let o = args[k];
                    match t {
                        T::Obj(x) => ok &= x == o,
                        T::Var(x) => match b[x as usize] {
                            Some(y) => ok &= y == o,
                            None => {
                                if fits[x as usize][o as usize] {
                                    b[x as usize] = Some(o);
                                    newly.push(x as usize);
                                } else {
                                    ok = false;
                                }
                            }
                        },
                    }
                    if !ok {
                        break;
                    }
                }
                if ok {
                    r = self.join(done, b, newest.max(i64::from(atoms.seq[fid as usize])), out);
                }
                for x in newly.drain(..) {
                    b[x] = None;
                }
                if r.is_err() {
                    break;
                }
            }
            done[i] = false;
            return r;
        }
        // Every positive condition holds: bind the remaining variables by type.
        if let Some(x) = (0..b.len()).find(|&x| b[x].is_none() && used[x]) {
            let mut r = Ok(());
            for o in ctx.objects_of(&v.vars[x]) {
                b[x] = Some(o);
                r = self.join(done, b, newest, out);
                if r.is_err() {
                    break;
                }
            }
            b[x] = None;
            return r;
        }
        for l in v.lits {
            let ok = match l {
                Lit::Eq(x, y) => resolve(*x, b) == resolve(*y, b),
                Lit::Neq(x, y) => resolve(*x, b) != resolve(*y, b),
                // A static negative condition is decided now; a fluent one stays a condition.
                Lit::Neg(a) if !fluent[a.pred as usize] => {
                    let args: Vec<u32> = a.args.iter().map(|&t| resolve(t, b).unwrap_or(0)).collect();
                    !atoms.get(a.pred, &args).is_some_and(|i| init.contains(&i))
                }
                _ => true,
            };
            if !ok {
                return Ok(());
            }
        }
        if newest < since {
            return Ok(()); // found by the earlier enumeration
        }
        // The bindings are held until they are instantiated: they count against the budget
        // before they grow past it (checked every few hundred, as the clock is).
        if out.len().is_multiple_of(256) {
            ctx.budget
                .fits((out.len() + 256).saturating_mul(binding_bytes(b.len())))?;
        }
        out.push(b.iter().map(|x| x.unwrap_or(u32::MAX)).collect());
        Ok(())
    }
}

/// Builds the ground conditions and effects of one binding; `None` if an effect condition
/// makes it useless.
fn instantiate(
    ctx: &Ctx,
    atoms: &mut Atoms,
    init: &FxHashSet<u32>,
    v: &Variant,
    binding: &[u32],
    effects: &[FlatEffect],
    schema: &ActionSchema,
) -> Result<Option<Pending>, PddlError> {
    let fluent = &ctx.fluent;
    let r = |t: T| match t {
        T::Obj(o) => o,
        T::Var(x) => binding[x as usize],
    };
    let mut p = Pending {
        variant: 0,
        args: binding[..schema.params.len()].to_vec(),
        pre: vec![],
        pre_neg: vec![],
        add: vec![],
        del: vec![],
        cond: vec![],
    };
    (p.pre, p.pre_neg) = fluent_conditions(&v.lits, binding, fluent, atoms);
    for e in effects {
        let pred = ctx.pred(&e.atom.pred, e.atom.pos)?;
        let fa: Vec<TypedName> = e.forall.clone();
        for combo in normal::combos(&fa, ctx)? {
            ctx.budget.tick()?;
            let mut scope: Vec<(String, T)> = schema
                .params
                .iter()
                .enumerate()
                .map(|(i, prm)| (prm.name.clone(), T::Obj(binding[i])))
                .collect();
            for (var, o) in fa.iter().zip(&combo) {
                scope.push((var.name.clone(), T::Obj(*o)));
            }
            let mut scratch = vec![];
            let mut env = Env {
                scope,
                vars: &mut scratch,
                lift: false,
            };
            let args = e
                .atom
                .args
                .iter()
                .map(|t| match t {
                    Term::Const(c) => ctx.object(c, e.atom.pos),
                    Term::Var(name) => env
                        .scope
                        .iter()
                        .rev()
                        .find(|(n, _)| n == name)
                        .map(|(_, t)| if let T::Obj(o) = t { *o } else { 0 })
                        .ok_or_else(|| PddlError::invalid(e.atom.pos, format!("unbound variable '{name}'"))),
                })
                .collect::<Result<Vec<u32>, _>>()?;
            let id = atoms.id(pred, &args);
            if e.cond.is_empty() {
                if e.add {
                    p.add.push(id)
                } else {
                    p.del.push(id)
                }
                continue;
            }
            let cond = Formula::And(e.cond.clone());
            for d in dnf(&cond, false, &mut env, ctx, e.atom.pos)? {
                let (mut cp, mut cn) = (vec![], vec![]);
                let mut possible = true;
                for l in &d {
                    match l {
                        Lit::Pos(a) | Lit::Neg(a) => {
                            let args: Vec<u32> = a.args.iter().map(|&t| r(t)).collect();
                            let positive = matches!(l, Lit::Pos(_));
                            if fluent[a.pred as usize] {
                                let aid = atoms.id(a.pred, &args);
                                if positive { cp.push(aid) } else { cn.push(aid) }
                            } else {
                                let holds = atoms.get(a.pred, &args).is_some_and(|i| init.contains(&i));
                                possible &= holds == positive;
                            }
                        }
                        Lit::Eq(..) | Lit::Neq(..) => {} // decided by dnf on ground terms
                    }
                }
                if possible {
                    let (ad, de) = if e.add { (vec![id], vec![]) } else { (vec![], vec![id]) };
                    p.cond.push((cp, cn, ad, de));
                }
            }
        }
    }
    Ok(Some(p))
}

pub(crate) fn to_cond(c: &PendingCond, map: &dyn Fn(u32) -> Option<u32>) -> Option<CondEffect> {
    // A conditional effect whose positive condition can never hold is dropped.
    let pre: Option<Vec<u32>> = c.0.iter().map(|&a| map(a)).collect();
    Some(CondEffect {
        pre: pre?,
        pre_neg: c.1.iter().filter_map(|&a| map(a)).collect(),
        add: c.2.iter().filter_map(|&a| map(a)).collect(),
        del: c.3.iter().filter_map(|&a| map(a)).collect(),
    })
}
