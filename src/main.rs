fn main() {
    std::process::exit(hiermap::cli::main());
}
