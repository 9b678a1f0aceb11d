//! End-to-end: training improves L0 success, runs are deterministic, and the
//! `derl` binary writes a complete run directory and fails cleanly on bad input.

use std::path::Path;
use std::process::Command;

use derl_runtime::config::TrainConfig;
use derl_runtime::env::Split;
use derl_runtime::household::Household;
use derl_runtime::policy::Policy;
use derl_runtime::policy::mlp::{ActionMlp, MlpConfig};
use derl_runtime::reward::Reward;
use derl_runtime::rollout::{self, Sampling};
use derl_runtime::train::{self, TrainError, TrainOptions};

const AVG: &str = include_str!("../../examples/household/avg.drl");
const SAMPLE: Sampling = Sampling {
    temperature: 1.0,
    greedy: false,
};

fn avg_reward() -> Reward {
    Reward::compile("household", "avg.drl", AVG)
        .expect("examples/household/avg.drl compiles")
        .0
}

#[test]
fn training_beats_the_untrained_policy_on_l0() {
    let cfg = TrainConfig {
        seed: 0,
        ..TrainConfig::default()
    };
    let env = Household;
    let l0 = Split::new("L0");
    let fresh = ActionMlp::init(&env, &MlpConfig::default(), 0, Path::new("")).unwrap();
    let before = rollout::evaluate(&env, &fresh, l0, 100, 50, SAMPLE)
        .unwrap()
        .success;
    let trained: train::Trained<ActionMlp> =
        train::train_in(&env, &cfg, &avg_reward(), &TrainOptions::default()).unwrap();
    let after = rollout::evaluate(&env, &trained.policy, l0, 100, 50, SAMPLE)
        .unwrap()
        .success;
    eprintln!("L0 success before {before:.2}, after {after:.2}");
    assert!(
        after >= before + 0.4,
        "L0 success before {before:.2}, after {after:.2}"
    );
}

#[test]
fn same_seed_same_run() {
    let mut cfg = TrainConfig::default();
    cfg.grpo.max_steps = 3;
    cfg.eval.validation_tasks = 16;
    let reward = avg_reward();
    let a = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    let b = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    let key = |r: &train::TrainResult| {
        r.metrics
            .iter()
            .map(|m| (m.reward_mean.to_bits(), m.loss.to_bits(), m.env_steps))
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&a), key(&b));
    cfg.seed = 1;
    let c = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    assert_ne!(key(&a), key(&c));
}

/// The same holds behind the trait for lab: one seed, one run, bit for bit;
/// another seed, another run.
#[test]
fn same_seed_same_run_on_lab() {
    let mut cfg: TrainConfig = toml::from_str(
        "[env]\nname = \"lab\"\n[grpo]\nmax_steps = 3\n[eval]\nvalidation_tasks = 16\n",
    )
    .unwrap();
    let reward = Reward::compile("lab", "avg.drl", include_str!("../../examples/lab/avg.drl"))
        .expect("examples/lab/avg.drl compiles")
        .0;
    let key = |r: &train::TrainResult| {
        r.metrics
            .iter()
            .map(|m| (m.reward_mean.to_bits(), m.loss.to_bits(), m.env_steps))
            .collect::<Vec<_>>()
    };
    let a = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    let b = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    assert_eq!(key(&a), key(&b));
    assert_eq!(
        a.summary.validation.success.to_bits(),
        b.summary.validation.success.to_bits()
    );
    cfg.seed = 1;
    let c = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    assert_ne!(key(&a), key(&c));
}

/// `[algorithm] adv_estimator = "gigpo"` trains on GiGPO's per-step
/// advantages: the first batch is the same as GRPO's (same seed), its loss is
/// not, and every batch has anchor states shared across a task group (all of
/// a group's episodes start in the same state).
#[test]
fn gigpo_trains_on_step_level_advantages() {
    let mut cfg = TrainConfig::default();
    cfg.grpo.max_steps = 3;
    cfg.eval.validation_tasks = 16;
    let reward = avg_reward();
    let grpo = train::train(&cfg, &reward, &TrainOptions::default()).unwrap();
    let gigpo_cfg: TrainConfig = toml::from_str(
        "[grpo]\nmax_steps = 3\n[eval]\nvalidation_tasks = 16\n[algorithm]\nadv_estimator = \"gigpo\"\n",
    )
    .unwrap();
    let gigpo = train::train(&gigpo_cfg, &reward, &TrainOptions::default()).unwrap();
    let (a, b) = (&grpo.metrics[0], &gigpo.metrics[0]);
    assert_eq!(a.reward_mean.to_bits(), b.reward_mean.to_bits());
    assert_ne!(a.loss.to_bits(), b.loss.to_bits());
    assert!(a.step_groups.is_none());
    for m in &gigpo.metrics {
        let g = m.step_groups.expect("GiGPO reports its step groups");
        assert!(g.shared_share > 0.0 && g.shared_share <= 1.0, "{g:?}");
        assert!(g.groups >= cfg.grpo.tasks_per_step, "{g:?}");
    }
    // The written config names the estimator; GRPO's default is left out.
    assert!(gigpo_cfg.to_toml().contains("adv_estimator = \"gigpo\""));
    assert!(!cfg.to_toml().contains("[algorithm]"));
}

/// Evaluation samples at the temperature the policy was trained at, on the
/// validation tasks `eval.validation_first ..`.
#[test]
fn evaluation_uses_the_training_temperature_and_the_validation_slice() {
    let mut cfg = TrainConfig::default();
    cfg.grpo.max_steps = 2;
    cfg.grpo.temperature = 0.05;
    cfg.eval.validation_tasks = 24;
    cfg.eval.validation_first = 500;
    let env = Household;
    let r: train::Trained<ActionMlp> =
        train::train_in(&env, &cfg, &avg_reward(), &TrainOptions::default()).unwrap();
    let at = |t: f64, first: u64| {
        let s = Sampling {
            temperature: t,
            greedy: false,
        };
        let tasks = rollout::TaskSlice {
            split: Split::VALIDATION,
            first,
            n: 24,
            among: &[],
        };
        rollout::evaluate_from(&env, &r.policy, tasks, 50, s).unwrap()
    };
    assert_eq!(r.result.summary.validation, at(0.05, 500));
    // The comparison can tell the temperatures and the slices apart.
    assert_ne!(at(0.05, 500), at(1.0, 500));
    assert_ne!(at(0.05, 500), at(0.05, 0));
}

/// `env.validation_families` restricts validation (leave-one-family-out):
/// every validation task of the run is of the held-out family, and a
/// training restriction changes the run (it trains on other tasks).
#[test]
fn validation_and_training_keep_to_their_families() {
    let mut cfg = TrainConfig::default();
    cfg.grpo.max_steps = 2;
    cfg.eval.validation_tasks = 24;
    cfg.env.validation_families = vec!["heat_and_place".into()];
    let env = Household;
    let run = |cfg: &TrainConfig| -> train::Trained<ActionMlp> {
        train::train_in(&env, cfg, &avg_reward(), &TrainOptions::default()).unwrap()
    };
    let held = run(&cfg);
    let v = &held.result.summary.validation;
    assert_eq!(v.episodes, 24);
    assert_eq!(
        v.by_task.keys().collect::<Vec<_>>(),
        ["heat_and_place"],
        "{v:?}"
    );
    cfg.env.train_families = vec!["pick_and_place".into(), "clean_and_place".into()];
    let restricted = run(&cfg);
    let rewards = |t: &train::Trained<ActionMlp>| -> Vec<f64> {
        t.result.metrics.iter().map(|m| m.reward_mean).collect()
    };
    assert_eq!(
        rewards(&held),
        rewards(&run(&{
            let mut c = cfg.clone();
            c.env.train_families.clear();
            c
        }))
    );
    assert_ne!(
        rewards(&held),
        rewards(&restricted),
        "training on two families draws other tasks"
    );
}

#[test]
fn a_past_deadline_times_out() {
    let opts = TrainOptions {
        deadline: Some(std::time::Instant::now()),
        ..TrainOptions::default()
    };
    let err = train::train(&TrainConfig::default(), &avg_reward(), &opts).unwrap_err();
    assert!(
        matches!(err, TrainError::TimedOut { iteration: 1, .. }),
        "{err}"
    );
}

fn derl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_derl"))
        .args(args)
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .output()
        .expect("runs derl")
}

#[test]
fn cli_writes_a_run_directory_and_evaluates_it() {
    let dir = std::env::temp_dir().join(format!("derl-cli-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("tiny.toml");
    std::fs::write(
        &cfg,
        "[env]\nhorizon = 7\n[grpo]\nmax_steps = 2\ntemperature = 0.5\n[eval]\nvalidation_tasks = 8\ntest_tasks = 8\n",
    )
    .unwrap();
    let out = dir.join("run");
    let o = derl(&[
        "train",
        "--env",
        "household",
        "--reward",
        "examples/household/progress.drl",
        "--config",
        cfg.to_str().unwrap(),
        "--seed",
        "4",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "config.toml",
        "reward.drl",
        "metrics.jsonl",
        "summary.json",
        "policy/policy.safetensors",
        "policy/policy.json",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    assert_eq!(metrics.lines().count(), 2);
    let first: serde_json::Value = serde_json::from_str(metrics.lines().next().unwrap()).unwrap();
    for k in [
        "reward_mean",
        "reward_std",
        "success_rate",
        "kl",
        "clip_fraction",
        "entropy",
        "seconds",
    ] {
        assert!(first.get(k).is_some(), "metrics lack {k}");
    }
    assert!(first["primitives"].get("steps_used").is_some());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let splits: Vec<&str> = summary["tests"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["split"].as_str().unwrap())
        .collect();
    assert_eq!(splits, ["L0", "L1", "L2"]);
    let resolved: TrainConfig =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(resolved.seed, 4);

    let o = derl(&[
        "eval",
        "--policy",
        out.to_str().unwrap(),
        "--split",
        "L2",
        "--tasks",
        "8",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let score: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(score["split"], "L2");
    // `derl eval` plays the policy as it was trained: the run's horizon and
    // temperature, found from the run directory or its `policy/`.
    assert_eq!(score["horizon"], 7, "{score}");
    assert_eq!(score["temperature"], 0.5, "{score}");
    let policy_dir = out.join("policy");
    let eval_json = |args: &[&str]| -> serde_json::Value {
        let mut all = vec!["eval", "--split", "L0", "--tasks", "4", "--json"];
        all.extend_from_slice(args);
        let o = derl(&all);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let s = eval_json(&["--policy", policy_dir.to_str().unwrap()]);
    assert_eq!(
        (s["horizon"].clone(), s["temperature"].clone()),
        (7.into(), 0.5.into())
    );
    let s = eval_json(&["--policy", policy_dir.to_str().unwrap(), "--horizon", "3"]);
    assert_eq!(s["horizon"], 3);
    // A policy without its run's config: the settings must be given.
    let bare = dir.join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    for f in ["policy.safetensors", "policy.json"] {
        std::fs::copy(policy_dir.join(f), bare.join(f)).unwrap();
    }
    let o = derl(&["eval", "--policy", bare.to_str().unwrap(), "--split", "L0"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--horizon N and --temperature T"));
    let s = eval_json(&[
        "--policy",
        bare.to_str().unwrap(),
        "--horizon",
        "9",
        "--temperature",
        "1",
    ]);
    assert_eq!(s["horizon"], 9);

    // A second train into the same directory is refused.
    let o = derl(&[
        "train",
        "--reward",
        "examples/household/outcome.drl",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn cli_errors_name_the_problem() {
    let dir = std::env::temp_dir().join(format!("derl-cli-err-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[grpo]\nnum_generation = 4\n").unwrap();
    let out = dir.join("run");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "train",
                "--reward",
                "examples/household/progress.drl",
                "--config",
                bad.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            "num_generation",
        ),
        (
            vec![
                "train",
                "--reward",
                "no/such.drl",
                "--out",
                out.to_str().unwrap(),
            ],
            "no/such.drl",
        ),
        (
            vec![
                "train",
                "--env",
                "alfworld",
                "--reward",
                "examples/household/progress.drl",
                "--out",
                out.to_str().unwrap(),
            ],
            "possible values: household",
        ),
        (
            vec!["eval", "--policy", dir.to_str().unwrap(), "--split", "L0"],
            "policy.json",
        ),
        (
            vec!["eval", "--policy", dir.to_str().unwrap(), "--split", "L9"],
            "L9",
        ),
    ];
    for (args, needle) in cases {
        let o = derl(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert_eq!(
            o.status.code(),
            // Usage errors (clap's, and a split the environment lacks) exit 2.
            Some(if needle == "L9" || needle.starts_with("possible") {
                2
            } else {
                1
            }),
            "{args:?}: {err}"
        );
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let bad_reward = dir.join("bad.drl");
    std::fs::write(&bad_reward, "use household;\nreward sucess;\n").unwrap();
    let o = derl(&[
        "train",
        "--reward",
        bad_reward.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("sucess"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_non_finite_reward_stops_the_run_naming_the_iteration() {
    use derl_runtime::reward::FnScorer;
    let calls = std::sync::atomic::AtomicUsize::new(0);
    // Finite on the first iteration, NaN from the second on.
    let scorer = FnScorer::new(&["success"], &[], move |b, i| {
        let n = calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if n >= b.len() {
            f64::NAN
        } else {
            b.primitives()[0][i]
        }
    });
    let reward = Reward::new("nan-after-one", std::sync::Arc::new(scorer));
    let mut cfg = TrainConfig::default();
    cfg.grpo.max_steps = 3;
    let err = train::train(&cfg, &reward, &TrainOptions::default()).unwrap_err();
    assert!(
        matches!(err, TrainError::NonFinite { iteration: 2, .. }),
        "{err}"
    );
    assert!(err.to_string().starts_with("iteration 2:"), "{err}");
}
