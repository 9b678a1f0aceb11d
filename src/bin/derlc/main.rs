//! `derlc`: the DERL reward-language compiler.
//!
//! Exit codes: 0 success (warnings allowed), 1 a file has an error (or bad
//! data), 2 usage or I/O problems. Everything for stdout goes through
//! [`common::Out`], so a closed pipe ends a subcommand quietly (exit 0) and a
//! full disk is an error (exit 2), never a panic.

// `print!` panics when stdout fails: every subcommand writes through `Out`.
#![deny(clippy::print_stdout)]

use std::io::{IsTerminal as _, Write as _};

use clap::{Parser, Subcommand};

use common::Out;

mod bench;
mod check;
mod common;
mod compile;
mod eval;
mod explain;
mod fmt;
mod sample;
mod score;

/// The DERL reward-language compiler: check, evaluate, format, compile and
/// sample reward formulas.
#[derive(Debug, Parser)]
#[command(name = "derlc", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check reward files: syntax, names, ranges and lints.
    Check(check::Args),
    /// Evaluate a reward over trajectories given as JSON lines.
    Eval(eval::Args),
    /// Format files canonically (in place, or --check).
    Fmt(fmt::Args),
    /// Score JSON lines from a pipe: one `{"reward": x}` per line, streaming.
    Score(score::Args),
    /// Show a compiled form: the AST, the IR, the ranges or Cranelift's CLIF.
    Compile(compile::Args),
    /// Measure what a reward costs: JIT and interpreter ns per trajectory.
    Bench(bench::Args),
    /// Print random formulas from the decoding automaton.
    Sample(sample::Args),
    /// Explain a diagnostic code.
    Explain(explain::Args),
}

fn main() {
    let mut out = Out::stdout();
    let result = match Cli::try_parse() {
        Ok(cli) => run(&cli.command, &mut out),
        // Usage errors go to stderr (exit 2), and help to a terminal keeps
        // clap's colours: clap prints those itself.
        Err(e) if e.use_stderr() || std::io::stdout().is_terminal() => e.exit(),
        // `--help`, `--version` into a pipe or a file: through `Out` too.
        Err(e) => write!(out, "{}", e.render()).map(|()| 0),
    };
    std::process::exit(out.finish(result));
}

/// Runs one subcommand, writing its output to `out`.
fn run(command: &Command, out: &mut Out) -> common::Exit {
    match command {
        Command::Check(a) => check::run(a, out),
        Command::Eval(a) => eval::run(a, out),
        Command::Fmt(a) => fmt::run(a, out),
        Command::Score(a) => score::run(a, out),
        Command::Compile(a) => compile::run(a, out),
        Command::Bench(a) => bench::run(a, out),
        Command::Sample(a) => sample::run(a, out),
        Command::Explain(a) => explain::run(a, out),
    }
}
