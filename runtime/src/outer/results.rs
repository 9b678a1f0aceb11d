//! The final protocol and its table: the best formula (chosen on validation
//! only) and the baselines retrained under one protocol — the longer budget,
//! the same seeds, the same evaluation tasks — and evaluated on L0, L1, L2.
//!
//! Rows: each baseline, `DERL` (the best formula from scratch) and `DERL-pop`
//! (the best formula, continued from the run's champion policy: the last
//! iteration's best policy when `outer.population = true`, otherwise the best
//! candidate's policy).

use std::path::Path;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::config::RunConfig;
use super::exec::{self, InnerRecord, Job, Status};
use super::{RunState, files, fsx};
use crate::reward::Reward;

/// The splits of the table.
pub const SPLITS: [&str; 4] = ["validation", "L0", "L1", "L2"];

/// One row: a reward under the protocol, over seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// `outcome`, `avg`, `DERL`, `DERL-pop`.
    pub name: String,
    /// The reward formula.
    pub formula: String,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Per seed: status and `(split, success)`.
    pub runs: Vec<InnerRecord>,
}

impl Row {
    /// Successes on `split`, one per seed (a failed run counts 0).
    pub fn values(&self, split: &str) -> Vec<f64> {
        self.runs
            .iter()
            .map(|r| {
                if split == "validation" {
                    r.validation.as_ref().map_or(0.0, |v| v.success)
                } else {
                    r.tests
                        .iter()
                        .find(|t| t.split == split)
                        .map_or(0.0, |t| t.success)
                }
            })
            .collect()
    }

    /// Mean over seeds.
    pub fn mean(&self, split: &str) -> f64 {
        let v = self.values(split);
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }

    /// Sample standard deviation over seeds (0 for one seed).
    pub fn std(&self, split: &str) -> f64 {
        let v = self.values(split);
        if v.len() < 2 {
            return 0.0;
        }
        let m = self.mean(split);
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
    }
}

/// The final table.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Table {
    /// Rows in order: baselines, DERL, DERL-pop.
    pub rows: Vec<Row>,
    /// `grpo.max_steps` of every final run.
    pub max_steps: usize,
    /// Tasks per test split.
    pub test_tasks: usize,
}

/// Runs (or, after a resume, reuses) every final run; `run` executes jobs.
pub fn final_protocol(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    run: &dyn Fn(&[Job]) -> Vec<InnerRecord>,
) -> Result<Table> {
    let f = &cfg.final_;
    let max_steps = if f.max_steps > 0 {
        f.max_steps
    } else {
        2 * cfg.inner.grpo.max_steps
    };
    let seeds: Vec<u64> = (0..f.seeds as u64).map(|k| f.first_seed + k).collect();
    // (row name, formula text, reward, init policy)
    let mut rows: Vec<(String, String, Reward, Option<std::path::PathBuf>)> = Vec::new();
    for (name, text) in &state.baselines {
        let (r, _) = Reward::compile(name, text)?;
        // The table shows the formula, not the file's comments and `use`.
        let formula = text
            .lines()
            .map(|l| l.split("//").next().unwrap_or("").trim())
            .filter(|l| !l.is_empty() && !l.starts_with("use "))
            .collect::<Vec<_>>()
            .join(" ");
        rows.push((name.clone(), formula, r, None));
    }
    if let Some(best) = &state.best {
        let compiler = crate::meta::corpus::household_compiler();
        let (report, reward) = crate::meta::corpus::check_formula(&compiler, "DERL", &best.text);
        let Some(reward) = reward else {
            bail!(
                "the best formula no longer passes the checker: {}",
                best.text
            );
        };
        rows.push((
            "DERL".into(),
            report.formatted.clone(),
            reward.clone(),
            None,
        ));
        if f.pop {
            let policy = dir.join(state.pop_policy.as_deref().unwrap_or(&best.policy));
            let mut pop = reward;
            pop.name = "DERL-pop".into();
            rows.push(("DERL-pop".into(), report.formatted, pop, Some(policy)));
        }
    }
    let mut jobs = Vec::new();
    let mut slots = Vec::new();
    let mut records: Vec<Vec<Option<InnerRecord>>> = vec![vec![None; seeds.len()]; rows.len()];
    for (ri, (name, _, reward, init)) in rows.iter().enumerate() {
        for (si, &seed) in seeds.iter().enumerate() {
            let out = dir
                .join(files::FINAL)
                .join(name)
                .join(format!("seed-{seed}"));
            if let Some(rec) = exec::read_record(&out) {
                records[ri][si] = Some(rec);
                continue;
            }
            let mut icfg = cfg.inner.clone();
            icfg.seed = seed;
            icfg.grpo.max_steps = max_steps;
            icfg.eval.test_tasks = f.test_tasks;
            icfg.wall_time_limit_s = 0.0;
            jobs.push(Job {
                label: format!("{name} seed {seed}"),
                reward: reward.clone(),
                cfg: icfg,
                out,
                init: init.clone(),
                evaluate_tests: true,
            });
            slots.push((ri, si));
        }
    }
    for (rec, (ri, si)) in run(&jobs).into_iter().zip(slots) {
        records[ri][si] = Some(rec);
    }
    let rows = rows
        .into_iter()
        .zip(records)
        .map(|((name, formula, _, _), recs)| Row {
            name,
            formula,
            seeds: seeds.clone(),
            runs: recs
                .into_iter()
                .map(|r| r.unwrap_or_else(|| exec::record_of(Err(Box::new("not run")), 0.0)))
                .collect(),
        })
        .collect();
    Ok(Table {
        rows,
        max_steps,
        test_tasks: f.test_tasks,
    })
}

/// The markdown table: rows × L0/L1/L2 (and validation), mean ± std over seeds.
pub fn markdown_table(t: &Table) -> String {
    let mut s = String::from(
        "| reward | validation | L0 | L1 | L2 | failed runs |\n|---|---|---|---|---|---|\n",
    );
    for r in &t.rows {
        s.push_str(&format!("| {} |", r.name));
        for sp in SPLITS {
            s.push_str(&format!(
                " {:.1} ± {:.1} |",
                100.0 * r.mean(sp),
                100.0 * r.std(sp)
            ));
        }
        let failed = r.runs.iter().filter(|x| x.status != Status::Ok).count();
        s.push_str(&format!(" {failed} |\n"));
    }
    s
}

/// Writes `results.md` and `results.json`.
pub fn write(dir: &Path, cfg: &RunConfig, state: &RunState, t: &Table) -> Result<()> {
    let mut md = String::from("# DERL run results\n\n");
    md.push_str(&format!(
        "Success rate in % (mean ± std over {} seeds: {:?}); every row retrained from scratch \
         (DERL-pop: from the run's champion policy) for {} GRPO steps, evaluated on {} tasks per \
         test split. The best formula was chosen on the validation split only.\n\n",
        t.rows.first().map_or(0, |r| r.seeds.len()),
        t.rows.first().map(|r| r.seeds.clone()).unwrap_or_default(),
        t.max_steps,
        t.test_tasks
    ));
    md.push_str(&markdown_table(t));
    md.push_str("\n## Formulas\n\n");
    for r in &t.rows {
        md.push_str(&format!(
            "- **{}**: `{}`\n",
            r.name,
            r.formula.replace('\n', " ")
        ));
    }
    if let Some(b) = &state.best {
        md.push_str(&format!(
            "\nBest formula: outer iteration {}, candidate {}, validation {:.3} at the inner budget.\n",
            b.iteration, b.index, b.score
        ));
    }
    md.push_str(&format!(
        "\nSFT: {:.0}% of samples passed the checker before any GRPO step. Outer iterations: {}, {} candidates each, population = {}. Run seed {}. Wall time {:.1} s over {} attempt(s).\n",
        100.0 * state.sft.acceptance,
        state.iterations_done,
        cfg.outer.candidates,
        cfg.outer.population,
        cfg.seed,
        state.elapsed_s,
        state.attempts
    ));
    fsx::write_atomic(&dir.join(files::RESULTS_MD), md.as_bytes())?;
    let rows: Vec<serde_json::Value> = t
        .rows
        .iter()
        .map(|r| {
            let mut splits = serde_json::Map::new();
            for sp in SPLITS {
                splits.insert(
                    sp.into(),
                    serde_json::json!({"mean": r.mean(sp), "std": r.std(sp), "values": r.values(sp)}),
                );
            }
            serde_json::json!({"name": r.name, "formula": r.formula, "seeds": r.seeds,
                "splits": splits, "runs": r.runs})
        })
        .collect();
    fsx::write_json(
        &dir.join(files::RESULTS_JSON),
        &serde_json::json!({
            "rows": rows,
            "max_steps": t.max_steps,
            "test_tasks": t.test_tasks,
            "best": state.best,
            "sft": state.sft,
            "iterations": state.history.iter().map(|h| serde_json::json!({
                "iteration": h.iteration, "best": h.best, "mean": h.mean})).collect::<Vec<_>>(),
            "seed": cfg.seed,
            "elapsed_s": state.elapsed_s,
            "attempts": state.attempts,
        }),
    )
}
