//! A precedent's words: its plan's explanation in role terms, filled in for a replay that
//! meets the facts the plan touches as the original did.

use super::{Precedent, RoleAtom};
use crate::engine::explain::{self, Trace};
use serde::{Deserialize, Serialize};

/// A whole plan's explanation with roles for objects: its sentences, its summary and its
/// sub-plans' labels, each a [`Template`]. It holds for a replay whose start situation agrees
/// with the original's on every fact the plan touches (`touched`, with the truth each had at
/// the start): the replay then runs through the same situations, up to the renaming, and its
/// causal links and so its words are the same.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Words {
    pub steps: Vec<Template>,
    pub summary: Template,
    pub parts: Vec<(usize, usize, Template)>,
    pub touched: Vec<(RoleAtom, bool)>,
    /// The order in which the summary lists the effects (indices), when it is the same for
    /// every binding: the renaming-free order depends on the roles only, unless two effects
    /// tie on it. Empty: worked out at each fill.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goal_order: Vec<u32>,
}

/// Text with roles in it: `["I unstack ", 0, " ", 1, "."]` (a number is a role's index).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Template(pub Vec<Piece>);

#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Piece {
    Text(String),
    Role(u32),
}

/// Marks around a role's index while a template is being written (control characters, which
/// no name or phrase holds).
const OPEN: char = '\u{1}';
const CLOSE: char = '\u{2}';

/// Role k written into text that becomes a template.
pub(super) fn placeholder(k: u32) -> String {
    format!("{OPEN}{k}{CLOSE}")
}

impl Template {
    /// The template of text holding [`placeholder`]s.
    pub(super) fn parse(text: &str) -> Self {
        let mut pieces = vec![];
        let mut parts = text.split(OPEN);
        if let Some(first) = parts.next().filter(|t| !t.is_empty()) {
            pieces.push(Piece::Text(first.to_string()));
        }
        for part in parts {
            let (k, rest) = part.split_once(CLOSE).unwrap_or(("", part));
            if let Ok(k) = k.parse::<u32>() {
                pieces.push(Piece::Role(k));
            }
            if !rest.is_empty() {
                pieces.push(Piece::Text(rest.to_string()));
            }
        }
        Template(pieces)
    }

    /// The text with each role's object.
    pub fn fill(&self, binding: &[String]) -> String {
        let mut out = String::with_capacity(128);
        for piece in &self.0 {
            match piece {
                Piece::Text(t) => out.push_str(t),
                Piece::Role(k) => out.push_str(binding.get(*k as usize).map_or("?", String::as_str)),
            }
        }
        out
    }
}

/// A precedent's words filled for a binding: sentences, summary, sub-plans (from, to, label).
pub type Filled = (Vec<String>, String, Vec<(usize, usize, String)>);

impl Words {
    /// The explanation of `p` for a binding: (sentences, summary, sub-plans). The summary's
    /// goal list is made from the effects, ordered as a fresh explanation orders it.
    pub fn fill(&self, p: &Precedent, binding: &[String]) -> Filled {
        let phrase = |e: &RoleAtom| {
            let args: Vec<&str> = e.roles.iter().map(|&r| binding[r as usize].as_str()).collect();
            explain::fact_phrase(&e.pred, &args)
        };
        let goals = if self.goal_order.len() == p.effects.len() && !p.effects.is_empty() {
            let phrases: Vec<String> = self
                .goal_order
                .iter()
                .map(|&k| phrase(&p.effects[k as usize]))
                .collect();
            explain::list(&phrases)
        } else {
            let keys = place_keys(p);
            explain::goal_list(keys.into_iter().zip(p.effects.iter().map(phrase)).collect())
        };
        (
            self.steps.iter().map(|t| t.fill(binding)).collect(),
            self.summary.fill(binding).replace(explain::GOALS, &goals),
            self.parts.iter().map(|(a, b, t)| (*a, *b, t.fill(binding))).collect(),
        )
    }
}

/// Each effect's place in the renaming-free order of a fresh explanation: its predicate
/// and where its roles first appear in the columns.
fn place_keys(p: &Precedent) -> Vec<String> {
    let mut first: Vec<Option<usize>> = vec![None; p.roles.len()];
    let mut n = 0;
    for &r in p.columns.iter().flat_map(|c| c.roles.iter()) {
        if first[r as usize].is_none() {
            first[r as usize] = Some(n);
            n += 1;
        }
    }
    p.effects
        .iter()
        .map(|e| explain::place_key(&e.pred, e.roles.iter().map(|&r| first[r as usize])))
        .collect()
}

/// The order of `p`'s effects in its summary when no two tie on their place (then it holds
/// for every binding); empty otherwise.
pub(super) fn goal_order(p: &Precedent) -> Vec<u32> {
    let keys = place_keys(p);
    let mut order: Vec<u32> = (0..keys.len() as u32).collect();
    order.sort_by(|&a, &b| keys[a as usize].cmp(&keys[b as usize]));
    if order.windows(2).any(|w| keys[w[0] as usize] == keys[w[1] as usize]) {
        return vec![];
    }
    order
}

/// Each fact's truth at the start of a trace, as far as the steps reveal it (a goal fact no
/// step touches held all along).
pub(super) fn start_truth(trace: &Trace) -> Vec<bool> {
    let mut known: Vec<Option<bool>> = vec![None; trace.names.len()];
    let mut set = |f: u32, v: bool| {
        let k = &mut known[f as usize];
        if k.is_none() {
            *k = Some(v);
        }
    };
    for st in &trace.steps {
        st.pre.iter().for_each(|&f| set(f, true));
        st.pre_neg.iter().for_each(|&f| set(f, false));
        // Changed by the step: it was the opposite before; named but unchanged: as named.
        st.made_true.iter().for_each(|&f| set(f, false));
        st.made_false.iter().for_each(|&f| set(f, true));
        st.add.iter().for_each(|&f| set(f, true));
        st.del.iter().for_each(|&f| set(f, false));
    }
    known.into_iter().map(|k| k.unwrap_or(true)).collect()
}
