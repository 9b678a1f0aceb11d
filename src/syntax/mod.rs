//! Text → tokens → syntax tree: the lexer, the pest parser and the limits that
//! keep hostile input from exhausting the stack or the memory.

pub mod ast;
mod parser;
mod span;
pub mod token;

pub use parser::{Limits, ParseOutput, parse};
pub use span::{LineIndex, Span};
