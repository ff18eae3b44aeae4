// The migrations are embedded by `sqlx::migrate!`: rebuild when they change. With
// `HIERMAP_TEST_POSTGRES=URL` (a PostgreSQL database to build schemas in), the tests that need
// one run; without it they are listed as ignored, with the reason.
fn main() {
    println!("cargo:rerun-if-changed=migrations");
    println!("cargo:rerun-if-env-changed=HIERMAP_TEST_POSTGRES");
    println!("cargo:rustc-check-cfg=cfg(hiermap_postgres)");
    if std::env::var_os("HIERMAP_TEST_POSTGRES").is_some_and(|v| !v.is_empty()) {
        println!("cargo:rustc-cfg=hiermap_postgres");
    }
}
