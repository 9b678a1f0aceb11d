//! `derl run` configs: TOML, every section optional, every unknown key an error.

use std::path::{Path, PathBuf};

use anyhow::{Result, anyhow};
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::meta::MetaConfig;

/// A whole bi-level run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Seed of the run: Meta-Optimizer init, SFT, sampling, inner seeds.
    pub seed: u64,
    /// The Meta-Optimizer.
    pub meta: MetaConfig,
    /// The outer loop.
    pub outer: OuterConfig,
    /// The inner run every candidate gets (a `derl train` config).
    pub inner: TrainConfig,
    /// The race: stages, promotion, the paired test (docs/derl-run.md).
    pub race: super::race::RaceConfig,
    /// Replaced by `[race]`: set, it is an error that says so.
    #[serde(default, skip_serializing)]
    pub selection: Option<toml::Value>,
    /// The final protocol.
    #[serde(rename = "final")]
    pub final_: FinalConfig,
}

/// What the outer loop scores a candidate by (always on validation tasks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Score {
    /// Validation success at the end of the inner run. Saturates when many
    /// formulas solve validation within the budget: ties are then broken by
    /// discovery order alone.
    Final,
    /// The area under the validation success curve over the inner run
    /// (validation every `outer.eval_every` steps and at the end), normalised
    /// to `[0, 1]`: a formula that teaches faster scores higher.
    Auc,
}

/// `outer.measure`: what a validation evaluation measures, the quantity
/// `outer.score` reads off the built-in trainer's validation curve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Measure {
    /// The share of validation tasks solved (what the tables report).
    #[default]
    Success,
    /// The mean share of each validation task's milestones reached (1 on
    /// success): graded where success is still 0, e.g. on a held-out family
    /// at the search's budget.
    Progress,
}

impl Measure {
    /// Its name in configs, files and `DERL_MEASURE`.
    pub fn name(self) -> &'static str {
        match self {
            Measure::Success => "success",
            Measure::Progress => "progress",
        }
    }
}

/// `[outer]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OuterConfig {
    /// Outer iterations (Meta-Optimizer updates).
    pub iterations: usize,
    /// Formulas sampled per iteration: the outer GRPO group.
    pub candidates: usize,
    /// The search: `false` is DERL (every candidate trains from the same
    /// initial policy), `true` is DERL-pop (each iteration's candidates start
    /// from the previous iteration's best policy).
    pub population: bool,
    /// Inner runs at once; 0 = the number of cores.
    pub workers: usize,
    /// Wall-time cap of one inner run in seconds (0 = none); a run over it scores 0.
    pub inner_time_limit_s: f64,
    /// What a candidate is scored by: `auc` or `final` (validation only).
    pub score: Score,
    /// What validation measures for that score: `success` or `progress`
    /// (the built-in trainer; an external trainer reports its own, told by
    /// `DERL_MEASURE`). The final protocol's table is always success.
    pub measure: Measure,
    /// Validation every this many steps of a candidate's inner run (the
    /// points of the `auc` score; 0 = only at the end, allowed with `final`).
    pub eval_every: usize,
    /// Replaced by `race.stages` (its first stage is the seeds every
    /// proposal gets): set, it is an error that says so.
    #[serde(default, skip_serializing)]
    pub inner_seeds: Option<usize>,
    /// The references: reward files (relative to the config file) that race
    /// from the first stage on exactly the seeds and tasks the proposals
    /// get. The pick is never worse than the best of them on validation
    /// (docs/derl-run.md: *improve my reward* and *find a reward*).
    pub references: Vec<PathBuf>,
    /// What the search validates on: `held-out-family` (each inner run of
    /// the race trains on the seen families but one and is scored on that
    /// one, rotating over the race's blocks) or `seen` (trains and validates
    /// on every seen family). Unset: `held-out-family` where the environment
    /// has at least three seen families, else `seen` (docs/derl-run.md).
    /// The final protocol always trains on every seen family.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub validation: Option<Validation>,
    /// Where inner runs execute: `local` (threads of this process, external
    /// commands as child processes) or `ray` (one task per inner run on the
    /// Ray cluster at `ray_address`; docs/scale-out.md).
    pub executor: Executor,
    /// `executor = "ray"`: the cluster's address (`HOST:PORT` of its GCS, as
    /// `ray start --head` prints it, or `auto`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ray_address: Option<String>,
    /// `executor = "ray"`: CPUs each inner run asks for (Ray runs no more at
    /// once than the cluster's CPUs allow).
    pub ray_num_cpus: f64,
    /// `executor = "ray"`: GPUs each inner run asks for.
    pub ray_num_gpus: f64,
    /// `executor = "ray"`: the Python that runs the driver (`derl.ray_driver`,
    /// from the `derl` package, with `ray` installed); empty: `python3` of
    /// the active virtualenv, else on PATH.
    pub ray_python: String,
}

/// `outer.validation`: what the search's inner runs are scored on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Validation {
    /// Leave one family out: train on the seen families but one, validate
    /// on it (model selection under distribution shift).
    HeldOutFamily,
    /// Train and validate on the seen families.
    Seen,
}

/// Seen families an environment needs for `held-out-family` by default
/// (with two, each inner run would train on one family).
pub const HELD_OUT_DEFAULT_MIN_FAMILIES: usize = 3;

/// Where inner runs execute.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Executor {
    /// Threads of `derl run` (`outer.workers` at once).
    #[default]
    Local,
    /// Tasks on an existing Ray cluster.
    Ray,
}

impl Default for OuterConfig {
    fn default() -> Self {
        OuterConfig {
            iterations: 4,
            candidates: 8,
            population: false,
            workers: 0,
            inner_time_limit_s: 120.0,
            score: Score::Auc,
            measure: Measure::Success,
            eval_every: 5,
            inner_seeds: None,
            references: vec!["outcome.drl".into()],
            validation: None,
            executor: Executor::Local,
            ray_address: None,
            ray_num_cpus: 1.0,
            ray_num_gpus: 0.0,
            ray_python: String::new(),
        }
    }
}

/// `[final]`: retrain the best formula and the baselines under one protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FinalConfig {
    /// Run the final protocol at all.
    pub enabled: bool,
    /// Seeds per row (the paper's protocol wants at least 3).
    pub seeds: usize,
    /// Fixes the final seeds: `first_seed .. first_seed + seeds` in every
    /// outer seed. Absent (the default), they follow the run's seed (see
    /// [`RunConfig::final_seeds`]), so the runs of several outer seeds are
    /// distinct runs of every row.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_seed: Option<u64>,
    /// The longer budget: `grpo.max_steps` of each final run (0 = twice the inner one).
    pub max_steps: usize,
    /// Tasks per test split (L0, L1, L2).
    pub test_tasks: usize,
    /// Wall-time cap of one final run (0 = none).
    pub time_limit_s: f64,
    /// Baseline reward files, relative to the config file.
    pub baselines: Vec<PathBuf>,
    /// A reward file (relative to the config file) trained as the `GiGPO`
    /// row: from scratch with GiGPO's advantages (`[inner.algorithm]` with
    /// `adv_estimator = "gigpo"`; its `gamma` and `[gigpo]` keys apply).
    /// The paper's row is `outcome.drl`; absent = no GiGPO row.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gigpo: Option<PathBuf>,
}

/// The first final seed of outer seed 0 (see [`RunConfig::final_seeds`]).
pub const FINAL_SEED_BASE: u64 = 1000;

impl Default for FinalConfig {
    fn default() -> Self {
        FinalConfig {
            enabled: true,
            seeds: 3,
            first_seed: None,
            max_steps: 0,
            test_tasks: 200,
            time_limit_s: 0.0,
            baselines: vec!["outcome.drl".into(), "avg.drl".into()],
            gigpo: None,
        }
    }
}

impl RunConfig {
    /// Reads a config; relative baseline paths are resolved against the
    /// file's directory. Errors name the file and the key.
    pub fn load(path: &Path) -> Result<RunConfig> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow!("cannot read run config {}: {e}", path.display()))?;
        let mut cfg: RunConfig = toml::from_str(&text).map_err(|e| {
            anyhow!(
                "{}: invalid run config: {e}\n  help: see docs/derl-run.md for every key and its default",
                path.display()
            )
        })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let f = &mut cfg.final_;
        let refs = cfg.outer.references.iter_mut();
        for b in f.baselines.iter_mut().chain(f.gigpo.as_mut()).chain(refs) {
            if b.is_relative() {
                *b = base.join(&*b);
            }
        }
        if !cfg.inner.command.is_empty() {
            // An external trainer runs where the config is (or in its
            // `workdir`, relative to the config), from any directory and
            // after a resume: the run directory's config.toml records it
            // absolute.
            let dir = match &cfg.inner.workdir {
                Some(w) => base.join(w),
                None => base.to_path_buf(),
            };
            let dir = if dir.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                dir
            };
            cfg.inner.workdir = Some(dir.canonicalize().map_err(|e| {
                anyhow!(
                    "{}: inner.workdir {}: {e}\n  help: `workdir` is the directory `command` runs in, relative to the config file",
                    path.display(),
                    dir.display()
                )
            })?);
        }
        cfg.validate()
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        Ok(cfg)
    }

    /// Checks values the types cannot; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.meta.validate()?;
        self.inner.validate().map_err(|e| format!("inner.{e}"))?;
        let o = &self.outer;
        if o.iterations == 0 {
            return Err("outer.iterations must be at least 1".into());
        }
        if o.candidates < 2 {
            return Err(format!(
                "outer.candidates = {}: a GRPO group needs at least 2 formulas",
                o.candidates
            ));
        }
        if !(o.inner_time_limit_s.is_finite() && o.inner_time_limit_s >= 0.0) {
            return Err("outer.inner_time_limit_s must be a number >= 0 (0 = no limit)".into());
        }
        if o.score == Score::Auc && o.eval_every == 0 {
            return Err(
                "outer.eval_every = 0 leaves the `auc` score one point: set it to at least 1 (validation every N inner steps) or use score = \"final\"".into(),
            );
        }
        if let Some(n) = o.inner_seeds {
            return Err(format!(
                "outer.inner_seeds = {n}: the race replaced it: set race.stages (its first stage is the seeds every proposal gets, e.g. [{n}, 3, 5]; docs/derl-run.md)"
            ));
        }
        if o.references.is_empty() {
            return Err(
                "outer.references is empty: the race needs at least one reference, e.g. [\"outcome.drl\"] (the outcome-only reward)".into(),
            );
        }
        self.check_validation()?;
        if o.executor == Executor::Ray {
            if o.ray_address.as_deref().is_none_or(|a| a.trim().is_empty()) {
                return Err(
                    "outer.executor = \"ray\" needs outer.ray_address: the cluster's HOST:PORT as `ray start --head` prints it (docs/scale-out.md)".into(),
                );
            }
            let amount = |x: f64| x.is_finite() && x >= 0.0;
            if !amount(o.ray_num_cpus) || !amount(o.ray_num_gpus) {
                return Err(
                    "outer.ray_num_cpus and outer.ray_num_gpus must be numbers >= 0".into(),
                );
            }
        } else if o.ray_address.is_some() {
            return Err(
                "outer.ray_address is set but outer.executor is \"local\": set executor = \"ray\" to use the cluster, or remove ray_address".into(),
            );
        }
        if self.selection.is_some() {
            return Err(
                "[selection] was replaced by the race: remove it; [race] sets the stages that retrain the best entries on more seeds (docs/derl-run.md)".into(),
            );
        }
        self.race.validate()?;
        let f = &self.final_;
        if f.enabled && f.seeds == 0 {
            return Err("final.seeds must be at least 1 (the protocol wants 3)".into());
        }
        if f.test_tasks == 0 {
            return Err("final.test_tasks must be at least 1".into());
        }
        if !(f.time_limit_s.is_finite() && f.time_limit_s >= 0.0) {
            return Err("final.time_limit_s must be a number >= 0 (0 = no limit)".into());
        }
        Ok(())
    }

    /// `outer.validation`, or the environment's default when unset.
    pub fn validation(&self) -> Validation {
        let seen = crate::env::info(&self.inner.env.name).map_or(0, |e| e.seen_families.len());
        self.outer
            .validation
            .unwrap_or(if seen >= HELD_OUT_DEFAULT_MIN_FAMILIES {
                Validation::HeldOutFamily
            } else {
                Validation::Seen
            })
    }

    fn check_validation(&self) -> Result<(), String> {
        if self.validation() != Validation::HeldOutFamily {
            return Ok(());
        }
        let env = crate::env::info(&self.inner.env.name)?;
        if env.seen_families.len() < 2 {
            return Err(format!(
                "outer.validation = \"held-out-family\" needs at least two seen task families; `{}` has {}: set outer.validation = \"seen\"",
                env.name,
                env.seen_families.len()
            ));
        }
        for (key, list) in [
            ("train_families", &self.inner.env.train_families),
            ("validation_families", &self.inner.env.validation_families),
        ] {
            if !list.is_empty() {
                return Err(format!(
                    "inner.env.{key} is set, but outer.validation = \"held-out-family\" chooses the families of every inner run: remove it, or set outer.validation = \"seen\" to train and validate on the families you list"
                ));
            }
        }
        Ok(())
    }

    /// The resolved config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// The inner runs' environment (`[inner.env] name`).
    pub fn env(&self) -> Result<crate::env::EnvInfo> {
        crate::env::info(&self.inner.env.name).map_err(|e| anyhow!("inner.env.name: {e}"))
    }

    /// The reward domain of the inner runs' environment.
    pub fn domain(&self) -> Result<&'static str> {
        Ok(self.env()?.domain)
    }

    /// The final protocol's seeds: `final.first_seed ..` when the config
    /// fixes them; else `final.seeds` seeds of the run's (outer) seed `s`,
    /// `1000 + seeds * s ..` — outer seed 0 keeps the 1000, 1001, 1002 of
    /// the fixed protocol before, and outer seeds 0..4 get fifteen distinct
    /// seeds. Every row of one run shares them (its comparisons are paired).
    pub fn final_seeds(&self) -> Vec<u64> {
        let n = self.final_.seeds as u64;
        let first = self
            .final_
            .first_seed
            .unwrap_or_else(|| FINAL_SEED_BASE.wrapping_add(n.wrapping_mul(self.seed)));
        (0..n).map(|k| first.wrapping_add(k)).collect()
    }

    /// `grpo.max_steps` of a final run (and of the race's last-stage
    /// blocks): `final.max_steps`, or twice the inner runs' when 0.
    pub fn final_max_steps(&self) -> usize {
        if self.final_.max_steps > 0 {
            self.final_.max_steps
        } else {
            2 * self.inner.grpo.max_steps
        }
    }

    /// Inner runs at once.
    pub fn workers(&self) -> usize {
        if self.outer.workers > 0 {
            self.outer.workers
        } else {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_are_errors_and_sections_nest() {
        let e = toml::from_str::<RunConfig>("[outer]\ncandidate = 4\n").unwrap_err();
        assert!(e.to_string().contains("candidate"), "{e}");
        let e = toml::from_str::<RunConfig>("[inner.grpo]\nmax_step = 4\n").unwrap_err();
        assert!(e.to_string().contains("max_step"), "{e}");
        let c: RunConfig =
            toml::from_str("seed = 2\n[inner.grpo]\nmax_steps = 5\n[final]\nseeds = 3\n").unwrap();
        assert_eq!(c.inner.grpo.max_steps, 5);
        assert_eq!(c.outer.candidates, 8);
        let back: RunConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
        let bad = RunConfig {
            outer: OuterConfig {
                candidates: 1,
                ..OuterConfig::default()
            },
            ..RunConfig::default()
        };
        assert!(bad.validate().unwrap_err().contains("outer.candidates"));
        // The default scores by AUC over validation every 5 steps.
        assert_eq!(c.outer.score, Score::Auc);
        let e = toml::from_str::<RunConfig>("[outer]\nscore = \"best\"\n").unwrap_err();
        assert!(e.to_string().contains("auc"), "{e}");
        let c: RunConfig = toml::from_str("[outer]\neval_every = 0\n").unwrap();
        assert!(c.validate().unwrap_err().contains("outer.eval_every"));
        let c: RunConfig = toml::from_str("[outer]\neval_every = 0\nscore = \"final\"\n").unwrap();
        assert!(c.validate().is_ok());
        let c: RunConfig = toml::from_str("[selection]\nseeds = 0\n").unwrap();
        assert!(c.validate().unwrap_err().contains("replaced by the race"));
        let c: RunConfig = toml::from_str("[outer]\ninner_seeds = 2\n").unwrap();
        assert!(c.validate().unwrap_err().contains("race.stages"));
        let c: RunConfig = toml::from_str("[race]\nstages = [3, 2]\n").unwrap();
        assert!(c.validate().unwrap_err().contains("race.stages"));
        // The Ray executor needs its cluster; an address alone is a mistake.
        let c: RunConfig = toml::from_str("[outer]\nexecutor = \"ray\"\n").unwrap();
        assert!(c.validate().unwrap_err().contains("outer.ray_address"));
        let c: RunConfig = toml::from_str("[outer]\nray_address = \"127.0.0.1:6379\"\n").unwrap();
        assert!(c.validate().unwrap_err().contains("executor"));
        let e = toml::from_str::<RunConfig>("[outer]\nexecutor = \"slurm\"\n").unwrap_err();
        assert!(e.to_string().contains("ray"), "{e}");
        let c: RunConfig = toml::from_str(
            "[outer]\nexecutor = \"ray\"\nray_address = \"127.0.0.1:6379\"\n[inner]\ncommand = [\"python3\", \"t.py\"]\n",
        )
        .unwrap();
        assert!(c.validate().is_ok());
        assert_eq!(toml::from_str::<RunConfig>(&c.to_toml()).unwrap(), c);
    }

    /// `outer.validation` defaults by the environment's seen families, and
    /// the combinations that cannot work are errors naming the key.
    #[test]
    fn validation_defaults_to_held_out_family_where_there_are_families() {
        let cfg = |t: &str| toml::from_str::<RunConfig>(t).unwrap();
        let in_env =
            |name: &str, rest: &str| cfg(&format!("{rest}\n[inner.env]\nname = \"{name}\"\n"));
        for name in crate::env::names() {
            let n = crate::env::info(name).unwrap().seen_families.len();
            let c = in_env(name, "");
            let want = if n >= HELD_OUT_DEFAULT_MIN_FAMILIES {
                Validation::HeldOutFamily
            } else {
                Validation::Seen
            };
            assert_eq!(c.validation(), want, "{name}");
            assert!(c.validate().is_ok(), "{name}");
            let held = in_env(name, "[outer]\nvalidation = \"held-out-family\"");
            assert_eq!(held.validate().is_ok(), n >= 2, "{name}");
        }
        let c = cfg("[outer]\nmeasure = \"progress\"\n");
        assert_eq!(c.outer.measure, Measure::Progress);
        assert_eq!(cfg("").outer.measure, Measure::Success);
        let e = toml::from_str::<RunConfig>("[outer]\nmeasure = \"reward\"\n").unwrap_err();
        assert!(e.to_string().contains("progress"), "{e}");
        let c = cfg("[outer]\nvalidation = \"seen\"\n");
        assert_eq!(c.validation(), Validation::Seen);
        assert_eq!(toml::from_str::<RunConfig>(&c.to_toml()).unwrap(), c);
        let e = toml::from_str::<RunConfig>("[outer]\nvalidation = \"unseen\"\n").unwrap_err();
        assert!(e.to_string().contains("held-out-family"), "{e}");
        // The default environment has four seen families; the search
        // chooses an inner run's families, so a list of the user's conflicts.
        let seen = crate::env::info(crate::env::registry::DEFAULT)
            .unwrap()
            .seen_families;
        assert_eq!(cfg("").validation(), Validation::HeldOutFamily, "{seen:?}");
        let c = cfg(&format!(
            "[inner.env]\ntrain_families = [\"{}\"]\n",
            seen[0]
        ));
        let e = c.validate().unwrap_err();
        assert!(
            e.contains("inner.env.train_families") && e.contains("seen"),
            "{e}"
        );
        let seen_mode = "[outer]\nvalidation = \"seen\"\n[inner.env]\n";
        let c = cfg(&format!("{seen_mode}train_families = [\"{}\"]\n", seen[0]));
        assert!(c.validate().is_ok());
        // Unknown (or test) families are refused with the seen ones listed.
        let c = cfg(&format!(
            "{seen_mode}validation_families = [\"no_such_family\"]\n"
        ));
        let e = c.validate().unwrap_err();
        assert!(e.contains("no_such_family") && e.contains(seen[1]), "{e}");
        let c = cfg(&format!(
            "{seen_mode}train_families = [\"{0}\", \"{0}\"]\n",
            seen[0]
        ));
        assert!(c.validate().unwrap_err().contains("twice"));
    }

    /// Five outer seeds give fifteen distinct final runs per row; a config
    /// that fixes `final.first_seed` keeps one set in every outer seed (and
    /// writes it back into the run directory's config).
    #[test]
    fn final_seeds_follow_the_outer_seed_unless_fixed() {
        let mut seeds = std::collections::BTreeSet::new();
        for s in 0..5 {
            let c = RunConfig {
                seed: s,
                ..RunConfig::default()
            };
            let f = c.final_seeds();
            assert_eq!(f.len(), 3);
            seeds.extend(f);
        }
        assert_eq!(seeds.len(), 15);
        assert_eq!(RunConfig::default().final_seeds(), [1000, 1001, 1002]);
        let c: RunConfig = toml::from_str("seed = 3\n[final]\nfirst_seed = 1000\n").unwrap();
        assert_eq!(c.final_seeds(), [1000, 1001, 1002]);
        assert!(c.to_toml().contains("first_seed = 1000"), "{}", c.to_toml());
        let c: RunConfig = toml::from_str("seed = 3\n[final]\nseeds = 2\n").unwrap();
        assert_eq!(c.final_seeds(), [1006, 1007]);
        assert!(!c.to_toml().contains("first_seed"));
    }
}
