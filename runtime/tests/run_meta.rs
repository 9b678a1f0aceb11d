//! The Meta-Optimizer: masked sampling is always a complete formula, its
//! log-probabilities are those of the masked renormalised distribution, SFT
//! makes ≥ 90% of samples pass the checker before any GRPO step, and the
//! outer GRPO step moves probability toward high-scoring formulas.

use derl_runtime::meta::corpus::{self, check_formula};
use derl_runtime::meta::{MetaConfig, MetaOptimizer};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The corpus `derl run` builds for `cfg` (corpus seed 3).
fn build_corpus(meta: &MetaOptimizer, cfg: &MetaConfig) -> (Vec<Vec<u16>>, corpus::CorpusStats) {
    let compiler = corpus::compiler("household");
    corpus::build(
        &meta.automaton,
        &compiler,
        derl_runtime::household::EXAMPLE_REWARDS,
        cfg.sft_samples,
        cfg.budget,
        cfg.sft_lint_free,
        3,
    )
}

fn accepted_share(meta: &MetaOptimizer, n: usize, seed: u64) -> f64 {
    let compiler = corpus::compiler("household");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let s = meta.sample(n, 1.0, &mut rng);
    s.iter()
        .filter(|s| check_formula(&compiler, "t", &s.text).0.accepted)
        .count() as f64
        / n as f64
}

#[test]
fn sft_makes_at_least_90_percent_of_samples_pass_the_checker() {
    let cfg = MetaConfig::default();
    let mut meta = MetaOptimizer::new("household", &cfg, 7).unwrap();
    let before = accepted_share(&meta, 200, 1);
    let (data, stats) = build_corpus(&meta, &cfg);
    // The only example is the outcome, `success` alone, which the default
    // (designer) layer leaves out: it reads only the outcome. The corpus
    // is the families' (the search is not told which signals help).
    assert_eq!(stats.examples, 0, "{stats:?}");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    meta.sft(&data, &mut rng).unwrap();
    let after = accepted_share(&meta, 400, 2);
    eprintln!("checker acceptance: untrained {before:.3}, after SFT {after:.3} ({stats:?})");
    assert!(
        after >= 0.9,
        "after SFT only {after:.3} of samples pass the checker"
    );
}

#[test]
fn samples_are_complete_formulas_with_the_sampled_log_probability() {
    let cfg = MetaConfig {
        budget: 20,
        ..MetaConfig::default()
    };
    let meta = MetaOptimizer::new("household", &cfg, 1).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let samples = meta.sample(64, 0.7, &mut rng);
    let forced = meta.sequence_logps(&samples, 0.7).unwrap();
    for (s, f) in samples.iter().zip(&forced) {
        assert!(
            (s.logp - f).abs() < 1e-3,
            "sampled {} vs teacher-forced {f}",
            s.logp
        );
    }
    for s in samples {
        let eos = meta.automaton.vocab().eos();
        assert_eq!(s.tokens.last(), Some(&eos), "{}", s.text);
        assert!(s.len() <= 20);
        assert!(
            meta.automaton.accepts(&s.tokens[..s.len()], 20),
            "{}",
            s.text
        );
        assert!(
            derl::syntax::parse(&s.text, &Default::default())
                .module
                .is_some()
        );
        assert!(s.logp <= 0.0 && s.logp.is_finite());
    }
    // Same seed, same samples (the run's resume relies on it).
    let a = meta.sample(8, 1.0, &mut ChaCha8Rng::seed_from_u64(3));
    let b = meta.sample(8, 1.0, &mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(a, b);
}

#[test]
fn outer_grpo_raises_the_probability_of_the_best_formula() {
    let cfg = MetaConfig {
        sft_samples: 200,
        sft_steps: 40,
        learning_rate: 0.01,
        ..MetaConfig::default()
    };
    let mut meta = MetaOptimizer::new("household", &cfg, 3).unwrap();
    let (data, _) = build_corpus(&meta, &cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    meta.sft(&data, &mut rng).unwrap();
    let group = meta.sample(6, 1.0, &mut rng);
    let scores: Vec<f64> = (0..6).map(|i| if i == 2 { 1.0 } else { 0.0 }).collect();
    let logp = |m: &MetaOptimizer| m.sequence_logps(&group, 1.0).unwrap();
    let before = logp(&meta);
    for _ in 0..5 {
        let st = meta.update(&group, &scores).unwrap();
        assert!(st.loss.is_finite());
    }
    let after = logp(&meta);
    assert!(after[2] > before[2], "{before:?} -> {after:?}");
    // Equal scores give zero advantages: the step is only the KL pull.
    let st = meta.update(&group, &[0.5; 6]).unwrap();
    assert_eq!(st.mean_abs_advantage, 0.0);
}

/// The SFT corpus comes from the grammar's families: the examples are at
/// most 10% of it, every generated sequence is distinct by canonical form,
/// passes the checker without a warning, reads more than the outcome and
/// has no operation on constants only, and every family contributes.
#[test]
fn the_corpus_explores_the_families_and_the_examples_are_a_tenth_at_most() {
    let cfg = MetaConfig::default();
    let meta = MetaOptimizer::new("household", &cfg, 7).unwrap();
    let compiler = corpus::compiler("household");
    let (data, stats) = build_corpus(&meta, &cfg);
    eprintln!("corpus: {stats:?}");
    assert_eq!(data.len(), stats.size);
    // Every example the automaton's layer can generate is in; under the
    // default designer layer that is all but `success` — none.
    let v = meta.automaton.vocab();
    let in_layer = derl_runtime::household::EXAMPLE_REWARDS
        .iter()
        .filter(|t| {
            v.tokenize(t)
                .is_some_and(|ids| meta.automaton.accepts(&ids, cfg.budget))
        })
        .count();
    assert_eq!(stats.examples, in_layer);
    assert_eq!(in_layer, derl_runtime::household::EXAMPLE_REWARDS.len() - 1);
    assert!(
        stats.example_share() <= corpus::MAX_EXAMPLE_SHARE + 1e-12,
        "{stats:?}"
    );
    assert!(stats.accepted >= 500, "{stats:?}");
    assert!(stats.distinct >= stats.accepted, "{stats:?}");
    assert!(stats.per_family.iter().all(|&n| n >= 20), "{stats:?}");
    for ids in &data[..stats.accepted] {
        let text = v.detokenize(&ids[..ids.len() - 1]);
        let (r, _) = check_formula(&compiler, "t", &text);
        assert!(r.accepted && r.lints.is_empty(), "{text}: {:?}", r.messages);
        assert!(!r.constant_op && r.beyond_outcome, "{text}");
    }
    for ids in data.iter().step_by(97).take(12) {
        eprintln!("  {}", v.detokenize(&ids[..ids.len() - 1]));
    }
}

/// The designer properties the search reports: operations on constants only
/// and formulas that read nothing but the outcome.
#[test]
fn constant_operations_and_outcome_only_formulas_are_recognised() {
    let compiler = corpus::compiler("household");
    let flags = |t: &str| {
        let (r, _) = check_formula(&compiler, "t", t);
        (r.constant_op, r.beyond_outcome)
    };
    assert_eq!(flags("0.8 * 0.75 + 2 + success"), (true, false));
    assert_eq!(
        flags("if -max(0.6 * 0.7 - 0.1, 0.6 + 0.1) != 0.5 then 0.6 else success"),
        (true, false)
    );
    assert_eq!(flags("abs(0.6 / 0.3 + 0.5) - tanh(success)"), (true, false));
    assert_eq!(flags("success"), (false, false));
    assert_eq!(flags("-0.1 * mean(invalid, all) + success"), (false, true));
    assert_eq!(
        flags("0.5 * success + 0.5 * (1 - steps_used)"),
        (false, true)
    );
    assert_eq!(
        flags("if mean(subgoal, all) > 0.5 then success else 0.1 * steps_used"),
        (false, true)
    );
}
