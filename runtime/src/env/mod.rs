//! Environments behind one trait, so that the trainer, evaluation, `derl` and
//! the bi-level loop never name a concrete one.
//!
//! An environment is three things, kept apart on purpose:
//!
//! - **what it is** — [`Environment`]: its name and reward domain, tasks per
//!   [`Split`] (a pure function of `(split, index)`), the test splits it
//!   reports, horizons, task families, a scripted oracle;
//! - **how an episode runs** — [`Episode`]: admissible actions, one step in
//!   place (writing the per-step signals the domain file declares), the
//!   per-trajectory primitives, success, a partial score and a [`StateKey`];
//! - **how a policy plays it** — not here: a [`crate::policy::Policy`] is
//!   generic over the environment it plays, so a feature-scoring MLP and a
//!   token-by-token language model can both drive the
//!   same lockstep rollouts ([`crate::rollout`]) and the same GRPO learner.
//!
//! [`registry`] maps a name (`--env NAME`, `[env] name`) to an environment and
//! the policy that plays it. It and the environments' own modules are the only
//! places that name a concrete environment (`runtime/tests/env_contract.rs`
//! checks that).
//!
//! Adding an environment: `docs/environments.md`.

pub mod registry;

use std::fmt;

use serde::Serialize;

pub use registry::{EnvInfo, Visit, info, names, with_env};

/// A named set of tasks.
///
/// `train` and `validation` exist in every environment; the test splits are
/// each environment's own ([`Environment::test_splits`], e.g. `L0`, `L1`,
/// `L2`). A split is identified by its name; values come from
/// the constants below, [`Split::new`] in an environment's declaration, or
/// [`Environment::split`] when parsing user input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Split(&'static str);

impl Split {
    /// The training stream (unbounded: any `u64` index is a task).
    pub const TRAIN: Split = Split("train");
    /// The split DERL's outer loop selects on; never a test split.
    pub const VALIDATION: Split = Split("validation");

    /// A split named `name` (environments declare their test splits with it).
    pub const fn new(name: &'static str) -> Split {
        Split(name)
    }

    /// Its name, as on the command line and in files.
    pub fn name(self) -> &'static str {
        self.0
    }
}

impl fmt::Display for Split {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.0)
    }
}

impl Serialize for Split {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.0)
    }
}

/// The most tasks [`Environment::task_among`] draws for one restricted task.
/// With a family of share 1/4 the chance of needing more is 0.75^4096.
pub const MAX_DRAWS: u64 = 4096;

/// The identity of an episode's state, for step-level credit assignment
/// (GiGPO groups the steps of one task group by anchor state).
///
/// Contract: within one task, two episodes have equal keys exactly when their
/// environment states are identical — everything that decides the future
/// (admissible actions, the effect of every action, future signals and
/// primitives) except the step counter. It is a 64-bit fingerprint: stable
/// within a process (not across Rust versions), with collisions as unlikely
/// as for any 64-bit hash.
pub type StateKey = u64;

/// Fingerprints any hashable state with a fixed-key hasher (so equal states
/// get equal keys in every episode of a process, unlike `RandomState`).
pub fn fingerprint<T: std::hash::Hash + ?Sized>(state: &T) -> StateKey {
    use std::hash::{DefaultHasher, Hasher};
    let mut h = DefaultHasher::new();
    state.hash(&mut h);
    h.finish()
}

/// One running episode of an environment.
///
/// Episodes are played in lockstep batches by [`crate::rollout`]: every
/// running episode gets [`Episode::admissible`], the policy picks one of those
/// actions, and [`Episode::step`] plays it. Nothing else mutates an episode.
pub trait Episode: Clone + Send {
    /// An action. Policies choose among the admissible ones by index.
    type Action: Copy + PartialEq + fmt::Debug + Send + Sync;

    /// Whether the episode is over (goal reached, or the horizon used up).
    fn done(&self) -> bool;

    /// Steps played so far.
    fn steps(&self) -> usize;

    /// The step limit of this episode.
    fn horizon(&self) -> usize;

    /// Writes the admissible actions into `out` (cleared first), in a fixed
    /// order that depends only on the state. Non-empty while the episode is
    /// running; empty once it is [`done`](Episode::done). Every action in it
    /// is [`legal`](Episode::legal).
    fn admissible(&self, out: &mut Vec<Self::Action>);

    /// Whether `action` may be played now.
    fn legal(&self, action: Self::Action) -> bool;

    /// Plays one admissible action and writes this step's per-step signals
    /// into `signals` (one per [`Environment::signals`], in that order, each
    /// inside the range the domain file declares).
    fn step(&mut self, action: Self::Action, signals: &mut [f64]);

    /// Writes the per-trajectory primitives into `out` (one per
    /// [`Environment::primitives`], in that order, inside the declared ranges).
    /// Meaningful at any time; the trainer reads them when the episode is done.
    fn primitives(&self, out: &mut [f64]);

    /// Whether the goal holds (the outcome primitive, as a bool).
    fn success(&self) -> bool;

    /// A partial score in [0, 1]: the share of the task's milestones (subgoal
    /// ladder) reached; 1 on success.
    fn progress(&self) -> f64;

    /// The current state's identity (see [`StateKey`]).
    fn state_key(&self) -> StateKey;

    /// `action` as a player would type it.
    fn action_text(&self, action: Self::Action) -> String;
}

/// An environment: tasks, splits, episodes, its reward domain and an oracle.
///
/// Implementations are cheap, stateless handles (task generation is a pure
/// function of `(split, index)`), shared by every thread of a bi-level run.
pub trait Environment: Send + Sync + 'static {
    /// A task: an initial state and a goal.
    type Task: Clone + Send + Sync;
    /// Its actions.
    type Action: Copy + PartialEq + fmt::Debug + Send + Sync;
    /// A running episode of a task.
    type Episode: Episode<Action = Self::Action>;

    /// The name `--env` and `[env] name` use.
    fn name(&self) -> &'static str;

    /// The reward domain (`use DOMAIN;`): the `stdlib/DOMAIN.drl` whose
    /// primitives, signals and horizon this environment produces.
    fn domain(&self) -> &'static str;

    /// Per-trajectory primitive names, in the domain file's declaration order.
    /// The first is the outcome (`success`-like, 1 on success).
    fn primitives(&self) -> &'static [&'static str];

    /// Per-step signal names, in the domain file's declaration order.
    fn signals(&self) -> &'static [&'static str];

    /// The longest episode (the domain file's `horizon`).
    fn max_horizon(&self) -> usize;

    /// The horizon of a run whose config does not set `env.horizon`.
    fn default_horizon(&self) -> usize {
        self.max_horizon()
    }

    /// The held-out test splits, in report order (never trained or selected on).
    fn test_splits(&self) -> &'static [Split];

    /// Every split: train, validation, then the test splits.
    fn splits(&self) -> Vec<Split> {
        let mut s = vec![Split::TRAIN, Split::VALIDATION];
        s.extend_from_slice(self.test_splits());
        s
    }

    /// The split called `name` (case-insensitive; `val` for validation), or
    /// a message listing the splits there are.
    fn split(&self, name: &str) -> Result<Split, String> {
        let all = self.splits();
        let want = if name.eq_ignore_ascii_case("val") {
            "validation"
        } else {
            name
        };
        all.iter()
            .copied()
            .find(|s| s.name().eq_ignore_ascii_case(want))
            .ok_or_else(|| {
                let names: Vec<&str> = all.iter().map(|s| s.name()).collect();
                format!(
                    "unknown split `{name}` for environment `{}`; expected one of {}",
                    self.name(),
                    names.join(", ")
                )
            })
    }

    /// Reward formulas a designer would write for this environment, as bare
    /// expressions over the Meta-Optimizer's vocabulary (no `let`, constants
    /// from its palette): the hand-written part of the SFT corpus.
    fn example_rewards(&self) -> &'static [&'static str];

    /// Task `index` of `split`: deterministic, the same in every run and
    /// process. `split` is one of [`Environment::splits`] (callers get splits
    /// from there); splits draw from disjoint seeds.
    fn task(&self, split: Split, index: u64) -> Self::Task;

    /// The task's family (task type), the key of per-family success.
    fn family(&self, task: &Self::Task) -> &'static str;

    /// The families `train` and `validation` draw from (the seen task
    /// types; the test splits may hold others), in a fixed order. Empty when
    /// the environment's tasks have no families worth holding out.
    fn seen_families(&self) -> &'static [&'static str] {
        &[]
    }

    /// Task `index` of `split` among the tasks whose family is in `among`
    /// (every task of the split when `among` is empty): deterministic, as
    /// [`Environment::task`]. Leave-one-family-out validation trains on some
    /// seen families and validates on another with it.
    ///
    /// The default draws tasks of `split` at indices derived from `index`
    /// (itself first, then a hash stream) until one is of a family in
    /// `among`, so a family of share `p` costs `1/p` generations a task.
    /// `among` must name families `split` holds (callers check names against
    /// [`Environment::seen_families`]); a family it never yields ends the
    /// search after [`MAX_DRAWS`] draws with the last task drawn.
    fn task_among(&self, split: Split, index: u64, among: &[String]) -> Self::Task {
        let mut task = self.task(split, index);
        let mut draw = 0u64;
        while !among.is_empty()
            && draw < MAX_DRAWS
            && !among.iter().any(|f| f == self.family(&task))
        {
            draw += 1;
            task = self.task(split, crate::seed::stream_seed(index, draw));
        }
        task
    }

    /// The goal as the player reads it.
    fn goal_text(&self, task: &Self::Task) -> String;

    /// What the player sees at the start (for `derl task`).
    fn describe(&self, task: &Self::Task) -> String;

    /// A fresh episode of `task` limited to `horizon` steps (clamped to
    /// `1..=max_horizon`).
    fn reset(&self, task: &Self::Task, horizon: usize) -> Self::Episode;

    /// The scripted oracle's next action: always admissible; played from the
    /// start it solves every task of every split within the horizon (tests
    /// hold it to that).
    fn oracle(&self, episode: &Self::Episode) -> Self::Action;
}
