//! Domains: the `.drl` files that declare what an environment measures.
//!
//! `use household;` looks for `household.drl` in each `--stdlib DIR` in order,
//! then in the standard library embedded in the binary (`stdlib/`), so `derlc`
//! works from any directory and a project can ship domains of its own.

use std::path::PathBuf;

/// The standard library, embedded at build time.
pub const EMBEDDED: &[(&str, &str)] = &[
    ("household", include_str!("../stdlib/household.drl")),
    ("lab", include_str!("../stdlib/lab.drl")),
    ("paper_math", include_str!("../stdlib/paper_math.drl")),
];

/// Where a domain's source came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DomainSource {
    /// A file in a `--stdlib` directory.
    File(PathBuf),
    /// The embedded standard library.
    Embedded,
}

/// A domain's name, source text and origin.
#[derive(Debug, Clone)]
pub struct DomainText {
    /// The name `use` refers to.
    pub name: String,
    /// The `.drl` text.
    pub text: String,
    /// Where it was found.
    pub source: DomainSource,
}

impl DomainText {
    /// How diagnostics name the file.
    pub fn display_name(&self) -> String {
        match &self.source {
            DomainSource::File(p) => p.display().to_string(),
            DomainSource::Embedded => format!("<stdlib>/{}.drl", self.name),
        }
    }
}

/// Why a domain could not be loaded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FindError {
    /// No directory and no embedded domain has it.
    NotFound,
    /// A file exists but could not be read.
    Unreadable(PathBuf, String),
}

/// True for names a domain file may have (so `use ../../etc/passwd` cannot escape).
fn is_plain_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Finds domain `name` in `dirs`, then in the embedded standard library.
pub fn find(name: &str, dirs: &[PathBuf]) -> Result<DomainText, FindError> {
    if !is_plain_name(name) {
        return Err(FindError::NotFound);
    }
    for dir in dirs {
        let path = dir.join(format!("{name}.drl"));
        if path.is_file() {
            // Read as reward files are (a byte-order mark skipped, the first
            // byte that is not UTF-8 located).
            return match crate::SourceFile::read(&path) {
                Ok(file) => Ok(DomainText {
                    name: name.to_string(),
                    text: file.text,
                    source: DomainSource::File(path),
                }),
                Err(crate::ReadError::NotUtf8(e)) => Err(FindError::Unreadable(
                    path,
                    format!(
                        "not UTF-8 text at line {}, column {} (byte 0x{:02x}); save it as UTF-8",
                        e.line, e.column, e.byte
                    ),
                )),
                Err(crate::ReadError::Io { message, .. }) => {
                    Err(FindError::Unreadable(path, message))
                }
            };
        }
    }
    EMBEDDED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| DomainText {
            name: n.to_string(),
            text: text.to_string(),
            source: DomainSource::Embedded,
        })
        .ok_or(FindError::NotFound)
}

/// Every domain name reachable from `dirs` and the embedded library (for
/// "did you mean" and `derlc domains`).
pub fn available(dirs: &[PathBuf]) -> Vec<String> {
    let mut names: Vec<String> = EMBEDDED.iter().map(|(n, _)| n.to_string()).collect();
    for dir in dirs {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "drl")
                    && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
                    && is_plain_name(stem)
                {
                    names.push(stem.to_string());
                }
            }
        }
    }
    names.sort();
    names.dedup();
    names
}

/// The embedded domains that declare `name` (for "add `use household;`" help).
pub fn embedded_declaring(name: &str) -> Vec<&'static str> {
    EMBEDDED
        .iter()
        .filter(|(_, text)| {
            text.lines().any(|l| {
                let l = l.trim_start();
                let l = l.strip_prefix("outcome ").unwrap_or(l);
                let rest = l
                    .strip_prefix("primitive ")
                    .or_else(|| l.strip_prefix("signal "));
                rest.is_some_and(|r| r.trim_start().split(':').next().map(str::trim) == Some(name))
            })
        })
        .map(|(n, _)| *n)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_domains_are_found() {
        let d = find("household", &[]).unwrap();
        assert_eq!(d.source, DomainSource::Embedded);
        assert!(d.text.contains("signal subgoal"));
        assert_eq!(find("nope", &[]).unwrap_err(), FindError::NotFound);
        assert_eq!(find("../etc", &[]).unwrap_err(), FindError::NotFound);
    }

    #[test]
    fn embedded_declaring_finds_the_domain() {
        assert_eq!(embedded_declaring("subgoal"), vec!["household"]);
        assert_eq!(embedded_declaring("g3"), vec!["paper_math"]);
        assert!(embedded_declaring("zzz").is_empty());
    }
}
