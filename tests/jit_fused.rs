//! `Scorer::score` with validation fused into the compiled loop
//! (`score_fused`, which `score` uses for formulas without fold reductions)
//! against its definition, `validate` then `score_unvalidated`: on every batch, valid or
//! not, it returns the same scores bit for bit or the same error (kind,
//! column, row and value), with every slot NaN after an error.
//!
//! The formulas cover each way a value can be checked: in the vector loop
//! (ranges with `lo >= 0` by integer compare, others by subtraction, scaled
//! when the range is wider than 2), in the scalar loop, in fold loops over
//! `all` or over `early`, `mid` and `late` together, by a load added to a
//! fold loop only for the check, and beside the loop (columns the formula
//! does not read, steps outside its windows, `first`/`last`, `frac`).

use derl::generate::{self, Rng};
use derl::jit::{JitOptions, Optimize, Scorer};
use derl::{BatchBuf, Compiler, Options, Program, SourceFile};
use proptest::prelude::*;

/// Declarations with every kind of range the checks distinguish.
const DECLS: &str = "horizon 40;\n\
    primitive a: [0, 1];\n\
    primitive b: [-3, 5];\n\
    primitive c: [1e-6, 1 + 1e-6];\n\
    primitive w: [2, 1e300];\n\
    signal s: [0, 1];\n\
    signal t: [-2, 0.5];\n\
    signal u: [-1e9, 1e9];\n";

const FORMULAS: &[&str] = &[
    "0.4 * a + 0.3 * c + 0.2 * b",
    "a * b - c / w",
    "sqrt(abs(b)) + (if a < c then w else 1)",
    "mean(s, all) + sum(t, all) + a",
    "mean(s, early) + max(t, mid) + min(u, late) + b",
    "sum(s, mid) + c",
    "sum(s, early) + sum(t, mid) + sum(u, late)",
    "last(s, all) + first(t, early) + max(u, frac(0.25, 0.75))",
    "mean(u, all) + exp(-a)",
    "if a > 0.5 then sum(t, late) else mean(s, all) - pow(c, 2)",
    "sum(s, all) + sum(s, all) * mean(t, all)",
];

/// Name resolution only: the checker would refuse the wide ranges' rewards
/// as unbounded, and scoring does not depend on it.
fn unchecked() -> Options {
    Options {
        skip_check: true,
        ..Default::default()
    }
}

fn program(text: &str) -> Program {
    let file = SourceFile::new("f.drl", format!("{DECLS}reward {text};\n"));
    let compiled = Compiler::new(unchecked()).compile(&file);
    match compiled.program {
        Some(p) => p,
        None => panic!("{text}: {:?}", compiled.diagnostics),
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// A value to plant: bad (NaN of either sign, infinities, just outside a
/// bound, far outside) or valid but odd (`-0.0`, an endpoint).
fn planted(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    let outside = |x: f64, dir: f64| x + dir * (x.abs() + 1.0) * 1e-12;
    match rng.below(10) {
        0 => f64::NAN,
        1 => -f64::NAN,
        2 => f64::INFINITY,
        3 => f64::NEG_INFINITY,
        4 => outside(lo, -1.0),
        5 => outside(hi, 1.0),
        6 => -1e308,
        7 => -0.0,
        8 => lo,
        _ => hi,
    }
}

/// Plants `k` values at random places, or grows a row past the horizon.
fn corrupt(rng: &mut Rng, p: &Program, b: &mut BatchBuf, k: usize) {
    for _ in 0..k {
        let steps = *b.step_offsets.last().unwrap() as usize;
        match rng.below(5) {
            0 | 1 if !b.is_empty() => {
                let c = rng.below(b.primitives.len());
                let r = p.primitives()[c].range;
                let t = rng.below(b.len());
                b.primitives[c][t] = planted(rng, r.lo, r.hi);
            }
            2 | 3 if steps > 0 => {
                let c = rng.below(b.signals.len());
                let r = p.signals()[c].range;
                let k = rng.below(steps);
                b.signals[c][k] = planted(rng, r.lo, r.hi);
            }
            _ if !b.is_empty() => {
                let h = p.horizon().expect("a horizon");
                let t = rng.below(b.len());
                let have = b.step_offsets[t + 1] - b.step_offsets[t];
                let grow = h + 1 - have.min(h);
                let at = b.step_offsets[t + 1] as usize;
                for col in &mut b.signals {
                    col.splice(at..at, std::iter::repeat_n(0.25, grow as usize));
                }
                for o in &mut b.step_offsets[t + 1..] {
                    *o += grow;
                }
            }
            _ => {}
        }
    }
}

/// The definition: validate, then score unvalidated.
fn expected(s: &Scorer, b: &BatchBuf) -> Result<Vec<u64>, String> {
    let view = b.view().unwrap();
    let mut out = vec![0.0; b.len()];
    derl::validate::validate(s.program(), &view, &out).map_err(|e| e.to_string())?;
    s.score_unvalidated(&view, &mut out).unwrap();
    Ok(bits(&out))
}

fn check_agrees(s: &Scorer, b: &BatchBuf, what: &str) -> Result<(), TestCaseError> {
    let want = expected(s, b);
    let view = b.view().unwrap();
    let mut out = vec![0.5; b.len()];
    let got = s.score(&view, &mut out).map_err(|e| e.to_string());
    match (&want, got) {
        (Ok(w), Ok(())) => prop_assert_eq!(w, &bits(&out), "{}", what),
        (Err(w), Err(g)) => {
            prop_assert_eq!(w, &g, "{}", what);
            prop_assert!(
                out.iter().all(|x| x.is_nan()),
                "{}: a slot kept a value",
                what
            );
        }
        (w, g) => prop_assert!(false, "{}: definition {:?}, score {:?}", what, w, g),
    }
    // The fused loop for every formula (`score` validates formulas with
    // reductions block by block).
    let mut fused = vec![0.5; b.len()];
    let got = s.score_fused(&view, &mut fused).map_err(|e| e.to_string());
    match (&want, got) {
        (Ok(w), Ok(())) => prop_assert_eq!(w, &bits(&fused), "{}: fused", what),
        (Err(w), Err(g)) => {
            prop_assert_eq!(w, &g, "{}: fused", what);
            prop_assert!(
                fused.iter().all(|x| x.is_nan()),
                "{}: a fused slot kept a value",
                what
            );
        }
        (w, g) => prop_assert!(false, "{}: definition {:?}, fused {:?}", what, w, g),
    }
    let fresh = s
        .score_to_vec(&view)
        .map(|v| bits(&v))
        .map_err(|e| e.to_string());
    prop_assert_eq!(&want, &fresh, "{}: score_to_vec", what);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Random formulas of the declared columns, random batches, zero to
    /// three planted values, every compile option.
    #[test]
    fn fused_validation_is_validate_then_score(
        formula in 0..FORMULAS.len() + 4,
        n in prop_oneof![0usize..8, 8usize..200, 1000usize..3000],
        seed in any::<u64>(),
        planted in 0usize..4,
        option in 0usize..4,
    ) {
        let mut rng = Rng::new(seed);
        let text = match FORMULAS.get(formula) {
            Some(t) => t.to_string(),
            None => {
                let base = program("a");
                generate::formula(&mut rng, &generate::GenDomain::of(&base), 4)
            }
        };
        let p = {
            let file = SourceFile::new("f.drl", format!("{DECLS}reward {text};\n"));
            match Compiler::new(unchecked()).compile(&file).program {
                Some(p) => p,
                // A generated formula that does not resolve: nothing to score.
                None => return Ok(()),
            }
        };
        let options = [
            JitOptions::default(),
            JitOptions { simd: false, ..Default::default() },
            JitOptions { fuse: false, optimize: Optimize::Never, ..Default::default() },
            JitOptions { optimize: Optimize::Always, ..Default::default() },
        ][option];
        let s = Scorer::compile_with(&p, options).unwrap();
        let mut b = generate::batch(&mut rng, &p, n, 40);
        corrupt(&mut rng, &p, &mut b, planted);
        check_agrees(&s, &b, &format!("{text} ({options:?}), {n} rows"))?;
    }
}

#[test]
fn every_formula_agrees_on_valid_and_on_one_bad_value_anywhere() {
    let mut rng = Rng::new(5);
    for text in FORMULAS {
        let p = program(text);
        let s = Scorer::compile(&p).unwrap();
        let b = generate::batch(&mut rng, &p, 37, 40);
        check_agrees(&s, &b, text).unwrap();
        // One bad value in each column at each row in turn: the loop (or
        // the check beside it) must see it wherever it is.
        for c in 0..b.primitives.len() {
            for t in 0..b.len() {
                let mut bad = b.clone();
                bad.primitives[c][t] = f64::NAN;
                check_agrees(&s, &bad, text).unwrap();
                assert!(
                    s.score_fused(&bad.view().unwrap(), &mut vec![0.0; b.len()])
                        .is_err()
                );
            }
        }
        for c in 0..b.signals.len() {
            for k in 0..b.signals[c].len() {
                let mut bad = b.clone();
                bad.signals[c][k] = 1e12;
                assert!(
                    s.score_fused(&bad.view().unwrap(), &mut vec![0.0; b.len()])
                        .is_err(),
                    "{text}: signal {c}, step {k}"
                );
            }
        }
    }
}
