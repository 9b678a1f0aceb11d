//! Snapshots of the diagnostics of broken files (tests/corpus/errors): what a
//! user reads is reviewed in the snapshot, not in the code.

use derl::{Options, SourceFile, compile};

fn render(path: &std::path::Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let name = format!("errors/{}", path.file_name().unwrap().to_string_lossy());
    let domain = text
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("// domain: "))
        .filter(|d| *d != "none")
        .map(str::to_string);
    let options = Options {
        domain,
        ..Default::default()
    };
    let c = compile(&SourceFile::new(name.clone(), text), &options);
    assert!(!c.diagnostics.is_empty(), "{name} should have diagnostics");
    let mut out = String::new();
    for d in &c.diagnostics {
        let f = &c.files[d.file];
        out += &d.render(&f.name, &f.text, false);
    }
    out
}

#[test]
fn error_corpus() {
    insta::glob!("corpus/errors/*.drl", |path| {
        insta::assert_snapshot!(render(path));
    });
}

#[test]
fn every_broken_file_is_rejected_with_a_stable_code() {
    let mut codes = std::collections::BTreeSet::new();
    for entry in std::fs::read_dir("tests/corpus/errors").unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let c = compile(&SourceFile::new("x.drl", text), &Options::default());
        for d in &c.diagnostics {
            assert!(
                d.code
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch == '-'),
                "{}: code {:?} is not kebab-case",
                path.display(),
                d.code
            );
            codes.insert(d.code);
        }
    }
    for required in [
        "syntax",
        "unknown-name",
        "unused-let",
        "signal-outside-reduction",
        "unknown-domain",
    ] {
        assert!(
            codes.contains(required),
            "no corpus file shows `{required}`"
        );
    }
    assert!(
        codes.len() >= 15,
        "only {} distinct codes: {codes:?}",
        codes.len()
    );
}
