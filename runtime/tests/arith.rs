//! `arith` end to end: a small base model pre-trained on the imperfect corpus
//! beats an untrained model and stays well below the ceiling; GRPO from it
//! raises validation accuracy; `examples/arith/quick.toml` runs through
//! `derl run`. The base model is pre-trained once per test binary (and cached
//! under the target directory, so a second `cargo test` reuses it).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use derl_runtime::arith::base::{self, ModelConfig, PretrainConfig};
use derl_runtime::arith::eval::{self, ArithScore, Decoding};
use derl_runtime::arith::lm::Lm;
use derl_runtime::arith::policy::LmConfig;
use derl_runtime::arith::{Arith, LmPolicy, Split};
use derl_runtime::config::TrainConfig;
use derl_runtime::env;
use derl_runtime::policy::Sampling;
use derl_runtime::reward::Reward;
use derl_runtime::rollout;
use derl_runtime::train::{self, TrainOptions};

/// The test's model: small, and pre-trained long enough to solve some problems.
fn model() -> ModelConfig {
    ModelConfig {
        d_model: 48,
        heads: 4,
        layers: 2,
        d_ff: 144,
        ..ModelConfig::default()
    }
}

fn pretrain() -> PretrainConfig {
    PretrainConfig {
        steps: 600,
        batch: 32,
        ..PretrainConfig::default()
    }
}

fn cache() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("arith-cache")
}

/// The cached base model's directory (pre-trained on first use).
fn base_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        tch::set_num_threads(1);
        base::ensure(&cache(), &model(), &pretrain()).unwrap().dir
    })
}

const GREEDY: Decoding = Decoding {
    max_new: 96,
    temperature: 1.0,
    greedy: true,
};

fn accuracy(lm: &Lm, split: Split, n: usize) -> ArithScore {
    eval::evaluate(lm, split, n, GREEDY).unwrap()
}

#[test]
fn the_base_model_beats_an_untrained_one_and_stays_below_the_ceiling() {
    let base = Lm::load(base_dir()).unwrap();
    let untrained = Lm::new(model().spec(), 1);
    for split in [Split::TestGsm, Split::Validation] {
        let b = accuracy(&base, split, 200);
        let u = accuracy(&untrained, split, 200);
        eprintln!(
            "{split}: base {:.3} (format {:.3}), untrained {:.3} (format {:.3})",
            b.accuracy, b.formatted, u.accuracy, u.formatted
        );
        assert!(b.accuracy > u.accuracy, "{split}: {b:?} vs {u:?}");
        assert!(
            b.formatted > u.formatted + 0.3,
            "{split}: it learned the format"
        );
        assert!(b.accuracy < 0.6, "{split}: well below the ceiling: {b:?}");
    }
}

/// Validation accuracy as a run measures it: 400 problems, one completion each
/// sampled at temperature 1 with the split's fixed seed.
fn validation(policy: &LmPolicy) -> f64 {
    let sampling = Sampling {
        temperature: 1.0,
        greedy: false,
    };
    rollout::evaluate(&Arith, policy, env::Split::VALIDATION, 400, 96, sampling)
        .unwrap()
        .success
}

#[test]
fn grpo_raises_validation_accuracy_over_the_base_model() {
    let before = validation(&LmPolicy {
        lm: Lm::load(base_dir()).unwrap(),
    });
    let mut cfg = TrainConfig::default();
    cfg.env.name = "arith".into();
    cfg.seed = 3;
    let policy = LmConfig {
        model: model(),
        pretrain: pretrain(),
        cache: cache(),
    };
    cfg.policy = toml::Table::try_from(&policy).unwrap();
    cfg.grpo.max_steps = 40;
    cfg.grpo.tasks_per_step = 16;
    cfg.grpo.learning_rate = 5e-4;
    cfg.grpo.beta = 0.04;
    cfg.eval.validation_tasks = 16;
    let (reward, _) = Reward::compile("paper_math", "outcome.drl", "reward g1;").unwrap();
    let trained =
        train::train_in::<Arith, LmPolicy>(&Arith, &cfg, &reward, &TrainOptions::default())
            .unwrap();
    let after = validation(&trained.policy);
    eprintln!("validation accuracy: base {before:.3}, after GRPO on g1 {after:.3}");
    assert!(
        after > before,
        "GRPO did not raise validation accuracy: {before:.3} -> {after:.3}"
    );
}

#[test]
fn quick_toml_runs_end_to_end() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("derl-arith-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_derl"))
        .current_dir(&root)
        .args(["run", "examples/arith/quick.toml", "--out"])
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let kinds: Vec<String> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|e| e["event"].as_str().map(str::to_owned))
        .collect();
    for k in ["prepare", "sft", "candidate", "inner", "results", "done"] {
        assert!(kinds.iter().any(|x| x == k), "no `{k}` event in {kinds:?}");
    }
    let results = std::fs::read_to_string(out.join("results.md")).unwrap();
    for row in ["outcome", "outcome_format", "avg", "DERL", "DERL-pop"] {
        assert!(results.contains(row), "no {row} row in\n{results}");
    }
    for split in ["test-gsm", "test-math"] {
        assert!(results.contains(split), "no {split} column in\n{results}");
    }
    // The base model was pre-trained once, into the run's cache.
    let cached: Vec<_> = std::fs::read_dir(out.join("cache")).unwrap().collect();
    assert_eq!(cached.len(), 1, "{cached:?}");
    let _ = std::fs::remove_dir_all(&out);
}
