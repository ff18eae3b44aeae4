use hiermap::engine::experience::{KnownId, structure_id};
use hiermap::engine::pddl;
use hiermap::engine::{Hooks, PlanOptions, plan_pddl, planner};
use std::time::Instant;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = args.get(1).cloned().unwrap_or("task10".into());
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let dir = "../shared/benchmarks/pddl/blocks";
    let d = pddl::parse_domain(&std::fs::read_to_string(format!("{dir}/domain.pddl")).unwrap()).unwrap();
    let p = pddl::parse_problem(&std::fs::read_to_string(format!("{dir}/{task}.pddl")).unwrap(), &d).unwrap();
    let opts = PlanOptions::default();
    let t = Instant::now();
    let cold = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap();
    let cold_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut cms = vec![];
    let hot: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(50);
    for _ in 0..hot {
        cms.push(plan_pddl(&d, &p, &opts, Hooks::default()).unwrap().stats.planning_ms);
    }
    cms.sort_by(|a, b| a.partial_cmp(b).unwrap());
    if hot > 0 {
        println!("hot cold median {:.4} ms", cms[hot / 2]);
    }
    let ps = planner::precedents_of(&d, &p, &cold).unwrap();
    let mut opts = opts;
    opts.precedents = ps
        .into_iter()
        .map(|mut p| {
            p.known_id = KnownId::new(structure_id(&p));
            p
        })
        .collect();
    let mut ms = vec![];
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let store = (std::env::var("STORE").is_ok()).then(|| {
        let _ = std::fs::remove_file("/tmp/rp.db");
        let st = rt.block_on(hiermap::store::Store::open("sqlite:///tmp/rp.db")).unwrap();
        rt.block_on(st.save_all("pddl", &cold, &opts.precedents)).unwrap();
        hiermap::planning::Experience {
            store: st,
            rt: rt.handle().clone(),
        }
    });
    let flush_mb: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut junk = vec![0u8; flush_mb << 20];
    for k in 0..n {
        if flush_mb > 0 {
            // Evict the caches as a store round trip would.
            for (i, b) in junk.iter_mut().enumerate().step_by(64) {
                *b = b.wrapping_add((i + k) as u8);
            }
        }
        if let Some(x) = &store {
            opts.precedents = x.candidates(&d, &p).unwrap();
        }
        let plan = plan_pddl(&d, &p, &opts, Hooks::default()).unwrap();
        assert!(plan.stats.reused);
        ms.push(plan.stats.planning_ms);
    }
    std::hint::black_box(&junk);
    ms.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "{task}: cold {cold_ms:.3} ms ({} steps, planning_ms {:.3}); warm median {:.4} ms",
        cold.steps.len(),
        cold.stats.planning_ms,
        ms[n / 2]
    );
}
// (cold loop appended for comparison)
