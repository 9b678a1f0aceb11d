//! The parser: limits pre-pass (logos), pest parse (`grammar/reward.pest`), and
//! the builder from pest pairs to the arena [`Module`].
//!
//! Parsing never panics and never recurses without bound: the pre-pass rejects
//! oversize files, too many tokens and deep nesting before pest runs, pest runs on
//! a stack that is known to be large enough, and the builder folds operator
//! chains iteratively while it tracks each node's depth.

use pest::Parser as _;
use pest::iterators::Pair;

use super::Span;
use super::ast::*;
use super::token::{self, TokenKind};
use crate::diag::Diagnostic;

#[derive(pest_derive::Parser)]
#[grammar = "../grammar/reward.pest"]
struct RewardParser;

/// Resource limits for untrusted sources. Each exceeded limit is a `limit` error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest source, in bytes.
    pub max_bytes: usize,
    /// Most tokens in one file.
    pub max_tokens: usize,
    /// Deepest nesting of parentheses, brackets, `if`s and prefix operators.
    pub max_nesting: usize,
    /// Deepest expression tree (operator chains count one level per operator).
    pub max_expr_depth: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_bytes: 1 << 20,
            max_tokens: 100_000,
            max_nesting: 128,
            max_expr_depth: 1_000,
        }
    }
}

/// The syntax tree (when the text parsed) and the diagnostics.
#[derive(Debug, Clone, Default)]
pub struct ParseOutput {
    /// The tree; `None` when a syntax or limit error stopped the parse.
    pub module: Option<Module>,
    /// Errors (at most one: parsing stops at the first) and warnings.
    pub diagnostics: Vec<Diagnostic>,
}

/// Parses one source text.
pub fn parse(text: &str, limits: &Limits) -> ParseOutput {
    match parse_module(text, limits) {
        Ok(module) => ParseOutput {
            module: Some(module),
            diagnostics: Vec::new(),
        },
        Err(d) => ParseOutput {
            module: None,
            diagnostics: vec![*d],
        },
    }
}

type PResult<T> = Result<T, Box<Diagnostic>>;

fn parse_module(text: &str, limits: &Limits) -> PResult<Module> {
    prepass(text, limits)?;
    // pest recurses once per grammar rule per nesting level; the pre-pass bounds
    // the nesting, and this guarantees the stack it needs on any thread.
    let pairs = stacker::maybe_grow(4 << 20, 16 << 20, || RewardParser::parse(Rule::file, text))
        .map_err(|e| Box::new(syntax_error(text, e)))?;
    let mut b = Builder {
        text,
        module: Module::default(),
        depth: Vec::new(),
        limits,
        last_item_end: 0,
    };
    let file = pairs
        .into_iter()
        .next()
        .expect("pest returns the file rule");
    stacker::maybe_grow(4 << 20, 16 << 20, || b.file(file))?;
    b.module.comments = comments(text);
    Ok(b.module)
}

/// Cheap checks before pest: size, lexical errors, token count and nesting.
fn prepass(text: &str, limits: &Limits) -> PResult<()> {
    if text.len() > limits.max_bytes {
        return Err(Box::new(
            Diagnostic::error(
                "limit",
                Span::new(0, 0),
                format!(
                    "file is {} bytes; the limit is {} bytes",
                    text.len(),
                    limits.max_bytes
                ),
            )
            .with_help(
                "a reward formula is a few lines; split generated input into separate files",
            ),
        ));
    }
    let mut count = 0usize;
    let mut open: Vec<Span> = Vec::new();
    let mut ifs = 0usize;
    let mut prefix_run = 0usize;
    let mut prev: Option<TokenKind> = None;
    for tok in token::tokens(text) {
        let tok = tok.map_err(|e| Box::new(lex_error(text, e.span)))?;
        count += 1;
        if count > limits.max_tokens {
            return Err(Box::new(
                Diagnostic::error(
                    "limit",
                    tok.span,
                    format!("file has more than {} tokens", limits.max_tokens),
                )
                .with_help("split the formula into smaller files or `let` bindings"),
            ));
        }
        use TokenKind::*;
        match tok.kind {
            LParen | LBracket => open.push(tok.span),
            RParen | RBracket => {
                open.pop();
            }
            If => ifs += 1,
            Semi => ifs = 0,
            _ => {}
        }
        let is_prefix =
            matches!(tok.kind, Not) || (tok.kind == Minus && !prev.is_some_and(ends_operand));
        prefix_run = if is_prefix { prefix_run + 1 } else { 0 };
        if open.len() + ifs + prefix_run > limits.max_nesting {
            return Err(Box::new(
                Diagnostic::error(
                    "limit",
                    tok.span,
                    format!("expression nests deeper than {} levels", limits.max_nesting),
                )
                .with_label("too deep here")
                .with_help("name inner parts with `let` bindings to flatten the formula"),
            ));
        }
        prev = Some(tok.kind);
    }
    Ok(())
}

/// True when a token can end an operand (so a following `-` is binary).
fn ends_operand(k: TokenKind) -> bool {
    use TokenKind::*;
    matches!(
        k,
        Ident | Number | RParen | RBracket | All | Early | Mid | Late
    )
}

fn lex_error(text: &str, span: Span) -> Diagnostic {
    let bad = &text[span.range()];
    let ch = bad.chars().next().unwrap_or(' ');
    let mut d = Diagnostic::error(
        "syntax",
        span,
        format!("unexpected character `{}`", ch.escape_debug()),
    )
    .with_label("not part of the reward language");
    d.help = match bad {
        s if s.starts_with("&&") || s.starts_with('&') => {
            Some("write `and` for a conjunction".into())
        }
        s if s.starts_with("||") || s.starts_with('|') => {
            Some("write `or` for a disjunction".into())
        }
        s if s.starts_with('!') => Some("write `not` for a negation".into()),
        s if s.starts_with('^') => Some("write `pow(x, k)` for a power".into()),
        s if s.starts_with('#') => Some("comments start with `//`".into()),
        s if s.starts_with('%') => Some("there is no `%` operator".into()),
        s if s.starts_with('"') || s.starts_with('\'') => {
            Some("the language has no strings; names are written bare".into())
        }
        _ => None,
    };
    d
}

/// Turns pest's error into a rustc-style diagnostic: "expected X, found Y".
fn syntax_error(text: &str, e: pest::error::Error<Rule>) -> Diagnostic {
    use pest::error::{ErrorVariant, InputLocation};
    let pos = match e.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    };
    let pos = pos.min(text.len());
    let found = token::tokens(&text[pos..]).next();
    let (found_text, found_span, found_kind) = match found {
        Some(Ok(t)) => {
            let span = Span::new(pos + t.span.start as usize, pos + t.span.end as usize);
            let desc = match t.kind {
                TokenKind::Ident => format!("name `{}`", &text[span.range()]),
                TokenKind::Number => format!("number `{}`", &text[span.range()]),
                k => k.describe(),
            };
            (desc, span, Some(t.kind))
        }
        _ => ("end of file".to_string(), Span::new(pos, pos), None),
    };
    let expected = match &e.variant {
        ErrorVariant::ParsingError { positives, .. } => describe_expected(positives),
        ErrorVariant::CustomError { message } => vec![message.clone()],
    };
    let message = match expected.as_slice() {
        [] => format!("unexpected {found_text}"),
        [one] => format!("expected {one}, found {found_text}"),
        more => {
            let (last, rest) = more.split_last().expect("non-empty");
            format!(
                "expected one of {} or {last}, found {found_text}",
                rest.join(", ")
            )
        }
    };
    let mut d =
        Diagnostic::error("syntax", found_span, message).with_label(if found_kind.is_some() {
            "unexpected here"
        } else {
            "the file ends here"
        });
    let expects = |s: &str| expected.iter().any(|x| x == s);
    if let Some(open) = unclosed_paren(text, pos)
        && expects("`)`")
    {
        d = d.with_secondary(open, "this `(` is not closed");
    }
    d.help = match found_kind {
        Some(TokenKind::DocComment) => {
            Some("`///` documents a declaration; write `//` for a plain comment".into())
        }
        Some(k) if k.is_keyword() && expects("a name") => Some(format!(
            "`{}` is a reserved word; pick another name, e.g. `{}_`",
            k.fixed_text().unwrap_or(""),
            k.fixed_text().unwrap_or("")
        )),
        Some(TokenKind::Star) if text[..pos].trim_end().ends_with('*') => {
            Some("there is no `**` operator; write `pow(x, k)`".into())
        }
        Some(TokenKind::Assign) if expects("`==`") || expects("a comparison operator") => {
            Some("compare with `==`".into())
        }
        Some(
            TokenKind::All | TokenKind::Early | TokenKind::Mid | TokenKind::Late | TokenKind::Frac,
        ) => Some(
            "a window is the second argument of a reduction, e.g. `mean(subgoal, early)`".into(),
        ),
        _ if expects("`;`") => Some("end each item with `;`".into()),
        _ if expects("`)`") => Some("close every `(` with `)`".into()),
        _ => None,
    };
    d
}

/// The innermost `(` still open at byte `pos`.
fn unclosed_paren(text: &str, pos: usize) -> Option<Span> {
    let mut open = Vec::new();
    for t in token::tokens(text).map_while(Result::ok) {
        if t.span.start as usize >= pos {
            break;
        }
        match t.kind {
            TokenKind::LParen => open.push(t.span),
            TokenKind::RParen => {
                open.pop();
            }
            _ => {}
        }
    }
    open.pop()
}

/// What a pest rule means to a user, for "expected ..." lists.
fn describe_expected(rules: &[Rule]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut push = |s: String| {
        if !out.contains(&s) {
            out.push(s);
        }
    };
    let mut rules = rules.to_vec();
    rules.sort_by_key(|r| expected_order(*r));
    for r in rules {
        let name = format!("{r:?}");
        let desc = match r {
            Rule::doc_comment | Rule::module_doc => continue,
            Rule::EOI => "end of file".to_string(),
            Rule::bare_reward | Rule::sum | Rule::product | Rule::unary | Rule::if_expr => {
                "an expression".to_string()
            }
            Rule::reduction | Rule::call => "an expression".to_string(),
            Rule::cond | Rule::conj | Rule::negation | Rule::comparison => {
                "a condition".to_string()
            }
            Rule::decl | Rule::decl_kind => "a declaration".to_string(),
            Rule::use_item => "`use`".to_string(),
            Rule::horizon_item => "`horizon`".to_string(),
            Rule::let_item => "`let`".to_string(),
            Rule::reward_item => "`reward`".to_string(),
            Rule::range => "a range `[lo, hi]`".to_string(),
            Rule::window => "a window (`all`, `early`, `mid`, `late` or `frac(a, b)`)".to_string(),
            Rule::exponent => "a literal exponent".to_string(),
            Rule::le | Rule::lt | Rule::ge | Rule::gt | Rule::eq | Rule::ne => {
                "a comparison operator".to_string()
            }
            _ => match TokenKind::from_rule_name(&name) {
                Some(k) => k.describe(),
                None => name,
            },
        };
        push(desc);
    }
    // `if` starts an expression; saying both is noise.
    if out.iter().any(|d| d == "an expression") {
        out.retain(|d| d != "`if`");
    }
    out
}

/// A stable order for "expected" lists: punctuation first, then words.
fn expected_order(r: Rule) -> (u8, usize, String) {
    let name = format!("{r:?}");
    let kind = TokenKind::from_rule_name(&name);
    let class = match kind {
        Some(k) if k.fixed_text().is_some() && !k.is_keyword() => 0,
        Some(_) => 1,
        None if r == Rule::EOI => 3,
        None => 2,
    };
    // Within a class, the lexer's declaration order (`+ - * /`, ...).
    let pos = kind
        .and_then(|k| TokenKind::ALL.iter().position(|x| *x == k))
        .unwrap_or(0);
    (class, pos, name)
}

/// Plain `//` comments (not `///` or `//!`), for the formatter.
fn comments(text: &str) -> Vec<Comment> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        if let Some(i) = line.find("//") {
            let rest = &line[i..];
            let is_doc =
                (rest.starts_with("///") && !rest.starts_with("////")) || rest.starts_with("//!");
            if !is_doc {
                let body = rest.trim_end_matches(['\n', '\r']);
                out.push(Comment {
                    span: Span::new(offset + i, offset + i + body.len()),
                    text: body.to_string(),
                    trailing: !line[..i].trim().is_empty(),
                });
            }
        }
        offset += line.len();
    }
    out
}

struct Builder<'t, 'l> {
    text: &'t str,
    module: Module,
    /// Depth of each arena node (1 for leaves).
    depth: Vec<u32>,
    limits: &'l Limits,
    last_item_end: usize,
}

fn span_of(p: &Pair<'_, Rule>) -> Span {
    let s = p.as_span();
    Span::new(s.start(), s.end())
}

impl Builder<'_, '_> {
    fn push(&mut self, kind: ExprKind, span: Span) -> PResult<ExprId> {
        let child_depth = match &kind {
            ExprKind::Number(_) | ExprKind::Name(_) | ExprKind::Reduce { .. } => 0,
            ExprKind::Neg(a) | ExprKind::Pow(a, _) | ExprKind::Not(a) => self.depth_of(*a),
            ExprKind::Binary(_, a, b)
            | ExprKind::Compare(_, a, b)
            | ExprKind::And(a, b)
            | ExprKind::Or(a, b) => self.depth_of(*a).max(self.depth_of(*b)),
            ExprKind::Call(_, args) => args.iter().map(|a| self.depth_of(*a)).max().unwrap_or(0),
            ExprKind::If(c, a, b) => self
                .depth_of(*c)
                .max(self.depth_of(*a))
                .max(self.depth_of(*b)),
        };
        let depth = child_depth + 1;
        if depth as usize > self.limits.max_expr_depth {
            return Err(Box::new(
                Diagnostic::error(
                    "limit",
                    span,
                    format!(
                        "expression is deeper than {} operators",
                        self.limits.max_expr_depth
                    ),
                )
                .with_help("name parts of the formula with `let` bindings"),
            ));
        }
        let id = ExprId(self.module.exprs.len() as u32);
        self.module.exprs.push(Expr { kind, span });
        self.depth.push(depth);
        Ok(id)
    }

    fn depth_of(&self, id: ExprId) -> u32 {
        self.depth[id.0 as usize]
    }

    fn file(&mut self, file: Pair<'_, Rule>) -> PResult<()> {
        for p in file.into_inner() {
            match p.as_rule() {
                Rule::module_doc => self.module.docs.push(doc_text(p.as_str(), "//!")),
                Rule::bare_reward => {
                    let span = span_of(&p);
                    let e = p
                        .into_inner()
                        .next()
                        .expect("bare_reward holds an expression");
                    let value = self.expr(e)?;
                    self.module.items.push(Item {
                        kind: ItemKind::Reward { value, bare: true },
                        span,
                        docs: Vec::new(),
                        blank_before: false,
                    });
                }
                Rule::EOI => {}
                _ => self.item(p)?,
            }
        }
        Ok(())
    }

    fn item(&mut self, p: Pair<'_, Rule>) -> PResult<()> {
        let rule = p.as_rule();
        let whole = span_of(&p);
        // A blank line is a whitespace-only line strictly inside the gap (the
        // first and last pieces are the rest of the previous item's line and the
        // start of this one's).
        let gap: Vec<&str> = self.text[self.last_item_end..whole.start as usize]
            .split('\n')
            .collect();
        let blank_before = !self.module.items.is_empty()
            && gap.len() > 2
            && gap[1..gap.len() - 1].iter().any(|l| l.trim().is_empty());
        self.last_item_end = whole.end as usize;
        let mut docs = Vec::new();
        let mut inner = p.into_inner().peekable();
        while let Some(d) = inner.next_if(|d| d.as_rule() == Rule::doc_comment) {
            docs.push(doc_text(d.as_str(), "///"));
        }
        let start = inner.peek().map_or(whole, span_of);
        let span = start.to(whole);
        let span = Span {
            start: start.start,
            end: span.end,
        };
        let kind = match rule {
            Rule::use_item => {
                inner.next(); // `use`
                ItemKind::Use(name(inner.next().expect("use names a domain")))
            }
            Rule::horizon_item => {
                inner.next();
                let n = inner.next().expect("horizon has a number");
                ItemKind::Horizon {
                    steps: number(&n)?,
                    span: span_of(&n),
                }
            }
            Rule::decl => {
                let kind_pair = inner.next().expect("decl kind");
                let kind = match kind_pair
                    .clone()
                    .into_inner()
                    .map(|k| k.as_rule())
                    .collect::<Vec<_>>()[..]
                {
                    [Rule::kw_outcome, Rule::kw_primitive] => DeclKind::OutcomePrimitive,
                    [Rule::kw_primitive] => DeclKind::Primitive,
                    _ => DeclKind::Signal,
                };
                let n = name(inner.next().expect("decl name"));
                inner.next(); // `:`
                let range = inner.next().expect("decl range");
                let mut bounds = range.into_inner().filter(|b| {
                    !matches!(b.as_rule(), Rule::lbracket | Rule::rbracket | Rule::comma)
                });
                let lo = self.expr(bounds.next().expect("lower bound"))?;
                let hi = self.expr(bounds.next().expect("upper bound"))?;
                ItemKind::Decl(Decl {
                    kind,
                    name: n,
                    lo,
                    hi,
                })
            }
            Rule::let_item => {
                inner.next(); // `let`
                let n = name(inner.next().expect("let name"));
                inner.next(); // `=`
                let value = self.expr(inner.next().expect("let value"))?;
                ItemKind::Let { name: n, value }
            }
            Rule::reward_item => {
                inner.next(); // `reward`
                let value = self.expr(inner.next().expect("reward value"))?;
                ItemKind::Reward { value, bare: false }
            }
            r => unreachable!("not an item rule: {r:?}"),
        };
        self.module.items.push(Item {
            kind,
            span,
            docs,
            blank_before,
        });
        Ok(())
    }

    /// Any expression or condition pair.
    fn expr(&mut self, p: Pair<'_, Rule>) -> PResult<ExprId> {
        let span = span_of(&p);
        match p.as_rule() {
            Rule::number => {
                let v = number(&p)?;
                self.push(ExprKind::Number(v), span)
            }
            Rule::ident => {
                let n = name(p);
                self.push(ExprKind::Name(n), span)
            }
            Rule::sum | Rule::product => {
                let mut inner = p.into_inner();
                let first = inner.next().expect("operand");
                let mut acc = self.expr(first)?;
                while let Some(op) = inner.next() {
                    let op = match op.as_rule() {
                        Rule::plus => BinOp::Add,
                        Rule::minus => BinOp::Sub,
                        Rule::star => BinOp::Mul,
                        _ => BinOp::Div,
                    };
                    let rhs = self.expr(inner.next().expect("operand after operator"))?;
                    let s = self.module.expr(acc).span.to(self.module.expr(rhs).span);
                    acc = self.push(ExprKind::Binary(op, acc, rhs), s)?;
                }
                Ok(acc)
            }
            Rule::unary => {
                let mut minuses = Vec::new();
                let mut inner = p.into_inner();
                let mut operand = None;
                for q in inner.by_ref() {
                    if q.as_rule() == Rule::minus {
                        minuses.push(span_of(&q));
                    } else {
                        operand = Some(q);
                        break;
                    }
                }
                let operand = operand.expect("unary operand");
                let mut acc = if operand.as_rule() == Rule::lparen {
                    // `( expr )`: the group's pairs follow the `(`.
                    self.expr(inner.next().expect("parenthesised expression"))?
                } else {
                    self.expr(operand)?
                };
                for m in minuses.into_iter().rev() {
                    let s = m.to(self.module.expr(acc).span);
                    acc = self.push(ExprKind::Neg(acc), s)?;
                }
                Ok(acc)
            }
            Rule::if_expr => {
                let mut inner = p.into_inner().filter(|q| {
                    !matches!(q.as_rule(), Rule::kw_if | Rule::kw_then | Rule::kw_else)
                });
                let c = self.expr(inner.next().expect("condition"))?;
                let a = self.expr(inner.next().expect("then branch"))?;
                let b = self.expr(inner.next().expect("else branch"))?;
                self.push(ExprKind::If(c, a, b), span)
            }
            Rule::cond | Rule::conj => {
                let is_or = p.as_rule() == Rule::cond;
                let mut inner = p
                    .into_inner()
                    .filter(|q| !matches!(q.as_rule(), Rule::kw_or | Rule::kw_and));
                let mut acc = self.expr(inner.next().expect("operand"))?;
                for q in inner {
                    let rhs = self.expr(q)?;
                    let s = self.module.expr(acc).span.to(self.module.expr(rhs).span);
                    let kind = if is_or {
                        ExprKind::Or(acc, rhs)
                    } else {
                        ExprKind::And(acc, rhs)
                    };
                    acc = self.push(kind, s)?;
                }
                Ok(acc)
            }
            Rule::negation => {
                let mut nots = Vec::new();
                let mut operand = None;
                let mut inner = p.into_inner();
                for q in inner.by_ref() {
                    if q.as_rule() == Rule::kw_not {
                        nots.push(span_of(&q));
                    } else {
                        operand = Some(q);
                        break;
                    }
                }
                let operand = operand.expect("negation operand");
                let mut acc = if operand.as_rule() == Rule::lparen {
                    self.expr(inner.next().expect("parenthesised condition"))?
                } else {
                    self.expr(operand)?
                };
                for n in nots.into_iter().rev() {
                    let s = n.to(self.module.expr(acc).span);
                    acc = self.push(ExprKind::Not(acc), s)?;
                }
                Ok(acc)
            }
            Rule::comparison => {
                let mut inner = p.into_inner();
                let a = self.expr(inner.next().expect("left operand"))?;
                let op = match inner.next().expect("comparison operator").as_rule() {
                    Rule::lt => CmpOp::Lt,
                    Rule::le => CmpOp::Le,
                    Rule::gt => CmpOp::Gt,
                    Rule::ge => CmpOp::Ge,
                    Rule::eq => CmpOp::Eq,
                    _ => CmpOp::Ne,
                };
                let b = self.expr(inner.next().expect("right operand"))?;
                self.push(ExprKind::Compare(op, a, b), span)
            }
            Rule::reduction | Rule::call => self.atom(p),
            r => unreachable!("not an expression rule: {r:?}"),
        }
    }

    /// An atom pair (silent `atom`, so one of its alternatives or a paren group).
    fn atom(&mut self, p: Pair<'_, Rule>) -> PResult<ExprId> {
        let span = span_of(&p);
        match p.as_rule() {
            Rule::reduction => {
                let mut inner = p.into_inner();
                let op = match inner.next().expect("reducer").as_rule() {
                    Rule::kw_mean => Reducer::Mean,
                    Rule::kw_sum => Reducer::Sum,
                    Rule::kw_min => Reducer::Min,
                    Rule::kw_max => Reducer::Max,
                    Rule::kw_first => Reducer::First,
                    _ => Reducer::Last,
                };
                inner.next(); // `(`
                let signal = name(inner.next().expect("signal"));
                inner.next(); // `,`
                let w = inner.next().expect("window");
                let window = self.window(w)?;
                self.push(ExprKind::Reduce { op, signal, window }, span)
            }
            Rule::call => {
                let mut inner = p.into_inner();
                let f = inner.next().expect("function");
                let args: Vec<Pair<'_, Rule>> = inner
                    .filter(|q| !matches!(q.as_rule(), Rule::lparen | Rule::rparen | Rule::comma))
                    .collect();
                if f.as_rule() == Rule::kw_pow {
                    let mut args = args.into_iter();
                    let x = self.expr(args.next().expect("base"))?;
                    let k = args.next().expect("exponent");
                    let negative = k.clone().into_inner().any(|q| q.as_rule() == Rule::minus);
                    let n = k
                        .into_inner()
                        .find(|q| q.as_rule() == Rule::number)
                        .expect("exponent number");
                    let v = number(&n)?;
                    return self.push(ExprKind::Pow(x, if negative { -v } else { v }), span);
                }
                let func = match f.as_rule() {
                    Rule::kw_min => Func::Min,
                    Rule::kw_max => Func::Max,
                    Rule::kw_clamp => Func::Clamp,
                    Rule::kw_abs => Func::Abs,
                    Rule::kw_exp => Func::Exp,
                    Rule::kw_log => Func::Log,
                    Rule::kw_sqrt => Func::Sqrt,
                    Rule::kw_tanh => Func::Tanh,
                    _ => Func::Sigmoid,
                };
                let mut ids = Vec::with_capacity(args.len());
                for a in args {
                    ids.push(self.expr(a)?);
                }
                self.push(ExprKind::Call(func, ids), span)
            }
            // `( expr )` groups are unwrapped by the caller, because pest
            // flattens the silent `atom` rule into its parent.
            _ => self.expr(p),
        }
    }

    fn window(&mut self, w: Pair<'_, Rule>) -> PResult<Window> {
        let mut inner = w.into_inner();
        let kw = inner.next().expect("window keyword");
        Ok(match kw.as_rule() {
            Rule::kw_all => Window::All,
            Rule::kw_early => Window::Early,
            Rule::kw_mid => Window::Mid,
            Rule::kw_late => Window::Late,
            _ => {
                let nums: Vec<_> = inner.filter(|q| q.as_rule() == Rule::number).collect();
                Window::Frac(number(&nums[0])?, number(&nums[1])?)
            }
        })
    }
}

fn name(p: Pair<'_, Rule>) -> Name {
    Name {
        text: p.as_str().to_string(),
        span: span_of(&p),
    }
}

fn number(p: &Pair<'_, Rule>) -> PResult<f64> {
    let text = p.as_str();
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Box::new(
            Diagnostic::error(
                "bad-number",
                span_of(p),
                format!("number `{text}` is too large for an f64"),
            )
            .with_label("overflows to infinity")
            .with_help("rewards are f64; use a number below 1.8e308"),
        )),
    }
}

fn doc_text(line: &str, marker: &str) -> String {
    let rest = line.strip_prefix(marker).unwrap_or(line);
    let rest = rest.strip_prefix(' ').unwrap_or(rest);
    rest.trim_end().to_string()
}
