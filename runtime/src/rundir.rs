//! Run directories: creating them, recognising them, and replacing them
//! without ever deleting what this project did not write.
//!
//! Every directory `derl train` or `derl run` creates holds a marker file,
//! [`MARKER`], naming its [`Kind`]. `--force` replaces an existing directory
//! only when it is recognisably ours — the marker, or (for directories
//! written before the marker existed) the layout of its kind — and holds
//! nothing but the entries that kind writes. Anything else (a home directory,
//! `.`, `/`, a folder with a user's files in it) is refused with what is
//! there and how to proceed. Only the known entries are removed, one by one:
//! even a recognised directory keeps a file the user put beside them.

use std::fmt;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The marker file of a run directory; its content names the kind.
pub const MARKER: &str = ".derl-run";

/// What wrote a run directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `derl train`: one inner run.
    Train,
    /// `derl run`: the bi-level loop.
    Run,
}

impl Kind {
    /// The command that writes it, as users type it.
    pub fn command(self) -> &'static str {
        match self {
            Kind::Train => "derl train",
            Kind::Run => "derl run",
        }
    }

    /// The marker file's content.
    fn tag(self) -> &'static str {
        match self {
            Kind::Train => "train",
            Kind::Run => "run",
        }
    }

    fn of_tag(tag: &str) -> Option<Kind> {
        match tag.trim() {
            "train" => Some(Kind::Train),
            "run" => Some(Kind::Run),
            _ => None,
        }
    }

    /// Every top-level entry this kind writes (besides [`MARKER`] and the
    /// `.NAME.tmp` files of atomic writes).
    fn entries(self) -> &'static [&'static str] {
        use crate::outer::files as r;
        use crate::train::files as t;
        match self {
            Kind::Train => &[
                t::CONFIG,
                t::REWARD,
                t::METRICS,
                t::POLICY,
                t::SUMMARY,
                r::CACHE,
            ],
            Kind::Run => &[
                r::CONFIG,
                r::EVENTS,
                r::LATEST,
                r::CHECKPOINTS,
                r::ITERATIONS,
                r::REFERENCE,
                r::SELECTION,
                r::SELECTION_JSON,
                r::RACE,
                r::RACE_JSON,
                r::FINAL,
                r::LEADERBOARD,
                r::RESULTS_MD,
                r::RESULTS_JSON,
                r::PLOTS,
                r::CACHE,
            ],
        }
    }

    /// The entries that identify a directory of this kind written before
    /// the marker existed.
    fn signature(self) -> &'static [&'static str] {
        match self {
            Kind::Train => &[crate::train::files::CONFIG, crate::train::files::METRICS],
            Kind::Run => &[crate::outer::files::CONFIG, crate::outer::files::EVENTS],
        }
    }

    fn owns(self, name: &str) -> bool {
        name == MARKER
            || self.entries().contains(&name)
            || (name.starts_with('.') && name.ends_with(".tmp"))
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a `{}` directory", self.command())
    }
}

/// What an existing path is, as far as run directories go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Found {
    /// Nothing there.
    Missing,
    /// Not a directory.
    File,
    /// An empty directory.
    Empty,
    /// A run directory of `kind` holding only entries that kind writes.
    Ours(Kind),
    /// Anything else; `foreign` lists (some of) the entries that make it so.
    Other {
        /// The kind it looks like, if any (marker or layout).
        kind: Option<Kind>,
        /// Entries no kind writes (at most a few, sorted).
        foreign: Vec<String>,
        /// How many entries it holds in all.
        entries: usize,
    },
}

/// Looks at `dir` without changing anything.
pub fn inspect(dir: &Path) -> Result<Found> {
    let meta = match std::fs::symlink_metadata(dir) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Found::Missing),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dir.display())),
    };
    if !meta.is_dir() {
        return Ok(Found::File);
    }
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        names.push(e.file_name().to_string_lossy().into_owned());
    }
    if names.is_empty() {
        return Ok(Found::Empty);
    }
    names.sort();
    let kind = marked_kind(dir).or_else(|| {
        [Kind::Run, Kind::Train]
            .into_iter()
            .find(|k| k.signature().iter().all(|s| names.iter().any(|n| n == s)))
    });
    let foreign: Vec<String> = names
        .iter()
        .filter(|n| kind.is_none_or(|k| !k.owns(n)))
        .take(5)
        .cloned()
        .collect();
    match kind {
        Some(k) if foreign.is_empty() => Ok(Found::Ours(k)),
        _ => Ok(Found::Other {
            kind,
            foreign,
            entries: names.len(),
        }),
    }
}

/// The kind a marker file in `dir` names, if any.
fn marked_kind(dir: &Path) -> Option<Kind> {
    let tag = std::fs::read_to_string(dir.join(MARKER)).ok()?;
    Kind::of_tag(&tag)
}

/// The kind of run directory `dir` is (marker or layout), whatever else it holds.
pub fn kind_of(dir: &Path) -> Option<Kind> {
    match inspect(dir).ok()? {
        Found::Ours(k) => Some(k),
        Found::Other { kind, .. } => kind,
        _ => None,
    }
}

/// Makes `dir` ready to be written as a fresh run directory of `kind`:
/// creates it (or uses it when empty), or with `force` replaces a directory
/// that [`inspect`] recognises as a run directory of either kind. Writes the
/// marker. Refuses everything else with what is there and how to proceed;
/// `resume` is the hint for an existing directory of the same kind.
pub fn create(dir: &Path, kind: Kind, force: bool, resume: Option<&str>) -> Result<()> {
    refuse_special(dir)?;
    match inspect(dir)? {
        Found::Missing | Found::Empty => {}
        Found::File => bail!(
            "--out {} is a file, not a directory\n  help: choose a directory path for --out (it is created if missing)",
            dir.display()
        ),
        Found::Ours(found) if force => replace(dir, found)?,
        Found::Ours(found) => {
            let also = match (found == kind, resume) {
                (true, Some(r)) => format!(", or {r}"),
                _ => String::new(),
            };
            bail!(
                "--out {} already exists ({found})\n  help: choose another --out, pass --force to replace it{also}",
                dir.display()
            )
        }
        Found::Other {
            kind: found,
            foreign,
            entries,
        } => {
            let what = match found {
                Some(k) => format!("{k} that also holds files `{}` does not write", k.command()),
                None => "a directory that `derl` did not create".into(),
            };
            let verb = if force {
                "refusing to replace"
            } else {
                "not replacing"
            };
            let names = foreign
                .iter()
                .map(|n| format!("`{n}`"))
                .collect::<Vec<_>>()
                .join(", ");
            let held = if foreign.len() == entries {
                names
            } else {
                format!("{entries} entries, among them {names}")
            };
            bail!(
                "--out {}: {verb} {what}; it holds {held}\n  help: choose another --out (or a new subdirectory of it); DERL deletes only directories it wrote",
                dir.display()
            )
        }
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    crate::outer::fsx::write_atomic(&dir.join(MARKER), format!("{}\n", kind.tag()).as_bytes())
}

/// `.`, `/`, the home directory and any directory holding the current one
/// are never run directories to replace, whatever they contain.
fn refuse_special(dir: &Path) -> Result<()> {
    let Ok(abs) = dir.canonicalize() else {
        return Ok(()); // missing: nothing to protect
    };
    let home = std::env::var_os("HOME").map(PathBuf::from);
    let cwd = std::env::current_dir().ok();
    let why = if abs.parent().is_none() {
        Some("the root directory")
    } else if home.and_then(|h| h.canonicalize().ok()).as_deref() == Some(abs.as_path()) {
        Some("your home directory")
    } else if cwd.is_some_and(|c| c.starts_with(&abs)) {
        Some("the current directory or one that holds it")
    } else {
        None
    };
    match why {
        Some(w) => bail!(
            "--out {} is {w}; a run directory must be a directory of its own\n  help: pass a new path, e.g. --out runs/NAME",
            dir.display()
        ),
        None => Ok(()),
    }
}

/// Removes the entries of a recognised run directory, one known name at a
/// time (the marker last, so an interrupted replacement is still ours).
fn replace(dir: &Path, kind: Kind) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if name == MARKER || !kind.owns(&name) {
            continue;
        }
        let p = e.path();
        let is_dir = e.file_type().map(|t| t.is_dir()).unwrap_or(false);
        let r = if is_dir {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        r.with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("derl-rundir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_new_directory_gets_the_marker_and_force_replaces_only_ours() {
        let d = tmp("ours");
        create(&d, Kind::Train, false, None).unwrap();
        assert_eq!(inspect(&d).unwrap(), Found::Ours(Kind::Train));
        std::fs::write(d.join("config.toml"), "x").unwrap();
        std::fs::create_dir_all(d.join("policy")).unwrap();
        let err = create(&d, Kind::Train, false, None).unwrap_err();
        assert!(format!("{err:#}").contains("--force"), "{err:#}");
        create(&d, Kind::Train, true, None).unwrap();
        assert!(!d.join("config.toml").exists() && !d.join("policy").exists());
        assert_eq!(marked_kind(&d), Some(Kind::Train));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn foreign_files_are_never_deleted() {
        let d = tmp("foreign");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("sub/thesis.tex"), "x").unwrap();
        let err = create(&d, Kind::Train, true, None).unwrap_err();
        let msg = format!("{err:#}");
        assert!(msg.contains("refusing") && msg.contains("`sub`"), "{msg}");
        assert!(d.join("sub/thesis.tex").exists());
        // A run directory with a user's file beside the run's: still refused.
        let r = tmp("mixed");
        create(&r, Kind::Run, false, None).unwrap();
        std::fs::write(r.join("events.jsonl"), "").unwrap();
        std::fs::write(r.join("notes.txt"), "mine").unwrap();
        let msg = format!("{:#}", create(&r, Kind::Run, true, None).unwrap_err());
        assert!(msg.contains("`notes.txt`"), "{msg}");
        assert!(r.join("notes.txt").exists() && r.join("events.jsonl").exists());
        for x in [d, r] {
            std::fs::remove_dir_all(x).unwrap();
        }
    }

    #[test]
    fn legacy_layouts_are_recognised_and_files_refused() {
        let d = tmp("legacy");
        std::fs::create_dir_all(d.join("checkpoints")).unwrap();
        std::fs::write(d.join("config.toml"), "").unwrap();
        std::fs::write(d.join("events.jsonl"), "").unwrap();
        assert_eq!(inspect(&d).unwrap(), Found::Ours(Kind::Run));
        assert_eq!(kind_of(&d), Some(Kind::Run));
        create(&d, Kind::Run, true, None).unwrap();
        assert!(!d.join("checkpoints").exists());
        let f = d.join("file");
        std::fs::write(&f, "").unwrap();
        let msg = format!("{:#}", create(&f, Kind::Run, true, None).unwrap_err());
        assert!(msg.contains("is a file"), "{msg}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn special_directories_are_refused() {
        for p in [Path::new("."), Path::new("/")] {
            let msg = format!("{:#}", create(p, Kind::Train, true, None).unwrap_err());
            assert!(msg.contains("a directory of its own"), "{msg}");
        }
    }
}
