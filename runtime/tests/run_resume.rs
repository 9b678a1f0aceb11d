//! `derl run` end to end through the binary: a run killed with SIGKILL in the
//! middle of an outer iteration resumes from its checkpoint, reuses every
//! inner result that had finished, completes, and — with the fixed seed and
//! no wall-time caps — ends with exactly the scores, formulas and final table
//! of an uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn derl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_derl"))
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/household")
}

/// A tiny run: 2 outer iterations of 4 candidates, 1-seed final protocol.
fn tiny_config(dir: &Path) -> PathBuf {
    let ex = examples();
    let text = format!(
        r#"seed = 11
[meta]
sft_samples = 300
sft_steps = 40
budget = 24
[outer]
references = ["{}"]
iterations = 2
candidates = 4
population = true
workers = 2
inner_time_limit_s = 0
[inner.grpo]
max_steps = 2
tasks_per_step = 4
num_generations = 4
[inner.eval]
validation_tasks = 16
[final]
seeds = 1
max_steps = 2
test_tasks = 16
baselines = ["{}", "{}"]
"#,
        ex.join("outcome.drl").display(),
        ex.join("outcome.drl").display(),
        ex.join("avg.drl").display()
    );
    let p = dir.join("tiny.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("derl-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every `result.json` under the run's iterations, with its text.
fn finished_results(run: &Path) -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<(PathBuf, String)>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.file_name().is_some_and(|n| n == "result.json")
                && let Ok(t) = std::fs::read_to_string(&p)
            {
                out.push((p, t));
            }
        }
    }
    let mut out = Vec::new();
    walk(&run.join("race"), &mut out);
    out.sort();
    out
}

fn state(run: &Path) -> serde_json::Value {
    let latest = std::fs::read_to_string(run.join("LATEST")).unwrap();
    let p = run
        .join("checkpoints")
        .join(latest.trim())
        .join("state.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// What must agree between two runs: formulas, fates and scores per
/// iteration, the best formula, and the final table's numbers.
fn fingerprint(run: &Path) -> serde_json::Value {
    let s = state(run);
    let iters: Vec<serde_json::Value> = s["history"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| {
            serde_json::json!(
                h["candidates"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| serde_json::json!([c["sample"]["text"], c["fate"], c["score"]]))
                    .collect::<Vec<_>>()
            )
        })
        .collect();
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("results.json")).unwrap()).unwrap();
    let rows: Vec<serde_json::Value> = r["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| serde_json::json!([row["name"], row["formula"], row["splits"]]))
        .collect();
    let race: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("race.json")).unwrap()).unwrap();
    serde_json::json!({"iterations": iters, "best": s["best"], "rows": rows,
        "races": race["races"], "pick": race["pick"]})
}

#[test]
// The child is killed and waited for on every path that does not panic; a
// panicking test process takes its child's zombie with it.
#[allow(clippy::zombie_processes)]
fn sigkill_mid_iteration_then_resume_loses_nothing_and_matches_an_uninterrupted_run() {
    let dir = tmp("resume");
    let cfg = tiny_config(&dir);

    // The uninterrupted reference.
    let a = dir.join("a");
    let st = derl()
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--out",
            a.to_str().unwrap(),
            "--quiet",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    population_search_starts_each_iteration_from_the_last_best(&a);

    // Kill a second run once a checkpoint exists and an inner run of the
    // iteration in flight has finished, but before that iteration's checkpoint.
    let b = dir.join("b");
    let mut child = derl()
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--out",
            b.to_str().unwrap(),
            "--quiet",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut killed_with = None;
    while start.elapsed() < Duration::from_secs(600) {
        if let Some(st) = child.try_wait().unwrap() {
            let _ = child.wait();
            panic!("the run finished ({st}) before it could be killed mid-iteration");
        }
        if b.join("LATEST").exists() {
            let latest = std::fs::read_to_string(b.join("LATEST")).unwrap_or_default();
            let done: usize = latest
                .trim()
                .trim_start_matches("iter-")
                .parse()
                .unwrap_or(0);
            // DERL-pop: round N's race lives in race/round-NNN/.
            let in_flight = b.join("race").join(format!("round-{:03}", done + 1));
            let finished = finished_results(&b)
                .into_iter()
                .filter(|(p, _)| p.starts_with(&in_flight))
                .count();
            if finished >= 1 && done < 2 {
                child.kill().unwrap(); // SIGKILL on Unix
                child.wait().unwrap();
                killed_with = Some(finished_results(&b));
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if killed_with.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    let before = killed_with.expect("no mid-iteration moment to kill at");
    assert!(!before.is_empty());

    let st = derl()
        .args(["run", "--resume", b.to_str().unwrap(), "--quiet"])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(b.join("results.json").exists() && b.join("results.md").exists());
    // Leave-one-family-out validation (the default here): race.json names
    // each block's held-out family, every inner run of a block validates on
    // it and trains on the others, and results.md says what a score was.
    let race: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("race.json")).unwrap()).unwrap();
    let held: Vec<String> = race["blocks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|blk| blk["families"]["held_out"].as_str().unwrap().to_string())
        .collect();
    assert!(!held.is_empty());
    let configs = finished_results(&b)
        .into_iter()
        .filter_map(|(p, _)| {
            let cfg = p.parent()?.join("config.toml");
            let block: usize = p
                .parent()?
                .file_name()?
                .to_str()?
                .strip_prefix("seed-")?
                .parse()
                .ok()?;
            Some((block, std::fs::read_to_string(cfg).ok()?))
        })
        .collect::<Vec<_>>();
    assert!(!configs.is_empty());
    for (block, cfg) in &configs {
        let t: derl_runtime::config::TrainConfig = toml::from_str(cfg).unwrap();
        assert_eq!(t.env.validation_families, [held[*block].clone()]);
        assert_eq!(t.env.train_families.len(), 3);
        assert!(!t.env.train_families.contains(&held[*block]));
    }
    let md = std::fs::read_to_string(b.join("results.md")).unwrap();
    assert!(
        md.contains("scored by its validation success on that one"),
        "{md}"
    );

    // No finished inner result was lost or redone: each file is unchanged,
    // and the resumed attempt logged that it reused it.
    let after = finished_results(&b);
    for (p, t) in &before {
        let now = after.iter().find(|(q, _)| q == p).map(|x| &x.1);
        assert_eq!(now, Some(t), "{} changed or vanished", p.display());
    }
    let events = std::fs::read_to_string(b.join("events.jsonl")).unwrap();
    assert!(events.contains("\"event\":\"resume\""));
    assert!(events.contains("\"event\":\"inner_reused\""), "{events}");
    assert_eq!(state(&b)["attempts"], 2);

    // Same seed, no wall-time caps: the same run.
    assert_eq!(fingerprint(&a), fingerprint(&b));
    let _ = std::fs::remove_dir_all(&dir);
}

/// DERL-pop: round 1 starts from the initial policy, round 2 from round 1's
/// winner's best policy, which defends its place in round 2's race; every
/// candidate of a round shares its start and its blocks' seeds; the pick is
/// round 2's incumbent and the DERL-pop row continues from the champion.
fn population_search_starts_each_iteration_from_the_last_best(run: &Path) {
    let s = state(run);
    let h = s["history"].as_array().unwrap();
    assert_eq!(h[0]["start"], "initial");
    let race: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("race.json")).unwrap()).unwrap();
    let races = race["races"].as_array().unwrap();
    assert_eq!(races.len(), 2, "a race per round");
    let w1 = races[0]["incumbent"].as_u64().unwrap();
    let start = h[1]["start"]["policy"].as_str().unwrap();
    assert!(
        start.starts_with(&format!("race/round-001/e{w1:03}/seed-")),
        "{start}"
    );
    // Round 1's winner defends in round 2 (a proposal of round 0 there,
    // or the same reference).
    let w1_key = &races[0]["entries"][w1 as usize]["key"];
    assert!(
        races[1]["entries"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| &e["key"] == w1_key),
        "{w1_key}"
    );
    let mut seeds = None;
    for it in h {
        for c in it["candidates"].as_array().unwrap() {
            assert_eq!(c["start"], it["start"]);
            if c["fate"] == "trained" {
                // Block 0 first: every entry's first seed is the same.
                let s = seeds.get_or_insert_with(|| c["seeds"][0].clone());
                assert_eq!(
                    &c["seeds"][0], s,
                    "every candidate trains on the same inner seeds"
                );
            }
        }
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("results.json")).unwrap()).unwrap();
    assert_eq!(r["pick"]["entry"], races[1]["incumbent"]);
    let pop = r["rows"].as_array().unwrap().last().unwrap();
    assert_eq!(pop["name"], "DERL-pop");
    assert!(
        pop["condition"]
            .as_str()
            .unwrap()
            .contains("population race")
    );
    assert!(
        pop["condition"]
            .as_str()
            .unwrap()
            .contains("champion policy")
    );
}

#[test]
fn bad_configs_are_clear_errors() {
    let dir = tmp("bad");
    let p = dir.join("bad.toml");
    std::fs::write(&p, "[outer]\ncandidatez = 3\n").unwrap();
    let out = derl()
        .args([
            "run",
            p.to_str().unwrap(),
            "--out",
            dir.join("o").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("candidatez"),
        "{err}"
    );
    // --env takes the registry's names only, and not with --resume.
    let quick = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/household/quick.toml"
    );
    let o = dir.join("o").to_str().unwrap().to_string();
    let out = derl()
        .args(["run", quick, "--out", &o, "--env", "kitchen"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("kitchen") && err.contains("household") && err.contains("lab"),
        "{err}"
    );
    let out = derl()
        .args(["run", "--resume", &o, "--env", "lab"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--env"));
    let out = derl()
        .args(["run", "--resume", dir.join("nope").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope: no such directory"));
    // A directory that is not a run's says so.
    let out = derl()
        .args(["run", "--resume", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a `derl run` directory"));
    let _ = std::fs::remove_dir_all(&dir);
}
