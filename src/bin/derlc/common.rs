//! What every subcommand shares: compiler options from flags, reading files,
//! printing diagnostics.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use derl::{Compiled, LintLevels, Options, Program, SourceFile};

/// Output formats of the reporting subcommands (`check`, `bench`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// For people: reports on stderr, a summary on stdout.
    Human,
    /// For tools: JSON on stdout (one object per file or per run, one per line).
    Json,
}

/// Flags that select the domain and the lint levels.
#[derive(Debug, Clone, clap::Args)]
pub struct CompileFlags {
    /// Domain for names not declared in the file (needed for bare expressions).
    #[arg(long, value_name = "NAME")]
    pub domain: Option<String>,
    /// Directory searched for `DOMAIN.drl` before the embedded stdlib (repeatable).
    #[arg(long, value_name = "DIR")]
    pub stdlib: Vec<PathBuf>,
    /// Treat lint CODE as an error (`warnings`: every lint).
    #[arg(long, value_name = "CODE")]
    pub deny: Vec<String>,
    /// Silence lint CODE (`warnings`: every lint not denied by name).
    #[arg(long, value_name = "CODE")]
    pub allow: Vec<String>,
}

impl CompileFlags {
    /// The compiler options these flags ask for; on a usage error (an
    /// unknown lint code, a `--stdlib` that is not a directory) prints it and
    /// gives exit code 2.
    pub fn options(&self) -> Result<Options, i32> {
        self.try_options().map_err(|e| {
            eprintln!("error: {e}");
            2
        })
    }

    /// Compiles the file at `path` under these flags and prints its
    /// diagnostics; the exit code on failure: 2 on a usage or I/O error, 1
    /// when the file has errors.
    pub fn compile(&self, path: &Path) -> Result<Compiled, i32> {
        compile_path(path, &self.options()?)
    }

    /// [`CompileFlags::compile`], then the file's reward: a file without one
    /// (a domain file) is an error (exit code 1) saying it has no `reward` to
    /// `verb` (what the subcommand does with it).
    pub fn reward(&self, path: &Path, verb: &str) -> Result<Program, i32> {
        match self.compile(path)?.program {
            Some(program) => Ok(program),
            None => {
                eprintln!("error: {} has no `reward` to {verb}", path.display());
                Err(1)
            }
        }
    }

    fn try_options(&self) -> Result<Options, String> {
        check_stdlib_dirs(&self.stdlib)?;
        let deny = self
            .deny
            .iter()
            .map(|c| lint_code(c, "--deny"))
            .collect::<Result<Vec<_>, _>>()?;
        let mut allow = Vec::new();
        for c in &self.allow {
            let c = lint_code(c, "--allow")?;
            if c == "warnings" {
                // Every lint, except those denied by name.
                allow.extend(
                    lint_codes()
                        .filter(|l| !deny.iter().any(|d| d == l))
                        .map(str::to_string),
                );
            } else {
                allow.push(c);
            }
        }
        Ok(Options {
            domain: self.domain.clone(),
            stdlib_dirs: self.stdlib.clone(),
            lints: LintLevels::from_flags(&deny, &allow),
            ..Default::default()
        })
    }
}

/// A diagnostic code as written in a report or by hand (`warning[veto]`,
/// `VETO`, `div_by_zero`), reduced to its kebab-case form.
pub fn normalize_code(code: &str) -> String {
    let c = code.trim();
    let c = match (c.find('['), c.ends_with(']')) {
        (Some(i), true) => &c[i + 1..c.len() - 1],
        _ => c,
    };
    c.to_ascii_lowercase().replace('_', "-")
}

/// The codes that are lints (warnings), which `--deny`/`--allow` take.
fn lint_codes() -> impl Iterator<Item = &'static str> {
    derl::check::CODES
        .iter()
        .filter(|(_, text)| text.starts_with("warning["))
        .map(|(c, _)| *c)
}

/// Checks a code given to `flag`: a lint, or `warnings`. Errors say what was
/// meant.
fn lint_code(code: &str, flag: &str) -> Result<String, String> {
    let c = normalize_code(code);
    if c == "warnings" || lint_codes().any(|l| l == c) {
        return Ok(c);
    }
    if derl::check::explain(&c).is_some() {
        return Err(format!(
            "{flag} {code}: `{c}` is an error, not a lint; errors cannot be allowed or denied"
        ));
    }
    let mut names: Vec<&str> = lint_codes().collect();
    names.push("warnings");
    Err(match derl::resolve::did_you_mean(&c, &names) {
        Some(best) => format!("{flag} {code}: unknown lint `{c}`; did you mean `{best}`?"),
        None => format!(
            "{flag} {code}: unknown lint `{c}`; the lints are {}, and `warnings` for all of them",
            names[..names.len() - 1].join(", ")
        ),
    })
}

/// `--stdlib` names directories: refuse a missing path or a file, rather
/// than silently finding nothing there.
pub fn check_stdlib_dirs(dirs: &[PathBuf]) -> Result<(), String> {
    for d in dirs {
        match std::fs::metadata(d) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(format!(
                    "--stdlib {}: not a directory (give the directory that holds `DOMAIN.drl` files)",
                    d.display()
                ));
            }
            Err(e) => return Err(format!("--stdlib {}: {e}", d.display())),
        }
    }
    Ok(())
}

/// Reads a source file; the error is a one-line message for stderr. A UTF-8
/// byte-order mark at the start (some editors write one) is skipped.
pub fn read_source(path: &Path) -> Result<SourceFile, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    SourceFile::from_bytes(path.display().to_string(), bytes).map_err(|at| {
        format!(
            "{}: not UTF-8 text (invalid byte at offset {at})",
            path.display()
        )
    })
}

/// True when stderr is a terminal (so reports get colour).
pub fn color() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none()
}

/// Prints every diagnostic of a compile to stderr, rustc style.
pub fn print_diagnostics(c: &Compiled) {
    let color = color();
    for d in &c.diagnostics {
        eprint!("{}", c.render(d, color));
    }
}

/// Compiles a file from disk and prints its diagnostics; `Err(2)` on I/O
/// problems, `Err(1)` when the file has errors.
fn compile_path(path: &Path, options: &Options) -> Result<Compiled, i32> {
    let src = read_source(path).map_err(|e| {
        eprintln!("error: {e}");
        2
    })?;
    let c = derl::compile(&src, options);
    print_diagnostics(&c);
    if c.has_errors() {
        return Err(1);
    }
    Ok(c)
}
