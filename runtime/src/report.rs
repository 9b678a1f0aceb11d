//! `derl report`: run directories → one markdown table, mean ± std over seeds.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde_json::Value;

/// Columns: what each row reports, read from `summary.json` / `metrics.jsonl`.
const COLUMNS: [&str; 7] = [
    "validation",
    "L0",
    "L1",
    "L2",
    "train reward",
    "train success",
    "CPU s",
];

fn read_run(dir: &Path) -> Result<(String, [f64; 7])> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "reading {}: not a finished `derl train` run",
            path.display()
        )
    })?;
    let s: Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let split = |name: &str| {
        s["tests"]
            .as_array()
            .and_then(|ts| ts.iter().find(|t| t["split"] == name))
            .and_then(|t| t["success"].as_f64())
            .unwrap_or(f64::NAN)
    };
    let metrics = std::fs::read_to_string(dir.join("metrics.jsonl")).unwrap_or_default();
    let last: Value = metrics
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .unwrap_or(Value::Null);
    let reward = s["reward"].as_str().unwrap_or("?");
    let name = Path::new(reward)
        .file_stem()
        .map_or(reward.to_string(), |n| n.to_string_lossy().into_owned());
    Ok((
        name,
        [
            s["validation"]["success"].as_f64().unwrap_or(f64::NAN),
            split("L0"),
            split("L1"),
            split("L2"),
            last["reward_mean"].as_f64().unwrap_or(f64::NAN),
            last["success_rate"].as_f64().unwrap_or(f64::NAN),
            s["timings"]["cpu_s"].as_f64().unwrap_or(f64::NAN),
        ],
    ))
}

/// The table for `runs`, grouped by reward file name (rows sorted by name).
pub fn table(runs: &[PathBuf]) -> Result<String> {
    let mut groups: BTreeMap<String, Vec<[f64; 7]>> = BTreeMap::new();
    for dir in runs {
        let (name, row) = read_run(dir)?;
        groups.entry(name).or_default().push(row);
    }
    if groups.is_empty() {
        bail!("no runs given");
    }
    let mut out = format!(
        "| reward | seeds | {} |\n|---|---|{}\n",
        COLUMNS.join(" | "),
        "---|".repeat(COLUMNS.len())
    );
    for (name, rows) in &groups {
        let n = rows.len() as f64;
        let cells: Vec<String> = (0..COLUMNS.len())
            .map(|c| {
                let m = rows.iter().map(|r| r[c]).sum::<f64>() / n;
                let sd = (rows.iter().map(|r| (r[c] - m).powi(2)).sum::<f64>()
                    / (n - 1.0).max(1.0))
                .sqrt();
                if c == COLUMNS.len() - 1 {
                    format!("{m:.1}")
                } else {
                    format!("{m:.3} ± {sd:.3}")
                }
            })
            .collect();
        out.push_str(&format!(
            "| `{name}` | {} | {} |\n",
            rows.len(),
            cells.join(" | ")
        ));
    }
    Ok(out)
}
