//! The canonical formatter (`derlc fmt`).
//!
//! One item per line, single spaces around binary operators, the fewest
//! parentheses that keep the tree the same (a right operand of equal precedence
//! keeps its parentheses: f64 `+` is not associative), numbers in their shortest
//! round-trip form. Formatting never changes the syntax tree, and formatting a
//! formatted file changes nothing. Plain `//` comments are kept: a comment inside
//! an item moves to the line before that item.

use std::fmt::Write as _;

use crate::syntax::ast::*;

/// Formats a parsed module.
pub fn format_module(module: &Module) -> String {
    stacker::maybe_grow(1 << 20, 16 << 20, || Formatter { m: module }.module())
}

/// Formats one expression of `module`.
pub fn format_expr(module: &Module, id: ExprId) -> String {
    let mut s = String::new();
    stacker::maybe_grow(1 << 20, 16 << 20, || {
        Formatter { m: module }.expr(&mut s, id, 0)
    });
    s
}

/// A number in the shortest text that parses back to the same f64.
pub fn number(v: f64) -> String {
    let s = format!("{v:?}");
    match s.strip_suffix(".0") {
        Some(int) => int.to_string(),
        None => s,
    }
}

struct Formatter<'a> {
    m: &'a Module,
}

impl Formatter<'_> {
    fn module(&self) -> String {
        let mut out = String::new();
        for d in &self.m.docs {
            push_doc(&mut out, "//!", d);
        }
        if !self.m.docs.is_empty() && !self.m.items.is_empty() {
            out.push('\n');
        }
        let mut comments = self.m.comments.iter().peekable();
        for (i, item) in self.m.items.iter().enumerate() {
            let next_start = self.m.items.get(i + 1).map_or(u32::MAX, |n| n.span.start);
            if item.blank_before && i > 0 {
                out.push('\n');
            }
            // Comments before the item's end move before the item...
            while let Some(c) = comments.next_if(|c| c.span.start < item.span.end) {
                out.push_str(&c.text);
                out.push('\n');
            }
            for d in &item.docs {
                push_doc(&mut out, "///", d);
            }
            self.item(&mut out, item);
            // ...a comment on the item's last line stays there.
            if let Some(c) = comments.next_if(|c| c.trailing && c.span.start < next_start) {
                out.push_str("  ");
                out.push_str(&c.text);
            }
            out.push('\n');
        }
        for c in comments {
            out.push_str(&c.text);
            out.push('\n');
        }
        out
    }

    fn item(&self, out: &mut String, item: &Item) {
        match &item.kind {
            ItemKind::Use(n) => {
                let _ = write!(out, "use {};", n.text);
            }
            ItemKind::Horizon { steps, .. } => {
                let _ = write!(out, "horizon {};", number(*steps));
            }
            ItemKind::Decl(d) => {
                let kind = match d.kind {
                    DeclKind::Primitive => "primitive",
                    DeclKind::OutcomePrimitive => "outcome primitive",
                    DeclKind::Signal => "signal",
                };
                let _ = write!(out, "{kind} {}: [", d.name.text);
                self.expr(out, d.lo, 0);
                out.push_str(", ");
                self.expr(out, d.hi, 0);
                out.push_str("];");
            }
            ItemKind::Let { name, value } => {
                let _ = write!(out, "let {} = ", name.text);
                self.expr(out, *value, 0);
                out.push(';');
            }
            ItemKind::Reward { value, bare } => {
                if *bare {
                    self.expr(out, *value, 0);
                } else {
                    out.push_str("reward ");
                    self.expr(out, *value, 0);
                    out.push(';');
                }
            }
        }
    }

    /// Writes expression `id` in a context that needs precedence `ctx`:
    /// 0 any, 1 sum, 2 product, 3 unary, 4 atom. Conditions use 1 or, 2 and,
    /// 3 not, 4 comparison or parenthesised.
    fn expr(&self, out: &mut String, id: ExprId, ctx: u8) {
        let e = self.m.expr(id);
        let prec = precedence(&e.kind);
        let paren = prec < ctx;
        if paren {
            out.push('(');
        }
        match &e.kind {
            ExprKind::Number(v) => out.push_str(&number(*v)),
            ExprKind::Name(n) => out.push_str(&n.text),
            ExprKind::Neg(a) => {
                out.push('-');
                // `--x` would read as a typo; `-(-x)` is the same tree.
                let inner = if matches!(self.m.expr(*a).kind, ExprKind::Neg(_)) {
                    4
                } else {
                    3
                };
                self.expr(out, *a, inner);
            }
            ExprKind::Binary(op, a, b) => {
                self.expr(out, *a, prec);
                let _ = write!(out, " {} ", op.symbol());
                self.expr(out, *b, prec + 1);
            }
            ExprKind::Call(f, args) => {
                out.push_str(f.name());
                out.push('(');
                for (i, a) in args.iter().enumerate() {
                    if i > 0 {
                        out.push_str(", ");
                    }
                    self.expr(out, *a, 0);
                }
                out.push(')');
            }
            ExprKind::Pow(a, k) => {
                out.push_str("pow(");
                self.expr(out, *a, 0);
                out.push_str(", ");
                out.push_str(&number(*k));
                out.push(')');
            }
            ExprKind::Reduce { op, signal, window } => {
                let _ = write!(out, "{}({}, ", op.name(), signal.text);
                match window {
                    Window::All => out.push_str("all"),
                    Window::Early => out.push_str("early"),
                    Window::Mid => out.push_str("mid"),
                    Window::Late => out.push_str("late"),
                    Window::Frac(a, b) => {
                        let _ = write!(out, "frac({}, {})", number(*a), number(*b));
                    }
                }
                out.push(')');
            }
            ExprKind::If(c, a, b) => {
                out.push_str("if ");
                self.expr(out, *c, 0);
                out.push_str(" then ");
                self.expr(out, *a, 0);
                out.push_str(" else ");
                self.expr(out, *b, 0);
            }
            ExprKind::Compare(op, a, b) => {
                self.expr(out, *a, 1);
                let _ = write!(out, " {} ", op.symbol());
                self.expr(out, *b, 1);
            }
            ExprKind::Or(a, b) => {
                self.expr(out, *a, 1);
                out.push_str(" or ");
                self.expr(out, *b, 2);
            }
            ExprKind::And(a, b) => {
                self.expr(out, *a, 2);
                out.push_str(" and ");
                self.expr(out, *b, 3);
            }
            ExprKind::Not(a) => {
                out.push_str("not ");
                self.expr(out, *a, 3);
            }
        }
        if paren {
            out.push(')');
        }
    }
}

fn precedence(k: &ExprKind) -> u8 {
    match k {
        ExprKind::If(..) => 0,
        ExprKind::Binary(BinOp::Add | BinOp::Sub, ..) => 1,
        ExprKind::Binary(BinOp::Mul | BinOp::Div, ..) => 2,
        ExprKind::Neg(_) => 3,
        ExprKind::Or(..) => 1,
        ExprKind::And(..) => 2,
        ExprKind::Not(_) => 3,
        _ => 4,
    }
}

fn push_doc(out: &mut String, marker: &str, text: &str) {
    out.push_str(marker);
    if !text.is_empty() {
        out.push(' ');
        out.push_str(text);
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_are_shortest_round_trip() {
        for v in [0.4, 1.0, 1e-6, 2500.0, 1e300, 5e-324, 0.1 + 0.2] {
            let s = number(v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        assert_eq!(number(1.0), "1");
        assert_eq!(number(1e-6), "1e-6");
    }
}
