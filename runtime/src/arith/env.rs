//! `arith` behind the [`Environment`] trait: a task is a word problem, an
//! episode is one completion being written, an action is the next token.
//!
//! Every running episode admits every token a completion may hold (EOS, the
//! digits, the symbols and the words); an episode ends when it writes EOS or
//! reaches the horizon (the completion-length cap). The primitives g1..g4 are
//! computed from the completion ([`super::score`]); there are no per-step
//! signals (`stdlib/paper_math.drl` declares none).

use std::sync::Arc;

use super::base::prompt;
use super::problem::{self, Problem};
use super::score;
use super::tokenizer::{self, EOS, FIRST_WRITTEN};
use super::{DOMAIN, PRIMITIVES, SIGNALS};
use crate::env::{self, Environment, Split, StateKey};

/// The longest completion (tokens, EOS included): the domain's horizon. The
/// longest reference solution (six MATH-tier steps) takes well under it.
pub const MAX_HORIZON: usize = 96;

/// The test splits, report order.
const TESTS: [Split; 2] = [Split::new("test-gsm"), Split::new("test-math")];

/// Reward formulas a designer would write (the SFT corpus' examples): the
/// paper's baselines and its two example formulas.
pub const EXAMPLE_REWARDS: &[&str] = &[
    "g1",
    // Not outcome_format.drl nor avg.drl: they are rows of the final table,
    // and the search is not told which signals help (the paper's setting).
    "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4",
];

/// The arith environment (a stateless handle).
#[derive(Debug, Clone, Copy, Default)]
pub struct Arith;

/// A task: the problem and the prompt the model reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Task {
    /// The problem.
    pub problem: Arc<Problem>,
    /// `<bos> problem <sep>`.
    pub prompt: Arc<[u32]>,
}

/// One completion being written.
#[derive(Debug, Clone)]
pub struct Episode {
    task: Task,
    written: Vec<u32>,
    horizon: usize,
}

impl Episode {
    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The tokens written so far.
    pub fn written(&self) -> &[u32] {
        &self.written
    }

    /// How much of the reference the completion reproduces: 1 when the
    /// answer is right, else the share of the reference steps written, in
    /// order, from the first.
    pub fn progress(&self) -> f64 {
        let p = &self.task.problem;
        if score::primitives(p, &self.written).correct() {
            return 1.0;
        }
        let reference = p.solution();
        let steps: Vec<&[u32]> = reference.split(|&t| t == tokenizer::STEP).collect();
        let written: Vec<&[u32]> = self.written.split(|&t| t == tokenizer::STEP).collect();
        let same = steps
            .iter()
            .take(p.steps.len())
            .zip(&written)
            .take_while(|(a, b)| a == b)
            .count();
        same as f64 / p.steps.len().max(1) as f64
    }
}

/// The arith split of a generic one. Callers take splits from
/// [`Environment::splits`], so any other name is a bug in the caller.
fn own_split(split: Split) -> problem::Split {
    split
        .name()
        .parse()
        .unwrap_or_else(|e| panic!("arith: {e} (splits come from Environment::splits)"))
}

impl Environment for Arith {
    type Task = Task;
    type Action = u32;
    type Episode = Episode;

    fn name(&self) -> &'static str {
        "arith"
    }
    fn domain(&self) -> &'static str {
        DOMAIN
    }
    fn primitives(&self) -> &'static [&'static str] {
        &PRIMITIVES
    }
    fn signals(&self) -> &'static [&'static str] {
        &SIGNALS
    }
    fn max_horizon(&self) -> usize {
        MAX_HORIZON
    }
    fn test_splits(&self) -> &'static [Split] {
        &TESTS
    }
    fn example_rewards(&self) -> &'static [&'static str] {
        EXAMPLE_REWARDS
    }
    fn task(&self, split: Split, index: u64) -> Task {
        let p = problem::generate(own_split(split), index);
        Task {
            prompt: prompt(&p).into(),
            problem: Arc::new(p),
        }
    }
    fn seen_families(&self) -> &'static [&'static str] {
        &problem::Tier::NAMES
    }
    fn family(&self, task: &Task) -> &'static str {
        task.problem.tier.name()
    }
    fn goal_text(&self, task: &Task) -> String {
        task.problem.text()
    }
    fn describe(&self, task: &Task) -> String {
        format!(
            "{} tier, answer {}; the model writes its solution token by token",
            task.problem.tier.name(),
            task.problem.answer
        )
    }
    fn reset(&self, task: &Task, horizon: usize) -> Episode {
        Episode {
            task: task.clone(),
            written: Vec::new(),
            horizon: horizon.clamp(1, MAX_HORIZON),
        }
    }
    fn oracle(&self, episode: &Episode) -> u32 {
        // The reference solution, token by token, then EOS.
        let reference = episode.task.problem.solution();
        reference.get(episode.written.len()).copied().unwrap_or(EOS)
    }
}

impl env::Episode for Episode {
    type Action = u32;

    fn done(&self) -> bool {
        self.written.last() == Some(&EOS) || self.written.len() >= self.horizon
    }
    fn steps(&self) -> usize {
        self.written.len()
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn admissible(&self, out: &mut Vec<u32>) {
        out.clear();
        if !env::Episode::done(self) {
            out.extend(FIRST_WRITTEN..tokenizer::SIZE as u32);
        }
    }
    fn legal(&self, action: u32) -> bool {
        !env::Episode::done(self) && (FIRST_WRITTEN..tokenizer::SIZE as u32).contains(&action)
    }
    fn step(&mut self, action: u32, _signals: &mut [f64]) {
        self.written.push(action);
    }
    fn primitives(&self, out: &mut [f64]) {
        out.copy_from_slice(&score::primitives(&self.task.problem, &self.written).values());
    }
    fn success(&self) -> bool {
        score::primitives(&self.task.problem, &self.written).correct()
    }
    fn progress(&self) -> f64 {
        Episode::progress(self)
    }
    fn state_key(&self) -> StateKey {
        let p = &self.task.problem;
        env::fingerprint(&(p.split.name(), p.index, &self.written))
    }
    fn action_text(&self, action: u32) -> String {
        tokenizer::decode(&[action])
    }
}
