//! S-expression dumps of syntax trees: `derlc compile --emit ast`, insta
//! snapshots, and the formatter round-trip property (which compares dumps
//! without spans, so only the tree's shape and values count).

use std::fmt::Write as _;

use super::ast::*;
use crate::format::number;

/// The tree as an S-expression, without spans.
pub fn sexpr(module: &Module) -> String {
    Dump {
        m: module,
        spans: false,
    }
    .module()
}

/// The tree as an S-expression with `@start..end` byte spans.
pub fn sexpr_with_spans(module: &Module) -> String {
    Dump {
        m: module,
        spans: true,
    }
    .module()
}

struct Dump<'a> {
    m: &'a Module,
    spans: bool,
}

impl Dump<'_> {
    fn module(&self) -> String {
        stacker::maybe_grow(1 << 20, 16 << 20, || {
            let mut s = String::new();
            for d in &self.m.docs {
                let _ = writeln!(s, "(module-doc {d:?})");
            }
            for item in &self.m.items {
                for d in &item.docs {
                    let _ = writeln!(s, "(doc {d:?})");
                }
                let at = self.at(item.span);
                match &item.kind {
                    ItemKind::Use(n) => {
                        let _ = write!(s, "(use{at} {})", n.text);
                    }
                    ItemKind::Horizon { steps, .. } => {
                        let _ = write!(s, "(horizon{at} {})", number(*steps));
                    }
                    ItemKind::Decl(d) => {
                        let kind = match d.kind {
                            DeclKind::Primitive => "primitive",
                            DeclKind::OutcomePrimitive => "outcome-primitive",
                            DeclKind::Signal => "signal",
                        };
                        let _ = write!(s, "({kind}{at} {} ", d.name.text);
                        self.expr(&mut s, d.lo);
                        s.push(' ');
                        self.expr(&mut s, d.hi);
                        s.push(')');
                    }
                    ItemKind::Let { name, value } => {
                        let _ = write!(s, "(let{at} {} ", name.text);
                        self.expr(&mut s, *value);
                        s.push(')');
                    }
                    ItemKind::Reward { value, bare } => {
                        let _ = write!(s, "({}{at} ", if *bare { "bare-reward" } else { "reward" });
                        self.expr(&mut s, *value);
                        s.push(')');
                    }
                }
                s.push('\n');
            }
            s
        })
    }

    fn at(&self, span: super::Span) -> String {
        if self.spans {
            format!("@{}..{}", span.start, span.end)
        } else {
            String::new()
        }
    }

    fn expr(&self, s: &mut String, id: ExprId) {
        let e = self.m.expr(id);
        let at = self.at(e.span);
        let list = |s: &mut String, head: &str, kids: &[ExprId]| {
            let _ = write!(s, "({head}{at}");
            for k in kids {
                s.push(' ');
                self.expr(s, *k);
            }
            s.push(')');
        };
        match &e.kind {
            ExprKind::Number(v) => {
                let _ = write!(s, "{}{at}", number(*v));
            }
            ExprKind::Name(n) => {
                let _ = write!(s, "{}{at}", n.text);
            }
            ExprKind::Neg(a) => list(s, "neg", &[*a]),
            ExprKind::Binary(op, a, b) => list(s, op.symbol(), &[*a, *b]),
            ExprKind::Call(f, args) => list(s, f.name(), args),
            ExprKind::Pow(a, k) => {
                let _ = write!(s, "(pow{at} ");
                self.expr(s, *a);
                let _ = write!(s, " {})", number(*k));
            }
            ExprKind::Reduce { op, signal, window } => {
                let w = match window {
                    Window::All => "all".to_string(),
                    Window::Early => "early".to_string(),
                    Window::Mid => "mid".to_string(),
                    Window::Late => "late".to_string(),
                    Window::Frac(a, b) => format!("(frac {} {})", number(*a), number(*b)),
                };
                let _ = write!(s, "({}{at} {} {w})", op.name(), signal.text);
            }
            ExprKind::If(c, a, b) => list(s, "if", &[*c, *a, *b]),
            ExprKind::Compare(op, a, b) => list(s, op.symbol(), &[*a, *b]),
            ExprKind::And(a, b) => list(s, "and", &[*a, *b]),
            ExprKind::Or(a, b) => list(s, "or", &[*a, *b]),
            ExprKind::Not(a) => list(s, "not", &[*a]),
        }
    }
}
