// Planning allocates many small, short-lived strings and vectors (explanations, traces,
// bindings); mimalloc serves them several times faster than the system allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    std::process::exit(hiermap::cli::main());
}
