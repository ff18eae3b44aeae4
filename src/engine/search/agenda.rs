//! The goal agenda (Koehler & Hoffmann): goal facts that must be reached before others —
//! "b on c" before "a on b", since reaching the first once the second holds would undo it.
//!
//! `g2` comes before `g1` when `g2` is unreachable, even ignoring deletes, from a situation
//! where `g1` holds and the facts every achiever of `g1` deletes are false, using only
//! actions that keep `g1`. The orderings' strongly connected components, grouped by depth,
//! are the agenda's entries.

use crate::engine::task::{FactId, GroundTask};

/// Above this many goal facts the pairwise test is skipped (it is quadratic).
const MAX_GOALS: usize = 120;

/// Ordered groups of goal facts; a single group means "no useful order". `stop` is read
/// as the work goes: when it says the time for the agenda is over, there is none (`None`).
pub fn goal_agenda(task: &GroundTask, stop: &dyn Fn() -> bool) -> Option<Vec<Vec<FactId>>> {
    let goals = &task.goal;
    let k = goals.len();
    // Derived goal facts have no achievers to order them by.
    if !(2..=MAX_GOALS).contains(&k) || task.actions.iter().any(|a| !a.cond.is_empty()) || !task.axioms.is_empty() {
        return Some(vec![goals.clone()]);
    }
    let nf = task.facts.len();
    let mutex = super::mutex::Mutexes::compute(task, stop);
    if stop() {
        return None;
    }
    // The facts false whenever g holds: mutex with g when mutexes are known, else those
    // deleted by every achiever of g.
    let false_with: Vec<Vec<FactId>> = goals
        .iter()
        .map(|&g| {
            let mut common: Option<Vec<FactId>> = None;
            for a in task.actions.iter().filter(|a| a.add.contains(&g)) {
                common = Some(match common {
                    None => a.del.clone(),
                    Some(c) => c.into_iter().filter(|f| a.del.contains(f)).collect(),
                });
            }
            let mut f = common.unwrap_or_default();
            if let Some(m) = &mutex {
                f.extend((0..nf as FactId).filter(|&x| x != g && !m.can(x, g)));
                f.sort_unstable();
                f.dedup();
            }
            f
        })
        .collect();
    let mut before = vec![vec![false; k]; k]; // before[i][j]: goal i before goal j
    if let Some(m) = &mutex {
        // With mutexes, the reasonable order itself: every way of reaching g_i either
        // deletes g_j or needs something that cannot hold together with g_j.
        let achievers: Vec<Vec<&crate::engine::task::GroundAction>> = goals
            .iter()
            .map(|&g| task.actions.iter().filter(|a| a.add.contains(&g)).collect())
            .collect();
        for i in 0..k {
            for j in 0..k {
                if i != j && !achievers[i].is_empty() {
                    let gj = goals[j];
                    before[i][j] = achievers[i]
                        .iter()
                        .all(|a| a.del.binary_search(&gj).is_ok() || a.pre.iter().any(|&p| !m.can(p, gj)));
                }
            }
        }
        return Some(order(goals, &before));
    }
    let mut reach = vec![false; nf];
    let mut pending = vec![0u32; task.actions.len()];
    for j in 0..k {
        if stop() {
            return None;
        }
        let g1 = goals[j];
        reach.fill(false);
        for &f in &task.init {
            reach[f as usize] = true;
        }
        for &f in &false_with[j] {
            reach[f as usize] = false;
        }
        reach[g1 as usize] = true;
        relaxed_closure(task, &mut reach, &mut pending, g1, &false_with[j]);
        for i in 0..k {
            if i != j && !reach[goals[i] as usize] {
                before[i][j] = true;
            }
        }
    }
    Some(order(goals, &before))
}

/// Groups the goals by their depth in the order's strongly connected components.
fn order(goals: &[FactId], before: &[Vec<bool>]) -> Vec<Vec<FactId>> {
    let k = goals.len();
    let comps = components(before);
    if comps.len() < 2 {
        return vec![goals.to_vec()];
    }
    // Depth of each component in the order (longest chain of predecessors).
    let nc = comps.len();
    let mut comp_of = vec![0; k];
    for (c, members) in comps.iter().enumerate() {
        for &m in members {
            comp_of[m] = c;
        }
    }
    let mut depth = vec![0usize; nc];
    // Tarjan emits components in reverse topological order: predecessors come later.
    for c in (0..nc).rev() {
        for &m in &comps[c] {
            for j in 0..k {
                if before[m][j] && comp_of[j] != c {
                    depth[comp_of[j]] = depth[comp_of[j]].max(depth[c] + 1);
                }
            }
        }
    }
    let levels = depth.iter().max().copied().unwrap_or(0) + 1;
    let mut out = vec![vec![]; levels];
    for (c, members) in comps.iter().enumerate() {
        out[depth[c]].extend(members.iter().map(|&m| goals[m]));
    }
    for e in &mut out {
        e.sort_unstable();
    }
    out.retain(|e| !e.is_empty());
    out
}

/// Delete-relaxed closure of `reach` using the actions that keep `keep` and need nothing
/// that is false while it holds.
fn relaxed_closure(task: &GroundTask, reach: &mut [bool], usable: &mut [u32], keep: FactId, false_with: &[FactId]) {
    // usable[a] == 1: the action may be used while `keep` holds.
    for (i, a) in task.actions.iter().enumerate() {
        let blocked = a.del.binary_search(&keep).is_ok() || a.pre.iter().any(|f| false_with.binary_search(f).is_ok());
        usable[i] = u32::from(!blocked);
    }
    loop {
        let mut changed = false;
        for (i, a) in task.actions.iter().enumerate() {
            if usable[i] == 0 || !a.pre.iter().all(|&f| reach[f as usize]) {
                continue;
            }
            for &f in &a.add {
                if !reach[f as usize] {
                    reach[f as usize] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            return;
        }
    }
}

/// Strongly connected components of the graph `edge[i][j]` (Tarjan), in reverse
/// topological order.
fn components(edge: &[Vec<bool>]) -> Vec<Vec<usize>> {
    struct T<'a> {
        edge: &'a [Vec<bool>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        out: Vec<Vec<usize>>,
    }
    fn visit(t: &mut T, v: usize) {
        t.index[v] = Some(t.next);
        t.low[v] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v] = true;
        for w in 0..t.edge.len() {
            if !t.edge[v][w] {
                continue;
            }
            match t.index[w] {
                None => {
                    visit(t, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut comp = vec![];
            while let Some(w) = t.stack.pop() {
                t.on[w] = false;
                comp.push(w);
                if w == v {
                    break;
                }
            }
            comp.sort_unstable();
            t.out.push(comp);
        }
    }
    let n = edge.len();
    let mut t = T {
        edge,
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: vec![],
        next: 0,
        out: vec![],
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(&mut t, v);
        }
    }
    t.out
}
