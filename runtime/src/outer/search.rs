//! One outer iteration of the search: sample a group of formulas, check
//! them, reuse the scores of formulas already trained under the same
//! condition, train the rest, and score every candidate on validation.
//!
//! The two searches differ only in where a candidate's inner runs start
//! ([`Start`]): DERL trains every candidate of every iteration from the same
//! initial policy (the same inner seeds, so the same initialisation and task
//! stream: scores are comparable across the whole run); DERL-pop starts each
//! iteration's candidates from the previous iteration's best policy (scores
//! are comparable within an iteration only).
//!
//! A formula is identified by its normal form under the run's advantage
//! estimator ([`invariance`], `derl::normal`): `0.2 * s + 0.1 * m` and
//! `0.6 * s + 0.3 * m + 1` give the same GRPO advantages, so the second is a
//! duplicate of the first — its score is reused, not retrained, and it is
//! left out of the Meta-Optimizer's update (each formula's score counts once
//! in the outer GRPO, the first time it is earned).

use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::config::RunConfig;
use super::exec::{self, InnerRecord, Job};
use super::race::{Kind, Race, RoundOutcome};
use super::{Best, Log, RunState, files, run_with_bars, short, stream};
use crate::gigpo::{AdvEstimator, Mode};
use crate::grpo::ScaleRewards;
use crate::meta::corpus::{self, CheckReport};
use crate::meta::{MetaOptimizer, MetaUpdateStats, Sample};
use derl::normal::Invariance;

/// What happened to one candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fate {
    /// The checker rejected it: score 0.
    Rejected,
    /// Same normal form (under the run's estimator) as an earlier candidate
    /// trained from the same start, whose runs all finished: its score was
    /// reused, and it is not part of the outer update.
    Duplicate,
    /// Trained (see its inner records' status).
    Trained,
}

/// Where a candidate's inner runs start.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// A fresh policy from the inner seed (every DERL candidate).
    Initial,
    /// A trained policy, relative to the run directory (DERL-pop).
    Policy(String),
}

impl Start {
    /// In words, for logs and results.
    pub fn describe(&self) -> String {
        match self {
            Start::Initial => "the initial policy".into(),
            Start::Policy(p) => format!("policy {p}"),
        }
    }
}

/// One sampled formula and what became of it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Candidate {
    /// Index in its group.
    pub index: usize,
    /// The sample (tokens, text, log-probability).
    pub sample: Sample,
    /// What the checker said.
    pub report: CheckReport,
    /// Its normal form's key under the run's estimator (`derl::normal`): the
    /// identity scores are reused by. Absent in records of older runs, whose
    /// candidates are then known by their canonical form.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<String>,
    /// Rejected, duplicate or trained.
    pub fate: Fate,
    /// Its entry in the round's race (accepted candidates).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub entry: Option<usize>,
    /// Its score: its entry's mean over the race's first stage (a failed
    /// run counts 0; 0 when rejected).
    pub score: f64,
    /// What the Meta-Optimizer learned from: the score minus the incumbent's
    /// on the same first-stage blocks (a paired difference, comparable
    /// across the group whatever the round's seeds).
    #[serde(default)]
    pub advantage: f64,
    /// For a duplicate: `(iteration, index)` of the candidate whose score it reuses.
    pub duplicate_of: Option<(usize, usize)>,
    /// Where its inner runs start.
    pub start: Start,
    /// Inner seeds (one run each).
    pub seeds: Vec<u64>,
    /// Its inner runs, one per seed (a trained candidate only).
    pub runs: Vec<InnerRecord>,
    /// Its directory (`seed-J/` per inner seed), relative to the run directory.
    pub dir: Option<String>,
}

/// `DIR/seed-J`: inner run `j` of a candidate directory.
pub fn seed_dir(dir: &str, j: usize) -> String {
    format!("{dir}/seed-{j}")
}

/// The policy that inner run `j` of a candidate directory wrote.
pub fn policy_path(dir: &str, j: usize) -> String {
    format!("{}/{}", seed_dir(dir, j), crate::train::files::POLICY)
}

/// The seed of race block `b`: every entry of a race is scored on the same
/// blocks (common random numbers: the same initialisation and task stream),
/// so differences between entries on a block are paired.
pub fn block_seed(cfg: &RunConfig, b: usize) -> u64 {
    stream(cfg.seed, 10_000 + b as u64)
}

/// The families of race block `b` under leave-one-family-out validation:
/// its inner runs train on `train` and are scored on `held_out`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BlockFamilies {
    /// The seen families training draws from (all but `held_out`).
    pub train: Vec<String>,
    /// The seen family validation draws from.
    pub held_out: String,
}

/// What block `b` trains and validates on: with `outer.validation =
/// "held-out-family"`, seen family `order[b mod n]` is held out, where
/// `order` is a permutation of the seen families drawn from the run's seed.
/// Every entry of the race gets the same family on the same block (the
/// blocks stay common random numbers), each family is held out once every
/// `n` blocks, and over outer seeds each is stage 1's family equally often.
/// `None` with `outer.validation = "seen"` (the inner config decides).
pub fn block_families(cfg: &RunConfig, b: usize) -> Option<BlockFamilies> {
    use rand::seq::SliceRandom;
    if cfg.validation() != super::config::Validation::HeldOutFamily {
        return None;
    }
    let seen = crate::env::info(&cfg.inner.env.name).ok()?.seen_families;
    if seen.len() < 2 {
        return None;
    }
    let mut order: Vec<usize> = (0..seen.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(stream(cfg.seed, 20_000)));
    let held = order[b % seen.len()];
    Some(BlockFamilies {
        train: (0..seen.len())
            .filter(|&i| i != held)
            .map(|i| seen[i].to_string())
            .collect(),
        held_out: seen[held].to_string(),
    })
}

/// Where entry `e`'s run on block `b` lives, relative to the run directory:
/// `race/eNNN/seed-B` (DERL: one race over the whole run) or
/// `race/round-RRR/eNNN/seed-B` (DERL-pop: a race per round, from its start).
pub fn block_dir(cfg: &RunConfig, round: usize, e: usize, b: usize) -> String {
    seed_dir(&entry_dir(cfg, round, e), b)
}

/// The folder of entry `e`'s runs in `round`'s race.
pub fn entry_dir(cfg: &RunConfig, round: usize, e: usize) -> String {
    if cfg.outer.population {
        format!("{}/round-{round:03}/e{e:03}", files::RACE)
    } else {
        format!("{}/e{e:03}", files::RACE)
    }
}

/// Inner run `seed` of a candidate under the search's condition: from
/// `start`, validation every `outer.eval_every` steps, scored by
/// `outer.score`, no test split (the outer loop never sees one).
pub(super) fn candidate_job(
    cfg: &RunConfig,
    dir: &Path,
    start: &Start,
    label: String,
    reward: &crate::reward::Reward,
    seed: u64,
    out: std::path::PathBuf,
) -> Job {
    let mut icfg = cfg.inner.clone();
    icfg.seed = seed;
    icfg.eval.every = cfg.outer.eval_every;
    Job {
        label,
        reward: reward.clone(),
        cfg: icfg,
        out,
        init: match start {
            Start::Initial => None,
            Start::Policy(p) => Some(dir.join(p)),
        },
        evaluate_tests: false,
        score: cfg.outer.score,
        measure: cfg.outer.measure,
        cache: Some(dir.join(super::files::CACHE)),
    }
}

/// A reference's standing in the race, for plots and results: its mean over
/// the blocks of stage 1 (the number every proposal is first read against).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// The reference's name (`outcome`, a user's file stem).
    pub name: String,
    /// Its stage-1 score (mean over the first stage's blocks).
    pub score: f64,
    /// Its inner runs in the race, block by block.
    pub runs: Vec<InnerRecord>,
}

/// One inner run of the race: an entry on a block.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RaceRun {
    /// The entry (index in the round's race).
    pub entry: usize,
    /// The block.
    pub block: usize,
    /// Its inner seed.
    pub seed: u64,
    /// Its directory, relative to the run directory.
    pub dir: String,
    /// What it gave.
    pub record: InnerRecord,
}

/// What a race entry trains: a reference's file as written; a proposal as
/// the search checked it (a complete file with its `use` line, which an
/// external trainer receives as `reward.drl`).
pub(super) fn entry_reward(
    domain: &str,
    kind: Kind,
    label: &str,
    text: &str,
) -> Result<crate::reward::Reward> {
    if kind == Kind::Proposal {
        let compiler = corpus::compiler(domain);
        if let (_, Some(r)) = corpus::check_formula(&compiler, text, text) {
            return Ok(r);
        }
    }
    Ok(crate::reward::Reward::compile(domain, label, text)?.0)
}

/// What the inner runs of one round share.
struct Blocks<'a> {
    dir: &'a Path,
    cfg: &'a RunConfig,
    start: &'a Start,
    round: usize,
    log: &'a Log,
    domain: &'a str,
}

impl Blocks<'_> {
    fn reward(&self, entry: &super::race::Entry) -> Result<crate::reward::Reward> {
        entry_reward(self.domain, entry.kind, &entry.label, &entry.text)
    }

    /// Trains `need` (`(entry, block)`) — or reads back runs that finished
    /// before a kill — and returns their scores; every run lands in `runs`.
    fn train(
        &self,
        race: &Race,
        need: &[(usize, usize)],
        stage: usize,
        runs: &mut Vec<RaceRun>,
        resumed: &mut usize,
    ) -> Result<Vec<f64>> {
        let cfg = self.cfg;
        let mut recs: Vec<Option<InnerRecord>> = vec![None; need.len()];
        let mut jobs = Vec::new();
        let mut slots = Vec::new();
        let mut rewards: HashMap<usize, crate::reward::Reward> = HashMap::new();
        for (k, &(e, b)) in need.iter().enumerate() {
            let out = self.dir.join(block_dir(cfg, self.round, e, b));
            if let Some(rec) = exec::read_record(&out) {
                // Finished before a kill: reuse it instead of retraining.
                *resumed += 1;
                self.log.event(
                    json!({"event": "inner_reused", "iteration": self.round, "entry": e,
                           "block": b, "score": rec.score}),
                    format!(
                        "  e{e} seed {b}: reusing the finished inner result from the interrupted attempt (score {:.3})",
                        rec.score
                    ),
                );
                recs[k] = Some(rec);
                continue;
            }
            let entry = &race.entries[e];
            let reward = match rewards.get(&e) {
                Some(r) => r.clone(),
                None => {
                    let r = self.reward(entry)?;
                    rewards.insert(e, r.clone());
                    r
                }
            };
            let label = format!("round {} e{e} seed {b}", self.round);
            let mut job = candidate_job(
                cfg,
                self.dir,
                self.start,
                label,
                &reward,
                block_seed(cfg, b),
                out,
            );
            if cfg.race.at_final_budget(b) {
                job.cfg.grpo.max_steps = cfg.final_max_steps();
            }
            if let Some(f) = block_families(cfg, b) {
                job.cfg.env.train_families = f.train;
                job.cfg.env.validation_families = vec![f.held_out];
            }
            jobs.push(job);
            slots.push(k);
        }
        let what = format!("race round {} stage {stage}", self.round);
        let done = run_with_bars(
            self.log,
            &super::executor::Executor::of(cfg, self.dir),
            &jobs,
            cfg.outer.inner_time_limit_s,
            &what,
        )?;
        for (rec, k) in done.into_iter().zip(slots) {
            recs[k] = Some(rec);
        }
        let mut scores = Vec::with_capacity(need.len());
        for (&(e, b), rec) in need.iter().zip(recs) {
            let record = rec.unwrap_or_else(|| exec::failed_record("not run"));
            scores.push(record.score);
            runs.push(RaceRun {
                entry: e,
                block: b,
                seed: block_seed(cfg, b),
                dir: block_dir(cfg, self.round, e, b),
                record,
            });
        }
        Ok(scores)
    }
}

/// The race's references, `(key, name, text)`: keyed by normal form like
/// every proposal, so a proposal equal to a reference is that entry.
fn reference_entries(
    compiler: &derl::Compiler,
    sources: &[(String, String)],
    inv: Invariance,
) -> Vec<(String, String, String)> {
    sources
        .iter()
        .map(|(name, text)| {
            let key = normal_key(compiler, text, inv).unwrap_or_else(|| text.clone());
            (key, name.clone(), text.clone())
        })
        .collect()
}

/// The race this round runs in: DERL's one race over the run (created with
/// the references at the first round), or for DERL-pop a new race from this
/// round's start in which the previous round's winner defends its place
/// against the references and the new proposals.
fn round_race<'a>(
    cfg: &RunConfig,
    state: &'a mut RunState,
    compiler: &derl::Compiler,
    inv: Invariance,
) -> &'a mut Race {
    let refs = reference_entries(compiler, &state.reference_sources, inv);
    let fresh = state.races.is_empty() || cfg.outer.population;
    if fresh {
        let champion = state
            .races
            .last()
            .and_then(Race::winner)
            .map(|w| (w.key.clone(), w.label.clone(), w.text.clone()));
        let mut race = Race::new(cfg.race.clone(), &refs);
        if let Some((key, label, text)) = champion {
            race.defend(&key, &label, &text);
        }
        state.races.push(race);
    }
    let n = state.races.len();
    &mut state.races[n - 1]
}

/// How diverse one group was.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Diversity {
    /// Candidates whose score was reused (`Fate::Duplicate`).
    pub duplicates: usize,
    /// Distinct formulas in the group (by canonical form; unresolved ones by text).
    pub distinct: usize,
    /// Distinct formulas never sampled in an earlier iteration.
    pub novel: usize,
    /// Candidates holding an operation on constants only.
    pub constant_ops: usize,
    /// Candidates reading nothing but the outcome.
    pub outcome_only: usize,
}

/// One outer iteration.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct IterationRecord {
    /// 1-based.
    pub iteration: usize,
    /// Where this iteration's candidates started.
    pub start: Start,
    /// The group.
    pub candidates: Vec<Candidate>,
    /// Best score earned in this iteration (trained here; reused scores do
    /// not count as new), 0 when none was trained.
    pub best: f64,
    /// Mean of the scores earned in this iteration (trained or rejected
    /// here; duplicates left out).
    pub mean: f64,
    /// Mean of the scores the outer GRPO step saw: the group without its
    /// duplicates.
    pub group_mean: f64,
    /// Duplicates, distinct and novel formulas, constant operations.
    pub diversity: Diversity,
    /// Every inner run the round's race trained (proposals, references,
    /// the incumbent), block by block.
    #[serde(default)]
    pub race_runs: Vec<RaceRun>,
    /// The round's outcome: the incumbent after it, the advantages.
    #[serde(default)]
    pub outcome: Option<RoundOutcome>,
    /// The Meta-Optimizer update.
    pub update: MetaUpdateStats,
    /// Inner results found on disk from an interrupted attempt and reused.
    pub resumed_inner: usize,
    /// Wall seconds.
    pub seconds: f64,
}

/// The reward transforms the run's inner advantage estimator cannot see
/// (docs/derl-run.md has the proofs): GRPO with group or batch scaling
/// ignores positive affine maps, without scaling offsets only. GiGPO's
/// episode level is GRPO's; its step level normalises discounted returns
/// `gamma^k * R` within anchor groups whose steps lie `k` steps before their
/// episode's end for different `k`, so an offset `b` becomes `gamma^k * b`
/// and cancels only with `gamma = 1` (or a step weight of 0); a positive
/// scale cancels under `mean_std_norm`. An external trainer's estimator is
/// unknown: nothing is assumed.
pub fn invariance(cfg: &RunConfig) -> Invariance {
    if !cfg.inner.command.is_empty() {
        return Invariance::Exact;
    }
    let a = &cfg.inner.algorithm;
    match a.adv_estimator {
        AdvEstimator::Grpo => match cfg.inner.grpo.scale_rewards {
            ScaleRewards::Group | ScaleRewards::Batch => Invariance::Affine,
            ScaleRewards::None => Invariance::Offset,
        },
        AdvEstimator::Gigpo => {
            let offset_blind = a.gamma == 1.0 || a.gigpo.step_advantage_w == 0.0;
            match (a.gigpo.mode, offset_blind) {
                (Mode::MeanStdNorm, true) => Invariance::Affine,
                (Mode::MeanStdNorm, false) => Invariance::Scale,
                (Mode::MeanNorm, true) => Invariance::Offset,
                (Mode::MeanNorm, false) => Invariance::Exact,
            }
        }
    }
}

/// The key of an accepted formula: its normal form under `inv`.
fn normal_key(compiler: &derl::Compiler, text: &str, inv: Invariance) -> Option<String> {
    let compiled = compiler.compile(&derl::SourceFile::new(text, text));
    compiled
        .program
        .as_ref()
        .map(|p| derl::normal::normal_form(p, inv).key())
}

/// The identity a candidate's score is reused by.
fn reuse_form(c: &Candidate) -> Option<&String> {
    c.normal.as_ref().or(c.report.canonical.as_ref())
}

/// The identity used to count distinct formulas.
fn form(c: &Candidate) -> String {
    c.report
        .canonical
        .clone()
        .unwrap_or_else(|| c.sample.text.clone())
}

/// Duplicates, distinct and novel formulas of `group`, given the forms of
/// earlier iterations.
pub fn diversity(group: &[Candidate], earlier: &HashSet<String>) -> Diversity {
    let forms: HashSet<String> = group.iter().map(form).collect();
    Diversity {
        duplicates: group.iter().filter(|c| c.fate == Fate::Duplicate).count(),
        novel: forms.iter().filter(|f| !earlier.contains(*f)).count(),
        distinct: forms.len(),
        constant_ops: group.iter().filter(|c| c.report.constant_op).count(),
        outcome_only: group
            .iter()
            .filter(|c| c.report.accepted && !c.report.beyond_outcome)
            .count(),
    }
}

/// The whole search at a glance (`results.json`, `results.md`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SearchSummary {
    /// Candidates sampled.
    pub candidates: usize,
    /// Of those, accepted by the checker.
    pub accepted: usize,
    /// Distinct formulas sampled (by canonical form; unresolved ones by text).
    pub distinct: usize,
    /// Candidates trained (not rejected, not a duplicate).
    pub trained: usize,
    /// Share of candidates whose score was reused.
    pub duplicate_share: f64,
    /// Share of candidates holding an operation on constants only.
    pub constant_op_share: f64,
    /// Share of accepted candidates reading nothing but the outcome.
    pub outcome_only_share: f64,
}

/// Totals over `history`.
pub fn summary(history: &[IterationRecord]) -> SearchSummary {
    let all: Vec<&Candidate> = history.iter().flat_map(|h| &h.candidates).collect();
    let n = all.len().max(1) as f64;
    let accepted = all.iter().filter(|c| c.report.accepted).count();
    SearchSummary {
        candidates: all.len(),
        accepted,
        distinct: all.iter().map(|c| form(c)).collect::<HashSet<_>>().len(),
        trained: all.iter().filter(|c| c.fate == Fate::Trained).count(),
        duplicate_share: all.iter().filter(|c| c.fate == Fate::Duplicate).count() as f64 / n,
        constant_op_share: all.iter().filter(|c| c.report.constant_op).count() as f64 / n,
        outcome_only_share: all
            .iter()
            .filter(|c| c.report.accepted && !c.report.beyond_outcome)
            .count() as f64
            / accepted.max(1) as f64,
    }
}

/// What the outer GRPO step learns from: every candidate but the duplicates
/// (whose score was earned by another candidate, here or earlier, and counts
/// there), so one formula's noisy score never weighs twice.
fn update_batch(group: &[Candidate]) -> (Vec<Sample>, Vec<f64>) {
    group
        .iter()
        .filter(|c| c.fate != Fate::Duplicate)
        .map(|c| (c.sample.clone(), c.advantage))
        .unzip()
}

/// Best and mean of the scores earned in `group` (trained or rejected here).
fn fresh_stats(group: &[Candidate]) -> (f64, f64) {
    let fresh: Vec<f64> = group
        .iter()
        .filter(|c| c.fate != Fate::Duplicate)
        .map(|c| c.score)
        .collect();
    let best = group
        .iter()
        .filter(|c| c.fate == Fate::Trained)
        .map(|c| c.score)
        .fold(0.0, f64::max);
    let mean = fresh.iter().sum::<f64>() / fresh.len().max(1) as f64;
    (best, mean)
}

/// One outer iteration: sample, check, join the race, race, update.
pub(super) fn iteration(
    dir: &Path,
    cfg: &RunConfig,
    state: &mut RunState,
    meta: &mut MetaOptimizer,
    log: &Log,
) -> Result<IterationRecord> {
    let t = Instant::now();
    let it = state.iterations_done + 1;
    let mut rng = ChaCha8Rng::seed_from_u64(stream(cfg.seed, 100 + it as u64));
    let samples = meta.sample(cfg.outer.candidates, cfg.meta.temperature, &mut rng);
    let domain = cfg.domain()?;
    let compiler = corpus::compiler(domain);
    let start = match (&state.pop_policy, cfg.outer.population) {
        (Some(p), true) => Start::Policy(p.clone()),
        _ => Start::Initial,
    };
    let inv = invariance(cfg);
    let first_of = first_candidates(&state.history);
    let earlier: HashSet<String> = state
        .history
        .iter()
        .flat_map(|h| h.candidates.iter().map(form))
        .collect();
    let first_round = state.references.is_none();
    let race = round_race(cfg, state, &compiler, inv);
    let (mut cands, new) = join(race, samples, &compiler, inv, &start, it, &first_of);
    for c in &cands {
        log_candidate(log, it, c);
    }
    let mut runs = Vec::new();
    let mut resumed = 0;
    let mut stage = 0;
    let blocks = Blocks {
        dir,
        cfg,
        start: &start,
        round: it,
        log,
        domain,
    };
    let outcome = race.round(&new, &mut |r: &Race, need: &[(usize, usize)]| {
        stage += 1;
        blocks.train(r, need, stage, &mut runs, &mut resumed)
    })?;
    settle(&mut cands, race, &new, &outcome, &runs, cfg, it);
    log_round(log, it, race, &outcome, inv, &cands);
    let best = incumbent_best(cfg, race, it, &cands);
    let references = first_round.then(|| race_references(race, &runs));
    let (samples, scores) = update_batch(&cands);
    let update = if samples.is_empty() {
        MetaUpdateStats::default()
    } else {
        meta.update(&samples, &scores)?
    };
    if references.is_some() {
        state.references = references;
    }
    if let Some(b) = best {
        if cfg.outer.population {
            state.pop_policy = Some(b.policy.clone());
        }
        state.best = Some(b);
    }
    let (best, mean) = fresh_stats(&cands);
    Ok(IterationRecord {
        iteration: it,
        start,
        best,
        mean,
        group_mean: cands
            .iter()
            .filter(|c| c.fate != Fate::Duplicate)
            .map(|c| c.score)
            .sum::<f64>()
            / scores.len().max(1) as f64,
        diversity: diversity(&cands, &earlier),
        candidates: cands,
        update,
        race_runs: runs,
        outcome: Some(outcome),
        resumed_inner: resumed,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The first candidate `(iteration, index)` of every race entry so far
/// (a later candidate of the same entry is its duplicate).
fn first_candidates(history: &[IterationRecord]) -> HashMap<usize, (usize, usize)> {
    let mut out = HashMap::new();
    for h in history {
        for c in &h.candidates {
            if let (Fate::Trained, Some(e)) = (c.fate, c.entry) {
                out.entry(e).or_insert((h.iteration, c.index));
            }
        }
    }
    out
}

/// Checks the samples and joins the accepted ones to the race: a new entry
/// races; one whose normal form is already an entry (earlier, a reference,
/// or earlier in this group) is a duplicate. Returns the candidates and the
/// new entries, in order.
fn join(
    race: &mut Race,
    samples: Vec<Sample>,
    compiler: &derl::Compiler,
    inv: Invariance,
    start: &Start,
    it: usize,
    first_of: &HashMap<usize, (usize, usize)>,
) -> (Vec<Candidate>, Vec<usize>) {
    let mut cands = Vec::with_capacity(samples.len());
    let mut new = Vec::new();
    let mut in_group: HashMap<usize, usize> = HashMap::new();
    for (i, s) in samples.into_iter().enumerate() {
        let (report, reward) = corpus::check_formula(compiler, &s.text, &s.text);
        let normal = reward
            .as_ref()
            .and_then(|_| normal_key(compiler, &s.text, inv));
        let mut c = Candidate {
            index: i,
            sample: s,
            report,
            normal,
            fate: Fate::Rejected,
            entry: None,
            score: 0.0,
            advantage: 0.0,
            duplicate_of: None,
            start: start.clone(),
            seeds: Vec::new(),
            runs: Vec::new(),
            dir: None,
        };
        if let (Some(_), Some(key)) = (reward, reuse_form(&c).cloned()) {
            let (e, added) = race.join(
                &key,
                &c.report.formatted,
                &c.sample.text,
                Kind::Proposal,
                it,
            );
            c.entry = Some(e);
            if added {
                new.push(e);
                in_group.insert(e, i);
                c.fate = Fate::Trained;
            } else {
                c.fate = Fate::Duplicate;
                c.duplicate_of = match in_group.get(&e) {
                    Some(&first) => Some((it, first)),
                    None => first_of.get(&e).copied(),
                };
            }
        }
        cands.push(c);
    }
    (cands, new)
}

fn log_candidate(log: &Log, it: usize, c: &Candidate) {
    let how = match (c.fate, c.duplicate_of) {
        (Fate::Rejected, _) => format!("rejected ({})", c.report.errors.join(", ")),
        (Fate::Duplicate, Some(d)) => format!("duplicate of {d:?}"),
        (Fate::Duplicate, None) => "duplicate of a reference".into(),
        (Fate::Trained, _) => format!("racing as e{}", c.entry.unwrap_or_default()),
    };
    log.event(
        json!({"event": "candidate", "iteration": it, "candidate": c.index, "formula": c.sample.text,
               "fate": c.fate, "entry": c.entry, "lints": c.report.lints, "errors": c.report.errors,
               "constant_op": c.report.constant_op, "beyond_outcome": c.report.beyond_outcome,
               "length": c.sample.len(), "duplicate_of": c.duplicate_of}),
        format!("  cand {}: {}  [{how}]", c.index, short(&c.report.formatted, 90)),
    );
}

/// Fills in each candidate's runs, score and outer reward from the round.
fn settle(
    cands: &mut [Candidate],
    race: &Race,
    new: &[usize],
    outcome: &RoundOutcome,
    runs: &[RaceRun],
    cfg: &RunConfig,
    it: usize,
) {
    let first = cfg.race.stages.first().copied().unwrap_or(1);
    let stage1 = |e: usize| {
        let s = &race.entries[e].scores;
        (0..first).filter_map(|b| s.get(&b)).sum::<f64>() / first as f64
    };
    for c in cands.iter_mut() {
        let Some(e) = c.entry else {
            c.advantage = -outcome.base;
            continue;
        };
        c.score = stage1(e);
        c.advantage = match new.iter().position(|&n| n == e) {
            Some(k) => outcome.advantages[k],
            None => c.score - outcome.base,
        };
        if c.fate == Fate::Trained {
            let mut mine: Vec<&RaceRun> = runs.iter().filter(|r| r.entry == e).collect();
            mine.sort_by_key(|r| r.block);
            c.seeds = mine.iter().map(|r| r.seed).collect();
            c.runs = mine.iter().map(|r| r.record.clone()).collect();
            c.dir = Some(entry_dir(cfg, it, e));
        }
    }
}

fn log_round(
    log: &Log,
    it: usize,
    race: &Race,
    outcome: &RoundOutcome,
    inv: Invariance,
    cands: &[Candidate],
) {
    let dups = cands.iter().filter(|c| c.fate == Fate::Duplicate).count();
    if dups > 0 {
        log.event(
            json!({"event": "dedupe", "iteration": it, "reused_scores": dups}),
            format!("  {dups} candidate(s) share a normal form ({}) with an entry of the race: score reused, not retrained, left out of the update", inv.name()),
        );
    }
    let eliminated: Vec<usize> = race
        .stages
        .iter()
        .filter(|s| s.round == race.rounds)
        .flat_map(|s| s.eliminated.iter().copied())
        .collect();
    let inc = &race.entries[outcome.incumbent];
    log.event(
        json!({"event": "race", "iteration": it, "incumbent": outcome.incumbent,
               "incumbent_label": inc.label, "incumbent_mean": inc.mean(),
               "blocks": inc.scores.len(), "eliminated": eliminated}),
        format!(
            "  race: incumbent e{} `{}` (mean {:.3} over {} seeds); {} eliminated this round",
            outcome.incumbent,
            short(&inc.label, 70),
            inc.mean(),
            inc.scores.len(),
            eliminated.len()
        ),
    );
}

/// The incumbent as the run's best: its formula and the policy of its best
/// block (the start of DERL-pop's next round).
fn incumbent_best(cfg: &RunConfig, race: &Race, it: usize, cands: &[Candidate]) -> Option<Best> {
    let inc = race.incumbent?;
    let e = &race.entries[inc];
    let b = e.best_block()?;
    let index = cands
        .iter()
        .find(|c| c.entry == Some(inc))
        .map_or(0, |c| c.index);
    Some(Best {
        iteration: e.round,
        index,
        score: e.mean(),
        text: e.text.clone(),
        policy: policy_path(&entry_dir(cfg, it, inc), b),
    })
}

/// The references' standing after their first round, for plots and results.
fn race_references(race: &Race, runs: &[RaceRun]) -> Vec<Reference> {
    race.entries
        .iter()
        .enumerate()
        .filter(|(_, e)| e.kind == Kind::Reference)
        .map(|(i, e)| {
            let mut mine: Vec<&RaceRun> = runs.iter().filter(|r| r.entry == i).collect();
            mine.sort_by_key(|r| r.block);
            let stage1 = race.config.stages.first().copied().unwrap_or(1);
            let first: Vec<f64> = mine
                .iter()
                .filter(|r| r.block < stage1)
                .map(|r| r.record.score)
                .collect();
            Reference {
                name: e.label.clone(),
                score: first.iter().sum::<f64>() / first.len().max(1) as f64,
                runs: mine.iter().map(|r| r.record.clone()).collect(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::outer::exec::Status;

    /// Every block has its own seed, derived from the run's; block 0 is the
    /// seed a one-seed search always used.
    #[test]
    fn blocks_have_distinct_seeds_of_the_run_seed() {
        let mut cfg = RunConfig::default();
        let seeds: Vec<u64> = (0..5).map(|b| block_seed(&cfg, b)).collect();
        assert_eq!(seeds[0], stream(0, 10_000));
        assert_eq!(seeds.iter().collect::<HashSet<_>>().len(), 5);
        cfg.seed = 1;
        assert_ne!(
            block_seed(&cfg, 0),
            seeds[0],
            "the seeds follow the run's seed"
        );
        assert_eq!(block_dir(&cfg, 3, 7, 2), "race/e007/seed-2");
        cfg.outer.population = true;
        assert_eq!(block_dir(&cfg, 3, 7, 2), "race/round-003/e007/seed-2");
    }

    /// Leave-one-family-out: each block holds out one seen family and trains
    /// on the others; over `n` consecutive blocks every family is held out
    /// once; the order follows the run's seed; `seen` validation has none.
    #[test]
    fn blocks_rotate_the_held_out_family() {
        let seen = crate::env::info(crate::env::registry::DEFAULT)
            .unwrap()
            .seen_families;
        let n = seen.len();
        let mut orders = HashSet::new();
        for s in 0..6 {
            let cfg = RunConfig {
                seed: s,
                ..RunConfig::default()
            };
            let held: Vec<String> = (0..2 * n)
                .map(|b| {
                    let f = block_families(&cfg, b).unwrap();
                    assert_eq!(f.train.len(), n - 1);
                    assert!(!f.train.contains(&f.held_out));
                    assert!(seen.contains(&f.held_out.as_str()));
                    f.held_out
                })
                .collect();
            assert_eq!(
                held[..n].iter().collect::<HashSet<_>>().len(),
                n,
                "{held:?}"
            );
            assert_eq!(held[..n], held[n..], "the rotation repeats");
            orders.insert(held[..n].to_vec());
        }
        assert!(orders.len() > 1, "the order follows the run's seed");
        let mut cfg = RunConfig::default();
        cfg.outer.validation = Some(super::super::config::Validation::Seen);
        assert_eq!(block_families(&cfg, 0), None);
    }

    fn cand(index: usize, canonical: &str, fate: Fate, score: f64, start: Start) -> Candidate {
        let ok = InnerRecord {
            status: Status::Ok,
            score,
            curve: vec![(30, score)],
            reason: None,
            validation: None,
            tests: Vec::new(),
            last: None,
            mean_reward: None,
            seconds: 0.0,
        };
        Candidate {
            index,
            sample: Sample {
                tokens: Vec::new(),
                text: canonical.into(),
                logp: 0.0,
            },
            normal: None,
            report: CheckReport {
                accepted: true,
                canonical: Some(canonical.into()),
                range: None,
                errors: Vec::new(),
                lints: Vec::new(),
                messages: Vec::new(),
                formatted: canonical.into(),
                constant_op: false,
                beyond_outcome: true,
            },
            fate,
            entry: None,
            score,
            advantage: score,
            duplicate_of: None,
            start,
            seeds: vec![1],
            runs: if fate == Fate::Trained {
                vec![ok]
            } else {
                Vec::new()
            },
            dir: Some(format!("d{index}")),
        }
    }

    /// A sample whose normal form is already an entry — earlier in the
    /// group, earlier in the run, or a reference — is a duplicate of it and
    /// does not race again; a new form races; a rejected one has no entry.
    #[test]
    fn samples_join_the_race_by_normal_form() {
        let domain = crate::env::info(crate::env::registry::DEFAULT)
            .unwrap()
            .domain;
        let compiler = corpus::compiler(domain);
        let inv = Invariance::Affine;
        let refs = reference_entries(
            &compiler,
            &[("outcome".into(), format!("use {domain};\nreward success;"))],
            inv,
        );
        let mut race = Race::new(super::super::race::RaceConfig::default(), &refs);
        let sample = |t: &str| Sample {
            tokens: Vec::new(),
            text: t.into(),
            logp: 0.0,
        };
        let texts = [
            "0.2 * mean(subgoal, all) + 0.1 * success",
            "0.6 * mean(subgoal, all) + 0.3 * success + 1",
            "2 * success",
            "success +",
        ];
        let first_of = HashMap::new();
        let (c, new) = join(
            &mut race,
            texts.iter().map(|t| sample(t)).collect(),
            &compiler,
            inv,
            &Start::Initial,
            1,
            &first_of,
        );
        let fates: Vec<Fate> = c.iter().map(|c| c.fate).collect();
        assert_eq!(
            fates,
            [
                Fate::Trained,
                Fate::Duplicate,
                Fate::Duplicate,
                Fate::Rejected
            ]
        );
        assert_eq!(new, [1]);
        assert_eq!(c[1].duplicate_of, Some((1, 0)));
        assert_eq!((c[2].entry, c[2].duplicate_of), (Some(0), None));
        assert_eq!(c[3].entry, None);
        // The next round: the same form again is a duplicate of round 1's.
        let first_of: HashMap<usize, (usize, usize)> = [(1, (1, 0))].into();
        let (c, new) = join(
            &mut race,
            vec![sample(texts[1])],
            &compiler,
            inv,
            &Start::Initial,
            2,
            &first_of,
        );
        assert!(new.is_empty());
        assert_eq!(
            (c[0].fate, c[0].duplicate_of),
            (Fate::Duplicate, Some((1, 0)))
        );
    }

    /// Per-iteration best and mean count only scores earned there.
    #[test]
    fn reused_scores_are_not_new() {
        let mut dup = cand(0, "old", Fate::Duplicate, 0.9, Start::Initial);
        dup.duplicate_of = Some((1, 3));
        let group = vec![
            dup,
            cand(1, "x", Fate::Trained, 0.5, Start::Initial),
            cand(2, "y", Fate::Rejected, 0.0, Start::Initial),
        ];
        let (best, mean) = fresh_stats(&group);
        assert_eq!(best, 0.5);
        assert_eq!(mean, 0.25);
        let earlier: HashSet<String> = ["old".to_string(), "y".to_string()].into();
        let d = diversity(&group, &earlier);
        assert_eq!((d.duplicates, d.distinct, d.novel), (1, 3, 1));
    }

    /// The estimator decides which transforms are invisible.
    #[test]
    fn the_invariance_follows_the_inner_estimator() {
        let mut cfg = RunConfig::default();
        assert_eq!(invariance(&cfg), Invariance::Affine);
        cfg.inner.grpo.scale_rewards = ScaleRewards::Batch;
        assert_eq!(invariance(&cfg), Invariance::Affine);
        cfg.inner.grpo.scale_rewards = ScaleRewards::None;
        assert_eq!(invariance(&cfg), Invariance::Offset);
        cfg.inner.algorithm.adv_estimator = AdvEstimator::Gigpo;
        // Default GiGPO: mean_std_norm, gamma 0.95 — a discounted offset shows.
        assert_eq!(invariance(&cfg), Invariance::Scale);
        cfg.inner.algorithm.gamma = 1.0;
        assert_eq!(invariance(&cfg), Invariance::Affine);
        cfg.inner.algorithm.gigpo.mode = Mode::MeanNorm;
        assert_eq!(invariance(&cfg), Invariance::Offset);
        cfg.inner.algorithm.gamma = 0.9;
        assert_eq!(invariance(&cfg), Invariance::Exact);
        cfg.inner.algorithm.gigpo.step_advantage_w = 0.0;
        assert_eq!(invariance(&cfg), Invariance::Offset);
        let mut ext = RunConfig::default();
        ext.inner.command = vec!["python3".into(), "t.py".into()];
        assert_eq!(invariance(&ext), Invariance::Exact);
    }

    /// Formulas a positive affine map apart share a key under group scaling;
    /// the key is the race entry they join.
    #[test]
    fn reuse_is_by_normal_form() {
        // The default environment's domain, which declares `subgoal` and `success`.
        let domain = crate::env::info(crate::env::registry::DEFAULT)
            .unwrap()
            .domain;
        let compiler = corpus::compiler(domain);
        let key = |t: &str, inv| normal_key(&compiler, t, inv).unwrap();
        let a = key(
            "0.2 * mean(subgoal, all) + 0.1 * success",
            Invariance::Affine,
        );
        let b = key(
            "0.6 * mean(subgoal, all) + 0.3 * success + 1",
            Invariance::Affine,
        );
        assert_eq!(a, b);
        let c = key(
            "0.6 * mean(subgoal, all) + 0.3 * success + 1",
            Invariance::Offset,
        );
        assert_ne!(a, c);
        // An older record without a normal form is known by its canonical form.
        assert_eq!(
            reuse_form(&cand(1, "y", Fate::Trained, 0.1, Start::Initial)).unwrap(),
            "y"
        );
    }

    /// A duplicate's copy of a score is not fed to the outer update again.
    #[test]
    fn duplicates_are_left_out_of_the_update() {
        let mut dup = cand(2, "a", Fate::Duplicate, 0.7, Start::Initial);
        dup.duplicate_of = Some((1, 0));
        let group = vec![
            cand(0, "a", Fate::Trained, 0.7, Start::Initial),
            cand(1, "r", Fate::Rejected, 0.0, Start::Initial),
            dup,
        ];
        let (samples, scores) = update_batch(&group);
        assert_eq!(scores, [0.7, 0.0]);
        assert_eq!(samples.len(), 2);
        assert_eq!(samples[1].text, "r");
    }
}
