//! Every `derlc` subcommand when its standard output fails: a reader that
//! goes away (a closed pipe, `derlc eval ... | head -1`) ends it quietly with
//! exit 0; a full disk (`> /dev/full`) is exit 2 with
//! `error: <stdout>: No space left on device`. Never a panic (exit 101).
//!
//! The cases are checked against `derlc --help` and `derlc compile --help`,
//! so a new subcommand or `--emit` form cannot go untested.

use std::io::{BufRead as _, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};

const FULL: &str = "error: <stdout>: No space left on device";

/// One invocation: its arguments and what it reads on stdin.
struct Case {
    args: Vec<String>,
    stdin: Option<Vec<u8>>,
}

/// Files the cases read, in a directory of this test run.
struct Fixtures {
    reward: PathBuf,
    data: PathBuf,
    lines: Vec<u8>,
}

fn fixtures() -> Fixtures {
    let dir = std::env::temp_dir().join(format!("derlc-output-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let reward = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/paper_math/gated.drl");
    // Enough output (3000 lines, over 64 KiB) that a reader closing the pipe
    // after one line leaves `derlc` with writes still to make.
    let mut data = String::new();
    let mut lines = String::new();
    for i in 0..3000 {
        let g = |k: u32| f64::from((i * 7 + k * 13) % 100 + 1) / 100.0;
        let prims = format!(
            "\"g1\": {}, \"g2\": {}, \"g3\": {}, \"g4\": {}",
            g(1),
            g(2),
            g(3),
            g(4)
        );
        data += &format!("{{{prims}}}\n");
        lines += &format!("{{\"primitives\": {{{prims}}}}}\n");
    }
    let data_path = dir.join("data.jsonl");
    std::fs::write(&data_path, data).unwrap();
    Fixtures {
        reward,
        data: data_path,
        lines: lines.into_bytes(),
    }
}

/// Every subcommand, each way it writes to stdout.
fn cases(f: &Fixtures) -> Vec<Case> {
    let reward = f.reward.to_str().unwrap();
    let data = f.data.to_str().unwrap();
    let source = std::fs::read(&f.reward).unwrap();
    let plain = |args: &[&str]| Case {
        args: args.iter().map(|a| a.to_string()).collect(),
        stdin: None,
    };
    let mut cases = vec![
        plain(&["check", reward]),
        plain(&["check", "--format", "json", reward]),
        plain(&["eval", reward, "--input", data]),
        plain(&["eval", "--engine", "interp", reward, "--input", data]),
        Case {
            args: vec!["score".into(), reward.into()],
            stdin: Some(f.lines.clone()),
        },
        Case {
            args: vec!["fmt".into(), "-".into()],
            stdin: Some(source),
        },
        plain(&["bench", "--batch", "64", reward]),
        plain(&["bench", "--batch", "64", "--format", "json", reward]),
        plain(&["sample", "--domain", "household", "--n", "2000"]),
        plain(&["sample", "--domain", "household", "--n", "200", "--check"]),
        plain(&["explain", "veto"]),
        plain(&["explain", "--list"]),
        plain(&["help"]),
        plain(&["--help"]),
        plain(&["--version"]),
    ];
    for emit in emit_forms() {
        cases.push(plain(&["compile", "--emit", &emit, reward]));
    }
    cases
}

fn derlc() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_derlc"));
    c.env("NO_COLOR", "1");
    c
}

/// The names listed under a help text's `Commands:` heading.
fn subcommands() -> Vec<String> {
    let help = derlc().arg("--help").output().unwrap();
    let text = String::from_utf8(help.stdout).unwrap();
    text.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect()
}

/// The values `derlc compile --emit` takes, from its short help.
fn emit_forms() -> Vec<String> {
    let help = derlc().args(["compile", "-h"]).output().unwrap();
    let text = String::from_utf8(help.stdout).unwrap();
    let at = text.find("--emit").expect("compile has --emit");
    let rest = &text[at..];
    let values = rest
        .find("[possible values: ")
        .map(|i| &rest[i + "[possible values: ".len()..])
        .and_then(|r| r.split(']').next())
        .expect("--emit lists its values");
    values.split(", ").map(str::to_string).collect()
}

/// Starts a case with stdout going to `stdout`, feeding its stdin from a
/// thread (which stops quietly when `derlc` stops reading).
fn spawn(case: &Case, stdout: Stdio) -> Child {
    let mut child = derlc()
        .args(&case.args)
        .stdin(if case.stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(stdout)
        .stderr(Stdio::piped())
        .spawn()
        .expect("derlc starts");
    if let (Some(bytes), Some(mut pipe)) = (case.stdin.clone(), child.stdin.take()) {
        std::thread::spawn(move || {
            let _ = pipe.write_all(&bytes);
        });
    }
    child
}

/// Waits for `child`; its status and stderr.
fn finish(child: Child) -> (ExitStatus, String) {
    let out = child.wait_with_output().expect("derlc ends");
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn name(case: &Case) -> String {
    format!("derlc {}", case.args.join(" "))
}

/// Stderr of a quiet ending: no panic, nothing about stdout.
fn assert_quiet(case: &Case, status: ExitStatus, stderr: &str) {
    assert_eq!(status.code(), Some(0), "{}: {stderr}", name(case));
    for word in ["panicked", "<stdout>", "Broken pipe", "error"] {
        assert!(!stderr.contains(word), "{}: {stderr}", name(case));
    }
}

#[test]
fn the_cases_cover_every_subcommand() {
    let f = fixtures();
    let cases = cases(&f);
    let commands = subcommands();
    assert!(commands.len() >= 8, "{commands:?}");
    for c in &commands {
        assert!(
            cases.iter().any(|k| k.args[0] == *c),
            "`derlc {c}` has no case in tests/cli_output.rs"
        );
    }
    assert!(emit_forms().len() >= 4, "{:?}", emit_forms());
}

#[test]
fn a_full_disk_is_exit_2_with_the_reason() {
    let f = fixtures();
    for case in cases(&f) {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full opens");
        let (status, stderr) = finish(spawn(&case, Stdio::from(full)));
        assert_eq!(status.code(), Some(2), "{}: {stderr}", name(&case));
        assert!(stderr.contains(FULL), "{}: {stderr}", name(&case));
        assert!(!stderr.contains("panicked"), "{}: {stderr}", name(&case));
    }
}

#[test]
fn a_reader_that_closes_after_one_line_ends_derlc_quietly() {
    let f = fixtures();
    for case in cases(&f) {
        let mut child = spawn(&case, Stdio::piped());
        let mut reader = BufReader::new(child.stdout.take().unwrap());
        let mut line = Vec::new();
        reader.read_until(b'\n', &mut line).unwrap();
        assert!(!line.is_empty(), "{}: printed nothing", name(&case));
        drop(reader); // as `head -1` does
        let (status, stderr) = finish(child);
        assert_quiet(&case, status, &stderr);
    }
}

#[test]
fn a_pipe_closed_before_the_first_write_ends_derlc_quietly() {
    // Deterministic: the first write already finds no reader.
    let f = fixtures();
    for case in cases(&f) {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let (status, stderr) = finish(spawn(&case, Stdio::from(writer)));
        assert_quiet(&case, status, &stderr);
    }
}
