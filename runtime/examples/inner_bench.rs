//! The cost of one default inner run per environment, against its budget:
//! `examples/<env>/inner.toml` under `examples/<env>/avg.drl`, on one thread,
//! measured as that thread's CPU time (`summary.timings.cpu_s`), which is what
//! one idle core needs whatever else the machine runs, and prints that time
//! by phase (rollout, reward, update forward, backward, optimiser,
//! evaluation). Exits 1 when a run costs more than its budget, so `make
//! bench` fails on a regression.
//!
//! The budgets are issue 23's targets (half the cost before it, on the quiet
//! machine of docs/performance.md: household 2.8 s, lab 5 s, arith 17 s)
//! times a margin of 2.5 for slower and busier machines: the shared 2-core VM
//! the targets were met on, at a load of 10-13, measured the unchanged
//! household run at 10.1-13.2 s, 1.8-2.3 times its quiet 5.7 s. The code
//! before issue 23 costs more than its budget there.
//!
//! `cargo run --release -p derl-runtime --example inner_bench [--seed N] [ENV ...]`
//!
//! arith's base model is pre-trained (or read from `runs/bench-cache`) first
//! and not counted: `derl run` builds it once for every inner run.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use derl_runtime::config::TrainConfig;
use derl_runtime::reward::Reward;
use derl_runtime::train::{self, TrainOptions};

/// Slack of the budgets over the targets (see the module docs).
const MARGIN: f64 = 2.5;

/// `(environment, target in CPU seconds)`; the budget is `target * MARGIN`.
const TARGETS: [(&str, f64); 3] = [("household", 2.8), ("lab", 5.0), ("arith", 17.0)];

fn run(
    env: &str,
    budget: f64,
    seed: Option<u64>,
    root: &Path,
    cache: &Path,
) -> anyhow::Result<bool> {
    let dir = root.join("examples").join(env);
    let mut cfg = TrainConfig::load(&dir.join("inner.toml"))?;
    if let Some(s) = seed {
        cfg.seed = s;
    }
    let path = dir.join("avg.drl");
    let domain = derl_runtime::env::info(env)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .domain;
    let (reward, _) = Reward::load(domain, &path)?;
    train::prepare(&cfg, cache)?;
    let opts = TrainOptions {
        cache: Some(cache.to_path_buf()),
        ..TrainOptions::default()
    };
    let r = train::train(&cfg, &reward, &opts).map_err(|e| anyhow::anyhow!("{env}: {e}"))?;
    let t = &r.summary.timings;
    let cpu = t
        .cpu_s
        .ok_or_else(|| anyhow::anyhow!("no thread CPU time on this platform"))?;
    let ok = cpu <= budget;
    println!(
        "{env:<10} default inner run: {cpu:6.1} s CPU on one core ({:.1} s wall; {} iterations, validation {:.3}) — budget {budget:.1} s: {}",
        t.total_s,
        r.metrics.len(),
        r.summary.validation.success,
        if ok { "ok" } else { "OVER" }
    );
    if let Some(p) = &t.cpu_phases {
        let share = |x: f64| 100.0 * x / cpu.max(1e-9);
        println!(
            "{:<10} CPU by phase: rollout {:.2} s ({:.0}%), reward {:.3} s ({:.1}%), update forward {:.2} s ({:.0}%), backward {:.2} s ({:.0}%), optimiser {:.2} s ({:.0}%), evaluation {:.2} s ({:.0}%)",
            "",
            p.rollout_s,
            share(p.rollout_s),
            p.score_s,
            share(p.score_s),
            p.update_forward_s,
            share(p.update_forward_s),
            p.update_backward_s,
            share(p.update_backward_s),
            p.update_optimiser_s,
            share(p.update_optimiser_s),
            p.eval_s,
            share(p.eval_s),
        );
    }
    Ok(ok)
}

/// `--seed N` (overrides the configs' seed) and the environments named.
fn args() -> anyhow::Result<(Option<u64>, Vec<String>)> {
    let mut seed = None;
    let mut envs = Vec::new();
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        if a == "--seed" {
            let v = it
                .next()
                .ok_or_else(|| anyhow::anyhow!("--seed needs a value"))?;
            seed = Some(
                v.parse()
                    .map_err(|_| anyhow::anyhow!("--seed: `{v}` is not a number"))?,
            );
        } else {
            envs.push(a);
        }
    }
    Ok((seed, envs))
}

fn main() -> ExitCode {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let cache = root.join("runs/bench-cache");
    let (seed, wanted) = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("inner_bench: {e}");
            return ExitCode::from(2);
        }
    };
    let mut failed = false;
    for (env, target) in TARGETS {
        let budget = target * MARGIN;
        if !wanted.is_empty() && !wanted.iter().any(|w| w == env) {
            continue;
        }
        match run(env, budget, seed, &root, &cache) {
            Ok(ok) => failed |= !ok,
            Err(e) => {
                eprintln!("{env}: {e:#}");
                failed = true;
            }
        }
    }
    if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
