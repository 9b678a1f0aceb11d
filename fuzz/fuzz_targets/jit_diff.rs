#![no_main]
//! JIT vs interpreter from arbitrary bytes: the bytes seed a random well-typed
//! formula (`derl::generate`) and then become batch values (any f64 bit
//! pattern: NaN, infinities, subnormals, signed zeros). Both engines must agree
//! bit for bit (NaN as "any NaN") on the unvalidated path.
use std::sync::OnceLock;

use derl::generate::{self, GenDomain, Rng};
use derl::jit::{JitOptions, Optimize, Scorer};
use derl::{BatchBuf, Compiler, Options, SourceFile};
use libfuzzer_sys::fuzz_target;

struct Domain {
    compiler: Compiler,
    names: GenDomain,
}

fn domains() -> &'static [Domain; 2] {
    static D: OnceLock<[Domain; 2]> = OnceLock::new();
    D.get_or_init(|| {
        ["paper_math", "household"].map(|d| Domain {
            compiler: Compiler::new(Options {
                domain: Some(d.into()),
                skip_check: true,
                ..Default::default()
            }),
            names: GenDomain::named(d).expect("stdlib domain").0,
        })
    })
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 9 {
        return;
    }
    let (head, values) = data.split_at(9);
    let d = &domains()[(head[0] & 1) as usize];
    let simd = head[0] & 2 == 0;
    let mut rng = Rng::from_bytes(&head[1..]);
    let depth = 1 + rng.below(6) as u32;
    let text = generate::formula(&mut rng, &d.names, depth);
    let Some(program) = d
        .compiler
        .compile(&SourceFile::new("f.drl", text.as_str()))
        .program
    else {
        return;
    };
    let optimize = [Optimize::Loops, Optimize::Never, Optimize::Always][(head[0] >> 2) as usize % 3];
    let fuse = head[0] & 16 == 0;
    let options = JitOptions {
        simd,
        fuse,
        optimize,
    };
    let scorer = Scorer::compile_with(&program, options).expect("JIT compiles");

    // Values: 8 bytes each from the input, then in-range random ones.
    let mut words = values
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")));
    let mut next = |rng: &mut Rng, lo: f64, hi: f64| {
        words
            .next()
            .unwrap_or_else(|| generate::value_in(rng, lo, hi))
    };
    let n = 1 + rng.below(9);
    let mut batch = BatchBuf::with_columns(program.primitives().len(), program.signals().len());
    for _ in 0..n {
        let prims: Vec<f64> = program
            .primitives()
            .iter()
            .map(|p| next(&mut rng, p.range.lo, p.range.hi))
            .collect();
        let steps = rng.below(8);
        let sigs: Vec<Vec<f64>> = program
            .signals()
            .iter()
            .map(|s| {
                (0..steps)
                    .map(|_| next(&mut rng, s.range.lo, s.range.hi))
                    .collect()
            })
            .collect();
        let refs: Vec<&[f64]> = sigs.iter().map(Vec::as_slice).collect();
        batch.push(&prims, &refs);
    }
    let view = batch.view().expect("well-shaped");
    let mut want = vec![0.0; n];
    let mut got = vec![0.0; n];
    derl::interp::score_unvalidated(&program, &view, &mut want).expect("shape");
    scorer.score_unvalidated(&view, &mut got).expect("shape");
    for t in 0..n {
        let (w, g) = (want[t], got[t]);
        assert!(
            w.to_bits() == g.to_bits() || (w.is_nan() && g.is_nan()),
            "{text}: trajectory {t}: interpreter {w:?}, JIT {g:?}"
        );
    }
});
