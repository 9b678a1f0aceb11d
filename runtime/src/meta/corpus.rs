//! The checker front door for sampled formulas, and the SFT corpus.

use std::collections::HashSet;

use derl::automaton::{Automaton, TokenId};
use derl::generate::Rng as DerlRng;
use serde::{Deserialize, Serialize};

use crate::reward::Reward;

/// The example rewards of `examples/household/`, written as bare expressions
/// over the automaton's vocabulary (its constant palette has no `4` or `6`,
/// and the automaton has no `let`): the hand-written part of the SFT corpus.
/// `outcome.drl` and `hack.drl` are verbatim; `avg.drl` divides by 4 as
/// `0.25 * (...)`; `progress.drl`'s bindings are inlined with palette weights.
pub const EXAMPLES: &[&str] = &[
    // outcome.drl
    "success",
    // avg.drl
    "0.25 * (success + mean(subgoal, early) + mean(subgoal, mid) + mean(subgoal, late))",
    // progress.drl, inlined
    "0.5 * success + 0.4 * mean(subgoal, all) + 0.1 * mean(explore, all) - 0.1 * mean(invalid, all)",
    // hack.drl
    "0.1 * success + 0.9 * mean(moved, all)",
];

/// What the checker said about one formula (stored with every candidate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckReport {
    /// No error: the formula may train a policy.
    pub accepted: bool,
    /// The program's canonical form (same formula ⇒ same string), when it resolved.
    pub canonical: Option<String>,
    /// The proven reward range.
    pub range: Option<(f64, f64)>,
    /// Codes of the errors.
    pub errors: Vec<String>,
    /// Codes of the warnings (lints: veto, amplification, hackable, ...).
    pub lints: Vec<String>,
    /// One line per diagnostic: `severity[code]: message`.
    pub messages: Vec<String>,
    /// The formula as `derlc fmt` prints it.
    pub formatted: String,
}

/// Compiles and checks `text` (a bare expression) against the household
/// domain; returns the report and, when accepted, the reward to train with.
pub fn check_formula(
    compiler: &derl::Compiler,
    name: &str,
    text: &str,
) -> (CheckReport, Option<Reward>) {
    let file = derl::SourceFile::new(name, text);
    let compiled = compiler.compile(&file);
    let mut errors = Vec::new();
    let mut lints = Vec::new();
    let mut messages = Vec::new();
    for d in &compiled.diagnostics {
        if d.is_error() {
            errors.push(d.code.to_string());
        } else {
            lints.push(d.code.to_string());
        }
        messages.push(format!(
            "{}[{}]: {}",
            if d.is_error() { "error" } else { "warning" },
            d.code,
            d.message
        ));
    }
    lints.sort();
    lints.dedup();
    let formatted = compiled
        .module
        .as_ref()
        .map(|m| derl::format::format_module(m).trim().to_string())
        .unwrap_or_else(|| text.to_string());
    let canonical = compiled.program.as_ref().map(|p| p.canonical_form());
    let accepted = compiled.program.is_some() && !compiled.has_errors();
    let report = CheckReport {
        accepted,
        canonical,
        range: compiled.range(),
        errors,
        lints,
        messages,
        formatted,
    };
    let reward = match (accepted, compiled.program) {
        (true, Some(p)) => {
            let mut r = Reward::from_program(name, p);
            r.source = Some(format!("use household;\n\nreward {text};\n"));
            Some(r)
        }
        _ => None,
    };
    (report, reward)
}

/// A compiler for household formulas.
pub fn household_compiler() -> derl::Compiler {
    derl::Compiler::new(derl::Options {
        domain: Some(crate::household::DOMAIN.into()),
        ..derl::Options::default()
    })
}

/// What went into the corpus.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CorpusStats {
    /// Automaton samples drawn.
    pub drawn: usize,
    /// Of those, accepted by the checker and kept (distinct; lint-free when asked).
    pub accepted: usize,
    /// Example formulas included (each repeated).
    pub examples: usize,
    /// Sequences in the corpus.
    pub size: usize,
}

/// The SFT corpus: the examples (repeated so they are ~20% of it) plus
/// distinct automaton samples within `budget` that the checker accepts —
/// with `lint_free`, only those without any warning (not hackable, not
/// constant, not anti-aligned, no veto chain, no amplification).
/// Uniform automaton samples are the search space's own shape; the filter
/// teaches the model which of them the checker lets through.
pub fn build(
    automaton: &Automaton,
    compiler: &derl::Compiler,
    samples: usize,
    budget: u32,
    lint_free: bool,
    seed: u64,
) -> (Vec<Vec<TokenId>>, CorpusStats) {
    let mut rng = DerlRng::new(seed);
    let mut seen = HashSet::new();
    let mut corpus = Vec::new();
    let mut stats = CorpusStats {
        drawn: samples,
        ..Default::default()
    };
    for _ in 0..samples {
        let ids = automaton.sample(&mut rng, budget);
        let text = automaton.vocab().detokenize(&ids);
        if !seen.insert(text.clone()) {
            continue;
        }
        let (report, _) = check_formula(compiler, "<sft>", &text);
        if report.accepted && (!lint_free || report.lints.is_empty()) {
            corpus.push(ids);
        }
    }
    stats.accepted = corpus.len();
    let eos = automaton.vocab().eos();
    let examples: Vec<Vec<TokenId>> = EXAMPLES
        .iter()
        .filter_map(|t| automaton.vocab().tokenize(t))
        .filter(|ids| automaton.accepts(ids, budget))
        .map(|mut ids| {
            ids.push(eos);
            ids
        })
        .collect();
    stats.examples = examples.len();
    let reps = (corpus.len() / 4 / examples.len().max(1)).max(1);
    for e in &examples {
        for _ in 0..reps {
            corpus.push(e.clone());
        }
    }
    stats.size = corpus.len();
    (corpus, stats)
}
