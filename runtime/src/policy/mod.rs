//! Policies: what plays an environment, and what the GRPO learner trains.
//!
//! Two traits, because the two users need different things:
//!
//! - [`Trainable`] is all the learner ([`crate::grpo::Learner`]) sees: the
//!   weights, a frozen copy for the KL reference, and the log-probabilities
//!   (with gradient) of decisions recorded while playing. It does not know the
//!   environment.
//! - [`Policy<E>`] adds playing environment `E`: building a fresh policy for
//!   it, loading one trained on it, and choosing an action for every running
//!   episode of a lockstep batch.
//!
//! The policy decides how it reads an episode. [`mlp::ActionMlp`] scores each
//! admissible action from a feature row the environment encodes
//! ([`mlp::ActionFeatures`]); a language model would read the episode's tokens
//! and choose the next one among the admissible tokens. Either way it
//! reports the index of the chosen action in the admissible list and its
//! log-probability, and appends to a per-episode [`Record`] what it needs to
//! recompute that log-probability with gradient later.

pub mod mlp;

use std::path::{Path, PathBuf};

use anyhow::Result;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde::de::DeserializeOwned;
use tch::{Tensor, nn};

use crate::env::Environment;

/// How actions are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    /// Softmax temperature.
    pub temperature: f64,
    /// Take the most likely action instead of sampling.
    pub greedy: bool,
}

/// One decision: which admissible action was chosen, and how likely it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Index into the episode's admissible list.
    pub slot: u32,
    /// Log-probability of that slot under the sampling distribution.
    pub logp: f32,
}

/// What a policy records of one trajectory's decisions for the learner.
///
/// The rollout keeps one record per episode and concatenates them in
/// trajectory order, so a batch's record lists its decisions in the same step
/// order as [`crate::trajectory::Trajectories`] (trajectory by trajectory,
/// step by step).
pub trait Record: Default + Send {
    /// Appends `other`'s decisions after this record's.
    fn append(&mut self, other: Self);
    /// Decisions recorded.
    fn decisions(&self) -> usize;
}

/// Log-probabilities of recorded decisions, one per decision (step order).
#[derive(Debug)]
pub struct LogProbs {
    /// Log-probability of each chosen action, `[T]`, with gradient.
    pub chosen: Tensor,
    /// Entropy of each decision's distribution, `[T]` (when asked for; no gradient).
    pub entropy: Option<Tensor>,
}

/// What the GRPO learner needs of a policy.
pub trait Trainable: Sized + Send {
    /// Its `[policy]` config section (defaults for every key; unknown keys are errors).
    type Config: Serialize + DeserializeOwned + Default + Clone + std::fmt::Debug;
    /// Its per-trajectory record of decisions.
    type Record: Record;
    /// Tensors prepared once per update from a batch's record, shared by the
    /// policy's epochs and the reference policy.
    type Input;

    /// Checks values of a config section that its types cannot (the message
    /// names the key, e.g. `policy.hidden ...`).
    fn check_config(cfg: &Self::Config) -> Result<(), String> {
        let _ = cfg;
        Ok(())
    }

    /// Prepares a batch's record for [`Trainable::log_probs`].
    fn input(record: &Self::Record) -> Result<Self::Input>;

    /// Log-probabilities (with gradient) of the recorded choices under this
    /// policy at `temperature`; per-decision entropies too when `entropy`.
    fn log_probs(&self, input: &Self::Input, temperature: f64, entropy: bool) -> LogProbs;

    /// The trainable variables (for the optimiser).
    fn var_store(&self) -> &nn::VarStore;

    /// A frozen copy (the KL reference).
    fn frozen_copy(&self) -> Result<Self>;

    /// Writes the policy into directory `dir` (created if missing).
    fn save(&self, dir: &Path) -> Result<()>;
}

/// A policy that plays environment `E`.
pub trait Policy<E: Environment>: Trainable {
    /// Buffers reused from one lockstep step to the next.
    type Scratch: Default + Send;

    /// A fresh policy for `env`, initialised from `seed` alone (never from
    /// libtorch's global generator, which parallel inner runs share).
    /// `cache` is a directory shared by the runs of one bi-level run (or
    /// named by the user) where a policy keeps what it builds once for all of
    /// them, such as a pre-trained base model; most policies ignore it.
    fn init(env: &E, cfg: &Self::Config, seed: u64, cache: &Path) -> Result<Self>;

    /// Builds into `cache` what [`Policy::init`] will need, ahead of time (the
    /// bi-level loop calls it once before any inner run, so no capped inner
    /// run pays for it); the directory it built, if it built anything (a
    /// cache that already held it builds nothing). Nothing by default.
    fn prepare(env: &E, cfg: &Self::Config, cache: &Path) -> Result<Option<PathBuf>> {
        let _ = (env, cfg, cache);
        Ok(None)
    }

    /// A config that builds in seconds, for tests that only need a policy
    /// that plays (the environment contract); the default config by default.
    fn quick_config() -> Self::Config {
        Self::Config::default()
    }

    /// Loads a policy that [`Trainable::save`] wrote; errors when it cannot
    /// play `env` (say, it reads a different feature width).
    fn load(env: &E, dir: &Path) -> Result<Self>;

    /// Chooses an action for each running episode.
    ///
    /// `running` lists indices into `episodes` (none done); `admissible[i]` is
    /// episode `i`'s non-empty admissible list. Pushes one [`Choice`] per
    /// running episode onto `choices` (cleared first), in `running` order,
    /// drawing randomness from `rng` only. With `records`, appends what the
    /// learner needs of each decision to `records[i]`.
    #[allow(clippy::too_many_arguments)]
    fn act(
        &self,
        env: &E,
        episodes: &[E::Episode],
        running: &[usize],
        admissible: &[Vec<E::Action>],
        sampling: Sampling,
        rng: &mut ChaCha8Rng,
        scratch: &mut Self::Scratch,
        records: Option<&mut [Self::Record]>,
        choices: &mut Vec<Choice>,
    ) -> Result<()>;
}

/// The index of the largest value (the first on ties).
pub fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}

/// Inverse-CDF sampling from log-probabilities (slots of probability 0,
/// such as padding, are never chosen).
pub fn sample(row: &[f32], rng: &mut ChaCha8Rng) -> usize {
    let u: f64 = rng.random();
    let mut acc = 0.0f64;
    let mut last_valid = 0;
    for (i, &lp) in row.iter().enumerate() {
        let p = f64::from(lp).exp();
        if p > 0.0 {
            last_valid = i;
        }
        acc += p;
        if u < acc {
            return i;
        }
    }
    // Rounding left the CDF just under 1: the last admissible slot.
    last_valid
}
