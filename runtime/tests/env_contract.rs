//! The `Environment` trait's contract, checked for every registered
//! environment (a new one is covered the moment it joins the registry), and
//! the layering rule: above the environment layer nothing names a concrete
//! environment.
//!
//! Contract: the columns match the domain file (names, order, horizon, ranges);
//! tasks are a pure function of `(split, index)`; while an episode runs its
//! admissible list is non-empty and every action in it is legal; episodes end
//! by their horizon; replaying the same choices reproduces the same signals,
//! primitives and state keys; every primitive and signal stays inside its
//! declared range (property test over random play); equal state keys mean
//! equal admissible lists; the oracle solves every task of every split; the
//! example rewards compile; the environment's policy plays it.

use std::collections::BTreeSet;
use std::path::Path;

use derl_runtime::env::{self, Environment, Episode, Split, Visit};
use derl_runtime::policy::{Policy, Sampling};
use derl_runtime::reward::Reward;
use derl_runtime::rollout;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The domain file's declarations: `(name, lo, hi)` per primitive and signal, and the horizon.
struct Declared {
    primitives: Vec<(String, f64, f64)>,
    signals: Vec<(String, f64, f64)>,
    horizon: Option<u32>,
}

fn declared(domain: &str) -> Declared {
    let options = derl::Options {
        domain: Some(domain.into()),
        skip_check: true,
        ..derl::Options::default()
    };
    let compiled = derl::compile(
        &derl::SourceFile::new("contract.drl", "reward 0;"),
        &options,
    );
    let p = compiled.program.unwrap_or_else(|| {
        panic!(
            "domain `{domain}` does not load: {:?}",
            compiled.diagnostics
        )
    });
    Declared {
        primitives: p
            .primitives()
            .iter()
            .map(|x| (x.name.clone(), x.range.lo, x.range.hi))
            .collect(),
        signals: p
            .signals()
            .iter()
            .map(|x| (x.name.clone(), x.range.lo, x.range.hi))
            .collect(),
        horizon: p.horizon(),
    }
}

/// One episode under uniformly random admissible actions; returns its trace
/// `(state key, admissible, signals)` per step and the final primitives,
/// checking the per-step contract on the way.
#[allow(clippy::type_complexity)]
fn random_play<E: Environment>(
    env: &E,
    task: &E::Task,
    horizon: usize,
    seed: u64,
    d: &Declared,
) -> (Vec<(u64, Vec<E::Action>, Vec<f64>)>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut ep = env.reset(task, horizon);
    assert!(ep.horizon() <= env.max_horizon());
    let mut trace = Vec::new();
    let mut signals = vec![f64::NAN; env.signals().len()];
    let mut actions = Vec::new();
    while !ep.done() {
        ep.admissible(&mut actions);
        assert!(
            !actions.is_empty(),
            "{}: a running episode has no action",
            env.name()
        );
        for &a in &actions {
            assert!(ep.legal(a), "{}: {a:?} admissible but illegal", env.name());
        }
        let key = ep.state_key();
        let a = actions[rng.random_range(0..actions.len())];
        ep.step(a, &mut signals);
        for ((name, lo, hi), v) in d.signals.iter().zip(&signals) {
            assert!(
                *lo <= *v && *v <= *hi,
                "{}: signal {name} = {v} outside [{lo}, {hi}]",
                env.name()
            );
        }
        trace.push((key, actions.clone(), signals.clone()));
        assert!(
            ep.steps() <= ep.horizon(),
            "{}: ran past the horizon",
            env.name()
        );
    }
    ep.admissible(&mut actions);
    assert!(
        actions.is_empty(),
        "{}: a finished episode has actions",
        env.name()
    );
    let mut prims = vec![f64::NAN; env.primitives().len()];
    ep.primitives(&mut prims);
    for ((name, lo, hi), v) in d.primitives.iter().zip(&prims) {
        assert!(
            *lo <= *v && *v <= *hi,
            "{}: primitive {name} = {v} outside [{lo}, {hi}]",
            env.name()
        );
    }
    // The outcome is at the top of its range (1, or 1 + 1e-6 in paper_math) on success.
    assert_eq!(
        prims[0] >= 1.0,
        ep.success(),
        "{}: outcome != success",
        env.name()
    );
    assert!((0.0..=1.0).contains(&ep.progress()));
    (trace, prims)
}

/// The declarative parts of the contract, and a short rollout of its policy.
struct Declarations;

impl Visit for Declarations {
    type Output = ();
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) {
        let d = declared(env.domain());
        let names = |v: &[(String, f64, f64)]| v.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
        assert_eq!(
            names(&d.primitives),
            env.primitives(),
            "{}: primitives",
            env.name()
        );
        assert_eq!(names(&d.signals), env.signals(), "{}: signals", env.name());
        assert_eq!(
            d.horizon,
            Some(env.max_horizon() as u32),
            "{}: horizon",
            env.name()
        );
        assert!(env.default_horizon() >= 1 && env.default_horizon() <= env.max_horizon());
        let splits = env.splits();
        assert_eq!(&splits[..2], &[Split::TRAIN, Split::VALIDATION]);
        assert!(!env.test_splits().is_empty());
        for s in &splits {
            assert_eq!(env.split(s.name()).unwrap(), *s);
        }
        assert!(
            env.split("no-such-split")
                .unwrap_err()
                .contains("validation")
        );
        for text in env.example_rewards() {
            Reward::compile(env.domain(), "example", &format!("reward {text};"))
                .unwrap_or_else(|e| panic!("{}: example `{text}`: {e}", env.name()));
        }
        // The policy plays it: a rollout of 2 tasks x 2 copies.
        let cache = std::env::temp_dir().join(format!("derl-contract-{}", std::process::id()));
        let policy = P::init(env, &P::quick_config(), 1, &cache).unwrap();
        let tasks: Vec<E::Task> = (0..2).map(|i| env.task(Split::TRAIN, i)).collect();
        let sampling = Sampling {
            temperature: 1.0,
            greedy: false,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let h = env.default_horizon();
        let r = rollout::rollout(env, &policy, &tasks, 2, h, sampling, &mut rng).unwrap();
        let t = &r.trajectories;
        assert_eq!(t.len(), 4);
        assert_eq!(t.group, [0, 0, 1, 1]);
        assert_eq!(t.state_keys.len(), t.steps());
        assert_eq!(
            derl_runtime::policy::Record::decisions(&r.record),
            t.steps()
        );
        assert!((0..4).all(|i| !t.step_range(i).is_empty() && t.step_range(i).len() <= h));
        assert!(t.logp.iter().all(|l| l.is_finite() && *l <= 0.0));
    }
}

/// Determinism, legality, ranges and state keys on random play of some tasks.
struct RandomPlay {
    index: u64,
    seed: u64,
}

impl Visit for RandomPlay {
    type Output = ();
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) {
        let d = declared(env.domain());
        for split in env.splits() {
            let task = env.task(split, self.index);
            let h = env.max_horizon();
            let a = random_play(env, &task, h, self.seed, &d);
            // The same task again, and the same choices: the same play.
            let b = random_play(env, &env.task(split, self.index), h, self.seed, &d);
            assert_eq!(
                a,
                b,
                "{}: {split} task {} replays differently",
                env.name(),
                self.index
            );
            assert_eq!(
                env.describe(&task),
                env.describe(&env.task(split, self.index))
            );
            // Other choices: wherever a state key recurs, the state offers the same actions.
            let c = random_play(env, &task, h, self.seed ^ 0x5eed, &d);
            let mut seen = std::collections::HashMap::new();
            for (key, actions, _) in a.0.iter().chain(&c.0) {
                let first = seen.entry(*key).or_insert_with(|| actions.clone());
                assert_eq!(
                    first,
                    actions,
                    "{}: equal state keys, different states",
                    env.name()
                );
            }
            assert_eq!(
                env.reset(&task, h).state_key(),
                env.reset(&task, h).state_key()
            );
        }
    }
}

/// The oracle solves tasks `0..n` of every split, with admissible actions only.
struct OracleSolves(u64);

impl Visit for OracleSolves {
    type Output = ();
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) {
        let mut signals = vec![0.0; env.signals().len()];
        let mut actions = Vec::new();
        for split in env.splits() {
            for i in 0..self.0 {
                let task = env.task(split, i);
                let mut ep = env.reset(&task, env.max_horizon());
                while !ep.done() {
                    let a = env.oracle(&ep);
                    ep.admissible(&mut actions);
                    assert!(
                        actions.contains(&a),
                        "{}: oracle played inadmissible {a:?}",
                        env.name()
                    );
                    ep.step(a, &mut signals);
                }
                assert!(
                    ep.success(),
                    "{} {split} task {i} ({}): the oracle failed: {}",
                    env.name(),
                    env.family(&task),
                    env.goal_text(&task)
                );
                assert_eq!(ep.progress(), 1.0);
            }
        }
    }
}

/// The seen families are what train and validation draw, no test split
/// trains on a family it does not hold out, and `task_among` keeps to the
/// families it is given, deterministically, and is `task` without them.
struct FamiliesKeepTheirTasks;

impl Visit for FamiliesKeepTheirTasks {
    type Output = ();
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) {
        let seen = env.seen_families();
        for split in [Split::TRAIN, Split::VALIDATION] {
            let drawn: BTreeSet<&str> = (0..400).map(|i| env.family(&env.task(split, i))).collect();
            let want: BTreeSet<&str> = seen.iter().copied().collect();
            assert_eq!(
                drawn,
                want,
                "{} {split}: families drawn vs seen_families",
                env.name()
            );
            for &f in seen {
                let among = [f.to_string()];
                for i in 0..40 {
                    let t = env.task_among(split, i, &among);
                    assert_eq!(env.family(&t), f, "{} {split} task {i}", env.name());
                    let again = env.task_among(split, i, &among);
                    assert_eq!(env.goal_text(&t), env.goal_text(&again));
                    assert_eq!(env.describe(&t), env.describe(&again));
                }
                // Distinct indices give (almost always) distinct tasks.
                let texts: BTreeSet<String> = (0..40)
                    .map(|i| {
                        let t = env.task_among(split, i, &among);
                        format!("{} | {}", env.goal_text(&t), env.describe(&t))
                    })
                    .collect();
                assert!(
                    texts.len() >= 30,
                    "{} {split} {f}: {} distinct of 40",
                    env.name(),
                    texts.len()
                );
            }
            for i in 0..20 {
                let (a, b) = (env.task(split, i), env.task_among(split, i, &[]));
                assert_eq!(env.goal_text(&a), env.goal_text(&b));
                assert_eq!(env.describe(&a), env.describe(&b));
            }
        }
    }
}

#[test]
fn task_among_draws_only_the_families_it_is_given() {
    for name in env::names() {
        env::with_env(name, FamiliesKeepTheirTasks).unwrap();
    }
}

#[test]
fn every_environment_matches_its_domain_and_its_policy_plays_it() {
    for name in env::names() {
        env::with_env(name, Declarations).unwrap();
    }
}

#[test]
fn every_oracle_solves_every_split() {
    for name in env::names() {
        env::with_env(name, OracleSolves(150)).unwrap();
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn random_play_keeps_the_contract(index in 0u64..1_000_000, seed in any::<u64>()) {
        for name in env::names() {
            env::with_env(name, RandomPlay { index, seed }).unwrap();
        }
    }
}

/// Whether `word` occurs in `text` as a whole word (so `lab` does not match `label`).
fn has_word(text: &str, word: &str) -> bool {
    let is_ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    text.match_indices(word).any(|(i, _)| {
        let before = text[..i].chars().next_back();
        let after = text[i + word.len()..].chars().next();
        !before.is_some_and(is_ident) && !after.is_some_and(is_ident)
    })
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Above the environment layer nothing names a concrete environment: an
/// environment's name appears only in its own module, in the registry, and
/// in `lib.rs`'s `pub mod` line.
#[test]
fn only_environments_and_the_registry_name_environments() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut offences = Vec::new();
    for name in env::names() {
        for f in &files {
            let rel = f.strip_prefix(&src).unwrap();
            if rel.starts_with(name) || rel == Path::new("env/registry.rs") {
                continue;
            }
            let text = std::fs::read_to_string(f).unwrap();
            for (n, line) in text.lines().enumerate() {
                let allowed =
                    rel == Path::new("lib.rs") && line.trim() == format!("pub mod {name};");
                if has_word(line, name) && !allowed {
                    offences.push(format!("src/{}:{}: {}", rel.display(), n + 1, line.trim()));
                }
            }
        }
    }
    assert!(
        offences.is_empty(),
        "concrete environments named above the environment layer (use the registry, \
         `env::with_env` or an `EnvInfo`):\n{}",
        offences.join("\n")
    );
    assert!(has_word("use household;", "household") && !has_word("label", "lab"));
}
