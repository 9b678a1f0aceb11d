//! `derlc compile --emit normal`: the formula's normal form under GRPO's
//! advantage scaling, as a file that compiles again.

use std::process::{Command, Output};

fn derlc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("derlc runs")
}

fn temp(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("derlc-normal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn normal(file: &std::path::Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec!["compile", "--emit", "normal"];
    args.extend_from_slice(extra);
    args.push(file.to_str().unwrap());
    let out = derlc(&args);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn emit_normal_prints_one_form_per_class() {
    let a = temp("a.drl", "0.2 * mean(subgoal, all) + 0.1 * steps_used\n");
    let b = temp("b.drl", "0.6 * mean(subgoal, all) + 0.3 * steps_used + 1\n");
    let dom = ["--domain", "household"];
    let (code, out_a, err) = normal(&a, &dom);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out_a, "0.5 * steps_used + mean(subgoal, all)\n");
    // Group (the default) and batch scaling: one formula.
    assert_eq!(normal(&b, &dom).1, out_a);
    let batch = [&dom[..], &["--scale", "batch"]].concat();
    assert_eq!(normal(&b, &batch).1, out_a);
    // Without scaling only the offset goes: b keeps its weights.
    let none = [&dom[..], &["--scale", "none"]].concat();
    assert_eq!(
        normal(&b, &none).1,
        "0.3 * steps_used + 0.6 * mean(subgoal, all)\n"
    );
    // x / 4 and 0.25 * x are one form.
    let q = temp("q.drl", "use household;\nreward success / 4 + 1;\n");
    let (code, out, err) = normal(&q, &["--scale", "none"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out, "use household;\n\nreward 0.25 * success;\n");
    // The printed form is a file derlc accepts.
    let back = temp("back.drl", &out);
    let check = derlc(&["check", back.to_str().unwrap()]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
}

#[test]
fn emit_normal_refuses_what_it_cannot_print() {
    let bad = temp("bad.drl", "use household;\nreward success / 0;\n");
    let (code, out, _) = normal(&bad, &[]);
    assert_eq!(code, 1, "a file with errors: {out}");
    assert!(out.is_empty());
    let f = temp("ok.drl", "use household;\nreward success;\n");
    let out = derlc(&[
        "compile",
        "--emit",
        "normal",
        "--scale",
        "half",
        f.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("group") && err.contains("none"), "{err}");
}
