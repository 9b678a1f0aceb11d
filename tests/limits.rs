//! Hostile input ends in a clean `limit` error, never a stack overflow, an
//! abort or a hang. These run on the test harness's small (2 MiB) threads.

use derl::{Options, SourceFile, compile};

fn codes(text: &str) -> Vec<&'static str> {
    let options = Options {
        domain: Some("paper_math".into()),
        ..Default::default()
    };
    compile(&SourceFile::new("big.drl", text), &options)
        .diagnostics
        .into_iter()
        .map(|d| d.code)
        .collect()
}

#[test]
fn hundred_thousand_nested_parentheses() {
    let text = format!("{}g1{}", "(".repeat(100_000), ")".repeat(100_000));
    assert_eq!(codes(&text), vec!["limit"]);
}

#[test]
fn unclosed_parentheses() {
    assert_eq!(codes(&"(".repeat(100_000)), vec!["limit"]);
}

#[test]
fn five_megabyte_file() {
    let text = "g1 + ".repeat(1_000_000) + "g1";
    assert!(text.len() >= 5_000_000);
    assert_eq!(codes(&text), vec!["limit"]);
}

#[test]
fn long_chains_and_prefix_runs() {
    // Under the byte limit but over the token or depth limits.
    assert_eq!(codes(&("g1 + ".repeat(60_000) + "g1")), vec!["limit"]);
    assert_eq!(codes(&("g1 + ".repeat(5_000) + "g1")), vec!["limit"]);
    assert_eq!(codes(&("-".repeat(50_000) + "g1")), vec!["limit"]);
    let ifs = "if g1 < 1 then 1 else ".repeat(5_000) + "0";
    assert_eq!(codes(&ifs), vec!["limit"]);
    let nots = format!("if {}g1 < 1 then 1 else 0", "not ".repeat(10_000));
    assert_eq!(codes(&nots), vec!["limit"]);
}

#[test]
fn within_limits_is_fine() {
    let text = format!("{}g1{}", "(".repeat(100), ")".repeat(100));
    assert!(codes(&text).is_empty(), "{:?}", codes(&text));
    assert!(
        codes(&("g1 + ".repeat(500) + "g1"))
            .iter()
            .all(|c| *c != "limit")
    );
}

#[test]
fn binary_garbage_is_a_syntax_error() {
    let text: String = (0u8..=255).map(|b| b as char).collect();
    assert_eq!(codes(&text), vec!["syntax"]);
}
