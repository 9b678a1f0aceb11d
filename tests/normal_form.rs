//! Normal forms (`src/normal.rs`) on random formulas: the normal form of an
//! accepted formula is a formula the checker accepts, a fixed point of the
//! rewriting, and computes the original up to the positive affine map it
//! records; a random positive affine map of a formula has the same normal
//! form under `Affine`, a random offset under `Offset`.

use derl::generate::{self, GenDomain, Rng};
use derl::normal::{Invariance, NormalForm, normal_form};
use derl::{Options, Program, SourceFile, compile};
use proptest::prelude::*;

fn options(domain: &str) -> Options {
    Options {
        domain: Some(domain.into()),
        ..Default::default()
    }
}

/// The program of `text` when the checker accepts it.
fn accepted(text: &str, domain: &str) -> Option<Program> {
    let c = compile(&SourceFile::new("n.drl", text), &options(domain));
    if c.has_errors() { None } else { c.program }
}

fn scores(program: &Program, batch: &derl::BatchBuf) -> Vec<f64> {
    let view = batch.view().expect("a well-formed batch");
    let mut out = vec![0.0; view.len()];
    derl::interp::score(program, &view, &mut out).expect("in-range batch");
    out
}

/// `a` and `b` agree to a relative `1e-9` of the values' magnitude.
fn close(a: f64, b: f64, magnitude: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + magnitude)
}

const INVARIANCES: [Invariance; 4] = [
    Invariance::Affine,
    Invariance::Scale,
    Invariance::Offset,
    Invariance::Exact,
];

fn check_one(seed: u64, domain: &str) -> Result<bool, TestCaseError> {
    let (names, _) = GenDomain::named(domain).expect("a stdlib domain");
    let mut rng = Rng::new(seed);
    let text = generate::formula(&mut rng, &names, 4);
    let Some(program) = accepted(&text, domain) else {
        return Ok(false);
    };
    let batch = generate::batch(&mut rng, &program, 16, 12);
    let original = scores(&program, &batch);
    let magnitude = original.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for inv in INVARIANCES {
        let n: NormalForm = normal_form(&program, inv);
        let again = accepted(&n.text, domain);
        prop_assert!(
            again.is_some(),
            "{text}: the normal form under {inv:?} is refused: {}",
            n.text
        );
        let again = again.unwrap();
        let fixed = normal_form(&again, inv);
        prop_assert_eq!(&fixed.text, &n.text, "{} is not a fixed point", text);
        prop_assert!(n.scale > 0.0, "{text}: scale {}", n.scale);
        for (x, y) in original.iter().zip(scores(&again, &batch)) {
            let back = n.scale * y + n.offset;
            prop_assert!(
                close(*x, back, magnitude),
                "{text} under {inv:?}: {x} vs {} * {y} + {} = {back} ({})",
                n.scale,
                n.offset,
                n.text
            );
        }
    }
    // A random positive affine map is the same formula to GRPO with scaling,
    // a random offset to GRPO without.
    let a = 0.01 + 20.0 * rng.unit();
    let b = 10.0 * (rng.unit() - 0.5);
    let mapped = format!("{a:?} * ({text}) + {b:?}");
    let shifted = format!("({text}) + {b:?}");
    // (A map the checker refuses, e.g. one that can overflow, is no case.)
    for (t, inv) in [
        (&mapped, Invariance::Affine),
        (&shifted, Invariance::Offset),
    ] {
        if let Some(p) = accepted(t, domain) {
            prop_assert_eq!(
                normal_form(&p, inv).key(),
                normal_form(&program, inv).key(),
                "{}",
                t
            );
        }
    }
    Ok(true)
}

proptest! {
    // A fixed seed: the cases are the same on every run (a coefficient
    // whose ratio falls on a rounding boundary of `snap` would otherwise be a
    // one-in-a-million flake).
    #![proptest_config(ProptestConfig {
        cases: 400,
        rng_seed: proptest::test_runner::RngSeed::Fixed(21),
        ..ProptestConfig::default()
    })]

    #[test]
    fn normal_forms_are_accepted_fixed_points_of_the_same_function(seed in any::<u64>()) {
        check_one(seed, "household")?;
        check_one(seed, "paper_math")?;
    }
}

/// The property is not vacuous: most seeds give a formula the checker accepts.
#[test]
fn most_cases_are_exercised() {
    let exercised = (0..200u64)
        .filter(|&s| check_one(s, "household").expect("the property"))
        .count();
    assert!(
        exercised >= 60,
        "only {exercised} of 200 seeds exercised the property"
    );
}
