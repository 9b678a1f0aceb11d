//! Diagnostics: errors and warnings with stable codes, spans, labels and help,
//! rendered by ariadne for people and as JSON lines for tools.

use ariadne::{Color, Config, IndexType, Label as AriadneLabel, Report, ReportKind, Source};
use serde::Serialize;

use crate::syntax::{LineIndex, Span};

/// How bad a diagnostic is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Informational; never changes the exit code.
    Note,
    /// A lint; the file is still accepted (unless denied).
    Warning,
    /// The file is rejected.
    Error,
}

/// A secondary span with its own message.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What to say there.
    pub message: String,
}

/// One error or warning about one source file.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// Stable kebab-case code, e.g. `unknown-name` (see `derlc explain`).
    pub code: &'static str,
    /// One line saying what is wrong.
    pub message: String,
    /// The primary span, where the caret goes.
    pub span: Span,
    /// What to say at the primary span (defaults to nothing).
    pub label: Option<String>,
    /// Other spans that explain the problem.
    pub secondary: Vec<Label>,
    /// How to fix it, when a fix is known.
    pub help: Option<String>,
    /// Extra facts (e.g. witness values).
    pub notes: Vec<String>,
    /// The file the spans refer to: an index into the compile's file list
    /// (0 = the file being compiled, others = domain files it uses).
    pub file: usize,
}

impl Diagnostic {
    /// A new error at `span`.
    pub fn error(code: &'static str, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(Severity::Error, code, span, message)
    }

    /// A new warning at `span`.
    pub fn warning(code: &'static str, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(Severity::Warning, code, span, message)
    }

    fn new(severity: Severity, code: &'static str, span: Span, message: impl Into<String>) -> Self {
        Diagnostic {
            severity,
            code,
            message: message.into(),
            span,
            label: None,
            secondary: Vec::new(),
            help: None,
            notes: Vec::new(),
            file: 0,
        }
    }

    /// Sets the message at the primary span.
    pub fn with_label(mut self, label: impl Into<String>) -> Self {
        self.label = Some(label.into());
        self
    }

    /// Adds a secondary label.
    pub fn with_secondary(mut self, span: Span, message: impl Into<String>) -> Self {
        self.secondary.push(Label {
            span,
            message: message.into(),
        });
        self
    }

    /// Sets the help line.
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }

    /// Adds a note.
    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }

    /// Says the spans refer to file `file` of the compile's file list.
    pub fn in_file(mut self, file: usize) -> Self {
        self.file = file;
        self
    }

    /// True for errors.
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }

    /// Renders the diagnostic as a rustc-style report over `text`.
    pub fn render(&self, file_name: &str, text: &str, color: bool) -> String {
        let kind = match self.severity {
            Severity::Error => ReportKind::Error,
            Severity::Warning => ReportKind::Warning,
            Severity::Note => ReportKind::Advice,
        };
        let span = clamp_span(self.span, text);
        let id = file_name.to_string();
        let primary_color = match self.severity {
            Severity::Error => Color::Red,
            _ => Color::Yellow,
        };
        // ariadne draws no caret for a label without a message.
        let label = AriadneLabel::new((id.clone(), span.range()))
            .with_color(primary_color)
            .with_message(self.label.as_deref().unwrap_or("here"));
        let mut report = Report::build(kind, (id.clone(), span.range()))
            .with_config(
                Config::default()
                    .with_color(color)
                    .with_index_type(IndexType::Byte),
            )
            .with_code(self.code)
            .with_message(&self.message)
            .with_label(label);
        for l in &self.secondary {
            report = report.with_label(
                AriadneLabel::new((id.clone(), clamp_span(l.span, text).range()))
                    .with_message(&l.message)
                    .with_color(Color::Blue),
            );
        }
        for n in &self.notes {
            report = report.with_note(n);
        }
        if let Some(h) = &self.help {
            report = report.with_help(h);
        }
        let mut out = Vec::new();
        let cache = (id, Source::from(text));
        if report.finish().write(cache, &mut out).is_err() {
            // Rendering into memory cannot fail short of a bug; fall back to one line.
            return format!("{}: [{}] {}\n", file_name, self.code, self.message);
        }
        String::from_utf8_lossy(&out).into_owned()
    }

    /// The JSON form used by `derlc check --format json`.
    pub fn to_json(&self, text: &str, index: &LineIndex) -> JsonDiagnostic {
        let span = clamp_span(self.span, text);
        let (line, column) = index.line_col(text, span.start as usize);
        let (end_line, end_column) = index.line_col(text, span.end as usize);
        JsonDiagnostic {
            severity: self.severity,
            code: self.code,
            message: self.message.clone(),
            line,
            column,
            end_line,
            end_column,
            help: self.help.clone(),
            notes: self.notes.clone(),
        }
    }
}

/// Keeps a span inside the text and on character boundaries, so a bad span can
/// never panic the renderer.
fn clamp_span(span: Span, text: &str) -> Span {
    let fix = |mut i: usize| {
        i = i.min(text.len());
        while !text.is_char_boundary(i) {
            i -= 1;
        }
        i
    };
    let start = fix(span.start as usize);
    let end = fix(span.end as usize).max(start);
    Span::new(start, end)
}

/// A diagnostic as one JSON object (1-based lines and columns).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JsonDiagnostic {
    /// `"error"` or `"warning"`.
    pub severity: Severity,
    /// Stable code.
    pub code: &'static str,
    /// What is wrong.
    pub message: String,
    /// Line of the span's start.
    pub line: usize,
    /// Column of the span's start.
    pub column: usize,
    /// Line of the span's end.
    pub end_line: usize,
    /// Column of the span's end.
    pub end_column: usize,
    /// How to fix it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub help: Option<String>,
    /// Extra facts.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}
