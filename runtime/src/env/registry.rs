//! The registry: environment names → an environment and the policy that plays
//! it. The one place above the environments that names them.
//!
//! Code that works for any environment is written once, generic over
//! `E: Environment` and `P: Policy<E>`, as a [`Visit`]; [`with_env`] picks the
//! concrete types from a name at run time. Adding an environment is one arm in
//! [`with_env`] and one name in [`NAMES`] (see `docs/environments.md`).

use serde::Serialize;

use super::{Environment, Split};
use crate::arith::{Arith, LmPolicy};
use crate::household::Household;
use crate::lab::Lab;
use crate::policy::Policy;
use crate::policy::mlp::ActionMlp;

/// Every registered environment, in the order `--help` lists them.
pub const NAMES: &[&str] = &["household", "lab", "arith"];

/// The environment of a config that does not name one.
pub const DEFAULT: &str = "household";

/// Generic code to run with whichever environment a name picks.
pub trait Visit {
    /// What the visit returns.
    type Output;
    /// Runs with environment `env`, played by policies of type `P`.
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> Self::Output;
}

/// Runs `v` with the environment called `name`; the error lists the names.
pub fn with_env<V: Visit>(name: &str, v: V) -> Result<V::Output, String> {
    match name {
        "household" => Ok(v.visit::<Household, ActionMlp>(&Household)),
        "lab" => Ok(v.visit::<Lab, ActionMlp>(&Lab)),
        "arith" => Ok(v.visit::<Arith, LmPolicy>(&Arith)),
        _ => Err(format!(
            "unknown environment `{name}`; expected one of {}",
            NAMES.join(", ")
        )),
    }
}

/// The registered names.
pub fn names() -> &'static [&'static str] {
    NAMES
}

/// What non-generic code (the outer loop, `derl`) needs to know of an
/// environment without its types.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvInfo {
    /// Registry name.
    pub name: &'static str,
    /// Reward domain (`use DOMAIN;`).
    pub domain: &'static str,
    /// Primitive names, domain order.
    pub primitives: Vec<&'static str>,
    /// Signal names, domain order.
    pub signals: Vec<&'static str>,
    /// Test splits, report order.
    pub test_splits: Vec<Split>,
    /// The longest episode.
    pub max_horizon: usize,
    /// The horizon when the config does not set one.
    pub default_horizon: usize,
    /// Hand-written formulas for the SFT corpus.
    pub example_rewards: Vec<&'static str>,
    /// The families train and validation draw from (empty: no families).
    pub seen_families: Vec<&'static str>,
}

struct Info;

impl Visit for Info {
    type Output = EnvInfo;
    fn visit<E: Environment, P: Policy<E>>(self, env: &E) -> EnvInfo {
        EnvInfo {
            name: env.name(),
            domain: env.domain(),
            primitives: env.primitives().to_vec(),
            signals: env.signals().to_vec(),
            test_splits: env.test_splits().to_vec(),
            max_horizon: env.max_horizon(),
            default_horizon: env.default_horizon(),
            example_rewards: env.example_rewards().to_vec(),
            seen_families: env.seen_families().to_vec(),
        }
    }
}

/// The facts about environment `name`.
pub fn info(name: &str) -> Result<EnvInfo, String> {
    with_env(name, Info)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_resolves_and_unknown_names_list_the_known_ones() {
        for n in NAMES {
            let i = info(n).unwrap();
            assert_eq!(i.name, *n);
            assert!(!i.primitives.is_empty());
        }
        assert!(NAMES.contains(&DEFAULT));
        let e = info("alfworld").unwrap_err();
        assert!(e.contains("alfworld") && e.contains(DEFAULT), "{e}");
    }
}
