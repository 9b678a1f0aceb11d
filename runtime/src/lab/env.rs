//! `lab` behind the [`Environment`] trait, and its feature rows for the
//! action-scoring MLP.

use super::episode::{Episode, MAX_HORIZON};
use super::task::{self, Task};
use super::world::{Action, View};
use super::{DOMAIN, EXAMPLE_REWARDS, PRIMITIVES, SIGNALS, features, oracle};
use crate::env::{self, Environment, Split, StateKey};
use crate::policy::mlp::ActionFeatures;

/// The lab environment (a stateless handle: tasks are pure functions of
/// split and index).
#[derive(Debug, Clone, Copy, Default)]
pub struct Lab;

/// The test splits, report order: seen families and variants, unseen
/// variants, held-out families.
const TESTS: [Split; 3] = [Split::new("L0"), Split::new("L1"), Split::new("L2")];

impl Environment for Lab {
    type Task = Task;
    type Action = Action;
    type Episode = Episode;

    fn name(&self) -> &'static str {
        DOMAIN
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
        task::generate(split.name(), index)
    }
    fn seen_families(&self) -> &'static [&'static str] {
        &task::Family::SEEN_NAMES
    }
    fn family(&self, task: &Task) -> &'static str {
        task.goal.family.name()
    }
    fn goal_text(&self, task: &Task) -> String {
        task.goal.text(&task.world)
    }
    fn describe(&self, task: &Task) -> String {
        View(&task.world).to_string()
    }
    fn reset(&self, task: &Task, horizon: usize) -> Episode {
        Episode::new(task, horizon)
    }
    fn oracle(&self, episode: &Episode) -> Action {
        oracle::act(episode)
    }
}

impl env::Episode for Episode {
    type Action = Action;

    fn done(&self) -> bool {
        Episode::done(self)
    }
    fn steps(&self) -> usize {
        Episode::steps(self)
    }
    fn horizon(&self) -> usize {
        Episode::horizon(self)
    }
    fn admissible(&self, out: &mut Vec<Action>) {
        Episode::admissible(self, out)
    }
    fn legal(&self, action: Action) -> bool {
        !Episode::done(self) && self.world.legal(action)
    }
    fn step(&mut self, action: Action, signals: &mut [f64]) {
        let s = Episode::step(self, action);
        signals.copy_from_slice(&[s.milestone, s.invalid, s.explore, s.toggled]);
    }
    fn primitives(&self, out: &mut [f64]) {
        out.copy_from_slice(&Episode::primitives(self));
    }
    fn success(&self) -> bool {
        Episode::success(self)
    }
    fn progress(&self) -> f64 {
        Episode::progress(self)
    }
    fn state_key(&self) -> StateKey {
        Episode::state_key(self)
    }
    fn action_text(&self, action: Action) -> String {
        self.world.action_text(action)
    }
}

impl ActionFeatures for Lab {
    fn feature_width(&self) -> usize {
        features::FEATURES
    }
    fn encode(&self, episode: &Episode, actions: &[Action], out: &mut Vec<f32>) {
        features::encode(episode, actions, out)
    }
}
