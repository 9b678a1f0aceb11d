//! `derlc eval`.

/// Arguments of `derlc eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input files.
    pub files: Vec<std::path::PathBuf>,
}

/// Runs the subcommand; returns the exit code.
pub fn run(_args: &Args) -> i32 {
    2
}
