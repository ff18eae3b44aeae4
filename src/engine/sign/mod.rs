//! The sign world model: signs with image, significance and personal-meaning components,
//! linked by causal matrices whose events are sets of coincident links to other signs.
//!
//! Everything lives in flat arenas indexed by `u32` ids: signs, matrices, events and links.
//! A matrix is a pair of ranges (cause, effect) into the event arena; an event is a range
//! into the link arena. Back-links (`used_in`) make activity spread upward cheap.

mod spread;

pub use spread::Activation;

use super::symbol::{Interner, Sym};
use std::ops::Range;

#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct SignId(pub u32);

/// A matrix's index in the world model, kept as index + 1 so that a link's
/// `Option<MatrixId>` takes no room beside it (a link is 8 bytes, not 12; ground tasks hold
/// millions of them).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct MatrixId(std::num::NonZeroU32);

impl MatrixId {
    pub fn index(self) -> usize {
        self.0.get() as usize - 1
    }

    fn at(index: usize) -> Self {
        let n = u32::try_from(index + 1).expect("fewer than 2^32 matrices");
        MatrixId(std::num::NonZeroU32::new(n).expect("index + 1 is not zero"))
    }
}

/// The three semantic networks of the paper.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum Network {
    /// p: images — coordinates, and the ordered sub-actions of a complex action.
    Image = 0,
    /// m: significances — types, roles, predicates, action scenarios.
    Significance = 1,
    /// a: personal meanings — situations, bound actions, precedents.
    Meaning = 2,
}

#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum SignKind {
    /// `I` (the planning agent) and `They` (everyone else).
    Agent,
    Object,
    Type,
    /// A type with a variable: `block?x`, the role of a scenario.
    Role,
    Predicate,
    Action,
    Situation,
    /// A complex action: a plan kept as experience.
    Precedent,
    /// Notify / Broadcast: ways of communicating.
    Communication,
}

/// One link of an event: to a specific matrix of `sign`, or (`matrix: None`) to any matrix
/// of it — the link a type or role makes.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Link {
    pub sign: SignId,
    pub matrix: Option<MatrixId>,
}

impl Link {
    pub fn any(sign: SignId) -> Self {
        Link { sign, matrix: None }
    }
    pub fn to(sign: SignId, matrix: MatrixId) -> Self {
        Link {
            sign,
            matrix: Some(matrix),
        }
    }
}

/// An event: where its links start in the link arena (they end where the next event's
/// start), and in the top bit whether it is negated (a negative condition, or a delete).
#[derive(Clone, Copy, Debug)]
struct EventData(u32);

const NEGATED: u32 = 1 << 31;

impl EventData {
    fn start(self) -> usize {
        (self.0 & !NEGATED) as usize
    }
    fn negated(self) -> bool {
        self.0 & NEGATED != 0
    }
}

#[derive(Clone, Debug)]
pub struct CausalMatrix {
    pub sign: SignId,
    pub network: Network,
    cause: Range<u32>,
    effect: Range<u32>,
}

impl CausalMatrix {
    /// Procedural matrices (actions, plans) have effects; object matrices do not.
    pub fn is_causal(&self) -> bool {
        !self.effect.is_empty()
    }
}

#[derive(Clone, Debug)]
pub struct Sign {
    pub name: Sym,
    pub kind: SignKind,
    /// The sign's own matrices on each network.
    pub matrices: [Vec<MatrixId>; 3],
    /// Matrices (of other signs) whose events link to this sign, per network: the way up.
    pub used_in: [Vec<MatrixId>; 3],
}

/// An event as built by callers: coincident links, possibly negated.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventSpec {
    pub links: Vec<Link>,
    pub negated: bool,
}

impl EventSpec {
    pub fn of(links: Vec<Link>) -> Self {
        EventSpec { links, negated: false }
    }
    pub fn not(links: Vec<Link>) -> Self {
        EventSpec { links, negated: true }
    }
}

/// The sign world model of one agent for one task (plus, later, its experience).
#[derive(Clone, Debug)]
pub struct WorldModel {
    pub symbols: Interner,
    signs: Vec<Sign>,
    matrices: Vec<CausalMatrix>,
    events: Vec<EventData>,
    links: Vec<Link>,
    /// Signs by kind and name: a predicate and an action (or a type and an object) may share
    /// a name and are still two signs.
    by_name: rustc_hash::FxHashMap<(SignKind, Sym), SignId>,
    /// The planning agent.
    pub i: SignId,
    /// Every other agent.
    pub they: SignId,
}

impl Default for WorldModel {
    fn default() -> Self {
        Self::new()
    }
}

impl WorldModel {
    pub fn new() -> Self {
        Self::with_symbols(Interner::new())
    }

    pub fn with_symbols(symbols: Interner) -> Self {
        let mut w = WorldModel {
            symbols,
            signs: vec![],
            matrices: vec![],
            events: vec![],
            links: vec![],
            by_name: Default::default(),
            i: SignId(0),
            they: SignId(0),
        };
        w.i = w.add_sign("I", SignKind::Agent);
        w.they = w.add_sign("They", SignKind::Agent);
        w
    }

    /// Adds a sign, or returns the existing sign of that kind and name.
    pub fn add_sign(&mut self, name: &str, kind: SignKind) -> SignId {
        let sym = self.symbols.intern(name);
        if let Some(&s) = self.by_name.get(&(kind, sym)) {
            return s;
        }
        let id = SignId(self.signs.len() as u32);
        self.signs.push(Sign {
            name: sym,
            kind,
            matrices: Default::default(),
            used_in: Default::default(),
        });
        self.by_name.insert((kind, sym), id);
        id
    }

    /// The sign of that kind and name, if there is one.
    pub fn sign_named(&self, kind: SignKind, name: &str) -> Option<SignId> {
        self.symbols
            .get(name)
            .and_then(|s| self.by_name.get(&(kind, s)))
            .copied()
    }

    pub fn sign(&self, s: SignId) -> &Sign {
        &self.signs[s.0 as usize]
    }

    pub fn name(&self, s: SignId) -> &str {
        self.symbols.name(self.sign(s).name)
    }

    pub fn signs(&self) -> impl Iterator<Item = SignId> + '_ {
        (0..self.signs.len() as u32).map(SignId)
    }

    pub fn sign_count(&self) -> usize {
        self.signs.len()
    }

    pub fn matrix_count(&self) -> usize {
        self.matrices.len()
    }

    pub fn matrix(&self, m: MatrixId) -> &CausalMatrix {
        &self.matrices[m.index()]
    }

    /// Adds a causal matrix to `sign` on `network`, recording back-links in the linked signs.
    pub fn add_matrix(
        &mut self,
        sign: SignId,
        network: Network,
        cause: &[EventSpec],
        effect: &[EventSpec],
    ) -> MatrixId {
        let c = self.push_events(cause);
        let e = self.push_events(effect);
        self.finish_matrix(sign, network, c, e)
    }

    /// Records a matrix whose events (`cause` then `effect`) were just pushed, with the
    /// back-links of the signs they link to.
    fn finish_matrix(&mut self, sign: SignId, network: Network, cause: Range<u32>, effect: Range<u32>) -> MatrixId {
        let id = MatrixId::at(self.matrices.len());
        let first = self
            .events
            .get(cause.start as usize)
            .map_or(self.links.len(), |e| e.start());
        let mut linked: Vec<SignId> = self.links[first..].iter().map(|l| l.sign).collect();
        linked.sort_unstable();
        linked.dedup();
        for l in linked {
            self.signs[l.0 as usize].used_in[network as usize].push(id);
        }
        self.matrices.push(CausalMatrix {
            sign,
            network,
            cause,
            effect,
        });
        self.signs[sign.0 as usize].matrices[network as usize].push(id);
        id
    }

    fn push_events(&mut self, events: &[EventSpec]) -> Range<u32> {
        let start = self.events.len() as u32;
        for ev in events {
            self.push_event_head(ev.negated);
            self.links.extend_from_slice(&ev.links);
        }
        start..self.events.len() as u32
    }

    /// Starts an event whose links are pushed next.
    fn push_event_head(&mut self, negated: bool) {
        let at = u32::try_from(self.links.len()).ok().filter(|&n| n < NEGATED);
        let at = at.expect("fewer than 2^31 links");
        self.events.push(EventData(if negated { at | NEGATED } else { at }));
    }

    /// The cause events of `m`, each as (links, negated).
    pub fn cause(&self, m: MatrixId) -> impl Iterator<Item = (&[Link], bool)> + '_ {
        self.events_in(self.matrix(m).cause.clone())
    }

    /// The effect events of `m`, each as (links, negated).
    pub fn effect(&self, m: MatrixId) -> impl Iterator<Item = (&[Link], bool)> + '_ {
        self.events_in(self.matrix(m).effect.clone())
    }

    fn events_in(&self, r: Range<u32>) -> impl Iterator<Item = (&[Link], bool)> + '_ {
        (r.start as usize..r.end as usize).map(|i| (&self.links[self.event_links(i)], self.events[i].negated()))
    }

    /// Where event `i`'s links lie in the link arena: from its start to the next event's (or
    /// the arena's end). Events pushed after it start where its links end, so this holds
    /// while a copy of it is being pushed too.
    fn event_links(&self, i: usize) -> Range<usize> {
        let end = self.events.get(i + 1).map_or(self.links.len(), |n| n.start());
        self.events[i].start()..end
    }

    /// Instantiates a significance into a personal meaning: a copy of the matrix on the
    /// meaning network with every link to a role sign replaced by the object bound to it.
    /// `bind` maps a link to its replacement (role → object, lifted atom → fact meaning).
    pub fn instantiate(
        &mut self,
        significance: MatrixId,
        owner: SignId,
        mut bind: impl FnMut(&Link) -> Link,
    ) -> MatrixId {
        // Copied in place, event by event: no event list is built (grounding makes one
        // meaning per ground action, hundreds of thousands on some tasks).
        let mut copy = |w: &mut WorldModel, r: Range<u32>| -> Range<u32> {
            let start = w.events.len() as u32;
            for i in r.start as usize..r.end as usize {
                let links = w.event_links(i);
                w.push_event_head(w.events[i].negated());
                for k in links {
                    let l = bind(&w.links[k]);
                    w.links.push(l);
                }
            }
            start..w.events.len() as u32
        };
        let m = self.matrix(significance).clone();
        let cause = copy(self, m.cause);
        let effect = copy(self, m.effect);
        self.finish_matrix(owner, Network::Meaning, cause, effect)
    }

    /// Do two events resonate? Same size, and every link of `b` has a partner in `a` naming
    /// the same sign whose matrices are the same, unspecified on one side, or resonate.
    pub fn resonate(&self, a: &[Link], b: &[Link]) -> bool {
        a.len() == b.len() && b.iter().all(|lb| a.iter().any(|la| self.links_resonate(la, lb)))
    }

    fn links_resonate(&self, a: &Link, b: &Link) -> bool {
        if a.sign != b.sign {
            return false;
        }
        match (a.matrix, b.matrix) {
            (Some(x), Some(y)) if x != y => self.matrices_resonate(x, y),
            _ => true,
        }
    }

    fn matrices_resonate(&self, x: MatrixId, y: MatrixId) -> bool {
        let (mx, my) = (self.matrix(x), self.matrix(y));
        mx.sign == my.sign
            && mx.cause.len() == my.cause.len()
            && mx.effect.len() == my.effect.len()
            && self
                .cause(x)
                .zip(self.cause(y))
                .all(|((a, na), (b, nb))| na == nb && self.resonate(a, b))
            && self
                .effect(x)
                .zip(self.effect(y))
                .all(|((a, na), (b, nb))| na == nb && self.resonate(a, b))
    }

    /// `a.includes(b)`: every cause event of `b` (ignoring those that mention `I`, the agent
    /// itself) resonates with some cause event of `a`; a negated event of `b` ("x must not
    /// hold") is matched when no positive event of `a` resonates with it. The goal test and
    /// the precedent test.
    pub fn includes(&self, a: MatrixId, b: MatrixId) -> bool {
        self.cause(b).all(|(eb, nb)| {
            if eb.iter().any(|l| l.sign == self.i) {
                return true;
            }
            let found = self.cause(a).any(|(ea, na)| !na && self.resonate(ea, eb));
            if nb { !found } else { found }
        })
    }
}

#[cfg(test)]
mod tests;
