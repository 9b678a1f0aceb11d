//! What `derl` must never do to a user, through the binary: delete files it
//! did not write (`--force`), panic or report success when stdout fails, or
//! exit 0 when its inner runs could not run.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn derl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_derl"));
    c.current_dir(root());
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("derl-safety-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A `derl train` of a couple of seconds.
const TRAIN: &str = "[grpo]\nmax_steps = 1\ntasks_per_step = 2\nnum_generations = 2\n[eval]\nvalidation_tasks = 4\ntest_tasks = 4\n";

fn train_args(cfg: &Path, out: &Path) -> Vec<String> {
    [
        "train",
        "--env",
        "household",
        "--reward",
        "examples/household/avg.drl",
        "--quiet",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec()
}

/// `derl run CFG --out OUT --quiet` (and `extra` flags).
fn run_quiet(cfg: &Path, out: &Path, extra: &[&str]) -> Output {
    derl()
        .arg("run")
        .arg(cfg)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra)
        .output()
        .unwrap()
}

/// A `derl run` of a few seconds: one iteration of two candidates; `extra`
/// is appended (TOML).
fn run_config(dir: &Path, extra: &str) -> PathBuf {
    let ex = root().join("examples/household");
    let text = format!(
        "seed = 3\n[meta]\nsft_samples = 200\nsft_steps = 5\nbudget = 24\n[outer]\nreferences = [\"{}\"]\niterations = 1\ncandidates = 2\nworkers = 2\ninner_time_limit_s = 0\n[race]\nstages = [1]\ncalibrate = 0\n[inner.grpo]\nmax_steps = 1\ntasks_per_step = 2\nnum_generations = 2\n[inner.eval]\nvalidation_tasks = 4\n[final]\nenabled = false\nbaselines = [\"{}\"]\n{extra}",
        ex.join("outcome.drl").display(),
        ex.join("outcome.drl").display()
    );
    let p = dir.join(format!("run-{}.toml", extra.len()));
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn train_force_replaces_its_own_directory_and_refuses_a_users() {
    let dir = tmp("train-force");
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, TRAIN).unwrap();
    // A directory with the user's work in it.
    let v = dir.join("v");
    std::fs::create_dir_all(v.join("sub")).unwrap();
    std::fs::write(v.join("sub/thesis.tex"), "x").unwrap();
    let o = derl()
        .args(train_args(&cfg, &v))
        .arg("--force")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("refusing to replace") && err.contains("`sub`"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(v.join("sub/thesis.tex")).unwrap(),
        "x"
    );
    // Its own directory: replaced with --force, refused without.
    let run = dir.join("run");
    let o = derl().args(train_args(&cfg, &run)).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(run.join(".derl-run").exists() && run.join("summary.json").exists());
    let o = derl().args(train_args(&cfg, &run)).output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--force"));
    let o = derl()
        .args(train_args(&cfg, &run))
        .arg("--force")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // `.`, a file.
    let o = derl()
        .args(train_args(&cfg, Path::new(".")))
        .arg("--force")
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("a directory of its own"),
        "{}",
        text(&o)
    );
    let o = derl().args(train_args(&cfg, &cfg)).output().unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("is a file"),
        "{}",
        text(&o)
    );
    // --resume on it says what it is.
    let o = derl().args(["run", "--resume"]).arg(&run).output().unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("this is a `derl train` directory"),
        "{}",
        text(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_force_refuses_a_users_directory_and_a_bad_config_leaves_nothing() {
    let dir = tmp("run-force");
    let cfg = run_config(&dir, "");
    let v = dir.join("v");
    std::fs::create_dir_all(v.join("sub")).unwrap();
    std::fs::write(v.join("sub/thesis.tex"), "x").unwrap();
    let o = run_quiet(&cfg, &v, &["--force"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(v.join("sub/thesis.tex").exists());
    // A config refused before training names the key and the file and
    // leaves no run directory behind.
    let bad = dir.join("budget.toml");
    let t = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("budget = 24", "budget = 2");
    std::fs::write(&bad, t).unwrap();
    let out = dir.join("never");
    let o = run_quiet(&bad, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("budget.toml") && err.contains("meta.budget = 2"),
        "{err}"
    );
    assert!(!out.exists(), "a refused run left {}", out.display());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_whose_inner_runs_cannot_start_fails_with_the_reason() {
    let dir = tmp("run-fail");
    let cfg = run_config(&dir, "[inner]\ncommand = [\"/nonexistent/prog\"]\n");
    let out = dir.join("out");
    let o = run_quiet(&cfg, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("race round 1 stage 1: every inner run failed")
            && err.contains("/nonexistent/prog"),
        "{err}"
    );
    // The run directory stays (it is resumable once the command is fixed).
    assert!(out.join("LATEST").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_run_where_some_inner_runs_fail_says_how_many() {
    let dir = tmp("run-some");
    // An external trainer that fails for the outcome reference only (the
    // race's first entry).
    let trainer = concat!(
        "[inner]\ncommand = [\"sh\", \"-c\", ",
        "'case \"$DERL_OUT\" in *race/e000/*) exit 3;; esac; ",
        r#"echo "{\"validation\": 0.5}" > "$DERL_RESULT"']"#,
        "\n"
    );
    let cfg = run_config(&dir, trainer);
    let t = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            "enabled = false",
            "seeds = 1\nmax_steps = 1\ntest_tasks = 4",
        )
        .replace(
            "outcome.drl\"]\n[inner]",
            &format!(
                "outcome.drl\", \"{}\"]\n[inner]",
                root().join("examples/household/avg.drl").display()
            ),
        );
    std::fs::write(&cfg, t).unwrap();
    let out = dir.join("out");
    let o = run_quiet(&cfg, &out, &[]);
    assert!(o.status.success(), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning: 1 of "), "{err}");
    assert!(err.contains("inner runs failed (failed: 1)"), "{err}");
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("**Failed inner runs:** 1 of "), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json["failures"]["failed"], 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every subcommand writing to stdout: into /dev/full it exits 2 naming
/// stdout; into a pipe closed after one line it exits 0 quietly. Never 101.
#[test]
fn every_subcommand_survives_a_failing_stdout() {
    let dir = tmp("stdout");
    let cfg = dir.join("tiny.toml");
    std::fs::write(&cfg, TRAIN).unwrap();
    let policy = dir.join("policy-run");
    let o = derl().args(train_args(&cfg, &policy)).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let run_cfg = run_config(&dir, "");
    let p = |x: &Path| x.to_str().unwrap().to_string();
    let mut cases: Vec<(&str, Vec<String>)> = vec![
        ("task", vec!["task".into()]),
        (
            "eval",
            vec![
                "eval".into(),
                "--policy".into(),
                p(&policy),
                "--split".into(),
                "L0".into(),
                "--tasks".into(),
                "4".into(),
            ],
        ),
        ("report", vec!["report".into(), p(&policy)]),
        (
            "results",
            vec![
                "results".into(),
                "docs/evidence/household/derl-s0".into(),
                "docs/evidence/household/derl-s1".into(),
            ],
        ),
    ];
    let mut k = 0;
    let mut fresh = |what: &str| {
        k += 1;
        p(&dir.join(format!("{what}-{k}")))
    };
    for (name, args) in cases
        .drain(..)
        .chain([("train", Vec::new()), ("run", Vec::new())])
    {
        for full in [true, false] {
            let args = match name {
                "train" => {
                    let out = fresh("train");
                    train_args(&cfg, Path::new(&out))
                }
                "run" => vec![
                    "run".into(),
                    p(&run_cfg),
                    "--out".into(),
                    fresh("run"),
                    "--json".into(),
                ],
                _ => args.clone(),
            };
            check_stdout(name, &args, full);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn check_stdout(name: &str, args: &[String], full: bool) {
    let mut c = derl();
    c.args(args).stderr(Stdio::piped());
    if full {
        c.stdout(std::fs::File::create("/dev/full").unwrap());
        let o = c.output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{name} > /dev/full: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.trim_end()
                .ends_with("error: <stdout>: No space left on device"),
            "{name} > /dev/full: {err}"
        );
    } else {
        let mut child = c.stdout(Stdio::piped()).spawn().unwrap();
        let mut out = child.stdout.take().unwrap();
        let mut byte = [0u8; 1];
        // Read up to the first line, then close the pipe.
        while out.read(&mut byte).unwrap_or(0) == 1 && byte[0] != b'\n' {}
        drop(out);
        let o = child.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{name} | head -1: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!err.contains("panicked"), "{name} | head -1: {err}");
    }
}
