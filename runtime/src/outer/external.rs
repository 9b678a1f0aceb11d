//! External inner trainers: with `[inner] command = [...]`, every inner run
//! of `derl run` (the race, the final protocol) runs the user's program
//! instead of the built-in GRPO trainer. The contract (docs/derl-run.md,
//! *External inner trainers*):
//!
//! - **in**: the output directory holds the formula (`reward.drl`, a complete
//!   file with its `use DOMAIN;`) and the inner run's config (`inner.toml`:
//!   seed, budget, evaluation); environment variables name them and the rest
//!   ([`vars`]), and `{formula}`, `{seed}`, `{out}`, `{result}`, `{config}`,
//!   `{domain}`, `{max_steps}`, `{init}`, `{train_families}`,
//!   `{validation_families}` in the arguments are replaced by the same
//!   values (with leave-one-family-out validation, the program must train
//!   and validate on the families they name);
//! - **out**: `score.json` in the output directory ([`TrainerResult`]): the
//!   validation score, optionally the validation curve, test-split successes
//!   and metrics;
//! - **failure**: a timeout, a non-zero exit, a missing or malformed result
//!   scores 0 with the reason and the tail of the program's stderr; the
//!   outer run goes on.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use serde::Deserialize;

use super::config::Score;
use super::exec::{InnerRecord, Job, SplitResult, Status, score_of};
use super::task::{Outcome, Task};

/// The formula file in the output directory.
pub const FORMULA_FILE: &str = "reward.drl";
/// The inner run's config in the output directory.
pub const CONFIG_FILE: &str = "inner.toml";
/// The result file the program writes in the output directory.
pub const RESULT_FILE: &str = "score.json";

/// `score.json`: what an external trainer reports.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainerResult {
    /// The validation score at the end of training (the built-in trainer's
    /// is the success rate on the validation tasks): what the outer loop
    /// maximises with `outer.score = "final"`.
    pub validation: f64,
    /// Validation during training, `[[step, score], ...]`, steps increasing:
    /// with `outer.score = "auc"` the candidate's score is the area under
    /// this curve closed by `(steps, validation)`; without it, `validation`.
    #[serde(default)]
    pub curve: Vec<(usize, f64)>,
    /// Training steps run (default: the budget, `DERL_MAX_STEPS`).
    #[serde(default)]
    pub steps: Option<usize>,
    /// Success per test split (`{"L0": 0.8, ...}`) when `DERL_TESTS=1`:
    /// the final protocol's table reads them (a missing split counts 0).
    #[serde(default)]
    pub tests: BTreeMap<String, f64>,
    /// Mean training reward, if the program measured it.
    #[serde(default)]
    pub mean_reward: Option<f64>,
    /// Anything else worth keeping (stored as the record's `last`).
    #[serde(default)]
    pub metrics: Option<serde_json::Value>,
}

/// The values handed to the program, as `(variable, placeholder, value)`.
pub fn vars(job: &Job, out: &Path) -> Result<Vec<(&'static str, &'static str, String)>, String> {
    let domain = crate::env::info(&job.cfg.env.name)?.domain;
    let path = |name: &str| out.join(name).display().to_string();
    let mut v = vec![
        ("DERL_FORMULA", "{formula}", path(FORMULA_FILE)),
        ("DERL_CONFIG", "{config}", path(CONFIG_FILE)),
        ("DERL_RESULT", "{result}", path(RESULT_FILE)),
        ("DERL_OUT", "{out}", out.display().to_string()),
        ("DERL_SEED", "{seed}", job.cfg.seed.to_string()),
        ("DERL_DOMAIN", "{domain}", domain.to_string()),
        (
            "DERL_MAX_STEPS",
            "{max_steps}",
            job.cfg.grpo.max_steps.to_string(),
        ),
        (
            "DERL_EVAL_EVERY",
            "{eval_every}",
            job.cfg.eval.every.to_string(),
        ),
        (
            "DERL_TESTS",
            "{tests}",
            if job.evaluate_tests { "1" } else { "0" }.to_string(),
        ),
        // Leave-one-family-out validation: the families to train and to
        // validate on, comma-separated (empty: every seen family).
        ("DERL_MEASURE", "{measure}", job.measure.name().to_string()),
        (
            "DERL_TRAIN_FAMILIES",
            "{train_families}",
            job.cfg.env.train_families.join(","),
        ),
        (
            "DERL_VALIDATION_FAMILIES",
            "{validation_families}",
            job.cfg.env.validation_families.join(","),
        ),
    ];
    if let Some(init) = &job.init {
        let init = std::path::absolute(init).unwrap_or_else(|_| init.clone());
        v.push(("DERL_INIT", "{init}", init.display().to_string()));
    }
    Ok(v)
}

/// The wall-time cap of `job`: the executor's `limit_s` and the inner
/// config's `wall_time_limit_s`, whichever is tighter (0 = none).
pub fn time_limit(job: &Job, limit_s: f64) -> f64 {
    let own = job.cfg.wall_time_limit_s;
    match (limit_s > 0.0, own > 0.0) {
        (true, true) => limit_s.min(own),
        (true, false) => limit_s,
        (false, _) => own,
    }
}

/// `job` as a [`Task`] running `job.cfg.command` in `job.cfg.workdir`.
pub fn task(job: &Job, limit_s: f64) -> Result<Task, String> {
    let formula = job.reward.source.clone().ok_or_else(|| {
        format!(
            "reward `{}` has no source text to hand to an external trainer",
            job.reward.name
        )
    })?;
    let out: PathBuf = std::path::absolute(&job.out).map_err(|e| e.to_string())?;
    let vars = vars(job, &out)?;
    let argv = job
        .cfg
        .command
        .iter()
        .map(|a| {
            vars.iter()
                .fold(a.clone(), |a, (_, key, value)| a.replace(key, value))
        })
        .collect();
    let cwd = match &job.cfg.workdir {
        Some(w) => w.clone(),
        None => std::env::current_dir().map_err(|e| e.to_string())?,
    };
    Ok(Task {
        argv,
        env: vars
            .into_iter()
            .map(|(k, _, v)| (k.to_string(), v))
            .collect(),
        cwd,
        out,
        files: [
            (FORMULA_FILE.to_string(), formula),
            (CONFIG_FILE.to_string(), job.cfg.to_toml()),
        ]
        .into(),
        result: RESULT_FILE.into(),
        timeout_s: time_limit(job, limit_s),
    })
}

/// Runs `job`'s external trainer here and scores it.
pub fn run(job: &Job, limit_s: f64, cancel: Option<&Arc<AtomicBool>>) -> InnerRecord {
    match task(job, limit_s) {
        Ok(t) => record(&super::task::run_local(&t, cancel), job, limit_s),
        Err(e) => InnerRecord::failed(Status::Failed, e, 0.0),
    }
}

/// The record of an external run that ended with `outcome`.
pub fn record(outcome: &Outcome, job: &Job, limit_s: f64) -> InnerRecord {
    let limit = time_limit(job, limit_s);
    let secs = outcome.seconds;
    if let Some(why) = outcome.failure(limit) {
        let status = if outcome.timed_out {
            Status::TimedOut
        } else if outcome.cancelled {
            Status::Cancelled
        } else {
            Status::Failed
        };
        return InnerRecord::failed(status, why, secs);
    }
    let Some(text) = &outcome.result else {
        return InnerRecord::failed(
            Status::Failed,
            outcome.with_tail(format!(
                "the command exited 0 but wrote no {RESULT_FILE} (its path is in DERL_RESULT)"
            )),
            secs,
        );
    };
    let r: TrainerResult = match serde_json::from_str(text) {
        Ok(r) => r,
        Err(e) => {
            return InnerRecord::failed(
                Status::Failed,
                outcome.with_tail(format!(
                    "{RESULT_FILE} is not a trainer result: {e}\n  help: write {{\"validation\": SCORE}} and optionally \"curve\", \"steps\", \"tests\", \"mean_reward\", \"metrics\" (docs/derl-run.md)"
                )),
                secs,
            );
        }
    };
    score(&r, job.cfg.grpo.max_steps, job.score, secs)
}

/// Scores a well-formed result as the built-in trainer's would be scored.
fn score(r: &TrainerResult, max_steps: usize, kind: Score, seconds: f64) -> InnerRecord {
    let mut curve = r.curve.clone();
    curve.push((r.steps.unwrap_or(max_steps), r.validation));
    if let Some(&(step, v)) = curve.iter().find(|(_, v)| !v.is_finite()) {
        return InnerRecord::failed(
            Status::NonFinite,
            format!("{RESULT_FILE}: the validation score at step {step} is {v}"),
            seconds,
        );
    }
    if let Some(w) = curve.windows(2).find(|w| w[1].0 < w[0].0) {
        return InnerRecord::failed(
            Status::Failed,
            format!(
                "{RESULT_FILE}: the curve's steps must increase and end at `steps` ({} after {})",
                w[1].0, w[0].0
            ),
            seconds,
        );
    }
    let split = |name: &str, success: f64| SplitResult {
        split: name.to_string(),
        episodes: 0,
        success,
        progress: 0.0,
    };
    InnerRecord {
        status: Status::Ok,
        score: score_of(&curve, kind),
        curve,
        reason: None,
        validation: Some(split("validation", r.validation)),
        tests: r.tests.iter().map(|(k, v)| split(k, *v)).collect(),
        last: r.metrics.clone(),
        mean_reward: r.mean_reward,
        seconds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;
    use crate::outer::config::Measure;
    use crate::reward::{FnScorer, Reward};

    /// The default environment's reward domain (the jobs' `env.name`).
    fn domain() -> &'static str {
        crate::env::info(crate::env::registry::DEFAULT)
            .unwrap()
            .domain
    }

    fn job(command: &[&str], out: &Path) -> Job {
        let mut reward = Reward::new("r", Arc::new(FnScorer::new(&["success"], &[], |_, _| 0.0)));
        reward.source = Some(format!("use {};\n\nreward success;\n", domain()));
        let mut cfg = TrainConfig {
            seed: 7,
            command: command.iter().map(|s| s.to_string()).collect(),
            ..TrainConfig::default()
        };
        cfg.grpo.max_steps = 10;
        Job {
            label: "j".into(),
            reward,
            cfg,
            out: out.to_path_buf(),
            init: None,
            evaluate_tests: false,
            score: Score::Auc,
            measure: Measure::Success,
            cache: None,
        }
    }

    fn run(script: &str, limit_s: f64) -> InnerRecord {
        static N: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let d = std::env::temp_dir().join(format!("derl-ext-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let j = job(&["sh", "-c", script, "trainer", "{seed}", "{formula}"], &d);
        let t = task(&j, limit_s).unwrap();
        let rec = record(&super::super::task::run_local(&t, None), &j, limit_s);
        let _ = std::fs::remove_dir_all(&d);
        rec
    }

    #[test]
    fn arguments_and_variables_name_the_inputs() {
        let d = Path::new("/tmp/derl-ext-vars");
        let j = job(&["python3", "train.py", "--seed={seed}", "{formula}"], d);
        let t = task(&j, 30.0).unwrap();
        assert_eq!(
            t.argv,
            [
                "python3",
                "train.py",
                "--seed=7",
                "/tmp/derl-ext-vars/reward.drl"
            ]
        );
        assert_eq!(t.env["DERL_SEED"], "7");
        assert_eq!(t.env["DERL_RESULT"], "/tmp/derl-ext-vars/score.json");
        assert_eq!(t.env["DERL_DOMAIN"], domain());
        assert_eq!(t.env["DERL_MAX_STEPS"], "10");
        assert!(!t.env.contains_key("DERL_INIT"));
        assert!(t.files[FORMULA_FILE].contains("reward success"));
        assert!(t.files[CONFIG_FILE].contains("seed = 7"));
        assert_eq!(t.timeout_s, 30.0);
    }

    /// The script reads its inputs from the arguments and the variables.
    #[test]
    fn a_result_is_scored_like_a_built_in_run() {
        let rec = run(
            r#"test "$1" = 7 && test -f "$2" && test "$DERL_SEED" = 7 || exit 9
               echo '{"validation": 1.0, "curve": [[5, 0.5]], "tests": {"L0": 0.25}, "metrics": {"loss": 0.1}}' > "$DERL_RESULT""#,
            0.0,
        );
        assert_eq!(rec.status, Status::Ok, "{rec:?}");
        // AUC of (5, 0.5), (10, 1.0): (2.5 + 5) / 10.
        assert!((rec.score - 0.75).abs() < 1e-12, "{rec:?}");
        assert_eq!(rec.tests[0].split, "L0");
        assert_eq!(rec.validation.as_ref().unwrap().success, 1.0);
        assert_eq!(rec.last, Some(serde_json::json!({"loss": 0.1})));
    }

    #[test]
    fn failures_score_zero_with_the_stderr_tail() {
        let cases = [
            (
                "echo 'CUDA out of memory' >&2; exit 2",
                Status::Failed,
                "status 2",
            ),
            (
                "echo 'forgot the result' >&2",
                Status::Failed,
                "wrote no score.json",
            ),
            (
                "echo '{\"validaton\": 1}' > \"$DERL_RESULT\"; echo oops >&2",
                Status::Failed,
                "unknown field `validaton`",
            ),
            (
                "echo 'not json' > \"$DERL_RESULT\"",
                Status::Failed,
                "not a trainer result: expected",
            ),
            (
                "echo '{\"validation\": 0.5, \"curve\": [[20, 0.1]]}' > \"$DERL_RESULT\"",
                Status::Failed,
                "must increase",
            ),
            (
                "echo 'slow' >&2; sleep 20",
                Status::TimedOut,
                "wall-time limit",
            ),
        ];
        for (script, status, why) in cases {
            let rec = run(script, 0.5);
            assert_eq!(rec.status, status, "{script}: {rec:?}");
            assert_eq!(rec.score, 0.0);
            let reason = rec.reason.unwrap();
            assert!(reason.contains(why), "{script}: {reason}");
        }
        let rec = run("echo 'CUDA out of memory' >&2; exit 2", 0.0);
        assert!(rec.reason.unwrap().ends_with("CUDA out of memory"));
    }
}
