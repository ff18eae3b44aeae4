//! Random spatial tasks for tests and benchmarks: a 729×729 map with 5–30 random walls and
//! tables, a random start and goal for a disc agent. Seeded, so reproducible.

use crate::engine::generate::Rng;

/// hiermap's own spatial domain file (types the loader reads; actions are built in).
pub const DOMAIN_JSON: &str = r#"{
  "domain-name": "hiermap spatial",
  "types": { "object": ["block", "table", "wall", "nothing", "agent"] },
  "actions": ["move", "rotate", "pick-up", "put-down", "clarify", "abstract"]
}
"#;

const SIZE: f64 = 729.0;
const ORIENTATIONS: [&str; 8] = [
    "above",
    "below",
    "left",
    "right",
    "above-left",
    "above-right",
    "below-left",
    "below-right",
];

fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * (rng.next_u64() % 1_000_000) as f64 / 1_000_000.0
}

fn clear(p: (f64, f64), r: f64, walls: &[[f64; 4]], tables: &[(f64, f64, f64)]) -> bool {
    let (x, y) = p;
    walls.iter().all(|w| {
        let dx = (w[0] - x).max(0.0).max(x - w[2]);
        let dy = (w[1] - y).max(0.0).max(y - w[3]);
        dx.hypot(dy) >= r + 2.0
    }) && tables
        .iter()
        .all(|&(tx, ty, tr)| (tx - x).hypot(ty - y) >= r + tr + 2.0)
}

/// A random task (JSON text) for [`DOMAIN_JSON`].
pub fn random_task(seed: u64) -> String {
    let mut rng = Rng::new(seed);
    let r = 10.0;
    let n_walls = 5 + rng.below(26);
    let mut walls: Vec<[f64; 4]> = vec![];
    let mut tables: Vec<(f64, f64, f64)> = vec![];
    for _ in 0..n_walls {
        if rng.below(4) == 0 {
            // A table now and then (they count among the 5–30 obstacles).
            let tr = uniform(&mut rng, 10.0, 20.0);
            tables.push((
                uniform(&mut rng, 40.0, SIZE - 40.0),
                uniform(&mut rng, 40.0, SIZE - 40.0),
                tr,
            ));
            continue;
        }
        let (len, thick) = (uniform(&mut rng, 40.0, 250.0), uniform(&mut rng, 4.0, 16.0));
        let (x, y) = (uniform(&mut rng, 0.0, SIZE), uniform(&mut rng, 0.0, SIZE));
        let w = if rng.below(2) == 0 {
            [x, y, (x + len).min(SIZE), y + thick]
        } else {
            [x, y, x + thick, (y + len).min(SIZE)]
        };
        walls.push(w);
    }
    // A table whose centre a later wall covers stands in the wall: the loader refuses that.
    tables.retain(|&(tx, ty, _)| {
        !walls
            .iter()
            .any(|w| tx >= w[0] && tx <= w[2] && ty >= w[1] && ty <= w[3])
    });
    let point = |rng: &mut Rng| loop {
        let p = (
            uniform(rng, r + 1.0, SIZE - r - 1.0),
            uniform(rng, r + 1.0, SIZE - r - 1.0),
        );
        if clear(p, r, &walls, &tables) {
            return p;
        }
    };
    let start = point(&mut rng);
    let goal = point(&mut rng);
    let (so, go) = (ORIENTATIONS[rng.below(8)], ORIENTATIONS[rng.below(8)]);
    let mut all_walls = vec![
        "[-20, -20, 749, -20]".to_string(),
        "[-20, -20, -20, 749]".into(),
        "[-20, 749, 749, 749]".into(),
        "[749, -20, 749, 749]".into(),
    ];
    all_walls.extend(
        walls
            .iter()
            .map(|w| format!("[{:.1}, {:.1}, {:.1}, {:.1}]", w[0], w[1], w[2], w[3])),
    );
    let objects = |agent: (f64, f64)| {
        let mut s = format!(r#""agent": {{"x": {:.1}, "y": {:.1}, "r": {r}}}"#, agent.0, agent.1);
        for (i, t) in tables.iter().enumerate() {
            s.push_str(&format!(
                r#", "table-{}": {{"x": {:.1}, "y": {:.1}, "r": {:.1}}}"#,
                i + 1,
                t.0,
                t.1,
                t.2
            ));
        }
        s
    };
    format!(
        r#"{{
  "task-name": "random-{seed}",
  "agents": ["I"],
  "map": {{ "wall": [{}], "map_size": [729, 729] }},
  "global-start": {{ "agent-actuator": {{"handempty": {{"cause": [], "effect": []}}}}, "agent-orientation": "{so}",
                     "objects": {{ {} }} }},
  "global-finish": {{ "agent-actuator": {{"handempty": {{"cause": [], "effect": []}}}}, "agent-orientation": "{go}",
                      "objects": {{ {} }} }}
}}
"#,
        all_walls.join(", "),
        objects(start),
        objects(goal)
    )
}
