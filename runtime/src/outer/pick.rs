//! The race's verdict: which entry is the search's row, in words a reader
//! can check, and `race.json`.
//!
//! The pick is the race's incumbent after the last round (DERL: of the one
//! race over the run; DERL-pop: of the last round's race, whose entries all
//! started from that round's policy). It is a reference unless a proposal
//! beat the incumbent in a paired test at the race's confidence, so it is
//! never worse than the references on validation beyond that test's error
//! rate — and when it is a reference, that is the answer, not a failure.

use std::path::Path;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use super::config::RunConfig;
use super::race::{Difference, Kind, Race, difference};
use super::search::{Start, block_seed, entry_dir, policy_path};
use super::{RunState, files};

/// What the race returns to the final protocol.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Pick {
    /// `DERL` (population off) or `DERL-pop`.
    pub search: String,
    /// The winning entry's index in the last race.
    pub entry: usize,
    /// Reference or proposal.
    pub kind: Kind,
    /// As `derlc fmt` prints it (a reference: its name).
    pub formula: String,
    /// The reward's source text.
    pub text: String,
    /// Blocks it was scored on.
    pub blocks: usize,
    /// Its mean over them.
    pub mean: f64,
    /// How it compares, in words: a proposal against the best reference, a
    /// reference against the best proposal.
    pub verdict: String,
    /// The paired difference behind the verdict (pick minus the other), and
    /// the other entry's label.
    pub versus: Option<(String, Difference)>,
    /// Where the last race's entries started.
    pub start: Start,
    /// DERL-pop: the policy the final row continues from (the pick's best
    /// block in the last round), relative to the run directory.
    pub champion: Option<String>,
    /// Rounds raced.
    pub rounds: usize,
}

/// The pick of `state`'s race; `None` before any round.
pub fn pick(cfg: &RunConfig, state: &RunState) -> Option<Pick> {
    let race = state.races.last()?;
    let w = race.incumbent?;
    let e = &race.entries[w];
    let round = state.iterations_done.max(1);
    let (versus, verdict) = verdict(race, w);
    let champion = cfg.outer.population.then(|| {
        let b = e.best_block().unwrap_or(0);
        policy_path(&entry_dir(cfg, round, w), b)
    });
    let start = state
        .history
        .last()
        .map_or(Start::Initial, |h| h.start.clone());
    Some(Pick {
        search: if cfg.outer.population {
            "DERL-pop"
        } else {
            "DERL"
        }
        .into(),
        entry: w,
        kind: e.kind,
        formula: e.label.clone(),
        text: e.text.clone(),
        blocks: e.scores.len(),
        mean: e.mean(),
        verdict,
        versus,
        start,
        champion,
        rounds: race.rounds,
    })
}

/// The words of the verdict and the difference behind them.
fn verdict(race: &Race, w: usize) -> (Option<(String, Difference)>, String) {
    // The interval whose lower bound is the race's one-sided test.
    let conf = race.config.confidence;
    let level = 2.0 * conf - 1.0;
    let win = &race.entries[w];
    let other_kind = match win.kind {
        Kind::Reference => Kind::Proposal,
        Kind::Proposal => Kind::Reference,
    };
    // The closest challenger (reference winner) or the best reference
    // beaten (proposal winner): most common blocks first, then the mean.
    let best = race
        .entries
        .iter()
        .enumerate()
        .filter(|(i, e)| *i != w && e.kind == other_kind)
        .filter_map(|(_, e)| Some((e, difference(e, win, level)?)))
        .max_by(|(_, a), (_, b)| {
            a.blocks
                .min(3)
                .cmp(&b.blocks.min(3))
                .then(a.mean.total_cmp(&b.mean))
        });
    match (win.kind, best) {
        (Kind::Reference, Some((e, d))) => (
            Some((e.label.clone(), d)),
            format!(
                "no candidate beat {} on validation: best paired difference {}",
                win.label,
                d.describe()
            ),
        ),
        (Kind::Reference, None) => (
            None,
            format!(
                "no candidate beat {} on validation (no proposal was raced)",
                win.label
            ),
        ),
        (Kind::Proposal, Some((e, _))) => {
            let d = difference(win, e, level);
            let words = d.map_or_else(String::new, |d| d.describe());
            (
                d.map(|d| (e.label.clone(), d)),
                format!(
                    "it beat {} on validation in a paired test at {:.0}% confidence: paired difference {words}",
                    e.label,
                    100.0 * conf
                ),
            )
        }
        (Kind::Proposal, None) => (None, "the race had no reference to beat".into()),
    }
}

/// `race.json`: the config of the race, the seed and budget of each block,
/// every race with every entry's per-block scores, every stage and every
/// elimination with its statistic, and the pick.
pub fn write_race_json(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    pick: Option<&Pick>,
) -> Result<()> {
    let blocks: Vec<serde_json::Value> = (0..cfg.race.max_blocks())
        .map(|b| {
            let steps = if cfg.race.at_final_budget(b) {
                cfg.final_max_steps()
            } else {
                cfg.inner.grpo.max_steps
            };
            serde_json::json!({"block": b, "seed": block_seed(cfg, b), "max_steps": steps,
                               "families": super::search::block_families(cfg, b)})
        })
        .collect();
    let doc = serde_json::json!({
        "search": if cfg.outer.population { "DERL-pop" } else { "DERL" },
        "config": cfg.race,
        "blocks": blocks,
        "races": state.races,
        "pick": pick,
    });
    super::fsx::write_json(&dir.join(files::RACE_JSON), &doc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outer::race::RaceConfig;

    fn scored(race: &mut Race, key: &str, kind: Kind, scores: &[f64]) -> usize {
        let (i, _) = race.join(key, key, key, kind, 1);
        race.entries[i].scores = scores.iter().copied().enumerate().collect();
        i
    }

    #[test]
    fn a_reference_pick_says_no_candidate_beat_it() {
        let mut race = Race::new(RaceConfig::default(), &[]);
        let avg = scored(&mut race, "avg", Kind::Reference, &[0.5, 0.6, 0.55]);
        scored(&mut race, "p", Kind::Proposal, &[0.52, 0.58, 0.56]);
        scored(&mut race, "q", Kind::Proposal, &[0.2]);
        let (versus, words) = verdict(&race, avg);
        assert!(
            words.starts_with(
                "no candidate beat avg on validation: best paired difference +0.003 ["
            ),
            "{words}"
        );
        assert!(words.ends_with("over 3 seeds (90% interval)"), "{words}");
        assert_eq!(versus.unwrap().0, "p");
    }

    #[test]
    fn a_proposal_pick_names_the_reference_it_beat() {
        let mut race = Race::new(RaceConfig::default(), &[]);
        scored(&mut race, "outcome", Kind::Reference, &[0.1, 0.2, 0.15]);
        let p = scored(&mut race, "p", Kind::Proposal, &[0.5, 0.6, 0.55]);
        let (versus, words) = verdict(&race, p);
        let (name, d) = versus.unwrap();
        assert_eq!(name, "outcome");
        assert!((d.mean - 0.4).abs() < 1e-12);
        assert!(
            words.starts_with("it beat outcome on validation in a paired test at 95% confidence: paired difference +0.400"),
            "{words}"
        );
        let lonely = Race::new(RaceConfig::default(), &[]);
        let mut lonely = lonely;
        let r = scored(&mut lonely, "outcome", Kind::Reference, &[0.1]);
        assert!(verdict(&lonely, r).1.contains("no proposal was raced"));
    }
}
