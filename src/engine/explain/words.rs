//! Turning facts into words without a domain-specific template: the predicate's name and
//! arity decide the phrase ("b is on a", "the lift is at f2", "I am holding b").

const PREPOSITIONS: &[&str] = &[
    "at", "in", "on", "to", "from", "above", "below", "near", "under", "inside", "with", "of",
];

fn words(pred: &str) -> Vec<&str> {
    pred.split(['-', '_']).filter(|w| !w.is_empty()).collect()
}

/// The words around a fact's arguments, fixed by its predicate and arity: the phrase is
/// `parts[0] a parts[1] b parts[2]` ("" around a missing argument).
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    parts: Vec<String>,
    /// More than two arguments: `phrase(a, b, c)`.
    listed: bool,
}

impl Shape {
    pub fn of(pred: &str, arity: usize) -> Self {
        let w = words(pred);
        let last = w.last().copied().unwrap_or("");
        let phrase = w.join(" ");
        let verbish = last.ends_with("ing");
        let parts = |v: &[&str]| v.iter().map(|x| x.to_string()).collect();
        let (parts, listed) = match arity {
            0 => (vec![format!("{phrase} holds")], false),
            1 if PREPOSITIONS.contains(&last) && w.len() > 1 => (
                parts(&[&format!("the {} is {} ", w[..w.len() - 1].join(" "), last), ""]),
                false,
            ),
            // A one-place "-ing" predicate belongs to the planning agent itself: "I am holding b".
            1 if verbish => (parts(&[&format!("I am {phrase} "), ""]), false),
            1 => (parts(&["", &format!(" is {phrase}")]), false),
            2 if verbish || PREPOSITIONS.contains(&last) => (parts(&["", &format!(" is {phrase} "), ""]), false),
            2 => (parts(&[&format!("the {phrase} of "), " is ", ""]), false),
            _ => (parts(&[&format!("{phrase}(")]), true),
        };
        Shape { parts, listed }
    }

    pub fn render(&self, args: &[impl AsRef<str>]) -> String {
        let mut s = String::with_capacity(32);
        if self.listed {
            s.push_str(&self.parts[0]);
            for (k, a) in args.iter().enumerate() {
                if k > 0 {
                    s.push_str(", ");
                }
                s.push_str(a.as_ref());
            }
            s.push(')');
            return s;
        }
        for (k, part) in self.parts.iter().enumerate() {
            if k > 0 {
                s.push_str(args[k - 1].as_ref());
            }
            s.push_str(part);
        }
        s
    }
}

/// "b is on a" for `(on b a)`, "b is clear" for `(clear b)`, "handempty holds" for `(handempty)`.
pub fn fact_phrase(pred: &str, args: &[&str]) -> String {
    Shape::of(pred, args.len()).render(args)
}

/// The negation of a phrase: "b is no longer clear".
pub fn negate(phrase: &str) -> String {
    if let Some(rest) = phrase.strip_prefix("I am ") {
        format!("I am no longer {rest}")
    } else if let Some(i) = phrase.find(" is ") {
        format!("{} is no longer {}", &phrase[..i], &phrase[i + 4..])
    } else if let Some(p) = phrase.strip_suffix(" holds") {
        format!("{p} no longer holds")
    } else {
        format!("not {phrase}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phrases_follow_the_predicate_shape() {
        assert_eq!(fact_phrase("on", &["b", "a"]), "b is on a");
        assert_eq!(fact_phrase("clear", &["b"]), "b is clear");
        assert_eq!(fact_phrase("lift-at", &["f2"]), "the lift is at f2");
        assert_eq!(fact_phrase("holding", &["a1", "b"]), "a1 is holding b");
        assert_eq!(fact_phrase("handempty", &[]), "handempty holds");
        assert_eq!(fact_phrase("origin", &["p1", "f3"]), "the origin of p1 is f3");
        assert_eq!(fact_phrase("holding", &["b"]), "I am holding b");
        assert_eq!(negate("I am holding b"), "I am no longer holding b");
        assert_eq!(negate("b is clear"), "b is no longer clear");
        assert_eq!(negate("handempty holds"), "handempty no longer holds");
    }
}
