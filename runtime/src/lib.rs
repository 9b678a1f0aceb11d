//! The DERL runtime: environments behind one trait, batched trajectories, tch
//! policies, GRPO, one inner training run and the bi-level loop.
//!
//! - [`env`]: the [`env::Environment`] trait and the registry of environments by name;
//! - the environments, one module each (world, tasks and splits, episodes,
//!   features, oracle), listed in [`env::registry`];
//! - [`trajectory`]: columnar batches of trajectories that scorers read in place;
//! - [`reward`]: a checked reward behind the [`reward::Scorer`] trait;
//! - [`policy`]: the [`policy::Policy`] trait and the tch action-scoring MLP;
//! - [`rollout`]: batched play and split evaluation;
//! - [`grpo`]: advantages, the clipped objective, KL, the learner;
//! - [`gigpo`]: GiGPO's episode- plus step-level advantages (an inner-loop estimator);
//! - [`config`]: TOML run configs;
//! - [`train`]: one inner run (`derl train`, and each candidate of a bi-level run);
//! - [`meta`]: the Meta-Optimizer (masked sampling, SFT, outer GRPO);
//! - [`outer`]: the bi-level loop `derl run`, checkpoints, the final protocol, plots;
//! - [`rundir`]: run directories: the marker, and `--force` that deletes only what we wrote;
//! - [`output`]: stdout for commands: a closed pipe ends quietly, a full disk exits 2;
//! - [`seed`]: derived seeds of a run's random streams;
//! - [`stats`]: mean, std and seeded bootstrap intervals;
//! - [`evidence`]: `derl results`, the table over outer seeds with paired intervals.

pub mod arith;
pub mod config;
pub mod env;
pub mod evidence;
pub mod gigpo;
pub mod grpo;
pub mod household;
pub mod lab;
pub mod meta;
pub mod outer;
pub mod output;
pub mod policy;
pub mod reward;
pub mod rollout;
pub mod rundir;
pub mod seed;
pub mod stats;
pub mod train;
pub mod trajectory;
