//! DERL's reward language: a typed little language for reward formulas, with a
//! sound checker, a reference interpreter, a Cranelift JIT and a decoding
//! automaton derived from the same grammar.
//!
//! Data flows one way: text → tokens → syntax tree ([`syntax`]) → checked program
//! ([`resolve`], [`program`], [`check`]) → interpreter ([`interp`]) | JIT
//! ([`jit`]) | formatter ([`format`]); and grammar → automaton → masks
//! ([`automaton`]). See `ARCHITECTURE.md`.
//!
//! ```
//! let file = derl::SourceFile::new("r.drl", "0.4 * g1 + 0.6 * g2");
//! let options = derl::Options { domain: Some("paper_math".into()), ..Default::default() };
//! let compiled = derl::compile(&file, &options);
//! assert!(!compiled.has_errors());
//! let program = compiled.program.unwrap();
//! assert_eq!(program.primitives().len(), 4);
//! ```

#![warn(missing_docs)]

pub mod automaton;
pub mod batch;
pub mod check;
pub mod diag;
pub mod domain;
pub mod format;
pub mod generate;
pub mod interp;
pub mod jit;
pub mod normal;
pub mod program;
pub mod resolve;
pub mod semantics;
pub mod shape;
pub mod syntax;
pub mod validate;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub use batch::{BatchBuf, BatchError, BatchView};
pub use diag::{Diagnostic, Severity};
pub use program::Program;
pub use syntax::Limits;
use syntax::ast::{ItemKind, Module};

/// A named source text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SourceFile {
    /// How diagnostics name it (a path, or `<stdlib>/NAME.drl`).
    pub name: String,
    /// The text.
    pub text: String,
}

impl SourceFile {
    /// A source file from a name and a text.
    pub fn new(name: impl Into<String>, text: impl Into<String>) -> SourceFile {
        SourceFile {
            name: name.into(),
            text: text.into(),
        }
    }

    /// A source file from the bytes of a file on disk. A UTF-8 byte-order
    /// mark at the start (some editors write one) is skipped; `Err` holds the
    /// offset of the first byte that is not UTF-8.
    pub fn from_bytes(name: impl Into<String>, mut bytes: Vec<u8>) -> Result<SourceFile, usize> {
        if bytes.starts_with(b"\xEF\xBB\xBF") {
            bytes.drain(..3);
        }
        match String::from_utf8(bytes) {
            Ok(text) => Ok(SourceFile::new(name, text)),
            Err(e) => Err(e.utf8_error().valid_up_to()),
        }
    }

    /// A source file from the bytes of a file named `name`, as
    /// [`SourceFile::from_bytes`] reads them, with the line and column of the
    /// first byte that is not UTF-8 when there is one.
    pub fn decode(name: impl Into<String>, mut bytes: Vec<u8>) -> Result<SourceFile, NotUtf8> {
        let name = name.into();
        let bom = if bytes.starts_with(b"\xEF\xBB\xBF") {
            bytes.drain(..3);
            3
        } else {
            0
        };
        match String::from_utf8(bytes) {
            Ok(text) => Ok(SourceFile::new(name, text)),
            Err(e) => {
                let valid = e.utf8_error().valid_up_to();
                let bytes = e.as_bytes();
                // The prefix is valid UTF-8 by definition of `valid_up_to`.
                let prefix = std::str::from_utf8(&bytes[..valid]).unwrap_or_default();
                let line_start = prefix.rfind('\n').map_or(0, |i| i + 1);
                Err(NotUtf8 {
                    name,
                    line: prefix.matches('\n').count() + 1,
                    // In characters, as diagnostics count columns.
                    column: prefix[line_start..].chars().count() + 1,
                    offset: valid + bom,
                    byte: bytes[valid],
                })
            }
        }
    }

    /// Reads the file at `path` (named by its path in diagnostics): a UTF-8
    /// byte-order mark is skipped; a file that is not UTF-8 is refused with
    /// the position of its first bad byte. `derlc` and the Python package
    /// read reward files through this.
    pub fn read(path: &Path) -> Result<SourceFile, ReadError> {
        let name = path.display().to_string();
        match std::fs::read(path) {
            Ok(bytes) => SourceFile::decode(name, bytes).map_err(ReadError::NotUtf8),
            Err(e) => Err(ReadError::Io {
                path: name,
                message: e.to_string(),
            }),
        }
    }
}

/// Where a file stops being UTF-8 text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotUtf8 {
    /// The file's name.
    pub name: String,
    /// The 1-based line of the first bad byte.
    pub line: usize,
    /// Its 1-based column, in characters (a byte-order mark not counted).
    pub column: usize,
    /// Its byte offset in the file.
    pub offset: usize,
    /// The byte.
    pub byte: u8,
}

impl std::fmt::Display for NotUtf8 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}:{}:{}: not UTF-8 text (byte 0x{:02x} at offset {}); save the file as UTF-8",
            self.name, self.line, self.column, self.byte, self.offset
        )
    }
}

impl std::error::Error for NotUtf8 {}

/// Why [`SourceFile::read`] found no source file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReadError {
    /// The file could not be read (missing, a directory, no permission): an
    /// I/O problem.
    Io {
        /// The path as given.
        path: String,
        /// The system's reason.
        message: String,
    },
    /// The file was read but is not UTF-8 text: a problem with the file.
    NotUtf8(NotUtf8),
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io { path, message } => write!(f, "{path}: {message}"),
            ReadError::NotUtf8(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for ReadError {}

/// How a lint is treated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LintLevel {
    /// Dropped.
    Allow,
    /// Reported; the file is still accepted.
    Warn,
    /// Reported as an error.
    Deny,
}

/// Lint levels from `--allow CODE`, `--deny CODE` and `--deny warnings`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LintLevels {
    /// Per-code levels; later entries win.
    pub levels: Vec<(String, LintLevel)>,
    /// `--deny warnings`: every warning not explicitly allowed is an error.
    pub deny_warnings: bool,
}

impl LintLevels {
    /// The levels `--deny CODE...` and `--allow CODE...` ask for (`warnings` as a
    /// denied code denies every lint). Within one code, `--allow` wins over
    /// `--deny`, as with rustc.
    pub fn from_flags(deny: &[String], allow: &[String]) -> LintLevels {
        let mut lints = LintLevels::default();
        for d in deny {
            if d == "warnings" {
                lints.deny_warnings = true;
            } else {
                lints.levels.push((d.clone(), LintLevel::Deny));
            }
        }
        for a in allow {
            lints.levels.push((a.clone(), LintLevel::Allow));
        }
        lints
    }

    /// The level of warning `code`.
    pub fn level(&self, code: &str) -> LintLevel {
        let explicit = self
            .levels
            .iter()
            .rev()
            .find(|(c, _)| c == code)
            .map(|(_, l)| *l);
        match explicit {
            Some(l) => l,
            None if self.deny_warnings => LintLevel::Deny,
            None => LintLevel::Warn,
        }
    }

    /// Applies the levels to warnings (errors are never allowed away).
    pub fn apply(&self, diags: Vec<Diagnostic>) -> Vec<Diagnostic> {
        diags
            .into_iter()
            .filter_map(|mut d| {
                if d.severity != Severity::Warning {
                    return Some(d);
                }
                match self.level(d.code) {
                    LintLevel::Allow => None,
                    LintLevel::Warn => Some(d),
                    LintLevel::Deny => {
                        d.severity = Severity::Error;
                        d.notes.push(format!("`{}` is denied (--deny)", d.code));
                        Some(d)
                    }
                }
            })
            .collect()
    }
}

/// What a compile may use and how strict it is.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// A domain used by every file, as if it began with `use DOMAIN;` (what
    /// `--domain` sets; needed for bare-expression files).
    pub domain: Option<String>,
    /// Extra directories searched for `DOMAIN.drl` before the embedded stdlib.
    pub stdlib_dirs: Vec<PathBuf>,
    /// Resource limits for the parser.
    pub limits: Limits,
    /// Checker thresholds.
    pub check: check::CheckOptions,
    /// Lint levels.
    pub lints: LintLevels,
    /// Skip the checker (name resolution only).
    pub skip_check: bool,
}

/// The result of compiling one file.
#[derive(Debug, Clone)]
pub struct Compiled {
    /// The files the diagnostics refer to: 0 is the compiled file, then the
    /// domains it used.
    pub files: Vec<SourceFile>,
    /// The syntax tree, when the file parsed.
    pub module: Option<Module>,
    /// The resolved program, when the file has a reward and no error.
    pub program: Option<Program>,
    /// What the checker proved (`None` when it did not run).
    pub report: Option<check::Report>,
    /// All errors and warnings, in source order.
    pub diagnostics: Vec<Diagnostic>,
}

impl Compiled {
    /// True when any diagnostic is an error.
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }

    /// The proven reward range, if the checker proved one.
    pub fn range(&self) -> Option<(f64, f64)> {
        self.report.as_ref().and_then(|r| r.range)
    }

    fn file_of(&self, d: &Diagnostic) -> &SourceFile {
        &self.files[d.file.min(self.files.len() - 1)]
    }

    /// `d` (one of [`Compiled::diagnostics`]) as a rustc-style report: in the
    /// file it is about, and for a domain file also at the `use` line.
    pub fn render(&self, d: &Diagnostic, color: bool) -> String {
        let f = self.file_of(d);
        let user =
            (d.file != 0).then(|| (self.files[0].name.as_str(), self.files[0].text.as_str()));
        d.render_with_use(&f.name, &f.text, user, color)
    }

    /// `d` as JSON, naming the file its position is in, and the `use` that
    /// brought a domain file in: the same places as [`Compiled::render`].
    pub fn json(&self, d: &Diagnostic) -> diag::JsonDiagnostic {
        let f = self.file_of(d);
        let mut j = d.to_json(&f.text, &syntax::LineIndex::new(&f.text));
        j.file = Some(f.name.clone());
        if let (Some(at), true) = (d.used_at, d.file != 0) {
            let user = &self.files[0];
            let (line, column) =
                diag::position(at, &user.text, &syntax::LineIndex::new(&user.text));
            j.used_at = Some(diag::Position {
                file: user.name.clone(),
                line,
                column,
            });
        }
        j
    }
}

#[derive(Debug)]
struct LoadedDomain {
    file: SourceFile,
    module: Option<Module>,
    diagnostics: Vec<Diagnostic>,
}

/// Compiles reward files; caches parsed domains, so compiling many formulas over
/// one domain parses the domain once. Shareable across threads.
#[derive(Debug)]
pub struct Compiler {
    options: Options,
    domains: Mutex<HashMap<String, Arc<LoadedDomain>>>,
}

impl Compiler {
    /// A compiler with these options.
    pub fn new(options: Options) -> Compiler {
        Compiler {
            options,
            domains: Mutex::new(HashMap::new()),
        }
    }

    /// The options.
    pub fn options(&self) -> &Options {
        &self.options
    }

    fn load_domain(&self, name: &str) -> Result<Arc<LoadedDomain>, domain::FindError> {
        if let Some(d) = self
            .domains
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(name)
        {
            return Ok(d.clone());
        }
        let text = domain::find(name, &self.options.stdlib_dirs)?;
        let file = SourceFile::new(text.display_name(), text.text);
        let parsed = syntax::parse(&file.text, &self.options.limits);
        let mut diagnostics = parsed.diagnostics;
        if let Some(m) = &parsed.module {
            for item in &m.items {
                let what = match &item.kind {
                    ItemKind::Use(_) => "`use`",
                    ItemKind::Let { .. } => "`let`",
                    ItemKind::Reward { .. } => "a reward",
                    _ => continue,
                };
                diagnostics.push(
                    Diagnostic::error(
                        "not-allowed-in-domain",
                        item.span,
                        format!("a domain file declares primitives and signals; {what} is not allowed here"),
                    )
                    .with_help("move formulas into a reward file that says `use` this domain"),
                );
            }
        }
        let loaded = Arc::new(LoadedDomain {
            file,
            module: parsed.module,
            diagnostics,
        });
        self.domains
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(name.to_string(), loaded.clone());
        Ok(loaded)
    }

    /// Compiles one file: parse, resolve against its domains, check.
    pub fn compile(&self, file: &SourceFile) -> Compiled {
        let mut files = vec![file.clone()];
        let parsed = syntax::parse(&file.text, &self.options.limits);
        let mut diags = parsed.diagnostics;
        let Some(module) = parsed.module else {
            return Compiled {
                files,
                module: None,
                program: None,
                report: None,
                diagnostics: diags,
            };
        };
        // Domains: `--domain`, then each `use`, once each.
        let mut uses: Vec<(String, Option<syntax::Span>)> = Vec::new();
        if let Some(d) = &self.options.domain {
            uses.push((d.clone(), None));
        }
        for item in &module.items {
            if let ItemKind::Use(n) = &item.kind
                && !uses.iter().any(|(u, _)| *u == n.text)
            {
                uses.push((n.text.clone(), Some(n.span)));
            }
        }
        let mut scope = resolve::Scope::default();
        // For each entry of `files`, the `use` that read it.
        let mut use_of_file: Vec<Option<syntax::Span>> = vec![None];
        for (name, span) in &uses {
            match self.load_domain(name) {
                Ok(d) => {
                    let idx = files.len();
                    files.push(d.file.clone());
                    use_of_file.push(*span);
                    diags.extend(d.diagnostics.iter().cloned().map(|x| x.in_file(idx)));
                    if let Some(m) = &d.module {
                        scope.declare(m, idx, Some(name), &mut diags);
                        scope.note_domain(name, &d.file.name);
                    }
                }
                Err(e) => diags.push(self.domain_error(name, *span, e)),
            }
        }
        scope.declare(&module, 0, None, &mut diags);
        let mut program = None;
        let mut report = None;
        if !diags.iter().any(Diagnostic::is_error) {
            program = resolve::lower(&module, &scope, &mut diags);
            if let (Some(p), false) = (&program, self.options.skip_check) {
                let r = check::check(p, &self.options.check);
                diags.extend(r.diagnostics.iter().cloned());
                report = Some(r);
            }
        }
        let mut diagnostics = self.options.lints.apply(diags);
        for d in &mut diagnostics {
            // A problem in a domain file also points at the `use` that read it.
            if d.file != 0 && d.used_at.is_none() {
                d.used_at = use_of_file.get(d.file).copied().flatten();
            }
        }
        diagnostics.sort_by_key(|d| (d.file, d.span.start, d.span.end));
        if diagnostics.iter().any(Diagnostic::is_error) {
            program = None;
        }
        Compiled {
            files,
            module: Some(module),
            program,
            report,
            diagnostics,
        }
    }

    fn domain_error(
        &self,
        name: &str,
        span: Option<syntax::Span>,
        e: domain::FindError,
    ) -> Diagnostic {
        let at = span.unwrap_or_default();
        match e {
            domain::FindError::NotFound => {
                let avail = domain::available(&self.options.stdlib_dirs);
                let refs: Vec<&str> = avail.iter().map(String::as_str).collect();
                let mut d = Diagnostic::error(
                    "unknown-domain",
                    at,
                    match span {
                        Some(_) => format!("no domain named `{name}`"),
                        None => format!("no domain named `{name}` (from --domain)"),
                    },
                )
                .with_label("not found");
                d = match resolve::did_you_mean(name, &refs) {
                    Some(best) => d.with_help(format!("did you mean `{best}`?")),
                    None => d.with_help(format!(
                        "known domains: {}; add a directory with --stdlib DIR holding `{name}.drl`",
                        avail.join(", ")
                    )),
                };
                d
            }
            domain::FindError::Unreadable(path, why) => Diagnostic::error(
                "unknown-domain",
                at,
                format!("cannot read domain file {}: {why}", path.display()),
            ),
        }
    }
}

/// Compiles one file with fresh options (see [`Compiler`] to compile many).
pub fn compile(file: &SourceFile, options: &Options) -> Compiled {
    Compiler::new(options.clone()).compile(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_bad_byte_is_located_by_line_and_column() {
        let e = SourceFile::decode(
            "r.drl",
            b"use household;\nreward \xc3\xa9 + \xff;\n".to_vec(),
        )
        .unwrap_err();
        // `é` is one character: the bad byte is the 12th character of line 2.
        assert_eq!((e.line, e.column, e.offset, e.byte), (2, 12, 27, 0xff));
        assert_eq!(
            e.to_string(),
            "r.drl:2:12: not UTF-8 text (byte 0xff at offset 27); save the file as UTF-8"
        );
        // A byte-order mark is skipped, but counted in the offset.
        let e = SourceFile::decode("r.drl", b"\xEF\xBB\xBFab\x80".to_vec()).unwrap_err();
        assert_eq!((e.line, e.column, e.offset, e.byte), (1, 3, 5, 0x80));
        let ok = SourceFile::decode("r.drl", b"\xEF\xBB\xBFreward 1;".to_vec()).unwrap();
        assert_eq!(ok.text, "reward 1;");
    }

    #[test]
    fn reading_tells_a_missing_file_from_a_bad_one() {
        let missing = SourceFile::read(Path::new("/nonexistent/r.drl")).unwrap_err();
        assert!(matches!(missing, ReadError::Io { .. }), "{missing:?}");
        assert!(missing.to_string().starts_with("/nonexistent/r.drl: "));
        let p = std::env::temp_dir().join(format!("derl-read-{}.drl", std::process::id()));
        std::fs::write(&p, b"reward \xfe;\n").unwrap();
        let bad = SourceFile::read(&p).unwrap_err();
        std::fs::remove_file(&p).unwrap();
        assert!(
            matches!(&bad, ReadError::NotUtf8(e) if (e.line, e.column) == (1, 8)),
            "{bad:?}"
        );
    }
}
