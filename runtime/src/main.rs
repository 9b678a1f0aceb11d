//! The `derl` binary: train a policy under a reward file in an environment,
//! evaluate a trained policy, look at generated tasks, or run bi-level DERL.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::{CommandFactory, Parser, Subcommand};

use derl_runtime::config::TrainConfig;
use derl_runtime::env::{self, Environment, Episode, Visit};
use derl_runtime::output;
use derl_runtime::policy::Policy;
use derl_runtime::reward::Reward;
use derl_runtime::rollout::{self, Sampling, SplitScore};
use derl_runtime::rundir;
use derl_runtime::train::{self, TrainError, TrainOptions};

mod report;

use derl_runtime::say;

#[derive(Parser)]
#[command(
    name = "derl",
    version,
    about = "DERL runtime: train and evaluate policies under reward formulas"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train a policy with GRPO under a reward file and evaluate it on L0, L1, L2.
    Train {
        /// Environment (overrides the config's `env.name`; default: the
        /// config's, else the registry's default).
        #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(env::names()))]
        env: Option<String>,
        /// Reward file (`.drl`), e.g. examples/<env>/progress.drl.
        #[arg(long)]
        reward: PathBuf,
        /// Run config (TOML); every key is optional.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seed (overrides the config's `seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Start from this trained policy (a run or policy directory).
        #[arg(long)]
        init: Option<PathBuf>,
        /// Run directory to create.
        #[arg(long)]
        out: PathBuf,
        /// Where the policy keeps what it builds once for many runs (say, a
        /// pre-trained base model); default OUT/cache. Share it between runs.
        #[arg(long)]
        cache: Option<PathBuf>,
        /// Replace the run directory if it already exists.
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Evaluate a trained policy on one split.
    Eval {
        /// A run directory or its `policy/` directory.
        #[arg(long)]
        policy: PathBuf,
        /// Environment (default: the run's `config.toml`, else the registry's default).
        #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(env::names()))]
        env: Option<String>,
        /// A split of the environment: train, validation or a test split (L0, L1, L2).
        #[arg(long)]
        split: String,
        /// Number of tasks.
        #[arg(long, default_value_t = 200)]
        tasks: usize,
        /// Take the most likely action instead of sampling.
        #[arg(long)]
        greedy: bool,
        /// Steps per episode (default: the trained run's `env.horizon`).
        #[arg(long)]
        horizon: Option<usize>,
        /// Sampling temperature (default: the trained run's `grpo.temperature`).
        #[arg(long)]
        temperature: Option<f64>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Aggregate run directories into a markdown table (mean ± std over seeds,
    /// one row per reward file).
    Report {
        /// Run directories written by `derl train`.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
    },
    /// Bi-level DERL: the Meta-Optimizer writes reward formulas, inner GRPO
    /// runs score them, then the final protocol (docs/derl-run.md).
    Run(derl_runtime::outer::RunArgs),
    /// One built-in inner run of `derl run` from a spec file, as a remote
    /// executor (Ray) runs it; writes `result.json` beside the spec.
    #[command(hide = true)]
    InnerRun {
        /// The spec (`inner-run.json`, written by `derl run`).
        #[arg(long)]
        spec: PathBuf,
    },
    /// The evidence over outer seeds: `derl run` directories → one table
    /// (mean ± std over outer × final seeds) with paired bootstrap intervals
    /// of DERL − avg and DERL − outcome on L2 (docs/results.md).
    Results(derl_runtime::evidence::ResultsArgs),
    /// Print a generated task and the scripted oracle's solution.
    Task {
        /// Environment.
        #[arg(long, default_value = env::registry::DEFAULT,
              value_parser = clap::builder::PossibleValuesParser::new(env::names()))]
        env: String,
        /// The split.
        #[arg(long, default_value = "train")]
        split: String,
        /// Task index within the split.
        #[arg(long, default_value_t = 0)]
        index: u64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli).and_then(|()| Ok(output::flush()?)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => output::exit_with(&e),
    }
}

/// What `derl eval` plays a policy with besides the split: the flags, else
/// what the policy was trained with (the `config.toml` of its run directory:
/// `policy` itself or, for a `policy/` directory, its parent).
struct EvalSettings {
    /// Environment name.
    env: String,
    /// Steps per episode (`None`: the environment's default).
    horizon: Option<usize>,
    /// Sampling temperature.
    temperature: f64,
    /// Why the horizon and temperature are unknown (no run config, not both
    /// flags); reported once the policy itself has loaded.
    unknown: Option<String>,
}

fn eval_settings(
    policy: &Path,
    env: Option<String>,
    horizon: Option<usize>,
    temperature: Option<f64>,
) -> Result<EvalSettings> {
    let cfg = run_config_of(policy)?;
    let unknown = (cfg.is_none() && (horizon.is_none() || temperature.is_none())).then(|| {
        format!(
            "{}: no {} of the run that trained this policy, so its horizon and temperature are unknown\n  help: pass --horizon N and --temperature T (and --env NAME)",
            policy.display(),
            train::files::CONFIG
        )
    });
    let temperature = temperature
        .or(cfg.as_ref().map(|c| c.grpo.temperature))
        .unwrap_or(1.0);
    if !(temperature.is_finite() && temperature > 0.0) {
        bail!("--temperature {temperature} must be a number > 0");
    }
    Ok(EvalSettings {
        env: env
            .or_else(|| cfg.as_ref().map(|c| c.env.name.clone()))
            .unwrap_or_else(|| env::registry::DEFAULT.to_string()),
        horizon: horizon.or(cfg.as_ref().and_then(|c| c.env.horizon)),
        temperature,
        unknown,
    })
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Train {
            env,
            reward,
            config,
            seed,
            init,
            out,
            cache,
            force,
            quiet,
        } => {
            let mut cfg = match &config {
                Some(p) => TrainConfig::read(p)?,
                None => TrainConfig::default(),
            };
            if let Some(e) = env {
                cfg.env.name = e;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            cfg.validate().map_err(|e| match &config {
                Some(p) => anyhow::anyhow!("{}: {e}", p.display()),
                None => anyhow::anyhow!("{e}"),
            })?;
            if !cfg.command.is_empty() {
                bail!(
                    "{}: `command` runs an external trainer inside `derl run` ([inner] command); `derl train` trains with the built-in trainer\n  help: remove `command`, or run your trainer directly",
                    config
                        .as_deref()
                        .map_or("config".into(), |p| p.display().to_string())
                );
            }
            let domain = env::info(&cfg.env.name).map_err(anyhow::Error::msg)?.domain;
            let (reward, warnings) = Reward::load(domain, &reward)?;
            for w in warnings {
                eprintln!("{w}");
            }
            rundir::create(&out, rundir::Kind::Train, force, None)?;
            let opts = TrainOptions {
                out: Some(out.clone()),
                init,
                progress: !quiet,
                evaluate_tests: true,
                cache,
                ..TrainOptions::default()
            };
            let result = match train::train(&cfg, &reward, &opts) {
                Ok(r) => r,
                Err(e @ TrainError::NonFinite { .. }) => {
                    bail!(
                        "{e}\n  help: the reward or the learning rate produced a non-finite value; check the formula with `derlc check`"
                    )
                }
                Err(e) => return Err(e.into()),
            };
            let s = &result.summary;
            say!(
                "{}: seed {} validation {:.3}  {}  ({:.1} s wall, {} CPU, {:.0} env steps/s, scoring {:.2}% of the loop)",
                s.reward,
                s.seed,
                s.validation.success,
                s.tests
                    .iter()
                    .map(|t| format!("{} {:.3}", t.split, t.success))
                    .collect::<Vec<_>>()
                    .join("  "),
                s.timings.total_s,
                s.timings
                    .cpu_s
                    .map_or("?".to_string(), |c| format!("{c:.1} s")),
                s.env_steps_per_s,
                100.0 * s.scoring_share
            );
            say!("wrote {}", out.display());
            Ok(())
        }
        Command::Eval {
            policy,
            env,
            split,
            tasks,
            greedy,
            horizon,
            temperature,
            json,
        } => {
            if tasks == 0 {
                bail!("--tasks must be at least 1");
            }
            let settings = eval_settings(&policy, env, horizon, temperature)?;
            let temperature = settings.temperature;
            tch::set_num_threads(1);
            let (score, horizon) = env::with_env(
                &settings.env,
                EvalCmd {
                    policy: &policy,
                    split: &split,
                    tasks,
                    horizon: settings.horizon,
                    sampling: Sampling {
                        temperature,
                        greedy,
                    },
                    unknown: settings.unknown,
                },
            )
            .map_err(anyhow::Error::msg)??;
            if json {
                let mut v = serde_json::to_value(&score)?;
                v["horizon"] = horizon.into();
                v["temperature"] = temperature.into();
                v["greedy"] = greedy.into();
                say!("{}", serde_json::to_string_pretty(&v)?);
            } else {
                say!(
                    "{}: success {:.3} over {} tasks (progress {:.3}; horizon {horizon}, temperature {temperature}{})",
                    score.split,
                    score.success,
                    score.episodes,
                    score.progress,
                    if greedy { ", greedy" } else { "" }
                );
                for (t, s) in &score.by_task {
                    say!("  {t:<20} {s:.3}");
                }
            }
            Ok(())
        }
        Command::Report { runs } => {
            say!("{}", report::table(&runs)?.trim_end());
            Ok(())
        }
        Command::Run(args) => derl_runtime::outer::main(args),
        Command::InnerRun { spec } => derl_runtime::outer::worker::main(&spec),
        Command::Results(args) => {
            say!(
                "{}",
                derl_runtime::evidence::results_command(&args)?.trim_end()
            );
            Ok(())
        }
        Command::Task { env, split, index } => env::with_env(
            &env,
            TaskCmd {
                split: &split,
                index,
            },
        )
        .map_err(anyhow::Error::msg)?,
    }
}

/// A split named on the command line, or a usage error (exit code 2) that
/// lists the environment's splits.
fn parse_split<E: Environment>(env: &E, name: &str) -> env::Split {
    env.split(name).unwrap_or_else(|e| {
        Cli::command()
            .error(
                clap::error::ErrorKind::InvalidValue,
                format!("--split: {e}"),
            )
            .exit()
    })
}

/// The config of the run a policy directory belongs to (`DIR/config.toml`,
/// or `DIR/../config.toml` for a run's `policy/`), when there is one.
fn run_config_of(policy: &Path) -> Result<Option<TrainConfig>> {
    let here = policy.join(train::files::CONFIG);
    let parent = policy.join("..").join(train::files::CONFIG);
    for p in [here, parent] {
        if p.is_file() {
            return TrainConfig::read(&p).map(Some);
        }
    }
    Ok(None)
}

/// `derl eval` in the chosen environment; returns the score and the horizon played.
struct EvalCmd<'a> {
    policy: &'a Path,
    split: &'a str,
    tasks: usize,
    horizon: Option<usize>,
    sampling: Sampling,
    unknown: Option<String>,
}

impl Visit for EvalCmd<'_> {
    type Output = Result<(SplitScore, usize)>;
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> Self::Output {
        let split = parse_split(env, self.split);
        let horizon = self.horizon.unwrap_or(env.default_horizon());
        if horizon == 0 || horizon > env.max_horizon() {
            bail!(
                "--horizon {horizon} must be between 1 and {} (the horizon of `{}`)",
                env.max_horizon(),
                env.name()
            );
        }
        let p = P::load(env, self.policy)?;
        if let Some(why) = self.unknown {
            bail!(why);
        }
        let score = rollout::evaluate(env, &p, split, self.tasks, horizon, self.sampling)?;
        Ok((score, horizon))
    }
}

/// `derl task`: a task and the oracle playing it, step by step.
struct TaskCmd<'a> {
    split: &'a str,
    index: u64,
}

impl Visit for TaskCmd<'_> {
    type Output = Result<()>;
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> Result<()> {
        let split = parse_split(env, self.split);
        let task = env.task(split, self.index);
        let mut ep = env.reset(&task, env.max_horizon());
        say!(
            "{} {split} task {} ({}): {}",
            env.name(),
            self.index,
            env.family(&task),
            env.goal_text(&task)
        );
        say!("{}", env.describe(&task));
        let mut signals = vec![0.0; env.signals().len()];
        let mut actions = Vec::new();
        while !ep.done() {
            let a = env.oracle(&ep);
            ep.admissible(&mut actions);
            if !actions.contains(&a) {
                bail!("the oracle chose an inadmissible action {a:?}");
            }
            let text = ep.action_text(a);
            let before = ep.progress();
            ep.step(a, &mut signals);
            let gained = ep.progress() - before;
            if gained > 0.0 {
                say!(
                    "{:>3}. {text}   [progress {:.2}]",
                    ep.steps(),
                    ep.progress()
                );
            } else {
                say!("{:>3}. {text}", ep.steps());
            }
        }
        say!("success: {}", ep.success());
        Ok(())
    }
}
