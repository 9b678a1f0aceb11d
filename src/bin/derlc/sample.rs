//! `derlc sample` (placeholder until its issue lands).

/// Arguments of `derlc sample`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input file.
    pub file: Option<std::path::PathBuf>,
}

/// Runs the subcommand; returns the exit code.
pub fn run(_args: &Args) -> i32 {
    eprintln!("derlc sample: not implemented yet");
    2
}
