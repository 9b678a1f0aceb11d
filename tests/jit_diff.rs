//! Differential tests: the JIT equals the reference interpreter bit for bit
//! (NaN compared as "any NaN") on hand-picked edge cases and on 10 000+ random
//! well-typed formulas from `derl::generate`, each on random in-range batches.

use derl::generate::{self, GenDomain, Rng};
use derl::jit::{JitOptions, Optimize, Scorer};
use derl::{BatchBuf, Compiler, Options, Program, SourceFile};

fn compiler(domain: &str) -> Compiler {
    Compiler::new(Options {
        domain: Some(domain.into()),
        // The differential test covers every well-typed program, including
        // those the checker rejects (they may produce NaN and infinities:
        // exactly the values where engines are most likely to differ).
        skip_check: true,
        ..Default::default()
    })
}

fn program(c: &Compiler, text: &str) -> Program {
    let compiled = c.compile(&SourceFile::new("t.drl", text));
    match compiled.program {
        Some(p) => p,
        None => panic!("{text}: {:?}", compiled.diagnostics),
    }
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Scores `batch` with both engines (unvalidated: the batch may hold values
/// outside the declared ranges on purpose) and compares every result.
fn check(program: &Program, scorer: &Scorer, batch: &BatchBuf, what: &str) {
    let view = batch.view().unwrap();
    let mut want = vec![0.0; view.len()];
    let mut got = vec![f64::from_bits(0x7ff4_dead_beef_0000); view.len()];
    derl::interp::score_unvalidated(program, &view, &mut want).unwrap();
    scorer.score_unvalidated(&view, &mut got).unwrap();
    for (t, (w, g)) in want.iter().zip(&got).enumerate() {
        assert!(
            same(*w, *g),
            "{what}: trajectory {t}: interpreter {w:?} ({:#x}), JIT {g:?} ({:#x})\n{}",
            w.to_bits(),
            g.to_bits(),
            program.canonical_form()
        );
    }
}

/// Odd values the generator never produces: signed zeros, NaN, infinities,
/// subnormals, huge and tiny numbers.
const SPECIALS: &[f64] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    5e-324,
    f64::MIN_POSITIVE,
    1e308,
    -1e308,
    0.5,
    1e-6,
];

fn special_batch(rng: &mut Rng, program: &Program, n: usize) -> BatchBuf {
    let mut b = BatchBuf::with_columns(program.primitives().len(), program.signals().len());
    for _ in 0..n {
        let prims: Vec<f64> = (0..program.primitives().len())
            .map(|_| *rng.pick(SPECIALS))
            .collect();
        let steps = rng.below(7);
        let sigs: Vec<Vec<f64>> = (0..program.signals().len())
            .map(|_| (0..steps).map(|_| *rng.pick(SPECIALS)).collect())
            .collect();
        let refs: Vec<&[f64]> = sigs.iter().map(Vec::as_slice).collect();
        b.push(&prims, &refs);
    }
    b
}

#[test]
fn hand_picked_formulas_agree() {
    let paper = compiler("paper_math");
    let house = compiler("household");
    let cases: &[(&Compiler, &str)] = &[
        (&paper, "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4"),
        (&paper, "(g1 * 0.5 + g2 * 0.3) / (g3 + g4)"),
        (&paper, "min(g1, g2) - max(g3, -g4)"),
        (&paper, "clamp(g1 - g2, g3, g4)"),
        (&paper, "clamp(g1, 1, 0)"),
        (
            &paper,
            "if g1 > 0.5 and not (g2 < g3 or g4 == g1) then g2 else -g3",
        ),
        (&paper, "if g1 != g2 then 1 else 0"),
        (&paper, "abs(g1 - g2) + sqrt(g3) - sqrt(-g4)"),
        (&paper, "exp(g1) + log(g2) + tanh(g3) + sigmoid(g4)"),
        (
            &paper,
            "pow(g1, 2) + pow(g2, 0.5) + pow(g3, -1) + pow(g4, 0)",
        ),
        (&paper, "g1 / 0 + 0 / g2"),
        (&paper, "1 + 2 * 3"),
        (&paper, "exp(3) * g1"),
        (&house, "0.7 * success + 0.3 * mean(subgoal, late)"),
        (
            &house,
            "mean(subgoal, early) + sum(invalid, mid) + min(moved, late) + max(explore, all) \
             + first(subgoal, early) + last(subgoal, late) + first(moved, mid) + last(moved, all)",
        ),
        (
            &house,
            "mean(subgoal, frac(0, 0.5)) - sum(invalid, frac(0.25, 0.75)) \
             + min(moved, frac(0.9, 1)) + max(explore, frac(0.5, 0.5)) + last(subgoal, frac(0.1, 0.2))",
        ),
        (
            &house,
            "if mean(subgoal, all) > 0.5 then success else steps_used",
        ),
        (
            &house,
            "min(mean(subgoal, late), max(invalid, early)) * exp(-sum(moved, all))",
        ),
    ];
    let mut rng = Rng::new(7);
    for (c, text) in cases {
        let p = program(c, text);
        for bits in 0..12 {
            let options = JitOptions {
                simd: bits & 1 == 0,
                fuse: bits & 2 == 0,
                optimize: [Optimize::Never, Optimize::Loops, Optimize::Always][bits / 4],
            };
            let s = Scorer::compile_with(&p, options).unwrap();
            for n in [0, 1, 2, 3, 4, 5, 7, 8, 9, 33] {
                let b = generate::batch(&mut rng, &p, n, 12);
                check(&p, &s, &b, text);
                let b = special_batch(&mut rng, &p, n);
                check(&p, &s, &b, text);
            }
        }
    }
}

#[test]
fn long_trajectories_split_windows_exactly() {
    let house = compiler("household");
    let p = program(
        &house,
        "sum(subgoal, early) + 10 * sum(subgoal, mid) + 100 * sum(subgoal, late) \
         + 1000 * sum(subgoal, frac(0.33, 0.67))",
    );
    let s = Scorer::compile(&p).unwrap();
    // Every length 0..=400 (beyond the horizon: unvalidated path).
    let mut b = BatchBuf::with_columns(2, 4);
    for t in 0..=400usize {
        let ones = vec![1.0; t];
        b.push(&[1.0, 0.5], &[&ones, &ones, &ones, &ones]);
    }
    check(&p, &s, &b, "window lengths");
}

#[test]
fn fused_folds_agree_for_every_mix_of_lengths() {
    // Fused loops start every accumulator from its operation's identity and
    // carry up to 12 folds: neighbouring trajectories of every combination of
    // lengths (empty ones included), runs of equal lengths, up to 16 folds
    // over one window (two loops), on uniform values, specials and
    // all-negative-zero signals.
    let house = compiler("household");
    let sixteen = ["sum", "mean", "min", "max"]
        .iter()
        .flat_map(|r| {
            ["subgoal", "invalid", "moved", "explore"].map(move |s| format!("{r}({s}, mid)"))
        })
        .collect::<Vec<_>>()
        .join(" + ");
    let many = "sum(subgoal, all) + mean(invalid, all) + max(moved, all) + min(explore, all) \
         - 2 * sum(invalid, all) + mean(explore, all) - min(subgoal, all) \
         + mean(subgoal, late) * max(subgoal, frac(0.2, 0.9)) + min(moved, early) \
         + sum(moved, mid) + last(explore, late)";
    // `1 / x` shows the sign of a zero, which a sum of terms would hide.
    for text in [
        many,
        &sixteen,
        "1 / sum(subgoal, all)",
        "1 / mean(invalid, mid)",
        "1 / max(moved, late)",
        "1 / min(explore, early)",
    ] {
        let p = program(&house, text);
        for (fuse, optimize) in [
            (true, Optimize::Loops),
            (true, Optimize::Never),
            (false, Optimize::Loops),
        ] {
            let options = JitOptions {
                fuse,
                optimize,
                ..Default::default()
            };
            let s = Scorer::compile_with(&p, options).unwrap();
            lanes_of_every_length(&p, &s, text);
        }
    }
}

fn lanes_of_every_length(p: &Program, s: &Scorer, text: &str) {
    let lengths = [0usize, 1, 2, 3, 5, 17, 50];
    let mut rng = Rng::new(11);
    for values in ["uniform", "specials", "negative zeros"] {
        let mut b = BatchBuf::with_columns(2, 4);
        let mut push = |rng: &mut Rng, steps: usize| {
            let sigs: Vec<Vec<f64>> = (0..4)
                .map(|_| {
                    (0..steps)
                        .map(|_| match values {
                            "uniform" => generate::value_in(rng, -1.0, 1.0),
                            "specials" => *rng.pick(SPECIALS),
                            _ => -0.0,
                        })
                        .collect()
                })
                .collect();
            let sigs: Vec<&[f64]> = sigs.iter().map(Vec::as_slice).collect();
            b.push(&[1.0, 0.25], &sigs);
        };
        for a in lengths {
            for c in lengths {
                for d in lengths {
                    for e in lengths {
                        for steps in [a, c, d, e] {
                            push(&mut rng, steps);
                        }
                    }
                }
            }
        }
        // Runs of equal lengths: grouped, then a group that is not.
        for steps in lengths {
            for _ in 0..8 {
                push(&mut rng, steps);
            }
        }
        // A tail that the scalar loop scores.
        for steps in [4, 0, 9] {
            push(&mut rng, steps);
        }
        check(p, s, &b, &format!("{text} ({values})"));
    }
}

#[test]
fn random_formulas_agree_with_the_interpreter() {
    // 10 000 formulas in total, over a primitives-only domain (vector loop)
    // and one with signals (scalar loop with reductions).
    let per_domain = 5_000;
    for (d, domain) in ["paper_math", "household"].into_iter().enumerate() {
        let c = compiler(domain);
        let (gd, _) = GenDomain::named(domain).unwrap();
        let mut rng = Rng::new(0xD1FF + d as u64);
        let mut compiled = 0;
        while compiled < per_domain {
            let depth = 1 + rng.below(5) as u32;
            let text = generate::formula(&mut rng, &gd, depth);
            let Some(p) = c.compile(&SourceFile::new("r.drl", text.as_str())).program else {
                panic!("generated formula does not compile: {text}");
            };
            let s = Scorer::compile(&p).unwrap_or_else(|e| panic!("{text}: {e}"));
            let n = rng.below(12);
            let b = generate::batch(&mut rng, &p, n, 9);
            check(&p, &s, &b, &text);
            if compiled % 4 == 0 {
                let b = special_batch(&mut rng, &p, 6);
                check(&p, &s, &b, &text);
            }
            compiled += 1;
        }
    }
}
