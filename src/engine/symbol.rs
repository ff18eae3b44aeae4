//! Interned, lower-cased names. PDDL is case-insensitive, so interning lower-cases once and
//! every later comparison is a `u32` compare.

use rustc_hash::FxHashMap;

/// An interned name.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Debug)]
pub struct Sym(pub u32);

/// Owns the text of every [`Sym`] of one task. Not global: each task (and thread) has its own.
#[derive(Default, Clone, Debug)]
pub struct Interner {
    names: Vec<Box<str>>,
    index: FxHashMap<Box<str>, Sym>,
}

impl Interner {
    pub fn new() -> Self {
        Self::default()
    }

    /// Interns `name` lower-cased.
    pub fn intern(&mut self, name: &str) -> Sym {
        if let Some(&s) = self.index.get(name) {
            return s;
        }
        let lower: Box<str> = name.to_ascii_lowercase().into();
        if let Some(&s) = self.index.get(&*lower) {
            return s;
        }
        let s = Sym(self.names.len() as u32);
        self.names.push(lower.clone());
        self.index.insert(lower, s);
        s
    }

    /// The symbol of `name`, if it was interned.
    pub fn get(&self, name: &str) -> Option<Sym> {
        self.index
            .get(name)
            .or_else(|| self.index.get(&*name.to_ascii_lowercase()))
            .copied()
    }

    pub fn name(&self, s: Sym) -> &str {
        &self.names[s.0 as usize]
    }

    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interning_is_case_insensitive_and_stable() {
        let mut i = Interner::new();
        let a = i.intern("On");
        let b = i.intern("on");
        let c = i.intern("ON");
        let d = i.intern("clear");
        assert_eq!(a, b);
        assert_eq!(b, c);
        assert_ne!(a, d);
        assert_eq!(i.name(a), "on");
        assert_eq!(i.get("CLEAR"), Some(d));
        assert_eq!(i.get("holding"), None);
        assert_eq!(i.len(), 2);
    }
}
