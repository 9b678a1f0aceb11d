//! The formatter: `parse(fmt(x)) == x` on generated trees, `fmt` idempotent,
//! comments kept.

use derl::format::format_module;
use derl::generate::{GenDomain, Rng, formula};
use derl::syntax::{Limits, parse, sexpr};
use proptest::prelude::*;

fn tree(text: &str) -> derl::syntax::ast::Module {
    parse(text, &Limits::default())
        .module
        .unwrap_or_else(|| panic!("does not parse: {text}"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn parse_of_format_is_identity(seed: u64, depth in 0u32..7, file in any::<bool>()) {
        let (dom, _) = GenDomain::named("household").unwrap();
        let mut rng = Rng::new(seed);
        let e = formula(&mut rng, &dom, depth);
        let text = if file {
            format!("use household;\n/// doc\nlet x = {e};\nreward x * {};\n", formula(&mut rng, &dom, depth))
        } else {
            e
        };
        let m = tree(&text);
        let formatted = format_module(&m);
        let m2 = tree(&formatted);
        prop_assert_eq!(sexpr(&m), sexpr(&m2), "text: {}\nformatted: {}", text, formatted);
        prop_assert_eq!(format_module(&m2), formatted);
    }
}

#[test]
fn associativity_is_kept() {
    for (src, want) in [
        ("a - (b - c)", "a - (b - c)\n"),
        ("(a - b) - c", "a - b - c\n"),
        ("a + (b + c)", "a + (b + c)\n"),
        ("a / (b * c)", "a / (b * c)\n"),
        ("-(a * b)", "-(a * b)\n"),
        ("- -a", "-(-a)\n"),
        ("2 * -a", "2 * -a\n"),
        (
            "1 + (if a < b then 1 else 2)",
            "1 + (if a < b then 1 else 2)\n",
        ),
        (
            "if not (a < b or c < d) and e > f then 1 else 2",
            "if not (a < b or c < d) and e > f then 1 else 2\n",
        ),
        ("  0.40*g1+.5E+1*g2  ", "0.4 * g1 + 5 * g2\n"),
    ] {
        assert_eq!(format_module(&tree(src)), want, "{src}");
    }
}

#[test]
fn comments_and_docs_survive() {
    let src = "//! module doc\nuse household;   // the domain\n\n// progress so far\n/// weights\nlet p = mean(subgoal, all); // trailing\nreward 0.5 * success\n  // inside\n  + 0.5 * p;\n// the end\n";
    let out = format_module(&tree(src));
    assert_eq!(
        out,
        "//! module doc\n\nuse household;  // the domain\n\n// progress so far\n/// weights\nlet p = mean(subgoal, all);  // trailing\n// inside\nreward 0.5 * success + 0.5 * p;\n// the end\n"
    );
    assert_eq!(format_module(&tree(&out)), out);
}
