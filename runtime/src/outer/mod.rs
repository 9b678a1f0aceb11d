//! `derl run`: the bi-level DERL loop.
//!
//! SFT warm start → per outer iteration: sample `outer.candidates` formulas
//! under the automaton's masks, check each (a rejected formula scores 0 and
//! stays in the group; a formula whose canonical form was already scored
//! reuses that score), train the rest in parallel (each inner run capped in
//! wall time; failures score 0), update the Meta-Optimizer with GRPO on the
//! validation scores, checkpoint → the final protocol (the best formula and
//! the baselines retrained for a longer budget over several seeds, evaluated
//! on L0/L1/L2) → `results.md`, `results.json`, plots.
//!
//! The run directory layout and resume semantics are in `docs/derl-run.md`.
//!
//! - [`config`]: the TOML run config;
//! - [`executor`]: where inner runs execute (local threads or Ray);
//! - [`exec`]: the local executor: parallel inner runs, failure capture,
//!   per-run `result.json`;
//! - [`task`]: an inner run as a self-contained command;
//! - [`external`]: the contract of external inner trainers (`[inner] command`);
//! - [`worker`]: the built-in inner run as a command (`derl inner-run`);
//! - [`ray`]: the Ray executor's driver protocol;
//! - [`failures`]: failed inner runs counted; a phase that only failed stops the run;
//! - [`fsx`]: atomic writes;
//! - [`race`]: the search's statistics: entries on common blocks, paired elimination, elitism;
//! - [`results`]: the final table;
//! - [`plots`]: PNG plots.

pub mod config;
pub mod exec;
pub mod executor;
pub mod external;
pub mod failures;
pub mod fsx;
pub mod pick;
pub mod plots;
pub mod race;
pub mod ray;
pub mod results;
pub mod search;
pub mod task;
pub mod worker;

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::meta::MetaOptimizer;
use crate::meta::corpus::{self, CorpusStats};
use crate::reward::Reward;
use config::RunConfig;
use exec::{Event, InnerRecord, Job, Status};
use executor::Executor;
pub use search::{Candidate, Fate, IterationRecord, Start};

/// Files and folders of a run directory.
pub mod files {
    /// The resolved config.
    pub const CONFIG: &str = "config.toml";
    /// Every log event, one JSON object per line (appended, flushed).
    pub const EVENTS: &str = "events.jsonl";
    /// Names the latest complete checkpoint (written atomically last).
    pub const LATEST: &str = "LATEST";
    /// Checkpoint folders, `checkpoints/iter-NNN/`.
    pub const CHECKPOINTS: &str = "checkpoints";
    /// The state inside a checkpoint.
    pub const STATE: &str = "state.json";
    /// The Meta-Optimizer inside a checkpoint.
    pub const META: &str = "meta";
    /// Inner runs, `iterations/iter-NNN/cand-KK/seed-J/`.
    pub const ITERATIONS: &str = "iterations";
    /// Before the race: the baselines scored as search candidates,
    /// `reference/NAME/seed-J/` (recognised in older run directories).
    pub const REFERENCE: &str = "reference";
    /// Before the race: selection-stage runs (older run directories).
    pub const SELECTION: &str = "selection";
    /// Before the race: the selection stage's record (older run directories).
    pub const SELECTION_JSON: &str = "selection.json";
    /// The race's inner runs, `race/eNNN/seed-B/` (DERL-pop:
    /// `race/round-RRR/eNNN/seed-B/`).
    pub const RACE: &str = "race";
    /// The race: every entry's per-block scores, every stage and
    /// elimination with its statistic, the pick.
    pub const RACE_JSON: &str = "race.json";
    /// Final-protocol runs, `final/ROW/seed-S/`.
    pub const FINAL: &str = "final";
    /// Every scored candidate, best first.
    pub const LEADERBOARD: &str = "leaderboard.json";
    /// The results table (markdown).
    pub const RESULTS_MD: &str = "results.md";
    /// The results (JSON).
    pub const RESULTS_JSON: &str = "results.json";
    /// PNG plots.
    pub const PLOTS: &str = "plots";
    /// What the inner runs' policy builds once for all of them (a base model).
    pub const CACHE: &str = "cache";
}

/// `derl run` arguments (the binary forwards them here).
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Run config (TOML), e.g. examples/<env>/quick.toml.
    #[arg(required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Run directory to create.
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the run in this directory from its last checkpoint.
    #[arg(long, conflicts_with_all = ["config", "out", "seed", "force", "env"])]
    pub resume: Option<PathBuf>,
    /// Seed (overrides the config's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Environment (overrides the config's `inner.env.name`).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(crate::env::names()))]
    pub env: Option<String>,
    /// Replace the run directory if it already exists.
    #[arg(long)]
    pub force: bool,
    /// No progress bars and no log lines on the terminal (files are still written).
    #[arg(long)]
    pub quiet: bool,
    /// Log lines as JSON on stdout (one object per line) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What the SFT warm start did.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SftReport {
    /// The corpus.
    pub corpus: CorpusStats,
    /// Mean loss over the last 10% of steps.
    pub loss: f64,
    /// Samples drawn after SFT, before any GRPO step, to measure acceptance.
    pub checked: usize,
    /// Share of those the checker accepted.
    pub acceptance: f64,
    /// Share of the family formulas drawn that the corpus kept.
    pub draw_acceptance: f64,
    /// Wall seconds.
    pub seconds: f64,
}

/// The best formula so far.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Best {
    /// Iteration it was sampled in.
    pub iteration: usize,
    /// Index in its group.
    pub index: usize,
    /// Validation success.
    pub score: f64,
    /// The formula text.
    pub text: String,
    /// Its inner run's policy, relative to the run directory.
    pub policy: String,
}

/// Everything a resumed run needs besides the Meta-Optimizer's tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunState {
    /// Outer iterations completed.
    pub iterations_done: usize,
    /// The warm start.
    pub sft: SftReport,
    /// Every iteration so far.
    pub history: Vec<IterationRecord>,
    /// The best formula so far, by validation score only (DERL: over the
    /// run; DERL-pop: of the latest iteration, the only comparable scores).
    pub best: Option<Best>,
    /// DERL-pop: the policy the next iteration starts from (relative path).
    pub pop_policy: Option<String>,
    /// How the random streams are derived (they are pure functions of the
    /// seed and the iteration, so this is the whole RNG state).
    pub rng: String,
    /// Baseline reward sources, `(name, text)`, read when the run started.
    pub baselines: Vec<(String, String)>,
    /// The source of the GiGPO row's reward (`final.gigpo`), read when the
    /// run started.
    #[serde(default)]
    pub gigpo: Option<String>,
    /// The race's references as they stood after their first round (the
    /// lines of `validation.png`).
    #[serde(default)]
    pub references: Option<Vec<search::Reference>>,
    /// The references' sources, `(name, text)` (`outer.references`), read
    /// when the run started.
    #[serde(default)]
    pub reference_sources: Vec<(String, String)>,
    /// The race (DERL: one over the run; DERL-pop: one per round, from the
    /// round's start).
    #[serde(default)]
    pub races: Vec<race::Race>,
    /// Wall seconds spent in the run so far, over all attempts.
    pub elapsed_s: f64,
    /// How many times the run was started (1 + resumes).
    pub attempts: usize,
}

/// Derives independent seeds for the run's random streams.
pub fn stream(seed: u64, stream: u64) -> u64 {
    let mix = |mut z: u64| {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    mix(seed ^ mix(stream))
}

/// Terminal and file logging.
pub(crate) struct Log {
    json: bool,
    quiet: bool,
    /// Bars only on a terminal; text lines go to plain stderr otherwise
    /// (indicatif drops `println` on a hidden target).
    tty: bool,
    multi: MultiProgress,
    file: Mutex<std::fs::File>,
    /// Why stdout stopped taking JSON lines.
    stdout_failed: Mutex<Option<crate::output::StdoutError>>,
}

impl Log {
    fn open(dir: &Path, quiet: bool, json: bool) -> Result<Log> {
        let p = dir.join(files::EVENTS);
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&p)
            .with_context(|| format!("opening {}", p.display()))?;
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let multi = if quiet || json || !tty {
            MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
        } else {
            MultiProgress::with_draw_target(ProgressDrawTarget::stderr())
        };
        Ok(Log {
            json,
            quiet,
            tty,
            multi,
            file: Mutex::new(file),
            stdout_failed: Mutex::new(None),
        })
    }

    /// Records `event` (an object with an `event` key) and shows `text`.
    pub(crate) fn event(&self, event: serde_json::Value, text: impl AsRef<str>) {
        let line = event.to_string();
        if let Ok(mut f) = self.file.lock() {
            let _ = writeln!(f, "{line}");
            let _ = f.flush();
        }
        if self.json {
            self.json_line(&line);
        } else if !self.quiet && self.tty {
            let _ = self.multi.println(text.as_ref());
        } else if !self.quiet {
            eprintln!("{}", text.as_ref());
        }
    }

    /// A JSON log line on stdout; after stdout failed once, none (the run
    /// goes on: its files are its product), and [`Log::finish`] reports it.
    fn json_line(&self, line: &str) {
        let Ok(mut failed) = self.stdout_failed.lock() else {
            return;
        };
        if failed.is_none()
            && let Err(e) = crate::output::line(format_args!("{line}"))
        {
            *failed = Some(e);
        }
    }

    /// The stdout failure of the JSON log lines, if any (a closed pipe
    /// exits 0 quietly, see [`crate::output::exit_with`]).
    fn finish(&self) -> Result<()> {
        let failed = self.stdout_failed.lock().ok().and_then(|mut f| f.take());
        match failed {
            Some(e) => Err(e.into()),
            None => Ok(crate::output::flush()?),
        }
    }

    fn bar(&self, len: u64, prefix: &str) -> ProgressBar {
        let b = self.multi.add(ProgressBar::new(len));
        b.set_style(
            ProgressStyle::with_template(
                "{prefix:>8} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_prefix(prefix.to_string());
        b
    }

    fn spinner(&self, msg: String) -> ProgressBar {
        let b = self.multi.add(ProgressBar::new_spinner());
        b.set_style(
            ProgressStyle::with_template("  {spinner} {elapsed:>4} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_spinner()),
        );
        b.set_message(msg);
        b.enable_steady_tick(Duration::from_millis(250));
        b
    }
}

pub(crate) fn short(text: &str, n: usize) -> String {
    if text.chars().count() <= n {
        text.to_string()
    } else {
        let s: String = text.chars().take(n.saturating_sub(1)).collect();
        format!("{s}…")
    }
}

/// Entry point of `derl run`.
pub fn main(args: RunArgs) -> Result<()> {
    // The Meta-Optimizer runs on this thread between inner runs; libtorch's
    // OpenMP pool would otherwise spin against the inner runs for the cores.
    tch::set_num_threads(1);
    let opened = open(&args)?;
    let dir = &opened.dir;
    let cfg = &opened.cfg;
    let log = Log::open(dir, args.quiet, args.json)?;
    let started = Instant::now();
    let (mut state, mut meta) = match opened.start {
        Opened::Resumed(st, m) => {
            log.event(
                json!({"event": "resume", "iterations_done": st.iterations_done}),
                format!(
                    "resuming {} after outer iteration {}",
                    dir.display(),
                    st.iterations_done
                ),
            );
            let mut st = *st;
            st.attempts += 1;
            (st, *m)
        }
        Opened::Fresh(pre) => {
            let fresh_dir = opened.created;
            warm_start(dir, cfg, *pre, &log).inspect_err(|_| {
                // Refused before the first checkpoint: nothing of the run
                // exists yet, so leave no directory behind.
                if fresh_dir {
                    let _ = std::fs::remove_dir_all(dir);
                }
            })?
        }
    };
    let base_elapsed = state.elapsed_s;
    let elapsed = |started: &Instant| base_elapsed + started.elapsed().as_secs_f64();
    prepare_policy(dir, cfg, &log)?;
    search(dir, cfg, &mut state, &mut meta, &log, &|| elapsed(&started))?;
    let executor = Executor::of(cfg, dir);
    let picked = pick::pick(cfg, &state);
    if let Some(p) = &picked {
        log_pick(&log, p);
    }
    pick::write_race_json(dir, cfg, &state, picked.as_ref())?;
    let mut table = None;
    if cfg.final_.enabled {
        let run =
            |jobs: &[Job]| run_with_bars(&log, &executor, jobs, cfg.final_.time_limit_s, "final");
        let t = results::final_protocol(dir, cfg, &state, picked.as_ref(), &run)?;
        let calibration = match &picked {
            Some(p) => Some(results::calibration(dir, cfg, &state, p, &t, &run)?),
            None => None,
        };
        state.elapsed_s = elapsed(&started);
        let tally = failures::of_run(&state, Some(&t));
        results::write(
            dir,
            cfg,
            &state,
            picked.as_ref(),
            &t,
            calibration.as_ref(),
            &tally,
        )?;
        let _ = plots::splits(&dir.join(files::PLOTS), &t);
        log_results(&log, &state, &t);
        table = Some(t);
    }
    state.elapsed_s = elapsed(&started);
    let tally = failures::of_run(&state, table.as_ref());
    log.event(
        json!({"event": "done", "dir": dir.display().to_string(), "elapsed_s": state.elapsed_s,
               "failures": tally}),
        format!(
            "done in {:.1} s (this attempt {:.1} s); wrote {}",
            state.elapsed_s,
            started.elapsed().as_secs_f64(),
            dir.display()
        ),
    );
    // Shown whatever --quiet says: the table's zeros mean less than they seem.
    if let Some(d) = tally.describe() {
        eprintln!(
            "warning: {d}\n  note: a failed run scores 0; events.jsonl and each run's result.json have the details"
        );
    }
    log.finish()
}

/// How a run directory was opened.
enum Opened {
    /// A new run, its configuration checked, nothing trained yet.
    Fresh(Box<Preflight>),
    /// A resumed run at its latest checkpoint.
    Resumed(Box<RunState>, Box<MetaOptimizer>),
}

/// The run directory, its config, and where the run starts.
struct OpenRun {
    dir: PathBuf,
    cfg: RunConfig,
    start: Opened,
    /// The directory was created (or replaced) by this attempt.
    created: bool,
}

/// Reads the config and opens the run directory: a new one only once the
/// config has passed every check that needs no training (the SFT corpus,
/// the baseline files), so a refused config leaves no directory behind.
fn open(args: &RunArgs) -> Result<OpenRun> {
    if let Some(dir) = &args.resume {
        let cfg = resumable(dir)?;
        return Ok(match load_checkpoint(dir, &cfg)? {
            Some((st, m)) => OpenRun {
                dir: dir.clone(),
                cfg,
                start: Opened::Resumed(Box::new(st), Box::new(m)),
                created: false,
            },
            // Killed before the first checkpoint: start over in place.
            None => OpenRun {
                start: Opened::Fresh(Box::new(preflight(&cfg, &dir.join(files::CONFIG))?)),
                dir: dir.clone(),
                cfg,
                created: false,
            },
        });
    }
    let (Some(config), Some(out)) = (&args.config, &args.out) else {
        bail!("`derl run` needs a config and --out DIR, or --resume DIR");
    };
    let mut cfg = RunConfig::load(config)?;
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(name) = &args.env {
        cfg.inner.env.name = name.clone();
        cfg.validate()
            .map_err(|e| anyhow::anyhow!("{} with --env {name}: {e}", config.display()))?;
    }
    let f = &mut cfg.final_;
    for b in f.baselines.iter_mut().chain(f.gigpo.as_mut()) {
        if let Ok(abs) = b.canonicalize() {
            *b = abs;
        }
    }
    let pre = preflight(&cfg, config)?;
    crate::rundir::create(
        out,
        crate::rundir::Kind::Run,
        args.force,
        Some("`derl run --resume DIR` to continue it"),
    )?;
    fsx::write_atomic(&out.join(files::CONFIG), cfg.to_toml().as_bytes())?;
    Ok(OpenRun {
        dir: out.clone(),
        cfg,
        start: Opened::Fresh(Box::new(pre)),
        created: true,
    })
}

/// The config of a run directory to resume, or why it is not one.
fn resumable(dir: &Path) -> Result<RunConfig> {
    use crate::rundir::{Found, Kind};
    let p = dir.join(files::CONFIG);
    match crate::rundir::inspect(dir)? {
        Found::Missing => bail!(
            "--resume {}: no such directory\n  help: pass the --out directory of an earlier `derl run`",
            dir.display()
        ),
        Found::File => bail!(
            "--resume {}: this is a file, not a run directory\n  help: pass the --out directory of an earlier `derl run`",
            dir.display()
        ),
        found if crate::rundir::kind_of(dir) == Some(Kind::Train) => bail!(
            "--resume {}: this is a `derl train` directory (one trained policy), not a `derl run` directory\n  help: --resume continues a bi-level `derl run`; to train again, run `derl train ... --out NEW_DIR`{}",
            dir.display(),
            if matches!(found, Found::Ours(_)) {
                " (or --out it --force)"
            } else {
                ""
            }
        ),
        _ if !p.exists() => bail!(
            "--resume {}: not a `derl run` directory (no {})\n  help: pass the --out directory of an earlier `derl run`",
            dir.display(),
            files::CONFIG
        ),
        _ => RunConfig::load(&p),
    }
}

/// What the inner runs' policy builds once (a base model), before any
/// capped inner run starts; cached, so a resumed run finds it. Logged when
/// it built something, however fast: a tiny base model is ready in under a
/// second on an idle machine.
fn prepare_policy(dir: &Path, cfg: &RunConfig, log: &Log) -> Result<()> {
    let t = Instant::now();
    if let Some(built) = crate::train::prepare(&cfg.inner, &dir.join(files::CACHE))? {
        log.event(
            json!({"event": "prepare", "seconds": t.elapsed().as_secs_f64()}),
            format!(
                "prepared the inner policy (cached in {}) [{:.1} s]",
                built.display(),
                t.elapsed().as_secs_f64()
            ),
        );
    }
    Ok(())
}

/// The outer iterations (race rounds), each checkpointed.
fn search(
    dir: &Path,
    cfg: &RunConfig,
    state: &mut RunState,
    meta: &mut MetaOptimizer,
    log: &Log,
    elapsed: &dyn Fn() -> f64,
) -> Result<()> {
    let outer_bar = log.bar(cfg.outer.iterations as u64, "outer");
    outer_bar.set_position(state.iterations_done as u64);
    while state.iterations_done < cfg.outer.iterations {
        let rec = search::iteration(dir, cfg, state, meta, log)?;
        state.history.push(rec);
        state.iterations_done += 1;
        state.elapsed_s = elapsed();
        save_checkpoint(dir, state, meta)?;
        write_leaderboard(dir, state)?;
        let references = state.references.clone().unwrap_or_default();
        let _ = plots::outer(&dir.join(files::PLOTS), &state.history, &references);
        let _ = plots::race(&dir.join(files::PLOTS), &state.races);
        outer_bar.inc(1);
        let h = state
            .history
            .last()
            .map(|h| (h.best, h.mean, h.diversity))
            .unwrap_or_default();
        outer_bar.set_message(format!(
            "best so far {:.3}",
            state.best.as_ref().map_or(0.0, |b| b.score)
        ));
        log.event(
            json!({"event": "checkpoint", "iteration": state.iterations_done,
                   "best": h.0, "mean": h.1, "diversity": h.2,
                   "best_so_far": state.best.as_ref().map(|b| b.score)}),
            format!(
                "iteration {}: best {:.3} mean {:.3} (new scores); {} distinct formulas, {} duplicates; checkpoint written",
                state.iterations_done, h.0, h.1, h.2.distinct, h.2.duplicates
            ),
        );
    }
    outer_bar.finish_and_clear();
    Ok(())
}

fn log_pick(log: &Log, p: &pick::Pick) {
    log.event(
        json!({"event": "pick", "search": p.search, "winner": p.formula, "kind": p.kind,
               "mean": p.mean, "blocks": p.blocks, "verdict": p.verdict}),
        format!(
            "race: `{}` wins ({:?}, mean {:.3} over {} seeds): {}",
            short(&p.formula, 80),
            p.kind,
            p.mean,
            p.blocks,
            p.verdict
        ),
    );
}

fn log_results(log: &Log, state: &RunState, table: &results::Table) {
    log.event(
        json!({"event": "results", "rows": table.rows.iter().map(|r| {
            let mut row = serde_json::Map::new();
            row.insert("row".into(), json!(r.name));
            for sp in table.tests() {
                row.insert(sp.into(), json!(r.mean(sp)));
            }
            serde_json::Value::Object(row)
        }).collect::<Vec<_>>(),
            "elapsed_s": state.elapsed_s}),
        results::markdown_table(table),
    );
}

/// What a new run needs before its first checkpoint, built and checked
/// before its directory exists: the Meta-Optimizer, its SFT corpus, and the
/// baselines' sources.
struct Preflight {
    meta: MetaOptimizer,
    data: Vec<Vec<derl::automaton::TokenId>>,
    stats: CorpusStats,
    baselines: Vec<(String, String)>,
    references: Vec<(String, String)>,
    gigpo: Option<String>,
}

/// Builds the [`Preflight`] of `cfg` (read from `source`), naming the key
/// and the file when the config cannot work.
fn preflight(cfg: &RunConfig, source: &Path) -> Result<Preflight> {
    let env = cfg.env()?;
    let domain = env.domain;
    let meta = MetaOptimizer::new(domain, &cfg.meta, stream(cfg.seed, 1))?;
    let compiler = corpus::compiler(domain);
    let (data, stats) = corpus::build(
        &meta.automaton,
        &compiler,
        &env.example_rewards,
        cfg.meta.sft_samples,
        cfg.meta.budget,
        cfg.meta.sft_lint_free,
        stream(cfg.seed, 2),
    );
    if data.is_empty() {
        bail!(
            "{}: meta.budget = {}: the SFT corpus is empty: none of the {} formulas drawn{} fits in {} tokens and passes the checker ({} over the budget)\n  help: raise meta.budget (the default is {}) or meta.sft_samples",
            source.display(),
            cfg.meta.budget,
            stats.drawn,
            if cfg.meta.sft_lint_free {
                " (lint-free ones only: meta.sft_lint_free)"
            } else {
                ""
            },
            cfg.meta.budget,
            stats.over_budget,
            crate::meta::MetaConfig::default().budget
        );
    }
    let named = |key: &str, files: &[PathBuf]| -> Result<Vec<(String, String)>> {
        let mut out = Vec::new();
        for b in files {
            let text = read_baseline(domain, key, b)?;
            let name = b
                .file_stem()
                .map_or_else(|| "baseline".into(), |s| s.to_string_lossy().into_owned());
            out.push((name, text));
        }
        Ok(out)
    };
    let baselines = named("final.baselines", &cfg.final_.baselines)?;
    let references = named("outer.references", &cfg.outer.references)?;
    let gigpo = match &cfg.final_.gigpo {
        Some(b) => Some(read_baseline(domain, "final.gigpo", b)?),
        None => None,
    };
    Ok(Preflight {
        meta,
        data,
        stats,
        baselines,
        references,
        gigpo,
    })
}

/// SFT, the acceptance measurement, and checkpoint 0.
fn warm_start(
    dir: &Path,
    cfg: &RunConfig,
    pre: Preflight,
    log: &Log,
) -> Result<(RunState, MetaOptimizer)> {
    let t = Instant::now();
    let Preflight {
        mut meta,
        data,
        stats,
        baselines,
        references,
        gigpo,
    } = pre;
    let compiler = corpus::compiler(cfg.domain()?);
    let mut rng = ChaCha8Rng::seed_from_u64(stream(cfg.seed, 3));
    let loss = meta.sft(&data, &mut rng)?;
    let checked = 200;
    let samples = meta.sample(checked, cfg.meta.temperature, &mut rng);
    let ok = samples
        .iter()
        .filter(|s| {
            corpus::check_formula(&compiler, "<sft>", &s.text)
                .0
                .accepted
        })
        .count();
    let sft = SftReport {
        draw_acceptance: stats.accepted as f64 / stats.drawn.max(1) as f64,
        corpus: stats,
        loss,
        checked,
        acceptance: ok as f64 / checked as f64,
        seconds: t.elapsed().as_secs_f64(),
    };
    log.event(
        json!({"event": "sft", "report": sft}),
        format!(
            "SFT: {} sequences, {} distinct forms ({} kept of {} family formulas drawn + {} examples × {}, {:.1}% of the corpus), loss {:.3}; {:.0}% of samples pass the checker [{:.1} s]",
            sft.corpus.size,
            sft.corpus.distinct,
            sft.corpus.accepted,
            sft.corpus.drawn,
            sft.corpus.examples,
            sft.corpus.example_copies,
            100.0 * sft.corpus.example_share(),
            sft.loss,
            100.0 * sft.acceptance,
            sft.seconds
        ),
    );
    let state = RunState {
        iterations_done: 0,
        sft,
        history: Vec::new(),
        best: None,
        pop_policy: None,
        rng: format!(
            "ChaCha8 streams seeded by splitmix(seed {} ^ splitmix(k)): k=1 model init, 2 corpus, 3 SFT, 100+i sampling of iteration i; race block b (every entry's inner seed on it): stream(seed, 10000 + b)",
            cfg.seed
        ),
        baselines,
        gigpo,
        references: None,
        reference_sources: references,
        races: Vec::new(),
        elapsed_s: t.elapsed().as_secs_f64(),
        attempts: 1,
    };
    save_checkpoint(dir, &state, &meta)?;
    Ok((state, meta))
}

/// Reads a baseline reward file named by config key `key` and compiles it,
/// so a broken baseline fails the run now, not after the outer loop.
fn read_baseline(domain: &str, key: &str, path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path).with_context(|| {
        format!(
            "{key}: cannot read {} (paths are relative to the config file)",
            path.display()
        )
    })?;
    Reward::compile(domain, &path.display().to_string(), &text)?;
    Ok(text)
}

pub(crate) fn checkpoint_name(iteration: usize) -> String {
    format!("iter-{iteration:03}")
}

/// Writes `checkpoints/iter-NNN/` completely, then points `LATEST` at it
/// (atomic rename), then removes older checkpoints: a kill at any moment
/// leaves `LATEST` naming a complete checkpoint.
fn save_checkpoint(dir: &Path, state: &RunState, meta: &MetaOptimizer) -> Result<()> {
    let name = checkpoint_name(state.iterations_done);
    let root = dir.join(files::CHECKPOINTS);
    let ck = root.join(&name);
    if ck.exists() {
        std::fs::remove_dir_all(&ck).with_context(|| format!("removing {}", ck.display()))?;
    }
    meta.save(&ck.join(files::META))?;
    fsx::write_json(&ck.join(files::STATE), state)?;
    fsx::write_atomic(&dir.join(files::LATEST), format!("{name}\n").as_bytes())?;
    if let Ok(rd) = std::fs::read_dir(&root) {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy() != name {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    Ok(())
}

fn load_checkpoint(dir: &Path, cfg: &RunConfig) -> Result<Option<(RunState, MetaOptimizer)>> {
    let latest = dir.join(files::LATEST);
    let Ok(name) = std::fs::read_to_string(&latest) else {
        // Killed before the first checkpoint: start over in place.
        return Ok(None);
    };
    let ck = dir.join(files::CHECKPOINTS).join(name.trim());
    let p = ck.join(files::STATE);
    let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    let state: RunState =
        serde_json::from_str(&text).with_context(|| format!("{}: not a run state", p.display()))?;
    let meta = MetaOptimizer::load(cfg.domain()?, &cfg.meta, &ck.join(files::META))?;
    Ok(Some((state, meta)))
}

/// Runs jobs on `executor` with one outer bar and a spinner per job in flight.
pub(crate) fn run_with_bars(
    log: &Log,
    executor: &Executor,
    jobs: &[Job],
    limit_s: f64,
    what: &str,
) -> Result<Vec<InnerRecord>> {
    let bar = log.bar(jobs.len() as u64, what);
    let mut spinners: HashMap<usize, ProgressBar> = HashMap::new();
    let recs = executor.execute(jobs, limit_s, |ev| match ev {
        Event::Cluster(cluster) => log.event(
            json!({"event": "cluster", "phase": what, "cluster": cluster}),
            format!(
                "  {what}: {} inner runs submitted to the cluster {cluster}",
                jobs.len()
            ),
        ),
        Event::Started(i) => {
            spinners.insert(
                i,
                log.spinner(format!(
                    "{}: {}",
                    jobs[i].label,
                    short(&jobs[i].reward.name, 70)
                )),
            );
        }
        Event::Finished(i, rec) => {
            if let Some(s) = spinners.remove(&i) {
                s.finish_and_clear();
                log.multi.remove(&s);
            }
            bar.inc(1);
            log.event(
                json!({"event": "inner", "phase": what, "label": jobs[i].label,
                       "status": rec.status, "score": rec.score, "seconds": rec.seconds,
                       "reason": rec.reason}),
                match rec.status {
                    Status::Ok => format!(
                        "  {} validation {:.3} ({:.1} s)",
                        jobs[i].label, rec.score, rec.seconds
                    ),
                    _ => format!(
                        "  {} {:?}: scores 0 ({})",
                        jobs[i].label,
                        rec.status,
                        rec.reason.as_deref().unwrap_or("")
                    ),
                },
            );
        }
    });
    // Clear the bars whether or not the executor held up.
    for s in spinners.values() {
        s.finish_and_clear();
        log.multi.remove(s);
    }
    bar.finish_and_clear();
    log.multi.remove(&bar);
    let recs = recs?;
    failures::require_some_ok(what, &recs)?;
    Ok(recs)
}

/// `leaderboard.json`: every trained candidate, best first.
fn write_leaderboard(dir: &Path, state: &RunState) -> Result<()> {
    let mut rows: Vec<serde_json::Value> = Vec::new();
    for h in &state.history {
        for c in &h.candidates {
            if c.fate == Fate::Trained {
                rows.push(json!({"iteration": h.iteration, "candidate": c.index,
                    "score": c.score, "formula": c.report.formatted, "lints": c.report.lints,
                    "range": c.report.range, "start": c.start, "seeds": c.seeds,
                    "scores": c.runs.iter().map(|r| r.score).collect::<Vec<_>>(),
                    "status": c.runs.iter().map(|r| r.status).collect::<Vec<_>>(),
                    "constant_op": c.report.constant_op}));
            }
        }
    }
    rows.sort_by(|a, b| {
        let s = |v: &serde_json::Value| v["score"].as_f64().unwrap_or(0.0);
        s(b).total_cmp(&s(a))
    });
    fsx::write_json(&dir.join(files::LEADERBOARD), &rows)
}
