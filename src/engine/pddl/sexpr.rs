//! S-expression reader with source positions: the first stage of the PDDL front end.

use super::error::{PddlError, PddlFile, Pos};
use crate::engine::budget::Budget;

/// One s-expression: an atom or a parenthesised list, each with where it starts.
#[derive(Clone, Debug, PartialEq)]
pub enum SExpr {
    Atom(String, Pos),
    List(Vec<SExpr>, Pos),
}

impl SExpr {
    pub fn pos(&self) -> Pos {
        match self {
            SExpr::Atom(_, p) | SExpr::List(_, p) => *p,
        }
    }

    /// The atom's text lower-cased, or `None` for a list.
    pub fn atom(&self) -> Option<&str> {
        match self {
            SExpr::Atom(a, _) => Some(a),
            SExpr::List(..) => None,
        }
    }

    pub fn list(&self) -> Option<&[SExpr]> {
        match self {
            SExpr::List(items, _) => Some(items),
            SExpr::Atom(..) => None,
        }
    }

    /// The head atom of a list (`and` in `(and …)`).
    pub fn head(&self) -> Option<&str> {
        self.list().and_then(|l| l.first()).and_then(SExpr::atom)
    }
}

/// Deepest nesting of parentheses the reader accepts. Everything downstream (conversion,
/// normalisation, checks, dropping the tree) recurses once per level, so this bound is what
/// keeps a hostile file from overflowing a thread's stack; real domains nest below 20.
pub const MAX_DEPTH: usize = 256;

/// Reads every top-level expression of `text`. Atoms are lower-cased (PDDL is case-insensitive).
pub fn read_all(text: &str) -> Result<Vec<SExpr>, PddlError> {
    read_all_in(text, &Budget::unlimited())
}

/// [`read_all`] under a budget (checked as the text is read).
pub fn read_all_in(text: &str, budget: &Budget) -> Result<Vec<SExpr>, PddlError> {
    read_file_in(text, PddlFile::Domain, budget)
}

/// [`read_all_in`] of one of a task's files: every place read says it is in `file`.
pub fn read_file_in(text: &str, file: PddlFile, budget: &Budget) -> Result<Vec<SExpr>, PddlError> {
    // A leading byte-order mark is no text: skipping it keeps columns as an editor shows them.
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut stack: Vec<(Vec<SExpr>, Pos)> = Vec::new();
    let mut top = Vec::new();
    let mut line = 1u32;
    let mut col = 1u32;
    let mut chars = text.char_indices().peekable();
    while let Some(&(i, c)) = chars.peek() {
        budget.tick()?;
        let here = Pos { line, col, file };
        match c {
            '\n' => {
                chars.next();
                line = line.saturating_add(1);
                col = 1;
            }
            c if c.is_whitespace() => {
                chars.next();
                col = col.saturating_add(1);
            }
            ';' => {
                while let Some(&(_, c)) = chars.peek() {
                    if c == '\n' {
                        break;
                    }
                    chars.next();
                }
            }
            '(' => {
                if stack.len() >= MAX_DEPTH {
                    return Err(PddlError::syntax(
                        here,
                        format!("parentheses nested deeper than {MAX_DEPTH} levels"),
                    ));
                }
                chars.next();
                col = col.saturating_add(1);
                stack.push((Vec::new(), here));
            }
            ')' => {
                chars.next();
                col = col.saturating_add(1);
                let Some((items, start)) = stack.pop() else {
                    return Err(PddlError::syntax(here, "unexpected ')' with no matching '('"));
                };
                let e = SExpr::List(items, start);
                match stack.last_mut() {
                    Some((parent, _)) => parent.push(e),
                    None => top.push(e),
                }
            }
            _ => {
                let start = i;
                let mut end = text.len();
                while let Some(&(j, c)) = chars.peek() {
                    // A `?` always starts a variable, as VAL and Fast Downward read it:
                    // `(aircraft?a)` is `(aircraft ?a)`.
                    if c.is_whitespace() || c == '(' || c == ')' || c == ';' || (c == '?' && j > start) {
                        end = j;
                        break;
                    }
                    chars.next();
                    col = col.saturating_add(1);
                }
                let e = SExpr::Atom(text[start..end].to_ascii_lowercase(), here);
                match stack.last_mut() {
                    Some((parent, _)) => parent.push(e),
                    None => top.push(e),
                }
            }
        }
    }
    if let Some((_, start)) = stack.pop() {
        return Err(PddlError::syntax(start, "'(' is never closed (the file ends first)"));
    }
    Ok(top)
}

/// The text of a PDDL file read as bytes: a fault names the line:column of the first byte
/// that is not UTF-8 (columns count characters, a leading byte-order mark none).
pub fn text_of(bytes: &[u8]) -> Result<&str, PddlError> {
    match std::str::from_utf8(bytes) {
        Ok(t) => Ok(t),
        Err(e) => {
            let good = &bytes[..e.valid_up_to()];
            // The valid prefix is UTF-8 by construction.
            let good = std::str::from_utf8(good).unwrap_or_default();
            let good = good.strip_prefix('\u{feff}').unwrap_or(good);
            let line = good.matches('\n').count() + 1;
            let last = good.rfind('\n').map_or(good, |k| &good[k + 1..]);
            let col = last.chars().count() + 1;
            Err(PddlError::syntax(
                Pos::at(
                    u32::try_from(line).unwrap_or(u32::MAX),
                    u32::try_from(col).unwrap_or(u32::MAX),
                ),
                format!(
                    "the file is not UTF-8 text (byte 0x{:02x} at offset {})",
                    bytes[e.valid_up_to()],
                    e.valid_up_to()
                ),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_nested_lists_with_positions() {
        let e = read_all("; c\n(define (Domain X)\n  (:types a b))").unwrap();
        assert_eq!(e.len(), 1);
        let l = e[0].list().unwrap();
        assert_eq!(l[0].atom(), Some("define"));
        assert_eq!(l[1].head(), Some("domain"));
        assert_eq!(l[1].list().unwrap()[1].atom(), Some("x"));
        assert_eq!(l[2].pos(), Pos::at(3, 3));
    }

    #[test]
    fn unbalanced_parentheses_name_the_place() {
        let err = read_all("(a\n (b c)").unwrap_err();
        assert_eq!(err.pos(), Some(Pos::at(1, 1)));
        let err = read_all("(a)\n  )").unwrap_err();
        assert_eq!(err.pos(), Some(Pos::at(2, 3)));
    }

    #[test]
    fn nesting_is_bounded_and_named_at_the_first_too_deep_paren() {
        let deep = format!("{}{}", "(and ".repeat(20_000), ")".repeat(20_000));
        let err = read_all(&deep).unwrap_err();
        assert_eq!(err.pos(), Some(Pos::at(1, 5 * MAX_DEPTH as u32 + 1)), "{err}");
        let ok = format!("{}{}", "(".repeat(MAX_DEPTH), ")".repeat(MAX_DEPTH));
        assert!(read_all(&ok).is_ok());
    }

    #[test]
    fn a_bom_is_skipped_and_bad_bytes_are_placed() {
        let err = read_all("\u{feff}(a)\n  )").unwrap_err();
        assert_eq!(err.pos(), Some(Pos::at(2, 3)));
        let err = text_of(b"\xef\xbb\xbf(a\n (b \xff c))").unwrap_err();
        assert_eq!(err.pos(), Some(Pos::at(2, 5)), "{err}");
        assert_eq!(text_of(b"(a)").unwrap(), "(a)");
    }
}
