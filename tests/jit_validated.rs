//! The safe scorer (`Scorer::score`, which validates block by block while it
//! scores) against its definition: on a valid batch it computes exactly what
//! `score_unvalidated` and the interpreter compute; on an invalid one it
//! reports exactly the error `derl::validate::validate` reports for the whole
//! batch (the same column, row, value and kind), and leaves every slot NaN.

use derl::generate::{self, Rng};
use derl::jit::Scorer;
use derl::{BatchBuf, Compiler, Options, Program, SourceFile};

const FORMULAS: &[(&str, &str)] = &[
    ("paper_math", "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4"),
    ("paper_math", "(0.4 * g1 + 0.3 * g2) / (1 + g3 * g4)"),
    (
        "household",
        "0.3 * success - 0.1 * steps_used + 0.2 * mean(subgoal, early) \
         - 0.05 * sum(invalid, all) + 0.1 * max(explore, early) + 0.1 * last(subgoal, all)",
    ),
    ("household", "success"),
    ("lab", "mean(milestone, late) + 0.1 * score"),
];

fn program(domain: &str, text: &str) -> Program {
    let c = Compiler::new(Options {
        domain: Some(domain.into()),
        ..Default::default()
    });
    let compiled = c.compile(&SourceFile::new("t.drl", text));
    match compiled.program {
        Some(p) => p,
        None => panic!("{text}: {:?}", compiled.diagnostics),
    }
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// A batch of `n` rows large enough to span several validation blocks.
fn valid_batch(rng: &mut Rng, p: &Program, n: usize) -> BatchBuf {
    generate::batch(rng, p, n, 60)
}

#[test]
fn valid_batches_score_as_the_unvalidated_path_does() {
    let mut rng = Rng::new(7);
    for &(domain, text) in FORMULAS {
        let p = program(domain, text);
        let s = Scorer::compile(&p).unwrap();
        for n in [0, 1, 2, 3, 17, 1025, 5000] {
            let b = valid_batch(&mut rng, &p, n);
            let view = b.view().unwrap();
            let mut safe = vec![0.0; n];
            let mut raw = vec![1.0; n];
            let mut interp = vec![2.0; n];
            s.score(&view, &mut safe).unwrap();
            s.score_unvalidated(&view, &mut raw).unwrap();
            derl::interp::score(&p, &view, &mut interp).unwrap();
            assert_eq!(bits(&safe), bits(&raw), "{text}, {n} rows");
            assert_eq!(bits(&safe), bits(&interp), "{text}, {n} rows");
            let fresh = s.score_to_vec(&view).unwrap();
            assert_eq!(bits(&fresh), bits(&raw), "{text}, {n} rows");
        }
    }
}

/// Bad values to plant: NaN, infinities, just outside either bound.
fn bad_value(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    match rng.below(5) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => lo - (lo.abs() + 1.0) * 1e-9,
        _ => hi + (hi.abs() + 1.0) * 1e-9,
    }
}

/// Plants one to three bad values (or an over-long row) at random places.
fn corrupt(rng: &mut Rng, p: &Program, b: &mut BatchBuf) {
    for _ in 0..1 + rng.below(3) {
        let steps = *b.step_offsets.last().unwrap() as usize;
        match rng.below(3) {
            0 if !b.primitives.is_empty() => {
                let c = rng.below(b.primitives.len());
                let t = rng.below(b.len());
                let r = p.primitives()[c].range;
                b.primitives[c][t] = bad_value(rng, r.lo, r.hi);
            }
            1 if !b.signals.is_empty() && steps > 0 => {
                let c = rng.below(b.signals.len());
                let k = rng.below(steps);
                let r = p.signals()[c].range;
                b.signals[c][k] = bad_value(rng, r.lo, r.hi);
            }
            _ => {
                if let Some(h) = p.horizon() {
                    // Give one row `h + 1` steps of valid values.
                    let t = rng.below(b.len());
                    let grow = h + 1 - (b.step_offsets[t + 1] - b.step_offsets[t]);
                    let at = b.step_offsets[t + 1] as usize;
                    for (c, col) in b.signals.iter_mut().enumerate() {
                        let lo = p.signals()[c].range.lo;
                        col.splice(at..at, std::iter::repeat_n(lo, grow as usize));
                    }
                    for o in &mut b.step_offsets[t + 1..] {
                        *o += grow;
                    }
                }
            }
        }
    }
}

#[test]
fn invalid_batches_report_the_error_validate_reports() {
    let mut rng = Rng::new(11);
    let mut failures = 0;
    for &(domain, text) in FORMULAS {
        let p = program(domain, text);
        let s = Scorer::compile(&p).unwrap();
        for round in 0..60 {
            let n = [1, 40, 3000][round % 3];
            let mut b = valid_batch(&mut rng, &p, n);
            corrupt(&mut rng, &p, &mut b);
            let view = b.view().unwrap();
            let want = derl::validate::validate(&p, &view, &vec![0.0; n]);
            let mut out = vec![0.5; n];
            let got = s.score(&view, &mut out);
            match (want, got) {
                (Ok(()), Ok(())) => {}
                (Err(w), Err(g)) => {
                    // `ScoreError` holds the bad value, and NaN != NaN: the
                    // message names the kind, column, row and value.
                    assert_eq!(w.to_string(), g.to_string(), "{text}, round {round}");
                    assert_eq!(
                        std::mem::discriminant(&w),
                        std::mem::discriminant(&g),
                        "{text}, round {round}"
                    );
                    assert!(
                        out.iter().all(|x| x.is_nan()),
                        "{text}: a slot kept a value"
                    );
                    let v = s.score_to_vec(&view).unwrap_err();
                    assert_eq!(w.to_string(), v.to_string(), "{text}, round {round}");
                    failures += 1;
                }
                (w, g) => panic!("{text}, round {round}: validate {w:?}, score {g:?}"),
            }
        }
    }
    // Most rounds plant a bad value (the rest grow a row of a domain
    // without a horizon, which stays valid).
    assert!(failures > 200, "{failures} failing batches");
}

#[test]
fn the_first_error_is_validates_even_when_a_later_block_fails_first() {
    // A bad signal value in the first block and a bad primitive in the last:
    // `validate` reports the primitive (primitives come first), and so must
    // the block-wise path, which meets the signal first.
    let p = program("household", "success + mean(subgoal, all)");
    let s = Scorer::compile(&p).unwrap();
    let mut rng = Rng::new(3);
    let mut b = valid_batch(&mut rng, &p, 4000);
    let k = (0..b.signals[0].len())
        .find(|&k| k > 0)
        .expect("some steps");
    b.signals[0][k] = 7.0;
    let last = b.len() - 1;
    b.primitives[0][last] = f64::NAN;
    let view = b.view().unwrap();
    let mut out = vec![0.0; b.len()];
    let e = s.score(&view, &mut out).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.starts_with(&format!(
            "primitive `{}` of trajectory {last} is NaN",
            p.primitives()[0].name
        )),
        "{msg}"
    );
}
