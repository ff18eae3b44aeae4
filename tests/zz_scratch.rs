mod common;
use common::*;
use hiermap::engine::search::{synthesize, Limits};
use hiermap::engine::{plan_pddl, PlanOptions, Hooks};

fn dump(d: &str, p: &str) {
    let (dd, pp, t) = load_task(d, p);
    println!("== {p}: facts {} actions {} static {} unsolv {} agents {:?}", t.facts.len(), t.actions.len(), t.static_facts, t.trivially_unsolvable, t.agents.iter().map(|&a| t.model.symbols.name(a)).collect::<Vec<_>>());
    for f in 0..t.facts.len() as u32 { print!("{} ", t.fact_name(f)); }
    println!();
    for a in 0..t.actions.len() as u32 {
        let act = &t.actions[a as usize];
        println!("  {} pre={:?} neg={:?} add={:?} del={:?} cond={:?} hidden={} agent={:?}", t.action_name(a), act.pre.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>(), act.pre_neg.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>(), act.add.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>(), act.del.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>(), act.cond, act.hidden, act.agent.map(|s| t.model.symbols.name(s)));
    }
    println!("init {:?}", t.init.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>());
    println!("goal {:?} neg {:?}", t.goal.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>(), t.goal_neg.iter().map(|&f| t.fact_name(f)).collect::<Vec<_>>());
    let out = synthesize(&t, Limits::default());
    println!("status {:?} plan {:?}", out.status, out.plan.iter().map(|&a| t.action_name(a)).collect::<Vec<_>>());
    match plan_pddl(&dd, &pp, &PlanOptions::default(), Hooks::default()) {
        Ok(plan) => { println!("{}", plan.to_text()); }
        Err(e) => println!("ERR {e}"),
    }
}

#[test]
fn scratch() {
    dump("keeper/domain.pddl", "keeper/p01-keep.pddl");
    dump("keeper/domain.pddl", "keeper/p02-finish.pddl");
}
