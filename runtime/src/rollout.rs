//! Playing a policy in an environment: batched rollouts (all episodes advance
//! in lockstep, so each time step costs one policy call) and split evaluation.
//! Written once for every [`Environment`] and [`Policy`].

use std::collections::BTreeMap;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::env::{Environment, Episode, Split};
use crate::policy::{Choice, Policy, Record};
use crate::trajectory::Trajectories;

pub use crate::policy::Sampling;

/// Finished training trajectories and the policy's record of their decisions
/// (same trajectory and step order).
#[derive(Debug)]
pub struct Rollout<R> {
    /// Reward columns, log-probabilities, state keys, groups.
    pub trajectories: Trajectories,
    /// What the learner needs to recompute each decision's log-probability.
    pub record: R,
}

/// Plays `copies` episodes of every task (task `k`'s copies form group `k`,
/// stored consecutively) and returns the finished trajectories.
pub fn rollout<E: Environment, P: Policy<E>>(
    env: &E,
    policy: &P,
    tasks: &[E::Task],
    copies: usize,
    horizon: usize,
    sampling: Sampling,
    rng: &mut ChaCha8Rng,
) -> Result<Rollout<P::Record>> {
    let mut episodes: Vec<E::Episode> = tasks
        .iter()
        .flat_map(|t| std::iter::repeat_n(t, copies))
        .map(|t| env.reset(t, horizon))
        .collect();
    let (prims, sigs) = (env.primitives(), env.signals());
    let mut per_ep: Vec<Trajectories> = episodes
        .iter()
        .map(|_| Trajectories::new(prims, sigs))
        .collect();
    let mut records: Vec<P::Record> = episodes.iter().map(|_| P::Record::default()).collect();
    let mut signals = vec![0.0; sigs.len()];
    let mut front = Frontier::<E, P>::new(episodes.len());
    while front.gather(&episodes) {
        policy.act(
            env,
            &episodes,
            &front.running,
            &front.admissible,
            sampling,
            rng,
            &mut front.scratch,
            Some(&mut records),
            &mut front.choices,
        )?;
        for (k, &i) in front.running.iter().enumerate() {
            let c = front.choices[k];
            let key = episodes[i].state_key();
            episodes[i].step(front.admissible[i][c.slot as usize], &mut signals);
            per_ep[i].push_step(&signals, c.logp, key);
        }
    }
    let mut out = Trajectories::new(prims, sigs);
    let mut record = P::Record::default();
    let mut values = vec![0.0; prims.len()];
    for (i, ((ep, mut t), r)) in episodes.iter().zip(per_ep).zip(records).enumerate() {
        ep.primitives(&mut values);
        t.end(&values, (i / copies) as u32);
        out.append(&t);
        record.append(r);
    }
    Ok(Rollout {
        trajectories: out,
        record,
    })
}

/// Success on one split.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SplitScore {
    /// The split.
    pub split: Split,
    /// Episodes played (one per task).
    pub episodes: usize,
    /// Share of episodes that reached the goal.
    pub success: f64,
    /// Success per task family.
    pub by_task: BTreeMap<String, f64>,
    /// Mean partial score (share of milestones reached).
    pub progress: f64,
}

/// The fixed evaluation seed of a split: every run and every policy is
/// evaluated on the same tasks with the same sampling noise.
fn eval_seed(split: Split) -> u64 {
    0xe5a1_0000
        ^ split
            .name()
            .bytes()
            .fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(u64::from(b)))
}

/// Plays tasks `0..n` of `split` once each.
pub fn evaluate<E: Environment, P: Policy<E>>(
    env: &E,
    policy: &P,
    split: Split,
    n: usize,
    horizon: usize,
    sampling: Sampling,
) -> Result<SplitScore> {
    let tasks = TaskSlice {
        split,
        first: 0,
        n,
        among: &[],
    };
    evaluate_from(env, policy, tasks, horizon, sampling)
}

/// Which tasks an evaluation plays: `n` tasks of `split` from index `first`,
/// among the families `among` (all when empty; see
/// [`Environment::task_among`]). A held-out slice of a split: the final
/// protocol's validation is not the search's, and leave-one-family-out
/// validation plays one family only.
#[derive(Debug, Clone, Copy)]
pub struct TaskSlice<'a> {
    /// The split.
    pub split: Split,
    /// The first task's index.
    pub first: u64,
    /// How many tasks.
    pub n: usize,
    /// The families drawn from (empty: every family of the split).
    pub among: &'a [String],
}

/// Plays the tasks of `slice` once each.
pub fn evaluate_from<E: Environment, P: Policy<E>>(
    env: &E,
    policy: &P,
    slice: TaskSlice<'_>,
    horizon: usize,
    sampling: Sampling,
) -> Result<SplitScore> {
    let TaskSlice {
        split,
        first,
        n,
        among,
    } = slice;
    let mut rng = ChaCha8Rng::seed_from_u64(eval_seed(split));
    let tasks: Vec<E::Task> = (first..first + n as u64)
        .map(|i| env.task_among(split, i, among))
        .collect();
    let mut wins: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let (mut success, mut progress) = (0usize, 0.0);
    for chunk in tasks.chunks(128) {
        let mut eps: Vec<E::Episode> = chunk.iter().map(|t| env.reset(t, horizon)).collect();
        play(env, policy, &mut eps, sampling, &mut rng)?;
        for (t, ep) in chunk.iter().zip(&eps) {
            let e = wins.entry(env.family(t).to_string()).or_default();
            e.0 += 1;
            e.1 += usize::from(ep.success());
            success += usize::from(ep.success());
            progress += ep.progress();
        }
    }
    let n = tasks.len().max(1) as f64;
    Ok(SplitScore {
        split,
        episodes: tasks.len(),
        success: success as f64 / n,
        by_task: wins
            .into_iter()
            .map(|(k, (n, w))| (k, w as f64 / n as f64))
            .collect(),
        progress: progress / n,
    })
}

/// Plays episodes to the end without recording them (evaluation).
fn play<E: Environment, P: Policy<E>>(
    env: &E,
    policy: &P,
    eps: &mut [E::Episode],
    sampling: Sampling,
    rng: &mut ChaCha8Rng,
) -> Result<()> {
    let mut front = Frontier::<E, P>::new(eps.len());
    let mut signals = vec![0.0; env.signals().len()];
    while front.gather(eps) {
        policy.act(
            env,
            eps,
            &front.running,
            &front.admissible,
            sampling,
            rng,
            &mut front.scratch,
            None,
            &mut front.choices,
        )?;
        for (k, &i) in front.running.iter().enumerate() {
            let a = front.admissible[i][front.choices[k].slot as usize];
            eps[i].step(a, &mut signals);
        }
    }
    Ok(())
}

/// The running episodes of a lockstep rollout at one time step: their
/// indices and admissible actions, in buffers reused from step to step.
struct Frontier<E: Environment, P: Policy<E>> {
    /// Indices of the episodes still running.
    running: Vec<usize>,
    /// Admissible actions per episode (current for the running ones).
    admissible: Vec<Vec<E::Action>>,
    /// The policy's decisions for the running episodes.
    choices: Vec<Choice>,
    /// The policy's own buffers.
    scratch: P::Scratch,
}

impl<E: Environment, P: Policy<E>> Frontier<E, P> {
    fn new(episodes: usize) -> Self {
        Frontier {
            running: Vec::new(),
            admissible: vec![Vec::new(); episodes],
            choices: Vec::new(),
            scratch: P::Scratch::default(),
        }
    }

    /// Gathers the episodes still running; false when none is.
    fn gather(&mut self, eps: &[E::Episode]) -> bool {
        self.running.clear();
        for (i, ep) in eps.iter().enumerate() {
            if ep.done() {
                continue;
            }
            ep.admissible(&mut self.admissible[i]);
            self.running.push(i);
        }
        !self.running.is_empty()
    }
}
