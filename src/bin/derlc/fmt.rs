//! `derlc fmt`: canonical formatting, in place or `--check`.

use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};

use derl::SourceFile;
use derl::syntax::{Limits, parse, sexpr};

use crate::common::{Exit, Out, read_source_or_exit};

/// Arguments of `derlc fmt`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Change nothing; exit 1 when a file is not formatted.
    #[arg(long)]
    check: bool,
    /// Files to format (`-`: standard input to standard output).
    #[arg(required = true, value_name = "FILE")]
    files: Vec<PathBuf>,
}

enum Outcome {
    Unchanged,
    Changed,
}

/// Formats every file; 1 when a file has a syntax error (or needs formatting
/// under `--check`), 2 on I/O errors.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    let mut code = 0;
    for path in &args.files {
        let r = if path == Path::new("-") {
            stdin(args.check, out)
        } else {
            file(path, args.check)
        };
        match r {
            Ok(Outcome::Unchanged) => {}
            Ok(Outcome::Changed) if args.check => {
                eprintln!(
                    "{}: not formatted (run `derlc fmt {}`)",
                    path.display(),
                    path.display()
                );
                code = code.max(1);
            }
            Ok(Outcome::Changed) => eprintln!("formatted {}", path.display()),
            Err(c) => code = code.max(c),
        }
        if out.has_failed() {
            break; // `Out::finish` says why
        }
    }
    Ok(code)
}

/// The formatted text, or the exit code after printing why there is none.
fn format_source(src: &SourceFile) -> Result<String, i32> {
    let parsed = parse(&src.text, &Limits::default());
    let Some(module) = parsed.module else {
        for d in &parsed.diagnostics {
            eprint!("{}", d.render(&src.name, &src.text, crate::common::color()));
        }
        return Err(1);
    };
    let out = derl::format::format_module(&module);
    // Never write a file whose tree the formatter changed.
    let again = parse(&out, &Limits::default()).module;
    if again.as_ref().map(sexpr) != Some(sexpr(&module)) {
        eprintln!(
            "error: {}: the formatter would change the formula; file left untouched (please report this bug)",
            src.name
        );
        return Err(2);
    }
    Ok(out)
}

fn file(path: &Path, check: bool) -> Result<Outcome, i32> {
    let src = read_source_or_exit(path)?;
    let out = format_source(&src)?;
    if out == src.text {
        return Ok(Outcome::Unchanged);
    }
    if !check {
        write_atomically(path, &out).map_err(|e| {
            eprintln!("error: {}: cannot write: {e}", path.display());
            2
        })?;
    }
    Ok(Outcome::Changed)
}

fn stdin(check: bool, sink: &mut Out) -> Result<Outcome, i32> {
    let mut bytes = Vec::new();
    std::io::stdin().read_to_end(&mut bytes).map_err(|e| {
        eprintln!("error: <stdin>: {e}");
        2
    })?;
    // Text that is not UTF-8 is bad data, as in a file (exit 1).
    let src = SourceFile::decode("<stdin>", bytes).map_err(|e| {
        eprintln!("error: {e}");
        1
    })?;
    let out = format_source(&src)?;
    let text = src.text;
    // A failed write is kept in `sink`; `Out::finish` turns it into the exit
    // code (0 for a closed pipe, 2 otherwise).
    if !check && sink.write_all(out.as_bytes()).is_err() {
        return Err(2);
    }
    Ok(if out == text {
        Outcome::Unchanged
    } else {
        Outcome::Changed
    })
}

/// Writes through a temporary file in the same directory and renames it over
/// the original, so a crash leaves either the old or the new file, never half.
fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.derlc-fmt.{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        if let Ok(meta) = std::fs::metadata(path) {
            std::fs::set_permissions(&tmp, meta.permissions())?;
        }
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
