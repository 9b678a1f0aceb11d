//! Snapshots of the syntax trees of every example, and a check that every
//! example is accepted by the checker.

use derl::syntax::{Limits, parse, sexpr_with_spans};
use derl::{Options, SourceFile, compile};

fn domain_for(path: &std::path::Path) -> Option<String> {
    // Bare-expression examples live in a folder named after their domain.
    let dir = path.parent()?.file_name()?.to_str()?;
    derl::domain::EMBEDDED
        .iter()
        .any(|(n, _)| *n == dir)
        .then(|| dir.to_string())
}

#[test]
fn example_asts() {
    insta::glob!("../examples", "**/*.drl", |path| {
        let text = std::fs::read_to_string(path).unwrap();
        let m = parse(&text, &Limits::default())
            .module
            .expect("examples parse");
        insta::assert_snapshot!(sexpr_with_spans(&m));
    });
}

#[test]
fn examples_check() {
    let mut n = 0;
    insta::glob!("../examples", "**/*.drl", |path| {
        let text = std::fs::read_to_string(path).unwrap();
        let options = Options {
            domain: domain_for(path),
            ..Default::default()
        };
        let c = compile(&SourceFile::new(path.display().to_string(), text), &options);
        let errors: Vec<_> = c.diagnostics.iter().filter(|d| d.is_error()).collect();
        assert!(errors.is_empty(), "{}: {errors:?}", path.display());
        n += 1;
    });
    assert!(n >= 5);
}
