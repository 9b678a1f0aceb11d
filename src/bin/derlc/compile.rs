//! `derlc compile` (placeholder until its issue lands).

/// Arguments of `derlc compile`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input file.
    pub file: Option<std::path::PathBuf>,
}

/// Runs the subcommand; returns the exit code.
pub fn run(_args: &Args) -> i32 {
    eprintln!("derlc compile: not implemented yet");
    2
}
