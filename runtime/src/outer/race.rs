//! The search as a race: entries scored on common blocks, eliminated by a
//! paired test, an incumbent kept until it is beaten with confidence.
//!
//! This is the statistics of the search, apart from training: a [`Race`]
//! asks for `(entry, block)` scores through a callback, so the same code
//! runs on inner runs (`derl run`) and on a toy objective (the tests).
//!
//! - An **entry** is a formula up to what the advantage estimator cannot see
//!   (one per normal form): a **reference** (a user's reward, at least the
//!   outcome) or a **proposal** of some round (an outer iteration).
//! - A **block** is what every entry of a stage is scored on alike: an inner
//!   seed (its initialisation and task stream). Scores on common blocks are
//!   *paired*: the seed's share of the noise cancels in a difference.
//! - A **round** races the round's new proposals against the incumbent and
//!   the references still in the race, in **stages**: stage `k` scores every
//!   contender on the first `stages[k]` blocks (an entry is trained at most
//!   once per block, across rounds). After stage 1 only the best `promote`
//!   new proposals go on (successive halving); after every stage with at
//!   least two blocks, each contender significantly worse than the stage's
//!   best is **eliminated**: a one-sided paired t-test on the common blocks,
//!   Bonferroni-corrected for the comparisons of the stage.
//! - **Elitism**: the incumbent (at first the best reference) stays the
//!   incumbent until a test eliminates it; then the best surviving
//!   contender takes its place. So the race never trades a reference for a
//!   proposal on a lucky draw: only paired evidence at the configured
//!   confidence replaces it.
//!
//! Why a paired t-test (F-Race uses Friedman's rank test, irace offers
//! both): the blocks are few (2-8), the scores are means over many
//! validation tasks (close to normal), and the differences' scale matters —
//! a rank test on 3 blocks cannot reject at 95% however large the gap.

use std::collections::BTreeMap;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

/// `[race]`: the stages and the test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RaceConfig {
    /// Blocks every contender has after each stage, increasing (e.g.
    /// `[1, 3, 5]`: one common seed, then three, then five).
    pub stages: Vec<usize>,
    /// New proposals of a round that go on after stage 1 (the best by their
    /// stage-1 mean).
    pub promote: usize,
    /// Confidence of the paired test that eliminates an entry.
    pub confidence: f64,
    /// The budget of the blocks the last stage adds: `final` (the final
    /// protocol's `max_steps`, so the last word is spoken at the budget
    /// the pick is used with) or `search` (the inner runs' own).
    pub last_stage: StageBudget,
    /// Finalists (entries scored on every block, best first) that the final
    /// protocol also trains, to measure how well the race's estimate
    /// predicts held-out validation (`calibration` in results.json; 0 = off).
    pub calibrate: usize,
}

/// The inner-run budget of a stage's new blocks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageBudget {
    /// The final protocol's `max_steps`.
    #[default]
    Final,
    /// The search's `inner.grpo.max_steps`.
    Search,
}

impl Default for RaceConfig {
    fn default() -> Self {
        Self {
            stages: vec![1, 3, 5],
            promote: 2,
            confidence: 0.95,
            last_stage: StageBudget::Final,
            calibrate: 4,
        }
    }
}

impl RaceConfig {
    /// Why the config cannot work, naming the key.
    pub fn validate(&self) -> Result<(), String> {
        if self.stages.is_empty() || self.stages[0] == 0 {
            return Err("race.stages must start with at least 1 block, e.g. [1, 3, 5]".into());
        }
        if self.stages.windows(2).any(|w| w[1] <= w[0]) {
            return Err(format!(
                "race.stages = {:?} must increase (each stage adds blocks)",
                self.stages
            ));
        }
        if self.promote == 0 {
            return Err("race.promote must be at least 1".into());
        }
        if !(self.confidence > 0.5 && self.confidence < 1.0) {
            return Err(format!(
                "race.confidence = {} must be in (0.5, 1), e.g. 0.95",
                self.confidence
            ));
        }
        Ok(())
    }

    /// The most blocks any entry is scored on.
    pub fn max_blocks(&self) -> usize {
        self.stages.last().copied().unwrap_or(0)
    }

    /// Whether block `b` is one of the last stage's, trained at the final
    /// budget (never with a single stage: its blocks are stage 1's).
    pub fn at_final_budget(&self, b: usize) -> bool {
        let n = self.stages.len();
        self.last_stage == StageBudget::Final && n >= 2 && b >= self.stages[n - 2]
    }
}

/// A reference or a proposal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A user's reward (at least the outcome): in the race from the start.
    Reference,
    /// A formula the search proposed.
    Proposal,
}

/// Why an entry left the race.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum Status {
    /// Still racing (or waiting for the next round, as the incumbent or a reference).
    Alive,
    /// Not among the best `promote` new proposals after stage 1.
    Retired {
        /// The round.
        round: usize,
    },
    /// Significantly worse than the stage's best.
    Eliminated(Elimination),
}

/// One elimination and its statistic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Elimination {
    /// Round and stage (1-based).
    pub round: usize,
    /// Stage within the round (1-based).
    pub stage: usize,
    /// The entry it lost to.
    pub by: usize,
    /// The paired comparison (the winner minus this entry).
    pub test: Paired,
    /// The p-value it had to beat (the level over the stage's comparisons).
    pub level: f64,
}

/// One entry of the race.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Its identity (a normal form): proposals with the same key are one entry.
    pub key: String,
    /// For people (a formula, a reference's name).
    pub label: String,
    /// What it trains: the reward's source text.
    #[serde(default)]
    pub text: String,
    /// Reference or proposal.
    pub kind: Kind,
    /// The round it joined (0 for references).
    pub round: usize,
    /// Score per block index.
    pub scores: BTreeMap<usize, f64>,
    /// In the race or why not.
    pub status: Status,
}

impl Entry {
    fn alive(&self) -> bool {
        self.status == Status::Alive
    }

    /// Mean over `blocks` (each must be scored).
    fn mean_on(&self, blocks: &[usize]) -> f64 {
        let score = |b| self.scores.get(b).copied().unwrap_or(0.0);
        blocks.iter().map(score).sum::<f64>() / blocks.len().max(1) as f64
    }

    /// The block it scored best on (the first on ties): where its best
    /// policy is.
    pub fn best_block(&self) -> Option<usize> {
        self.scores
            .iter()
            .reduce(|a, b| if b.1 > a.1 { b } else { a })
            .map(|(b, _)| *b)
    }

    /// Mean over every scored block (0 when none).
    pub fn mean(&self) -> f64 {
        self.scores.values().sum::<f64>() / self.scores.len().max(1) as f64
    }
}

/// A one-sided paired comparison of `a` over `b` on their common blocks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Paired {
    /// Common blocks.
    pub blocks: usize,
    /// Mean of `a − b`.
    pub mean_diff: f64,
    /// Sample standard deviation of the differences.
    pub sd: f64,
    /// The t statistic (±∞ when the differences do not vary).
    pub t: f64,
    /// P(a difference at least this large | no true difference).
    pub p: f64,
}

/// The paired t-test of `a − b` over `blocks` (at least 2), one-sided for `a > b`.
pub fn paired(a: &Entry, b: &Entry, blocks: &[usize]) -> Option<Paired> {
    let d: Vec<f64> = blocks
        .iter()
        .filter_map(|k| Some(a.scores.get(k)? - b.scores.get(k)?))
        .collect();
    let n = d.len();
    if n < 2 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let var = d.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
    let sd = var.sqrt();
    let (t, p) = if sd > 1e-12 {
        let t = mean / (sd / (n as f64).sqrt());
        let dist = StudentsT::new(0.0, 1.0, (n - 1) as f64).ok()?;
        (t, 1.0 - dist.cdf(t))
    } else if mean > 0.0 {
        (f64::INFINITY, 0.0)
    } else {
        (if mean < 0.0 { f64::NEG_INFINITY } else { 0.0 }, 1.0)
    };
    Some(Paired {
        blocks: n,
        mean_diff: mean,
        sd,
        t,
        p,
    })
}

/// The paired difference `a − b` over their common blocks, with its
/// two-sided t interval (for people: "+0.01 [-0.03, +0.05]").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// Common blocks.
    pub blocks: usize,
    /// Mean of `a − b`.
    pub mean: f64,
    /// The two-sided t interval at `level`; `None` with one block.
    pub interval: Option<(f64, f64)>,
    /// The interval's level.
    #[serde(default)]
    pub level: f64,
}

impl Difference {
    /// `+0.010 [-0.030, +0.050] over 5 seeds (90% interval)`.
    pub fn describe(&self) -> String {
        let seeds = if self.blocks == 1 { "seed" } else { "seeds" };
        match self.interval {
            Some((lo, hi)) => format!(
                "{:+.3} [{lo:+.3}, {hi:+.3}] over {} {seeds} ({:.0}% interval)",
                self.mean,
                self.blocks,
                100.0 * self.level
            ),
            None => format!("{:+.3} on {} {seeds} (no interval)", self.mean, self.blocks),
        }
    }
}

/// `a − b` on the blocks both were scored on, with its two-sided interval
/// at `level`; `None` when there are none. At `level = 2c − 1` the lower
/// bound is positive exactly when the one-sided paired test at confidence
/// `c` rejects "no better" — the race's own question.
pub fn difference(a: &Entry, b: &Entry, level: f64) -> Option<Difference> {
    let d: Vec<f64> = a
        .scores
        .iter()
        .filter_map(|(k, x)| Some(x - b.scores.get(k)?))
        .collect();
    let n = d.len();
    if n == 0 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let interval = (n >= 2).then(|| {
        let var = d.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
        let q = StudentsT::new(0.0, 1.0, (n - 1) as f64)
            .map_or(f64::NAN, |t| t.inverse_cdf(0.5 + level / 2.0));
        let half = q * (var / n as f64).sqrt();
        (mean - half, mean + half)
    });
    Some(Difference {
        blocks: n,
        mean,
        interval,
        level,
    })
}

/// One stage of one round, as `race.json` keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Round (1-based).
    pub round: usize,
    /// Stage within the round (1-based).
    pub stage: usize,
    /// Blocks every contender had.
    pub blocks: usize,
    /// The contenders (entry indices).
    pub contenders: Vec<usize>,
    /// The best by mean.
    pub best: usize,
    /// Eliminated here.
    pub eliminated: Vec<usize>,
    /// Retired here (not promoted).
    pub retired: Vec<usize>,
}

/// What a round gives the search.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundOutcome {
    /// The incumbent after the round.
    pub incumbent: usize,
    /// Per new entry of the round (in the order given): its stage-1 mean
    /// paired difference to the incumbent the round started with — the
    /// comparable number the Meta-Optimizer learns from.
    pub advantages: Vec<f64>,
    /// The incumbent's stage-1 mean the advantages are measured from (a
    /// rejected formula, scoring 0, gets `-base`).
    #[serde(default)]
    pub base: f64,
}

/// Trains what a stage needs: `(entry, block)` pairs in, one score each out.
pub type Train<'a> = dyn FnMut(&Race, &[(usize, usize)]) -> Result<Vec<f64>> + 'a;

/// The race: entries, their scores per block, the incumbent, the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Race {
    /// Stages and test.
    pub config: RaceConfig,
    /// Every entry ever in the race.
    pub entries: Vec<Entry>,
    /// The incumbent (the best entry so far, kept until beaten).
    pub incumbent: Option<usize>,
    /// Every stage of every round.
    pub stages: Vec<StageRecord>,
    /// Rounds run.
    pub rounds: usize,
}

impl Race {
    /// A race with `references` (`(key, label, text)`), none scored yet.
    pub fn new(config: RaceConfig, references: &[(String, String, String)]) -> Race {
        let mut race = Race {
            config,
            entries: Vec::new(),
            incumbent: None,
            stages: Vec::new(),
            rounds: 0,
        };
        for (key, label, text) in references {
            race.join(key, label, text, Kind::Reference, 0);
        }
        race
    }

    /// Makes `key` (added when new, as a proposal of round 0) the incumbent
    /// the next round defends: a population search's champion, raced again
    /// from the policy it produced.
    pub fn defend(&mut self, key: &str, label: &str, text: &str) -> usize {
        let (i, _) = self.join(key, label, text, Kind::Proposal, 0);
        self.incumbent = Some(i);
        i
    }

    /// The entry of `key`, added when new; `(index, added)`.
    pub fn join(
        &mut self,
        key: &str,
        label: &str,
        text: &str,
        kind: Kind,
        round: usize,
    ) -> (usize, bool) {
        if let Some(i) = self.entries.iter().position(|e| e.key == key) {
            return (i, false);
        }
        self.entries.push(Entry {
            key: key.to_string(),
            label: label.to_string(),
            text: text.to_string(),
            kind,
            round,
            scores: BTreeMap::new(),
            status: Status::Alive,
        });
        (self.entries.len() - 1, true)
    }

    /// Runs one round over the new proposals `new` (entry indices from
    /// [`Race::join`]; entries already scored are raced on what they have).
    pub fn round(&mut self, new: &[usize], train: &mut Train<'_>) -> Result<RoundOutcome> {
        self.rounds += 1;
        let round = self.rounds;
        let mut contenders: Vec<usize> = (0..self.entries.len())
            .filter(|&i| {
                let e = &self.entries[i];
                e.alive() && (e.kind == Kind::Reference || Some(i) == self.incumbent)
            })
            .collect();
        for &i in new {
            if self.entries[i].alive() && !contenders.contains(&i) {
                contenders.push(i);
            }
        }
        if contenders.is_empty() {
            bail!("race round {round}: no entry to race");
        }
        let mut before = None;
        let stages = self.config.stages.clone();
        for (k, &n) in stages.iter().enumerate() {
            let blocks: Vec<usize> = (0..n).collect();
            self.fill(&contenders, &blocks, train)?;
            if k == 0 {
                if self.incumbent.is_none() {
                    self.incumbent = self.best_of_kind(&contenders, &blocks);
                }
                before = self.incumbent;
            }
            let retired = if k == 0 {
                self.promote(round, new, &mut contenders, &blocks)
            } else {
                Vec::new()
            };
            let last = k + 1 == stages.len();
            let (best, eliminated) = self.eliminate((round, k + 1), &contenders, &blocks, last);
            self.stages.push(StageRecord {
                round,
                stage: k + 1,
                blocks: n,
                contenders: contenders.clone(),
                best,
                eliminated,
                retired,
            });
            contenders.retain(|&i| self.entries[i].alive());
        }
        let last: Vec<usize> = (0..self.config.max_blocks()).collect();
        if self.incumbent.is_none_or(|i| !self.entries[i].alive()) {
            self.incumbent = self.best_by_mean(&contenders, &last);
        }
        let incumbent = self.incumbent.unwrap_or(contenders[0]);
        let first: Vec<usize> = (0..stages[0]).collect();
        let base = before.map_or(0.0, |b| self.entries[b].mean_on(&first));
        let advantages = new
            .iter()
            .map(|&i| self.entries[i].mean_on(&first) - base)
            .collect();
        Ok(RoundOutcome {
            incumbent,
            advantages,
            base,
        })
    }

    /// Scores every contender on every block of `blocks` it lacks.
    fn fill(
        &mut self,
        contenders: &[usize],
        blocks: &[usize],
        train: &mut Train<'_>,
    ) -> Result<()> {
        let need: Vec<(usize, usize)> = contenders
            .iter()
            .flat_map(|&i| blocks.iter().map(move |&b| (i, b)))
            .filter(|(i, b)| !self.entries[*i].scores.contains_key(b))
            .collect();
        if need.is_empty() {
            return Ok(());
        }
        let scores = train(self, &need)?;
        if scores.len() != need.len() {
            bail!(
                "race: {} scores for {} inner runs",
                scores.len(),
                need.len()
            );
        }
        for (&(i, b), s) in need.iter().zip(scores) {
            self.entries[i]
                .scores
                .insert(b, if s.is_finite() { s } else { 0.0 });
        }
        Ok(())
    }

    /// Keeps the best `promote` new proposals among `contenders` (and every
    /// other contender); returns the retired ones.
    fn promote(
        &mut self,
        round: usize,
        new: &[usize],
        contenders: &mut Vec<usize>,
        blocks: &[usize],
    ) -> Vec<usize> {
        let mut fresh: Vec<usize> = contenders
            .iter()
            .copied()
            .filter(|i| new.contains(i) && Some(*i) != self.incumbent)
            .filter(|&i| self.entries[i].kind == Kind::Proposal)
            .collect();
        // Best first; the earlier entry on ties (deterministic).
        fresh.sort_by(|&a, &b| {
            let (ma, mb) = (
                self.entries[a].mean_on(blocks),
                self.entries[b].mean_on(blocks),
            );
            mb.total_cmp(&ma).then(a.cmp(&b))
        });
        let retired: Vec<usize> = fresh.iter().skip(self.config.promote).copied().collect();
        for &i in &retired {
            self.entries[i].status = Status::Retired { round };
        }
        contenders.retain(|i| !retired.contains(i));
        retired
    }

    /// The stage's best by mean, and the contenders it eliminates: every
    /// contender but the incumbent that a Bonferroni-corrected paired test
    /// finds worse than the best; at the round's `last` stage also the
    /// incumbent, when the best beats it in one paired test at the
    /// configured level (elitism: one question per round, asked with the
    /// most blocks).
    fn eliminate(
        &mut self,
        at: (usize, usize),
        contenders: &[usize],
        blocks: &[usize],
        last: bool,
    ) -> (usize, Vec<usize>) {
        let best = self
            .best_by_mean(contenders, blocks)
            .unwrap_or(contenders[0]);
        let alpha = 1.0 - self.config.confidence;
        let others: Vec<usize> = contenders
            .iter()
            .copied()
            .filter(|&i| i != best && Some(i) != self.incumbent)
            .collect();
        let level = alpha / others.len().max(1) as f64;
        let mut tests: Vec<(usize, f64)> = others.iter().map(|&i| (i, level)).collect();
        if let Some(inc) = self
            .incumbent
            .filter(|&i| last && i != best && contenders.contains(&i))
        {
            tests.push((inc, alpha));
        }
        let mut out = Vec::new();
        for (i, level) in tests {
            let Some(test) = paired(&self.entries[best], &self.entries[i], blocks) else {
                continue;
            };
            if test.p < level {
                self.entries[i].status = Status::Eliminated(Elimination {
                    round: at.0,
                    stage: at.1,
                    by: best,
                    test,
                    level,
                });
                out.push(i);
            }
        }
        (best, out)
    }

    /// The best of `among` by mean over `blocks`; the earlier on ties.
    fn best_by_mean(&self, among: &[usize], blocks: &[usize]) -> Option<usize> {
        among.iter().copied().reduce(|a, b| {
            if self.entries[b].mean_on(blocks) > self.entries[a].mean_on(blocks) {
                b
            } else {
                a
            }
        })
    }

    /// The first incumbent: the best reference, or the best entry when the
    /// race has no reference.
    fn best_of_kind(&self, among: &[usize], blocks: &[usize]) -> Option<usize> {
        let refs: Vec<usize> = among
            .iter()
            .copied()
            .filter(|&i| self.entries[i].kind == Kind::Reference)
            .collect();
        self.best_by_mean(if refs.is_empty() { among } else { &refs }, blocks)
    }

    /// Entries scored on every block of the last stage, best mean first
    /// (the earlier on ties): the ones the race knows best.
    pub fn finalists(&self) -> Vec<usize> {
        let n = self.config.max_blocks();
        let mut out: Vec<usize> = (0..self.entries.len())
            .filter(|&i| (0..n).all(|b| self.entries[i].scores.contains_key(&b)))
            .collect();
        out.sort_by(|&a, &b| {
            self.entries[b]
                .mean()
                .total_cmp(&self.entries[a].mean())
                .then(a.cmp(&b))
        });
        out
    }

    /// The incumbent entry.
    pub fn winner(&self) -> Option<&Entry> {
        self.incumbent.map(|i| &self.entries[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A toy objective: entry `key` has true mean `means[key]`; the score on
    /// block `b` is the mean plus a block effect shared by every entry and
    /// its own noise, all derived from `(seed, key, b)`.
    fn toy(
        means: &[f64],
        noise: f64,
        shared: f64,
        seed: u64,
    ) -> impl FnMut(&Race, &[(usize, usize)]) -> Result<Vec<f64>> {
        let means = means.to_vec();
        move |race: &Race, need: &[(usize, usize)]| {
            Ok(need
                .iter()
                .map(|&(i, b)| {
                    let k: usize = race.entries[i].key.parse().unwrap();
                    let stream = crate::outer::stream;
                    let mut block = ChaCha8Rng::seed_from_u64(stream(seed, b as u64));
                    let mut own =
                        ChaCha8Rng::seed_from_u64(stream(stream(seed, 1000 + k as u64), b as u64));
                    let g = |r: &mut ChaCha8Rng| {
                        // Irwin-Hall: a near-normal draw with sd 1.
                        (0..12).map(|_| r.random::<f64>()).sum::<f64>() - 6.0
                    };
                    means[k] + shared * g(&mut block) + noise * g(&mut own)
                })
                .collect())
        }
    }

    /// References 0..r, then `rounds` rounds of `per` proposals with keys
    /// following on; returns the winner's key.
    fn race(means: &[f64], refs: usize, per: usize, noise: f64, seed: u64) -> (usize, Race) {
        let refs_k: Vec<(String, String, String)> = (0..refs)
            .map(|k| (k.to_string(), format!("ref {k}"), String::new()))
            .collect();
        let mut race = Race::new(RaceConfig::default(), &refs_k);
        let mut train = toy(means, noise, 0.05, seed);
        let mut next = refs;
        let mut round = 0;
        while next < means.len() {
            round += 1;
            let new: Vec<usize> = (next..(next + per).min(means.len()))
                .map(|k| race.join(&k.to_string(), "p", "", Kind::Proposal, round).0)
                .collect();
            next += per;
            race.round(&new, &mut train).unwrap();
        }
        let w = race.winner().unwrap().key.parse().unwrap();
        (w, race)
    }

    #[test]
    fn paired_test_matches_a_hand_computation() {
        let mut a = Entry {
            key: "a".into(),
            label: String::new(),
            text: String::new(),
            kind: Kind::Proposal,
            round: 1,
            scores: BTreeMap::new(),
            status: Status::Alive,
        };
        let mut b = a.clone();
        for (k, (x, y)) in [(0.5, 0.3), (0.6, 0.5), (0.7, 0.4)].into_iter().enumerate() {
            a.scores.insert(k, x);
            b.scores.insert(k, y);
        }
        // d = [0.2, 0.1, 0.3]: mean 0.2, sd 0.1, t = 0.2 / (0.1 / √3) = 3.4641;
        // one-sided p with 2 df = 0.03709.
        let t = paired(&a, &b, &[0, 1, 2]).unwrap();
        assert!((t.mean_diff - 0.2).abs() < 1e-12 && (t.sd - 0.1).abs() < 1e-12);
        assert!((t.t - 3.464_101_6).abs() < 1e-6, "{t:?}");
        assert!((t.p - 0.037_09).abs() < 1e-4, "{t:?}");
        assert!(paired(&a, &b, &[0]).is_none());
        // No variation: certain either way.
        let c = a.clone();
        assert_eq!(paired(&a, &c, &[0, 1]).unwrap().p, 1.0);
    }

    #[test]
    fn differences_carry_a_t_interval() {
        let mk = |xs: &[f64]| Entry {
            key: String::new(),
            label: String::new(),
            text: String::new(),
            kind: Kind::Proposal,
            round: 1,
            scores: xs.iter().copied().enumerate().collect(),
            status: Status::Alive,
        };
        let (a, b) = (mk(&[0.5, 0.6, 0.7]), mk(&[0.3, 0.5, 0.4]));
        // d = [0.2, 0.1, 0.3]: mean 0.2, se 0.1/√3; t(0.975, 2) = 4.3027.
        let d = difference(&a, &b, 0.95).unwrap();
        let (lo, hi) = d.interval.unwrap();
        let half = 4.302_653 * 0.1 / 3f64.sqrt();
        assert!((d.mean - 0.2).abs() < 1e-12 && d.blocks == 3);
        assert!((lo - (0.2 - half)).abs() < 1e-5 && (hi - (0.2 + half)).abs() < 1e-5);
        assert_eq!(
            d.describe(),
            format!(
                "+0.200 [{:+.3}, {:+.3}] over 3 seeds (95% interval)",
                0.2 - half,
                0.2 + half
            )
        );
        let one = difference(&mk(&[0.5]), &b, 0.95).unwrap();
        assert_eq!((one.blocks, one.interval), (1, None));
        assert!(difference(&mk(&[]), &b, 0.95).is_none());
    }

    /// The interval at `2c − 1` clears 0 exactly when the one-sided test at
    /// `c` rejects: the words and the race never disagree.
    #[test]
    fn the_verdict_interval_matches_the_one_sided_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mk = |xs: Vec<f64>| Entry {
            key: String::new(),
            label: String::new(),
            text: String::new(),
            kind: Kind::Proposal,
            round: 1,
            scores: xs.into_iter().enumerate().collect(),
            status: Status::Alive,
        };
        for _ in 0..500 {
            let n = rng.random_range(2..7);
            let b: Vec<f64> = (0..n).map(|_| rng.random::<f64>()).collect();
            let shift = rng.random::<f64>() * 0.3;
            let a: Vec<f64> = b
                .iter()
                .map(|x| x + shift + 0.2 * (rng.random::<f64>() - 0.5))
                .collect();
            let (a, b) = (mk(a), mk(b));
            let blocks: Vec<usize> = (0..n).collect();
            let p = paired(&a, &b, &blocks).unwrap().p;
            let (lo, _) = difference(&a, &b, 0.9).unwrap().interval.unwrap();
            // inverse_cdf is good to 1e-3 relative: skip the knife-edge.
            if (p - 0.05).abs() > 2e-3 {
                assert_eq!(p < 0.05, lo > 0.0, "p {p} lo {lo}");
            }
        }
    }

    /// The true best, well above the others, is picked at least at the
    /// stated rate.
    #[test]
    fn the_race_picks_a_clearly_better_proposal() {
        let trials = 200;
        let mut right = 0;
        for s in 0..trials {
            // References 0.20, 0.25; proposals around them; key 9 is 0.40.
            let mut means = vec![0.20, 0.25, 0.22, 0.18, 0.24, 0.21, 0.23, 0.19];
            means.extend([0.20, 0.40, 0.22, 0.21]);
            let (w, _) = race(&means, 2, 5, 0.05, s);
            right += usize::from(w == 9);
        }
        eprintln!("picked the true best in {right} of {trials} races");
        assert!(
            right as f64 / trials as f64 >= 0.95,
            "right {right} of {trials}"
        );
    }

    /// When no proposal is better, the reference incumbent stays (a
    /// proposal worse than it by more than the noise never wins).
    #[test]
    fn no_worse_proposal_replaces_the_reference() {
        let trials = 200;
        let mut kept = 0;
        let mut worse = 0;
        for s in 0..trials {
            // Reference 1 (0.30) is the best; proposals are 0.20-0.30.
            let means = [
                0.10, 0.30, 0.25, 0.29, 0.20, 0.30, 0.28, 0.22, 0.30, 0.26, 0.27, 0.24,
            ];
            let (w, _) = race(&means, 2, 5, 0.05, 1000 + s);
            kept += usize::from(w == 1);
            worse += usize::from(means[w] < 0.30 - 0.05);
        }
        eprintln!("kept the reference in {kept} of {trials} races");
        assert_eq!(worse, 0, "a proposal worse by more than the noise won");
        assert!(
            kept as f64 / trials as f64 >= 0.9,
            "kept {kept} of {trials}"
        );
    }

    #[test]
    fn the_race_reproduces_from_its_seed_and_records_every_elimination() {
        let means = [0.2, 0.25, 0.3, 0.1, 0.45, 0.05, 0.28];
        let (w1, r1) = race(&means, 2, 5, 0.05, 7);
        let (w2, r2) = race(&means, 2, 5, 0.05, 7);
        assert_eq!((w1, &r1), (w2, &r2));
        assert_eq!(
            serde_json::to_string(&r1).unwrap(),
            serde_json::to_string(&r2).unwrap()
        );
        let back: Race = serde_json::from_str(&serde_json::to_string(&r1).unwrap()).unwrap();
        assert_eq!(back, r1);
        for e in &r1.entries {
            if let Status::Eliminated(el) = &e.status {
                assert!(el.test.p < el.level && el.test.blocks >= 2);
                assert!(r1.stages.iter().any(|s| {
                    s.round == el.round
                        && s.eliminated
                            .contains(&r1.entries.iter().position(|x| x == e).unwrap())
                }));
            }
        }
        // Every stage's contenders hold its blocks.
        for s in &r1.stages {
            for &i in &s.contenders {
                assert!((0..s.blocks).all(|b| r1.entries[i].scores.contains_key(&b)));
            }
        }
    }

    /// Each entry is trained at most once per block, and equal keys are one entry.
    #[test]
    fn an_entry_is_scored_once_per_block_and_keys_dedupe() {
        let mut race = Race::new(
            RaceConfig::default(),
            &[("0".into(), "ref".into(), String::new())],
        );
        let mut asked: Vec<(usize, usize)> = Vec::new();
        let mut inner = toy(&[0.2, 0.3, 0.4], 0.05, 0.0, 3);
        let mut train = |r: &Race, need: &[(usize, usize)]| {
            asked.extend_from_slice(need);
            inner(r, need)
        };
        for round in 1..=3 {
            let (a, _) = race.join("1", "p", "", Kind::Proposal, round);
            let (b, added) = race.join("2", "q", "", Kind::Proposal, round);
            assert_eq!(added, round == 1);
            race.round(&[a, b], &mut train).unwrap();
        }
        let mut sorted = asked.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(
            sorted.len(),
            asked.len(),
            "a block trained twice: {asked:?}"
        );
        assert_eq!(race.entries.len(), 3);
    }

    #[test]
    fn configs_are_checked() {
        assert!(RaceConfig::default().validate().is_ok());
        for bad in [
            RaceConfig {
                stages: vec![],
                ..RaceConfig::default()
            },
            RaceConfig {
                stages: vec![2, 2],
                ..RaceConfig::default()
            },
            RaceConfig {
                promote: 0,
                ..RaceConfig::default()
            },
            RaceConfig {
                confidence: 1.0,
                ..RaceConfig::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
