//! The shape of a set of atoms, invariant under renaming of its objects: the key under which
//! the experience base finds precedents whose effects have the same structure as a task's
//! goal. Colour refinement (1-dimensional Weisfeiler–Leman) over the objects, starting from
//! their types; equal structures always get equal keys, and the rare unequal structures that
//! share a key are told apart by binding.

use super::ObjectTypes;
use rustc_hash::FxHashMap;
use std::hash::Hash;

const ROUNDS: usize = 3;

fn fnv(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

const SEED: u64 = 0xcbf2_9ce4_8422_2325;

/// The key of atoms over nodes of any kind; `label` gives a node's type.
pub fn shape_key<'l, N: Copy + Eq + Hash, S: AsRef<str>>(
    atoms: &[(S, Vec<N>)],
    label: impl Fn(N) -> &'l str,
) -> String {
    let mut colour: FxHashMap<N, u64> = FxHashMap::default();
    for (_, args) in atoms {
        for &n in args {
            colour.entry(n).or_insert_with(|| fnv(label(n).as_bytes(), SEED));
        }
    }
    let atom_code = |colour: &FxHashMap<N, u64>, pred: &str, args: &[N]| {
        let mut h = fnv(pred.as_bytes(), SEED);
        for n in args {
            h = fnv(&colour[n].to_le_bytes(), h);
        }
        h
    };
    for _ in 0..ROUNDS {
        // Each node's new colour: its colour and the sorted codes of the atoms it sits in,
        // each with its position there.
        let mut seen: FxHashMap<N, Vec<u64>> = FxHashMap::default();
        for (pred, args) in atoms {
            let code = atom_code(&colour, pred.as_ref(), args);
            for (k, &n) in args.iter().enumerate() {
                seen.entry(n).or_default().push(fnv(&(k as u64).to_le_bytes(), code));
            }
        }
        let next: FxHashMap<N, u64> = seen
            .into_iter()
            .map(|(n, mut codes)| {
                codes.sort_unstable();
                let h = codes.iter().fold(colour[&n], |h, c| fnv(&c.to_le_bytes(), h));
                (n, h)
            })
            .collect();
        colour = next;
    }
    let mut codes: Vec<u64> = atoms
        .iter()
        .map(|(pred, args)| atom_code(&colour, pred.as_ref(), args))
        .collect();
    codes.sort_unstable();
    let h = codes.iter().fold(SEED, |h, c| fnv(&c.to_le_bytes(), h));
    format!("g{h:016x}")
}

/// The key of a task's goal atoms (objects labelled by their declared types).
pub fn goal_key(goal: &[(String, Vec<String>)], types: &ObjectTypes) -> String {
    let atoms: Vec<(&str, Vec<&str>)> = goal
        .iter()
        .map(|(p, args)| (p.as_str(), args.iter().map(String::as_str).collect()))
        .collect();
    shape_key(&atoms, |n: &str| types.get(n).map_or("object", String::as_str))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn atoms(v: &[(&str, &[&str])]) -> Vec<(String, Vec<String>)> {
        v.iter()
            .map(|(p, a)| (p.to_string(), a.iter().map(|x| x.to_string()).collect()))
            .collect()
    }

    fn blocks(names: &[&str]) -> ObjectTypes {
        names.iter().map(|n| (n.to_string(), "block".to_string())).collect()
    }

    #[test]
    fn renaming_and_order_keep_the_key_structure_changes_it() {
        let t = blocks(&["a", "b", "c", "x", "y", "z"]);
        let k1 = goal_key(&atoms(&[("on", &["a", "b"]), ("on", &["b", "c"])]), &t);
        let k2 = goal_key(&atoms(&[("on", &["y", "z"]), ("on", &["x", "y"])]), &t);
        assert_eq!(k1, k2);
        // A tower of three vs. two towers of two.
        let k3 = goal_key(&atoms(&[("on", &["a", "b"]), ("on", &["c", "x"])]), &t);
        assert_ne!(k1, k3);
        // Direction matters: a on b and c on b (two on one) vs a chain.
        let k4 = goal_key(&atoms(&[("on", &["a", "b"]), ("on", &["c", "b"])]), &t);
        assert_ne!(k1, k4);
        assert_ne!(k3, k4);
    }

    #[test]
    fn types_are_part_of_the_shape() {
        let mut t = blocks(&["a", "b"]);
        let k1 = goal_key(&atoms(&[("at", &["a", "b"])]), &t);
        t.insert("b".into(), "place".into());
        assert_ne!(k1, goal_key(&atoms(&[("at", &["a", "b"])]), &t));
    }
}
