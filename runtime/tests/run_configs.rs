//! The shipped run configs: they load, and the evidence runs have
//! the outer budget and the rows the evidence needs.

use std::path::Path;

use derl_runtime::outer::config::RunConfig;

fn example(name: &str) -> RunConfig {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/household")
        .join(name);
    RunConfig::load(&p).unwrap_or_else(|e| panic!("{name}: {e:#}"))
}

/// The race's budget: at least 6 rounds x 8 proposals raced in stages
/// [1, 3, 5] (the paper's 20 iterations in paper.toml), and a GiGPO row on
/// outcome.drl in derl.toml, derl-pop.toml and paper.toml.
#[test]
fn the_shipped_run_configs_hold_the_evidence_budget() {
    let demo = example("quick.toml");
    assert!(demo.final_.gigpo.is_some(), "make demo shows the GiGPO row");
    for (name, iterations, population) in [
        ("derl.toml", 6, false),
        ("derl-pop.toml", 6, true),
        ("paper.toml", 20, false),
    ] {
        let c = example(name);
        assert!(c.outer.iterations >= iterations, "{name}");
        assert!(c.outer.candidates >= 8, "{name}");
        assert_eq!(c.outer.population, population, "{name}");
        let g = c.final_.gigpo.as_ref().expect("a GiGPO row");
        assert!(g.ends_with("outcome.drl") && g.exists(), "{name}: {g:?}");
        assert!(c.final_.baselines.iter().all(|b| b.exists()), "{name}");
        assert_eq!(c.race.stages, [1, 3, 5], "{name}");
    }
    // Absent by default; written back when set.
    assert!(RunConfig::default().final_.gigpo.is_none());
    let c: RunConfig = toml::from_str("[final]\ngigpo = \"x.drl\"\n").unwrap();
    assert!(c.to_toml().contains("gigpo = \"x.drl\""));
}

/// Every environment ships a DERL and a DERL-pop search that differ in
/// `outer.population` only (one protocol, two searches, as the evidence
/// tables pair them), for that environment, with baselines that exist.
#[test]
fn every_environment_has_a_derl_and_a_derl_pop_config_that_differ_in_population_only() {
    for env in ["household", "lab", "arith"] {
        let load = |name: &str| {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../examples")
                .join(env)
                .join(name);
            RunConfig::load(&p).unwrap_or_else(|e| panic!("{env}/{name}: {e:#}"))
        };
        let derl = load("derl.toml");
        let mut pop = load("derl-pop.toml");
        assert_eq!(derl.inner.env.name, env, "{env}/derl.toml");
        assert!(!derl.outer.population && pop.outer.population, "{env}");
        assert!(
            derl.final_.baselines.iter().all(|b| b.exists()),
            "{env}: {:?}",
            derl.final_.baselines
        );
        if env != "arith" {
            assert!(derl.final_.gigpo.is_some(), "{env}: a GiGPO row");
        }
        pop.outer.population = false;
        assert_eq!(
            derl, pop,
            "{env}: derl-pop.toml is derl.toml with population = true"
        );
        load("quick.toml");
    }
}

/// The evidence configs are the paper's *find a reward* setting: the only
/// reference is the outcome, and no final-table baseline but the outcome is
/// an SFT example or a reference (by normal form) — the search is not told
/// which signals help.
#[test]
fn no_expert_baseline_is_a_reference_or_an_sft_example() {
    use derl::normal::{Invariance, normal_form};
    for env in ["household", "lab", "arith"] {
        let info = derl_runtime::env::info(env).unwrap();
        let key = |name: &str, text: &str| {
            let c = derl::compile(
                &derl::SourceFile::new(name, text),
                &derl::Options {
                    domain: Some(info.domain.into()),
                    ..derl::Options::default()
                },
            );
            let p = c
                .program
                .unwrap_or_else(|| panic!("{env}: {name} does not compile"));
            normal_form(&p, Invariance::Affine).key()
        };
        let examples: Vec<String> = info
            .example_rewards
            .iter()
            .map(|t| key("<example>", t))
            .collect();
        for name in ["derl.toml", "derl-pop.toml"] {
            let p = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../examples")
                .join(env)
                .join(name);
            let c = RunConfig::load(&p).unwrap_or_else(|e| panic!("{env}/{name}: {e:#}"));
            let stem = |b: &Path| b.file_stem().unwrap().to_string_lossy().into_owned();
            let refs: Vec<String> = c.outer.references.iter().map(|r| stem(r)).collect();
            assert_eq!(refs, ["outcome"], "{env}/{name}");
            let ref_keys: Vec<String> = c
                .outer
                .references
                .iter()
                .map(|r| key("<ref>", &std::fs::read_to_string(r).unwrap()))
                .collect();
            for b in c.final_.baselines.iter().filter(|b| stem(b) != "outcome") {
                let k = key(&stem(b), &std::fs::read_to_string(b).unwrap());
                assert!(
                    !examples.contains(&k),
                    "{env}/{name}: baseline {b:?} is an SFT example"
                );
                assert!(
                    !ref_keys.contains(&k),
                    "{env}/{name}: baseline {b:?} is a reference"
                );
            }
        }
    }
}

/// "DERL from avg" is derl.toml with avg as a second reference, nothing else.
#[test]
fn derl_from_avg_is_derl_with_avg_as_a_reference() {
    let derl = example("derl.toml");
    let mut from_avg = example("derl-from-avg.toml");
    let names: Vec<String> = from_avg
        .outer
        .references
        .iter()
        .map(|r| r.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["outcome.drl", "avg.drl"]);
    from_avg.outer.references.truncate(1);
    assert_eq!(from_avg, derl);
}
