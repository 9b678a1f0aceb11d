//! `derlc` as a user runs it: exit codes, output formats, data errors, fmt.

use std::path::PathBuf;
use std::process::{Command, Output};

fn derlc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("derlc runs")
}

fn temp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("derlc-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn s(p: &std::path::Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn check_exit_codes() {
    let good = temp(
        "good.drl",
        "use household;\nreward 0.7 * success + 0.3 * mean(subgoal, late);\n",
    );
    let warn = temp(
        "warn.drl",
        "use household;\nlet unused = 1;\nreward success;\n",
    );
    let bad = temp("bad.drl", "use household;\nreward sucess;\n");
    assert_eq!(derlc(&["check", s(&good)]).status.code(), Some(0));
    assert_eq!(derlc(&["check", s(&warn)]).status.code(), Some(0));
    assert_eq!(derlc(&["check", s(&good), s(&bad)]).status.code(), Some(1));
    assert_eq!(
        derlc(&["check", "/nonexistent/x.drl"]).status.code(),
        Some(2)
    );
    assert_eq!(derlc(&["check"]).status.code(), Some(2));
    assert_eq!(
        derlc(&["check", "--format", "xml", s(&good)]).status.code(),
        Some(2)
    );
    assert_eq!(
        derlc(&["check", "--deny", "warnings", s(&warn)])
            .status
            .code(),
        Some(1)
    );
    assert_eq!(
        derlc(&["check", "--deny", "unused-let", s(&warn)])
            .status
            .code(),
        Some(1)
    );
    let out = derlc(&["check", "--allow", "unused-let", s(&warn)]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).is_empty());
}

#[test]
fn check_human_output_points_at_the_error() {
    let bad = temp("typo.drl", "use household;\nreward 0.5 * sucess;\n");
    let out = derlc(&["check", s(&bad)]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("[unknown-name]"), "{err}");
    assert!(err.contains("typo.drl:2:14"), "{err}");
    assert!(err.contains("did you mean `success`?"), "{err}");
    assert!(
        err.contains("^") || err.contains("─┬─") || err.contains("┬"),
        "{err}"
    );
}

#[test]
fn check_json_has_one_object_per_file() {
    let good = temp("j1.drl", "0.4 * g1 + 0.6 * g2");
    let bad = temp("j2.drl", "0.4 * g1 +\n  0.6 * g5");
    let out = derlc(&[
        "check",
        "--domain",
        "paper_math",
        "--format",
        "json",
        s(&good),
        s(&bad),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[0]["file"], s(&good));
    assert_eq!(lines[1]["ok"], false);
    let d = &lines[1]["diagnostics"][0];
    assert_eq!(d["severity"], "error");
    assert_eq!(d["code"], "unknown-name");
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(2), Some(9))
    );
    assert_eq!(
        (d["end_line"].as_u64(), d["end_column"].as_u64()),
        (Some(2), Some(11))
    );
    assert!(d["message"].as_str().unwrap().contains("g5"));
}

#[test]
fn eval_prints_one_reward_per_line() {
    let f = temp("e.drl", "(g1 * 0.5 + g2 * 0.3) / (g3 + g4)");
    let data = temp(
        "e.jsonl",
        "{\"g1\": 1, \"g2\": 0.5, \"g3\": 0.25, \"g4\": 0.125}\n\n{\"g1\": 1e-6, \"g2\": 1, \"g3\": 1, \"g4\": 1}\n",
    );
    for engine in ["jit", "interp"] {
        let out = derlc(&[
            "eval",
            "--domain",
            "paper_math",
            "--engine",
            engine,
            s(&f),
            "--input",
            s(&data),
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        // Python: (1*0.5+0.5*0.3)/(0.25+0.125) and (1e-6*0.5+1*0.3)/(1+1)
        assert_eq!(
            text,
            "{\"reward\":1.7333333333333334}\n{\"reward\":0.15000025}\n"
        );
    }
}

#[test]
fn eval_signals_and_optional_unused_fields() {
    let f = temp(
        "h.drl",
        "use household;\nreward 0.5 * success + 0.5 * mean(subgoal, all);\n",
    );
    let data = temp(
        "h.jsonl",
        "{\"success\": 1, \"subgoal\": [0, 1, 1, 0]}\n{\"success\": 0, \"subgoal\": []}\n",
    );
    let out = derlc(&["eval", s(&f), "--input", s(&data)]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "{\"reward\":0.75}\n{\"reward\":0.0}\n"
    );
}

#[test]
fn eval_bad_data_names_line_and_field() {
    let f = temp(
        "b.drl",
        "use household;\nreward 0.5 * success + 0.5 * mean(subgoal, all);\n",
    );
    for (data, want) in [
        ("{\"subgoal\": [1]}", "h:1: field `success`: missing"),
        (
            "{\"success\": 1, \"subgoal\": [1], \"sucess\": 1}",
            "field `sucess`: not a primitive or signal of this domain (did you mean `success`?)",
        ),
        (
            "{\"success\": \"yes\", \"subgoal\": []}",
            "field `success`: expected a number, found a string",
        ),
        (
            "{\"success\": 2, \"subgoal\": []}",
            "field `success`: 2 is outside the declared range [0, 1]",
        ),
        (
            "{\"success\": 1, \"subgoal\": [0.5, 7]}",
            "field `subgoal`: step 1: 7 is outside the declared range [0, 1]",
        ),
        (
            "{\"success\": 1, \"subgoal\": 1}",
            "field `subgoal`: expected an array",
        ),
        ("{\"success\": NaN, \"subgoal\": []}", "not a JSON object"),
        (
            "{\"success\": 1, \"subgoal\": [0.5], \"moved\": [1, 1]}",
            "every signal needs one value per step",
        ),
    ] {
        let input = temp(
            "bad-data.jsonl",
            &format!("{{\"success\": 1, \"subgoal\": []}}\n{data}\n"),
        );
        let out = derlc(&["eval", s(&f), "--input", s(&input)]);
        assert_eq!(out.status.code(), Some(1), "{data}");
        let err = String::from_utf8_lossy(&out.stderr);
        let want = want.replace("h:1:", "bad-data.jsonl:2:");
        assert!(err.contains(&want), "{data}: {err}");
        assert!(err.contains("bad-data.jsonl:2:"), "{data}: {err}");
        assert!(out.stdout.is_empty(), "nothing printed for bad data");
    }
    let long = format!(
        "{{\"success\": 1, \"subgoal\": [{}]}}\n",
        vec!["0"; 51].join(",")
    );
    let input = temp("long.jsonl", &long);
    let err =
        String::from_utf8_lossy(&derlc(&["eval", s(&f), "--input", s(&input)]).stderr).into_owned();
    assert!(err.contains("horizon is 50"), "{err}");
}

#[test]
fn fmt_rewrites_checks_and_is_idempotent() {
    let f = temp(
        "f.drl",
        "use household;\nreward   0.70*success+(0.3*mean( subgoal ,late ));\n",
    );
    assert_eq!(derlc(&["fmt", "--check", s(&f)]).status.code(), Some(1));
    assert_eq!(derlc(&["fmt", s(&f)]).status.code(), Some(0));
    let text = std::fs::read_to_string(&f).unwrap();
    assert_eq!(
        text,
        "use household;\nreward 0.7 * success + 0.3 * mean(subgoal, late);\n"
    );
    assert_eq!(derlc(&["fmt", "--check", s(&f)]).status.code(), Some(0));
    let broken = temp("broken.drl", "reward (1 + ;\n");
    assert_eq!(derlc(&["fmt", s(&broken)]).status.code(), Some(1));
    assert_eq!(
        std::fs::read_to_string(&broken).unwrap(),
        "reward (1 + ;\n",
        "a broken file is left alone"
    );
}

#[test]
fn examples_pass_check() {
    let mut files = Vec::new();
    for dir in ["examples/language", "examples/paper_math"] {
        for e in std::fs::read_dir(dir).unwrap() {
            files.push(e.unwrap().path());
        }
    }
    for f in files {
        let domain = if f.starts_with("examples/paper_math") {
            "paper_math"
        } else {
            "household"
        };
        let out = derlc(&["check", "--domain", domain, f.to_str().unwrap()]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}: {}",
            f.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn stdlib_dirs_add_user_domains() {
    let dir = std::env::temp_dir().join(format!("derlc-stdlib-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("robot.drl"), "/// Reached the target.\noutcome primitive reached: [0, 1];\nsignal torque: [-1, 1];\nhorizon 100;\n").unwrap();
    let f = temp(
        "robot_reward.drl",
        "use robot;\nreward reached - 0.1 * mean(torque, all);\n",
    );
    let without = derlc(&["check", s(&f)]);
    assert_eq!(without.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&without.stderr).contains("no domain named `robot`"));
    let with = derlc(&["check", "--stdlib", dir.to_str().unwrap(), s(&f)]);
    assert_eq!(
        with.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&with.stderr)
    );
    // A domain file is checked as declarations only.
    let dom = derlc(&["check", dir.join("robot.drl").to_str().unwrap()]);
    assert_eq!(dom.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&dom.stdout).contains("declarations only"));
    // An error inside a user domain is reported in that file.
    std::fs::write(dir.join("broken.drl"), "primitive a: [1, 0];\n").unwrap();
    let g = temp("uses_broken.drl", "use broken;\nreward a;\n");
    let out = derlc(&["check", "--stdlib", dir.to_str().unwrap(), s(&g)]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("broken.drl:1:"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn works_from_any_directory() {
    let f = temp("anywhere.drl", "use household;\nreward success;\n");
    let out = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["check", s(&f)])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
}

#[test]
fn bench_refuses_empty_and_oversized_batches() {
    let f = temp(
        "bench.drl",
        "use household;\nreward 0.5 * success + 0.5 * mean(subgoal, all);\n",
    );
    let out = derlc(&["bench", s(&f), "--batch", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--batch must be at least 1"));
    // Refused up front, with a size that would fit: nothing is allocated.
    let out = derlc(&["bench", s(&f), "--batch", "100000000000"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the limit is 4 GiB (try --batch "), "{err}");
    let out = derlc(&["bench", s(&f), "--batch", "64", "--format", "json"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("\"jit_ns_per_traj\""));
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn ranges_print_short_for_people_and_exact_in_json() {
    // The upper bound's f64 is 0.4000003999999999, the lower 4e-7.
    let f = temp(
        "short.drl",
        "use paper_math;\nreward 0.1 * g1 + 0.3 * g2;\n",
    );
    let out = derlc(&["check", s(&f)]);
    assert!(
        stdout(&out).contains("reward in [4e-7, 0.4000004]"),
        "{}",
        stdout(&out)
    );
    let out = derlc(&["compile", "--emit", "ranges", s(&f)]);
    let text = stdout(&out);
    assert!(text.contains("primitive g1: [1e-6, 1.000001]"), "{text}");
    assert!(text.contains("reward: [4e-7, 0.4000004]"), "{text}");
    let out = derlc(&["check", "--format", "json", s(&f)]);
    let v: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(v["range"][0].as_f64(), Some(0.1 * 1e-6 + 0.3 * 1e-6));
    assert_eq!(
        v["range"][1].as_f64(),
        Some(0.1 * (1.0 + 1e-6) + 0.3 * (1.0 + 1e-6))
    );
    assert_eq!(v["range"][1].as_f64(), Some(0.4000003999999999));
}

#[test]
fn sample_refuses_a_zero_budget_and_bad_constants() {
    let out = derlc(&["sample", "--domain", "household", "--budget", "0"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--budget must be at least 1"));
    for c in ["nan", "inf", "-inf", "1e309", "1e-400", "x"] {
        let out = derlc(&[
            "sample",
            "--domain",
            "household",
            "--constants",
            &format!("0.5,{c}"),
        ]);
        assert_eq!(out.status.code(), Some(2), "{c}: {}", stderr(&out));
        assert!(stderr(&out).contains(c), "{}", stderr(&out));
    }
    let out = derlc(&[
        "sample",
        "--domain",
        "household",
        "--constants",
        "0.5,2",
        "--n",
        "2",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

#[test]
fn stdlib_must_name_a_directory() {
    let f = temp("std.drl", "use household;\nreward success;\n");
    for flag in ["/nonexistent/dir", s(&f)] {
        let out = derlc(&["check", "--stdlib", flag, s(&f)]);
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
        assert!(
            stderr(&out).contains(&format!("--stdlib {flag}")),
            "{}",
            stderr(&out)
        );
        let out = derlc(&["sample", "--domain", "household", "--stdlib", flag]);
        assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    }
}

#[test]
fn lint_flags_take_known_codes_only() {
    let f = temp(
        "lints.drl",
        "use paper_math;\nreward 0.4 * g1 + 0.6 * g2;\n",
    );
    // A typo is a usage error with a suggestion, for --allow and --deny.
    for flag in ["--allow", "--deny"] {
        let out = derlc(&["check", flag, "hackabel", s(&f)]);
        assert_eq!(out.status.code(), Some(2));
        assert!(
            stderr(&out).contains("unknown lint `hackabel`; did you mean `hackable`?"),
            "{}",
            stderr(&out)
        );
    }
    // Case and spelling as in reports are fine (like `derlc explain`).
    let out = derlc(&["check", "--deny", "Hackable", s(&f)]);
    assert_eq!(out.status.code(), Some(1), "the formula is hackable");
    let out = derlc(&["check", "--deny", "warning[hackable]", s(&f)]);
    assert_eq!(out.status.code(), Some(1));
    // Errors are not lints.
    let out = derlc(&["check", "--allow", "div-by-zero", s(&f)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("is an error, not a lint"));
    // `--allow warnings` silences every lint not denied by name.
    let out = derlc(&["check", "--allow", "warnings", s(&f)]);
    assert_eq!(out.status.code(), Some(0));
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    let out = derlc(&["check", "--allow", "warnings", "--deny", "hackable", s(&f)]);
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn explain_of_an_unknown_code_is_a_usage_error() {
    let out = derlc(&["explain", "nosuch"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("unknown code `nosuch`"));
    assert_eq!(derlc(&["explain", "HACKABLE"]).status.code(), Some(0));
}

#[test]
fn check_json_reports_unreadable_files_too() {
    let good = temp("jgood.drl", "use household;\nreward success;\n");
    let out = derlc(&[
        "check",
        "--format",
        "json",
        s(&good),
        "/nonexistent/missing.drl",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let lines: Vec<serde_json::Value> = stdout(&out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{}", stdout(&out));
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[1]["file"], "/nonexistent/missing.drl");
    assert_eq!(lines[1]["ok"], false);
    assert!(lines[1]["error"].as_str().unwrap().contains("missing.drl"));
}

#[test]
fn bench_estimates_memory_with_the_horizon_cap() {
    // household's horizon is 50: 40000 steps are never generated.
    let f = temp(
        "bench_h.drl",
        "use household;\nreward 0.5 * success + 0.5 * mean(subgoal, all);\n",
    );
    let out = derlc(&[
        "bench",
        s(&f),
        "--steps",
        "40000",
        "--batch",
        "4096",
        "--format",
        "json",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    // Without a horizon the estimate stands.
    let g = temp(
        "bench_open.drl",
        "outcome primitive ok: [0, 1];\nsignal s: [0, 1];\nreward ok * mean(s, all);\n",
    );
    let out = derlc(&["bench", s(&g), "--steps", "400000", "--batch", "4096"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("with up to 400000 steps"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn eval_refuses_a_key_given_twice() {
    let f = temp(
        "dup.drl",
        "use household;\nreward 0.5 * success + 0.5 * steps_used;\n",
    );
    let data = temp(
        "dup.jsonl",
        "{\"success\": 1, \"steps_used\": 0.5}\n{\"success\": 1, \"steps_used\": 0.5, \"success\": 0}\n",
    );
    let out = derlc(&["eval", s(&f), "--input", s(&data)]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains("dup.jsonl:2: field `success` appears twice"),
        "{err}"
    );
    // The same in `derlc score`, inside its nested objects.
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["score", s(&f)])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"{\"primitives\": {\"success\": 1, \"success\": 0, \"steps_used\": 0}}\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(stdout(&out).contains("appears twice"), "{}", stdout(&out));
}

#[test]
fn a_byte_order_mark_is_skipped() {
    const BOM: &str = "\u{feff}";
    let f = temp(
        "bom.drl",
        &format!("{BOM}use household;\nreward success;\n"),
    );
    let out = derlc(&["check", s(&f)]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let data = temp("bom.jsonl", &format!("{BOM}{{\"success\": 1}}\n"));
    let out = derlc(&["eval", s(&f), "--input", s(&data)]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(stdout(&out).trim(), "{\"reward\":1.0}");
    let dir = std::env::temp_dir().join(format!("derlc-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("bommed.drl"),
        format!("{BOM}outcome primitive done: [0, 1];\n"),
    )
    .unwrap();
    let g = temp("uses_bom.drl", "use bommed;\nreward done;\n");
    let out = derlc(&["check", "--stdlib", dir.to_str().unwrap(), s(&g)]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
}

#[test]
fn errors_in_a_domain_file_name_that_file_and_the_use() {
    let dir = std::env::temp_dir().join(format!("derlc-domerr-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let domain = dir.join("broken.drl");
    std::fs::write(&domain, "signal s: [0, 1];\nprimitive a: [1, 0];\n").unwrap();
    let g = temp(
        "uses_broken_json.drl",
        "// a reward\nuse broken;\nreward a;\n",
    );
    let out = derlc(&["check", "--format", "json", "--stdlib", s(&dir), s(&g)]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!(v["file"].as_str(), Some(s(&g)));
    let d = &v["diagnostics"][0];
    assert_eq!(d["code"].as_str(), Some("bad-range"), "{d}");
    assert_eq!(d["file"].as_str(), Some(s(&domain)), "{d}");
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(2), Some(15)),
        "{d}"
    );
    let used = &d["used_at"];
    assert_eq!(used["file"].as_str(), Some(s(&g)), "{d}");
    assert_eq!(
        (used["line"].as_u64(), used["column"].as_u64()),
        (Some(2), Some(5)),
        "{d}"
    );
    // The human report shows both places too.
    let out = derlc(&["check", "--stdlib", s(&dir), s(&g)]);
    let err = stderr(&out);
    assert!(err.contains(&format!("{}:2:15", s(&domain))), "{err}");
    assert!(
        err.contains("use broken;") && err.contains("the domain is used here"),
        "{err}"
    );
}

#[test]
fn a_shadowed_domain_is_named_in_the_help() {
    // A --stdlib `household` without `success` shadows the standard one; the
    // file already says `use household;`, so suggesting it would be wrong.
    let dir = std::env::temp_dir().join(format!("derlc-shadow-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("household.drl"), "primitive steps_used: [0, 1];\n").unwrap();
    let f = temp("shadow.drl", "use household;\nreward success;\n");
    let out = derlc(&["check", "--stdlib", s(&dir), s(&f)]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(!err.contains("add `use household;`"), "{err}");
    assert!(
        err.contains(&format!("{}", dir.join("household.drl").display()))
            && err.contains("shadows the standard `household`"),
        "{err}"
    );
}

/// The `lab` domain: its examples pass the checker, the lints run against
/// it (`hackable` flags the farmable `hack.drl` and the paper's `avg`, whose
/// milestone means can pay a failure more than a late success; not `outcome`
/// or `progress`, where success outweighs the rest),
/// and `derlc sample --domain lab` draws formulas over its names that check.
#[test]
fn lab_examples_lint_and_sample() {
    for (file, hackable) in [
        ("outcome", false),
        ("avg", true),
        ("progress", false),
        ("hack", true),
    ] {
        let path = format!("examples/lab/{file}.drl");
        let out = derlc(&["check", &path]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{path}: {stderr}");
        assert_eq!(stderr.contains("hackable"), hackable, "{path}: {stderr}");
    }
    let out = derlc(&[
        "sample", "--domain", "lab", "--n", "30", "--check", "--seed", "3",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(lines.len() >= 30, "{stdout}");
    let lab_names = [
        "success",
        "score",
        "steps_used",
        "milestone",
        "invalid",
        "explore",
        "toggled",
    ];
    assert!(
        lines
            .iter()
            .filter(|l| lab_names.iter().any(|n| l.contains(n)))
            .count()
            >= 20,
        "{stdout}"
    );
    assert!(
        !stdout.contains("subgoal"),
        "household names in lab samples: {stdout}"
    );
}

/// A domain file has declarations but no `reward`: the subcommands that need
/// one refuse it with exit code 1 and say what was missing; a missing file
/// is an I/O error (2) for each of them.
#[test]
fn a_file_without_a_reward_is_refused_where_one_is_needed() {
    let domain = concat!(env!("CARGO_MANIFEST_DIR"), "/stdlib/household.drl");
    let data = temp("one.jsonl", "{\"primitives\": {}, \"signals\": {}}\n");
    for (args, verb) in [
        (vec!["eval", "--input", s(&data), domain], "to evaluate"),
        (vec!["score", "--input", s(&data), domain], "to score"),
        (vec!["compile", domain], "to compile"),
    ] {
        let out = derlc(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("household.drl") && err.contains(&format!("no `reward` {verb}")),
            "{args:?}: {err}"
        );
        let mut missing = args.clone();
        *missing.last_mut().unwrap() = "/nonexistent/r.drl";
        assert_eq!(derlc(&missing).status.code(), Some(2), "{missing:?}");
    }
}

/// A file that is not UTF-8 is bad data (exit 1), located by line and
/// column, wherever `derlc` reads one; a missing file stays an I/O error.
#[test]
fn a_file_that_is_not_utf8_is_a_file_error_with_its_position() {
    let dir = std::env::temp_dir().join(format!("derlc-utf8-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("latin1.drl");
    // `é` in Latin-1 (0xe9) on line 2, after 9 characters.
    std::fs::write(
        &bad,
        b"use household;\n// caf\xe9 au lait\nreward success;\n",
    )
    .unwrap();
    let at = format!("{}:2:7: not UTF-8 text (byte 0xe9 at offset 21)", s(&bad));
    let data = temp("utf8.jsonl", "{\"success\": 1}\n");
    for args in [
        vec!["check", s(&bad)],
        vec!["compile", "--emit", "ranges", s(&bad)],
        vec!["eval", s(&bad), "--input", s(&data)],
        vec!["bench", "--batch", "8", s(&bad)],
        vec!["fmt", "--check", s(&bad)],
    ] {
        let out = derlc(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains(&at), "{args:?}: {}", stderr(&out));
        assert!(stderr(&out).contains("save the file as UTF-8"));
    }
    let out = derlc(&["check", "--format", "json", s(&bad)]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert!(v["error"].as_str().unwrap().contains(&at), "{v}");
    // Data and standard input are read the same way.
    let good = temp("utf8_good.drl", "use household;\nreward success;\n");
    let latin = dir.join("latin1.jsonl");
    std::fs::write(&latin, b"{\"success\": 1}\n{\"\xe9\": 1}\n").unwrap();
    let out = derlc(&["eval", s(&good), "--input", latin.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("latin1.jsonl:2:3: not UTF-8"),
        "{}",
        stderr(&out)
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["fmt", "-"])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write as _;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(b"reward\n\xff;\n")
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("<stdin>:2:1: not UTF-8"),
        "{}",
        stderr(&out)
    );
    // A domain file: the `use` is refused with the position in that file.
    let lib = dir.join("lib");
    std::fs::create_dir_all(&lib).unwrap();
    std::fs::write(
        lib.join("odd.drl"),
        b"outcome primitive done: [0, 1]; // \xff\n",
    )
    .unwrap();
    let user = temp("uses_odd.drl", "use odd;\nreward done;\n");
    let out = derlc(&["check", "--stdlib", lib.to_str().unwrap(), s(&user)]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("not UTF-8 text at line 1, column 36 (byte 0xff)"),
        "{}",
        stderr(&out)
    );
    // Missing is still an I/O problem.
    assert_eq!(
        derlc(&["check", "/nonexistent/x.drl"]).status.code(),
        Some(2)
    );
}
