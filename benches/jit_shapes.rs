//! A/B of the JIT's code shapes on a noisy machine: every variant is timed in
//! turn, round after round, and the best round of each is kept, so a burst of
//! load from a neighbour hits all variants alike instead of one criterion
//! benchmark. This is what `docs/performance.md` quotes for decisions between
//! shapes (fused folds, the optimizer); `benches/jit.rs` holds the issue's
//! table.
//!
//! Run: `cargo bench -p derl --bench jit_shapes`. `F=<formula>` (household
//! domain) replaces the 12-term formula; `N=<batch>` the batch sizes (default
//! 512, in cache, and 4 096).
//!
//! It ends with the safe path against the raw one (issue 25): `Scorer::score`
//! (block-wise validation) and `score_unvalidated`, timed in turn, on the
//! paper formula and the 12-term formula at 4 096 and 1 000 000 rows; the
//! ratio of their best rounds is the cost of validation. `SAFE_ONLY=1` runs
//! only that part.

use std::hint::black_box;
use std::time::Instant;

use derl::generate::{Rng, value_in};
use derl::jit::{JitOptions, Optimize, Scorer};
use derl::{BatchBuf, Compiler, Options, Program, SourceFile};

const TWELVE: &str = "0.3 * success - 0.1 * steps_used \
    + 0.2 * mean(subgoal, early) + 0.3 * mean(subgoal, mid) + 0.5 * mean(subgoal, late) \
    - 0.05 * sum(invalid, all) - 0.1 * mean(invalid, late) \
    + 0.1 * max(explore, early) + 0.05 * mean(explore, all) \
    - 0.02 * sum(moved, mid) + 0.1 * last(subgoal, all) + 0.05 * min(moved, late)";

const ROUNDS: usize = 40;

/// `n` trajectories of 50 steps each, or of 1..=50 steps (`ragged`).
fn batch(rng: &mut Rng, p: &Program, n: usize, ragged: bool) -> BatchBuf {
    let mut b = BatchBuf::with_columns(p.primitives().len(), p.signals().len());
    for _ in 0..n {
        let steps = if ragged { 1 + rng.below(50) } else { 50 };
        let prims: Vec<f64> = p
            .primitives()
            .iter()
            .map(|c| value_in(rng, c.range.lo, c.range.hi))
            .collect();
        let sigs: Vec<Vec<f64>> = p
            .signals()
            .iter()
            .map(|c| {
                (0..steps)
                    .map(|_| value_in(rng, c.range.lo, c.range.hi))
                    .collect()
            })
            .collect();
        let sigs: Vec<&[f64]> = sigs.iter().map(Vec::as_slice).collect();
        b.push(&prims, &sigs);
    }
    b
}

/// Best-of-rounds compile time in µs.
fn compile_us(p: &Program, options: JitOptions) -> f64 {
    (0..20)
        .map(|_| {
            let t = Instant::now();
            black_box(Scorer::compile_with(p, options).expect("compiles"));
            t.elapsed().as_secs_f64() * 1e6
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    if std::env::var_os("SAFE_ONLY").is_none() {
        shapes();
    }
    safe_path();
}

const PAPER: &str = "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4";

/// `n` in-range trajectories of 50 steps (none for a formula without
/// signals). Signals 2 and 3 share the storage of 0 and 1, as in
/// `benches/jit.rs`, to halve the memory of the 10⁶-row batch.
struct Columns {
    prims: Vec<Vec<f64>>,
    offsets: Vec<u32>,
    sigs: Vec<Vec<f64>>,
}

impl Columns {
    fn new(rng: &mut Rng, p: &Program, n: usize) -> Columns {
        let steps = if p.signals().is_empty() { 0 } else { 50 };
        let col = |rng: &mut Rng, len: usize, r: derl::program::ValueRange| -> Vec<f64> {
            (0..len).map(|_| value_in(rng, r.lo, r.hi)).collect()
        };
        let prims = p
            .primitives()
            .iter()
            .map(|c| col(rng, n, c.range))
            .collect();
        let sigs = p
            .signals()
            .iter()
            .take(2)
            .map(|c| col(rng, n * steps, c.range))
            .collect();
        Columns {
            prims,
            offsets: (0..=n as u32).map(|i| i * steps as u32).collect(),
            sigs,
        }
    }

    fn view(&self, p: &Program) -> derl::BatchView<'_> {
        let sigs = (0..p.signals().len())
            .map(|k| self.sigs[k % 2].as_slice())
            .collect();
        derl::BatchView::new(
            self.offsets.len() - 1,
            self.prims.iter().map(Vec::as_slice).collect(),
            &self.offsets,
            sigs,
        )
        .expect("well-shaped")
    }
}

/// `Scorer::score` against `score_unvalidated`, interleaved, best round each.
fn safe_path() {
    let mut rng = Rng::new(2);
    for (name, domain, text) in [
        ("paper", "paper_math", PAPER),
        ("twelve", "household", TWELVE),
    ] {
        let p = Compiler::new(Options {
            domain: Some(domain.into()),
            ..Default::default()
        })
        .compile(&SourceFile::new("safe.drl", text))
        .program
        .expect("the formula compiles");
        let s = Scorer::compile(&p).expect("compiles");
        for n in [4096, 1_000_000] {
            let cols = Columns::new(&mut rng, &p, n);
            let view = cols.view(&p);
            let (mut raw, mut safe) = (vec![0.0; n], vec![1.0; n]);
            s.score_unvalidated(&view, &mut raw).expect("shape");
            s.score(&view, &mut safe).expect("in range");
            assert!(
                raw.iter()
                    .zip(&safe)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
            // About 2 ms per timing, whatever the batch.
            let reps = (2_000_000 / (n * if p.signals().is_empty() { 1 } else { 200 })).max(1);
            let rounds = if n * reps > 100_000 && !p.signals().is_empty() {
                7
            } else {
                ROUNDS
            };
            let mut best = [f64::INFINITY; 2];
            for _ in 0..rounds {
                for (k, best) in best.iter_mut().enumerate() {
                    let t = Instant::now();
                    for _ in 0..reps {
                        if k == 0 {
                            s.score_unvalidated(black_box(&view), &mut raw)
                                .expect("shape");
                        } else {
                            s.score(black_box(&view), &mut safe).expect("in range");
                        }
                    }
                    *best = best.min(t.elapsed().as_nanos() as f64 / (reps * n) as f64);
                }
            }
            println!(
                "safe path, {name} {n:>7}: score_unvalidated {:.3} ns | score {:.3} ns | ratio {:.3}",
                best[0],
                best[1],
                best[1] / best[0]
            );
        }
    }
}

fn shapes() {
    let compiler = Compiler::new(Options {
        domain: Some("household".into()),
        ..Default::default()
    });
    let text = std::env::var("F").unwrap_or_else(|_| TWELVE.to_string());
    let p = compiler
        .compile(&SourceFile::new("shapes.drl", text.as_str()))
        .program
        .expect("the formula compiles");
    let default = JitOptions::default();
    let never = JitOptions {
        optimize: Optimize::Never,
        ..default
    };
    let shapes = [
        ("default", default),
        ("unoptimized", never),
        (
            "unfused",
            JitOptions {
                fuse: false,
                ..never
            },
        ),
    ];
    let scorers: Vec<(&str, Scorer, f64)> = shapes
        .iter()
        .map(|&(name, o)| {
            let s = Scorer::compile_with(&p, o).expect("compiles");
            (name, s, compile_us(&p, o))
        })
        .collect();
    let sizes: Vec<usize> = match std::env::var("N") {
        Ok(n) => vec![n.parse().expect("N is a batch size")],
        Err(_) => vec![512, 4096],
    };
    println!("formula: {text}");
    for (name, _, us) in &scorers {
        println!("compile {name}: {us:.0} µs");
    }
    let mut rng = Rng::new(1);
    for n in sizes {
        for ragged in [false, true] {
            let b = batch(&mut rng, &p, n, ragged);
            let view = b.view().expect("well-shaped");
            let mut out = vec![0.0; n];
            let mut best = vec![f64::INFINITY; scorers.len() + 1];
            for _ in 0..ROUNDS {
                for (k, (_, s, _)) in scorers.iter().enumerate() {
                    let t = Instant::now();
                    for _ in 0..3 {
                        s.score_unvalidated(black_box(&view), &mut out)
                            .expect("shape");
                    }
                    best[k] = best[k].min(t.elapsed().as_nanos() as f64 / (3 * n) as f64);
                }
                let t = Instant::now();
                derl::interp::score_unvalidated(&p, black_box(&view), &mut out).expect("shape");
                let k = scorers.len();
                best[k] = best[k].min(t.elapsed().as_nanos() as f64 / n as f64);
            }
            let kind = if ragged { "1..=50 steps" } else { "50 steps" };
            print!("batch {n:>5}, {kind:>12}: ");
            for ((name, _, _), ns) in scorers.iter().zip(&best) {
                print!("{name} {ns:.1} ns | ");
            }
            println!("interp {:.1} ns", best[scorers.len()]);
        }
    }
}
