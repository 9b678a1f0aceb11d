//! The options of `derl.compile`/`derl.check` checked as `derlc` checks its
//! flags (lint codes, `stdlib` directories), and source files read as `derlc`
//! reads them. `derlc` refuses the same mistakes with exit code 2; here they
//! raise `derl.UsageError`, and a file that cannot be read `derl.FileError`.
//!
//! The lint-code rules repeat those of `src/bin/derlc/common.rs` (the
//! binary's module, which a library cannot import); `test_compile.py` runs
//! `derlc` on the same codes so that the two cannot drift apart unnoticed.

use std::path::{Path, PathBuf};

use derl::SourceFile;

/// The codes that are lints (warnings), which `deny`/`allow` take.
fn lint_codes() -> impl Iterator<Item = &'static str> {
    derl::check::CODES
        .iter()
        .filter(|(_, text)| text.starts_with("warning["))
        .map(|(c, _)| *c)
}

/// A code as written in a report or by hand (`warning[veto]`, `VETO`,
/// `div_by_zero`), reduced to its kebab-case form.
fn normalize_code(code: &str) -> String {
    let c = code.trim();
    let c = match (c.find('['), c.ends_with(']')) {
        (Some(i), true) => &c[i + 1..c.len() - 1],
        _ => c,
    };
    c.to_ascii_lowercase().replace('_', "-")
}

/// Checks one code given to `arg` (`deny` or `allow`): a lint, or
/// `warnings`. The error says what was probably meant.
fn lint_code(code: &str, arg: &str) -> Result<String, String> {
    let c = normalize_code(code);
    if c == "warnings" || lint_codes().any(|l| l == c) {
        return Ok(c);
    }
    if derl::check::explain(&c).is_some() {
        return Err(format!(
            "{arg}: `{code}` is an error, not a lint; errors cannot be allowed or denied"
        ));
    }
    let mut names: Vec<&str> = lint_codes().collect();
    names.push("warnings");
    Err(match derl::resolve::did_you_mean(&c, &names) {
        Some(best) => format!("{arg}: unknown lint `{code}`; did you mean `{best}`?"),
        None => format!(
            "{arg}: unknown lint `{code}`; the lints are {}, and `warnings` for all of them",
            names[..names.len() - 1].join(", ")
        ),
    })
}

/// `deny` and `allow` as the compiler takes them: normalised codes, and
/// `allow=["warnings"]` spelled out as every lint not denied by name (as
/// `derlc --allow warnings` does).
pub fn lint_levels(
    deny: &[String],
    allow: &[String],
) -> Result<(Vec<String>, Vec<String>), String> {
    let deny = deny
        .iter()
        .map(|c| lint_code(c, "deny"))
        .collect::<Result<Vec<_>, _>>()?;
    let mut allowed = Vec::new();
    for c in allow {
        let c = lint_code(c, "allow")?;
        if c == "warnings" {
            allowed.extend(
                lint_codes()
                    .filter(|l| !deny.iter().any(|d| d == l))
                    .map(str::to_string),
            );
        } else {
            allowed.push(c);
        }
    }
    Ok((deny, allowed))
}

/// `stdlib` names directories: a missing path or a file is refused rather
/// than silently searched in vain.
pub fn check_stdlib_dirs(dirs: &[PathBuf]) -> Result<(), String> {
    for d in dirs {
        match std::fs::metadata(d) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(format!(
                    "stdlib={}: not a directory (give the directory that holds `DOMAIN.drl` files)",
                    d.display()
                ));
            }
            Err(e) => {
                return Err(format!(
                    "stdlib={}: {e} (give the directory that holds `DOMAIN.drl` files)",
                    d.display()
                ));
            }
        }
    }
    Ok(())
}

/// Why a file could not be read: the message, and where the first byte that
/// is not UTF-8 is (1-based line and column, in characters as diagnostics
/// count them).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReadError {
    /// `PATH: what is wrong`, or `PATH:LINE:COLUMN: what is wrong`.
    pub message: String,
    /// The line and column of an invalid byte.
    pub at: Option<(usize, usize)>,
}

/// Reads a source file as `derlc` does: a UTF-8 byte-order mark is skipped;
/// a file that is not UTF-8 is refused with the position of its first bad
/// byte, in the words `derlc` uses. (Decoded here, not through the compiler
/// crate's reader, so that this does not depend on that reader's error type
/// while it changes; the two agree on line, column and offset.)
pub fn read_source(path: &Path) -> Result<SourceFile, ReadError> {
    let shown = path.display().to_string();
    let mut bytes = std::fs::read(path).map_err(|e| ReadError {
        message: format!("{shown}: {e}"),
        at: None,
    })?;
    let bom = if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
        3
    } else {
        0
    };
    match String::from_utf8(bytes) {
        Ok(text) => Ok(SourceFile::new(shown, text)),
        Err(e) => {
            let bytes = e.as_bytes();
            let valid = e.utf8_error().valid_up_to();
            let (line, column) = position(&bytes[..valid]);
            Err(ReadError {
                message: format!(
                    "{shown}:{line}:{column}: not UTF-8 text (byte 0x{:02x} at offset {}); \
                     save the file as UTF-8",
                    bytes[valid],
                    valid + bom
                ),
                at: Some((line, column)),
            })
        }
    }
}

/// The 1-based line and column just after `prefix` (valid UTF-8).
fn position(prefix: &[u8]) -> (usize, usize) {
    let text = std::str::from_utf8(prefix).unwrap_or_default();
    let line_start = text.rfind('\n').map_or(0, |i| i + 1);
    let line = text.matches('\n').count() + 1;
    (line, text[line_start..].chars().count() + 1)
}
