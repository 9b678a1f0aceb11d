//! Compiling many distinct formulas keeps resident memory bounded: every
//! scorer's code pages are unmapped when its last handle drops, and the cache
//! keeps only weak entries (pruned as it grows).
//!
//! The debug suite compiles 5 000 formulas; `cargo test --release --test
//! jit_memory -- --nocapture` compiles 100 000 and prints the RSS figures quoted
//! in `docs/performance.md`.

use derl::jit::Cache;
use derl::program::{Node, Op};
use derl::{Options, Program, SourceFile};

fn rss_kib() -> Option<u64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4)
}

/// `template` with its `k`-th constant replaced by `x`: a distinct canonical
/// form per `x`, without paying the parser in the loop.
fn variant(template: &Program, x: f64) -> Program {
    let mut nodes: Vec<Node> = template.nodes().to_vec();
    let c = nodes
        .iter_mut()
        .find(|n| matches!(n.op, Op::Const(_)))
        .expect("a constant");
    c.op = Op::Const(x);
    Program::new(
        template.primitives().to_vec(),
        template.signals().to_vec(),
        template.horizon(),
        nodes,
        template.root(),
        template.bindings().to_vec(),
    )
}

#[test]
fn rss_stays_bounded_over_many_distinct_formulas() {
    let n: usize = if cfg!(debug_assertions) {
        5_000
    } else {
        100_000
    };
    let opts = Options {
        domain: Some("household".into()),
        skip_check: true,
        ..Default::default()
    };
    let text = "0.7 * success + 0.3 * mean(subgoal, late) - 0.1 * exp(-steps_used)";
    let template = derl::compile(&SourceFile::new("m.drl", text), &opts)
        .program
        .unwrap();
    let cache = Cache::new();
    // A window of live scorers, as a search loop holds its current population.
    let mut live = std::collections::VecDeque::new();
    let mut samples = Vec::new();
    for i in 0..n {
        let p = variant(&template, 0.5 + i as f64 * 1e-7);
        let s = cache.get_or_compile(&p).unwrap();
        // The same formula again while it lives: the cached scorer.
        let again = cache.get_or_compile(&p).unwrap();
        assert_eq!(s.entry() as usize, again.entry() as usize);
        live.push_back(s);
        if live.len() > 64 {
            live.pop_front();
        }
        if (i + 1) % (n / 10) == 0 {
            samples.push((i + 1, rss_kib()));
        }
    }
    let stats = cache.stats();
    assert_eq!(stats.misses, n as u64);
    assert_eq!(stats.hits, n as u64);
    assert!(stats.live <= 64);
    for (i, rss) in &samples {
        println!("after {i:>7} formulas: RSS {} KiB", rss.unwrap_or(0));
    }
    // Bounded: from the first tenth to the end, RSS grows by less than 16 MiB
    // (leaking one 4 KiB code page per formula would be 360 MiB at 100 000).
    if let (Some(first), Some(last)) = (samples[0].1, samples[samples.len() - 1].1) {
        let growth = last.saturating_sub(first);
        println!("growth after the first tenth: {growth} KiB");
        assert!(growth < 16 * 1024, "RSS grew by {growth} KiB");
    }
}
