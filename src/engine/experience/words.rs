//! A precedent's words: its plan's explanation in role terms, filled in for a replay that
//! meets the facts the plan touches as the original did.

use super::{Precedent, RoleAtom, WordsFit};
use crate::engine::explain::{self, Trace};
use serde::{Deserialize, Serialize};

/// A whole plan's explanation with roles for objects: its sentences, its summary and its
/// sub-plans' labels, each a [`Template`]. It holds for a replay whose start situation agrees
/// with the original's on every fact the plan touches (`touched`, with the truth each had at
/// the start): the replay then runs through the same situations, up to the renaming, and its
/// causal links and so its words are the same.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(description = "A plan's explanation in role terms.")]
pub struct Words {
    /// One sentence a step.
    pub steps: Vec<Template>,
    pub summary: Template,
    /// Sub-plans: [from, to, label].
    pub parts: Vec<(usize, usize, Template)>,
    /// Facts the plan touches, with their truth at the start.
    pub touched: Vec<(RoleAtom, bool)>,
    /// The order in which the summary lists the effects (indices), when it is the same for
    /// every binding: the renaming-free order depends on the roles only, unless two effects
    /// tie on it. Empty: worked out at each fill. Words made now write such a list into the
    /// summary itself (no goals marker left) and leave this empty; bases saved before keep it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub goal_order: Vec<u32>,
    /// Whether these words are known to fit the precedent (see [`WordsFit`]); words read
    /// from a document or a row start unknown. Not part of the words.
    #[serde(skip)]
    pub fit: WordsFit,
}

/// Text with roles in it: `["I unstack ", 0, " ", 1, "."]` in JSON (a number is a role's
/// index). Kept as the text without the roles and where each role goes, so that reading a
/// template allocates twice whatever its length and filling it is a few copies.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Default)]
pub struct Template {
    text: String,
    /// (byte offset in `text`, role), in order.
    roles: Vec<(u32, u32)>,
}

/// A piece of a template as JSON has it: a text or a role's index.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, utoipa::ToSchema)]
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
        let mut t = Template::default();
        let mut parts = text.split(OPEN);
        if let Some(first) = parts.next() {
            t.text.push_str(first);
        }
        for part in parts {
            let (k, rest) = part.split_once(CLOSE).unwrap_or(("", part));
            if let Ok(k) = k.parse::<u32>() {
                t.push_role(k);
            }
            t.text.push_str(rest);
        }
        t
    }

    /// The roles the template names, in order.
    pub(super) fn roles(&self) -> impl Iterator<Item = u32> + '_ {
        self.roles.iter().map(|&(_, k)| k)
    }

    /// How many roles it names.
    pub(super) fn role_count(&self) -> usize {
        self.roles.len()
    }

    fn push_role(&mut self, k: u32) {
        self.roles.push((self.text.len() as u32, k));
    }

    /// The pieces in order (texts between the roles; no empty text).
    pub fn pieces(&self) -> impl Iterator<Item = Piece> + '_ {
        let mut at = 0usize;
        let mut out = Vec::with_capacity(2 * self.roles.len() + 1);
        for &(off, k) in &self.roles {
            if off as usize > at {
                out.push(Piece::Text(self.text[at..off as usize].to_string()));
            }
            out.push(Piece::Role(k));
            at = off as usize;
        }
        if at < self.text.len() {
            out.push(Piece::Text(self.text[at..].to_string()));
        }
        out.into_iter()
    }

    /// The text with [`placeholder`]s for the roles (what [`Template::parse`] reads).
    fn with_placeholders(&self) -> String {
        self.pieces()
            .map(|p| match p {
                Piece::Text(t) => t,
                Piece::Role(k) => placeholder(k),
            })
            .collect()
    }

    /// Does the text (outside the roles) hold `s`?
    fn mentions(&self, s: &str) -> bool {
        self.text.contains(s)
    }

    /// The text with each role's object.
    pub fn fill(&self, binding: &[String]) -> String {
        let role = |k: u32| binding.get(k as usize).map_or("?", String::as_str);
        let len = self.text.len() + self.roles.iter().map(|&(_, k)| role(k).len()).sum::<usize>();
        let mut out = String::with_capacity(len);
        let mut at = 0usize;
        for &(off, k) in &self.roles {
            out.push_str(&self.text[at..off as usize]);
            out.push_str(role(k));
            at = off as usize;
        }
        out.push_str(&self.text[at..]);
        out
    }
}

/// Documented as JSON has it: an array of [`Piece`]s.
impl utoipa::PartialSchema for Template {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::schema::ArrayBuilder::new()
            .items(utoipa::openapi::Ref::from_schema_name("Piece"))
            .description(Some(
                "Text with roles in it: `[\"I unstack \", 0, \" \", 1, \".\"]` (a number is a role's index).",
            ))
            .into()
    }
}

impl utoipa::ToSchema for Template {
    fn schemas(schemas: &mut Vec<(String, utoipa::openapi::RefOr<utoipa::openapi::schema::Schema>)>) {
        use utoipa::{PartialSchema, ToSchema};
        schemas.push((Piece::name().into(), Piece::schema()));
        <Piece as ToSchema>::schemas(schemas);
    }
}

impl Serialize for Template {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.pieces())
    }
}

/// Read piece by piece straight into the text (serde's untagged enums buffer each value and
/// try every variant in turn: a whole plan's words are thousands of pieces, and decoding
/// them that way was most of what fetching its precedent cost).
impl<'de> Deserialize<'de> for Template {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Pieces;
        impl<'de> serde::de::Visitor<'de> for Pieces {
            type Value = Template;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a list of texts (strings) and roles' indices (numbers)")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Template, A::Error> {
                let mut t = Template::default();
                while seq.next_element_seed(PieceInto(&mut t))?.is_some() {}
                Ok(t)
            }
        }
        d.deserialize_seq(Pieces)
    }
}

/// One piece read into a template being built.
struct PieceInto<'a>(&'a mut Template);

impl<'de> serde::de::DeserializeSeed<'de> for PieceInto<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl serde::de::Visitor<'_> for PieceInto<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a text (string) or a role's index (number)")
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<(), E> {
        self.0.text.push_str(v);
        Ok(())
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<(), E> {
        let k = u32::try_from(v).map_err(|_| E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))?;
        self.0.push_role(k);
        Ok(())
    }
    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<(), E> {
        let k = u32::try_from(v).map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))?;
        self.0.push_role(k);
        Ok(())
    }
}

/// A precedent's words filled for a binding: sentences, summary, sub-plans (from, to, label).
pub type Filled = (Vec<String>, String, Vec<(usize, usize, String)>);

impl Words {
    /// The explanation of `p` for a binding: (sentences, summary, sub-plans). The summary's
    /// goal list is made from the effects, ordered as a fresh explanation orders it.
    pub fn fill(&self, p: &Precedent, binding: &[String]) -> Filled {
        let phrase = |e: &RoleAtom| {
            let args: Vec<&str> = e
                .roles
                .iter()
                .map(|&r| binding.get(r as usize).map_or("?", String::as_str))
                .collect();
            explain::fact_phrase(&e.pred, &args)
        };
        let inline = !self.summary.mentions(explain::GOALS);
        let summary = self.summary.fill(binding);
        let goals = if inline {
            String::new()
        } else if self.goal_order.len() == p.effects.len() && !p.effects.is_empty() {
            let phrases: Vec<String> = self
                .goal_order
                .iter()
                .filter_map(|&k| p.effects.get(k as usize).map(phrase))
                .collect();
            explain::list(&phrases)
        } else {
            let keys = place_keys(p);
            explain::goal_list(keys.into_iter().zip(p.effects.iter().map(phrase)).collect())
        };
        (
            self.steps.iter().map(|t| t.fill(binding)).collect(),
            if inline {
                summary
            } else {
                summary.replace(explain::GOALS, &goals)
            },
            self.parts.iter().map(|(a, b, t)| (*a, *b, t.fill(binding))).collect(),
        )
    }
}

impl Words {
    /// Do these words say, in role terms, what a fresh explanation of `trace` says, and do
    /// they name as touched exactly the facts it touches with their truth at its start?
    /// `trace` is the validator's trace of `p` replayed under `binding` (role → object).
    /// Compared in role terms (placeholders no name holds), so words that wrote an object's
    /// name where a role belongs do not pass on the one binding that names it.
    pub(super) fn says(&self, p: &Precedent, binding: &[String], trace: &Trace) -> bool {
        let role_of: rustc_hash::FxHashMap<&str, u32> = binding
            .iter()
            .enumerate()
            .map(|(r, x)| (x.as_str(), r as u32))
            .collect();
        let roles =
            |args: &[String]| -> Option<Vec<u32>> { args.iter().map(|x| role_of.get(x.as_str()).copied()).collect() };
        let mut names = Vec::with_capacity(trace.names.len());
        let mut touched = Vec::with_capacity(trace.names.len());
        for ((pred, args), was) in trace.names.iter().zip(start_truth(trace)) {
            let Some(rs) = roles(args) else { return false };
            names.push((pred.clone(), rs.iter().map(|&r| placeholder(r)).collect()));
            touched.push((
                RoleAtom {
                    pred: pred.clone(),
                    roles: rs,
                },
                was,
            ));
        }
        let mut steps = Vec::with_capacity(trace.steps.len());
        for st in &trace.steps {
            let Some(rs) = roles(&st.args) else { return false };
            steps.push(explain::TraceStep {
                args: rs.into_iter().map(placeholder).collect(),
                ..st.clone()
            });
        }
        let role_trace = Trace {
            names,
            steps,
            goal: trace.goal.clone(),
            goal_neg: trace.goal_neg.clone(),
            origin: vec![],
        };
        let mut mine = self.touched.clone();
        mine.sort();
        mine.dedup();
        touched.sort();
        touched.dedup();
        if mine != touched {
            return false;
        }
        let e = explain::explain_all(&role_trace);
        let placeholders: Vec<String> = (0..p.roles.len() as u32).map(placeholder).collect();
        let (sentences, summary, parts) = self.fill(p, &placeholders);
        sentences == e.steps && summary == e.summary && parts == e.parts
    }
}

/// `summary` with its goal list written in, the effects listed in `order` (role terms).
pub(super) fn with_goals(summary: &Template, effects: &[RoleAtom], order: &[u32]) -> Template {
    let phrases: Vec<String> = order
        .iter()
        .filter_map(|&k| {
            let e = effects.get(k as usize)?;
            let args: Vec<String> = e.roles.iter().map(|&r| placeholder(r)).collect();
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            Some(explain::fact_phrase(&e.pred, &args))
        })
        .collect();
    let text = summary.with_placeholders();
    Template::parse(&text.replace(explain::GOALS, &explain::list(&phrases)))
}

/// Each effect's place in the renaming-free order of a fresh explanation: its predicate
/// and where its roles first appear in the columns.
fn place_keys(p: &Precedent) -> Vec<String> {
    let mut first: Vec<Option<usize>> = vec![None; p.roles.len()];
    let mut n = 0;
    for &r in p.columns.iter().flat_map(|c| c.roles.iter()) {
        if let Some(f @ None) = first.get_mut(r as usize) {
            *f = Some(n);
            n += 1;
        }
    }
    p.effects
        .iter()
        .map(|e| {
            explain::place_key(
                &e.pred,
                e.roles.iter().map(|&r| first.get(r as usize).copied().flatten()),
            )
        })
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_template_reads_and_writes_its_pieces_and_fills_roles() {
        let t = Template::parse(&format!("I unstack {} from {}.", placeholder(0), placeholder(1)));
        let json = serde_json::to_string(&t).unwrap();
        assert_eq!(json, r#"["I unstack ",0," from ",1,"."]"#);
        let back: Template = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
        assert_eq!(t.fill(&["b".into(), "a".into()]), "I unstack b from a.");
        // A role the binding lacks shows as "?"; roles at either end and side by side.
        let edge: Template = serde_json::from_str(r#"[0,1," and ",2]"#).unwrap();
        assert_eq!(edge.fill(&["x".into(), "y".into()]), "xy and ?");
        assert_eq!(serde_json::to_string(&edge).unwrap(), r#"[0,1," and ",2]"#);
        assert_eq!(serde_json::from_str::<Template>("[]").unwrap().fill(&[]), "");
    }

    #[test]
    fn a_template_with_a_piece_of_another_kind_is_refused() {
        for bad in [
            r#"["a", true]"#,
            r#"["a", -1]"#,
            r#"["a", 4294967296]"#,
            r#"["a", 1.5]"#,
            r#""a""#,
        ] {
            let e = serde_json::from_str::<Template>(bad).unwrap_err().to_string();
            assert!(e.contains("text") || e.contains("role"), "{bad}: {e}");
        }
    }
}
