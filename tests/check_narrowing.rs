//! Path sensitivity and dependency awareness of the checker: conditions narrow
//! what their branches read, a value used twice is one value, and the input
//! box is subdivided along inputs read more than once. Each test states the
//! exact or near-exact answer and would fail if the checker fell back to plain
//! interval arithmetic.

use derl::{Compiled, Options, SourceFile, compile};

fn check(domain: Option<&str>, src: &str) -> Compiled {
    compile(
        &SourceFile::new("r.drl", src),
        &Options {
            domain: domain.map(str::to_string),
            ..Default::default()
        },
    )
}

fn codes(c: &Compiled) -> Vec<&'static str> {
    c.diagnostics.iter().map(|d| d.code).collect()
}

fn accepted(domain: Option<&str>, src: &str) -> (f64, f64) {
    let c = check(domain, src);
    assert!(!c.has_errors(), "`{src}` rejected: {:#?}", c.diagnostics);
    c.range().unwrap_or_else(|| panic!("`{src}` has no range"))
}

fn rejected(domain: Option<&str>, src: &str, code: &str) -> Compiled {
    let c = check(domain, src);
    assert!(
        c.diagnostics.iter().any(|d| d.is_error() && d.code == code),
        "`{src}` should be rejected with `{code}`: {:#?}",
        c.diagnostics
    );
    c
}

const PAPER: Option<&str> = Some("paper_math");
const HOUSE: Option<&str> = Some("household");

#[test]
fn a_comparison_narrows_its_branches() {
    // The example: the division only runs where g3 > 0.1.
    let (lo, hi) = accepted(PAPER, "if g3 > 0.1 then 1 / (g3 - 0.05) else 0");
    assert_eq!(lo, 0.0);
    assert_eq!(hi, 1.0 / (0.1f64.next_up() - 0.05));
    // The else branch is narrowed too.
    accepted(PAPER, "if g3 <= 0.1 then 0 else log(g3 - 0.1)");
    accepted(PAPER, "if 0.1 < g3 then sqrt(g3 - 0.1) else 0");
    accepted(PAPER, "if g3 != 1e-6 then log(g3 - 1e-6) else 0");
    accepted(PAPER, "if g3 == 0.5 then 1 / (g3 - 0.25) else 0");
}

#[test]
fn narrowing_goes_through_monotone_operations() {
    // `g3 - 0.05 > 0.05` narrows g3 itself, by f64-exact thresholds.
    accepted(PAPER, "if g3 - 0.05 > 0.05 then log(g3 - 0.1) else 0");
    accepted(PAPER, "if 2 * g3 + 1 > 1.5 then log(g3 - 0.2) else 0");
    accepted(PAPER, "if -g3 < -0.5 then 1 / (g3 - 0.25) else 0");
    accepted(PAPER, "if g3 / 2 >= 0.25 then sqrt(g3 - 0.5) else 0");
    accepted(PAPER, "if 1 / g3 < 2 then log(g3 - 0.4) else 0");
    accepted(PAPER, "if sqrt(g3) > 0.5 then log(g3 - 0.2) else 0");
    accepted(PAPER, "if abs(g3 - 0.5) < 0.25 then log(g3 - 0.2) else 0");
    // min/max/clamp guards: min(a, b) > k bounds both.
    accepted(
        PAPER,
        "if min(g1, g2) > 0.1 then log(g1 - 0.05) + log(g2 - 0.05) else 0",
    );
    accepted(PAPER, "if max(g1, 0.5) < 0.75 then log(0.8 - g1) else 0");
    accepted(
        PAPER,
        "if clamp(g1, 0, 0.5) > 0.25 then log(g1 - 0.2) else 0",
    );
}

#[test]
fn and_or_not_combine_narrowings() {
    accepted(
        PAPER,
        "if g1 > 0.2 and g2 > 0.3 then log(g1 - 0.1) + log(g2 - 0.2) else 0",
    );
    accepted(
        PAPER,
        "if g1 <= 0.2 or g2 <= 0.3 then 0 else log(g1 - 0.1) + log(g2 - 0.2)",
    );
    accepted(PAPER, "if not (g1 <= 0.2) then log(g1 - 0.1) else 0");
    // Either side of an `or` bounds g1 away from 0.5.
    accepted(
        PAPER,
        "if g1 < 0.25 or g1 > 0.75 then 1 / (g1 - 0.5) else 0",
    );
    // ... but `or` of two different inputs bounds neither.
    rejected(
        PAPER,
        "if g1 > 0.1 or g2 > 0.1 then log(g1 - 0.05) else 0",
        "log-domain",
    );
    rejected(
        PAPER,
        "if g1 > 0.1 then 0 else log(g1 - 0.05)",
        "log-domain",
    );
}

#[test]
fn lets_and_reductions_are_narrowed_everywhere_they_are_read() {
    accepted(
        PAPER,
        "let d = g3 - 0.05;\nreward if d > 0.01 then 1 / d else 0;",
    );
    // Two occurrences of `mean(subgoal, all)` are one value.
    accepted(
        HOUSE,
        "if mean(subgoal, all) > 0.1 then log(mean(subgoal, all)) else -3",
    );
    accepted(
        HOUSE,
        "if sum(invalid, all) >= 1 then success / sum(invalid, all) else success",
    );
}

#[test]
fn nested_and_impossible_branches() {
    accepted(
        PAPER,
        "if g1 > 0.5 then (if g1 < 0.9 then log(0.95 - g1) + log(g1 - 0.4) else 1) else 0",
    );
    // No trajectory takes the `then` branch: its NaN never reaches the result,
    // and the range is g1's.
    let (lo, hi) = accepted(PAPER, "if g1 > 0.5 and g1 < 0.2 then log(g1 - 2) else g1");
    assert_eq!((lo, hi), (1e-6, 1.0 + 1e-6));
}

#[test]
fn errors_in_a_narrowed_branch_show_the_narrowed_range() {
    let c = rejected(PAPER, "if g1 > 0.5 then log(g1 - 0.7) else 0", "log-domain");
    let d = c
        .diagnostics
        .iter()
        .find(|d| d.code == "log-domain")
        .unwrap();
    let label = d.label.as_deref().unwrap_or("");
    // g1 - 0.7 over g1 in (0.5, 1 + 1e-6], not over [1e-6, 1 + 1e-6] (which
    // would print as [-0.699999, ...]); 8 digits, rounded outward.
    assert!(label.contains("[-0.2, 0.300001]"), "{label}");
}

#[test]
fn lints_use_the_narrowed_ranges() {
    // In the branch, |∂/∂g3| <= 0.1 / 0.05² = 40: no `amplification`.
    let c = check(
        PAPER,
        "0.9 * g1 + (if g3 > 0.1 then 0.01 / (g3 - 0.05) else 0)",
    );
    assert!(!c.has_errors(), "{:#?}", c.diagnostics);
    assert!(
        !codes(&c).contains(&"amplification"),
        "{:#?}",
        c.diagnostics
    );
    // The witness search tries the edges of narrowed ranges: only g2 in
    // (0.7, 0.71) pays 2, which beats every success.
    let c = check(PAPER, "if g2 > 0.7 and g2 < 0.71 then 2 else g1");
    assert!(codes(&c).contains(&"hackable"), "{:#?}", c.diagnostics);
}

#[test]
fn a_value_times_itself_is_a_square() {
    let src = "primitive x: [-1, 1];\nreward x * x;\n";
    assert_eq!(accepted(None, src), (0.0, 1.0));
    let src = "primitive x: [-1, 1];\nreward x - x + (x / x);\n";
    // `x / x` is still a division by an interval holding 0.
    let c = check(None, src);
    assert!(codes(&c).contains(&"div-by-zero"));
    let src = "primitive x: [0.5, 1];\nreward x - x + x / x;\n";
    assert_eq!(accepted(None, src), (1.0, 1.0));
    // Through a `let`, too.
    let src = "primitive x: [-3, 2];\nlet y = x + 1;\nreward y * y;\n";
    assert_eq!(accepted(None, src), (0.0, 9.0));
}

#[test]
fn subdivision_tightens_dependent_formulas() {
    // The example: the true minimum is about -1.0498 (near x = -0.2);
    // plain interval arithmetic says -55.4.
    let src = "primitive x: [-2, 2];\nreward sigmoid(x) * tanh(x) - exp(-x * x);\n";
    let (lo, hi) = accepted(None, src);
    assert!((-1.08..=-1.0498).contains(&lo), "lower bound {lo}");
    assert!((0.8307..=0.86).contains(&hi), "upper bound {hi}");
    // g(1 - g) <= 0.25.
    let (lo, hi) = accepted(PAPER, "g1 * (1 - g1)");
    assert!(lo <= 0.0 && (0.25..0.27).contains(&hi), "[{lo}, {hi}]");
    // A false `div-by-zero` disappears once the pieces are small enough.
    accepted(PAPER, "1 / (1 + g1 - g1)");
}

#[test]
fn empty_windows_and_clamps_to_one_value_are_dead() {
    let src = "primitive x: [-1, 1];\nprimitive y: [0, 1];\nsignal s: [0, 1];\nreward y + mean(s, frac(0.5, 0.5)) + clamp(x, 0.5, 0.5);\n";
    let c = check(None, src);
    let dead: Vec<&str> = c
        .diagnostics
        .iter()
        .filter(|d| d.code == "dead")
        .map(|d| d.message.as_str())
        .collect();
    assert_eq!(
        dead,
        [
            "signal `s` cannot change the reward",
            "`x` cannot change the reward"
        ]
    );
    let c = check(None, "primitive x: [-1, 1];\nreward clamp(x, 0.5, 0.5);\n");
    assert_eq!(codes(&c), ["constant"]);
    let c = check(HOUSE, "mean(subgoal, frac(0.3, 0.3)) + 1");
    assert_eq!(codes(&c), ["constant"]);
}
