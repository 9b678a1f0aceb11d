//! Checker speed: `check()` on paper-size formulas (four primitives, about ten
//! operators), on a household formula with reductions, and a full compile.
//! Target (issue B): <= 100 µs median for the paper-size formula.
//!
//! Run: `cargo bench -p derl --bench check`.

use criterion::{Criterion, criterion_group, criterion_main};
use derl::check::{CheckOptions, check};
use derl::{Options, SourceFile, compile};
use std::hint::black_box;

fn program(domain: &str, src: &str) -> derl::Program {
    let opts = Options {
        domain: Some(domain.into()),
        skip_check: true,
        ..Default::default()
    };
    compile(&SourceFile::new("bench.drl", src), &opts)
        .program
        .expect("bench formula resolves")
}

fn bench(c: &mut Criterion) {
    let cases = [
        // Ten operators, accepted with a `hackable` warning (found by the
        // derivative-guided first guess).
        (
            "paper_10ops",
            "paper_math",
            "(0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4) / (1 + g3 * g4)",
        ),
        // The paper's division formula: `amplification` and `hackable`.
        (
            "paper_div",
            "paper_math",
            "(g1 * 0.5 + g2 * 0.3) / (g3 + g4)",
        ),
        // No lint fires: every "can" lint is refuted by interval bounds or
        // a monotonicity proof.
        (
            "paper_clean",
            "paper_math",
            "0.7 * g1 + 0.1 * g2 + 0.1 * g3 + 0.1 * g4 - 0.05 * abs(g2 - g3)",
        ),
        (
            "household",
            "household",
            "0.5 * success + 0.2 * mean(subgoal, early) + 0.3 * mean(subgoal, late) - 0.1 * mean(invalid, all)",
        ),
    ];
    let opts = CheckOptions::default();
    for (name, domain, src) in cases {
        let p = program(domain, src);
        c.bench_function(&format!("check/{name}"), |b| {
            b.iter(|| check(black_box(&p), &opts))
        });
    }
    let (_, domain, src) = cases[0];
    let compiler = derl::Compiler::new(Options {
        domain: Some(domain.into()),
        ..Default::default()
    });
    let file = SourceFile::new("bench.drl", src);
    c.bench_function("compile+check/paper_10ops", |b| {
        b.iter(|| compiler.compile(black_box(&file)))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
