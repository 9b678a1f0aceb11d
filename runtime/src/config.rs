//! Run configuration: TOML with serde, every section optional, every unknown
//! key an error (a typo must not silently fall back to a default).

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use serde::{Deserialize, Serialize};

use crate::env::Environment;
use crate::env::registry::{self, EnvInfo, Visit};
use crate::gigpo::AlgorithmConfig;
use crate::grpo::GrpoConfig;
use crate::policy::{Policy, Trainable};

/// A whole inner-run configuration (`derl train --config FILE.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of everything random in the run (policy init, task draws, sampling).
    pub seed: u64,
    /// Stop (with an error) after this many seconds of wall time; 0 = no cap.
    pub wall_time_limit_s: f64,
    /// An external inner trainer (`derl run` only): the program and its
    /// arguments, run once per inner run instead of the built-in GRPO
    /// trainer (the contract: `outer::external`, docs/derl-run.md). Empty:
    /// the built-in trainer.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub command: Vec<String>,
    /// The directory `command` runs in; `derl run` resolves a relative one
    /// against the run config's directory, which is also the default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub workdir: Option<PathBuf>,
    /// The environment.
    pub env: EnvConfig,
    /// The policy network: the keys of the environment's policy (for the
    /// action-scoring MLP: `hidden`), checked against it by
    /// [`TrainConfig::validate`] and filled in by [`TrainConfig::resolved`].
    pub policy: toml::Table,
    /// GRPO.
    pub grpo: GrpoConfig,
    /// The advantage estimator (`[algorithm]`, verl's names): GRPO's by
    /// default, or GiGPO's. Left out of the written config when default.
    #[serde(skip_serializing_if = "AlgorithmConfig::is_default")]
    pub algorithm: AlgorithmConfig,
    /// Evaluation.
    pub eval: EvalConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 0,
            wall_time_limit_s: 0.0,
            command: Vec::new(),
            workdir: None,
            env: EnvConfig::default(),
            policy: toml::Table::new(),
            grpo: GrpoConfig::default(),
            algorithm: AlgorithmConfig::default(),
            eval: EvalConfig::default(),
        }
    }
}

/// `[env]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Environment name (`derl train --env` overrides it); see
    /// [`crate::env::registry::NAMES`].
    pub name: String,
    /// Steps per episode, at most the environment's horizon; unset: the
    /// environment's default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub horizon: Option<usize>,
    /// The seen families training tasks are drawn from; empty: all of them.
    /// `derl run`'s leave-one-family-out validation sets it per inner run.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub train_families: Vec<String>,
    /// The seen families validation tasks are drawn from; empty: all of them.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub validation_families: Vec<String>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            name: registry::DEFAULT.into(),
            horizon: None,
            train_families: Vec::new(),
            validation_families: Vec::new(),
        }
    }
}

impl EnvConfig {
    /// The horizon of a run in `env`: the configured one or the environment's default.
    pub fn horizon_in(&self, env: &EnvInfo) -> usize {
        self.horizon.unwrap_or(env.default_horizon)
    }

    /// Checks `train_families` and `validation_families` against the seen
    /// families of `env`: known names, each once.
    pub fn check_families(&self, env: &EnvInfo) -> Result<(), String> {
        for (key, list) in [
            ("train_families", &self.train_families),
            ("validation_families", &self.validation_families),
        ] {
            for (i, f) in list.iter().enumerate() {
                if !env.seen_families.contains(&f.as_str()) {
                    let known = if env.seen_families.is_empty() {
                        format!("`{}` has no task families to choose from", env.name)
                    } else {
                        format!(
                            "expected one of the seen families of `{}`: {}",
                            env.name,
                            env.seen_families.join(", ")
                        )
                    };
                    return Err(format!(
                        "env.{key}: `{f}` is not a seen family; {known} (test families are never trained or validated on)"
                    ));
                }
                if list[..i].contains(f) {
                    return Err(format!("env.{key}: `{f}` is listed twice"));
                }
            }
        }
        Ok(())
    }
}

/// Parses `table` as the `[policy]` section of `P`, with its defaults, and
/// checks its values.
fn policy_config<P: Trainable>(table: &toml::Table) -> Result<P::Config, String> {
    let cfg = P::Config::deserialize(toml::Value::Table(table.clone()))
        .map_err(|e| format!("policy: {e}"))?;
    P::check_config(&cfg)?;
    Ok(cfg)
}

/// Checks `[policy]` against the environment's policy and returns it with
/// every default written out.
struct ResolvePolicy<'a>(&'a toml::Table);

impl Visit for ResolvePolicy<'_> {
    type Output = Result<toml::Table, String>;
    fn visit<E: Environment, P: Policy<E>>(self, _: &E) -> Self::Output {
        let cfg = policy_config::<P>(self.0)?;
        match toml::Value::try_from(&cfg) {
            Ok(toml::Value::Table(t)) => Ok(t),
            Ok(_) | Err(_) => Err("policy: the section does not serialise as a table".into()),
        }
    }
}

/// The `[policy]` section parsed for policy `P` (for the trainer).
pub fn policy_section<P: Trainable>(cfg: &TrainConfig) -> Result<P::Config, String> {
    policy_config::<P>(&cfg.policy)
}

/// `[eval]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Validation tasks (the score DERL's outer loop optimises).
    pub validation_tasks: usize,
    /// Index of the first validation task: validation plays tasks
    /// `validation_first .. validation_first + validation_tasks`.
    pub validation_first: u64,
    /// Tasks per test split (L0, L1, L2) in `summary.json`.
    pub test_tasks: usize,
    /// Evaluate with the most likely action instead of sampling.
    pub greedy: bool,
    /// Also evaluate validation every this many iterations (0: only at the end).
    pub every: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            validation_tasks: 128,
            validation_first: 0,
            test_tasks: 200,
            greedy: false,
            every: 0,
        }
    }
}

impl TrainConfig {
    /// Reads and checks a config file; errors name the file, the key and the fix.
    pub fn load(path: &Path) -> Result<TrainConfig> {
        let cfg = TrainConfig::read(path)?;
        cfg.validate()
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Ok(cfg)
    }

    /// Parses a config file without checking values (a caller that overrides
    /// keys, such as `derl train --env`, validates afterwards).
    pub fn read(path: &Path) -> Result<TrainConfig> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow!("cannot read config {}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| {
            anyhow!(
                "{}: invalid config: {e}\n  help: see docs/experiments.md for every key and its default",
                path.display()
            )
        })
    }

    /// Checks values the types cannot: the environment exists, the horizon
    /// fits it, `[policy]` is a valid section for its policy.
    pub fn validate(&self) -> Result<(), String> {
        self.resolved().map(|_| ())
    }

    /// The config with the environment's defaults written out (`env.horizon`,
    /// every `[policy]` key): what a run directory's `config.toml` records.
    pub fn resolved(&self) -> Result<TrainConfig, String> {
        let env = registry::info(&self.env.name).map_err(|e| format!("env.name: {e}"))?;
        let horizon = self.env.horizon_in(&env);
        if horizon == 0 || horizon > env.max_horizon {
            return Err(format!(
                "env.horizon = {horizon} must be between 1 and {} (the horizon of `{}`)",
                env.max_horizon, env.name
            ));
        }
        self.env.check_families(&env)?;
        let policy = registry::with_env(env.name, ResolvePolicy(&self.policy))??;
        self.check_values()?;
        let mut out = self.clone();
        out.env.horizon = Some(horizon);
        out.policy = policy;
        Ok(out)
    }

    fn check_values(&self) -> Result<(), String> {
        if !(self.wall_time_limit_s.is_finite() && self.wall_time_limit_s >= 0.0) {
            return Err("wall_time_limit_s must be a number >= 0 (0 = no limit)".into());
        }
        if self.command.first().is_some_and(|p| p.trim().is_empty()) {
            return Err(
                "command = [\"\", ...]: the first element is the program to run, e.g. [\"python3\", \"train.py\"]".into(),
            );
        }
        if self.eval.validation_tasks == 0 || self.eval.test_tasks == 0 {
            return Err("eval.validation_tasks and eval.test_tasks must be at least 1".into());
        }
        if self
            .eval
            .validation_first
            .checked_add(self.eval.validation_tasks as u64)
            .is_none()
        {
            return Err(format!(
                "eval.validation_first = {} is too large: the last validation task index overflows",
                self.eval.validation_first
            ));
        }
        self.algorithm.validate()?;
        self.grpo.validate()
    }

    /// The resolved config as TOML (written into every run directory).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_errors_and_defaults_fill_in() {
        let e = toml::from_str::<TrainConfig>("[grpo]\nnum_generation = 4\n").unwrap_err();
        assert!(e.to_string().contains("num_generation"), "{e}");
        let c: TrainConfig = toml::from_str("seed = 3\n[grpo]\nbeta = 0.0\n").unwrap();
        assert_eq!(c.seed, 3);
        assert_eq!(c.grpo.beta, 0.0);
        assert_eq!(
            c.grpo.num_generations,
            GrpoConfig::default().num_generations
        );
        let back: TrainConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn the_environment_decides_names_horizons_and_policy_keys() {
        let r = TrainConfig::default().resolved().unwrap();
        let info = registry::info(registry::DEFAULT).unwrap();
        assert_eq!(r.env.horizon, Some(info.default_horizon));
        assert!(r.policy.contains_key("hidden"), "{:?}", r.policy);
        assert_eq!(toml::from_str::<TrainConfig>(&r.to_toml()).unwrap(), r);
        let cfg = |text: &str| toml::from_str::<TrainConfig>(text).unwrap();
        let e = cfg("[env]\nname = \"alfworld\"\n").validate().unwrap_err();
        assert!(
            e.starts_with("env.name") && e.contains(registry::DEFAULT),
            "{e}"
        );
        let e = cfg(&format!("[env]\nhorizon = {}\n", info.max_horizon + 1))
            .validate()
            .unwrap_err();
        assert!(e.contains("env.horizon"), "{e}");
        let e = cfg("[policy]\nhiden = [8]\n").validate().unwrap_err();
        assert!(e.contains("hiden"), "{e}");
        let e = cfg("[policy]\nhidden = [8, 0]\n").validate().unwrap_err();
        assert!(e.contains("policy.hidden"), "{e}");
    }
}
