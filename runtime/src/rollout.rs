//! Playing the policy: batched rollouts (all episodes advance in lockstep, so
//! each time step costs one forward pass) and split evaluation.

use std::collections::BTreeMap;

use anyhow::Result;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::household::{self, Episode, Split, Task, features};
use crate::policy::{Padded, Policy};
use crate::trajectory::Trajectories;

/// How to sample actions.
#[derive(Debug, Clone, Copy)]
pub struct Sampling {
    /// Softmax temperature.
    pub temperature: f64,
    /// Take the most likely action instead of sampling.
    pub greedy: bool,
}

/// Plays `copies` episodes of every task (task `k`'s copies form group `k`,
/// stored consecutively) and returns the finished trajectories.
pub fn rollout(
    policy: &Policy,
    tasks: &[Task],
    copies: usize,
    horizon: usize,
    sampling: Sampling,
    rng: &mut ChaCha8Rng,
) -> Result<Trajectories> {
    let mut episodes: Vec<Episode> = tasks
        .iter()
        .flat_map(|t| std::iter::repeat_n(t, copies))
        .map(|t| Episode::new(t, horizon))
        .collect();
    let mut per_ep: Vec<Trajectories> = episodes
        .iter()
        .map(|_| Trajectories::new(&household::PRIMITIVES, &household::SIGNALS))
        .collect();
    let f = features::FEATURES;
    let mut actions = Vec::new();
    let mut admissible: Vec<Vec<household::Action>> = vec![Vec::new(); episodes.len()];
    let mut flat = Vec::new();
    let mut counts = Vec::new();
    let mut active = Vec::new();
    loop {
        active.clear();
        flat.clear();
        counts.clear();
        for (i, ep) in episodes.iter().enumerate() {
            if ep.done() {
                continue;
            }
            ep.admissible(&mut actions);
            features::encode(ep, &actions, &mut flat);
            counts.push(actions.len() as u32);
            admissible[i].clone_from(&actions);
            active.push(i);
        }
        if active.is_empty() {
            break;
        }
        let batch = Padded::new(&flat, &counts, f);
        let (chosen, logp) = policy.act(&batch, sampling.temperature, sampling.greedy, rng)?;
        let mut offset = 0;
        for (k, &i) in active.iter().enumerate() {
            let n = counts[k] as usize;
            let a = admissible[i][chosen[k] as usize];
            let s = episodes[i].step(a);
            per_ep[i].push_step(
                &[s.subgoal, s.invalid, s.moved, s.explore],
                &flat[offset * f..(offset + n) * f],
                counts[k],
                chosen[k],
                logp[k],
            );
            offset += n;
        }
    }
    let mut out = Trajectories::new(&household::PRIMITIVES, &household::SIGNALS);
    for (i, (ep, mut t)) in episodes.iter().zip(per_ep).enumerate() {
        t.end(&ep.primitives(), (i / copies) as u32);
        out.append(&t);
    }
    Ok(out)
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
    /// Success per task type.
    pub by_task: BTreeMap<String, f64>,
    /// Mean fraction of the subgoal ladder climbed.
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
pub fn evaluate(
    policy: &Policy,
    split: Split,
    n: usize,
    horizon: usize,
    sampling: Sampling,
) -> Result<SplitScore> {
    let mut rng = ChaCha8Rng::seed_from_u64(eval_seed(split));
    let tasks: Vec<Task> = (0..n as u64)
        .map(|i| household::generate(split, i))
        .collect();
    let mut wins: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let (mut success, mut progress) = (0usize, 0.0);
    for chunk in tasks.chunks(128) {
        let mut eps: Vec<Episode> = chunk.iter().map(|t| Episode::new(t, horizon)).collect();
        play(policy, &mut eps, sampling, &mut rng)?;
        for (t, ep) in chunk.iter().zip(&eps) {
            let e = wins.entry(task_name(t)).or_default();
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

fn task_name(t: &Task) -> String {
    serde_json::to_value(t.goal.task)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// Plays episodes to the end without recording them (evaluation).
fn play(
    policy: &Policy,
    eps: &mut [Episode],
    sampling: Sampling,
    rng: &mut ChaCha8Rng,
) -> Result<()> {
    let mut actions = Vec::new();
    let mut admissible: Vec<Vec<household::Action>> = vec![Vec::new(); eps.len()];
    let (mut flat, mut counts, mut active) = (Vec::new(), Vec::new(), Vec::new());
    loop {
        flat.clear();
        counts.clear();
        active.clear();
        for (i, ep) in eps.iter().enumerate() {
            if !ep.done() {
                ep.admissible(&mut actions);
                features::encode(ep, &actions, &mut flat);
                counts.push(actions.len() as u32);
                admissible[i].clone_from(&actions);
                active.push(i);
            }
        }
        if active.is_empty() {
            return Ok(());
        }
        let batch = Padded::new(&flat, &counts, features::FEATURES);
        let (chosen, _) = policy.act(&batch, sampling.temperature, sampling.greedy, rng)?;
        for (k, &i) in active.iter().enumerate() {
            let a = admissible[i][chosen[k] as usize];
            eps[i].step(a);
        }
    }
}
