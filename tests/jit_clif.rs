//! Snapshots of the CLIF the JIT emits for `tests/corpus/jit/*.drl` (before
//! Cranelift's optimizations): a reviewer reads the loops here, not the code
//! generator. Regenerate with `cargo insta test --test jit_clif --accept`.
//!
//! The text names the host's calling convention; snapshots were taken on
//! x86-64 Linux (`system_v`), so other hosts skip the comparison.

use std::path::Path;

use derl::jit::{self, Scorer};
use derl::{Options, SourceFile};

fn corpus() -> Vec<(String, derl::Program)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/jit");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "drl"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).unwrap();
            let name = path.file_stem().unwrap().to_string_lossy().into_owned();
            let c = derl::compile(&SourceFile::new(name.clone(), text), &Options::default());
            let program = c
                .program
                .unwrap_or_else(|| panic!("{name}: {:?}", c.diagnostics));
            (name, program)
        })
        .collect()
}

#[test]
fn clif_of_the_corpus() {
    if !cfg!(all(target_arch = "x86_64", target_os = "linux")) {
        return;
    }
    for (name, program) in corpus() {
        let text = jit::clif(&program).unwrap();
        insta::assert_snapshot!(format!("clif_{name}"), text);
    }
}

#[test]
fn scorer_clif_matches_its_options_and_compiles() {
    for (name, program) in corpus() {
        let scorer = Scorer::compile(&program).unwrap();
        assert_eq!(scorer.clif(), jit::clif(&program).unwrap(), "{name}");
        assert!(scorer.code_size() > 0, "{name}");
        let expect_simd = !program.uses_signals() && !matches!(name.as_str(), "calls");
        assert_eq!(scorer.is_simd(), expect_simd, "{name}");
    }
}
