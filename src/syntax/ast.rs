//! The surface syntax tree of one `.drl` file, with byte spans.
//!
//! Expressions live in one arena per module ([`Module::exprs`]) and refer to their
//! children by [`ExprId`]; children always come before their parents. No code
//! needs to recurse over a long operator chain to drop, walk or evaluate it, and
//! dropping a module never recurses at all.

use super::Span;

/// Index of an expression in its module's arena.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ExprId(pub u32);

/// A name as written, with its span.
#[derive(Debug, Clone, PartialEq)]
pub struct Name {
    /// The text of the name.
    pub text: String,
    /// Where it is written.
    pub span: Span,
}

/// A parsed file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Module {
    /// `//!` lines at the top of the file, without the `//!` marker.
    pub docs: Vec<String>,
    /// The items, in source order. A bare-expression file has one `Reward` item
    /// with `bare: true`.
    pub items: Vec<Item>,
    /// The expression arena.
    pub exprs: Vec<Expr>,
    /// Plain `//` comments, kept so the formatter loses none.
    pub comments: Vec<Comment>,
}

/// A plain `//` comment.
#[derive(Debug, Clone, PartialEq)]
pub struct Comment {
    /// Where it is.
    pub span: Span,
    /// Its text, `//` included.
    pub text: String,
    /// True when code precedes it on its line.
    pub trailing: bool,
}

/// One top-level item.
#[derive(Debug, Clone, PartialEq)]
pub struct Item {
    /// What the item is.
    pub kind: ItemKind,
    /// The whole item, doc comments excluded.
    pub span: Span,
    /// `///` lines before the item, without the marker.
    pub docs: Vec<String>,
    /// True when the source had a blank line before the item (kept by `fmt`).
    pub blank_before: bool,
}

/// The kinds of items.
#[derive(Debug, Clone, PartialEq)]
pub enum ItemKind {
    /// `use DOMAIN;`
    Use(Name),
    /// `horizon N;`: no trajectory is longer than `N` steps.
    Horizon {
        /// The maximum number of steps.
        steps: f64,
        /// Where the number is.
        span: Span,
    },
    /// `[outcome] primitive NAME: [lo, hi];` or `signal NAME: [lo, hi];`
    Decl(Decl),
    /// `let NAME = EXPR;`
    Let {
        /// The bound name.
        name: Name,
        /// Its value.
        value: ExprId,
    },
    /// `reward EXPR;`, or a bare expression (`bare: true`).
    Reward {
        /// The reward.
        value: ExprId,
        /// True for a file holding only an expression.
        bare: bool,
    },
}

/// A primitive or signal declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct Decl {
    /// Primitive (per trajectory) or signal (per step).
    pub kind: DeclKind,
    /// The declared name.
    pub name: Name,
    /// Lower bound (a constant expression).
    pub lo: ExprId,
    /// Upper bound (a constant expression).
    pub hi: ExprId,
}

/// Whether a declaration is a per-trajectory primitive or a per-step signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeclKind {
    /// One value per trajectory.
    Primitive,
    /// The primitive that means task success.
    OutcomePrimitive,
    /// One value per step.
    Signal,
}

/// An expression node.
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    /// What it is.
    pub kind: ExprKind,
    /// Where it is, without enclosing parentheses.
    pub span: Span,
}

/// The kinds of expressions. Number-valued and condition-valued expressions
/// share the arena; the grammar keeps them apart (a condition only appears after
/// `if`, and only conditions appear under `and`/`or`/`not`).
#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind {
    /// A number literal.
    Number(f64),
    /// A primitive, signal or `let` name.
    Name(Name),
    /// `-x`
    Neg(ExprId),
    /// `a + b`, `a - b`, `a * b`, `a / b`
    Binary(BinOp, ExprId, ExprId),
    /// `abs(x)`, `min(a, b, ...)`, `clamp(x, lo, hi)`, ...
    Call(Func, Vec<ExprId>),
    /// `pow(x, k)` with a literal exponent.
    Pow(ExprId, f64),
    /// `mean(signal, window)` and the other reductions.
    Reduce {
        /// How the steps are combined.
        op: Reducer,
        /// The signal reduced.
        signal: Name,
        /// Which steps.
        window: Window,
    },
    /// `if cond then a else b`
    If(ExprId, ExprId, ExprId),
    /// `a < b` and the other comparisons (a condition).
    Compare(CmpOp, ExprId, ExprId),
    /// `p and q` (a condition).
    And(ExprId, ExprId),
    /// `p or q` (a condition).
    Or(ExprId, ExprId),
    /// `not p` (a condition).
    Not(ExprId),
}

/// Binary arithmetic operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BinOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

impl BinOp {
    /// The operator as written.
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
        }
    }
}

/// Functions. `pow` is separate ([`ExprKind::Pow`]): its exponent is a literal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Func {
    /// `min(a, b, ...)`: two or more arguments.
    Min,
    /// `max(a, b, ...)`: two or more arguments.
    Max,
    /// `clamp(x, lo, hi)`
    Clamp,
    /// `abs(x)`
    Abs,
    /// `exp(x)`
    Exp,
    /// `log(x)`, the natural logarithm.
    Log,
    /// `sqrt(x)`
    Sqrt,
    /// `tanh(x)`
    Tanh,
    /// `sigmoid(x)` = `1 / (1 + exp(-x))`
    Sigmoid,
}

impl Func {
    /// The function's name as written.
    pub fn name(self) -> &'static str {
        match self {
            Func::Min => "min",
            Func::Max => "max",
            Func::Clamp => "clamp",
            Func::Abs => "abs",
            Func::Exp => "exp",
            Func::Log => "log",
            Func::Sqrt => "sqrt",
            Func::Tanh => "tanh",
            Func::Sigmoid => "sigmoid",
        }
    }
}

/// How a reduction combines the steps of its window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reducer {
    /// Arithmetic mean.
    Mean,
    /// Sum.
    Sum,
    /// Smallest value.
    Min,
    /// Largest value.
    Max,
    /// Value at the window's first step.
    First,
    /// Value at the window's last step.
    Last,
}

impl Reducer {
    /// The reducer's name as written.
    pub fn name(self) -> &'static str {
        match self {
            Reducer::Mean => "mean",
            Reducer::Sum => "sum",
            Reducer::Min => "min",
            Reducer::Max => "max",
            Reducer::First => "first",
            Reducer::Last => "last",
        }
    }
}

/// Which steps of a trajectory a reduction reads. See `docs/language.md` for the
/// exact step ranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Window {
    /// Every step.
    All,
    /// The first third.
    Early,
    /// The middle third.
    Mid,
    /// The last third.
    Late,
    /// Steps from fraction `a` to fraction `b` of the trajectory.
    Frac(f64, f64),
}

/// Comparison operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CmpOp {
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `==`
    Eq,
    /// `!=`
    Ne,
}

impl CmpOp {
    /// The operator as written.
    pub fn symbol(self) -> &'static str {
        match self {
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
        }
    }
}

impl Module {
    /// The expression `id`.
    pub fn expr(&self, id: ExprId) -> &Expr {
        &self.exprs[id.0 as usize]
    }

    /// The reward item's expression, if the file has exactly one reward.
    pub fn reward(&self) -> Option<ExprId> {
        let mut rewards = self.items.iter().filter_map(|i| match i.kind {
            ItemKind::Reward { value, .. } => Some(value),
            _ => None,
        });
        let first = rewards.next()?;
        rewards.next().is_none().then_some(first)
    }

    /// True for a file holding only an expression.
    pub fn is_bare(&self) -> bool {
        matches!(
            self.items.as_slice(),
            [Item {
                kind: ItemKind::Reward { bare: true, .. },
                ..
            }]
        )
    }
}
