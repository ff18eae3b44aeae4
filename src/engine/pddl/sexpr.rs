//! S-expression reader with source positions: the first stage of the PDDL front end.

use super::error::{PddlError, Pos};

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

/// Reads every top-level expression of `text`. Atoms are lower-cased (PDDL is case-insensitive).
pub fn read_all(text: &str) -> Result<Vec<SExpr>, PddlError> {
    let mut stack: Vec<(Vec<SExpr>, Pos)> = Vec::new();
    let mut top = Vec::new();
    let mut line = 1u32;
    let mut col = 1u32;
    let mut chars = text.char_indices().peekable();
    while let Some(&(i, c)) = chars.peek() {
        let here = Pos { line, col };
        match c {
            '\n' => {
                chars.next();
                line += 1;
                col = 1;
            }
            c if c.is_whitespace() => {
                chars.next();
                col += 1;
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
                chars.next();
                col += 1;
                stack.push((Vec::new(), here));
            }
            ')' => {
                chars.next();
                col += 1;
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
                    if c.is_whitespace() || c == '(' || c == ')' || c == ';' {
                        end = j;
                        break;
                    }
                    chars.next();
                    col += 1;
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
        assert_eq!(l[2].pos(), Pos { line: 3, col: 3 });
    }

    #[test]
    fn unbalanced_parentheses_name_the_place() {
        let err = read_all("(a\n (b c)").unwrap_err();
        assert_eq!(err.pos(), Some(Pos { line: 1, col: 1 }));
        let err = read_all("(a)\n  )").unwrap_err();
        assert_eq!(err.pos(), Some(Pos { line: 2, col: 3 }));
    }
}
