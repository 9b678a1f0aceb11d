//! GRPO: group-relative advantages, the clipped-ratio objective with a
//! `low_var_kl` penalty to a reference policy, and the Adam update.
//!
//! Names follow TRL's `GRPOConfig` so GRPO users can read a config at a glance:
//! `num_generations` (G, trajectories per task), `num_iterations` (μ, epochs
//! over one batch), `beta` (KL weight), `epsilon` (clip range), `scale_rewards`,
//! `loss_type`, `learning_rate`, `max_steps`, `temperature`, `max_grad_norm`.
//!
//! Per step `t` of trajectory `i` with advantage `A_i` (broadcast over its steps):
//!
//! ```text
//! ratio = exp(logp - logp_old)
//! obj   = min(ratio * A, clamp(ratio, 1 - epsilon, 1 + epsilon) * A)
//! d     = clamp(logp_ref - logp, -20, 20)
//! kl    = clamp(exp(d) - d - 1, -10, 10)                          // low_var_kl (k3)
//! loss  = Σ_t w_t * -(obj - beta * kl)
//! ```
//!
//! with `w_t = 1 / (|i| * B)` for `loss_type = "grpo"` (mean over a
//! trajectory's steps, then over trajectories) and `w_t = 1 / T` for `"dapo"`
//! (mean over all steps of the batch).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor, nn, nn::OptimizerConfig};

use crate::policy::Trainable;
use crate::trajectory::Trajectories;

/// Added to the standard deviation before dividing (TRL uses the same 1e-4).
pub const STD_EPS: f64 = 1e-4;

/// `low_var_kl` clamps its log-ratio to `±KL_LOG_RATIO_CLAMP` before `exp`
/// (so a step the reference finds very unlikely cannot overflow) and the
/// estimate to `±KL_CLAMP`, as verl's `kl_penalty("low_var_kl")` does.
pub const KL_LOG_RATIO_CLAMP: f64 = 20.0;
/// See [`KL_LOG_RATIO_CLAMP`].
pub const KL_CLAMP: f64 = 10.0;

/// How rewards are scaled into advantages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScaleRewards {
    /// `(r - mean_group) / (std_group + eps)`: the GRPO paper.
    Group,
    /// `(r - mean_group) / (std_batch + eps)`.
    Batch,
    /// `r - mean_group` (Dr. GRPO).
    None,
}

/// How per-step losses are averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossType {
    /// Mean over each trajectory's steps, then over trajectories.
    Grpo,
    /// Mean over every step of the batch (long trajectories weigh more).
    Dapo,
}

/// GRPO hyper-parameters, under `[grpo]` in a run config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrpoConfig {
    /// Training iterations (one batch of rollouts each).
    pub max_steps: usize,
    /// Distinct tasks per iteration (TRL: prompts per batch).
    pub tasks_per_step: usize,
    /// Trajectories per task: the group size G.
    pub num_generations: usize,
    /// Optimisation epochs over each batch (μ); with 1 the ratio is always 1.
    pub num_iterations: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Weight of the KL penalty to the reference (the starting) policy.
    pub beta: f64,
    /// Clip range of the probability ratio.
    pub epsilon: f64,
    /// Advantage scaling.
    pub scale_rewards: ScaleRewards,
    /// Loss averaging.
    pub loss_type: LossType,
    /// Sampling temperature for rollouts.
    pub temperature: f64,
    /// Gradient-norm clip (0 disables).
    pub max_grad_norm: f64,
}

impl Default for GrpoConfig {
    fn default() -> Self {
        GrpoConfig {
            max_steps: 30,
            tasks_per_step: 8,
            num_generations: 8,
            num_iterations: 2,
            learning_rate: 3e-3,
            beta: 0.01,
            epsilon: 0.2,
            scale_rewards: ScaleRewards::Group,
            loss_type: LossType::Grpo,
            temperature: 1.0,
            max_grad_norm: 1.0,
        }
    }
}

impl GrpoConfig {
    /// Checks value ranges; the message says which key and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: usize, k: &str| {
            if v == 0 {
                Err(format!("grpo.{k} must be at least 1"))
            } else {
                Ok(())
            }
        };
        pos(self.max_steps, "max_steps")?;
        pos(self.tasks_per_step, "tasks_per_step")?;
        pos(self.num_iterations, "num_iterations")?;
        if self.num_generations < 2 {
            return Err(
                "grpo.num_generations must be at least 2 (advantages compare a group)".into(),
            );
        }
        let fin = |v: f64, k: &str, lo: f64| {
            if v.is_finite() && v >= lo {
                Ok(())
            } else {
                Err(format!("grpo.{k} must be a finite number >= {lo}, got {v}"))
            }
        };
        fin(self.learning_rate, "learning_rate", 0.0)?;
        fin(self.beta, "beta", 0.0)?;
        fin(self.epsilon, "epsilon", 0.0)?;
        fin(self.max_grad_norm, "max_grad_norm", 0.0)?;
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(format!(
                "grpo.temperature must be > 0, got {}",
                self.temperature
            ));
        }
        Ok(())
    }
}

/// Group-relative advantages; groups are consecutive runs of `group_size` rewards.
/// The standard deviation is the sample one (n - 1), as `torch.std` in TRL.
pub fn advantages(rewards: &[f64], group_size: usize, scale: ScaleRewards) -> Vec<f64> {
    let std = |xs: &[f64]| {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        if xs.len() < 2 {
            0.0
        } else {
            (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)).sqrt()
        }
    };
    let batch_std = std(rewards);
    rewards
        .chunks(group_size)
        .flat_map(|g| {
            let m = g.iter().sum::<f64>() / g.len() as f64;
            let s = match scale {
                ScaleRewards::Group => std(g) + STD_EPS,
                ScaleRewards::Batch => batch_std + STD_EPS,
                ScaleRewards::None => 1.0,
            };
            g.iter().map(move |r| (r - m) / s)
        })
        .collect()
}

/// Per-trajectory values repeated over each trajectory's steps
/// (`step_offsets` holds `len + 1` offsets), as the loss reads advantages.
pub fn broadcast(per_trajectory: &[f64], step_offsets: &[u32]) -> Vec<f64> {
    let mut out = Vec::with_capacity(*step_offsets.last().unwrap_or(&0) as usize);
    for (a, w) in per_trajectory.iter().zip(step_offsets.windows(2)) {
        out.extend(std::iter::repeat_n(*a, (w[1] - w[0]) as usize));
    }
    out
}

/// Per-step loss weights for `step_offsets` (see the module docs).
pub fn step_weights(step_offsets: &[u32], loss_type: LossType) -> Vec<f32> {
    let total = *step_offsets.last().unwrap_or(&0) as usize;
    let b = step_offsets.len().saturating_sub(1);
    let mut w = Vec::with_capacity(total);
    for win in step_offsets.windows(2) {
        let n = (win[1] - win[0]) as usize;
        let v = match loss_type {
            LossType::Grpo => 1.0 / (n.max(1) * b) as f32,
            LossType::Dapo => 1.0 / total.max(1) as f32,
        };
        w.extend(std::iter::repeat_n(v, n));
    }
    w
}

/// The loss and its diagnostics for one epoch.
#[derive(Debug)]
pub struct LossParts {
    /// The scalar to minimise.
    pub loss: Tensor,
    /// Mean `low_var_kl` over steps (0 without a reference).
    pub kl: f64,
    /// Share of steps whose clipped term is the active one.
    pub clip_fraction: f64,
}

/// The GRPO loss from per-step log-probabilities (all `[T]` tensors).
pub fn grpo_loss(
    logp: &Tensor,
    old_logp: &Tensor,
    ref_logp: Option<&Tensor>,
    advantages: &Tensor,
    weights: &Tensor,
    epsilon: f64,
    beta: f64,
) -> LossParts {
    let ratio = (logp - old_logp).exp();
    let unclipped = &ratio * advantages;
    let clipped = ratio.clamp(1.0 - epsilon, 1.0 + epsilon) * advantages;
    let objective = unclipped.minimum(&clipped);
    let clipped_active = (ratio.lt(1.0 - epsilon).logical_and(&advantages.lt(0.0)))
        .logical_or(&ratio.gt(1.0 + epsilon).logical_and(&advantages.gt(0.0)));
    let clip_fraction = clipped_active
        .to_kind(Kind::Float)
        .mean(Kind::Float)
        .double_value(&[]);
    let (per_step, kl) = match ref_logp {
        Some(r) if beta > 0.0 => {
            let d = (r - logp).clamp(-KL_LOG_RATIO_CLAMP, KL_LOG_RATIO_CLAMP);
            let kl = (d.exp() - &d - 1.0).clamp(-KL_CLAMP, KL_CLAMP);
            let kl_mean = kl.mean(Kind::Float).double_value(&[]);
            (-(objective - kl * beta), kl_mean)
        }
        _ => (-objective, 0.0),
    };
    LossParts {
        loss: (per_step * weights).sum(Kind::Float),
        kl,
        clip_fraction,
    }
}

/// What one update did, for the metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct UpdateStats {
    /// Loss of the last epoch.
    pub loss: f64,
    /// Mean KL to the reference (first epoch).
    pub kl: f64,
    /// Clip fraction, mean over epochs.
    pub clip_fraction: f64,
    /// Mean entropy of the action distributions (first epoch).
    pub entropy: f64,
}

/// Why an update stopped.
#[derive(Debug, thiserror::Error)]
pub enum UpdateError {
    /// The loss was NaN or infinite.
    #[error("the GRPO loss is not finite ({0})")]
    NonFiniteLoss(f64),
    /// libtorch failed.
    #[error(transparent)]
    Torch(#[from] anyhow::Error),
}

/// Thread CPU seconds the updates spent per phase, summed over updates
/// (zeros where the platform has no thread clock).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct UpdateCpu {
    /// Preparing the batch's tensors, the reference's and the policy's
    /// forward passes and the loss.
    pub forward_s: f64,
    /// Backward passes.
    pub backward_s: f64,
    /// Gradient clipping and the Adam step.
    pub optimiser_s: f64,
}

/// A stopwatch on the calling thread's CPU clock: each [`Lap::lap`] returns
/// the seconds since the previous one.
struct Lap(Option<f64>);

impl Lap {
    fn start() -> Lap {
        Lap(crate::train::thread_cpu_seconds())
    }
    fn lap(&mut self) -> f64 {
        let now = crate::train::thread_cpu_seconds();
        let d = match (self.0, now) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        self.0 = now;
        d
    }
}

/// The learner: the policy being trained, its frozen reference and Adam.
pub struct Learner<P: Trainable> {
    /// The policy being trained.
    pub policy: P,
    reference: Option<P>,
    opt: nn::Optimizer,
    cfg: GrpoConfig,
    cpu: UpdateCpu,
}

impl<P: Trainable> Learner<P> {
    /// Starts training `policy`; its current weights are the KL reference.
    pub fn new(policy: P, cfg: &GrpoConfig) -> Result<Learner<P>> {
        let reference = if cfg.beta > 0.0 {
            Some(policy.frozen_copy()?)
        } else {
            None
        };
        let opt = nn::Adam::default()
            .build(policy.var_store(), cfg.learning_rate)
            .context("building the Adam optimiser")?;
        Ok(Learner {
            policy,
            reference,
            opt,
            cfg: cfg.clone(),
            cpu: UpdateCpu::default(),
        })
    }

    /// Where the updates so far spent their CPU time.
    pub fn cpu(&self) -> UpdateCpu {
        self.cpu
    }

    /// One GRPO update on a batch of grouped trajectories, the policy's
    /// record of their decisions (same step order) and one advantage per
    /// step (GRPO's per-trajectory ones [`broadcast`] over their steps, or
    /// GiGPO's, which differ within a trajectory).
    pub fn update(
        &mut self,
        batch: &Trajectories,
        record: &P::Record,
        step_advantages: &[f64],
    ) -> Result<UpdateStats, UpdateError> {
        if step_advantages.len() != batch.steps() {
            return Err(UpdateError::Torch(anyhow::anyhow!(
                "{} advantages for a batch of {} steps",
                step_advantages.len(),
                batch.steps()
            )));
        }
        let mut clock = Lap::start();
        let input = P::input(record)?;
        let old = Tensor::from_slice(&batch.logp);
        let adv_steps: Vec<f32> = step_advantages.iter().map(|a| *a as f32).collect();
        let adv = Tensor::from_slice(&adv_steps);
        let weights = Tensor::from_slice(&step_weights(batch.step_offsets(), self.cfg.loss_type));
        let t = self.cfg.temperature;
        let ref_lp = self
            .reference
            .as_ref()
            .map(|r| tch::no_grad(|| r.log_probs(&input, t, false).chosen));
        let mut stats = UpdateStats::default();
        for epoch in 0..self.cfg.num_iterations {
            let lp = self.policy.log_probs(&input, t, epoch == 0);
            let logp = lp.chosen;
            let parts = grpo_loss(
                &logp,
                &old,
                ref_lp.as_ref(),
                &adv,
                &weights,
                self.cfg.epsilon,
                self.cfg.beta,
            );
            let loss = parts.loss.double_value(&[]);
            if !loss.is_finite() {
                return Err(UpdateError::NonFiniteLoss(loss));
            }
            if epoch == 0 {
                stats.kl = parts.kl;
                if let Some(h) = &lp.entropy {
                    stats.entropy = h.mean(Kind::Float).double_value(&[]);
                }
            }
            stats.clip_fraction += parts.clip_fraction / self.cfg.num_iterations as f64;
            stats.loss = loss;
            self.opt.zero_grad();
            self.cpu.forward_s += clock.lap();
            parts.loss.backward();
            self.cpu.backward_s += clock.lap();
            if self.cfg.max_grad_norm > 0.0 {
                self.opt.clip_grad_norm(self.cfg.max_grad_norm);
            }
            self.opt.step();
            self.cpu.optimiser_s += clock.lap();
        }
        Ok(stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-6
    }

    #[test]
    fn advantages_match_hand_computation() {
        // Group [1, 0, 0, 1]: mean 0.5, sample std sqrt(1/3) = 0.57735.
        let a = advantages(
            &[1.0, 0.0, 0.0, 1.0, 0.3, 0.3, 0.3, 0.3],
            4,
            ScaleRewards::Group,
        );
        let s = (1.0f64 / 3.0).sqrt() + STD_EPS;
        assert!(close(a[0], 0.5 / s) && close(a[1], -0.5 / s));
        // A constant group has zero advantage, not NaN.
        assert!(a[4..].iter().all(|x| *x == 0.0));
        let n = advantages(&[2.0, 0.0], 2, ScaleRewards::None);
        assert_eq!(n, vec![1.0, -1.0]);
        // Batch scaling: std of [2, 0, 1, 1] = sqrt(2/3).
        let b = advantages(&[2.0, 0.0, 1.0, 1.0], 2, ScaleRewards::Batch);
        assert!(close(b[0], 1.0 / ((2.0f64 / 3.0).sqrt() + STD_EPS)));
        assert_eq!(b[2], 0.0);
    }

    #[test]
    fn broadcast_repeats_over_each_trajectorys_steps() {
        assert_eq!(
            broadcast(&[1.0, -2.0, 3.0], &[0, 2, 2, 5]),
            vec![1.0, 1.0, 3.0, 3.0, 3.0]
        );
    }

    #[test]
    fn step_weights_average_per_trajectory_or_per_step() {
        let g = step_weights(&[0, 2, 6], LossType::Grpo);
        assert_eq!(g, vec![0.25, 0.25, 0.125, 0.125, 0.125, 0.125]);
        let d = step_weights(&[0, 2, 6], LossType::Dapo);
        assert!(d.iter().all(|w| (*w - 1.0 / 6.0).abs() < 1e-7));
    }

    #[test]
    fn loss_clips_ratio_and_adds_low_var_kl() {
        // Step 0: ratio e^0.5 = 1.6487 > 1.2 with A = 1 -> clipped to 1.2.
        // Step 1: ratio e^-0.5 = 0.6065 < 0.8 with A = 1 -> min keeps 0.6065 (not clipped).
        // Step 2: ratio e^-0.5 with A = -1 -> clipped to -0.8.
        // Step 3: ratio 1 with A = -1 -> -1.
        let old = Tensor::from_slice(&[-1.0f32, -1.0, -1.0, -1.0]);
        let logp = Tensor::from_slice(&[-0.5f32, -1.5, -1.5, -1.0]);
        let adv = Tensor::from_slice(&[1.0f32, 1.0, -1.0, -1.0]);
        let w = Tensor::from_slice(&[0.25f32; 4]);
        let p = grpo_loss(&logp, &old, None, &adv, &w, 0.2, 0.0);
        let obj = [1.2, (-0.5f64).exp(), -0.8, -1.0];
        let want = -obj.iter().sum::<f64>() / 4.0;
        assert!(
            close(p.loss.double_value(&[]), want),
            "{}",
            p.loss.double_value(&[])
        );
        assert!(close(p.clip_fraction, 0.5));
        // KL with reference logp = old: d = ref - logp = [-0.5, 0.5, 0.5, 0].
        let kl = |d: f64| d.exp() - d - 1.0;
        let kls = [kl(-0.5), kl(0.5), kl(0.5), 0.0];
        let beta = 0.1;
        let p = grpo_loss(&logp, &old, Some(&old), &adv, &w, 0.2, beta);
        let want_kl = kls.iter().sum::<f64>() / 4.0;
        assert!(close(p.kl, want_kl));
        assert!(close(p.loss.double_value(&[]), want + beta * want_kl));
    }

    #[test]
    fn low_var_kl_clamps_like_verl() {
        // d = ref - logp: 1 is inside both clamps; 30 clamps the log-ratio
        // (e^20 - 21 would be 4.9e8) and then the estimate to 10; -100 clamps
        // to -20: e^-20 + 19 = 19, clamped to 10. Unclamped, e^30 and e^100 in
        // f32 are 1e13 and inf: the loss would not be finite.
        let logp = Tensor::from_slice(&[-1.0f32, -30.0, 0.0]).set_requires_grad(true);
        let reference = Tensor::from_slice(&[0.0f32, 0.0, -100.0]);
        let zeros = Tensor::from_slice(&[0.0f32; 3]);
        let w = Tensor::from_slice(&[1.0f32 / 3.0; 3]);
        let p = grpo_loss(
            &logp,
            &logp.detach(),
            Some(&reference),
            &zeros,
            &w,
            0.2,
            1.0,
        );
        let kl1 = 1f64.exp() - 1.0 - 1.0;
        assert!(close(p.kl, (kl1 + 10.0 + 10.0) / 3.0), "{}", p.kl);
        let loss = p.loss.double_value(&[]);
        assert!(
            loss.is_finite() && close(loss, (kl1 + 20.0) / 3.0),
            "{loss}"
        );
        // Where a clamp binds, the KL term passes no gradient (as in verl).
        p.loss.backward();
        let g: Vec<f32> = Vec::try_from(logp.grad()).unwrap();
        assert!(g[0] != 0.0 && g[1] == 0.0 && g[2] == 0.0, "{g:?}");
    }

    #[test]
    fn config_validation_names_the_key() {
        let c = GrpoConfig {
            num_generations: 1,
            ..GrpoConfig::default()
        };
        assert!(c.validate().unwrap_err().contains("num_generations"));
        assert!(GrpoConfig::default().validate().is_ok());
    }
}
