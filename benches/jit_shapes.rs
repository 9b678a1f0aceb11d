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
