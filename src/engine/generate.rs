//! Random blocks-world problems for tests and benchmarks: towers built from a seeded
//! SplitMix64 generator, so the same seed gives the same problem on every machine.

/// A small deterministic generator (SplitMix64).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `0..n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// The 4-operator blocks world, as hiermap's own fixture.
pub const BLOCKS_DOMAIN: &str = "\
; The four-operator blocks world (hiermap's own fixture).
(define (domain blocks)
  (:requirements :strips :typing)
  (:types block)
  (:predicates (on ?x - block ?y - block) (ontable ?x - block) (clear ?x - block)
               (handempty) (holding ?x - block))
  (:action pick-up
    :parameters (?x - block)
    :precondition (and (clear ?x) (ontable ?x) (handempty))
    :effect (and (holding ?x) (not (ontable ?x)) (not (clear ?x)) (not (handempty))))
  (:action put-down
    :parameters (?x - block)
    :precondition (holding ?x)
    :effect (and (ontable ?x) (clear ?x) (handempty) (not (holding ?x))))
  (:action stack
    :parameters (?x - block ?y - block)
    :precondition (and (holding ?x) (clear ?y))
    :effect (and (on ?x ?y) (clear ?x) (handempty) (not (holding ?x)) (not (clear ?y))))
  (:action unstack
    :parameters (?x - block ?y - block)
    :precondition (and (on ?x ?y) (clear ?x) (handempty))
    :effect (and (holding ?x) (clear ?y) (not (on ?x ?y)) (not (clear ?x)) (not (handempty)))))
";

/// Random towers: each block goes on the table or on top of a random existing tower.
fn towers(n: usize, rng: &mut Rng) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let mut towers: Vec<Vec<usize>> = vec![];
    for b in order {
        let k = rng.below(towers.len() + 1);
        if k == towers.len() {
            towers.push(vec![b]);
        } else {
            towers[k].push(b);
        }
    }
    towers
}

/// A random problem with `n` blocks for [`BLOCKS_DOMAIN`].
pub fn blocks_problem(n: usize, seed: u64) -> String {
    let mut rng = Rng::new(seed);
    let name = |b: usize| format!("b{}", b + 1);
    let init = towers(n, &mut rng);
    let goal = towers(n, &mut rng);
    let mut s = format!("(define (problem blocks-{n}-{seed})\n  (:domain blocks)\n  (:objects");
    for b in 0..n {
        s.push(' ');
        s.push_str(&name(b));
    }
    s.push_str(" - block)\n  (:init (handempty)");
    for t in &init {
        s.push_str(&format!(
            "\n    (ontable {}) (clear {})",
            name(t[0]),
            name(*t.last().unwrap())
        ));
        for w in t.windows(2) {
            s.push_str(&format!(" (on {} {})", name(w[1]), name(w[0])));
        }
    }
    s.push_str(")\n  (:goal (and");
    for t in &goal {
        for w in t.windows(2) {
            s.push_str(&format!(" (on {} {})", name(w[1]), name(w[0])));
        }
        if t.len() == 1 {
            s.push_str(&format!(" (ontable {})", name(t[0])));
        }
    }
    s.push_str(")))\n");
    s
}
