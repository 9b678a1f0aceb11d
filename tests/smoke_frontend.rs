use derl::{BatchBuf, Options, SourceFile, compile};

#[test]
fn paper_formula_compiles_and_evaluates_like_python() {
    let opts = Options {
        domain: Some("paper_math".into()),
        ..Default::default()
    };
    let c = compile(
        &SourceFile::new("a.drl", "(g1 * 0.5 + g2 * 0.3) / (g3 + g4)"),
        &opts,
    );
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    let p = c.program.unwrap();
    let mut b = BatchBuf::with_columns(4, 0);
    b.push(&[1.0, 0.5, 0.25, 0.125], &[]);
    let mut out = [0.0];
    derl::interp::score(&p, &b.view().unwrap(), &mut out).unwrap();
    assert_eq!(out[0], (1.0 * 0.5 + 0.5 * 0.3) / (0.25 + 0.125));
}

#[test]
fn household_reward_file() {
    let src = "use household;\n/// progress\nlet progress = 0.2 * mean(subgoal, early) + 0.3 * mean(subgoal, mid) + 0.5 * mean(subgoal, late);\nreward if success > 0.5 and not (steps_used > 0.9) then 1 else 0.3 * progress;\n";
    let c = compile(&SourceFile::new("h.drl", src), &Options::default());
    assert!(!c.has_errors(), "{:?}", c.diagnostics);
    let m = c.module.unwrap();
    let f = derl::format::format_module(&m);
    println!("{f}");
    let c2 = compile(&SourceFile::new("h.drl", f.clone()), &Options::default());
    assert_eq!(derl::format::format_module(&c2.module.unwrap()), f);
}

#[test]
fn errors() {
    for src in [
        "use household; reward sucess;",
        "use household; reward subgoal;",
        "reward (1 + ;",
        "use household; reward mean(success, all);",
        "use nope; reward 1;",
    ] {
        let c = compile(&SourceFile::new("e.drl", src), &Options::default());
        for d in &c.diagnostics {
            println!("{}", d.render("e.drl", src, false));
        }
        assert!(c.has_errors());
    }
}
