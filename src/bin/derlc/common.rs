//! What every subcommand shares: standard output, compiler options from
//! flags, reading files, printing diagnostics.

use std::io::{IsTerminal as _, Write};
use std::path::{Path, PathBuf};

use derl::{Compiled, LintLevels, Options, Program, ReadError, SourceFile};

/// Standard output, as every subcommand writes it (`derlc` denies
/// `print!`/`println!`, so nothing writes around it). A failed write is
/// remembered: [`Out::finish`] turns it into the exit code, so a reader that
/// closed the pipe (`derlc eval ... | head -1`) ends `derlc` quietly with 0,
/// and a full disk is an error (exit 2) naming `<stdout>`, never a panic.
pub struct Out {
    stdout: std::io::StdoutLock<'static>,
    failed: Option<std::io::Error>,
}

/// What a subcommand returns: its exit code, or the stdout failure that
/// stopped it (raised by `?` on a write to [`Out`]).
pub type Exit = std::io::Result<i32>;

impl Out {
    /// Standard output (line-buffered by the standard library; `derlc score`
    /// adds a buffer of its own).
    pub fn stdout() -> Out {
        Out {
            stdout: std::io::stdout().lock(),
            failed: None,
        }
    }

    /// True once a write or flush has failed.
    pub fn has_failed(&self) -> bool {
        self.failed.is_some()
    }

    /// The exit code of a subcommand that returned `result`: its own code,
    /// 0 when the reader went away (a closed pipe is not an error of ours),
    /// 2 with `error: <stdout>: REASON` on stderr when stdout failed
    /// otherwise (a full disk) or an I/O error reached here.
    pub fn finish(mut self, result: Exit) -> i32 {
        let flushed = self.flush();
        let error = match (self.failed.take(), result) {
            (Some(e), _) => e,
            (None, Err(e)) => e,
            (None, Ok(code)) => match flushed {
                Ok(()) => return code,
                Err(e) => e,
            },
        };
        if error.kind() == std::io::ErrorKind::BrokenPipe {
            return 0;
        }
        eprintln!("error: <stdout>: {}", os_reason(&error));
        2
    }

    fn record<T>(&mut self, r: std::io::Result<T>) -> std::io::Result<T> {
        if let Err(e) = &r
            && self.failed.is_none()
        {
            self.failed = Some(std::io::Error::new(e.kind(), os_reason(e)));
        }
        r
    }
}

impl Write for Out {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if let Some(e) = &self.failed {
            // Nothing more reaches a stdout that failed (the error is kept).
            return Err(std::io::Error::new(e.kind(), "standard output failed"));
        }
        let r = self.stdout.write(buf);
        self.record(r)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        if let Some(e) = &self.failed {
            return Err(std::io::Error::new(e.kind(), "standard output failed"));
        }
        let r = self.stdout.flush();
        self.record(r)
    }
}

/// An I/O error's reason without the `(os error N)` Rust appends: `No space
/// left on device`.
fn os_reason(e: &std::io::Error) -> String {
    let text = e.to_string();
    match e.raw_os_error() {
        Some(code) => text
            .strip_suffix(&format!(" (os error {code})"))
            .map_or(text.clone(), str::to_string),
        None => text,
    }
}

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

/// Why a source file could not be read: the one-line message for stderr and
/// the exit code (2 for an I/O problem, 1 for a file that is not UTF-8: bad
/// data, with the line and column of its first bad byte).
pub struct Unreadable {
    /// `PATH: reason` or `PATH:LINE:COLUMN: reason`.
    pub message: String,
    /// The exit code.
    pub code: i32,
}

/// Reads a source file ([`SourceFile::read`]: a UTF-8 byte-order mark at
/// the start, which some editors write, is skipped).
pub fn read_source(path: &Path) -> Result<SourceFile, Unreadable> {
    SourceFile::read(path).map_err(|e| Unreadable {
        code: match e {
            ReadError::Io { .. } => 2,
            ReadError::NotUtf8(_) => 1,
        },
        message: e.to_string(),
    })
}

/// [`read_source`], printing why a file cannot be read; `Err` holds the exit
/// code.
pub fn read_source_or_exit(path: &Path) -> Result<SourceFile, i32> {
    read_source(path).map_err(|e| {
        eprintln!("error: {}", e.message);
        e.code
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
/// problems, `Err(1)` when the file has errors (or is not UTF-8).
fn compile_path(path: &Path, options: &Options) -> Result<Compiled, i32> {
    let src = read_source_or_exit(path)?;
    let c = derl::compile(&src, options);
    print_diagnostics(&c);
    if c.has_errors() {
        return Err(1);
    }
    Ok(c)
}
