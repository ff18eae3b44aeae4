//! The integration tests, one binary (one link of the crate): each module is one area, the
//! helpers are in `common`. The browser test is `tests/web_e2e.rs`, apart.

mod common;

mod cli;
mod cli_safety;
mod coalitions;
mod differential_unsolvable;
mod experience;
mod experience_cli;
mod experience_reuse;
mod explanations;
mod fuzz_inputs;
mod grounding;
mod hostile_pddl;
mod hostile_spatial;
mod http_abuse;
mod http_api;
mod openapi;
mod pddl_parser;
mod poisoned_experience;
mod postgres;
mod property_random_blocks;
mod regressions;
mod search;
mod spatial_cli;
mod spatial_loader;
mod spatial_random;
mod spatial_regressions;
mod store_concurrency;
mod validator;

// The benchmark programs (run by `cargo bench`) are built here too: their unit tests run, and
// a change that breaks them fails `cargo test`.
// Each loads benches/support/program.rs (and the load benchmarks conn.rs) as a module of
// its own, as their programs do.
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../benches/engine/main.rs"]
mod bench_engine;
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../benches/experience/main.rs"]
mod bench_experience;
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../benches/http/main.rs"]
mod bench_http;
#[allow(dead_code, clippy::duplicate_mod)]
#[path = "../../benches/soak/main.rs"]
mod bench_soak;
mod benches;
