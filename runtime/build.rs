//! Bakes an rpath to libtorch into every binary of this crate, so that `derl` runs
//! without `LD_LIBRARY_PATH`.
//!
//! torch-sys publishes the directory it linked against as `libtorch_lib` link
//! metadata; cargo hands that to crates that depend on torch-sys *directly* as
//! `DEP_TCH_LIBTORCH_LIB` (torch-sys declares `links = "tch"`).
fn main() {
    println!("cargo:rerun-if-env-changed=DEP_TCH_LIBTORCH_LIB");
    if let Ok(dir) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        // `rustc-link-arg` covers bins, tests, examples and benches of this package.
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
