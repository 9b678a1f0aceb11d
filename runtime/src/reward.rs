//! Rewards: a checked reward program behind one small [`Scorer`] trait, so the
//! engine that scores a batch (the Cranelift JIT, with the reference interpreter
//! as the fallback) is chosen in one place: [`Reward::from_program`].

use std::path::Path;
use std::sync::Arc;

use anyhow::{Result, bail};
use derl::batch::BatchView;

use crate::trajectory::{ColumnMap, Trajectories};

/// Scores a batch of trajectories into one reward per trajectory.
pub trait Scorer: Send + Sync {
    /// Primitive names the scorer reads, in the column order it expects.
    fn primitives(&self) -> Vec<String>;
    /// Signal names the scorer reads, in the column order it expects.
    fn signals(&self) -> Vec<String>;
    /// Writes `batch.len()` rewards into `out`.
    fn score(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), String>;
}

/// The reference interpreter over a checked program.
struct Interpreted(derl::Program);

impl Scorer for Interpreted {
    fn primitives(&self) -> Vec<String> {
        self.0.primitives().iter().map(|p| p.name.clone()).collect()
    }
    fn signals(&self) -> Vec<String> {
        self.0.signals().iter().map(|s| s.name.clone()).collect()
    }
    fn score(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), String> {
        derl::interp::score(&self.0, batch, out).map_err(|e| e.to_string())
    }
}

/// A Cranelift-compiled scorer: bit for bit the interpreter's results.
struct Jitted(derl::jit::Scorer);

impl Scorer for Jitted {
    fn primitives(&self) -> Vec<String> {
        self.0
            .program()
            .primitives()
            .iter()
            .map(|p| p.name.clone())
            .collect()
    }
    fn signals(&self) -> Vec<String> {
        self.0
            .program()
            .signals()
            .iter()
            .map(|s| s.name.clone())
            .collect()
    }
    fn score(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), String> {
        self.0.score(batch, out).map_err(|e| e.to_string())
    }
}

/// One compile cache per process: the bi-level loop proposes the same formula
/// many times, and every inner run of it then shares one piece of native code.
fn jit_cache() -> &'static derl::jit::Cache {
    static CACHE: std::sync::OnceLock<derl::jit::Cache> = std::sync::OnceLock::new();
    CACHE.get_or_init(derl::jit::Cache::new)
}

/// A Rust closure as a scorer (tests and benchmarks).
pub struct FnScorer<F> {
    primitives: Vec<String>,
    signals: Vec<String>,
    f: F,
}

impl<F> FnScorer<F>
where
    F: Fn(&BatchView<'_>, usize) -> f64 + Send + Sync,
{
    /// A scorer reading the named columns; `f(batch, i)` is trajectory `i`'s reward.
    pub fn new(primitives: &[&str], signals: &[&str], f: F) -> FnScorer<F> {
        FnScorer {
            primitives: primitives.iter().map(|s| s.to_string()).collect(),
            signals: signals.iter().map(|s| s.to_string()).collect(),
            f,
        }
    }
}

impl<F> Scorer for FnScorer<F>
where
    F: Fn(&BatchView<'_>, usize) -> f64 + Send + Sync,
{
    fn primitives(&self) -> Vec<String> {
        self.primitives.clone()
    }
    fn signals(&self) -> Vec<String> {
        self.signals.clone()
    }
    fn score(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), String> {
        for (i, o) in out.iter_mut().enumerate() {
            *o = (self.f)(batch, i);
        }
        Ok(())
    }
}

/// A reward ready to score an environment's trajectories.
#[derive(Clone)]
pub struct Reward {
    /// Where it came from (a path, or a name for built-in scorers).
    pub name: String,
    /// Its source text, when it has one.
    pub source: Option<String>,
    scorer: Arc<dyn Scorer>,
}

impl std::fmt::Debug for Reward {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Reward")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Reward {
    /// Wraps any scorer.
    pub fn new(name: impl Into<String>, scorer: Arc<dyn Scorer>) -> Reward {
        Reward {
            name: name.into(),
            source: None,
            scorer,
        }
    }

    /// A reward from a checked program. THE place that picks the scoring engine.
    /// The JIT when it compiles the program (it always should); the reference
    /// interpreter otherwise, which computes the same rewards more slowly.
    pub fn from_program(name: impl Into<String>, program: derl::Program) -> Reward {
        match jit_cache().get_or_compile(&program) {
            Ok(scorer) => Reward::new(name, Arc::new(Jitted(scorer))),
            Err(e) => {
                eprintln!("warning: JIT compile failed ({e}); scoring with the interpreter");
                Reward::new(name, Arc::new(Interpreted(program)))
            }
        }
    }

    /// Compiles `text` (named `name` in diagnostics) against reward domain
    /// `domain` (the environment's: a file without `use` gets it implicitly; a
    /// file that uses another domain is an error pointing at its `use`).
    /// Warnings are returned rendered; errors fail with the rendered
    /// diagnostics.
    pub fn compile(domain: &str, name: &str, text: &str) -> Result<(Reward, Vec<String>)> {
        let file = derl::SourceFile::new(name, text);
        let options = derl::Options {
            domain: Some(domain.into()),
            ..derl::Options::default()
        };
        let compiled = derl::compile(&file, &options);
        let diagnostics = leading_errors(&compiled, domain);
        let rendered: Vec<String> = diagnostics
            .iter()
            .map(|d| {
                let f = compiled.files.get(d.file).unwrap_or(&compiled.files[0]);
                d.render(&f.name, &f.text, false)
            })
            .collect();
        match compiled.program {
            Some(p) if !diagnostics.iter().any(derl::Diagnostic::is_error) => {
                let mut r = Reward::from_program(name, p);
                r.source = Some(text.to_string());
                Ok((r, rendered))
            }
            _ => {
                let mut msg = format!("{name}: the reward does not compile");
                for d in &rendered {
                    msg.push('\n');
                    msg.push_str(d);
                }
                if rendered.is_empty() {
                    msg.push_str(" (it has no `reward` item)");
                }
                bail!(msg)
            }
        }
    }

    /// Reads and compiles a reward file against `domain`.
    pub fn load(domain: &str, path: &Path) -> Result<(Reward, Vec<String>)> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            anyhow::anyhow!(
                "cannot read reward file {}: {e}\n  help: pass a `.drl` file, e.g. examples/{domain}/outcome.drl",
                path.display()
            )
        })?;
        Reward::compile(domain, &path.display().to_string(), &text)
    }

    /// The scorer's columns in `batch`; errors name a column the env lacks.
    pub fn columns(&self, batch: &Trajectories) -> Result<ColumnMap> {
        batch
            .column_map(&self.scorer.primitives(), &self.scorer.signals())
            .map_err(|e| anyhow::anyhow!("{}: {e}", self.name))
    }

    /// Scores every trajectory of `batch` in one call.
    pub fn score(&self, batch: &Trajectories, map: &ColumnMap, out: &mut Vec<f64>) -> Result<()> {
        out.clear();
        out.resize(batch.len(), 0.0);
        let view = batch.view(map)?;
        self.scorer
            .score(&view, out)
            .map_err(|e| anyhow::anyhow!("{}: scoring failed: {e}", self.name))
    }
}

/// The diagnostics of compiling a reward for `domain`, the real problem
/// first: a domain file given as a reward, or a `use` of another domain,
/// explains the duplicate names that reading the environment's domain
/// beside it causes, so those are left out.
fn leading_errors(compiled: &derl::Compiled, domain: &str) -> Vec<derl::Diagnostic> {
    let consequence = |d: &&derl::Diagnostic| d.code != "duplicate-name";
    if let Some(d) = domain_file(compiled) {
        return vec![d];
    }
    let foreign = foreign_uses(compiled, domain);
    if foreign.is_empty() {
        return compiled.diagnostics.clone();
    }
    foreign
        .into_iter()
        .chain(compiled.diagnostics.iter().filter(consequence).cloned())
        .collect()
}

/// An error when the file is a domain file (declarations, no `reward`).
fn domain_file(compiled: &derl::Compiled) -> Option<derl::Diagnostic> {
    use derl::syntax::ast::ItemKind;
    let module = compiled.module.as_ref()?;
    let decl = module.items.iter().find_map(|i| match &i.kind {
        ItemKind::Decl(d) => Some(d.name.span),
        _ => None,
    })?;
    let has_reward = module
        .items
        .iter()
        .any(|i| matches!(i.kind, ItemKind::Reward { .. }));
    (!has_reward).then(|| {
        derl::Diagnostic::error(
            "domain-file",
            decl,
            "this is a domain file (it declares primitives and signals), not a reward",
        )
        .with_label("a declaration")
        .with_help("pass a reward file that `use`s this domain, e.g. examples/<env>/avg.drl")
    })
}

/// An error for each `use` of a domain other than the environment's: its
/// rewards would read columns this environment does not produce, or produces
/// with another meaning.
fn foreign_uses(compiled: &derl::Compiled, domain: &str) -> Vec<derl::Diagnostic> {
    let Some(module) = &compiled.module else {
        return Vec::new();
    };
    module
        .items
        .iter()
        .filter_map(|item| match &item.kind {
            derl::syntax::ast::ItemKind::Use(n) if n.text != domain => Some(
                derl::Diagnostic::error(
                    "wrong-domain",
                    n.span,
                    format!(
                        "this reward uses domain `{}`, but the environment's domain is `{domain}`",
                        n.text
                    ),
                )
                .with_label("another environment's domain")
                .with_help(format!(
                    "write `use {domain};`, or train in the environment `{}` belongs to (`--env`)",
                    n.text
                )),
            ),
            _ => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reward_for_another_domain_is_refused_at_its_use() {
        let domain = crate::env::registry::DEFAULT;
        let err = Reward::compile(domain, "r.drl", "use paper_math;\nreward g1;\n")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("wrong-domain") && err.contains("r.drl:1:5"),
            "{err}"
        );
        assert!(derl::check::codes::explain("wrong-domain").is_some());
        let own = format!("use {domain};\nreward success;\n");
        assert!(Reward::compile(domain, "r.drl", &own).is_ok());
        // No `use`: the environment's domain is implied.
        assert!(Reward::compile(domain, "r.drl", "reward success;").is_ok());
    }

    /// Another environment's reward, or a domain file, is refused for what
    /// it is, not for the duplicate names reading two domains causes (the
    /// environments' domains declare `success` each).
    #[test]
    fn the_real_error_leads() {
        let domains: Vec<&str> = crate::env::names()
            .iter()
            .filter_map(|n| crate::env::info(n).ok().map(|i| i.domain))
            .collect();
        for &here in &domains {
            for &other in domains.iter().filter(|d| **d != here) {
                let text = format!("use {other};\nreward success;\n");
                let err = format!("{:#}", Reward::compile(here, "r.drl", &text).unwrap_err());
                assert!(err.contains("[wrong-domain]"), "{err}");
                assert!(!err.contains("duplicate-name"), "{err}");
            }
            let path = format!("{}/../stdlib/{here}.drl", env!("CARGO_MANIFEST_DIR"));
            let stdlib = std::fs::read_to_string(&path).unwrap();
            let err = format!("{:#}", Reward::compile(here, &path, &stdlib).unwrap_err());
            assert!(
                err.contains("[domain-file]") && err.contains("this is a domain file"),
                "{err}"
            );
            assert!(!err.contains("duplicate-name"), "{err}");
        }
        assert!(derl::check::codes::explain("domain-file").is_some());
    }
}
