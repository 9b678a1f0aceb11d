//! Paper compatibility: the DERL paper's formulas, written as bare expressions,
//! evaluate to exactly the double Python's `eval` gives (left-to-right IEEE-754
//! evaluation). The expected values in `corpus/paper_python.jsonl` were printed
//! by CPython (`repr` of the float, hex of its bits) with the inputs shown.

use derl::{BatchBuf, Options, SourceFile, compile};

#[test]
fn paper_formulas_match_python_bit_for_bit() {
    let data = std::fs::read_to_string("tests/corpus/paper_python.jsonl").unwrap();
    let mut checked = 0;
    for line in data.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let formula = v["formula"].as_str().unwrap();
        let inputs: Vec<f64> = v["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        let bits = u64::from_str_radix(v["bits"].as_str().unwrap(), 16).unwrap();
        let options = Options {
            domain: Some("paper_math".into()),
            ..Default::default()
        };
        let c = compile(&SourceFile::new("p.drl", formula), &options);
        assert!(!c.has_errors(), "{formula}: {:?}", c.diagnostics);
        let p = c.program.unwrap();
        let mut b = BatchBuf::with_columns(4, 0);
        b.push(&inputs, &[]);
        let mut out = [0.0];
        derl::interp::score(&p, &b.view().unwrap(), &mut out).unwrap();
        assert_eq!(
            out[0].to_bits(),
            bits,
            "{formula} at {inputs:?}: got {:?}",
            out[0]
        );
        checked += 1;
    }
    assert!(checked >= 30);
}
