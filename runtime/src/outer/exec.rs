//! The local executor: inner runs in parallel on threads of this process,
//! bounded by the cores, each with a wall-time cap (an external trainer's run
//! is a child process watched by its thread).
//! A run that panics, produces a non-finite value, fails or runs out of time
//! becomes an [`Outcome`] with score 0 and a reason; it never ends the outer run.
//!
//! Each finished run's [`InnerRecord`] is written atomically into its own
//! directory (`result.json`) the moment it finishes, so a killed outer run
//! loses only the runs in flight: a resumed run finds and reuses the rest.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::config::{Measure, Score};
use crate::config::TrainConfig;
use crate::reward::Reward;
use crate::rollout::SplitScore;
use crate::train::{IterationMetrics, TrainError, TrainOptions, TrainResult};

/// `result.json` of one inner run directory.
pub const RESULT_FILE: &str = "result.json";

/// How an inner run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Trained and evaluated.
    Ok,
    /// A reward or the loss was not finite.
    NonFinite,
    /// Over the wall-time cap.
    TimedOut,
    /// Cancelled by the caller.
    Cancelled,
    /// The run panicked.
    Panicked,
    /// Any other error.
    Failed,
}

/// What is kept of one finished inner run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InnerRecord {
    /// How it ended.
    pub status: Status,
    /// The outer score (`outer.score` of the validation curve; 0 unless
    /// `status` is `ok`).
    pub score: f64,
    /// Validation success at every evaluation, `(step, success)`; the last
    /// point is the end of the run.
    #[serde(default)]
    pub curve: Vec<(usize, f64)>,
    /// Why it did not finish, if it did not.
    pub reason: Option<String>,
    /// Validation score details.
    pub validation: Option<SplitResult>,
    /// L0, L1, L2 when evaluated.
    pub tests: Vec<SplitResult>,
    /// The last training iteration's metrics (as `metrics.jsonl` writes them).
    pub last: Option<serde_json::Value>,
    /// Mean training reward over the run.
    pub mean_reward: Option<f64>,
    /// Wall seconds.
    pub seconds: f64,
}

impl InnerRecord {
    /// A record that scores 0 for `reason`: how every failed inner run ends,
    /// built-in or external.
    pub fn failed(status: Status, reason: String, seconds: f64) -> Self {
        Self {
            status,
            score: 0.0,
            curve: Vec::new(),
            reason: Some(reason),
            validation: None,
            tests: Vec::new(),
            last: None,
            mean_reward: None,
            seconds,
        }
    }
}

/// Success on one split (a serialisable copy of [`SplitScore`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SplitResult {
    /// `validation`, `L0`, `L1` or `L2`.
    pub split: String,
    /// Episodes played.
    pub episodes: usize,
    /// Share that reached the goal.
    pub success: f64,
    /// Mean fraction of the subgoal ladder climbed.
    pub progress: f64,
}

impl From<&SplitScore> for SplitResult {
    fn from(s: &SplitScore) -> Self {
        SplitResult {
            split: s.split.to_string(),
            episodes: s.episodes,
            success: s.success,
            progress: s.progress,
        }
    }
}

/// One inner run to do.
#[derive(Debug, Clone)]
pub struct Job {
    /// A label for logs and progress bars.
    pub label: String,
    /// The reward to train under.
    pub reward: Reward,
    /// The inner config (seed included).
    pub cfg: TrainConfig,
    /// Its run directory (policy, metrics, `result.json`).
    pub out: PathBuf,
    /// Start from this policy (DERL-pop).
    pub init: Option<PathBuf>,
    /// Evaluate L0, L1, L2 too.
    pub evaluate_tests: bool,
    /// How the record's score is read off the validation curve.
    pub score: Score,
    /// What the curve measures (the built-in trainer's runs).
    pub measure: Measure,
    /// The policy cache shared by the run's inner runs ([`TrainOptions::cache`]).
    pub cache: Option<PathBuf>,
}

/// The normalised area under a validation curve `(step, success)` (steps
/// increasing, the last the end of the run): each point's success holds
/// from the previous evaluation up to its step, so the result is in the
/// points' range and a run that is good early scores higher than one that
/// only gets there at the end.
pub fn auc(curve: &[(usize, f64)]) -> f64 {
    let Some(&(end, _)) = curve.last() else {
        return 0.0;
    };
    if end == 0 {
        return curve.last().map_or(0.0, |p| p.1);
    }
    let mut prev = 0;
    let mut area = 0.0;
    for &(step, v) in curve {
        area += v * step.saturating_sub(prev) as f64;
        prev = prev.max(step);
    }
    area / end as f64
}

/// A curve's score under `kind`.
pub fn score_of(curve: &[(usize, f64)], kind: Score) -> f64 {
    match kind {
        Score::Final => curve.last().map_or(0.0, |p| p.1),
        Score::Auc => auc(curve),
    }
}

/// Progress reported to the caller while jobs run.
#[derive(Debug)]
pub enum Event {
    /// Job `i` started.
    Started(usize),
    /// Job `i` finished.
    Finished(usize, InnerRecord),
    /// A remote executor joined its cluster (what it reported of it).
    Cluster(serde_json::Value),
}

impl Status {
    /// An outcome of the run itself (trained, non-finite, over its cap),
    /// which a resumed run keeps; the others (the run could not start,
    /// panicked or was cancelled) say nothing about its reward and are
    /// retried on resume, so a run fixed after a failure does not read the
    /// failure back.
    pub fn is_outcome(self) -> bool {
        matches!(self, Status::Ok | Status::NonFinite | Status::TimedOut)
    }
}

/// Reads a finished run's record (`None` if it never finished, or ended in
/// a failure that is retried: see [`Status::is_outcome`]).
pub fn read_record(dir: &Path) -> Option<InnerRecord> {
    let text = std::fs::read_to_string(dir.join(RESULT_FILE)).ok()?;
    let rec: InnerRecord = serde_json::from_str(&text).ok()?;
    rec.status.is_outcome().then_some(rec)
}

/// The record of a run that did not give a result (`reason`).
pub fn failed_record(reason: &'static str) -> InnerRecord {
    record_of(Err(Box::new(reason)), 0.0, Score::Final, Measure::Success)
}

/// Turns what `train` returned (or its panic) into a record scored by `kind`
/// on its validation curve of `measure`.
pub fn record_of(
    r: std::thread::Result<Result<TrainResult, TrainError>>,
    seconds: f64,
    kind: Score,
    measure: Measure,
) -> InnerRecord {
    let failed = |status, reason: String| InnerRecord::failed(status, reason, seconds);
    match r {
        Ok(Ok(t)) => {
            let n = t.metrics.len().max(1) as f64;
            let point = |m: &IterationMetrics| match measure {
                Measure::Success => m.validation_success,
                Measure::Progress => m.validation_progress,
            };
            let mut curve: Vec<(usize, f64)> = t
                .metrics
                .iter()
                .filter_map(|m| point(m).map(|v| (m.iteration, v)))
                .collect();
            let end = match measure {
                Measure::Success => t.summary.validation.success,
                Measure::Progress => t.summary.validation.progress,
            };
            curve.push((t.summary.iterations, end));
            let score = score_of(&curve, kind);
            if !score.is_finite() {
                return failed(Status::NonFinite, format!("validation score is {score}"));
            }
            InnerRecord {
                status: Status::Ok,
                score,
                curve,
                reason: None,
                validation: Some((&t.summary.validation).into()),
                tests: t.summary.tests.iter().map(SplitResult::from).collect(),
                last: t
                    .metrics
                    .last()
                    .and_then(|m: &IterationMetrics| serde_json::to_value(m).ok()),
                mean_reward: Some(t.metrics.iter().map(|m| m.reward_mean).sum::<f64>() / n),
                seconds,
            }
        }
        Ok(Err(e)) => {
            let status = match e {
                TrainError::NonFinite { .. } => Status::NonFinite,
                TrainError::TimedOut { .. } => Status::TimedOut,
                TrainError::Cancelled { .. } => Status::Cancelled,
                TrainError::Failed(_) => Status::Failed,
            };
            failed(status, format!("{e:#}"))
        }
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "panic".into());
            failed(Status::Panicked, format!("panicked: {msg}"))
        }
    }
}

/// The inner trainer: [`crate::train::train`] in production; tests inject
/// failures through it.
pub type Trainer =
    dyn Fn(&TrainConfig, &Reward, &TrainOptions) -> Result<TrainResult, TrainError> + Sync;

/// Runs `jobs` on `workers` threads; each gets `time_limit_s` (0 = none) from
/// its own start. Calls `on_event` on the calling thread as jobs start and
/// finish. Returns the records in job order.
pub fn run_jobs(
    jobs: &[Job],
    workers: usize,
    time_limit_s: f64,
    cancel: Option<Arc<AtomicBool>>,
    trainer: &Trainer,
    mut on_event: impl FnMut(Event),
) -> Vec<InnerRecord> {
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<Event>();
    let mut out: Vec<Option<InnerRecord>> = vec![None; jobs.len()];
    std::thread::scope(|scope| {
        for _ in 0..workers.clamp(1, jobs.len().max(1)) {
            let tx = tx.clone();
            let next = &next;
            let cancel = cancel.clone();
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = jobs.get(i) else { break };
                    let _ = tx.send(Event::Started(i));
                    if !job.cfg.command.is_empty() {
                        // An external trainer: a child process, same caps.
                        let rec = super::external::run(job, time_limit_s, cancel.as_ref());
                        let _ = super::fsx::write_json(&job.out.join(RESULT_FILE), &rec);
                        let _ = tx.send(Event::Finished(i, rec));
                        continue;
                    }
                    let start = Instant::now();
                    let opts = TrainOptions {
                        out: Some(job.out.clone()),
                        init: job.init.clone(),
                        progress: false,
                        deadline: (time_limit_s > 0.0)
                            .then(|| start + Duration::from_secs_f64(time_limit_s)),
                        cancel: cancel.clone(),
                        evaluate_tests: job.evaluate_tests,
                        cache: job.cache.clone(),
                    };
                    let r =
                        catch_unwind(AssertUnwindSafe(|| trainer(&job.cfg, &job.reward, &opts)));
                    let rec = record_of(r, start.elapsed().as_secs_f64(), job.score, job.measure);
                    // Persist before reporting: a finished run survives a kill.
                    let _ = super::fsx::write_json(&job.out.join(RESULT_FILE), &rec);
                    let _ = tx.send(Event::Finished(i, rec));
                }
            });
        }
        drop(tx);
        for ev in rx {
            if let Event::Finished(i, rec) = &ev {
                out[*i] = Some(rec.clone());
            }
            on_event(ev);
        }
    });
    out.into_iter()
        .map(|r| r.unwrap_or_else(|| failed_record("worker thread died")))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reward::FnScorer;

    /// Panics, non-finite values and time-outs score 0 and the other jobs finish.
    #[test]
    fn failures_score_zero_and_do_not_stop_the_others() {
        let dir = std::env::temp_dir().join(format!("derl-exec-{}", std::process::id()));
        let reward = Reward::new(
            "const",
            Arc::new(FnScorer::new(&["success"], &[], |_, _| 0.0)),
        );
        let jobs: Vec<Job> = (0..4)
            .map(|i| Job {
                label: format!("j{i}"),
                reward: reward.clone(),
                cfg: TrainConfig {
                    seed: i,
                    ..TrainConfig::default()
                },
                out: dir.join(format!("j{i}")),
                init: None,
                evaluate_tests: false,
                score: Score::Auc,
                measure: Measure::Success,
                cache: None,
            })
            .collect();
        let trainer = |cfg: &TrainConfig, _: &Reward, _: &TrainOptions| match cfg.seed {
            0 => panic!("boom"),
            1 => Err(TrainError::NonFinite {
                iteration: 3,
                what: "NaN".into(),
            }),
            2 => Err(TrainError::TimedOut {
                iteration: 1,
                limit_s: 1.0,
            }),
            _ => Err(TrainError::Failed(anyhow::anyhow!("io"))),
        };
        let mut finished = 0;
        let recs = run_jobs(&jobs, 2, 0.0, None, &trainer, |e| {
            if matches!(e, Event::Finished(..)) {
                finished += 1;
            }
        });
        assert_eq!(finished, 4);
        let st: Vec<Status> = recs.iter().map(|r| r.status).collect();
        assert_eq!(
            st,
            [
                Status::Panicked,
                Status::NonFinite,
                Status::TimedOut,
                Status::Failed
            ]
        );
        assert!(recs.iter().all(|r| r.score == 0.0));
        assert!(recs[0].reason.as_deref().unwrap().contains("boom"));
        assert_eq!(
            read_record(&dir.join("j2")).unwrap().status,
            Status::TimedOut
        );
        // A failure that is not the run's outcome is retried on resume.
        assert!(dir.join("j3").join(RESULT_FILE).exists());
        assert!(read_record(&dir.join("j3")).is_none());
        assert!(read_record(&dir.join("j0")).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// `outer.measure`: the record's curve and score are validation success
    /// or validation progress, point for point from the same run.
    #[test]
    fn the_curve_measures_success_or_progress() {
        let env = crate::env::info(&TrainConfig::default().env.name).unwrap();
        let (domain, outcome) = (env.domain, env.primitives[0]);
        let text = format!("use {domain};\nreward {outcome};\n");
        let reward = Reward::compile(domain, "outcome", &text).unwrap().0;
        let mut cfg = TrainConfig::default();
        cfg.grpo.max_steps = 4;
        cfg.eval.every = 2;
        cfg.eval.validation_tasks = 16;
        let run = || Ok(crate::train::train(&cfg, &reward, &TrainOptions::default()));
        let t = crate::train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
        let success = record_of(run(), 0.0, Score::Auc, Measure::Success);
        let progress = record_of(run(), 0.0, Score::Auc, Measure::Progress);
        let steps = |r: &InnerRecord| r.curve.iter().map(|p| p.0).collect::<Vec<_>>();
        assert_eq!(steps(&success), [2, 4]);
        assert_eq!(steps(&progress), [2, 4]);
        assert_eq!(success.curve[1].1, t.summary.validation.success);
        assert_eq!(progress.curve[1].1, t.summary.validation.progress);
        assert_eq!(
            progress.curve[0].1,
            t.metrics[1].validation_progress.unwrap()
        );
        // An untrained policy reaches milestones long before it solves tasks.
        assert!(progress.score > success.score, "{progress:?} {success:?}");
        assert_eq!(progress.score, auc(&progress.curve));
    }

    #[test]
    fn auc_is_the_normalised_area_of_the_step_curve() {
        // Evaluations at 5, 10 and the end (12): 0.2 over 5 steps, 0.6 over
        // 5, 1.0 over 2 -> (1 + 3 + 2) / 12.
        let c = [(5, 0.2), (10, 0.6), (12, 1.0)];
        assert!((auc(&c) - 0.5).abs() < 1e-12);
        assert_eq!(score_of(&c, Score::Final), 1.0);
        // Same final score, learnt earlier: a higher AUC.
        let early = [(5, 1.0), (10, 1.0), (12, 1.0)];
        assert!(auc(&early) > auc(&c));
        assert_eq!(auc(&early), 1.0);
        // One point: the AUC is that point; none: 0.
        assert_eq!(auc(&[(30, 0.7)]), 0.7);
        assert_eq!(auc(&[]), 0.0);
    }
}
