//! One inner run: GRPO training of a policy under one reward in one
//! environment, then evaluation. [`train`] is what `derl train` calls and what
//! the bi-level loop calls once per candidate formula (possibly from several
//! threads at once: nothing here touches process-global state except
//! libtorch's thread count). It picks the environment named by `env.name` and
//! runs [`train_in`], which is written once for every environment and policy.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::{self, TrainConfig};
use crate::env::{self, Environment, Split};
use crate::gigpo::{self, AdvEstimator};
use crate::grpo::{self, Learner, UpdateError};
use crate::policy::Policy;
use crate::reward::Reward;
use crate::rollout::{self, Sampling, SplitScore};
use crate::seed::stream_seed;

/// How a caller drives one run (things that are not part of the config).
#[derive(Debug, Clone, Default)]
pub struct TrainOptions {
    /// Run directory to write (config, metrics, checkpoint, summary); `None`
    /// keeps everything in memory.
    pub out: Option<PathBuf>,
    /// Start from this policy (a directory written by [`crate::policy::Trainable::save`] or a
    /// run directory) instead of a fresh one; it is also the KL reference.
    pub init: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Stop with [`TrainError::TimedOut`] at this instant (in addition to the
    /// config's `wall_time_limit_s`).
    pub deadline: Option<Instant>,
    /// Stop with [`TrainError::Cancelled`] once this becomes true.
    pub cancel: Option<Arc<AtomicBool>>,
    /// Evaluate the environment's test splits at the end (validation is always
    /// evaluated).
    pub evaluate_tests: bool,
    /// Where the policy keeps what it builds once for many runs (say, a
    /// pre-trained base model); `None`: `OUT/cache`, or a directory under the
    /// system's temporary directory when there is no `out`.
    pub cache: Option<PathBuf>,
}

impl TrainOptions {
    /// The policy cache this run uses (see [`TrainOptions::cache`]).
    pub fn cache_dir(&self) -> PathBuf {
        match (&self.cache, &self.out) {
            (Some(c), _) => c.clone(),
            (None, Some(out)) => out.join("cache"),
            (None, None) => std::env::temp_dir().join("derl-cache"),
        }
    }
}

/// Why a run ended without a result.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A reward or the loss was NaN or infinite.
    #[error("iteration {iteration}: {what}")]
    NonFinite {
        /// 1-based training iteration.
        iteration: usize,
        /// What was not finite.
        what: String,
    },
    /// The wall-time cap was reached.
    #[error("iteration {iteration}: wall-time limit of {limit_s:.1} s reached")]
    TimedOut {
        /// Iteration in progress.
        iteration: usize,
        /// The cap.
        limit_s: f64,
    },
    /// The caller cancelled the run.
    #[error("iteration {iteration}: cancelled")]
    Cancelled {
        /// Iteration in progress.
        iteration: usize,
    },
    /// Anything else (I/O, libtorch, a bad reward file).
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
}

/// One line of `metrics.jsonl`.
#[derive(Debug, Clone, Serialize)]
pub struct IterationMetrics {
    /// 1-based iteration.
    pub iteration: usize,
    /// Mean reward of the batch.
    pub reward_mean: f64,
    /// Standard deviation of the batch's rewards.
    pub reward_std: f64,
    /// Batch mean of each primitive (and of each signal's per-trajectory mean).
    pub primitives: BTreeMap<String, f64>,
    /// Share of the batch's trajectories that succeeded.
    pub success_rate: f64,
    /// Mean `low_var_kl` to the reference policy.
    pub kl: f64,
    /// Share of steps whose ratio was clipped.
    pub clip_fraction: f64,
    /// Mean entropy of the action distributions.
    pub entropy: f64,
    /// The GRPO loss (last epoch).
    pub loss: f64,
    /// Share of groups whose rewards were all equal (no learning signal).
    pub zero_std_groups: f64,
    /// Environment steps this iteration.
    pub env_steps: usize,
    /// Wall seconds of this iteration.
    pub seconds: f64,
    /// Validation success, when evaluated at this iteration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation_success: Option<f64>,
    /// Validation progress (mean milestone share), when evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_progress: Option<f64>,
    /// GiGPO only: its step groups this iteration.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_groups: Option<StepGroups>,
}

/// GiGPO's step groups in one batch (anchor states shared across the
/// trajectories of a task group are what its step-level advantage compares).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepGroups {
    /// Distinct anchor states, summed over the task groups.
    pub groups: usize,
    /// Share of steps whose anchor state another step of its group shares.
    pub shared_share: f64,
}

/// Where the time went.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Timings {
    /// Whole run, evaluation included.
    pub total_s: f64,
    /// Playing episodes for training.
    pub rollout_s: f64,
    /// Scoring trajectories with the reward.
    pub score_s: f64,
    /// GRPO updates.
    pub update_s: f64,
    /// Evaluation.
    pub eval_s: f64,
    /// Training environment steps.
    pub env_steps: u64,
    /// CPU seconds of the calling thread (Linux; `None` elsewhere): on a busy
    /// machine this, not wall time, is the run's cost.
    pub cpu_s: Option<f64>,
    /// The same CPU time by phase (`None` where `cpu_s` is).
    pub cpu_phases: Option<CpuPhases>,
}

/// Thread CPU seconds of a run by phase: the profile `inner_bench` prints.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct CpuPhases {
    /// Playing training episodes (policy forward passes and the environment).
    pub rollout_s: f64,
    /// Scoring trajectories with the reward.
    pub score_s: f64,
    /// Update: batch tensors, reference and policy forward passes, loss.
    pub update_forward_s: f64,
    /// Update: backward passes.
    pub update_backward_s: f64,
    /// Update: gradient clipping and Adam.
    pub update_optimiser_s: f64,
    /// Evaluation episodes.
    pub eval_s: f64,
}

/// CPU time of the calling thread (Linux: `CLOCK_THREAD_CPUTIME_ID`, to the
/// nanosecond, so that phases of a few milliseconds can be timed).
pub fn thread_cpu_seconds() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec for the call's duration.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// CPU seconds of the calling thread since `since` (0 without a thread clock).
fn cpu_since(since: Option<f64>) -> f64 {
    match (since, thread_cpu_seconds()) {
        (Some(a), Some(b)) => b - a,
        _ => 0.0,
    }
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The reward file.
    pub reward: String,
    /// The run seed.
    pub seed: u64,
    /// Iterations completed.
    pub iterations: usize,
    /// Validation success (the score the outer loop optimises).
    pub validation: SplitScore,
    /// L0, L1, L2 (when evaluated).
    pub tests: Vec<SplitScore>,
    /// Time accounting.
    pub timings: Timings,
    /// Training env steps per wall second of rollout.
    pub env_steps_per_s: f64,
    /// Share of the training loop's time spent scoring.
    pub scoring_share: f64,
}

/// What a finished run returns (the policy itself: [`Trained`], or the run
/// directory's `policy/`).
#[derive(Debug)]
pub struct TrainResult {
    /// Per-iteration metrics.
    pub metrics: Vec<IterationMetrics>,
    /// The summary (also written to `summary.json`).
    pub summary: Summary,
}

/// Files of a run directory.
pub mod files {
    /// The resolved config.
    pub const CONFIG: &str = "config.toml";
    /// A copy of the reward source.
    pub const REWARD: &str = "reward.drl";
    /// One JSON object per iteration.
    pub const METRICS: &str = "metrics.jsonl";
    /// The final policy checkpoint (a directory).
    pub const POLICY: &str = "policy";
    /// Final evaluation.
    pub const SUMMARY: &str = "summary.json";
}

/// How a run trained with `cfg` is evaluated: at the temperature it was
/// trained at (its rollouts' distribution), greedy when `eval.greedy`.
pub fn eval_sampling(cfg: &TrainConfig) -> Sampling {
    Sampling {
        temperature: cfg.grpo.temperature,
        greedy: cfg.eval.greedy,
    }
}

/// A finished run with its trained policy.
#[derive(Debug)]
pub struct Trained<P> {
    /// The trained policy.
    pub policy: P,
    /// Metrics and summary.
    pub result: TrainResult,
}

/// Trains under `reward` with `cfg` in the environment `cfg.env.name`; see
/// [`TrainOptions`].
pub fn train(
    cfg: &TrainConfig,
    reward: &Reward,
    opts: &TrainOptions,
) -> Result<TrainResult, TrainError> {
    struct Run<'a>(&'a TrainConfig, &'a Reward, &'a TrainOptions);
    impl env::Visit for Run<'_> {
        type Output = Result<TrainResult, TrainError>;
        fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> Self::Output {
            train_in::<E, P>(env, self.0, self.1, self.2).map(|t| t.result)
        }
    }
    env::with_env(&cfg.env.name, Run(cfg, reward, opts))
        .map_err(|e| TrainError::Failed(anyhow!("invalid config: env.name: {e}")))?
}

/// Builds into `cache` what the policy of `cfg`'s environment needs before it
/// can start (see [`Policy::prepare`]); the bi-level loop calls it once, so
/// that no capped inner run pays for it.
pub fn prepare(
    cfg: &TrainConfig,
    cache: &std::path::Path,
) -> anyhow::Result<Option<std::path::PathBuf>> {
    struct Prepare<'a>(&'a TrainConfig, &'a std::path::Path);
    impl env::Visit for Prepare<'_> {
        type Output = anyhow::Result<Option<std::path::PathBuf>>;
        fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> Self::Output {
            let mut cfg = self.0.clone();
            cfg.env.name = env.name().to_string();
            let cfg = cfg.resolved().map_err(|e| anyhow!("invalid config: {e}"))?;
            let policy_cfg =
                config::policy_section::<P>(&cfg).map_err(|e| anyhow!("invalid config: {e}"))?;
            P::prepare(env, &policy_cfg, self.1)
        }
    }
    env::with_env(&cfg.env.name, Prepare(cfg, cache))
        .map_err(|e| anyhow!("invalid config: env.name: {e}"))?
}

/// [`train`] in `env` with policies of type `P` (`cfg.env.name` is not read).
pub fn train_in<E: Environment, P: Policy<E>>(
    env: &E,
    cfg: &TrainConfig,
    reward: &Reward,
    opts: &TrainOptions,
) -> Result<Trained<P>, TrainError> {
    let mut cfg = cfg.clone();
    cfg.env.name = env.name().to_string();
    let cfg = &cfg.resolved().map_err(|e| anyhow!("invalid config: {e}"))?;
    let policy_cfg =
        config::policy_section::<P>(cfg).map_err(|e| anyhow!("invalid config: {e}"))?;
    // One intra-op thread per run: parallel inner runs each get a core.
    tch::set_num_threads(1);
    let start = Instant::now();
    let cpu_start = thread_cpu_seconds();
    let clock = Clock::new(cfg, opts, start);

    let policy = match &opts.init {
        Some(dir) => P::load(env, dir)?,
        None => P::init(
            env,
            &policy_cfg,
            stream_seed(cfg.seed, 1),
            &opts.cache_dir(),
        )?,
    };
    let g = &cfg.grpo;
    let mut run = InnerRun {
        env,
        cfg,
        reward,
        learner: Learner::new(policy, g)?,
        task_rng: ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, 2)),
        act_rng: ChaCha8Rng::seed_from_u64(stream_seed(cfg.seed, 3)),
        horizon: cfg.env.horizon.unwrap_or(env.default_horizon()),
        timings: Timings::default(),
        phases: CpuPhases::default(),
        rewards: Vec::new(),
        columns: None,
    };
    let mut metrics_file = open_run_dir(opts, cfg, reward)?;
    let bar = progress_bar(opts.progress, g.max_steps);
    let mut metrics = Vec::with_capacity(g.max_steps);
    for iteration in 1..=g.max_steps {
        clock.check(iteration)?;
        let m = run.iteration(iteration)?;
        bar.set_message(format!(
            "reward {:.3} success {:.2}",
            m.reward_mean, m.success_rate
        ));
        bar.inc(1);
        if let Some(f) = &mut metrics_file {
            serde_json::to_writer(&mut *f, &m).context("writing metrics")?;
            f.write_all(b"\n").context("writing metrics")?;
            // Flushed every iteration so a killed run keeps its history.
            f.flush().context("writing metrics")?;
        }
        metrics.push(m);
    }
    bar.finish_and_clear();
    clock.check(g.max_steps)?;
    run.finish(opts, metrics, start, cpu_start)
}

/// A run's wall-time limit (its own `wall_time_limit_s` or the caller's
/// deadline, whichever comes first) and the caller's cancel flag.
struct Clock<'a> {
    deadline: Option<Instant>,
    limit_s: f64,
    cancel: Option<&'a AtomicBool>,
}

impl<'a> Clock<'a> {
    fn new(cfg: &TrainConfig, opts: &'a TrainOptions, start: Instant) -> Clock<'a> {
        let own = (cfg.wall_time_limit_s > 0.0)
            .then(|| start + Duration::from_secs_f64(cfg.wall_time_limit_s));
        let deadline = match (own, opts.deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        Clock {
            deadline,
            limit_s: deadline.map_or(0.0, |d| d.saturating_duration_since(start).as_secs_f64()),
            cancel: opts.cancel.as_deref(),
        }
    }

    /// Whether the run may go on at `iteration`.
    fn check(&self, iteration: usize) -> Result<(), TrainError> {
        if self.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(TrainError::Cancelled { iteration });
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            return Err(TrainError::TimedOut {
                iteration,
                limit_s: self.limit_s,
            });
        }
        Ok(())
    }
}

/// Creates the run directory with its config and reward, and opens its
/// metrics file (`None` without a directory).
fn open_run_dir(
    opts: &TrainOptions,
    cfg: &TrainConfig,
    reward: &Reward,
) -> Result<Option<BufWriter<File>>, TrainError> {
    let Some(dir) = &opts.out else {
        return Ok(None);
    };
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating run directory {}", dir.display()))?;
    std::fs::write(dir.join(files::CONFIG), cfg.to_toml())
        .with_context(|| format!("writing {}", dir.join(files::CONFIG).display()))?;
    if let Some(src) = &reward.source {
        std::fs::write(dir.join(files::REWARD), src)
            .with_context(|| format!("writing {}", dir.join(files::REWARD).display()))?;
    }
    let p = dir.join(files::METRICS);
    Ok(Some(BufWriter::new(
        File::create(&p).with_context(|| format!("creating {}", p.display()))?,
    )))
}

/// The terminal progress bar of `derl train` (hidden unless `shown`).
fn progress_bar(shown: bool, steps: usize) -> ProgressBar {
    if !shown {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(steps as u64);
    b.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_prefix("train");
    b
}

/// One inner run in progress: what its iterations read and what they
/// accumulate (the learner, the random streams, the timings).
struct InnerRun<'a, E: Environment, P: Policy<E>> {
    env: &'a E,
    cfg: &'a TrainConfig,
    reward: &'a Reward,
    learner: Learner<P>,
    task_rng: ChaCha8Rng,
    act_rng: ChaCha8Rng,
    horizon: usize,
    timings: Timings,
    phases: CpuPhases,
    /// The last batch's rewards (the buffer is reused).
    rewards: Vec<f64>,
    /// The reward's columns in the batch layout, resolved on the first batch.
    columns: Option<crate::trajectory::ColumnMap>,
}

impl<E: Environment, P: Policy<E>> InnerRun<'_, E, P> {
    /// Plays `n` tasks of `split` from task `first` at the run's horizon and
    /// evaluation sampling (validation among `env.validation_families`),
    /// timed as evaluation.
    fn evaluate(&mut self, split: Split, first: u64, n: usize) -> Result<SplitScore, TrainError> {
        let t = Instant::now();
        let c = thread_cpu_seconds();
        let among: &[String] = if split == Split::VALIDATION {
            &self.cfg.env.validation_families
        } else {
            &[]
        };
        let tasks = rollout::TaskSlice {
            split,
            first,
            n,
            among,
        };
        let sampling = eval_sampling(self.cfg);
        let score = rollout::evaluate_from(
            self.env,
            &self.learner.policy,
            tasks,
            self.horizon,
            sampling,
        )?;
        self.timings.eval_s += t.elapsed().as_secs_f64();
        self.phases.eval_s += cpu_since(c);
        Ok(score)
    }

    /// The validation split of this run.
    fn validate(&mut self) -> Result<SplitScore, TrainError> {
        let e = &self.cfg.eval;
        self.evaluate(Split::VALIDATION, e.validation_first, e.validation_tasks)
    }

    /// Iteration `iteration`: a batch of rollouts, its rewards, one GRPO
    /// update and, every `eval.every` iterations, a validation.
    fn iteration(&mut self, iteration: usize) -> Result<IterationMetrics, TrainError> {
        let (env, cfg, g) = (self.env, self.cfg, &self.cfg.grpo);
        let it_start = Instant::now();
        let tasks: Vec<E::Task> = (0..g.tasks_per_step)
            .map(|_| {
                let index = self.task_rng.random();
                env.task_among(Split::TRAIN, index, &cfg.env.train_families)
            })
            .collect();
        let t0 = Instant::now();
        let c0 = thread_cpu_seconds();
        let sampling = Sampling {
            temperature: g.temperature,
            greedy: false,
        };
        let rollout::Rollout {
            trajectories: batch,
            record,
        } = rollout::rollout(
            env,
            &self.learner.policy,
            &tasks,
            g.num_generations,
            self.horizon,
            sampling,
            &mut self.act_rng,
        )?;
        self.timings.rollout_s += t0.elapsed().as_secs_f64();
        self.phases.rollout_s += cpu_since(c0);
        self.timings.env_steps += batch.steps() as u64;
        self.score(iteration, &batch)?;

        let (adv, step_groups) = step_advantages(cfg, &batch, &self.rewards);
        let t2 = Instant::now();
        let stats = self
            .learner
            .update(&batch, &record, &adv)
            .map_err(|e| match e {
                UpdateError::NonFiniteLoss(v) => TrainError::NonFinite {
                    iteration,
                    what: format!("the GRPO loss is {v}"),
                },
                UpdateError::Torch(e) => TrainError::Failed(e),
            })?;
        self.timings.update_s += t2.elapsed().as_secs_f64();

        let every = cfg.eval.every;
        let validation = if every > 0 && iteration.is_multiple_of(every) && iteration < g.max_steps
        {
            Some(self.validate()?)
        } else {
            None
        };
        let mut m = iteration_metrics(
            iteration,
            &batch,
            &self.rewards,
            g.num_generations,
            stats,
            it_start,
            validation.as_ref().map(|v| v.success),
        );
        m.step_groups = step_groups;
        m.validation_progress = validation.map(|v| v.progress);
        Ok(m)
    }

    /// Scores `batch` into `self.rewards`; a non-finite reward stops the run.
    fn score(
        &mut self,
        iteration: usize,
        batch: &crate::trajectory::Trajectories,
    ) -> Result<(), TrainError> {
        let t1 = Instant::now();
        let c1 = thread_cpu_seconds();
        let reward = self.reward;
        let map = match &self.columns {
            Some(m) => m,
            None => self.columns.insert(reward.columns(batch)?),
        };
        reward.score(batch, map, &mut self.rewards)?;
        self.timings.score_s += t1.elapsed().as_secs_f64();
        self.phases.score_s += cpu_since(c1);
        if let Some(k) = self.rewards.iter().position(|r| !r.is_finite()) {
            return Err(TrainError::NonFinite {
                iteration,
                what: format!(
                    "the reward of trajectory {k} is {} ({})",
                    self.rewards[k], reward.name
                ),
            });
        }
        Ok(())
    }

    /// The end of the run: validation and (with `evaluate_tests`) the test
    /// splits, the summary, and the policy and summary in the run directory.
    fn finish(
        mut self,
        opts: &TrainOptions,
        metrics: Vec<IterationMetrics>,
        start: Instant,
        cpu_start: Option<f64>,
    ) -> Result<Trained<P>, TrainError> {
        let validation = self.validate()?;
        let mut tests = Vec::new();
        if opts.evaluate_tests {
            for &split in self.env.test_splits() {
                tests.push(self.evaluate(split, 0, self.cfg.eval.test_tasks)?);
            }
        }
        let mut timings = self.timings;
        timings.total_s = start.elapsed().as_secs_f64();
        timings.cpu_s = match (cpu_start, thread_cpu_seconds()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        let u = self.learner.cpu();
        timings.cpu_phases = timings.cpu_s.map(|_| CpuPhases {
            update_forward_s: u.forward_s,
            update_backward_s: u.backward_s,
            update_optimiser_s: u.optimiser_s,
            ..self.phases
        });
        let loop_s = timings.rollout_s + timings.score_s + timings.update_s;
        let summary = Summary {
            reward: self.reward.name.clone(),
            seed: self.cfg.seed,
            iterations: self.cfg.grpo.max_steps,
            validation,
            tests,
            timings,
            env_steps_per_s: timings.env_steps as f64 / timings.rollout_s.max(1e-9),
            scoring_share: timings.score_s / loop_s.max(1e-9),
        };
        if let Some(dir) = &opts.out {
            self.learner.policy.save(&dir.join(files::POLICY))?;
            let p = dir.join(files::SUMMARY);
            let text = serde_json::to_string_pretty(&summary).context("serialising summary")?;
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
        }
        Ok(Trained {
            policy: self.learner.policy,
            result: TrainResult { metrics, summary },
        })
    }
}

fn iteration_metrics(
    iteration: usize,
    batch: &crate::trajectory::Trajectories,
    rewards: &[f64],
    group: usize,
    stats: grpo::UpdateStats,
    start: Instant,
    validation_success: Option<f64>,
) -> IterationMetrics {
    let n = rewards.len().max(1) as f64;
    let mean = rewards.iter().sum::<f64>() / n;
    let std = (rewards.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / n).sqrt();
    let mut primitives = BTreeMap::new();
    for (c, name) in batch.primitive_names.iter().enumerate() {
        primitives.insert(name.to_string(), batch.primitive_mean(c));
    }
    for (c, name) in batch.signal_names.iter().enumerate() {
        primitives.insert(name.to_string(), batch.signal_mean(c));
    }
    let zero = rewards
        .chunks(group)
        .filter(|g| g.iter().all(|r| *r == g[0]))
        .count() as f64
        / (rewards.len() / group).max(1) as f64;
    IterationMetrics {
        iteration,
        reward_mean: mean,
        reward_std: std,
        success_rate: batch.primitive_mean(0),
        primitives,
        kl: stats.kl,
        clip_fraction: stats.clip_fraction,
        entropy: stats.entropy,
        loss: stats.loss,
        zero_std_groups: zero,
        env_steps: batch.steps(),
        seconds: start.elapsed().as_secs_f64(),
        validation_success,
        validation_progress: None,
        step_groups: None,
    }
}

/// The advantage of every step of `batch` under `cfg.algorithm`, and (GiGPO)
/// its step groups.
fn step_advantages(
    cfg: &TrainConfig,
    batch: &crate::trajectory::Trajectories,
    rewards: &[f64],
) -> (Vec<f64>, Option<StepGroups>) {
    let g = &cfg.grpo;
    match cfg.algorithm.adv_estimator {
        AdvEstimator::Grpo => {
            let per_trajectory = grpo::advantages(rewards, g.num_generations, g.scale_rewards);
            (grpo::broadcast(&per_trajectory, batch.step_offsets()), None)
        }
        AdvEstimator::Gigpo => {
            let a = gigpo::advantages(
                rewards,
                batch.step_offsets(),
                &batch.state_keys,
                g.num_generations,
                cfg.algorithm.gamma,
                &cfg.algorithm.gigpo,
            );
            let groups = StepGroups {
                groups: a.step_groups,
                shared_share: a.shared_share,
            };
            (a.per_step, Some(groups))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parallel inner runs move rewards, options and results across threads.
    #[test]
    fn run_types_cross_threads() {
        fn send<T: Send>() {}
        fn sync<T: Sync>() {}
        send::<TrainResult>();
        send::<crate::policy::mlp::ActionMlp>();
        send::<TrainOptions>();
        send::<Reward>();
        sync::<Reward>();
    }

    #[test]
    fn thread_cpu_time_is_readable_on_linux() {
        if cfg!(target_os = "linux") {
            let t = thread_cpu_seconds().expect("/proc/thread-self/stat");
            assert!(t >= 0.0);
        }
    }
}
