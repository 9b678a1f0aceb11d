//! Tokens of the reward language, lexed with logos.
//!
//! The parser is derived from `grammar/reward.pest`; these token kinds are the
//! alphabet of the decoding automaton and of the limit pre-pass. Every kind names
//! the grammar's token rule it stands for ([`TokenKind::rule_name`]), and a test
//! (`tests/grammar_agreement.rs`) proves that logos and pest agree on every kind.

use logos::Logos;

use super::Span;

/// One kind of token. Comments and whitespace are skipped, except doc comments,
/// which are part of the syntax.
#[derive(Logos, Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
// Whitespace, `// comments` and `//// comments` (not `///` docs or `//!`).
#[logos(skip(r"[ \t\r\n]+|//([^/!\n][^\n]*)?|////[^\n]*", allow_greedy = true))]
pub enum TokenKind {
    /// A name: `[A-Za-z_][A-Za-z0-9_]*` that is not a keyword.
    #[regex(r"[A-Za-z_][A-Za-z0-9_]*")]
    Ident,
    /// A number literal: `0.4`, `.5`, `1e-6`, `2.5E+3`, `3.`.
    #[regex(r"([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?")]
    Number,
    /// `/// text`: documents the next declaration.
    #[regex(r"///([^/\n][^\n]*)?", allow_greedy = true)]
    DocComment,
    /// `//! text`: documents the file.
    #[regex(r"//![^\n]*", allow_greedy = true)]
    ModuleDoc,

    /// `use`
    #[token("use")]
    Use,
    /// `primitive`
    #[token("primitive")]
    Primitive,
    /// `signal`
    #[token("signal")]
    Signal,
    /// `outcome`
    #[token("outcome")]
    Outcome,
    /// `horizon`
    #[token("horizon")]
    Horizon,
    /// `let`
    #[token("let")]
    Let,
    /// `reward`
    #[token("reward")]
    Reward,
    /// `if`
    #[token("if")]
    If,
    /// `then`
    #[token("then")]
    Then,
    /// `else`
    #[token("else")]
    Else,
    /// `and`
    #[token("and")]
    And,
    /// `or`
    #[token("or")]
    Or,
    /// `not`
    #[token("not")]
    Not,

    /// `min`: a function or a reduction
    #[token("min")]
    Min,
    /// `max`: a function or a reduction
    #[token("max")]
    Max,
    /// `clamp`
    #[token("clamp")]
    Clamp,
    /// `abs`
    #[token("abs")]
    Abs,
    /// `exp`
    #[token("exp")]
    Exp,
    /// `log`
    #[token("log")]
    Log,
    /// `sqrt`
    #[token("sqrt")]
    Sqrt,
    /// `tanh`
    #[token("tanh")]
    Tanh,
    /// `sigmoid`
    #[token("sigmoid")]
    Sigmoid,
    /// `pow`
    #[token("pow")]
    Pow,
    /// `mean`
    #[token("mean")]
    Mean,
    /// `sum`
    #[token("sum")]
    Sum,
    /// `first`
    #[token("first")]
    First,
    /// `last`
    #[token("last")]
    Last,

    /// `all`
    #[token("all")]
    All,
    /// `early`
    #[token("early")]
    Early,
    /// `mid`
    #[token("mid")]
    Mid,
    /// `late`
    #[token("late")]
    Late,
    /// `frac`
    #[token("frac")]
    Frac,

    /// `(`
    #[token("(")]
    LParen,
    /// `)`
    #[token(")")]
    RParen,
    /// `[`
    #[token("[")]
    LBracket,
    /// `]`
    #[token("]")]
    RBracket,
    /// `,`
    #[token(",")]
    Comma,
    /// `;`
    #[token(";")]
    Semi,
    /// `:`
    #[token(":")]
    Colon,
    /// `=`
    #[token("=")]
    Assign,
    /// `+`
    #[token("+")]
    Plus,
    /// `-`
    #[token("-")]
    Minus,
    /// `*`
    #[token("*")]
    Star,
    /// `/`
    #[token("/")]
    Slash,
    /// `<=`
    #[token("<=")]
    Le,
    /// `<`
    #[token("<")]
    Lt,
    /// `>=`
    #[token(">=")]
    Ge,
    /// `>`
    #[token(">")]
    Gt,
    /// `==`
    #[token("==")]
    EqEq,
    /// `!=`
    #[token("!=")]
    Ne,
}

impl TokenKind {
    /// Every token kind, in declaration order.
    pub const ALL: [TokenKind; 54] = {
        use TokenKind::*;
        [
            Ident, Number, DocComment, ModuleDoc, Use, Primitive, Signal, Outcome, Horizon, Let,
            Reward, If, Then, Else, And, Or, Not, Min, Max, Clamp, Abs, Exp, Log, Sqrt, Tanh,
            Sigmoid, Pow, Mean, Sum, First, Last, All, Early, Mid, Late, Frac, LParen, RParen,
            LBracket, RBracket, Comma, Semi, Colon, Assign, Plus, Minus, Star, Slash, Le, Lt, Ge,
            Gt, EqEq, Ne,
        ]
    };

    /// The name of the token rule in `grammar/reward.pest` this kind stands for.
    pub fn rule_name(self) -> &'static str {
        use TokenKind::*;
        match self {
            Ident => "ident",
            Number => "number",
            DocComment => "doc_comment",
            ModuleDoc => "module_doc",
            Use => "kw_use",
            Primitive => "kw_primitive",
            Signal => "kw_signal",
            Outcome => "kw_outcome",
            Horizon => "kw_horizon",
            Let => "kw_let",
            Reward => "kw_reward",
            If => "kw_if",
            Then => "kw_then",
            Else => "kw_else",
            And => "kw_and",
            Or => "kw_or",
            Not => "kw_not",
            Min => "kw_min",
            Max => "kw_max",
            Clamp => "kw_clamp",
            Abs => "kw_abs",
            Exp => "kw_exp",
            Log => "kw_log",
            Sqrt => "kw_sqrt",
            Tanh => "kw_tanh",
            Sigmoid => "kw_sigmoid",
            Pow => "kw_pow",
            Mean => "kw_mean",
            Sum => "kw_sum",
            First => "kw_first",
            Last => "kw_last",
            All => "kw_all",
            Early => "kw_early",
            Mid => "kw_mid",
            Late => "kw_late",
            Frac => "kw_frac",
            LParen => "lparen",
            RParen => "rparen",
            LBracket => "lbracket",
            RBracket => "rbracket",
            Comma => "comma",
            Semi => "semi",
            Colon => "colon",
            Assign => "assign",
            Plus => "plus",
            Minus => "minus",
            Star => "star",
            Slash => "slash",
            Le => "le",
            Lt => "lt",
            Ge => "ge",
            Gt => "gt",
            EqEq => "eq",
            Ne => "ne",
        }
    }

    /// The kind whose grammar rule is `name`, if `name` is a token rule.
    pub fn from_rule_name(name: &str) -> Option<TokenKind> {
        TokenKind::ALL.into_iter().find(|k| k.rule_name() == name)
    }

    /// The fixed text of this token, or `None` for names, numbers and comments.
    pub fn fixed_text(self) -> Option<&'static str> {
        use TokenKind::*;
        Some(match self {
            Ident | Number | DocComment | ModuleDoc => return None,
            Use => "use",
            Primitive => "primitive",
            Signal => "signal",
            Outcome => "outcome",
            Horizon => "horizon",
            Let => "let",
            Reward => "reward",
            If => "if",
            Then => "then",
            Else => "else",
            And => "and",
            Or => "or",
            Not => "not",
            Min => "min",
            Max => "max",
            Clamp => "clamp",
            Abs => "abs",
            Exp => "exp",
            Log => "log",
            Sqrt => "sqrt",
            Tanh => "tanh",
            Sigmoid => "sigmoid",
            Pow => "pow",
            Mean => "mean",
            Sum => "sum",
            First => "first",
            Last => "last",
            All => "all",
            Early => "early",
            Mid => "mid",
            Late => "late",
            Frac => "frac",
            LParen => "(",
            RParen => ")",
            LBracket => "[",
            RBracket => "]",
            Comma => ",",
            Semi => ";",
            Colon => ":",
            Assign => "=",
            Plus => "+",
            Minus => "-",
            Star => "*",
            Slash => "/",
            Le => "<=",
            Lt => "<",
            Ge => ">=",
            Gt => ">",
            EqEq => "==",
            Ne => "!=",
        })
    }

    /// True for the reserved words (keywords, functions, reducers, windows).
    pub fn is_keyword(self) -> bool {
        self.rule_name().starts_with("kw_")
    }

    /// How a diagnostic names this kind: `` `(` ``, `a name`, `a number`, ...
    pub fn describe(self) -> String {
        match self {
            TokenKind::Ident => "a name".into(),
            TokenKind::Number => "a number".into(),
            TokenKind::DocComment => "a doc comment".into(),
            TokenKind::ModuleDoc => "a module doc comment".into(),
            k => format!("`{}`", k.fixed_text().unwrap_or("?")),
        }
    }
}

/// A lexed token: its kind and where it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Token {
    /// What it is.
    pub kind: TokenKind,
    /// Where it is, in bytes.
    pub span: Span,
}

/// A character sequence that is no token of the language.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LexError {
    /// Where the bad characters are.
    pub span: Span,
}

/// Lexes `text` into tokens, stopping at the first error.
pub fn lex(text: &str) -> Result<Vec<Token>, LexError> {
    tokens(text).collect()
}

/// Iterates over tokens without collecting them (errors end the iteration with
/// one `Err`).
pub fn tokens(text: &str) -> impl Iterator<Item = Result<Token, LexError>> + '_ {
    let mut lexer = TokenKind::lexer(text);
    std::iter::from_fn(move || {
        let kind = lexer.next()?;
        let r = lexer.span();
        let span = Span::new(r.start, r.end);
        Some(
            kind.map(|kind| Token { kind, span })
                .map_err(|()| LexError { span }),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kinds(text: &str) -> Vec<TokenKind> {
        lex(text).unwrap().into_iter().map(|t| t.kind).collect()
    }

    #[test]
    fn keywords_and_names() {
        use TokenKind::*;
        assert_eq!(kinds("let minimum = min"), vec![Let, Ident, Assign, Min]);
        assert_eq!(kinds("explore exp"), vec![Ident, Exp]);
    }

    #[test]
    fn numbers() {
        use TokenKind::*;
        for n in ["0.4", ".5", "1e-6", "2.5E+3", "3.", "10"] {
            assert_eq!(kinds(n), vec![Number], "{n}");
        }
        assert_eq!(kinds("1e"), vec![Number, Ident]);
    }

    #[test]
    fn comments() {
        use TokenKind::*;
        assert_eq!(
            kinds("a // x\n/// doc\n//! m\n//// not doc\n//\nb"),
            vec![Ident, DocComment, ModuleDoc, Ident]
        );
        assert_eq!(kinds("a / b"), vec![Ident, Slash, Ident]);
    }

    #[test]
    fn operators_take_the_longest_match() {
        use TokenKind::*;
        assert_eq!(
            kinds("<= < == = != >= >"),
            vec![Le, Lt, EqEq, Assign, Ne, Ge, Gt]
        );
    }

    #[test]
    fn every_kind_has_a_distinct_rule() {
        let mut names: Vec<_> = TokenKind::ALL.iter().map(|k| k.rule_name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), TokenKind::ALL.len());
        for k in TokenKind::ALL {
            assert_eq!(TokenKind::from_rule_name(k.rule_name()), Some(k));
        }
    }

    #[test]
    fn bad_characters_are_errors() {
        assert_eq!(lex("a $ b").unwrap_err().span, Span::new(2, 3));
        assert!(lex("!").is_err());
    }
}
