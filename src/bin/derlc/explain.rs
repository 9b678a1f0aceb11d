//! `derlc explain CODE`: what a diagnostic code means, why it matters for RL
//! training, and how to fix it. `derlc explain --list` lists every code.

use std::io::Write as _;

use derl::check::{CODES, explain};

use crate::common::{Exit, Out, normalize_code as normalize};

/// Arguments of `derlc explain`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The code, e.g. `div-by-zero` (also accepts `error[div-by-zero]` as
    /// printed in a report).
    pub code: Option<String>,
    /// List every code with its one-line summary.
    #[arg(long)]
    pub list: bool,
}

/// The first line of an explanation, without its `error[...]:` prefix.
fn summary(text: &str) -> &str {
    let line = text.lines().next().unwrap_or("");
    line.split_once("]: ").map_or(line, |(_, s)| s)
}

/// Runs the subcommand; returns the exit code (0 known code or `--list`, 2
/// unknown or missing code: a usage error, like an unknown flag).
pub fn run(args: &Args, out: &mut Out) -> Exit {
    if args.list {
        let width = CODES.iter().map(|(c, _)| c.len()).max().unwrap_or(0);
        for (code, text) in CODES {
            writeln!(out, "{code:width$}  {}", summary(text))?;
        }
        return Ok(0);
    }
    let Some(code) = &args.code else {
        eprintln!("derlc explain: give a code, e.g. `derlc explain div-by-zero`, or `--list`");
        return Ok(2);
    };
    let code = normalize(code);
    match explain(&code) {
        Some(text) => {
            writeln!(out, "{text}")?;
            Ok(0)
        }
        None => {
            let names: Vec<&str> = CODES.iter().map(|(c, _)| *c).collect();
            match derl::resolve::did_you_mean(&code, &names) {
                Some(best) => {
                    eprintln!("derlc explain: unknown code `{code}`; did you mean `{best}`?")
                }
                None => eprintln!(
                    "derlc explain: unknown code `{code}`; `derlc explain --list` lists them all"
                ),
            }
            Ok(2)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_normalized() {
        assert_eq!(normalize("warning[veto]"), "veto");
        assert_eq!(normalize("DIV_BY_ZERO"), "div-by-zero");
        assert_eq!(summary("error[x]: what it is.\n\nmore"), "what it is.");
    }
}
