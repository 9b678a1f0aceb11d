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
use super::exec::{self, InnerRecord, Job, Status};
use super::{Best, Log, RunState, checkpoint_name, files, run_with_bars, short, stream};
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
    /// Its score: the mean of its inner runs' scores (a failed run counts 0;
    /// 0 when rejected).
    pub score: f64,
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

impl Candidate {
    /// Trained here and every inner run finished OK: its score may be reused
    /// and it may be selected.
    pub fn finished_ok(&self) -> bool {
        self.fate == Fate::Trained
            && !self.runs.is_empty()
            && self.runs.iter().all(|r| r.status == Status::Ok)
    }

    /// The policy of its best-scoring run (first on ties).
    pub fn best_policy(&self) -> Option<String> {
        let dir = self.dir.as_ref()?;
        let j = best_index(self.runs.iter().map(|r| r.score))?;
        Some(policy_path(dir, j))
    }
}

/// Index of the largest value, the first on ties.
pub fn best_index(values: impl IntoIterator<Item = f64>) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, v) in values.into_iter().enumerate() {
        if best.is_none_or(|(_, b)| v > b) {
            best = Some((i, v));
        }
    }
    best.map(|b| b.0)
}

/// `DIR/seed-J`: inner run `j` of a candidate directory.
pub fn seed_dir(dir: &str, j: usize) -> String {
    format!("{dir}/seed-{j}")
}

/// The policy that inner run `j` of a candidate directory wrote.
pub fn policy_path(dir: &str, j: usize) -> String {
    format!("{}/{}", seed_dir(dir, j), crate::train::files::POLICY)
}

/// The inner seeds of every search candidate: the same `outer.inner_seeds`
/// seeds for every candidate of every iteration, so candidates differ only
/// by their formula (and, in DERL-pop, by their iteration's start).
pub fn search_seeds(cfg: &RunConfig) -> Vec<u64> {
    (0..cfg.outer.inner_seeds as u64)
        .map(|j| stream(cfg.seed, 10_000 + j))
        .collect()
}

/// A candidate's search score: the mean over its `outer.inner_seeds` runs
/// (a failed run counts 0; no runs, 0).
pub fn mean_score(runs: &[InnerRecord]) -> f64 {
    runs.iter().map(|r| r.score).sum::<f64>() / runs.len().max(1) as f64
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
        cache: Some(dir.join(super::files::CACHE)),
    }
}

/// A hand-written baseline scored exactly as a search candidate from the
/// initial policy: the reference the search's scores are read against
/// (`validation.png` draws it as a line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// The baseline's name (`outcome`, `avg`).
    pub name: String,
    /// Its score (mean over the search's inner seeds; a failed run counts 0).
    pub score: f64,
    /// Its inner runs, one per search seed.
    pub runs: Vec<InnerRecord>,
}

/// Scores every baseline of `state` as a search candidate from the initial
/// policy on the search's inner seeds (validation only, like every
/// candidate). Runs finished before a kill are read back, not retrained.
pub(super) fn references(
    dir: &Path,
    cfg: &RunConfig,
    state: &RunState,
    log: &Log,
) -> Result<Vec<Reference>> {
    let domain = cfg.domain()?;
    let seeds = search_seeds(cfg);
    let mut jobs = Vec::new();
    let mut job_of = Vec::new();
    let mut runs: Vec<Vec<Option<InnerRecord>>> = Vec::new();
    for (bi, (name, text)) in state.baselines.iter().enumerate() {
        let (reward, _) = crate::reward::Reward::compile(domain, name, text)?;
        runs.push(vec![None; seeds.len()]);
        for (j, &seed) in seeds.iter().enumerate() {
            let out = dir.join(seed_dir(&format!("{}/{name}", files::REFERENCE), j));
            if let Some(rec) = exec::read_record(&out) {
                runs[bi][j] = Some(rec);
                continue;
            }
            job_of.push((bi, j));
            jobs.push(candidate_job(
                cfg,
                dir,
                &Start::Initial,
                format!("reference {name} seed {j}"),
                &reward,
                seed,
                out,
            ));
        }
    }
    let recs = run_with_bars(
        log,
        &super::executor::Executor::of(cfg, dir),
        &jobs,
        cfg.outer.inner_time_limit_s,
        "reference",
    )?;
    for (rec, &(bi, j)) in recs.into_iter().zip(&job_of) {
        runs[bi][j] = Some(rec);
    }
    let refs: Vec<Reference> = state
        .baselines
        .iter()
        .zip(runs)
        .map(|((name, _), runs)| {
            let runs: Vec<InnerRecord> = runs
                .into_iter()
                .map(|r| {
                    r.unwrap_or_else(|| {
                        exec::record_of(Err(Box::new("not run")), 0.0, cfg.outer.score)
                    })
                })
                .collect();
            Reference {
                name: name.clone(),
                score: mean_score(&runs),
                runs,
            }
        })
        .collect();
    for r in &refs {
        log.event(
            json!({"event": "reference", "name": r.name, "score": r.score}),
            format!(
                "reference: {} scores {:.3} as a search candidate from the initial policy",
                r.name, r.score
            ),
        );
    }
    Ok(refs)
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
    /// The Meta-Optimizer update.
    pub update: MetaUpdateStats,
    /// Inner results found on disk from an interrupted attempt and reused.
    pub resumed_inner: usize,
    /// Wall seconds.
    pub seconds: f64,
}

/// A formula's identity for score reuse: its normal form and its start.
type ReuseKey = (String, Start);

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

/// An earlier scoring that a duplicate may reuse.
#[derive(Debug, Clone)]
struct Scored {
    at: (usize, usize),
    score: f64,
    dir: Option<String>,
}

/// Candidates of `history` whose scores may be reused: trained, every run
/// finished OK (a timeout or failure is no score to freeze), keyed by form
/// and start. The first scoring of a key wins.
fn reusable(history: &[IterationRecord]) -> HashMap<ReuseKey, Scored> {
    let mut seen = HashMap::new();
    for h in history {
        for c in &h.candidates {
            if c.finished_ok()
                && let Some(k) = reuse_form(c)
            {
                seen.entry((k.clone(), c.start.clone())).or_insert(Scored {
                    at: (h.iteration, c.index),
                    score: c.score,
                    dir: c.dir.clone(),
                });
            }
        }
    }
    seen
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
        .map(|c| (c.sample.clone(), c.score))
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

/// One outer iteration: sample, check, dedupe, train, update.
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
    let compiler = corpus::compiler(cfg.domain()?);
    let start = match (&state.pop_policy, cfg.outer.population) {
        (Some(p), true) => Start::Policy(p.clone()),
        _ => Start::Initial,
    };
    let seeds = search_seeds(cfg);
    let inv = invariance(cfg);
    let seen = reusable(&state.history);
    let it_dir = format!("{}/{}", files::ITERATIONS, checkpoint_name(it));
    let mut cands = Vec::with_capacity(samples.len());
    let mut jobs = Vec::new();
    // Job j trains inner seed `job_of[j].1` of candidate `job_of[j].0`.
    let mut job_of = Vec::new();
    let mut resumed = 0;
    let mut in_group: HashMap<String, usize> = HashMap::new();
    for (i, s) in samples.into_iter().enumerate() {
        let (report, reward) = corpus::check_formula(&compiler, &s.text, &s.text);
        let normal = reward
            .as_ref()
            .and_then(|_| normal_key(&compiler, &s.text, inv));
        let mut c = Candidate {
            index: i,
            sample: s,
            report,
            normal,
            fate: Fate::Rejected,
            score: 0.0,
            duplicate_of: None,
            start: start.clone(),
            seeds: Vec::new(),
            runs: Vec::new(),
            dir: None,
        };
        if let (Some(reward), Some(key)) = (reward, reuse_form(&c).cloned()) {
            if let Some(prev) = seen.get(&(key.clone(), start.clone())) {
                c.fate = Fate::Duplicate;
                c.score = prev.score;
                c.duplicate_of = Some(prev.at);
                c.dir = prev.dir.clone();
            } else if let Some(&first) = in_group.get(&key) {
                // Scored when its first finishes (below).
                c.fate = Fate::Duplicate;
                c.duplicate_of = Some((it, first));
            } else {
                in_group.insert(key, i);
                c.fate = Fate::Trained;
                c.seeds = seeds.clone();
                let rel = format!("{it_dir}/cand-{i:02}");
                c.runs = vec![
                    exec::record_of(Err(Box::new("not run")), 0.0, cfg.outer.score);
                    seeds.len()
                ];
                for (j, &seed) in seeds.iter().enumerate() {
                    let out = dir.join(seed_dir(&rel, j));
                    if let Some(rec) = exec::read_record(&out) {
                        // Finished before a kill: reuse it instead of retraining.
                        resumed += 1;
                        log.event(
                            json!({"event": "inner_reused", "iteration": it, "candidate": i,
                                   "seed": seed, "score": rec.score}),
                            format!(
                                "  cand {i} seed {j}: reusing the finished inner result from the interrupted attempt (score {:.3})",
                                rec.score
                            ),
                        );
                        c.runs[j] = rec;
                        continue;
                    }
                    job_of.push((i, j));
                    jobs.push(candidate_job(
                        cfg,
                        dir,
                        &start,
                        format!("iter {it} cand {i} seed {j}"),
                        &reward,
                        seed,
                        out,
                    ));
                }
                c.dir = Some(rel);
            }
        }
        let how = match c.fate {
            Fate::Rejected => format!("rejected ({})", c.report.errors.join(", ")),
            Fate::Duplicate => format!("duplicate of {:?}", c.duplicate_of.unwrap_or_default()),
            Fate::Trained => "training".into(),
        };
        log.event(
            json!({"event": "candidate", "iteration": it, "candidate": i, "formula": c.sample.text,
                   "fate": c.fate, "lints": c.report.lints, "errors": c.report.errors,
                   "constant_op": c.report.constant_op, "beyond_outcome": c.report.beyond_outcome,
                   "length": c.sample.len(), "duplicate_of": c.duplicate_of}),
            format!("  cand {i}: {}  [{how}]", short(&c.report.formatted, 90)),
        );
        cands.push(c);
    }
    let recs = run_with_bars(
        log,
        &super::executor::Executor::of(cfg, dir),
        &jobs,
        cfg.outer.inner_time_limit_s,
        "inner",
    )?;
    for (rec, &(i, j)) in recs.into_iter().zip(&job_of) {
        cands[i].runs[j] = rec;
    }
    for c in cands.iter_mut().filter(|c| c.fate == Fate::Trained) {
        c.score = mean_score(&c.runs);
    }
    // In-group duplicates share their first's outcome: the same formula from
    // the same start in the same iteration.
    for i in 0..cands.len() {
        if let (Fate::Duplicate, Some((di, dc))) = (cands[i].fate, cands[i].duplicate_of)
            && di == it
        {
            cands[i].score = cands[dc].score;
            cands[i].dir = cands[dc].dir.clone();
        }
    }
    let dups = cands.iter().filter(|c| c.fate == Fate::Duplicate).count();
    if dups > 0 {
        log.event(
            json!({"event": "dedupe", "iteration": it, "reused_scores": dups}),
            format!("  {dups} candidate(s) share a normal form ({}) and a start with an earlier one: score reused, not retrained, left out of the update", inv.name()),
        );
    }
    let (samples, scores) = update_batch(&cands);
    let update = if samples.is_empty() {
        MetaUpdateStats::default()
    } else {
        meta.update(&samples, &scores)?
    };

    // The iteration's best finished candidate (first on ties).
    let ok: Vec<&Candidate> = cands.iter().filter(|c| c.finished_ok()).collect();
    if let Some(b) = best_index(ok.iter().map(|c| c.score)).map(|k| ok[k])
        && let Some(policy) = b.best_policy()
    {
        if cfg.outer.population {
            state.pop_policy = Some(policy.clone());
        }
        // DERL: the best over the run (its scores are comparable); DERL-pop:
        // the latest iteration's best (the champion's lineage).
        if cfg.outer.population || state.best.as_ref().is_none_or(|x| b.score > x.score) {
            state.best = Some(Best {
                iteration: it,
                index: b.index,
                score: b.score,
                text: b.sample.text.clone(),
                policy,
            });
        }
    }
    let earlier: HashSet<String> = state
        .history
        .iter()
        .flat_map(|h| h.candidates.iter().map(form))
        .collect();
    let (best, mean) = fresh_stats(&cands);
    Ok(IterationRecord {
        iteration: it,
        start,
        best,
        mean,
        group_mean: scores.iter().sum::<f64>() / scores.len().max(1) as f64,
        diversity: diversity(&cands, &earlier),
        candidates: cands,
        update,
        resumed_inner: resumed,
        seconds: t.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `outer.inner_seeds = K`: K distinct seeds of the run's seed, the first
    /// the one a single-seed search uses, and the score their mean.
    #[test]
    fn k_inner_seeds_are_distinct_and_their_scores_averaged() {
        let mut cfg = RunConfig::default();
        let one = search_seeds(&cfg);
        cfg.outer.inner_seeds = 3;
        let three = search_seeds(&cfg);
        assert_eq!(three.len(), 3);
        assert_eq!(three[0], one[0]);
        assert!(three[0] != three[1] && three[1] != three[2] && three[0] != three[2]);
        cfg.seed = 1;
        assert_ne!(search_seeds(&cfg), three, "the seeds follow the run's seed");
        let rec = |score| InnerRecord {
            score,
            ..InnerRecord::failed(Status::Ok, String::new(), 0.0)
        };
        let failed = InnerRecord::failed(Status::TimedOut, "cap".into(), 1.0);
        assert!((mean_score(&[rec(0.5), rec(0.25), failed]) - 0.25).abs() < 1e-12);
        assert_eq!(mean_score(&[]), 0.0);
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
            score,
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

    fn record(iteration: usize, candidates: Vec<Candidate>) -> IterationRecord {
        IterationRecord {
            iteration,
            start: Start::Initial,
            best: 0.0,
            mean: 0.0,
            group_mean: 0.0,
            diversity: Diversity::default(),
            candidates,
            update: MetaUpdateStats::default(),
            resumed_inner: 0,
            seconds: 0.0,
        }
    }

    /// A score is reused only for the same form from the same start, and
    /// only when every run of the earlier candidate finished OK.
    #[test]
    fn reuse_needs_the_same_start_and_a_finished_run() {
        let p1 = Start::Policy("iterations/iter-001/cand-00/seed-0/policy".into());
        let mut timed_out = cand(2, "c", Fate::Trained, 0.0, Start::Initial);
        timed_out.runs[0].status = Status::TimedOut;
        let h = vec![record(
            1,
            vec![
                cand(0, "a", Fate::Trained, 0.7, Start::Initial),
                cand(1, "b", Fate::Trained, 0.4, p1.clone()),
                timed_out,
                cand(3, "a", Fate::Duplicate, 0.7, Start::Initial),
            ],
        )];
        let seen = reusable(&h);
        assert_eq!(seen[&("a".into(), Start::Initial)].at, (1, 0));
        assert!(seen.contains_key(&("b".into(), p1)));
        // Same form, another start: not reusable.
        assert!(!seen.contains_key(&("b".into(), Start::Initial)));
        // A timeout is not a score to freeze.
        assert!(!seen.contains_key(&("c".into(), Start::Initial)));
        assert_eq!(seen.len(), 2);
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
    /// the key is what `reusable` files scores under.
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
        let mut first = cand(0, "x", Fate::Trained, 0.6, Start::Initial);
        first.normal = Some(a.clone());
        let seen = reusable(&[record(1, vec![first])]);
        assert_eq!(seen[&(b, Start::Initial)].at, (1, 0));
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

    #[test]
    fn best_index_takes_the_first_on_ties() {
        assert_eq!(best_index([0.2, 0.9, 0.9, 0.1]), Some(1));
        assert_eq!(best_index([]), None);
    }
}
