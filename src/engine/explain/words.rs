//! Turning facts into words without a domain-specific template: the predicate's name and
//! arity decide the phrase ("b is on a", "the lift is at f2", "I am holding b").

const PREPOSITIONS: &[&str] = &[
    "at", "in", "on", "to", "from", "above", "below", "near", "under", "inside", "with", "of",
];

fn words(pred: &str) -> Vec<&str> {
    pred.split(['-', '_']).filter(|w| !w.is_empty()).collect()
}

/// "b is on a" for `(on b a)`, "b is clear" for `(clear b)`, "handempty holds" for `(handempty)`.
pub fn fact_phrase(pred: &str, args: &[&str]) -> String {
    let w = words(pred);
    let last = w.last().copied().unwrap_or("");
    let phrase = w.join(" ");
    let verbish = last.ends_with("ing");
    match args {
        [] => format!("{phrase} holds"),
        [a] if PREPOSITIONS.contains(&last) && w.len() > 1 => {
            format!("the {} is {} {a}", w[..w.len() - 1].join(" "), last)
        }
        // A one-place "-ing" predicate belongs to the planning agent itself: "I am holding b".
        [a] if verbish => format!("I am {phrase} {a}"),
        [a] => format!("{a} is {phrase}"),
        [a, b] if verbish || PREPOSITIONS.contains(&last) => format!("{a} is {phrase} {b}"),
        [a, b] => format!("the {phrase} of {a} is {b}"),
        _ => format!("{phrase}({})", args.join(", ")),
    }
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
