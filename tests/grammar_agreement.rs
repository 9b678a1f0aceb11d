//! The logos lexer and the pest grammar agree on every token kind: a string that
//! logos lexes as exactly one token of kind K is matched completely by K's grammar
//! rule and by no other token rule, and vice versa. The grammar is read with
//! pest_meta/pest_vm at test time, so this checks the file itself.

use derl::syntax::token::{TokenKind, lex};
use pest_meta::parser::{self, Rule as MetaRule};
use proptest::prelude::*;

fn vm() -> pest_vm::Vm {
    let grammar = include_str!("../grammar/reward.pest");
    let pairs = parser::parse(MetaRule::grammar_rules, grammar).expect("grammar parses");
    let ast = parser::consume_rules(pairs).expect("grammar is valid");
    pest_vm::Vm::new(pest_meta::optimizer::optimize(ast))
}

/// True when `rule` matches all of `text`.
fn full_match(vm: &pest_vm::Vm, rule: &str, text: &str) -> bool {
    match vm.parse(rule, text) {
        Ok(mut pairs) => pairs
            .next()
            .is_some_and(|p| p.as_span().end() == text.len()),
        Err(_) => false,
    }
}

fn samples(kind: TokenKind) -> Vec<String> {
    match kind {
        TokenKind::Ident => [
            "x", "g1", "_a", "success", "explore", "minimum", "if_", "Sum", "late2",
        ]
        .map(String::from)
        .to_vec(),
        TokenKind::Number => ["0", "0.4", ".5", "1e-6", "2.5E+3", "3.", "10", "1.e5"]
            .map(String::from)
            .to_vec(),
        TokenKind::DocComment => vec!["/// doc".into(), "///".into()],
        TokenKind::ModuleDoc => vec!["//! m".into(), "//!".into()],
        k => vec![k.fixed_text().unwrap().to_string()],
    }
}

#[test]
fn every_token_kind_has_a_rule_and_agrees() {
    let vm = vm();
    for kind in TokenKind::ALL {
        for s in samples(kind) {
            let toks = lex(&s).unwrap();
            assert_eq!(toks.len(), 1, "{s:?} lexes as {toks:?}");
            assert_eq!(toks[0].kind, kind, "{s:?}");
            assert!(
                full_match(&vm, kind.rule_name(), &s),
                "rule {} rejects {s:?}",
                kind.rule_name()
            );
            for other in TokenKind::ALL {
                if other != kind {
                    assert!(
                        !full_match(&vm, other.rule_name(), &s),
                        "{s:?} is {kind:?} for logos but matches rule {}",
                        other.rule_name()
                    );
                }
            }
        }
    }
}

#[test]
fn random_strings_agree() {
    let vm = vm();
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig::with_cases(5000));
    runner
        .run(&"[a-z_0-9.eE+\\-*/<>=!(),;:\\[\\]]{1,6}", |s| {
            let pest_kinds: Vec<TokenKind> = TokenKind::ALL
                .into_iter()
                .filter(|k| full_match(&vm, k.rule_name(), &s))
                .collect();
            let logos_kind = match lex(&s) {
                Ok(t) if t.len() == 1 && t[0].span.end as usize == s.len() => Some(t[0].kind),
                _ => None,
            };
            match logos_kind {
                Some(k) => prop_assert_eq!(pest_kinds, vec![k], "{:?}", s),
                None => prop_assert!(
                    pest_kinds.is_empty(),
                    "{:?}: pest {:?}, logos none",
                    s,
                    pest_kinds
                ),
            }
            Ok(())
        })
        .unwrap();
}
