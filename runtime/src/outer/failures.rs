//! Failed inner runs, counted: a phase whose every run failed stops the
//! run with the reason (nothing can be compared), and a run where some
//! failed says how many on stderr and in `results.md`.

use std::collections::BTreeMap;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use super::exec::{InnerRecord, Status};

/// How many reasons a message quotes.
const REASONS: usize = 3;

/// The failed inner runs among some records.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Tally {
    /// Inner runs counted.
    pub runs: usize,
    /// Of those, not `ok`.
    pub failed: usize,
    /// Failed runs per status (`timed_out`, `failed`, ...).
    pub by_status: BTreeMap<String, usize>,
    /// The first few distinct reasons, in the order they occurred.
    pub reasons: Vec<String>,
}

impl Tally {
    /// Counts `records` into the tally.
    pub fn add<'a>(&mut self, records: impl IntoIterator<Item = &'a InnerRecord>) {
        for r in records {
            self.runs += 1;
            if r.status == Status::Ok {
                continue;
            }
            self.failed += 1;
            let status = serde_json::to_value(r.status)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| format!("{:?}", r.status));
            *self.by_status.entry(status).or_default() += 1;
            let reason = first_line(r.reason.as_deref().unwrap_or("no reason recorded"));
            if self.reasons.len() < REASONS && !self.reasons.contains(&reason) {
                self.reasons.push(reason);
            }
        }
    }

    /// The tally of `records`.
    pub fn of<'a>(records: impl IntoIterator<Item = &'a InnerRecord>) -> Tally {
        let mut t = Tally::default();
        t.add(records);
        t
    }

    /// "3 of 40 inner runs failed (failed: 1, timed_out: 2): reason; reason",
    /// or `None` when none failed.
    pub fn describe(&self) -> Option<String> {
        (self.failed > 0).then(|| {
            let statuses: Vec<String> = self
                .by_status
                .iter()
                .map(|(s, n)| format!("{s}: {n}"))
                .collect();
            format!(
                "{} of {} inner runs failed ({}): {}",
                self.failed,
                self.runs,
                statuses.join(", "),
                self.reasons.join("; ")
            )
        })
    }
}

/// Stops the run when every one of a phase's inner runs failed: the
/// phase produced no score to compare, and continuing would report zeros
/// as results.
pub fn require_some_ok(phase: &str, records: &[InnerRecord]) -> Result<()> {
    let t = Tally::of(records);
    if t.runs > 0 && t.failed == t.runs {
        bail!(
            "{phase}: every inner run failed ({} of {}: {}), so there is nothing to compare\n  first reasons: {}\n  help: fix the cause (events.jsonl and each run's result.json have the details), then `derl run --resume DIR` retries the failed runs",
            t.failed,
            t.runs,
            t.by_status
                .iter()
                .map(|(s, n)| format!("{s}: {n}"))
                .collect::<Vec<_>>()
                .join(", "),
            t.reasons.join("; ")
        );
    }
    Ok(())
}

/// Every inner run of a `derl run`: the race's (proposals, references,
/// the incumbent, every stage) and the final protocol's.
pub fn of_run(state: &super::RunState, table: Option<&super::results::Table>) -> Tally {
    let mut t = Tally::default();
    for h in &state.history {
        t.add(h.race_runs.iter().map(|r| &r.record));
    }
    for row in table.iter().flat_map(|t| &t.rows) {
        t.add(&row.runs);
    }
    t
}

fn first_line(s: &str) -> String {
    let line = s.lines().next().unwrap_or("").trim();
    super::short(line, 200)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok() -> InnerRecord {
        InnerRecord {
            score: 0.5,
            ..InnerRecord::failed(Status::Ok, String::new(), 0.0)
        }
    }

    #[test]
    fn counts_statuses_and_keeps_distinct_reasons() {
        let recs = [
            ok(),
            InnerRecord::failed(Status::Failed, "cannot start /x\nmore".into(), 0.0),
            InnerRecord::failed(Status::Failed, "cannot start /x".into(), 0.0),
            InnerRecord::failed(Status::TimedOut, "over 5 s".into(), 0.0),
        ];
        let t = Tally::of(&recs);
        assert_eq!((t.runs, t.failed), (4, 3));
        assert_eq!(t.by_status["failed"], 2);
        assert_eq!(t.reasons, ["cannot start /x", "over 5 s"]);
        let d = t.describe().unwrap();
        assert!(
            d.starts_with("3 of 4 inner runs failed (failed: 2, timed_out: 1)"),
            "{d}"
        );
        assert_eq!(Tally::of(&[ok()]).describe(), None);
    }

    #[test]
    fn a_phase_of_failures_stops_the_run_and_one_success_does_not() {
        let bad = InnerRecord::failed(Status::Failed, "no such file".into(), 0.0);
        let e = require_some_ok("reference", &[bad.clone(), bad.clone()]).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains("reference: every inner run failed (2 of 2: failed: 2)"),
            "{msg}"
        );
        assert!(msg.contains("no such file"), "{msg}");
        require_some_ok("reference", &[bad, ok()]).unwrap();
        require_some_ok("empty", &[]).unwrap();
    }
}
