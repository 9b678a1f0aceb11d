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
        "plots/search.png",
        "plots/race.png",
        "race.json",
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
    // quick.toml is a DERL search (population off): no DERL-pop row, and
    // every row says under which condition its formula was chosen.
    assert_eq!(names, ["outcome", "avg", "GiGPO", "DERL"]);
    let derl = &r["rows"][3];
    assert!(
        derl["condition"]
            .as_str()
            .unwrap()
            .contains("every entry trained from the same initial policy on common seeds"),
        "{derl}"
    );
    // Per iteration: duplicate share and distinct formulas.
    for it in r["iterations"].as_array().unwrap() {
        assert!(it["duplicate_share"].as_f64().is_some(), "{it}");
        assert!(it["diversity"]["distinct"].as_u64().unwrap() >= 1, "{it}");
    }
    assert!(r["sft"]["corpus"]["distinct"].as_u64().unwrap() >= 100);
    // The race: the pick is its incumbent, a reference or a proposal, and
    // the DERL row trains it; race.json holds every entry's per-block scores.
    let pick = &r["pick"];
    let race: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("race.json")).unwrap()).unwrap();
    assert_eq!(race["config"]["stages"], serde_json::json!([1, 2]));
    let entries = race["races"][0]["entries"].as_array().unwrap();
    let w = pick["entry"].as_u64().unwrap() as usize;
    assert_eq!(race["races"][0]["incumbent"], w);
    // quick.toml races outcome and avg ("improve my reward").
    for (k, name) in ["outcome", "avg"].iter().enumerate() {
        assert_eq!(entries[k]["kind"], "reference");
        assert_eq!(entries[k]["label"], *name);
        // A reference is scored on both blocks.
        assert_eq!(entries[k]["scores"].as_object().unwrap().len(), 2);
    }
    // Every proposal is scored on block 0.
    for e in &entries[2..] {
        assert!(e["scores"].as_object().unwrap().contains_key("0"), "{e}");
    }
    let verdict = pick["verdict"].as_str().unwrap();
    if pick["kind"] == "reference" {
        assert!(verdict.starts_with("no candidate beat "), "{verdict}");
    } else {
        assert_eq!(derl["formula"], pick["formula"]);
        assert!(verdict.starts_with("it beat "), "{verdict}");
    }
    assert!(
        derl["condition"].as_str().unwrap().contains(verdict),
        "{derl}"
    );
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(
        md.contains("## Race (DERL)") && md.contains(verdict),
        "{md}"
    );
    // Calibration: the best 3 finalists under the final protocol.
    let cal = r["calibration"]["points"].as_array().unwrap();
    assert!(!cal.is_empty() && cal.len() <= 3, "{}", r["calibration"]);
    // DERL: every candidate of every iteration starts from the initial
    // policy on the same inner seeds.
    let latest = std::fs::read_to_string(out.join("LATEST")).unwrap();
    let st: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            out.join("checkpoints")
                .join(latest.trim())
                .join("state.json"),
        )
        .unwrap(),
    )
    .unwrap();
    // Every trained candidate's seeds are the race's blocks from block 0:
    // the same seeds for every entry (a promoted one has more of them).
    let blocks: Vec<u64> = race["blocks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["seed"].as_u64().unwrap())
        .collect();
    for it in st["history"].as_array().unwrap() {
        assert_eq!(it["start"], "initial");
        for c in it["candidates"].as_array().unwrap() {
            if c["fate"] == "trained" {
                let s: Vec<u64> = c["seeds"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_u64().unwrap())
                    .collect();
                assert!(!s.is_empty() && blocks.starts_with(&s), "{s:?} {blocks:?}");
            }
        }
    }
    // The AUC's points: validation every 5 of the 30 inner steps.
    let first: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("race/e000/seed-0/result.json")).unwrap(),
    )
    .unwrap();
    let steps: Vec<u64> = first["curve"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[0].as_u64().unwrap())
        .collect();
    assert_eq!(steps, [5, 10, 15, 20, 25, 30]);
    // Inside the outer loop (the race) no test split is ever evaluated:
    // validation only.
    for root in ["race"] {
        let mut summaries = 0;
        for a in std::fs::read_dir(out.join(root)).unwrap().flatten() {
            for b in walk(&a.path()) {
                let s: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&b).unwrap()).unwrap();
                assert_eq!(s["tests"], serde_json::json!([]), "{}", b.display());
                summaries += 1;
            }
        }
        assert!(summaries > 0, "no inner run under {root}");
    }
    // The final validation column is held out from the search's tasks.
    assert_eq!(r["validation_first"], 64);
    let final_cfg: derl_runtime::config::TrainConfig = toml::from_str(
        &std::fs::read_to_string(out.join("final/DERL/seed-1000/config.toml")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        final_cfg.eval.validation_first,
        r["validation_first"].as_u64().unwrap()
    );
    assert_eq!(
        final_cfg.algorithm.adv_estimator,
        derl_runtime::gigpo::AdvEstimator::Grpo
    );
    // The GiGPO row: outcome.drl trained with GiGPO's per-step advantages,
    // whose step groups every iteration's metrics report.
    let gigpo = &r["rows"][2];
    assert_eq!(gigpo["formula"], "reward success;");
    assert!(
        gigpo["condition"]
            .as_str()
            .unwrap()
            .contains("adv_estimator = \"gigpo\""),
        "{gigpo}"
    );
    let gigpo_run = out.join("final/GiGPO/seed-1000");
    let gigpo_cfg: derl_runtime::config::TrainConfig =
        toml::from_str(&std::fs::read_to_string(gigpo_run.join("config.toml")).unwrap()).unwrap();
    assert_eq!(
        gigpo_cfg.algorithm.adv_estimator,
        derl_runtime::gigpo::AdvEstimator::Gigpo
    );
    let metrics = std::fs::read_to_string(gigpo_run.join("metrics.jsonl")).unwrap();
    assert!(
        metrics
            .lines()
            .filter(|l| l.contains("\"iteration\""))
            .all(|l| l.contains("\"step_groups\"")),
        "{metrics}"
    );
    // The race's reference after its first round: the reference line.
    let refs: Vec<&str> = r["references"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|x| x["name"].as_str())
        .collect();
    assert_eq!(refs, ["outcome", "avg"]);
    for x in r["references"].as_array().unwrap() {
        assert_eq!(x["runs"][0]["status"], "ok", "{x}");
    }
    for row in r["rows"].as_array().unwrap() {
        assert_eq!(row["splits"]["L2"]["values"].as_array().unwrap().len(), 3);
    }
    assert!(md.contains("| DERL |") && md.contains("L2"));
    let _ = std::fs::remove_dir_all(&out);
}

/// Every `summary.json` below `dir`.
fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else if p.file_name().is_some_and(|n| n == "summary.json") {
            out.push(p);
        }
    }
    out
}

/// `examples/lab/quick.toml` end to end: the second environment goes through
/// the same bi-level pipeline, with its own domain, splits and families.
#[test]
fn lab_quick_toml_runs_end_to_end() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = std::env::temp_dir().join(format!("derl-lab-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(env!("CARGO_BIN_EXE_derl"))
        .current_dir(&root)
        .args(["run", "examples/lab/quick.toml", "--out"])
        .arg(&out)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let rows = r["rows"].as_array().unwrap();
    let names: Vec<&str> = rows.iter().filter_map(|x| x["name"].as_str()).collect();
    assert_eq!(names, ["outcome", "avg", "DERL"]);
    // The DERL formula is written over lab's columns, and every row has the
    // lab test splits over the 3 final seeds.
    // A proposal reads as sampled (an expression), a reference as the
    // baseline rows print their files (`reward ...;`).
    let formula = rows[2]["formula"].as_str().unwrap();
    let source = if formula.starts_with("reward ") {
        format!("use lab;\n{formula}")
    } else {
        format!("use lab;\nreward {formula};")
    };
    derl_runtime::reward::Reward::compile("lab", "DERL", &source)
        .unwrap_or_else(|e| panic!("DERL's formula `{formula}` is not a lab reward: {e}"));
    for row in rows {
        for split in ["L0", "L1", "L2"] {
            assert_eq!(
                row["splits"][split]["values"].as_array().unwrap().len(),
                3,
                "{row}"
            );
        }
    }
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("final/DERL/seed-1000/summary.json")).unwrap(),
    )
    .unwrap();
    let text = summary.to_string();
    for family in ["conductivity", "paint_mixing"] {
        assert!(text.contains(family), "no L2 family {family} in {text}");
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("| DERL |") && md.contains("L2"));
    let _ = std::fs::remove_dir_all(&out);
}
