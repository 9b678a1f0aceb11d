//! The interval analysis proper: one abstract value per node, in topological
//! order, and the errors that make a formula unsafe.
//!
//! The abstract value of a number-valued node is an [`Interval`] enclosing every
//! f64 the interpreter can compute there for inputs inside the declared ranges
//! (see `interval.rs` for why the enclosures are sound). A condition is a
//! [`Tri`]: which of true/false it can take. A node whose value cannot be
//! bounded (it can be NaN or infinite) is [`Abs::Bad`], with the error recorded
//! at that node; users of a `Bad` node are `Bad` without a new error, so each
//! problem is reported once, where it starts.
//!
//! Errors are reported only at *live* nodes: the interpreter evaluates every
//! node, but the branch of an `if` whose condition is decided never reaches the
//! result, so a NaN there is harmless.

use crate::diag::Diagnostic;
use crate::program::{BinOp, CmpOp, Func1, Op, Program, Reducer, Window};
use crate::semantics;

use super::fmt::{interval as show, num};
use super::interval::Interval;

/// Which truth values a condition can take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tri {
    /// Can be true.
    pub t: bool,
    /// Can be false.
    pub f: bool,
}

impl Tri {
    /// Decided: only one truth value is possible.
    pub fn decided(self) -> Option<bool> {
        match (self.t, self.f) {
            (true, false) => Some(true),
            (false, true) => Some(false),
            _ => None,
        }
    }
}

/// The abstract value of one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Abs {
    /// A number inside this interval.
    Num(Interval),
    /// A condition.
    Cond(Tri),
    /// Could not be bounded (an error was recorded here or at an operand).
    Bad,
}

impl Abs {
    /// The interval of a number-valued node.
    pub fn num(self) -> Option<Interval> {
        match self {
            Abs::Num(i) => Some(i),
            _ => None,
        }
    }
}

/// The result of one run of the analysis.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// One abstract value per node.
    pub vals: Vec<Abs>,
    /// Whether each node can reach the result.
    pub live: Vec<bool>,
    /// Errors at live nodes, in node order.
    pub errors: Vec<Diagnostic>,
}

impl Analysis {
    /// The root's interval, when it was bounded.
    pub fn root(&self, program: &Program) -> Option<Interval> {
        self.vals[program.root().index()].num()
    }
}

/// The steps a window can hold, over every trajectory length the domain allows.
#[derive(Debug, Clone)]
struct Counts {
    /// Some trajectory has an empty window (then every reducer gives 0).
    empty: bool,
    /// `Some(v)`: `v[n]` says a window of `n` steps is possible (with a
    /// horizon); `None`: any positive count is (no horizon).
    set: Option<Vec<bool>>,
    /// Some trajectory has a non-empty window.
    nonempty: bool,
}

fn counts(window: Window, horizon: Option<u32>) -> Counts {
    match horizon {
        Some(h) => {
            let mut set = vec![false; h as usize + 1];
            for t in 0..=h as usize {
                let (s, e) = semantics::window_range(window, t);
                set[e - s] = true;
            }
            let nonempty = set[1..].iter().any(|&b| b);
            Counts {
                empty: set[0],
                set: Some(set),
                nonempty,
            }
        }
        None => Counts {
            // A trajectory of 0 steps empties every window.
            empty: true,
            set: None,
            // `frac(a, a)` is always empty; every other window grows with T.
            nonempty: !matches!(window, Window::Frac(a, b) if a >= b),
        },
    }
}

/// The most steps a trajectory can have without a horizon (offsets are u32).
const MAX_STEPS: f64 = u32::MAX as f64;

/// Encloses a reduction of values in `[lo, hi]` over `window`.
/// `Err(())` means unbounded (a `sum` without a horizon).
fn reduce(
    op: Reducer,
    lo: f64,
    hi: f64,
    window: Window,
    horizon: Option<u32>,
) -> Result<Interval, ()> {
    let c = counts(window, horizon);
    if !c.nonempty {
        return Ok(Interval::point(0.0));
    }
    let values = Interval::new(lo, hi);
    let r = match op {
        // The result is one of the step values.
        Reducer::Min | Reducer::Max | Reducer::First | Reducer::Last => values,
        Reducer::Sum | Reducer::Mean => match &c.set {
            Some(set) => {
                // The left-to-right f64 sum is monotone in every value, so for
                // `n` steps it lies between the sums of `n` copies of `lo` and of
                // `hi`, computed the same way; likewise the mean. Enumerating `n`
                // gives the exact f64 bounds.
                let (mut slo, mut shi) = (0.0f64, 0.0f64);
                let mut r: Option<Interval> = None;
                for (n, &possible) in set.iter().enumerate().skip(1) {
                    slo += lo;
                    shi += hi;
                    if !possible {
                        continue;
                    }
                    let i = if op == Reducer::Sum {
                        Interval::new(slo, shi)
                    } else {
                        Interval::new(slo / n as f64, shi / n as f64)
                    };
                    r = Some(r.map_or(i, |r| r.hull(i)));
                }
                r.unwrap_or(Interval::point(0.0))
            }
            None if op == Reducer::Sum => {
                if lo == 0.0 && hi == 0.0 {
                    Interval::point(0.0)
                } else {
                    return Err(());
                }
            }
            None => {
                // Recursive summation of n values errs by at most
                // γ(n-1)·Σ|x| (Higham, Accuracy and Stability, §4.2), so the mean
                // is within γ·max|x| of the exact mean, which lies in [lo, hi];
                // the division adds one rounding (two ulps cover it).
                let u = f64::EPSILON / 2.0;
                let gamma = MAX_STEPS * u / (1.0 - MAX_STEPS * u);
                let d = gamma * values.mag();
                let mut m = Interval::new(lo - d, hi + d).widen(2);
                if lo >= 0.0 {
                    m.lo = m.lo.max(0.0);
                }
                if hi <= 0.0 {
                    m.hi = m.hi.min(0.0);
                }
                m
            }
        },
    };
    Ok(if c.empty {
        r.hull(Interval::point(0.0))
    } else {
        r
    })
}

/// Runs the analysis over one program, reusing the reductions' enclosures
/// (which depend only on the domain) across runs with different primitive
/// ranges.
#[derive(Debug, Clone)]
pub struct Analyzer<'p> {
    program: &'p Program,
    /// Per node: the enclosure of a `Reduce` node (`Err` = unbounded sum).
    reductions: Vec<Option<Result<Interval, ()>>>,
}

impl<'p> Analyzer<'p> {
    /// Prepares the analysis of `program`.
    pub fn new(program: &'p Program) -> Self {
        let reductions = program
            .nodes()
            .iter()
            .map(|n| match n.op {
                Op::Reduce { op, signal, window } => {
                    let r = program.signals()[signal as usize].range;
                    Some(reduce(op, r.lo, r.hi, window, program.horizon()))
                }
                _ => None,
            })
            .collect();
        Analyzer {
            program,
            reductions,
        }
    }

    /// The declared primitive ranges, as intervals.
    pub fn declared(&self) -> Vec<Interval> {
        self.program
            .primitives()
            .iter()
            .map(|p| Interval::new(p.range.lo, p.range.hi))
            .collect()
    }

    /// Analyses the program with primitive `i` ranging over `prims[i]`.
    pub fn run(&self, prims: &[Interval]) -> Analysis {
        let program = self.program;
        let nodes = program.nodes();
        let mut vals: Vec<Abs> = Vec::with_capacity(nodes.len());
        let mut pending: Vec<Option<Diagnostic>> = vec![None; nodes.len()];
        for (i, node) in nodes.iter().enumerate() {
            let num = |id: crate::program::NodeId| vals[id.index()].num();
            let cond = |id: crate::program::NodeId| match vals[id.index()] {
                Abs::Cond(t) => t,
                // A condition over an unbounded operand: anything goes (the
                // operand's error is reported on its own).
                _ => Tri { t: true, f: true },
            };
            let span = node.span;
            let span_of = |id: crate::program::NodeId| program.node(id).span;
            let mut err = |d: Diagnostic| {
                pending[i] = Some(d);
                Abs::Bad
            };
            let overflow = |r: Interval, err: &mut dyn FnMut(Diagnostic) -> Abs| {
                if r.is_finite() {
                    Abs::Num(r)
                } else {
                    err(Diagnostic::error(
                        "unbounded",
                        span,
                        "this can overflow to infinity",
                    )
                    .with_label("the result can exceed the largest f64 (about 1.8e308)")
                    .with_help("scale the operands down, or bound them with `clamp(x, lo, hi)` or `min`/`max`"))
                }
            };
            let v = match node.op {
                Op::Const(c) => Abs::Num(Interval::point(c)),
                Op::Primitive(p) => Abs::Num(prims[p as usize]),
                Op::Reduce { op, signal, .. } => match self.reductions[i] {
                    Some(Ok(r)) => Abs::Num(r),
                    _ => {
                        let s = &program.signals()[signal as usize];
                        err(Diagnostic::error(
                            "unbounded",
                            span,
                            format!("`{}` of `{}` has no bound: the domain declares no horizon", op.name(), s.name),
                        )
                        .with_label(format!("a sum over arbitrarily many steps in {}", show(Interval::new(s.range.lo, s.range.hi))))
                        .with_help(format!("use `mean({}, ...)` instead, or declare `horizon N;` in the domain", s.name)))
                    }
                },
                Op::Neg(a) => num(a).map_or(Abs::Bad, |a| Abs::Num(-a)),
                Op::Binary(op, a, b) => match (num(a), num(b)) {
                    (Some(x), Some(y)) => match op {
                        BinOp::Add => overflow(x + y, &mut err),
                        BinOp::Sub => overflow(x - y, &mut err),
                        BinOp::Mul => overflow(x * y, &mut err),
                        BinOp::Div if y.contains_zero() => err(
                            Diagnostic::error("div-by-zero", span_of(b), "the denominator can be 0")
                                .with_label(format!("this ranges over {}, which contains 0", show(y)))
                                .with_secondary(span, "in this division")
                                .with_help("keep the denominator away from 0, e.g. `x / (y + 0.01)` or `x / max(y, 0.01)`"),
                        ),
                        BinOp::Div => overflow(x / y, &mut err),
                    },
                    _ => Abs::Bad,
                },
                Op::Call1(f, a) => match num(a) {
                    None => Abs::Bad,
                    Some(x) => match f {
                        Func1::Abs => Abs::Num(x.abs()),
                        Func1::Exp => {
                            let r = x.exp();
                            if r.is_finite() {
                                Abs::Num(r)
                            } else {
                                err(Diagnostic::error("exp-overflow", span_of(a), "`exp` of this can overflow to infinity")
                                    .with_label(format!("this can be {}, and exp overflows above 709.78 (range {})", num_(x.hi), show(x)))
                                    .with_secondary(span, "in this `exp`")
                                    .with_help("bound the argument, e.g. `exp(min(x, 20))`, or use `sigmoid(x)` or `tanh(x)`"))
                            }
                        }
                        Func1::Log if x.lo <= 0.0 => err(
                            Diagnostic::error("log-domain", span_of(a), "`log` of this can be undefined")
                                .with_label(format!(
                                    "this ranges over {}; log is {} there",
                                    show(x),
                                    if x.lo < 0.0 { "NaN below 0" } else { "-inf at 0" }
                                ))
                                .with_secondary(span, "in this `log`")
                                .with_help("keep the argument positive, e.g. `log(x + 1e-6)` or `log(max(x, 1e-6))`"),
                        ),
                        Func1::Log => overflow(x.ln(), &mut err),
                        Func1::Sqrt if x.lo < 0.0 => err(
                            Diagnostic::error("sqrt-domain", span_of(a), "`sqrt` of this can be NaN")
                                .with_label(format!("this ranges over {}, which goes below 0", show(x)))
                                .with_secondary(span, "in this `sqrt`")
                                .with_help("keep the argument non-negative, e.g. `sqrt(max(x, 0))` or `sqrt(abs(x))`"),
                        ),
                        Func1::Sqrt => Abs::Num(x.sqrt()),
                        Func1::Tanh => Abs::Num(x.tanh()),
                        Func1::Sigmoid => Abs::Num(x.sigmoid()),
                    },
                },
                Op::Min(a, b) => match (num(a), num(b)) {
                    (Some(x), Some(y)) => Abs::Num(x.min(y)),
                    _ => Abs::Bad,
                },
                Op::Max(a, b) => match (num(a), num(b)) {
                    (Some(x), Some(y)) => Abs::Num(x.max(y)),
                    _ => Abs::Bad,
                },
                Op::Clamp(x, lo, hi) => match (num(x), num(lo), num(hi)) {
                    (Some(x), Some(l), Some(h)) => Abs::Num(x.max(l).min(h)),
                    _ => Abs::Bad,
                },
                Op::Pow(a, k) => match num(a) {
                    None => Abs::Bad,
                    Some(x) if k == 0.0 => {
                        let _ = x;
                        Abs::Num(Interval::point(1.0))
                    }
                    Some(x) if k.fract() != 0.0 && x.lo < 0.0 => err(
                        Diagnostic::error("pow-domain", span_of(a), format!("`pow(x, {})` of a negative base is NaN", num_(k)))
                            .with_label(format!("this ranges over {}, which goes below 0", show(x)))
                            .with_secondary(span, "in this `pow`")
                            .with_help(format!("keep the base non-negative, e.g. `pow(max(x, 0), {})` or `pow(abs(x), {})`", num_(k), num_(k))),
                    ),
                    Some(x) if k < 0.0 && x.contains_zero() => err(
                        Diagnostic::error("pow-domain", span_of(a), format!("`pow(x, {})` at 0 is infinite", num_(k)))
                            .with_label(format!("this ranges over {}, which contains 0", show(x)))
                            .with_secondary(span, "in this `pow`")
                            .with_help(format!("keep the base away from 0, e.g. `pow(x + 0.01, {})`", num_(k))),
                    ),
                    Some(x) => overflow(x.powf(k), &mut err),
                },
                Op::Compare(op, a, b) => match (num(a), num(b)) {
                    (Some(x), Some(y)) => Abs::Cond(compare(op, x, y)),
                    _ => Abs::Cond(Tri { t: true, f: true }),
                },
                Op::And(a, b) => {
                    let (p, q) = (cond(a), cond(b));
                    Abs::Cond(Tri {
                        t: p.t && q.t,
                        f: p.f || q.f,
                    })
                }
                Op::Or(a, b) => {
                    let (p, q) = (cond(a), cond(b));
                    Abs::Cond(Tri {
                        t: p.t || q.t,
                        f: p.f && q.f,
                    })
                }
                Op::Not(a) => {
                    let p = cond(a);
                    Abs::Cond(Tri { t: p.f, f: p.t })
                }
                Op::Select(c, a, b) => match cond(c).decided() {
                    Some(true) => vals[a.index()],
                    Some(false) => vals[b.index()],
                    None => match (num(a), num(b)) {
                        (Some(x), Some(y)) => Abs::Num(x.hull(y)),
                        _ => Abs::Bad,
                    },
                },
            };
            vals.push(v);
        }
        let live = liveness(program, &vals);
        let errors = pending
            .into_iter()
            .zip(&live)
            .filter_map(|(d, &l)| if l { d } else { None })
            .collect();
        Analysis { vals, live, errors }
    }
}

fn num_(x: f64) -> String {
    num(x)
}

/// Which truth values `x op y` can take for `x ∈ a`, `y ∈ b` (finite).
fn compare(op: CmpOp, a: Interval, b: Interval) -> Tri {
    match op {
        CmpOp::Lt => Tri {
            t: a.lo < b.hi,
            f: a.hi >= b.lo,
        },
        CmpOp::Le => Tri {
            t: a.lo <= b.hi,
            f: a.hi > b.lo,
        },
        CmpOp::Gt => compare(CmpOp::Lt, b, a),
        CmpOp::Ge => compare(CmpOp::Le, b, a),
        CmpOp::Eq => Tri {
            t: a.lo <= b.hi && b.lo <= a.hi,
            f: !(a.is_point() && b.is_point() && a.lo == b.lo),
        },
        CmpOp::Ne => {
            let e = compare(CmpOp::Eq, a, b);
            Tri { t: e.f, f: e.t }
        }
    }
}

/// Marks the nodes that can reach the result: all operands of a live node,
/// except the branch of an `if` whose condition is decided the other way.
pub fn liveness(program: &Program, vals: &[Abs]) -> Vec<bool> {
    let nodes = program.nodes();
    let mut live = vec![false; nodes.len()];
    live[program.root().index()] = true;
    for i in (0..nodes.len()).rev() {
        if !live[i] {
            continue;
        }
        match nodes[i].op {
            Op::Select(c, a, b) => {
                live[c.index()] = true;
                let d = match vals[c.index()] {
                    Abs::Cond(t) => t.decided(),
                    _ => None,
                };
                if d != Some(false) {
                    live[a.index()] = true;
                }
                if d != Some(true) {
                    live[b.index()] = true;
                }
            }
            op => {
                for o in op.operands() {
                    live[o.index()] = true;
                }
            }
        }
    }
    live
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reductions_with_a_horizon_are_exact() {
        let r = reduce(Reducer::Sum, 0.0, 1.0, Window::All, Some(50)).unwrap();
        assert_eq!((r.lo, r.hi), (0.0, 50.0));
        let r = reduce(Reducer::Mean, 0.5, 1.0, Window::Late, Some(50)).unwrap();
        assert_eq!((r.lo, r.hi), (0.0, 1.0));
        let r = reduce(Reducer::Max, 0.5, 1.0, Window::Early, Some(2)).unwrap();
        assert_eq!((r.lo, r.hi), (0.0, 0.0), "early of <= 2 steps is empty");
        assert!(reduce(Reducer::Sum, 0.0, 1.0, Window::All, None).is_err());
        let r = reduce(Reducer::Mean, 0.0, 1.0, Window::All, None).unwrap();
        assert!(r.lo == 0.0 && r.hi >= 1.0 && r.hi < 1.0 + 1e-5);
    }
}
