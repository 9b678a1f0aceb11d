//! `lab`: a ScienceWorld-like text science lab, deterministic from a seed.
//!
//! - [`world`]: rooms and doors, containers, appliances with state, objects
//!   with physical properties, template actions and their effects;
//! - [`task`]: the six task families, goals, splits and the task generator;
//! - [`episode`]: one episode with its milestone ladder, failure rules and signals;
//! - [`features`]: what the policy sees of a state and an action;
//! - [`oracle`]: a scripted player that solves every task (tests use it);
//! - [`env`]: all of it behind [`crate::env::Environment`] as [`Lab`].
//!
//! The per-step signals and primitives match `stdlib/lab.drl`.

pub mod env;
pub mod episode;
pub mod features;
pub mod oracle;
pub mod task;
pub mod world;

pub use env::Lab;
pub use episode::{Episode, MAX_HORIZON, Milestone, StepSignals};
pub use task::{Family, Goal, Task, generate};
pub use world::{Action, World};

/// The domain name reward files use (`use lab;`).
pub const DOMAIN: &str = "lab";
/// Episode primitives, in `stdlib/lab.drl` declaration order.
pub const PRIMITIVES: [&str; 3] = ["success", "score", "steps_used"];
/// Per-step signals, in `stdlib/lab.drl` declaration order.
pub const SIGNALS: [&str; 4] = ["milestone", "invalid", "explore", "toggled"];

/// The hand-written part of the SFT corpus, as bare expressions over the
/// automaton's vocabulary: `examples/lab/outcome.drl` only.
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
    use std::collections::{BTreeMap, HashSet};

    const SPLITS: [&str; 5] = ["train", "validation", "L0", "L1", "L2"];

    #[test]
    fn generation_is_deterministic_and_splits_differ() {
        for split in SPLITS {
            for i in 0..50 {
                assert_eq!(generate(split, i), generate(split, i));
            }
        }
        let worlds = |s| (0..20).map(|i| generate(s, i).world).collect::<Vec<_>>();
        assert_ne!(worlds("L0"), worlds("validation"));
        assert_ne!(worlds("train"), worlds("validation"));
    }

    #[test]
    fn splits_use_their_families_and_variants() {
        let mut families: BTreeMap<&str, HashSet<&str>> = BTreeMap::new();
        for split in SPLITS {
            for i in 0..300 {
                let t = generate(split, i);
                let held_out = Family::HELD_OUT.contains(&t.goal.family);
                assert_eq!(held_out, split == "L2", "{split} {i}: {:?}", t.goal.family);
                families
                    .entry(split)
                    .or_default()
                    .insert(t.goal.family.name());
            }
        }
        // Every seen family occurs in training, both held-out ones in L2.
        assert_eq!(families["train"].len(), Family::SEEN.len());
        assert_eq!(families["L2"].len(), Family::HELD_OUT.len());
        assert!(Family::ALL.len() >= 6);
        // L1 draws objects and thresholds training never shows.
        let names = |s: &'static str| -> HashSet<String> {
            (0..300)
                .flat_map(|i| generate(s, i).world.objects.into_iter().map(|o| o.name))
                .collect()
        };
        let (train, l1) = (names("train"), names("L1"));
        assert!(
            l1.difference(&train).count() >= 10,
            "{:?}",
            l1.difference(&train)
        );
        let thresholds = |s| -> HashSet<i32> {
            (0..300)
                .map(|i| generate(s, i).goal)
                .filter(|g| g.family == Family::MeasureTemperature)
                .map(|g| g.threshold)
                .collect()
        };
        assert!(thresholds("L1").is_disjoint(&thresholds("train")));
        // ... and larger layouts, some with rooms behind rooms.
        let rooms = |s| {
            (0..300)
                .map(|i| generate(s, i).world.rooms.len())
                .max()
                .unwrap()
        };
        assert!(rooms("L1") > rooms("train"));
        assert!((0..50).any(|i| {
            generate("L1", i)
                .world
                .parent
                .iter()
                .any(|p| p.is_some_and(|p| p != 0))
        }));
    }

    /// Random admissible play: every action legal, episodes end by the
    /// horizon, the same choices give the same play.
    #[test]
    fn admissible_actions_are_legal_and_play_is_deterministic() {
        let mut actions = Vec::new();
        for split in SPLITS {
            for i in 0..30 {
                let task = generate(split, i);
                let play = |seed: u64, actions: &mut Vec<Action>| {
                    let mut rng = ChaCha8Rng::seed_from_u64(seed);
                    let mut ep = Episode::new(&task, MAX_HORIZON);
                    let mut trace = Vec::new();
                    while !ep.done() {
                        ep.admissible(actions);
                        assert!(!actions.is_empty());
                        for &a in actions.iter() {
                            assert!(ep.world.legal(a), "{split}: {a:?} admissible but illegal");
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

    /// Random play rarely succeeds: focusing on the wrong thing or sorting
    /// into the wrong box fails the task, as in ScienceWorld.
    #[test]
    fn random_play_rarely_succeeds() {
        let mut actions = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (mut wins, n) = (0, 300);
        for i in 0..n as u64 {
            let mut ep = Episode::new(&generate("train", i), MAX_HORIZON);
            while !ep.done() {
                ep.admissible(&mut actions);
                ep.step(actions[rng.random_range(0..actions.len())]);
            }
            wins += usize::from(ep.success());
        }
        assert!(wins * 20 < n, "random play solved {wins} of {n}");
    }

    #[test]
    fn oracle_solves_every_task_of_every_split() {
        let mut actions = Vec::new();
        for split in SPLITS {
            let mut longest = 0;
            for i in 0..400 {
                let task = generate(split, i);
                let mut ep = Episode::new(&task, MAX_HORIZON);
                let mut milestones = 0.0;
                while !ep.done() {
                    let a = oracle::act(&ep);
                    ep.admissible(&mut actions);
                    assert!(actions.contains(&a), "oracle played an inadmissible {a:?}");
                    milestones += ep.step(a).milestone;
                }
                assert!(
                    ep.success(),
                    "{split} task {i} ({:?}) unsolved after {} steps: {}",
                    task.goal.family,
                    ep.steps(),
                    task.goal.text(&task.world)
                );
                assert_eq!(ep.progress(), 1.0);
                assert!(milestones >= 1.0);
                longest = longest.max(ep.steps());
            }
            // Solvable with room to spare: a policy may take detours.
            assert!(
                longest * 2 <= MAX_HORIZON,
                "{split}: the oracle needed {longest} steps"
            );
        }
    }
}
