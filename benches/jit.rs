//! The JIT benchmark (issue C): ns per trajectory for
//! (a) the paper's formula over 4 primitives and (b) a 12-term formula with
//! reductions over 50-step signals, at batch 4 096 and 1 000 000, for
//! - `jit`: the Cranelift scorer's unchecked fast path (`score_unvalidated`),
//! - `jit_scalar` / `jit_optimized`: without the `f64x2` loop, or with
//!   Cranelift's optimizer (a; by default it runs only on reduction loops),
//! - `jit_unoptimized` / `jit_unfused`: without the optimizer, and also with
//!   one loop per reduction instead of one per window (b),
//! - `jit_validated`: the safe `score` (scores and validates block by block;
//!   its ratio to `jit` is the cost of validation, issue 25: ≤ 1.2×),
//! - `interp`: the reference interpreter (`score_unvalidated`),
//! - `rust`: a hand-written Rust function of the same formula (the limit),
//! - `rust_simd` (b): the formula hand-tuned with SSE2 intrinsics, four
//!   trajectories at a time (what the best hand-written code reaches),
//! - `exmex`: the exmex expression evaluator (the peer; for (b) it is handed
//!   the reductions, computed by the hand-written Rust, as variables);
//!
//! and the latency of parse + check + compile per formula (`compile/*`).
//!
//! Run: `cargo bench -p derl --bench jit` (`make bench`). `docs/performance.md`
//! holds the table. `DERL_BENCH_QUICK=1` skips the 1 000 000 batches.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use derl::generate::{Rng, value_in};
use derl::jit::{Optimize, Scorer};
use derl::{Compiler, Options, Program, SourceFile};
use exmex::prelude::*;

const PAPER: &str = "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4";

const TWELVE: &str = "0.3 * success - 0.1 * steps_used \
    + 0.2 * mean(subgoal, early) + 0.3 * mean(subgoal, mid) + 0.5 * mean(subgoal, late) \
    - 0.05 * sum(invalid, all) - 0.1 * mean(invalid, late) \
    + 0.1 * max(explore, early) + 0.05 * mean(explore, all) \
    - 0.02 * sum(moved, mid) + 0.1 * last(subgoal, all) + 0.05 * min(moved, late)";

/// The 12-term formula for exmex, over the reductions as variables (exmex has
/// no reductions). Same operation order as `TWELVE`.
/// (Variable names sort alphabetically in term order; `e` alone would be
/// exmex's Euler constant.)
const TWELVE_EXMEX: &str = "0.3 * va - 0.1 * vb + 0.2 * vc + 0.3 * vd + 0.5 * ve - 0.05 * vf \
    - 0.1 * vg + 0.1 * vh + 0.05 * vi - 0.02 * vj + 0.1 * vk + 0.05 * vl";

const STEPS: usize = 50;

fn program(domain: &str, text: &str) -> Program {
    let c = Compiler::new(Options {
        domain: Some(domain.into()),
        ..Default::default()
    });
    c.compile(&SourceFile::new("bench.drl", text))
        .program
        .expect("bench formula compiles")
}

/// The hand-written paper formula, in the formula's operation order.
fn paper_rust(g: [&[f64]; 4], out: &mut [f64]) {
    let n = out.len();
    let (g1, g2, g3, g4) = (&g[0][..n], &g[1][..n], &g[2][..n], &g[3][..n]);
    for i in 0..n {
        out[i] = 0.4 * g1[i] + 0.3 * g2[i] + 0.2 * g3[i] + 0.1 * g4[i];
    }
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        0.0
    } else {
        sum(x) / x.len() as f64
    }
}
fn sum(x: &[f64]) -> f64 {
    match x.split_first() {
        None => 0.0,
        Some((&f, rest)) => rest.iter().fold(f, |a, &v| a + v),
    }
}
fn maxr(x: &[f64]) -> f64 {
    match x.split_first() {
        None => 0.0,
        Some((&f, rest)) => rest.iter().fold(f, |a, &v| derl::semantics::max(a, v)),
    }
}
fn minr(x: &[f64]) -> f64 {
    match x.split_first() {
        None => 0.0,
        Some((&f, rest)) => rest.iter().fold(f, |a, &v| derl::semantics::min(a, v)),
    }
}

/// The twelve reductions-and-primitives of `TWELVE` for trajectory `t`.
fn twelve_terms(b: &Batch, t: usize) -> [f64; 12] {
    let (s, e) = (b.offsets[t] as usize, b.offsets[t + 1] as usize);
    let len = e - s;
    let (t3, t23) = (len / 3, 2 * len / 3);
    let [subgoal, invalid, moved, explore] = b.sig_cols().map(|c| &c[s..e]);
    [
        b.prims[0][t],
        b.prims[1][t],
        mean(&subgoal[..t3]),
        mean(&subgoal[t3..t23]),
        mean(&subgoal[t23..]),
        sum(invalid),
        mean(&invalid[t23..]),
        maxr(&explore[..t3]),
        mean(explore),
        sum(&moved[t3..t23]),
        subgoal.last().copied().unwrap_or(0.0),
        minr(&moved[t23..]),
    ]
}

/// The hand-written 12-term formula.
fn twelve_rust(b: &Batch, out: &mut [f64]) {
    for (t, o) in out.iter_mut().enumerate() {
        let x = twelve_terms(b, t);
        *o = 0.3 * x[0] - 0.1 * x[1] + 0.2 * x[2] + 0.3 * x[3] + 0.5 * x[4]
            - 0.05 * x[5]
            - 0.1 * x[6]
            + 0.1 * x[7]
            + 0.05 * x[8]
            - 0.02 * x[9]
            + 0.1 * x[10]
            + 0.05 * x[11];
    }
}

/// The 12-term formula hand-tuned for this CPU family, to show where the
/// limit lies: four trajectories of equal length at a time in two SSE2
/// vectors (lanes are trajectories, so every fold stays left-to-right and the
/// result is bit-identical), reductions that share a window in one loop.
/// Groups of unequal lengths and the tail use [`twelve_terms`].
#[cfg(target_arch = "x86_64")]
fn twelve_rust_simd(b: &Batch, out: &mut [f64]) {
    use std::arch::x86_64::*;
    let [subgoal, invalid, moved, explore] = b.sig_cols();
    let combine = |x: [f64; 12]| {
        0.3 * x[0] - 0.1 * x[1] + 0.2 * x[2] + 0.3 * x[3] + 0.5 * x[4] - 0.05 * x[5] - 0.1 * x[6]
            + 0.1 * x[7]
            + 0.05 * x[8]
            - 0.02 * x[9]
            + 0.1 * x[10]
            + 0.05 * x[11]
    };
    let n = out.len();
    let mut t = 0;
    while t + 4 <= n {
        let o = &b.offsets[t..t + 5];
        let len = (o[1] - o[0]) as usize;
        if o.windows(2).any(|w| (w[1] - w[0]) as usize != len) {
            for (k, o) in out[t..t + 4].iter_mut().enumerate() {
                *o = combine(twelve_terms(b, t + k));
            }
            t += 4;
            continue;
        }
        let st = [o[0], o[1], o[2], o[3]].map(|x| x as usize);
        let end = o[4] as usize;
        assert!(end <= subgoal.len() && end <= invalid.len());
        let (t3, t23) = (len / 3, 2 * len / 3);
        // SAFETY: every index is `st[l] + j` with `j < len`, below
        // `end <= col.len()` (checked above); SSE2 is baseline on x86_64.
        let pair = |col: &[f64], j: usize, h: usize| unsafe {
            let p = col.as_ptr();
            _mm_loadh_pd(_mm_load_sd(p.add(st[2 * h] + j)), p.add(st[2 * h + 1] + j))
        };
        let splat = |x: f64| unsafe { _mm_set1_pd(x) };
        let lanes = |v: [__m128d; 2]| -> [f64; 4] {
            // SAFETY: two `__m128d` are four `f64`s.
            unsafe { std::mem::transmute(v) }
        };
        let (z, lo, hi) = (splat(-0.0), splat(f64::NEG_INFINITY), splat(f64::INFINITY));
        let (mut sg_e, mut ex_max) = ([z; 2], [lo; 2]);
        let (mut sg_m, mut mv_sum) = ([z; 2], [z; 2]);
        let (mut sg_l, mut inv_l, mut mv_min) = ([z; 2], [z; 2], [hi; 2]);
        let (mut inv_sum, mut ex_all) = ([z; 2], [z; 2]);
        // SAFETY (all four loops): SSE2 arithmetic on registers.
        unsafe {
            for j in 0..t3 {
                for h in 0..2 {
                    sg_e[h] = _mm_add_pd(sg_e[h], pair(subgoal, j, h));
                    ex_max[h] = _mm_max_pd(ex_max[h], pair(explore, j, h));
                }
            }
            for j in t3..t23 {
                for h in 0..2 {
                    sg_m[h] = _mm_add_pd(sg_m[h], pair(subgoal, j, h));
                    mv_sum[h] = _mm_add_pd(mv_sum[h], pair(moved, j, h));
                }
            }
            for j in t23..len {
                for h in 0..2 {
                    sg_l[h] = _mm_add_pd(sg_l[h], pair(subgoal, j, h));
                    inv_l[h] = _mm_add_pd(inv_l[h], pair(invalid, j, h));
                    mv_min[h] = _mm_min_pd(mv_min[h], pair(moved, j, h));
                }
            }
            for j in 0..len {
                for h in 0..2 {
                    inv_sum[h] = _mm_add_pd(inv_sum[h], pair(invalid, j, h));
                    ex_all[h] = _mm_add_pd(ex_all[h], pair(explore, j, h));
                }
            }
        }
        let fold =
            |v: [__m128d; 2], count: usize| lanes(v).map(|x| if count > 0 { x } else { 0.0 });
        let mean = |v: [__m128d; 2], count: usize| {
            fold(v, count).map(|x| if count > 0 { x / count as f64 } else { 0.0 })
        };
        let (e, m, l) = (t3, t23 - t3, len - t23);
        let terms = [
            mean(sg_e, e),
            mean(sg_m, m),
            mean(sg_l, l),
            fold(inv_sum, len),
            mean(inv_l, l),
            fold(ex_max, e),
            mean(ex_all, len),
            fold(mv_sum, m),
            fold(mv_min, l),
        ];
        for k in 0..4 {
            let last = if len > 0 {
                subgoal[st[k] + len - 1]
            } else {
                0.0
            };
            let [a, b2, c, d, e2, f, g, h, i] = terms.map(|x| x[k]);
            out[t + k] = combine([
                b.prims[0][t + k],
                b.prims[1][t + k],
                a,
                b2,
                c,
                d,
                e2,
                f,
                g,
                h,
                last,
                i,
            ]);
        }
        t += 4;
    }
    for (k, o) in out.iter_mut().enumerate().skip(t) {
        *o = combine(twelve_terms(b, k));
    }
}

/// Columns of a benchmark batch. Signal columns 2 and 3 reuse the storage of 0
/// and 1 (a `BatchView` may alias columns), which halves the memory of the
/// 1 000 000 × 50-step batch.
struct Batch {
    prims: Vec<Vec<f64>>,
    offsets: Vec<u32>,
    sigs: Vec<Vec<f64>>,
    n: usize,
}

impl Batch {
    /// `n` trajectories of `steps(t)` steps each.
    fn new(
        rng: &mut Rng,
        program: &Program,
        n: usize,
        mut steps: impl FnMut(&mut Rng) -> usize,
    ) -> Batch {
        let prims = program
            .primitives()
            .iter()
            .map(|p| {
                (0..n)
                    .map(|_| value_in(rng, p.range.lo, p.range.hi))
                    .collect()
            })
            .collect();
        let mut offsets = vec![0u32];
        for _ in 0..n {
            let last = *offsets.last().expect("starts with 0");
            offsets.push(last + steps(rng) as u32);
        }
        let total = *offsets.last().expect("starts with 0") as usize;
        let sigs = program
            .signals()
            .iter()
            .take(2)
            .map(|s| {
                (0..total)
                    .map(|_| value_in(rng, s.range.lo, s.range.hi))
                    .collect()
            })
            .collect();
        Batch {
            prims,
            offsets,
            sigs,
            n,
        }
    }

    fn sig_cols(&self) -> [&[f64]; 4] {
        if self.sigs.is_empty() {
            return [&[]; 4];
        }
        [&self.sigs[0], &self.sigs[1], &self.sigs[0], &self.sigs[1]]
    }

    fn view(&self, program: &Program) -> derl::BatchView<'_> {
        let sigs = self.sig_cols()[..program.signals().len()].to_vec();
        derl::BatchView::new(
            self.n,
            self.prims.iter().map(Vec::as_slice).collect(),
            &self.offsets,
            sigs,
        )
        .expect("bench batch is well-shaped")
    }
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

fn throughput(c: &mut Criterion) {
    let quick = std::env::var_os("DERL_BENCH_QUICK").is_some();
    let sizes: &[usize] = if quick { &[4096] } else { &[4096, 1_000_000] };
    let mut rng = Rng::new(42);
    // (b) twice: every trajectory 50 steps (the case), and lengths
    // drawn from 1..=50 (what GRPO rollouts look like: episodes end early).
    for (name, domain, text, max_steps, ragged) in [
        ("paper", "paper_math", PAPER, 0, false),
        ("twelve", "household", TWELVE, STEPS, false),
        ("twelve_ragged", "household", TWELVE, STEPS, true),
    ] {
        let p = program(domain, text);
        let scorer = Scorer::compile(&p).expect("compiles");
        // The JIT's other code shapes, for the record (docs/performance.md).
        let mut variants = Vec::new();
        let default = derl::jit::JitOptions::default();
        if scorer.is_simd() {
            variants.push((
                "jit_scalar",
                derl::jit::JitOptions {
                    simd: false,
                    ..default
                },
            ));
        }
        if p.uses_signals() {
            let unoptimized = derl::jit::JitOptions {
                optimize: Optimize::Never,
                ..default
            };
            variants.push(("jit_unoptimized", unoptimized));
            let unfused = derl::jit::JitOptions {
                fuse: false,
                ..unoptimized
            };
            variants.push(("jit_unfused", unfused));
        }
        if !p.uses_signals() {
            let optimized = derl::jit::JitOptions {
                optimize: Optimize::Always,
                ..default
            };
            variants.push(("jit_optimized", optimized));
        }
        let variants: Vec<(&str, Scorer)> = variants
            .into_iter()
            .map(|(v, o)| (v, Scorer::compile_with(&p, o).expect("compiles")))
            .collect();
        let exmex_text = if name == "paper" {
            "0.4 * a + 0.3 * b + 0.2 * c + 0.1 * d"
        } else {
            TWELVE_EXMEX
        };
        let ex = FlatEx::<f64>::parse(exmex_text).expect("exmex parses");
        let mut group = c.benchmark_group(name);
        group
            .sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(2));
        for &n in sizes {
            let batch = Batch::new(&mut rng, &p, n, |rng| match (max_steps, ragged) {
                (0, _) => 0,
                (m, true) => 1 + rng.below(m),
                (m, false) => m,
            });
            let view = batch.view(&p);
            let mut out = vec![0.0; n];
            let mut want = vec![0.0; n];
            derl::interp::score(&p, &view, &mut want).expect("in range");
            // Every engine computes the same bits (exmex is only close: it
            // need not evaluate in the same order).
            scorer.score(&view, &mut out).unwrap();
            assert!(same(&out, &want), "jit != interp");
            if name == "paper" {
                let g = [0, 1, 2, 3].map(|i| batch.prims[i].as_slice());
                paper_rust(g, &mut out);
            } else {
                twelve_rust(&batch, &mut out);
            }
            assert!(same(&out, &want), "hand-written != interp");
            #[cfg(target_arch = "x86_64")]
            if name != "paper" {
                twelve_rust_simd(&batch, &mut out);
                assert!(same(&out, &want), "hand-tuned != interp");
            }
            group.throughput(Throughput::Elements(n as u64));
            group.bench_function(BenchmarkId::new("jit", n), |b| {
                b.iter(|| {
                    scorer
                        .score_unvalidated(black_box(&view), &mut out)
                        .unwrap()
                })
            });
            for (v, s) in &variants {
                s.score(&view, &mut out).unwrap();
                assert!(same(&out, &want), "{v} != interp");
                group.bench_function(BenchmarkId::new(*v, n), |b| {
                    b.iter(|| s.score_unvalidated(black_box(&view), &mut out).unwrap())
                });
            }
            group.bench_function(BenchmarkId::new("jit_validated", n), |b| {
                b.iter(|| scorer.score(black_box(&view), &mut out).unwrap())
            });
            group.bench_function(BenchmarkId::new("rust", n), |b| {
                if name == "paper" {
                    let g = [0, 1, 2, 3].map(|i| batch.prims[i].as_slice());
                    b.iter(|| paper_rust(black_box(g), &mut out))
                } else {
                    b.iter(|| twelve_rust(black_box(&batch), &mut out))
                }
            });
            #[cfg(target_arch = "x86_64")]
            if name != "paper" {
                group.bench_function(BenchmarkId::new("rust_simd", n), |b| {
                    b.iter(|| twelve_rust_simd(black_box(&batch), &mut out))
                });
            }
            group.bench_function(BenchmarkId::new("exmex", n), |b| {
                b.iter(|| {
                    for (t, o) in out.iter_mut().enumerate() {
                        *o = if name == "paper" {
                            let v = [0, 1, 2, 3].map(|i| batch.prims[i][t]);
                            ex.eval(&v).unwrap()
                        } else {
                            ex.eval(&twelve_terms(&batch, t)).unwrap()
                        };
                    }
                })
            });
            group.bench_function(BenchmarkId::new("interp", n), |b| {
                b.iter(|| derl::interp::score_unvalidated(&p, black_box(&view), &mut out).unwrap())
            });
        }
        group.finish();
    }
}

fn compile_latency(c: &mut Criterion) {
    let mut group = c.benchmark_group("compile");
    group
        .sample_size(50)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    for (name, domain, text) in [
        ("paper", "paper_math", PAPER),
        ("twelve", "household", TWELVE),
    ] {
        // One `Compiler` per process, as a search loop holds one: the domain
        // file is parsed once; every formula is parsed, checked and compiled.
        let compiler = Compiler::new(Options {
            domain: Some(domain.into()),
            ..Default::default()
        });
        let src = SourceFile::new("bench.drl", text);
        group.bench_function(BenchmarkId::new("parse_check_jit", name), |b| {
            b.iter(|| {
                let p = compiler.compile(black_box(&src)).program.unwrap();
                Scorer::compile(&p).unwrap()
            })
        });
        let p = compiler.compile(&src).program.unwrap();
        group.bench_function(BenchmarkId::new("jit_only", name), |b| {
            b.iter(|| Scorer::compile(black_box(&p)).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, compile_latency, throughput);
criterion_main!(benches);
