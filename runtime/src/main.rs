//! The `derl` binary: training and bi-level runs (see the runtime issue).
fn main() {
    eprintln!("derl: the runtime is not built yet");
    std::process::exit(2);
}
