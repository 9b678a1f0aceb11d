#![no_main]
//! Arbitrary bytes → lex, parse, resolve, check, format: never a panic, and a
//! formatted file parses back to the same tree.
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let options = derl::Options { domain: Some("household".into()), ..Default::default() };
    let compiled = derl::compile(&derl::SourceFile::new("fuzz.drl", text), &options);
    if let Some(module) = &compiled.module {
        let formatted = derl::format::format_module(module);
        let again = derl::syntax::parse(&formatted, &derl::Limits::default());
        let module2 = again.module.expect("formatted output parses");
        assert_eq!(derl::syntax::sexpr(module), derl::syntax::sexpr(&module2));
    }
});
