//! The final protocol and its table: the chosen formula (chosen on
//! validation only) and the baselines retrained under one protocol — the
//! longer budget, the same seeds, the same evaluation tasks — and evaluated
//! on a held-out slice of validation (tasks the search never selected on)
//! and on L0, L1, L2.
//!
//! Rows: each baseline (from scratch), the `GiGPO` row (`final.gigpo`
//! trained from scratch with GiGPO's advantages), then the search's row under the
//! condition its formula was chosen in: `DERL` (a search where every
//! candidate trained from the initial policy: retrained from scratch) or
//! `DERL-pop` (a population search: continued from the champion policy).
//! Every row says how it came to be ([`Row::condition`]).

use std::path::Path;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::config::{Measure, RunConfig, Score};
use super::exec::{self, InnerRecord, Job, Status};
use super::pick::Pick;
use super::race::Kind;
use super::{RunState, files, fsx};
use crate::gigpo::{AdvEstimator, AlgorithmConfig};
use crate::reward::Reward;

/// The test splits of a table written before tables named theirs.
const LEGACY_TESTS: [&str; 3] = ["L0", "L1", "L2"];

/// One row: a reward under the protocol, over seeds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// `outcome`, `avg`, `DERL`, `DERL-pop`.
    pub name: String,
    /// The reward formula.
    pub formula: String,
    /// How the formula was chosen and how the row trains it.
    pub condition: String,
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
    /// Rows in order: baselines, GiGPO, DERL or DERL-pop.
    pub rows: Vec<Row>,
    /// `grpo.max_steps` of every final run.
    pub max_steps: usize,
    /// Tasks per test split.
    pub test_tasks: usize,
    /// The environment's test splits, report order (the table's columns).
    #[serde(default)]
    pub test_splits: Vec<String>,
}

impl Table {
    /// The test splits, report order.
    pub fn tests(&self) -> Vec<&str> {
        if self.test_splits.is_empty() {
            LEGACY_TESTS.to_vec()
        } else {
            self.test_splits.iter().map(String::as_str).collect()
        }
    }
}

/// One row to train.
struct RowPlan {
    name: String,
    formula: String,
    condition: String,
    reward: Reward,
    /// The policy it starts from (`None`: from scratch).
    init: Option<std::path::PathBuf>,
    /// The inner config's advantage estimator, unless the row sets its own.
    algorithm: Option<AlgorithmConfig>,
}

/// The name of the row that trains `final.gigpo` with GiGPO's advantages.
pub const GIGPO_ROW: &str = "GiGPO";

/// A baseline file's formula without its comments and `use` lines.
fn formula_of(text: &str) -> String {
    text.lines()
        .map(|l| l.split("//").next().unwrap_or("").trim())
        .filter(|l| !l.is_empty() && !l.starts_with("use "))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs (or, after a resume, reuses) every final run; `run` executes jobs.
pub fn final_protocol(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    pick: Option<&Pick>,
    run: &dyn Fn(&[Job]) -> Result<Vec<InnerRecord>>,
) -> Result<Table> {
    let f = &cfg.final_;
    let max_steps = cfg.final_max_steps();
    let seeds = cfg.final_seeds();
    let mut rows: Vec<RowPlan> = Vec::new();
    let env = crate::env::info(&cfg.inner.env.name).map_err(anyhow::Error::msg)?;
    let domain = env.domain;
    for (name, text) in &state.baselines {
        let (reward, _) = Reward::compile(domain, name, text)?;
        rows.push(RowPlan {
            name: name.clone(),
            formula: formula_of(text),
            condition: "hand-written baseline; trained from scratch".into(),
            reward,
            init: None,
            algorithm: None,
        });
    }
    if let Some(text) = &state.gigpo {
        let (reward, _) = Reward::compile(domain, GIGPO_ROW, text)?;
        let algorithm = AlgorithmConfig {
            adv_estimator: AdvEstimator::Gigpo,
            ..cfg.inner.algorithm.clone()
        };
        let g = &algorithm.gigpo;
        rows.push(RowPlan {
            name: GIGPO_ROW.into(),
            formula: formula_of(text),
            condition: format!(
                "hand-written baseline trained from scratch with GiGPO's advantages \
                 (adv_estimator = \"gigpo\", gamma = {}, step_advantage_w = {}, mode = \"{}\")",
                algorithm.gamma,
                g.step_advantage_w,
                g.mode.name()
            ),
            reward,
            init: None,
            algorithm: Some(algorithm),
        });
    }
    if let Some(p) = pick {
        let mut reward = super::search::entry_reward(domain, p.kind, &p.formula, &p.text)?;
        reward.name = p.search.clone();
        let how = pick_words(cfg, p);
        // A reference reads as the baseline rows do; a proposal as sampled.
        let formula = match p.kind {
            Kind::Reference => formula_of(&p.text),
            Kind::Proposal => p.formula.clone(),
        };
        let (condition, init) = match (&p.champion, cfg.outer.population) {
            (Some(champion), true) => (
                format!("{how}; continued from the champion policy {champion}"),
                Some(dir.join(champion)),
            ),
            (None, true) => bail!("a population search without a champion policy"),
            _ => (
                format!("{how}; retrained from scratch, the condition it was chosen under"),
                None,
            ),
        };
        rows.push(RowPlan {
            name: p.search.clone(),
            formula,
            condition,
            reward,
            init,
            algorithm: None,
        });
    }
    let mut jobs = Vec::new();
    let mut slots = Vec::new();
    let mut records: Vec<Vec<Option<InnerRecord>>> = vec![vec![None; seeds.len()]; rows.len()];
    for (ri, row) in rows.iter().enumerate() {
        for (si, &seed) in seeds.iter().enumerate() {
            let out = dir
                .join(files::FINAL)
                .join(&row.name)
                .join(format!("seed-{seed}"));
            if let Some(rec) = exec::read_record(&out) {
                records[ri][si] = Some(rec);
                continue;
            }
            let mut icfg = cfg.inner.clone();
            icfg.seed = seed;
            icfg.grpo.max_steps = max_steps;
            icfg.eval.test_tasks = f.test_tasks;
            // Validation tasks the search never scored a candidate on.
            icfg.eval.validation_first = held_out_validation(cfg);
            icfg.wall_time_limit_s = 0.0;
            if let Some(a) = &row.algorithm {
                icfg.algorithm = a.clone();
            }
            jobs.push(Job {
                label: format!("{} seed {seed}", row.name),
                reward: row.reward.clone(),
                cfg: icfg,
                out,
                init: row.init.clone(),
                evaluate_tests: true,
                score: Score::Final,
                measure: Measure::Success,
                cache: Some(dir.join(super::files::CACHE)),
            });
            slots.push((ri, si));
        }
    }
    for (rec, (ri, si)) in run(&jobs)?.into_iter().zip(slots) {
        records[ri][si] = Some(rec);
    }
    let rows = rows
        .into_iter()
        .zip(records)
        .map(|(plan, recs)| Row {
            name: plan.name,
            formula: plan.formula,
            condition: plan.condition,
            seeds: seeds.clone(),
            runs: recs
                .into_iter()
                .map(|r| r.unwrap_or_else(|| exec::failed_record("not run")))
                .collect(),
        })
        .collect();
    Ok(Table {
        rows,
        max_steps,
        test_tasks: f.test_tasks,
        test_splits: env
            .test_splits
            .iter()
            .map(|s| s.name().to_string())
            .collect(),
    })
}

/// First task of the final protocol's validation slice: right after the
/// tasks the search (and the selection stage) scored candidates on.
pub fn held_out_validation(cfg: &RunConfig) -> u64 {
    let e = &cfg.inner.eval;
    e.validation_first + e.validation_tasks as u64
}

/// How the race chose the row's formula, in words.
pub fn pick_words(cfg: &RunConfig, p: &Pick) -> String {
    let search = if cfg.outer.population {
        format!(
            "chosen by a population race (each round's entries start from the previous round's winner's policy; the last round's from {})",
            p.start.describe()
        )
    } else {
        "chosen by a race in which every entry trained from the same initial policy on common seeds"
            .into()
    };
    let score = match cfg.outer.score {
        Score::Auc => "area under the validation curve",
        Score::Final => "final validation success",
    };
    let what = match p.kind {
        Kind::Reference => "a reference",
        Kind::Proposal => "a proposal",
    };
    format!(
        "{search}, by {score} over {} seeds ({what}: {})",
        p.blocks, p.verdict
    )
}

/// One finalist of the race, retrained under the final protocol.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CalibrationPoint {
    /// Its entry in the last race.
    pub entry: usize,
    /// Its formula (a reference: its name).
    pub label: String,
    /// Reference or proposal.
    pub kind: Kind,
    /// The race's estimate: its mean over every block.
    pub race_mean: f64,
    /// Blocks behind the estimate.
    pub blocks: usize,
    /// Mean held-out validation success over the final seeds.
    pub validation: f64,
    /// The table row its runs were taken from, if it is one.
    pub row: Option<String>,
    /// Its final-protocol runs (validation only) when it is no row.
    pub runs: Vec<InnerRecord>,
}

/// How well the race's estimate predicts held-out validation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Calibration {
    /// The finalists, best race mean first.
    pub points: Vec<CalibrationPoint>,
    /// Spearman's rank correlation of race mean and held-out validation
    /// (`None` under 3 points or without variation).
    pub spearman: Option<f64>,
}

/// Spearman's rank correlation (average ranks on ties).
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for &k in &idx[i..=j] {
                r[k] = (i + j) as f64 / 2.0 + 1.0;
            }
            i = j + 1;
        }
        r
    }
    if x.len() != y.len() || x.len() < 3 {
        return None;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let n = x.len() as f64;
    let mean = (n + 1.0) / 2.0;
    let cov: f64 = rx
        .iter()
        .zip(&ry)
        .map(|(a, b)| (a - mean) * (b - mean))
        .sum();
    let vx: f64 = rx.iter().map(|a| (a - mean) * (a - mean)).sum();
    let vy: f64 = ry.iter().map(|b| (b - mean) * (b - mean)).sum();
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// Retrains the race's best `race.calibrate` finalists under the final
/// protocol (validation only; rows of the table that are the same reward
/// under the same condition are reused) and correlates their held-out
/// validation with the race's estimate.
pub fn calibration(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    pick: &Pick,
    table: &Table,
    run: &dyn Fn(&[Job]) -> Result<Vec<InnerRecord>>,
) -> Result<Calibration> {
    let Some(race) = state.races.last() else {
        return Ok(Calibration {
            points: Vec::new(),
            spearman: None,
        });
    };
    let domain = cfg.domain()?;
    let seeds = cfg.final_seeds();
    let init = match &pick.start {
        super::search::Start::Initial => None,
        super::search::Start::Policy(p) => Some(dir.join(p)),
    };
    let mut points = Vec::new();
    let mut jobs = Vec::new();
    let mut slots = Vec::new();
    for e in race.finalists().into_iter().take(cfg.race.calibrate) {
        let entry = &race.entries[e];
        // From scratch (DERL), a row of the same reward is the same run.
        let row = init.is_none().then(|| {
            table.rows.iter().find(|r| {
                (e == pick.entry && r.name == pick.search)
                    || (entry.kind == Kind::Reference
                        && r.name == entry.label
                        && state
                            .baselines
                            .iter()
                            .any(|(n, t)| n == &entry.label && t == &entry.text))
            })
        });
        let mut point = CalibrationPoint {
            entry: e,
            label: entry.label.clone(),
            kind: entry.kind,
            race_mean: entry.mean(),
            blocks: entry.scores.len(),
            validation: 0.0,
            row: None,
            runs: Vec::new(),
        };
        if let Some(r) = row.flatten() {
            point.row = Some(r.name.clone());
            point.validation = r.mean("validation");
        } else {
            let reward =
                super::search::entry_reward(domain, entry.kind, &entry.label, &entry.text)?;
            for (si, &seed) in seeds.iter().enumerate() {
                let out = dir
                    .join(files::FINAL)
                    .join("calibration")
                    .join(format!("e{e:03}"))
                    .join(format!("seed-{seed}"));
                point.runs.push(exec::failed_record("not run"));
                if let Some(rec) = exec::read_record(&out) {
                    point.runs[si] = rec;
                    continue;
                }
                let mut icfg = cfg.inner.clone();
                icfg.seed = seed;
                icfg.grpo.max_steps = cfg.final_max_steps();
                icfg.eval.validation_first = held_out_validation(cfg);
                icfg.wall_time_limit_s = 0.0;
                jobs.push(Job {
                    label: format!("calibration e{e} seed {seed}"),
                    reward: reward.clone(),
                    cfg: icfg,
                    out,
                    init: init.clone(),
                    evaluate_tests: false,
                    score: Score::Final,
                    measure: Measure::Success,
                    cache: Some(dir.join(files::CACHE)),
                });
                slots.push((points.len(), si));
            }
        }
        points.push(point);
    }
    for (rec, (pi, si)) in run(&jobs)?.into_iter().zip(slots) {
        points[pi].runs[si] = rec;
    }
    for p in points.iter_mut().filter(|p| p.row.is_none()) {
        let v: Vec<f64> = p
            .runs
            .iter()
            .map(|r| r.validation.as_ref().map_or(0.0, |v| v.success))
            .collect();
        p.validation = v.iter().sum::<f64>() / v.len().max(1) as f64;
    }
    let x: Vec<f64> = points.iter().map(|p| p.race_mean).collect();
    let y: Vec<f64> = points.iter().map(|p| p.validation).collect();
    Ok(Calibration {
        spearman: spearman(&x, &y),
        points,
    })
}

/// The markdown table: rows × validation and the test splits, mean ± std over seeds.
pub fn markdown_table(t: &Table) -> String {
    let mut cols = vec!["validation"];
    cols.extend(t.tests());
    let mut s = format!(
        "| reward | {} | failed runs |\n|---|{}---|\n",
        cols.join(" | "),
        "---|".repeat(cols.len())
    );
    for r in &t.rows {
        s.push_str(&format!("| {} |", r.name));
        for sp in &cols {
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
pub fn write(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    pick: Option<&Pick>,
    t: &Table,
    calibration: Option<&Calibration>,
    failures: &super::failures::Tally,
) -> Result<()> {
    let search = super::search::summary(&state.history);
    let mut md = String::from("# DERL run results\n\n");
    md.push_str(&format!(
        "Success rate in % (mean ± std over {} seeds: {:?}); {} GRPO steps per run, evaluated on \
         {} tasks per test split and on validation tasks {}.. (held out: the search scored \
         candidates on tasks {}..{}). The formula was chosen on validation only; each row says \
         under which condition.\n\n",
        t.rows.first().map_or(0, |r| r.seeds.len()),
        t.rows.first().map(|r| r.seeds.clone()).unwrap_or_default(),
        t.max_steps,
        t.test_tasks,
        held_out_validation(cfg),
        cfg.inner.eval.validation_first,
        held_out_validation(cfg),
    ));
    md.push_str(&markdown_table(t));
    if let Some(d) = failures.describe() {
        md.push_str(&format!(
            "\n**Failed inner runs:** {d}. A failed run scores 0 in the search and counts 0 in \
             this table; `events.jsonl` and each run's `result.json` have the details.\n"
        ));
    }
    md.push_str("\n## Rows\n\n");
    for r in &t.rows {
        md.push_str(&format!(
            "- **{}**: `{}` — {}.\n",
            r.name,
            r.formula.replace('\n', " "),
            r.condition
        ));
    }
    if let Some(p) = pick {
        md.push_str(&race_markdown(cfg, state, p, calibration));
    }
    md.push_str(&search_markdown(cfg, state, &search));
    fsx::write_atomic(&dir.join(files::RESULTS_MD), md.as_bytes())?;
    let rows: Vec<serde_json::Value> = t
        .rows
        .iter()
        .map(|r| {
            let mut splits = serde_json::Map::new();
            for sp in std::iter::once("validation").chain(t.tests()) {
                splits.insert(
                    sp.into(),
                    serde_json::json!({"mean": r.mean(sp), "std": r.std(sp), "values": r.values(sp)}),
                );
            }
            serde_json::json!({"name": r.name, "formula": r.formula, "condition": r.condition,
                "seeds": r.seeds, "splits": splits, "runs": r.runs})
        })
        .collect();
    fsx::write_json(
        &dir.join(files::RESULTS_JSON),
        &serde_json::json!({
            "rows": rows,
            "max_steps": t.max_steps,
            "test_tasks": t.test_tasks,
            "validation_first": held_out_validation(cfg),
            "search": if cfg.outer.population { "DERL-pop" } else { "DERL" },
            "score": cfg.outer.score,
            "pick": pick,
            "calibration": calibration,
            "best": state.best,
            "references": state.references,
            "sft": state.sft,
            "summary": search,
            "iterations": state.history.iter().map(|h| serde_json::json!({
                "iteration": h.iteration, "best": h.best, "mean": h.mean,
                "group_mean": h.group_mean, "start": h.start,
                "candidates": h.candidates.len(), "diversity": h.diversity,
                "duplicate_share": h.diversity.duplicates as f64 / h.candidates.len().max(1) as f64,
            })).collect::<Vec<_>>(),
            "seed": cfg.seed,
            "elapsed_s": state.elapsed_s,
            "attempts": state.attempts,
            "failures": failures,
        }),
    )
}

fn scores(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.3}"))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// The race as markdown: the verdict, the finalists' per-seed scores,
/// and the calibration.
fn race_markdown(
    cfg: &RunConfig,
    state: &RunState,
    p: &Pick,
    calibration: Option<&Calibration>,
) -> String {
    let mut md = format!(
        "\n## Race ({})\n\n**{}** `{}` ({}): {}.\n\n",
        p.search,
        match p.kind {
            Kind::Reference => "The pick is a reference:",
            Kind::Proposal => "The pick is a proposal:",
        },
        p.formula.replace('\n', " "),
        if p.search == "DERL" {
            format!("{} rounds", p.rounds)
        } else {
            format!("round {}", state.iterations_done)
        },
        p.verdict
    );
    if let Some(race) = state.races.last() {
        let eliminated = race
            .entries
            .iter()
            .filter(|e| matches!(e.status, super::race::Status::Eliminated(_)))
            .count();
        md.push_str(&format!(
            "{} entries ({} references), {} eliminated by a paired test, {} finalists scored on all {} seeds (`race.json` has every score and test).\n\n",
            race.entries.len(),
            race.entries.iter().filter(|e| e.kind == Kind::Reference).count(),
            eliminated,
            race.finalists().len(),
            race.config.max_blocks()
        ));
        let held: Vec<String> = (0..race.config.max_blocks())
            .filter_map(|b| {
                super::search::block_families(cfg, b).map(|f| format!("{} {}", b + 1, f.held_out))
            })
            .collect();
        if !held.is_empty() {
            // What each per-seed score below was measured on (leave one family out).
            md.push_str(&format!(
                "Each seed trains on the seen families but one and is scored by its validation {} on that one: {}.\n\n",
                cfg.outer.measure.name(),
                held.join(", ")
            ));
        }
        md.push_str("| | entry | kind | per-seed scores | mean |\n|---|---|---|---|---|\n");
        for i in race.finalists().into_iter().take(8) {
            let e = &race.entries[i];
            let v: Vec<f64> = e.scores.values().copied().collect();
            md.push_str(&format!(
                "| {} | `{}` | {:?} | {} | {:.3} |\n",
                if i == p.entry { "**pick**" } else { "" },
                e.label.replace('\n', " ").replace('|', "\\|"),
                e.kind,
                scores(&v),
                e.mean()
            ));
        }
    }
    if let Some(c) = calibration.filter(|c| !c.points.is_empty()) {
        md.push_str(&format!(
            "\n**Calibration:** Spearman rank correlation between the race's estimate and held-out validation in the final protocol over the {} best finalists: {}.\n",
            c.points.len(),
            c.spearman.map_or("n/a (under 3 points or no variation)".into(), |r| format!("{r:.2}"))
        ));
    }
    md
}

/// The search per iteration: new scores, duplicates, diversity.
fn search_markdown(cfg: &RunConfig, state: &RunState, s: &super::search::SearchSummary) -> String {
    let mut md = format!(
        "\n## Search\n\n{} ({} iterations × {} candidates, score = {:?}, race stages {:?}, run seed {}): {} candidates, {} distinct formulas, {} trained; {:.0}% duplicates, {:.0}% with an operation on constants only, {:.0}% of accepted ones reading only the outcome.\n\n",
        if cfg.outer.population {
            "DERL-pop"
        } else {
            "DERL"
        },
        state.iterations_done,
        cfg.outer.candidates,
        cfg.outer.score,
        cfg.race.stages,
        cfg.seed,
        s.candidates,
        s.distinct,
        s.trained,
        100.0 * s.duplicate_share,
        100.0 * s.constant_op_share,
        100.0 * s.outcome_only_share,
    );
    if let Some(refs) = state.references.as_ref().filter(|r| !r.is_empty()) {
        let best = state.best.as_ref().map_or(0.0, |b| b.score);
        let parts: Vec<String> = refs
            .iter()
            .map(|r| format!("{} {:.3}", r.name, r.score))
            .collect();
        md.push_str(&format!(
            "The references' stage-1 scores (the same inner runs and seeds as every proposal's first stage): {}; the pick's mean over its seeds: {best:.3}.\n\n",
            parts.join(", ")
        ));
    }
    md.push_str("| iteration | best (new) | mean (new) | distinct | novel | duplicates | constant ops |\n|---|---|---|---|---|---|---|\n");
    for h in &state.history {
        let d = &h.diversity;
        md.push_str(&format!(
            "| {} | {:.3} | {:.3} | {} | {} | {} | {} |\n",
            h.iteration, h.best, h.mean, d.distinct, d.novel, d.duplicates, d.constant_ops
        ));
    }
    let c = &state.sft.corpus;
    md.push_str(&format!(
        "\nSFT corpus: {} sequences, {} distinct canonical forms, examples {:.1}% of the sequences; {:.0}% of samples passed the checker before any GRPO step. Wall time {:.1} s over {} attempt(s).\n",
        c.size,
        c.distinct,
        100.0 * c.example_share(),
        100.0 * state.sft.acceptance,
        state.elapsed_s,
        state.attempts
    ));
    md
}
