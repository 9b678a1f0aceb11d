//! The cost of one default inner run per environment, against its budget:
//! `examples/<env>/inner.toml` under `examples/<env>/avg.drl`, on one thread,
//! measured as that thread's CPU time (`summary.timings.cpu_s`), which is what
//! one idle core needs whatever else the machine runs. Exits 1 when a run
//! costs more than its budget (household 60 s, lab 90 s, arith 120 s: the
//! budgets of their issues), so `make bench` fails on a regression.
//!
//! `cargo run --release -p derl-runtime --example inner_bench [ENV ...]`
//!
//! arith's base model is pre-trained (or read from `runs/bench-cache`) first
//! and not counted: `derl run` builds it once for every inner run.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use derl_runtime::config::TrainConfig;
use derl_runtime::reward::Reward;
use derl_runtime::train::{self, TrainOptions};

/// `(environment, budget in CPU seconds)`.
const BUDGETS: [(&str, f64); 3] = [("household", 60.0), ("lab", 90.0), ("arith", 120.0)];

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
        "{env:<10} default inner run: {cpu:6.1} s CPU on one core ({:.1} s wall; {} iterations, validation {:.3}) — budget {budget:.0} s: {}",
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
    for (env, budget) in BUDGETS {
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
