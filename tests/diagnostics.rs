//! Snapshots of the diagnostics of broken files (tests/corpus/errors): what a
//! user reads is reviewed in the snapshot, not in the code.

use derl::{Options, SourceFile, compile};

/// The options a corpus file asks for on its first line (`// domain: NAME`,
/// or `none`).
fn options_of(text: &str) -> Options {
    let domain = text
        .lines()
        .next()
        .and_then(|l| l.strip_prefix("// domain: "))
        .filter(|d| *d != "none")
        .map(str::to_string);
    Options {
        domain,
        ..Default::default()
    }
}

fn render(path: &std::path::Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let name = format!("errors/{}", path.file_name().unwrap().to_string_lossy());
    let options = options_of(&text);
    let c = compile(&SourceFile::new(name.clone(), text), &options);
    assert!(!c.diagnostics.is_empty(), "{name} should have diagnostics");
    let mut out = String::new();
    for d in &c.diagnostics {
        out += &c.render(d, false);
    }
    out
}

#[test]
fn error_corpus() {
    insta::glob!("corpus/errors/*.drl", |path| {
        insta::assert_snapshot!(render(path));
    });
}

#[test]
fn every_broken_file_is_rejected_with_a_stable_code() {
    let mut codes = std::collections::BTreeSet::new();
    for entry in std::fs::read_dir("tests/corpus/errors").unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        let c = compile(&SourceFile::new("x.drl", text), &Options::default());
        for d in &c.diagnostics {
            assert!(
                d.code
                    .chars()
                    .all(|ch| ch.is_ascii_lowercase() || ch == '-'),
                "{}: code {:?} is not kebab-case",
                path.display(),
                d.code
            );
            codes.insert(d.code);
        }
    }
    for required in [
        "syntax",
        "unknown-name",
        "unused-let",
        "signal-outside-reduction",
        "unknown-domain",
    ] {
        assert!(
            codes.contains(required),
            "no corpus file shows `{required}`"
        );
    }
    assert!(
        codes.len() >= 15,
        "only {} distinct codes: {codes:?}",
        codes.len()
    );
}

/// The corpus file `path` in the line-ending and trailing-blank variants a
/// user's editor may produce, each with the options its first line asks for.
fn variants(path: &std::path::Path) -> Vec<(String, String, Options)> {
    let text = std::fs::read_to_string(path).unwrap();
    let options = options_of(&text);
    let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
    let trimmed = text.trim_end();
    [
        ("lf", text.clone()),
        ("crlf", text.replace('\n', "\r\n")),
        ("cr", text.replace('\n', "\r")),
        ("blank-lines", format!("{trimmed}\n\n\n")),
        ("crlf-blank-lines", format!("{trimmed}\r\n\r\n \t\r\n")),
        ("no-final-newline", trimmed.to_string()),
    ]
    .into_iter()
    .map(|(v, t)| (format!("{stem}.{v}.drl"), t, options.clone()))
    .collect()
}

/// Every `NAME:LINE:COL` header of a rendered report, in order.
fn headers(rendered: &str) -> Vec<(String, usize, usize)> {
    rendered
        .lines()
        .filter_map(|l| {
            let inner = l.split_once("─[ ")?.1.strip_suffix(" ]")?;
            let mut parts = inner.rsplitn(3, ':');
            let col = parts.next()?.parse().ok()?;
            let line = parts.next()?.parse().ok()?;
            Some((parts.next()?.to_string(), line, col))
        })
        .collect()
}

/// The source lines a rendered report shows (`  3 │ text`).
fn shown_lines(rendered: &str) -> Vec<usize> {
    rendered
        .lines()
        .filter_map(|l| l.split_once(" │ ")?.0.trim().parse().ok())
        .collect()
}

#[test]
fn human_report_and_json_agree_on_every_position() {
    let mut checked = 0;
    for entry in std::fs::read_dir("tests/corpus/errors").unwrap() {
        for (name, text, options) in variants(&entry.unwrap().path()) {
            let c = compile(&SourceFile::new(name.clone(), text.clone()), &options);
            for d in &c.diagnostics {
                let rendered = c.render(d, false);
                let json = c.json(d);
                let h = headers(&rendered);
                let file = json.file.clone().unwrap();
                assert_eq!(
                    h.first(),
                    Some(&(file.clone(), json.line, json.column)),
                    "{name}: the report's header and the JSON disagree\n{rendered}"
                );
                // One section per file: a second header of the same file
                // would carry the first one's position over other lines.
                assert_eq!(
                    h.iter().filter(|(f, ..)| *f == file).count(),
                    1,
                    "{name}: two sections for one file\n{rendered}"
                );
                assert!(
                    shown_lines(&rendered).contains(&json.line),
                    "{name}: line {} is not shown\n{rendered}",
                    json.line
                );
                // Nothing points below the last line that has text on it.
                let last = derl::syntax::LineIndex::new(&text)
                    .line_col(&text, text.trim_end().len())
                    .0;
                assert!(
                    json.line <= last,
                    "{name}: {json:?}, last text on line {last}"
                );
                checked += 1;
            }
        }
    }
    assert!(checked >= 150, "only {checked} diagnostics compared");
}

#[test]
fn an_error_at_the_end_of_the_file_points_after_its_last_text() {
    // `reward success +` ends on line 2; its `+` is column 16.
    let body = "use household;\nreward success +";
    for text in [
        format!("{body}\n"),
        format!("{body}\r\n"),
        format!("{body}\n\n\n"),
        format!("{body}\r\n\r\n  \r\n"),
        format!("{body}\r"),
        body.to_string(),
    ] {
        let c = compile(
            &SourceFile::new("eof.drl", text.clone()),
            &Options::default(),
        );
        let d = &c.diagnostics[0];
        let json = c.json(d);
        // Column 17, right after the `+`; for a file with nothing after the
        // `+`, the `+` itself (the last character, as rustc does).
        let column = if text == body { 16 } else { 17 };
        assert_eq!((json.line, json.column), (2, column), "{text:?}: {json:?}");
        assert_eq!(json.end_line, 2, "{text:?}: {json:?}");
        let rendered = c.render(d, false);
        assert_eq!(
            headers(&rendered)[0],
            ("eof.drl".to_string(), 2, column),
            "{rendered}"
        );
    }
    // CR-only line endings count as line breaks in both forms too.
    let text = "use household;\rlet a = success;\rreward a + nosuch;\r";
    let c = compile(&SourceFile::new("cr.drl", text), &Options::default());
    let json = c.json(&c.diagnostics[0]);
    assert_eq!((json.line, json.column), (3, 12), "{json:?}");
    assert_eq!(headers(&c.render(&c.diagnostics[0], false))[0].1, 3);
}
