//! The reference interpreter: the semantics every other engine must match bit
//! for bit. It evaluates the program's nodes in order, once per trajectory,
//! into one scratch buffer (no allocation per trajectory).

use crate::batch::BatchView;
use crate::program::{BinOp, CmpOp, Func1, Op, Program};
use crate::semantics;
pub use crate::validate::ScoreError;
use crate::validate::{validate, validate_shape};

/// Scores every trajectory of `batch` into `out`, after validating the batch
/// (shape, finiteness, declared ranges, horizon).
pub fn score(program: &Program, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), ScoreError> {
    validate(program, batch, out)?;
    score_values(program, batch, out);
    Ok(())
}

/// Scores without checking values (shape is still checked): for callers that
/// guarantee the values are finite and in range. Out-of-range inputs give
/// whatever the formula computes on them, NaN and infinities included.
pub fn score_unvalidated(
    program: &Program,
    batch: &BatchView<'_>,
    out: &mut [f64],
) -> Result<(), ScoreError> {
    validate_shape(program, batch, out)?;
    score_values(program, batch, out);
    Ok(())
}

fn score_values(program: &Program, batch: &BatchView<'_>, out: &mut [f64]) {
    let mut scratch = vec![0.0f64; program.nodes().len()];
    for (t, slot) in out.iter_mut().enumerate() {
        *slot = eval_trajectory(program, batch, t, &mut scratch);
    }
}

/// Evaluates trajectory `t`; `scratch` holds one value per node (conditions are
/// stored as 1.0 / 0.0).
pub fn eval_trajectory(
    program: &Program,
    batch: &BatchView<'_>,
    t: usize,
    scratch: &mut [f64],
) -> f64 {
    let b = |x: f64| x != 0.0;
    let f = |x: bool| if x { 1.0 } else { 0.0 };
    for (i, node) in program.nodes().iter().enumerate() {
        let v = |id: crate::program::NodeId| scratch[id.index()];
        let value = match node.op {
            Op::Const(c) => c,
            Op::Primitive(p) => batch.primitives()[p as usize][t],
            Op::Reduce { op, signal, window } => {
                let steps = batch.steps(t);
                let (s, e) = semantics::window_range(window, steps.len());
                let col = &batch.signals()[signal as usize][steps];
                semantics::reduce(op, &col[s..e])
            }
            Op::Neg(a) => -v(a),
            Op::Binary(op, a, c) => {
                let (x, y) = (v(a), v(c));
                match op {
                    BinOp::Add => x + y,
                    BinOp::Sub => x - y,
                    BinOp::Mul => x * y,
                    BinOp::Div => x / y,
                }
            }
            Op::Call1(g, a) => {
                let x = v(a);
                match g {
                    Func1::Abs => x.abs(),
                    Func1::Exp => x.exp(),
                    Func1::Log => x.ln(),
                    Func1::Sqrt => x.sqrt(),
                    Func1::Tanh => x.tanh(),
                    Func1::Sigmoid => semantics::sigmoid(x),
                }
            }
            Op::Min(a, c) => semantics::min(v(a), v(c)),
            Op::Max(a, c) => semantics::max(v(a), v(c)),
            Op::Clamp(x, lo, hi) => semantics::clamp(v(x), v(lo), v(hi)),
            Op::Pow(a, k) => semantics::pow(v(a), k),
            Op::Compare(op, a, c) => {
                let (x, y) = (v(a), v(c));
                f(match op {
                    CmpOp::Lt => x < y,
                    CmpOp::Le => x <= y,
                    CmpOp::Gt => x > y,
                    CmpOp::Ge => x >= y,
                    CmpOp::Eq => x == y,
                    CmpOp::Ne => x != y,
                })
            }
            Op::And(a, c) => f(b(v(a)) && b(v(c))),
            Op::Or(a, c) => f(b(v(a)) || b(v(c))),
            Op::Not(a) => f(!b(v(a))),
            Op::Select(c, x, y) => {
                if b(v(c)) {
                    v(x)
                } else {
                    v(y)
                }
            }
        };
        scratch[i] = value;
    }
    scratch[program.root().index()]
}
