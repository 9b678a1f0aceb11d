//! `derlc score`: JSON lines through a pipe, answered one by one, in constant
//! memory, with errors naming the input line.

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

const FORMULA: &str = "use household;\nreward 0.7 * success + 0.3 * mean(subgoal, all);\n";

fn formula() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("derlc-score-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("r.drl");
    std::fs::write(&p, FORMULA).unwrap();
    p
}

fn score(input: &str) -> (String, String, Option<i32>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["score", formula().to_str().unwrap()])
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    (
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
        out.status.code(),
    )
}

#[test]
fn answers_one_reward_per_line_equal_to_eval() {
    let lines = [
        r#"{"primitives": {"success": 1}, "signals": {"subgoal": [0.5, 1.0]}}"#,
        r#"{"primitives": {"success": 0, "steps_used": 0.2}, "signals": {"subgoal": []}}"#,
        r#"{"primitives": {"success": 0.25}, "signals": {"subgoal": [0.1, 0.2, 0.3]}}"#,
    ];
    let (out, err, code) = score(&(lines.join("\n") + "\n"));
    assert_eq!(code, Some(0), "{err}");
    let got: Vec<f64> = out
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["reward"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let expected = [
        0.7 * 1.0 + 0.3 * ((0.5 + 1.0) / 2.0),
        0.0,
        0.7 * 0.25 + 0.3 * ((0.1 + 0.2 + 0.3) / 3.0),
    ];
    assert_eq!(got.len(), 3);
    for (g, e) in got.iter().zip(expected) {
        assert!((g - e).abs() < 1e-12, "{g} vs {e}");
    }
}

#[test]
fn bad_lines_are_answered_in_place_and_named_on_stderr() {
    let input = [
        r#"{"primitives": {"success": 1}, "signals": {"subgoal": [1]}}"#,
        "",
        r#"{"primitives": {"success": 1.5}, "signals": {"subgoal": [1]}}"#,
        r#"{"primitives": {"success": 1, "subgoal": 1}}"#,
        r#"{"primitives": {"sucess": 1}}"#,
        r#"{"primitives": {"success": 1}, "signals": {"subgoal": [1, "x"]}}"#,
        r#"{"primitives": {"success": 1}, "extra": {}}"#,
        "[1, 2",
        r#"{"primitives": {"success": 1}, "signals": {"subgoal": [0, 0]}}"#,
    ]
    .join("\n");
    let (out, err, code) = score(&input);
    assert_eq!(code, Some(1));
    let answers: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(answers.len(), 8, "one answer per non-blank line: {out}");
    assert_eq!(answers[0]["reward"], 1.0);
    assert_eq!(answers[7]["reward"], 0.7);
    let expect = [
        (
            3,
            "field `success`: 1.5 is outside the declared range [0, 1]",
        ),
        (
            4,
            "primitives: `subgoal` is a signal; put it under `signals`",
        ),
        (
            5,
            "field `sucess`: not a primitive or signal of this domain (did you mean `success`?)",
        ),
        (
            6,
            "field `subgoal`: step 1: expected a number, found a string",
        ),
        (7, "field `extra`: expected only `primitives` and `signals`"),
        (8, "not a JSON object"),
    ];
    for (answer, (line, message)) in answers[1..7].iter().zip(expect) {
        assert_eq!(answer["line"], line);
        assert!(
            answer["error"].as_str().unwrap().contains(message),
            "{answer}"
        );
        assert!(err.contains(&format!("<stdin>:{line}: {message}")), "{err}");
    }
}

/// Answers arrive while the input is still open (a peer can wait for each),
/// and the peak memory after half a million lines is that of a few lines.
#[test]
fn streams_in_constant_memory() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["score", formula().to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let line = r#"{"primitives": {"success": 1}, "signals": {"subgoal": [0.5, 0.5, 0.5, 0.5]}}"#;
    let mut answer = String::new();
    writeln!(stdin, "{line}").unwrap();
    stdin.flush().unwrap();
    stdout.read_line(&mut answer).unwrap();
    assert_eq!(
        answer, "{\"reward\":0.85}\n",
        "answered before more input came"
    );

    let n = 500_000;
    let writer = std::thread::spawn(move || {
        for _ in 0..n {
            writeln!(stdin, "{line}").unwrap();
        }
        stdin
    });
    let mut answers = 0;
    for _ in 0..n {
        answer.clear();
        stdout.read_line(&mut answer).unwrap();
        answers += (answer == "{\"reward\":0.85}\n") as usize;
    }
    let stdin = writer.join().unwrap();
    // Still running (stdin open): its peak resident memory so far.
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
    let peak_kb: usize = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap();
    drop(stdin);
    assert!(child.wait().unwrap().success());
    assert_eq!(answers, n);
    let input_mb = n * (line.len() + 1) / 1_000_000;
    assert!(
        peak_kb < 24_000,
        "peak {peak_kb} kB after {input_mb} MB of input"
    );
}

/// Peak resident memory of a running process, in kB.
fn peak_kb(pid: u32) -> usize {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap()
}

/// A 50 MB line is answered with an error naming it (over the 16 MiB
/// default limit), without being held in memory, and the next line is still
/// scored.
#[test]
fn a_line_over_the_limit_is_refused_in_bounded_memory() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["score", formula().to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let huge = format!(
        "{{\"signals\": {{\"subgoal\": [{}0]}}}}\n",
        "0.5,".repeat(12_500_000)
    );
    let writer = std::thread::spawn(move || {
        stdin.write_all(huge.as_bytes()).unwrap();
        let next = r#"{"primitives": {"success": 1}, "signals": {"subgoal": [1]}}"#;
        writeln!(stdin, "{next}").unwrap();
        stdin.flush().unwrap();
        stdin
    });
    let mut answers = [String::new(), String::new()];
    for a in &mut answers {
        stdout.read_line(a).unwrap();
    }
    let stdin = writer.join().unwrap();
    let peak = peak_kb(child.id());
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let first: serde_json::Value = serde_json::from_str(&answers[0]).unwrap();
    assert_eq!(first["line"], 1);
    let message = "the line is 50000029 bytes, over the limit of 16777216 bytes";
    assert!(
        first["error"].as_str().unwrap().contains(message),
        "{first}"
    );
    assert!(err.contains(&format!("<stdin>:1: {message}")), "{err}");
    assert!(err.contains("--max-line-bytes"), "{err}");
    assert_eq!(answers[1], "{\"reward\":1.0}\n");
    assert!(peak < 64_000, "peak {peak} kB for a 50 MB line");
}

#[test]
fn max_line_bytes_sets_the_limit() {
    let line = |success: u32, pad: usize| {
        format!(
            "{{\"primitives\": {{\"success\": {success}}},{} \"signals\": {{\"subgoal\": []}}}}",
            " ".repeat(pad)
        )
    };
    let limit = line(1, 0).len();
    let mut child = Command::new(env!("CARGO_BIN_EXE_derlc"))
        .args(["score", "--max-line-bytes", &limit.to_string()])
        .arg(formula())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The last line has no newline and exactly fits.
    let input = format!("{}\n{}\n{}", line(1, 0), line(1, 1), line(0, 0));
    let mut stdin = child.stdin.take().unwrap();
    stdin.write_all(input.as_bytes()).unwrap();
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(lines.len(), 3, "{text}");
    assert_eq!(lines[0], "{\"reward\":0.7}");
    let over = format!(
        "the line is {} bytes, over the limit of {limit} bytes",
        limit + 1
    );
    assert!(
        lines[1].contains(&over) && lines[1].contains("\"line\":2"),
        "{text}"
    );
    assert_eq!(lines[2], "{\"reward\":0.0}");
}

/// Numbers in messages are short: `1e308`, not 309 digits.
#[test]
fn numbers_in_messages_are_short() {
    let (out, err, code) = score("{\"primitives\": {\"success\": 1e308}}\n");
    assert_eq!(code, Some(1));
    let message = "field `success`: 1e308 is outside the declared range [0, 1]";
    assert!(out.contains(message), "{out}");
    assert!(err.contains(message), "{err}");
    let (out, _, code) = score("{\"primitives\": {\"success\": -2.5e-300}}\n");
    assert_eq!(code, Some(1));
    assert!(out.contains("-2.5e-300 is outside"), "{out}");
}
