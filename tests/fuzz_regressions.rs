//! Inputs the fuzzers once crashed on (fuzz/regressions): each must now go
//! through compile and format without a panic.

use derl::{Options, SourceFile, compile};

#[test]
fn fuzz_regressions_do_not_panic() {
    let mut n = 0;
    for entry in std::fs::read_dir("fuzz/regressions").unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        for domain in [None, Some("household"), Some("paper_math")] {
            let options = Options {
                domain: domain.map(str::to_string),
                ..Default::default()
            };
            let c = compile(&SourceFile::new("r.drl", text.as_ref()), &options);
            if let Some(m) = &c.module {
                let _ = derl::format::format_module(m);
            }
        }
        n += 1;
    }
    assert!(n >= 1);
}
