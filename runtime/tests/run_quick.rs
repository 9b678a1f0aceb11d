//! `examples/household/quick.toml` (the `make demo` run) end to end through
//! the binary: SFT, outer iterations, the final protocol, results and plots.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

#[test]
fn quick_toml_runs_end_to_end() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("derl-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_derl"))
        .current_dir(&root)
        .args(["run", "examples/household/quick.toml", "--out"])
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    let secs = t.elapsed().as_secs_f64();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    eprintln!("quick.toml: {secs:.1} s wall");
    // --json: every stdout line is one JSON event.
    let stdout = String::from_utf8_lossy(&o.stdout);
    let events: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON log line"))
        .collect();
    let kinds: Vec<&str> = events.iter().filter_map(|e| e["event"].as_str()).collect();
    for k in ["sft", "candidate", "inner", "checkpoint", "results", "done"] {
        assert!(kinds.contains(&k), "no `{k}` event in {kinds:?}");
    }
    for f in [
        "config.toml",
        "events.jsonl",
        "LATEST",
        "leaderboard.json",
        "results.md",
        "results.json",
        "plots/validation.png",
        "plots/formulas.png",
        "plots/splits.png",
    ] {
        assert!(out.join(f).exists(), "missing {f}");
    }
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let names: Vec<&str> = r["rows"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|x| x["name"].as_str())
        .collect();
    assert_eq!(names, ["outcome", "avg", "DERL", "DERL-pop"]);
    for row in r["rows"].as_array().unwrap() {
        assert_eq!(row["splits"]["L2"]["values"].as_array().unwrap().len(), 3);
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| DERL |") && md.contains("L2"));
    let _ = std::fs::remove_dir_all(&out);
}
