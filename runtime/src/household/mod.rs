//! `household`: an ALFWorld-like text household, deterministic from a seed.
//!
//! - [`world`]: receptacles, objects, actions and their effects;
//! - [`task`]: task types, goals, splits and the task generator;
//! - [`episode`]: one episode with its subgoal ladder and signals;
//! - [`features`]: what the policy sees of a state and an action;
//! - [`oracle`]: a scripted player that solves every task (tests use it);
//! - [`env`]: all of it behind [`crate::env::Environment`] as [`Household`].
//!
//! The per-step signals and primitives match `stdlib/household.drl`.

pub mod env;
pub mod episode;
pub mod features;
pub mod oracle;
pub mod task;
pub mod world;

pub use env::Household;
pub use episode::{Episode, MAX_HORIZON, StepSignals};
pub use task::{Goal, Split, Task, TaskType, generate};
pub use world::{Action, World};

/// The domain name reward files use (`use household;`).
pub const DOMAIN: &str = "household";
/// Episode primitives, in `stdlib/household.drl` declaration order.
pub const PRIMITIVES: [&str; 2] = ["success", "steps_used"];
/// Per-step signals, in `stdlib/household.drl` declaration order.
pub const SIGNALS: [&str; 4] = ["subgoal", "invalid", "moved", "explore"];

/// The hand-written part of the SFT corpus, as bare expressions over the
/// automaton's vocabulary: `examples/household/outcome.drl` only.
pub const EXAMPLE_REWARDS: &[&str] = &[
    // outcome.drl
    "success",
    // Only the outcome: avg.drl and progress.drl are rows of the final
    // table, and the search is not told which signals help (the paper's
    // setting); hack.drl would be a tenth of the corpus on its own.
];

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const SPLITS: [Split; 5] = [
        Split::Train,
        Split::Validation,
        Split::L0,
        Split::L1,
        Split::L2,
    ];

    #[test]
    fn task_type_names_are_the_serde_names() {
        for t in TaskType::ALL {
            assert_eq!(serde_json::to_value(t).unwrap(), t.name());
        }
    }

    #[test]
    fn generation_is_deterministic_and_splits_differ() {
        for split in SPLITS {
            for i in 0..50 {
                assert_eq!(generate(split, i), generate(split, i));
            }
        }
        assert_ne!(
            generate(Split::L0, 3).world,
            generate(Split::Validation, 3).world
        );
    }

    #[test]
    fn splits_use_their_task_types() {
        for i in 0..200 {
            assert!(TaskType::HELD_OUT.contains(&generate(Split::L2, i).goal.task));
            for split in [Split::Train, Split::Validation, Split::L0, Split::L1] {
                assert!(TaskType::SEEN.contains(&generate(split, i).goal.task));
            }
        }
        let seen_types: std::collections::HashSet<_> = (0..200)
            .map(|i| generate(Split::L0, i).goal.object)
            .collect();
        assert!((0..200).all(|i| !seen_types.contains(generate(Split::L1, i).goal.object)));
    }

    /// Plays random admissible actions: every one is legal, episodes end by the
    /// horizon, replaying the same choices reproduces the same signals.
    #[test]
    fn admissible_actions_are_legal_and_play_is_deterministic() {
        let mut actions = Vec::new();
        for split in SPLITS {
            for i in 0..40 {
                let task = generate(split, i);
                let play = |seed: u64, actions: &mut Vec<Action>| {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    let mut ep = Episode::new(&task, MAX_HORIZON);
                    let mut trace = Vec::new();
                    while !ep.done() {
                        ep.admissible(actions);
                        assert!(!actions.is_empty());
                        for &a in actions.iter() {
                            assert!(
                                ep.world.legal(a),
                                "{}: {:?} admissible but illegal",
                                split,
                                a
                            );
                        }
                        let a = actions[rng.random_range(0..actions.len())];
                        trace.push(ep.step(a));
                    }
                    assert!(ep.steps() <= MAX_HORIZON);
                    (trace, ep.primitives())
                };
                assert_eq!(play(i, &mut actions), play(i, &mut actions));
            }
        }
    }

    #[test]
    fn oracle_solves_every_task_of_every_split() {
        let mut actions = Vec::new();
        for split in SPLITS {
            for i in 0..400 {
                let task = generate(split, i);
                let mut ep = Episode::new(&task, MAX_HORIZON);
                let mut subgoals = 0.0;
                while !ep.done() {
                    let a = oracle::act(&ep);
                    ep.admissible(&mut actions);
                    assert!(actions.contains(&a), "oracle played an inadmissible {a:?}");
                    subgoals += ep.step(a).subgoal;
                }
                assert!(
                    ep.success(),
                    "{split} task {i} ({}) unsolved",
                    task.goal.text()
                );
                assert_eq!(ep.progress(), 1.0);
                assert!(subgoals >= 1.0);
            }
        }
    }
}
