//! Equivalent rewards are one formula: the runtime's own advantage functions
//! (`grpo::advantages`, `gigpo::advantages`) on rewards the interpreter
//! computes for random formulas and random trajectories.
//!
//! - GRPO with group or batch scaling: a positive affine map `a * f + b` of a
//!   formula gives the advantages of `f` with the estimator's `eps` replaced
//!   by `eps / a` — equal up to `eps` (the exact bound is asserted) — and the
//!   two have one normal form under `Affine`.
//! - GRPO without scaling: an offset `f + b` gives the same advantages (to
//!   rounding) and one normal form under `Offset`.
//! - GiGPO (`mean_std_norm`): a positive scale cancels; an offset cancels
//!   only without discount — with `gamma < 1` it does not, which is why
//!   `outer::search::invariance` takes GiGPO's default as `Scale`.

use derl::generate::{self, GenDomain, Rng};
use derl::normal::{Invariance, normal_form};
use derl::{Options, Program, SourceFile, compile};
use derl_runtime::gigpo::{self, GigpoConfig, Mode};
use derl_runtime::grpo::{self, STD_EPS, ScaleRewards};
use proptest::prelude::*;

/// Trajectories per task group.
const G: usize = 8;

fn accepted(text: &str) -> Option<Program> {
    let options = Options {
        domain: Some("household".into()),
        ..Default::default()
    };
    let c = compile(&SourceFile::new("e.drl", text), &options);
    if c.has_errors() { None } else { c.program }
}

fn rewards(program: &Program, batch: &derl::BatchBuf) -> Vec<f64> {
    let view = batch.view().expect("a well-formed batch");
    let mut out = vec![0.0; view.len()];
    derl::interp::score(program, &view, &mut out).expect("an in-range batch");
    out
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// `|A' - A|` where `A = (r - m) / (s + eps)` and `A' = a (r - m) / (a s + eps)`:
/// `|r - m| * eps * |a - 1| / ((s + eps) (a s + eps))`, plus rounding.
fn bound(dev: f64, s: f64, a: f64, scale_of_values: f64) -> f64 {
    let exact = dev.abs() * STD_EPS * (a - 1.0).abs() / ((s + STD_EPS) * (a * s + STD_EPS));
    exact + 1e-7 + 1e-12 * scale_of_values / (a * s + STD_EPS)
}

fn check(seed: u64) -> Result<bool, TestCaseError> {
    let (names, _) = GenDomain::named("household").expect("the household domain");
    let mut rng = Rng::new(seed);
    let text = generate::formula(&mut rng, &names, 4);
    let Some(f) = accepted(&text) else {
        return Ok(false);
    };
    let a = 0.05 + 20.0 * rng.unit();
    let b = 10.0 * (rng.unit() - 0.5);
    let Some(g) = accepted(&format!("{a:?} * ({text}) + {b:?}")) else {
        return Ok(false);
    };
    let Some(h) = accepted(&format!("({text}) + {b:?}")) else {
        return Ok(false);
    };
    prop_assert_eq!(
        normal_form(&f, Invariance::Affine).key(),
        normal_form(&g, Invariance::Affine).key()
    );
    prop_assert_eq!(
        normal_form(&f, Invariance::Offset).key(),
        normal_form(&h, Invariance::Offset).key()
    );
    let batch = generate::batch(&mut rng, &f, 4 * G, 12);
    let (r, rg, rh) = (
        rewards(&f, &batch),
        rewards(&g, &batch),
        rewards(&h, &batch),
    );
    let size = r.iter().fold(b.abs(), |m, x| m.max(a * x.abs()));
    for scale in [ScaleRewards::Group, ScaleRewards::Batch] {
        let (x, y) = (
            grpo::advantages(&r, G, scale),
            grpo::advantages(&rg, G, scale),
        );
        let batch_std = mean_std(&r).1;
        for (k, group) in r.chunks(G).enumerate() {
            let (m, s) = mean_std(group);
            let s = if scale == ScaleRewards::Batch {
                batch_std
            } else {
                s
            };
            for j in 0..G {
                let i = k * G + j;
                let tol = bound(r[i] - m, s, a, size);
                prop_assert!(
                    (x[i] - y[i]).abs() <= tol,
                    "{text} under {a} * f + {b}, {scale:?}: {} vs {} (tolerance {tol})",
                    x[i],
                    y[i]
                );
            }
        }
    }
    let (x, y) = (
        grpo::advantages(&r, G, ScaleRewards::None),
        grpo::advantages(&rh, G, ScaleRewards::None),
    );
    for (p, q) in x.iter().zip(&y) {
        prop_assert!(
            (p - q).abs() <= 1e-9 * (1.0 + size),
            "{text} + {b}: {p} vs {q}"
        );
    }
    Ok(true)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        rng_seed: proptest::test_runner::RngSeed::Fixed(21),
        ..ProptestConfig::default()
    })]

    #[test]
    fn positive_affine_maps_give_grpo_the_same_advantages(seed in any::<u64>()) {
        check(seed)?;
    }
}

/// The property is not vacuous: most seeds give a formula the checker
/// accepts, with accepted maps.
#[test]
fn most_cases_are_exercised() {
    let exercised = (0..200u64)
        .filter(|&s| check(s).expect("the property"))
        .count();
    assert!(
        exercised >= 60,
        "only {exercised} of 200 seeds exercised the property"
    );
}

/// One task group of three episodes whose anchor states are shared at
/// different distances from the episode's end: state 7 is the last step of
/// episode 0 and the first of episode 1 (two steps before its end).
fn gigpo_batch() -> (Vec<u32>, Vec<u64>) {
    (vec![0, 1, 4, 6], vec![7, 7, 8, 9, 8, 9])
}

fn gigpo_adv(rewards: &[f64], gamma: f64, mode: Mode) -> Vec<f64> {
    let (offsets, keys) = gigpo_batch();
    let cfg = GigpoConfig {
        step_advantage_w: 1.0,
        mode,
    };
    gigpo::advantages(rewards, &offsets, &keys, 3, gamma, &cfg).per_step
}

fn max_diff(x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

/// GiGPO's step level, decided from `gigpo.rs`: returns `gamma^k * R` are
/// normalised within anchor groups whose steps lie at different `k`.
#[test]
fn gigpo_is_blind_to_scale_but_sees_a_discounted_offset() {
    let r = [0.2, 1.0, 0.6];
    let scaled: Vec<f64> = r.iter().map(|x| 3.0 * x).collect();
    let shifted: Vec<f64> = r.iter().map(|x| x + 10.0).collect();
    let base = gigpo_adv(&r, 0.9, Mode::MeanStdNorm);
    // A positive scale: equal up to GiGPO's eps (1e-6) over stds of order 0.1.
    assert!(max_diff(&base, &gigpo_adv(&scaled, 0.9, Mode::MeanStdNorm)) < 1e-4);
    // An offset with gamma < 1: state 7's returns 0.2 (episode 0, last step)
    // and 0.81 * 1.0 (episode 1, two steps before its end) become 10.2 and
    // 0.81 * 11 = 8.91: their order flips, and so do their step advantages.
    let moved = max_diff(&base, &gigpo_adv(&shifted, 0.9, Mode::MeanStdNorm));
    assert!(
        moved > 0.5,
        "an offset moved the advantages by only {moved}"
    );
    // Without discount the offset cancels at both levels.
    let undiscounted = gigpo_adv(&r, 1.0, Mode::MeanStdNorm);
    assert!(max_diff(&undiscounted, &gigpo_adv(&shifted, 1.0, Mode::MeanStdNorm)) < 1e-9);
    // mean_norm: an offset cancels without discount, a scale never does.
    let mean_norm = gigpo_adv(&r, 1.0, Mode::MeanNorm);
    assert!(max_diff(&mean_norm, &gigpo_adv(&shifted, 1.0, Mode::MeanNorm)) < 1e-12);
    assert!(max_diff(&mean_norm, &gigpo_adv(&scaled, 1.0, Mode::MeanNorm)) > 0.1);
    // The search's key follows: GiGPO's default (mean_std_norm, gamma 0.95)
    // is `Scale`, so `f` and `f + 1` are two formulas and `3 * f` is `f`.
    let mut cfg = derl_runtime::outer::config::RunConfig::default();
    cfg.inner.algorithm.adv_estimator = gigpo::AdvEstimator::Gigpo;
    let inv = derl_runtime::outer::search::invariance(&cfg);
    assert_eq!(inv, Invariance::Scale);
    let key = |t: &str| normal_form(&accepted(t).unwrap(), inv).key();
    assert_eq!(key("mean(subgoal, all)"), key("3 * mean(subgoal, all)"));
    assert_ne!(key("mean(subgoal, all)"), key("mean(subgoal, all) + 1"));
}
