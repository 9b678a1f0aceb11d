#![no_main]
//! Arbitrary bytes → lex, parse, resolve, check, format: never a panic; a
//! formatted file parses back to the same tree; and a program the checker
//! accepts gives finite rewards inside its proven range on in-range inputs.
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
    if let (Some(program), Some((lo, hi))) = (&compiled.program, compiled.range()) {
        let mut rng = derl::generate::Rng::from_bytes(data);
        let batch = derl::generate::batch(&mut rng, program, 16, 50);
        let mut out = vec![0.0; batch.len()];
        derl::interp::score(program, &batch.view().unwrap(), &mut out).unwrap();
        for r in out {
            assert!(r.is_finite() && lo <= r && r <= hi, "{r} outside [{lo}, {hi}] for {text:?}");
        }
    }
});
