//! The built-in inner run as a command, `derl inner-run --spec FILE`: what a
//! remote executor runs for a candidate when no external trainer is set. The
//! spec ([`Spec`]) carries everything the in-process run gets — the inner
//! config, the formula's text, the start policy, the evaluation and scoring
//! — and the command writes the same `result.json` the local executor does,
//! so a run scores the same wherever it executes.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::config::{Measure, Score};
use super::exec::{self, InnerRecord, Job, RESULT_FILE, Status};
use super::external::time_limit;
use super::task::{Outcome, Task};
use crate::config::TrainConfig;
use crate::reward::Reward;
use crate::train::TrainOptions;

/// The spec file in the output directory.
pub const SPEC_FILE: &str = "inner-run.json";
/// The time the command gets beyond the run's own cap to write its record.
const MARGIN_S: f64 = 30.0;

/// One built-in inner run, as `derl inner-run` reads it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spec {
    /// The inner config (seed included).
    pub cfg: TrainConfig,
    /// The reward's name (diagnostics).
    pub name: String,
    /// The reward's source text.
    pub formula: String,
    /// Start from this policy.
    pub init: Option<PathBuf>,
    /// Evaluate the test splits too.
    pub evaluate_tests: bool,
    /// How the record is scored.
    pub score: Score,
    /// What its validation curve measures.
    #[serde(default)]
    pub measure: Measure,
    /// Wall-time cap in seconds from the command's start (0 = none).
    pub time_limit_s: f64,
    /// The policy cache shared by the run's inner runs.
    #[serde(default)]
    pub cache: Option<PathBuf>,
}

/// `job` as a task running `derl` (the binary at `exe`) on its spec.
pub fn task(job: &Job, exe: &Path, limit_s: f64) -> Result<Task, String> {
    let formula = job.reward.source.clone().ok_or_else(|| {
        format!(
            "reward `{}` has no source text to send to a remote executor",
            job.reward.name
        )
    })?;
    let out = std::path::absolute(&job.out).map_err(|e| e.to_string())?;
    let limit = time_limit(job, limit_s);
    let spec = Spec {
        cfg: job.cfg.clone(),
        name: job.reward.name.clone(),
        formula,
        init: job
            .init
            .as_ref()
            .map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone())),
        evaluate_tests: job.evaluate_tests,
        score: job.score,
        measure: job.measure,
        time_limit_s: limit,
        cache: job
            .cache
            .as_ref()
            .map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone())),
    };
    let spec_text = serde_json::to_string_pretty(&spec).map_err(|e| e.to_string())?;
    Ok(Task {
        argv: vec![
            exe.display().to_string(),
            "inner-run".into(),
            "--spec".into(),
            out.join(SPEC_FILE).display().to_string(),
        ],
        env: Default::default(),
        cwd: out.clone(),
        out,
        files: [(SPEC_FILE.to_string(), spec_text)].into(),
        result: RESULT_FILE.into(),
        // A backstop: the run stops itself at its own cap.
        timeout_s: if limit > 0.0 { limit + MARGIN_S } else { 0.0 },
    })
}

/// The record of a `derl inner-run` that ended with `outcome`.
pub fn record(outcome: &Outcome, job: &Job, limit_s: f64) -> InnerRecord {
    let secs = outcome.seconds;
    if let Some(text) = &outcome.result
        && let Ok(rec) = serde_json::from_str::<InnerRecord>(text)
    {
        return rec;
    }
    let why = outcome
        .failure(time_limit(job, limit_s) + MARGIN_S)
        .unwrap_or_else(|| {
            outcome.with_tail(format!("`derl inner-run` left no readable {RESULT_FILE}"))
        });
    let status = if outcome.timed_out {
        Status::TimedOut
    } else {
        Status::Failed
    };
    InnerRecord::failed(status, why, secs)
}

/// `derl inner-run --spec FILE`: runs the spec's inner run in the spec's
/// directory and writes its record there. Any failure of the run itself is
/// in the record (exit 0); only an unreadable spec is an error.
pub fn main(spec_path: &Path) -> Result<()> {
    // As in `derl run`: one libtorch thread per inner run, the same
    // arithmetic as the local executor's runs.
    tch::set_num_threads(1);
    let text = std::fs::read_to_string(spec_path)
        .with_context(|| format!("reading {}", spec_path.display()))?;
    let spec: Spec = serde_json::from_str(&text)
        .with_context(|| format!("{}: not an inner-run spec", spec_path.display()))?;
    let out = spec_path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let start = Instant::now();
    let opts = TrainOptions {
        out: Some(out.clone()),
        init: spec.init.clone(),
        progress: false,
        deadline: (spec.time_limit_s > 0.0)
            .then(|| start + Duration::from_secs_f64(spec.time_limit_s)),
        cancel: None,
        evaluate_tests: spec.evaluate_tests,
        cache: spec.cache.clone(),
    };
    let r = catch_unwind(AssertUnwindSafe(|| {
        let domain = crate::env::info(&spec.cfg.env.name)
            .map_err(anyhow::Error::msg)?
            .domain;
        let (reward, _) = Reward::compile(domain, &spec.name, &spec.formula)?;
        crate::train::train(&spec.cfg, &reward, &opts)
    }));
    let rec = exec::record_of(r, start.elapsed().as_secs_f64(), spec.score, spec.measure);
    super::fsx::write_json(&out.join(RESULT_FILE), &rec)
}
