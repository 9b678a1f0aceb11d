//! `derlc check`: syntax, names, ranges and lints of reward files.

use std::io::Write as _;
use std::path::PathBuf;

use derl::diag::JsonDiagnostic;
use serde::Serialize;

use crate::common::{CompileFlags, Exit, Format, Out, print_diagnostics, read_source};

/// Arguments of `derlc check`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    format: Format,
    /// Files to check.
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
}

#[derive(Serialize)]
struct JsonReport<'a> {
    file: &'a str,
    ok: bool,
    range: Option<[f64; 2]>,
    diagnostics: Vec<JsonDiagnostic>,
    /// Why the file could not be read (then there are no diagnostics).
    #[serde(skip_serializing_if = "Option::is_none")]
    error: Option<String>,
}

/// Checks every file; 0 when none has an error, 1 when one has (or is not
/// UTF-8), 2 on I/O errors.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    let Ok(options) = args.flags.options() else {
        return Ok(2);
    };
    let compiler = derl::Compiler::new(options);
    let mut io_error = false;
    let mut any_error = false;
    for path in &args.files {
        let src = match read_source(path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {}", e.message);
                match e.code {
                    2 => io_error = true,
                    _ => any_error = true,
                }
                if args.format == Format::Json {
                    // One object per file, readable ones or not.
                    let name = path.display().to_string();
                    let report = JsonReport {
                        file: &name,
                        ok: false,
                        range: None,
                        diagnostics: Vec::new(),
                        error: Some(e.message),
                    };
                    if let Ok(s) = serde_json::to_string(&report) {
                        writeln!(out, "{s}")?;
                    }
                }
                continue;
            }
        };
        let c = compiler.compile(&src);
        any_error |= c.has_errors();
        match args.format {
            Format::Human => {
                print_diagnostics(&c);
                let errors = c.diagnostics.iter().filter(|d| d.is_error()).count();
                let warnings = c.diagnostics.len() - errors;
                let mut line = format!("{}: ", src.name);
                if errors > 0 {
                    line += &format!("{errors} error{}", plural(errors));
                } else {
                    line += "ok";
                    match (&c.program, c.range()) {
                        (Some(_), Some((lo, hi))) => {
                            line += &format!(", reward in {}", derl::check::fmt::range(lo, hi));
                        }
                        (Some(_), None) => {}
                        (None, _) => line += " (domain: declarations only)",
                    }
                }
                if warnings > 0 {
                    line += &format!(", {warnings} warning{}", plural(warnings));
                }
                writeln!(out, "{line}")?;
            }
            Format::Json => {
                let diagnostics = c.diagnostics.iter().map(|d| c.json(d)).collect();
                let report = JsonReport {
                    file: &src.name,
                    ok: !c.has_errors(),
                    range: c.range().map(|(lo, hi)| [lo, hi]),
                    diagnostics,
                    error: None,
                };
                match serde_json::to_string(&report) {
                    Ok(s) => writeln!(out, "{s}")?,
                    Err(e) => {
                        eprintln!("error: cannot write JSON: {e}");
                        io_error = true;
                    }
                }
            }
        }
    }
    Ok(if io_error {
        2
    } else if any_error {
        1
    } else {
        0
    })
}

fn plural(n: usize) -> &'static str {
    if n == 1 { "" } else { "s" }
}
