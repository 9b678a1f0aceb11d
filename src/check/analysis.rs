//! The interval analysis proper: one abstract value per node, in topological
//! order, and the errors that make a formula unsafe.
//!
//! The abstract value of a number-valued node is an [`Interval`] enclosing every
//! f64 the interpreter can compute there for inputs inside the declared ranges
//! (see `interval.rs` for why the enclosures are sound). A condition is a
//! [`Tri`]: which of true/false it can take. A node whose value cannot be
//! bounded (it can be NaN or infinite) is [`Abs::Bad`], with the fault recorded
//! at that node; users of a `Bad` node are `Bad` without a new fault, so each
//! problem is reported once, where it starts.
//!
//! Three refinements make the enclosures tighter without losing soundness:
//!
//! - **Value numbers.** Nodes that apply one operation to the same values
//!   compute the same f64, so they share a number (`canon`): `x * x` is a
//!   square, `x - x` is 0, `x / x` is 1, and a condition narrows every
//!   occurrence of what it reads.
//! - **Contexts.** Each branch of an `if` whose condition is undecided is
//!   analysed again, in a *context* where the condition's overrides hold
//!   (`narrow.rs`): only the nodes of the branch that read a narrowed value are
//!   recomputed. Errors are reported only at nodes *live* in some context: the
//!   interpreter evaluates every node, but a NaN in a branch that is not taken
//!   never reaches the result.
//! - **Subdivision.** An input the reward reads along several paths (`g * (1 -
//!   g)`) loses the link between its occurrences. The input box is split along
//!   such inputs, best first, and the reward's range is the hull over the
//!   pieces; a formula whose errors vanish on every piece is accepted. The
//!   pieces cover the box, so this is as sound as one run.
//!
//! Every node value this module reports ([`Analysis::vals`]) is the hull over
//! the contexts and pieces where the node is live: an enclosure of the node's
//! value on every trajectory on which it can affect the result, which is what
//! the derivatives and lints need.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::diag::Diagnostic;
use crate::program::{BinOp, CmpOp, Func1, NodeId, Op, Program, Window};

use super::fmt::{bound, interval as show, num};
use super::interval::Interval;
use super::narrow::{self, Overrides};
use super::reduce::reduce;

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

    const ANY: Tri = Tri { t: true, f: true };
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

    fn tri(self) -> Tri {
        match self {
            Abs::Cond(t) => t,
            // A condition over an unbounded operand: anything goes (the
            // operand's error is reported on its own).
            _ => Tri::ANY,
        }
    }

    /// The least value holding both.
    fn join(self, o: Abs) -> Abs {
        match (self, o) {
            (Abs::Num(a), Abs::Num(b)) => Abs::Num(a.hull(b)),
            (Abs::Cond(a), Abs::Cond(b)) => Abs::Cond(Tri {
                t: a.t || b.t,
                f: a.f || b.f,
            }),
            _ => Abs::Bad,
        }
    }

    /// Both hold (two sound enclosures of one value).
    fn meet(self, o: Abs) -> Abs {
        match (self, o) {
            (Abs::Num(a), Abs::Num(b)) => a.meet(b).map_or(self, Abs::Num),
            (Abs::Cond(a), Abs::Cond(b)) if (a.t && b.t) || (a.f && b.f) => Abs::Cond(Tri {
                t: a.t && b.t,
                f: a.f && b.f,
            }),
            (Abs::Bad, x) | (x, Abs::Bad) => x,
            _ => self,
        }
    }
}

/// Why a node has no finite enclosure (turned into a diagnostic at the end).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    /// A `sum` without a horizon.
    UnboundedSum,
    /// The result can exceed the largest f64.
    Overflow,
    /// The denominator's range contains 0.
    DivByZero(Interval),
    /// `exp` of this range can overflow.
    ExpOverflow(Interval),
    /// `log` of this range reaches 0 or below.
    LogDomain(Interval),
    /// `sqrt` of this range goes below 0.
    SqrtDomain(Interval),
    /// A fractional power of this range goes below 0.
    PowNegativeBase(Interval),
    /// A negative power of this range reaches 0.
    PowPole(Interval),
}

/// Where a narrowed branch let the witness search look: an input and a value
/// at the edge of its narrowed range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Threshold {
    /// Primitive `i` at this value.
    Primitive(usize, f64),
    /// Signal `s` with every step at this value.
    Signal(usize, f64),
}

/// The result of one run of the analysis.
#[derive(Debug, Clone)]
pub struct Analysis {
    /// One abstract value per node: the hull over every context and piece
    /// where the node is live (dead nodes keep their unnarrowed value).
    pub vals: Vec<Abs>,
    /// Whether each node can reach the result.
    pub live: Vec<bool>,
    /// Errors at live nodes, in node order.
    pub errors: Vec<Diagnostic>,
    /// The reward's range, when it was bounded.
    pub range: Option<Interval>,
    /// Edges of narrowed ranges, for the witness search.
    pub thresholds: Vec<Threshold>,
}

impl Analysis {
    /// The root's interval, when it was bounded.
    pub fn root(&self, _program: &Program) -> Option<Interval> {
        self.range
    }
}

/// Which ends of the reward's range subdivision should tighten.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ends {
    /// Both.
    Both,
    /// The lower bound only.
    Lo,
    /// The upper bound only.
    Hi,
    /// Neither: no subdivision, unless errors call for it.
    Neither,
}

/// Most splits of the input box per run (each costs two runs).
const MAX_SPLITS: usize = 32;
/// Node evaluations the splits of one run may spend, all pieces together.
const SPLIT_WORK: usize = 480;
/// Deepest nesting of narrowed `if`s (deeper ones take the hull of their
/// branches without narrowing).
const MAX_CONTEXT_DEPTH: u32 = 24;
/// "No sub-context": a branch analysed in its parent's context.
const NONE: u32 = u32::MAX;

/// A multiplicative hasher for value-numbering keys (a few integers each):
/// the checker runs on every compile, and SipHash's resistance to chosen
/// keys buys nothing for keys the program's own structure determines.
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }

    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }

    fn write_u32(&mut self, x: u32) {
        self.write_u64(u64::from(x));
    }

    fn write_u8(&mut self, x: u8) {
        self.write_u64(u64::from(x));
    }

    fn write_usize(&mut self, x: usize) {
        self.write_u64(x as u64);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// Maps keyed by value-numbering keys or node numbers.
type KeyMap<K, V> = HashMap<K, V, BuildHasherDefault<KeyHasher>>;

/// A node's value-numbering key (see [`key`]).
type Key = (u8, [u32; 3], [u64; 2]);

/// Value numbering's table: open addressing over one allocation, each slot
/// the first node with a key (plus one; 0 is empty). Every node is looked
/// up once and inserted at most once, so the table never grows past half
/// full; a general hash map's growth and control bytes cost more than the
/// lookups on the checker's few-dozen-node programs.
struct Numbering {
    slots: Vec<u32>,
    /// Each distinct key, with the first node that has it.
    keys: Vec<(Key, u32)>,
}

impl Numbering {
    fn new(nodes: usize) -> Self {
        Numbering {
            slots: vec![0; (2 * nodes).next_power_of_two().max(2)],
            keys: Vec::with_capacity(nodes),
        }
    }

    /// The first node with key `k`; node `i` when none before it has.
    fn number(&mut self, k: Key, i: u32) -> u32 {
        let mut h = KeyHasher::default();
        std::hash::Hash::hash(&k, &mut h);
        let mask = self.slots.len() - 1;
        // The top bits: a multiplicative hash mixes every input bit there.
        let mut at = (h.finish() >> (64 - self.slots.len().trailing_zeros())) as usize;
        loop {
            match self.slots[at] {
                0 => {
                    self.keys.push((k, i));
                    self.slots[at] = self.keys.len() as u32;
                    return i;
                }
                s if self.keys[s as usize - 1].0 == k => return self.keys[s as usize - 1].1,
                _ => at = (at + 1) & mask,
            }
        }
    }
}

/// The operands of `op` that count as separate paths: `x * x`, `x - x` and
/// `x / x` are exact and read their operand once.
fn path_operands(op: Op, canon: &[u32]) -> impl Iterator<Item = NodeId> {
    let mut out = [None; 3];
    match op {
        Op::Binary(_, a, b) if canon[a.index()] == canon[b.index()] => out[0] = Some(a),
        _ => {
            for (slot, o) in out.iter_mut().zip(op.operands()) {
                *slot = Some(o);
            }
        }
    }
    out.into_iter().flatten()
}

/// Runs the analysis over one program, reusing what depends only on the
/// program (value numbers, the reductions' enclosures) across runs with
/// different primitive ranges.
#[derive(Debug, Clone)]
pub struct Analyzer<'p> {
    program: &'p Program,
    /// Per node: its value number (the first node computing the same value).
    canon: Vec<u32>,
    /// Per node: the input it reads (primitive `p` is input `p`, each
    /// distinct reduction an input after the primitives), or `NONE`.
    input_of: Vec<u32>,
    /// Per input: its enclosure (`None`: a `sum` without a horizon).
    inputs: Vec<Option<Interval>>,
    /// Per reduction input: its signal.
    input_signal: Vec<usize>,
    /// Per node: its pin slot (see [`Analyzer::pinned`]), or `NONE`.
    pin_of: Vec<u32>,
    /// Per pin slot (numbered after the inputs): the node whose value a piece
    /// of the box may pin to a sub-range. These are computed values the
    /// reward reads along more than one path (a `let r` in `r * (1 - r)`).
    pinned: Vec<usize>,
    /// Box slots (inputs, then pins) read along more than one path: the
    /// subdivision candidates.
    repeated: Vec<usize>,
    /// The program has an `if` (else one context is all there is).
    has_select: bool,
    /// Per box slot, in a program without `if`: the nodes whose value can
    /// change when only that slot's range does (those reading it, directly
    /// or through their operands), in node order; empty for the slots never
    /// split. A half of a piece re-analyses only these.
    dirty: Vec<Vec<u32>>,
}

/// A node's value-numbering key: its operation with operands replaced by
/// their value numbers and floats by their bits.
fn key(op: &Op, canon: &[u32]) -> Key {
    let c = |id: NodeId| canon[id.index()];
    let w = |w: Window| match w {
        Window::All => (0, 0, 0),
        Window::Early => (1, 0, 0),
        Window::Mid => (2, 0, 0),
        Window::Late => (3, 0, 0),
        Window::Frac(a, b) => (4, a.to_bits(), b.to_bits()),
    };
    match *op {
        Op::Const(x) => (0, [0; 3], [x.to_bits(), 0]),
        Op::Primitive(p) => (1, [p, 0, 0], [0; 2]),
        Op::Reduce { op, signal, window } => {
            let (t, a, b) = w(window);
            (2, [signal, op as u32, t], [a, b])
        }
        Op::Neg(a) => (3, [c(a), 0, 0], [0; 2]),
        Op::Binary(o, a, b) => (4, [c(a), c(b), o as u32], [0; 2]),
        Op::Call1(f, a) => (5, [c(a), f as u32, 0], [0; 2]),
        Op::Min(a, b) => (6, [c(a), c(b), 0], [0; 2]),
        Op::Max(a, b) => (7, [c(a), c(b), 0], [0; 2]),
        Op::Clamp(a, b, d) => (8, [c(a), c(b), c(d)], [0; 2]),
        Op::Pow(a, k) => (9, [c(a), 0, 0], [k.to_bits(), 0]),
        Op::Compare(o, a, b) => (10, [c(a), c(b), o as u32], [0; 2]),
        Op::And(a, b) => (11, [c(a), c(b), 0], [0; 2]),
        Op::Or(a, b) => (12, [c(a), c(b), 0], [0; 2]),
        Op::Not(a) => (13, [c(a), 0, 0], [0; 2]),
        Op::Select(a, b, d) => (14, [c(a), c(b), c(d)], [0; 2]),
    }
}

/// Every node's interval from its operands' (not `if`s, which need contexts).
/// Inlined: returned through memory, the value is read back in pieces the
/// stores did not write, which stalls the loop on store forwarding.
#[inline(always)]
fn transfer(
    an: &Analyzer<'_>,
    i: usize,
    vals: &[Abs],
    inputs: &[Option<Interval>],
) -> Result<Abs, Fault> {
    let program = an.program;
    let num = |id: NodeId| vals[id.index()].num();
    let same = |a: NodeId, b: NodeId| an.canon[a.index()] == an.canon[b.index()];
    let fin = |r: Interval| {
        if r.is_finite() {
            Ok(Abs::Num(r))
        } else {
            Err(Fault::Overflow)
        }
    };
    Ok(match program.nodes()[i].op {
        Op::Const(c) => Abs::Num(Interval::point(c)),
        Op::Primitive(_) | Op::Reduce { .. } => match inputs[an.input_of[i] as usize] {
            Some(r) => Abs::Num(r),
            None => return Err(Fault::UnboundedSum),
        },
        Op::Neg(a) => num(a).map_or(Abs::Bad, |a| Abs::Num(-a)),
        Op::Binary(op, a, b) => {
            let (Some(x), Some(y)) = (num(a), num(b)) else {
                return Ok(Abs::Bad);
            };
            match op {
                BinOp::Add => fin(x + y)?,
                // fl(x - x) = +0 and fl(x / x) = 1 for every finite x (x != 0).
                BinOp::Sub if same(a, b) => Abs::Num(Interval::point(0.0)),
                BinOp::Sub => fin(x - y)?,
                BinOp::Mul if same(a, b) => fin(x.square())?,
                BinOp::Mul => fin(x * y)?,
                BinOp::Div if y.contains_zero() => return Err(Fault::DivByZero(y)),
                BinOp::Div if same(a, b) => Abs::Num(Interval::point(1.0)),
                BinOp::Div => {
                    let q = x / y;
                    // A share of a sum it is part of: x / (x + y + ...) with
                    // every term of one sign lies in [0, 1] (each partial sum
                    // is at least |x| in magnitude, by monotone rounding).
                    let nonneg = x.lo >= 0.0;
                    if (nonneg || x.hi <= 0.0) && part_of(an, vals, b, a, nonneg, 0) {
                        Abs::Num(q.meet(Interval::new(0.0, 1.0)).unwrap_or(q))
                    } else {
                        fin(q)?
                    }
                }
            }
        }
        Op::Call1(f, a) => {
            let Some(x) = num(a) else {
                return Ok(Abs::Bad);
            };
            match f {
                Func1::Abs => Abs::Num(x.abs()),
                Func1::Exp => {
                    let r = x.exp();
                    if !r.is_finite() {
                        return Err(Fault::ExpOverflow(x));
                    }
                    Abs::Num(r)
                }
                Func1::Log if x.lo <= 0.0 => return Err(Fault::LogDomain(x)),
                Func1::Log => fin(x.ln())?,
                Func1::Sqrt if x.lo < 0.0 => return Err(Fault::SqrtDomain(x)),
                Func1::Sqrt => Abs::Num(x.sqrt()),
                Func1::Tanh => Abs::Num(x.tanh()),
                Func1::Sigmoid => Abs::Num(x.sigmoid()),
            }
        }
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
            // powf(x, 0) = 1 for every x, NaN included.
            _ if k == 0.0 => Abs::Num(Interval::point(1.0)),
            None => Abs::Bad,
            Some(x) if k.fract() != 0.0 && x.lo < 0.0 => return Err(Fault::PowNegativeBase(x)),
            Some(x) if k < 0.0 && x.contains_zero() => return Err(Fault::PowPole(x)),
            Some(x) => fin(x.powf(k))?,
        },
        Op::Compare(op, a, b) => match (num(a), num(b)) {
            (Some(x), Some(y)) => Abs::Cond(compare(op, x, y)),
            _ => Abs::Cond(Tri::ANY),
        },
        Op::And(a, b) => {
            let (p, q) = (vals[a.index()].tri(), vals[b.index()].tri());
            Abs::Cond(Tri {
                t: p.t && q.t,
                f: p.f || q.f,
            })
        }
        Op::Or(a, b) => {
            let (p, q) = (vals[a.index()].tri(), vals[b.index()].tri());
            Abs::Cond(Tri {
                t: p.t || q.t,
                f: p.f && q.f,
            })
        }
        Op::Not(a) => {
            let p = vals[a.index()].tri();
            Abs::Cond(Tri { t: p.f, f: p.t })
        }
        Op::Select(..) => unreachable!("`if` is evaluated by its context"),
    })
}

/// True when `sum` is `part` plus terms of `part`'s sign (`nonneg`), summed
/// left to right in any order: then `|fl(sum)| >= |part|`.
fn part_of(
    an: &Analyzer<'_>,
    vals: &[Abs],
    sum: NodeId,
    part: NodeId,
    nonneg: bool,
    depth: u32,
) -> bool {
    if an.canon[sum.index()] == an.canon[part.index()] {
        return true;
    }
    if depth > 16 {
        return false;
    }
    let signed = |id: NodeId| {
        vals[id.index()]
            .num()
            .is_some_and(|v| if nonneg { v.lo >= 0.0 } else { v.hi <= 0.0 })
    };
    match an.program.node(sum).op {
        Op::Binary(BinOp::Add, p, q) => {
            (signed(q) && part_of(an, vals, p, part, nonneg, depth + 1))
                || (signed(p) && part_of(an, vals, q, part, nonneg, depth + 1))
        }
        _ => false,
    }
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

/// One context's per-node state.
#[derive(Debug, Clone)]
struct State {
    vals: Vec<Abs>,
    fault: Vec<Option<Fault>>,
    /// Per `if`: the sub-context each branch was analysed in (an index into
    /// [`Run::lists`]), or [`NONE`] when it was analysed here.
    sub: Vec<[u32; 2]>,
}

/// The result of analysing one input box.
#[derive(Debug, Clone)]
struct BoxResult {
    inputs: Vec<Option<Interval>>,
    root: Abs,
    /// Faults at live nodes (node, fault), in node order, one per node.
    faults: Vec<(u32, Fault)>,
    /// Per node: the hull over the contexts where it is live, or its
    /// unnarrowed value where it is never live.
    vals: Vec<Abs>,
    /// Per node: its value in the top context, a bound for every trajectory
    /// of the box (empty: the same as `vals`, as in a program without `if`).
    plain: Vec<Abs>,
    /// Per node: live in some context (`None`: every node is, as in a
    /// program without `if`).
    live: Option<Vec<bool>>,
    /// No trajectory is in this piece (a pin cannot hold).
    empty: bool,
    /// Node evaluations spent.
    work: usize,
    thresholds: Vec<Threshold>,
}

/// One analysis of one input box.
struct Run<'a, 'p> {
    an: &'a Analyzer<'p>,
    inputs: &'a [Option<Interval>],
    /// Faults found live in each sub-context (already flattened).
    lists: Vec<Vec<(u32, Fault)>>,
    merged: Vec<Option<Abs>>,
    work: usize,
    limit: usize,
    depth: u32,
    thresholds: Vec<Threshold>,
    /// A pin of the box cannot hold in the top context: no trajectory is in
    /// this piece.
    empty: bool,
}

impl Run<'_, '_> {
    fn eval_node(&mut self, i: usize, st: &mut State) {
        self.work += 1;
        if let Op::Select(c, a, b) = self.an.program.nodes()[i].op {
            let v = self.select(st, c.index(), a.index(), b.index(), i);
            st.vals[i] = self.pinned(i, v);
            st.fault[i] = None;
            return;
        }
        match transfer(self.an, i, &st.vals, self.inputs) {
            Ok(v) => {
                st.vals[i] = self.pinned(i, v);
                st.fault[i] = None;
            }
            Err(f) => {
                st.vals[i] = Abs::Bad;
                st.fault[i] = Some(f);
            }
        }
    }

    /// `v` met with the box's pin of node `i`. In a sub-context a pin that
    /// cannot hold is ignored (sound, if loose); in the top context it
    /// empties the piece.
    fn pinned(&mut self, i: usize, v: Abs) -> Abs {
        match self.an.pin(i, v, self.inputs) {
            Some(p) => p,
            None => {
                if self.depth == 0 {
                    self.empty = true;
                }
                v
            }
        }
    }

    /// `if c then a else b` at node `i`.
    fn select(&mut self, st: &mut State, c: usize, a: usize, b: usize, i: usize) -> Abs {
        st.sub[i] = [NONE; 2];
        match st.vals[c].tri().decided() {
            Some(true) => return st.vals[a],
            Some(false) => return st.vals[b],
            None => {}
        }
        if self.work >= self.limit || self.depth >= MAX_CONTEXT_DEPTH {
            return st.vals[a].join(st.vals[b]);
        }
        // Per branch: its value, or `None` when no trajectory takes it.
        let mut out = [None, None];
        for (k, (branch, truth)) in [(a, true), (b, false)].into_iter().enumerate() {
            let view = narrow::View {
                program: self.an.program,
                canon: &self.an.canon,
                vals: &st.vals,
            };
            out[k] = match narrow::narrow(&view, NodeId(c as u32), truth) {
                None => None,
                Some(env) if env.is_empty() => Some(st.vals[branch]),
                Some(env) => {
                    self.record_thresholds(&env);
                    match self.sub_context(st, &env, branch) {
                        Sub::Infeasible => None,
                        Sub::Same => Some(st.vals[branch]),
                        Sub::Narrowed(v, list) => {
                            st.sub[i][k] = list;
                            Some(v)
                        }
                    }
                }
            };
        }
        match out {
            [Some(x), Some(y)] => x.join(y),
            [Some(x), None] => {
                st.vals[c] = Abs::Cond(Tri { t: true, f: false });
                x
            }
            [None, Some(y)] => {
                st.vals[c] = Abs::Cond(Tri { t: false, f: true });
                y
            }
            // Neither branch is possible: this context itself is not, so
            // any sound value does.
            [None, None] => st.vals[a].join(st.vals[b]),
        }
    }

    fn record_thresholds(&mut self, env: &Overrides) {
        for &(canon, r) in env {
            let input = self.an.input_of[canon as usize];
            if input == NONE {
                continue;
            }
            let p = self.an.program.primitives().len();
            for x in [r.lo, r.hi] {
                let t = if (input as usize) < p {
                    Threshold::Primitive(input as usize, x)
                } else {
                    Threshold::Signal(self.an.input_signal[input as usize - p], x)
                };
                if self.thresholds.len() < 64 && !self.thresholds.contains(&t) {
                    self.thresholds.push(t);
                }
            }
        }
    }

    /// Re-analyses the nodes of `root`'s cone that read an overridden value.
    fn sub_context(&mut self, parent: &State, env: &Overrides, root: usize) -> Sub {
        let nodes = self.an.program.nodes();
        let canon = &self.an.canon;
        let over = |j: usize| env.iter().find(|(c, _)| *c == canon[j]).map(|(_, r)| *r);
        let Some(first) = (0..=root).find(|&j| over(j).is_some()) else {
            return Sub::Same;
        };
        let len = root + 1 - first;
        let mut cone = vec![false; len];
        cone[len - 1] = true;
        for j in (first..=root).rev() {
            if cone[j - first] {
                for o in nodes[j].op.operands() {
                    if o.index() >= first {
                        cone[o.index() - first] = true;
                    }
                }
            }
        }
        let mut dirty = vec![false; len];
        let mut st: Option<State> = None;
        self.depth += 1;
        for j in first..=root {
            if !cone[j - first] {
                continue;
            }
            let o = over(j);
            let d = o.is_some()
                || nodes[j]
                    .op
                    .operands()
                    .any(|x| x.index() >= first && dirty[x.index() - first]);
            if !d {
                continue;
            }
            dirty[j - first] = true;
            let st = st.get_or_insert_with(|| {
                self.work += parent.vals.len();
                parent.clone()
            });
            self.eval_node(j, st);
            if let Some(r) = o
                && let Abs::Num(v) = st.vals[j]
            {
                match v.meet(r) {
                    Some(m) => st.vals[j] = Abs::Num(m),
                    None => {
                        self.depth -= 1;
                        return Sub::Infeasible;
                    }
                }
            }
        }
        self.depth -= 1;
        let Some(st) = st else { return Sub::Same };
        if !dirty[len - 1] {
            return Sub::Same;
        }
        let list = self.collect(&st, root);
        self.lists.push(list);
        Sub::Narrowed(st.vals[root], (self.lists.len() - 1) as u32)
    }

    /// Marks what is live from `root` in `st`, merges the live values and
    /// returns the faults at live nodes, those of sub-contexts included.
    fn collect(&mut self, st: &State, root: usize) -> Vec<(u32, Fault)> {
        let nodes = self.an.program.nodes();
        let mut live = vec![false; root + 1];
        live[root] = true;
        let mut out = Vec::new();
        for j in (0..=root).rev() {
            if !live[j] {
                continue;
            }
            let v = st.vals[j];
            self.merged[j] = Some(self.merged[j].map_or(v, |m| m.join(v)));
            if let Some(f) = st.fault[j] {
                out.push((j as u32, f));
            }
            match nodes[j].op {
                Op::Select(c, a, b) => {
                    live[c.index()] = true;
                    let t = st.vals[c.index()].tri();
                    for (k, (branch, possible)) in [(a, t.t), (b, t.f)].into_iter().enumerate() {
                        if !possible {
                            continue;
                        }
                        match st.sub[j][k] {
                            NONE => live[branch.index()] = true,
                            l => out.extend_from_slice(&self.lists[l as usize]),
                        }
                    }
                }
                op => {
                    for o in op.operands() {
                        live[o.index()] = true;
                    }
                }
            }
        }
        out
    }
}

/// What re-analysing a branch under overrides gave.
enum Sub {
    /// No trajectory takes the branch.
    Infeasible,
    /// Nothing in the branch reads an overridden value.
    Same,
    /// The branch's value, and its faults' list.
    Narrowed(Abs, u32),
}

impl<'p> Analyzer<'p> {
    /// Prepares the analysis of `program`.
    pub fn new(program: &'p Program) -> Self {
        let nodes = program.nodes();
        let mut canon = Vec::with_capacity(nodes.len());
        let mut numbers = Numbering::new(nodes.len());
        let mut input_of = vec![NONE; nodes.len()];
        let mut inputs: Vec<Option<Interval>> = program
            .primitives()
            .iter()
            .map(|p| Some(Interval::new(p.range.lo, p.range.hi)))
            .collect();
        let mut input_signal = Vec::new();
        let mut reduce_inputs: KeyMap<u32, u32> = KeyMap::default();
        for (i, n) in nodes.iter().enumerate() {
            let c = numbers.number(key(&n.op, &canon), i as u32);
            canon.push(c);
            match n.op {
                Op::Primitive(q) => input_of[i] = q,
                Op::Reduce { op, signal, window } => {
                    input_of[i] = *reduce_inputs.entry(c).or_insert_with(|| {
                        let r = program.signals()[signal as usize].range;
                        inputs.push(reduce(op, r.lo, r.hi, window, program.horizon()));
                        input_signal.push(signal as usize);
                        (inputs.len() - 1) as u32
                    });
                }
                _ => {}
            }
        }
        // Paths from the root to each node: an input read along two or more
        // paths is a subdivision candidate. (`x * x`, `x - x`, `x / x` are
        // exact and count as one path.)
        let mut paths = vec![0u32; nodes.len()];
        paths[program.root().index()] = 1;
        for i in (0..nodes.len()).rev() {
            let pi = paths[i];
            if pi == 0 {
                continue;
            }
            for o in path_operands(nodes[i].op, &canon) {
                paths[o.index()] = paths[o.index()].saturating_add(pi);
            }
        }
        let mut per_input = vec![0u32; inputs.len()];
        for (i, &inp) in input_of.iter().enumerate() {
            if inp != NONE {
                per_input[inp as usize] = per_input[inp as usize].saturating_add(paths[i]);
            }
        }
        let mut repeated: Vec<usize> = (0..inputs.len())
            .filter(|&k| per_input[k] >= 2 && inputs[k].is_some_and(|r| !r.is_point()))
            .collect();
        // Computed values the reward reads from two or more places (direct
        // uses, summed over the nodes of one value number, by distinct users
        // that reach the root): where the link between occurrences is lost.
        // Conditions are not numbers; `x * x` and the like count once.
        let mut per_value = vec![0u32; nodes.len()];
        for (i, n) in nodes.iter().enumerate() {
            if paths[i] == 0 {
                continue;
            }
            for o in path_operands(n.op, &canon) {
                let c = canon[o.index()] as usize;
                per_value[c] = per_value[c].saturating_add(1);
            }
        }
        let mut pin_of = vec![NONE; nodes.len()];
        let mut pinned = Vec::new();
        for (c, &n) in per_value.iter().enumerate() {
            let op = nodes[c].op;
            let computed = !matches!(op, Op::Const(_) | Op::Primitive(_) | Op::Reduce { .. })
                && !op.is_condition();
            if n >= 2 && computed && c != program.root().index() {
                let slot = (inputs.len() + pinned.len()) as u32;
                pinned.push(c);
                repeated.push(slot as usize);
            }
        }
        if !pinned.is_empty() {
            for (i, &c) in canon.iter().enumerate() {
                if let Some(k) = pinned.iter().position(|&p| p == c as usize) {
                    pin_of[i] = (inputs.len() + k) as u32;
                }
            }
        }
        let has_select = nodes.iter().any(|n| matches!(n.op, Op::Select(..)));
        let mut dirty = vec![Vec::new(); inputs.len() + pinned.len()];
        if !has_select {
            let mut reads = vec![false; nodes.len()];
            for &k in &repeated {
                reads.fill(false);
                for (i, n) in nodes.iter().enumerate() {
                    reads[i] = input_of[i] as usize == k
                        || pin_of[i] as usize == k
                        || n.op.operands().any(|o| reads[o.index()]);
                    if reads[i] {
                        dirty[k].push(i as u32);
                    }
                }
            }
        }
        Analyzer {
            program,
            canon,
            input_of,
            inputs,
            input_signal,
            pin_of,
            pinned,
            repeated,
            has_select,
            dirty,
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

    /// Value numbers: nodes with one number compute one value.
    pub fn canon(&self) -> &[u32] {
        &self.canon
    }

    /// Analyses the program with primitive `i` ranging over `prims[i]`.
    pub fn run(&self, prims: &[Interval]) -> Analysis {
        self.run_with(prims, Ends::Both)
    }

    /// Like [`Analyzer::run`], tightening only the given ends of the range.
    pub fn run_with(&self, prims: &[Interval], ends: Ends) -> Analysis {
        let mut inputs = self.inputs.clone();
        for (slot, p) in inputs.iter_mut().zip(prims) {
            *slot = Some(*p);
        }
        inputs.resize(self.inputs.len() + self.pinned.len(), None);
        let limit = 32 * self.program.nodes().len() + 4_096;
        let whole = self.eval_box(inputs, limit);
        let leaves = self.subdivide(&whole, limit, ends);
        self.finish(whole, leaves)
    }

    fn eval_box(&self, inputs: Vec<Option<Interval>>, limit: usize) -> BoxResult {
        let n = self.program.nodes().len();
        if !self.has_select {
            // Without `if`, every node is live in the one context: a plain
            // forward pass.
            let mut vals = Vec::with_capacity(n);
            let mut faults = Vec::new();
            let mut empty = false;
            for i in 0..n {
                match transfer(self, i, &vals, &inputs) {
                    Ok(v) => match self.pin(i, v, &inputs) {
                        Some(v) => vals.push(v),
                        None => {
                            empty = true;
                            vals.push(v);
                        }
                    },
                    Err(f) => {
                        vals.push(Abs::Bad);
                        faults.push((i as u32, f));
                    }
                }
            }
            return BoxResult {
                root: vals[self.program.root().index()],
                plain: Vec::new(),
                inputs,
                faults,
                vals,
                live: None,
                work: n,
                thresholds: Vec::new(),
                empty,
            };
        }
        let (merged, work, thresholds, faults, st, empty) = {
            let mut run = Run {
                an: self,
                inputs: &inputs,
                lists: Vec::new(),
                merged: vec![None; n],
                work: 0,
                limit,
                depth: 0,
                thresholds: Vec::new(),
                empty: false,
            };
            let mut st = State {
                vals: vec![Abs::Bad; n],
                fault: vec![None; n],
                sub: vec![[NONE; 2]; n],
            };
            for i in 0..n {
                run.eval_node(i, &mut st);
            }
            let mut faults = run.collect(&st, self.program.root().index());
            faults.sort_by_key(|(j, _)| *j);
            faults.dedup_by_key(|(j, _)| *j);
            (run.merged, run.work, run.thresholds, faults, st, run.empty)
        };
        let live = merged.iter().map(Option::is_some).collect();
        let root = st.vals[self.program.root().index()];
        let vals = merged
            .iter()
            .zip(&st.vals)
            .map(|(m, v)| m.unwrap_or(*v))
            .collect();
        BoxResult {
            root,
            inputs,
            faults,
            vals,
            plain: st.vals,
            live: Some(live),
            work,
            thresholds,
            empty,
        }
    }

    /// Splits the box along repeated inputs, best first: the piece with
    /// faults, else (alternating) the piece with the lowest lower bound or the
    /// highest upper bound. Returns the pieces (empty: no split was made).
    fn subdivide(&self, whole: &BoxResult, limit: usize, ends: Ends) -> Vec<BoxResult> {
        if self.repeated.is_empty() {
            return Vec::new();
        }
        let splits = MAX_SPLITS.min(SPLIT_WORK / (2 * whole.work.max(1)));
        if splits == 0 || (ends == Ends::Neither && whole.faults.is_empty()) {
            return Vec::new();
        }
        let mut leaves: Vec<BoxResult> = Vec::with_capacity(splits + 1);
        // Pieces no longer needed, whose buffers the next halves reuse.
        let mut spare: Vec<BoxResult> = Vec::with_capacity(2 * splits + 2);
        // Emptied lists of halves, reused by the next split.
        let mut bufs: Vec<Vec<BoxResult>> = Vec::new();
        let lo_of = |b: &BoxResult| b.root.num().map_or(f64::NEG_INFINITY, |r| r.lo);
        let hi_of = |b: &BoxResult| b.root.num().map_or(f64::INFINITY, |r| r.hi);
        // A side where splitting the piece with the extreme bound moved that
        // piece's bound by less than 1% of the range's width three times in a
        // row is left alone: further splits are not worth their time.
        let mut stale = [0u8; 2];
        let width = |leaves: &[BoxResult]| {
            let lo = leaves.iter().map(lo_of).fold(f64::INFINITY, f64::min);
            let hi = leaves.iter().map(hi_of).fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        };
        for step in 0..splits {
            // Which side this split tightens (`None`: it removes faults).
            let mut side = None;
            // `None`: the whole box (the first split).
            let pick = if leaves.is_empty() {
                None
            } else if let Some(k) = leaves.iter().position(|l| !l.faults.is_empty()) {
                Some(k)
            } else {
                let by_lo = match ends {
                    Ends::Lo => true,
                    Ends::Hi => false,
                    Ends::Both if stale[0] >= 3 => false,
                    Ends::Both if stale[1] >= 3 => true,
                    Ends::Both => step % 2 == 1,
                    // The errors are gone: that is all that was asked.
                    Ends::Neither => break,
                };
                if stale[usize::from(!by_lo)] >= 3 {
                    break;
                }
                side = Some(usize::from(!by_lo));
                let key = |l: &BoxResult| if by_lo { lo_of(l) } else { -hi_of(l) };
                (0..leaves.len()).min_by(|&x, &y| key(&leaves[x]).total_cmp(&key(&leaves[y])))
            };
            let piece = match pick {
                None => whole,
                Some(k) => &leaves[k],
            };
            let candidates = self.split_vars(piece, whole);
            if candidates.iter().all(Option::is_none) {
                break;
            }
            // With a computed value and an input to split, try both and keep
            // the better halves.
            let mut best: Option<(Vec<BoxResult>, f64)> = None;
            for (var, r) in candidates.into_iter().flatten() {
                let mut halves = bufs.pop().unwrap_or_default();
                self.halves(piece, var, r, limit, &mut spare, &mut halves);
                let (lo, hi) = width(&halves);
                let faulty = halves.iter().filter(|h| !h.faults.is_empty()).count();
                let score = match side {
                    Some(0) => -lo,
                    Some(_) => hi,
                    None => faulty as f64 * 1e300 + (hi - lo),
                };
                if best.as_ref().is_none_or(|(_, s)| score < *s) {
                    if let Some((mut old, _)) = best.replace((halves, score)) {
                        spare.append(&mut old);
                        bufs.push(old);
                    }
                } else {
                    spare.append(&mut halves);
                    bufs.push(halves);
                }
            }
            let mut halves = best.expect("a candidate").0;
            let whole_width = width(&leaves);
            let before = pick.map(|k| (lo_of(&leaves[k]), hi_of(&leaves[k])));
            if let Some(k) = pick {
                spare.push(leaves.swap_remove(k));
            }
            let pushed = halves.len();
            leaves.append(&mut halves);
            bufs.push(halves);
            if leaves.is_empty() {
                break; // cannot happen: the halves cover the piece
            }
            if let (Some(side), Some(before)) = (side, before) {
                let after = width(&leaves[leaves.len() - pushed..]);
                let moved = if side == 0 {
                    after.0 - before.0
                } else {
                    before.1 - after.1
                };
                if moved < 0.01 * (whole_width.1 - whole_width.0) {
                    stale[side] += 1;
                } else {
                    stale[side] = 0;
                }
            }
        }
        leaves
    }

    /// `v` met with the pin of node `i` in `bx`; `None` when they are
    /// disjoint.
    fn pin(&self, i: usize, v: Abs, bx: &[Option<Interval>]) -> Option<Abs> {
        let slot = self.pin_of[i];
        if slot == NONE {
            return Some(v);
        }
        match (bx[slot as usize], v) {
            (Some(p), Abs::Num(x)) => x.meet(p).map(Abs::Num),
            _ => Some(v),
        }
    }

    /// Slot `k`'s range in piece `b`: an input's, or a pinned node's value.
    fn slot_range(&self, b: &BoxResult, k: usize) -> Option<Interval> {
        if k < self.inputs.len() {
            return b.inputs[k];
        }
        let node = self.pinned[k - self.inputs.len()];
        let plain = if b.plain.is_empty() {
            &b.vals
        } else {
            &b.plain
        };
        b.inputs[k].or_else(|| plain[node].num())
    }

    /// The halves of `piece` split at the middle of slot `var`'s range
    /// `r`, analysed, into `out`; the empty ones are dropped. Pieces in
    /// `spare` lend their buffers.
    fn halves(
        &self,
        piece: &BoxResult,
        var: usize,
        r: Interval,
        limit: usize,
        spare: &mut Vec<BoxResult>,
        out: &mut Vec<BoxResult>,
    ) {
        let mid = r.lo + (r.hi - r.lo) / 2.0;
        for half in [Interval::new(r.lo, mid), Interval::new(mid, r.hi)] {
            let b = if self.has_select {
                let mut inputs = piece.inputs.clone();
                inputs[var] = Some(half);
                self.eval_box(inputs, limit)
            } else {
                self.reeval_box(piece, var, half, spare.pop())
            };
            if b.empty {
                spare.push(b);
            } else {
                out.push(b);
            }
        }
    }

    /// [`Analyzer::eval_box`] of `parent`'s box with slot `var` narrowed to
    /// `range`, in a program without `if` (`reuse` lends its buffers): the
    /// nodes that do not read `var` keep `parent`'s values and faults (a
    /// forward pass would compute them again from the same operands), the
    /// others are computed again in node order. The result is the forward
    /// pass's.
    fn reeval_box(
        &self,
        parent: &BoxResult,
        var: usize,
        range: Interval,
        reuse: Option<BoxResult>,
    ) -> BoxResult {
        let dirty = &self.dirty[var];
        let (mut inputs, mut vals, mut faults) = match reuse {
            Some(b) => (b.inputs, b.vals, b.faults),
            None => (Vec::new(), Vec::new(), Vec::new()),
        };
        inputs.clone_from(&parent.inputs);
        inputs[var] = Some(range);
        vals.clone_from(&parent.vals);
        faults.clear();
        let mut empty = false;
        for &j in dirty {
            let i = j as usize;
            match transfer(self, i, &vals, &inputs) {
                Ok(v) => match self.pin(i, v, &inputs) {
                    Some(v) => vals[i] = v,
                    None => {
                        empty = true;
                        vals[i] = v;
                    }
                },
                Err(f) => {
                    vals[i] = Abs::Bad;
                    faults.push((j, f));
                }
            }
        }
        if !parent.faults.is_empty() {
            faults.extend(
                parent
                    .faults
                    .iter()
                    .filter(|(j, _)| dirty.binary_search(j).is_err()),
            );
            faults.sort_by_key(|(j, _)| *j);
        }
        BoxResult {
            root: vals[self.program.root().index()],
            plain: Vec::new(),
            inputs,
            faults,
            vals,
            live: None,
            work: parent.work,
            thresholds: Vec::new(),
            empty,
        }
    }

    /// The repeated slots to split piece `b` along: the input and the
    /// computed value whose ranges are widest relative to the whole box's
    /// (at most one of each).
    fn split_vars(&self, b: &BoxResult, whole: &BoxResult) -> [Option<(usize, Interval)>; 2] {
        // [computed value, input]: values first, so they win ties below.
        let mut best: [Option<(usize, Interval, f64)>; 2] = [None, None];
        for &k in &self.repeated {
            let (Some(now), Some(all)) = (self.slot_range(b, k), self.slot_range(whole, k)) else {
                continue;
            };
            if !(now.lo < now.hi && now.lo + (now.hi - now.lo) / 2.0 > now.lo) {
                continue;
            }
            let w = all.hi - all.lo;
            let rel = if w > 0.0 && w.is_finite() {
                (now.hi - now.lo) / w
            } else {
                0.0
            };
            let kind = usize::from(k < self.inputs.len());
            if best[kind].is_none_or(|(_, _, r)| rel > r) {
                best[kind] = Some((k, now, rel));
            }
        }
        best.map(|b| b.map(|(k, r, _)| (k, r)))
    }

    /// Combines the whole box and its pieces into the result.
    fn finish(&self, whole: BoxResult, leaves: Vec<BoxResult>) -> Analysis {
        let n = self.program.nodes().len();
        let is_live = |b: &BoxResult, i: usize| b.live.as_ref().is_none_or(|l| l[i]);
        let mut live: Vec<bool> = (0..n).map(|i| is_live(&whole, i)).collect();
        let mut vals = whole.vals.clone();
        let thresholds = whole.thresholds.clone();
        if leaves.is_empty() {
            let range = if whole.faults.is_empty() {
                whole.root.num()
            } else {
                None
            };
            return Analysis {
                errors: self.diagnostics(&whole.faults),
                vals,
                live,
                range,
                thresholds,
            };
        }
        if leaves.iter().any(|l| !l.faults.is_empty()) {
            // The errors that survive subdivision: the whole box's message
            // where it has one (its ranges are the user's), else the piece's.
            let mut faults: Vec<(u32, Fault)> = Vec::new();
            for l in &leaves {
                for &(j, f) in &l.faults {
                    if faults.iter().any(|(k, _)| *k == j) {
                        continue;
                    }
                    let f = whole
                        .faults
                        .iter()
                        .find(|(k, _)| *k == j)
                        .map_or(f, |w| w.1);
                    faults.push((j, f));
                }
            }
            faults.sort_by_key(|(j, _)| *j);
            return Analysis {
                errors: self.diagnostics(&faults),
                vals,
                live,
                range: None,
                thresholds,
            };
        }
        // Every piece is bounded: the hull of the pieces, met with the whole
        // box where that was bounded too.
        let mut range: Option<Interval> = None;
        let mut merged: Vec<Option<Abs>> = vec![None; n];
        for l in &leaves {
            let r = l.root.num().expect("a piece without faults is bounded");
            range = Some(range.map_or(r, |x| x.hull(r)));
            for (i, m) in merged.iter_mut().enumerate() {
                if is_live(l, i) {
                    let v = l.vals[i];
                    *m = Some(m.map_or(v, |m| m.join(v)));
                }
            }
        }
        for i in 0..n {
            live[i] = merged[i].is_some();
            if let Some(m) = merged[i] {
                vals[i] = if is_live(&whole, i) {
                    m.meet(whole.vals[i])
                } else {
                    m
                };
            }
        }
        let range = match (range, whole.root.num()) {
            (Some(r), Some(w)) if whole.faults.is_empty() => r.meet(w).or(Some(r)),
            (r, _) => r,
        };
        Analysis {
            vals,
            live,
            errors: Vec::new(),
            range,
            thresholds,
        }
    }

    /// The diagnostic of each fault.
    fn diagnostics(&self, faults: &[(u32, Fault)]) -> Vec<Diagnostic> {
        faults
            .iter()
            .map(|&(i, f)| self.diagnostic(i as usize, f))
            .collect()
    }

    fn diagnostic(&self, i: usize, f: Fault) -> Diagnostic {
        let program = self.program;
        let node = program.nodes()[i];
        let span = node.span;
        let span_of = |id: NodeId| program.node(id).span;
        let operand = || {
            node.op
                .operands()
                .next()
                .expect("the fault's node has an operand")
        };
        match f {
            Fault::UnboundedSum => {
                let Op::Reduce { op, signal, .. } = node.op else {
                    unreachable!("an unbounded sum is a reduction")
                };
                let s = &program.signals()[signal as usize];
                Diagnostic::error(
                    "unbounded",
                    span,
                    format!(
                        "`{}` of `{}` has no bound: the domain declares no horizon",
                        op.name(),
                        s.name
                    ),
                )
                .with_label(format!(
                    "a sum over arbitrarily many steps in {}",
                    show(Interval::new(s.range.lo, s.range.hi))
                ))
                .with_help(format!(
                    "use `mean({}, ...)` instead, or declare `horizon N;` in the domain",
                    s.name
                ))
            }
            Fault::Overflow => Diagnostic::error(
                "unbounded",
                span,
                "this can overflow to infinity",
            )
            .with_label("the result can exceed the largest f64 (about 1.8e308)")
            .with_help(
                "scale the operands down, or bound them with `clamp(x, lo, hi)` or `min`/`max`",
            ),
            Fault::DivByZero(y) => {
                let Op::Binary(BinOp::Div, _, b) = node.op else {
                    unreachable!("a division by zero is a division")
                };
                Diagnostic::error("div-by-zero", span_of(b), "the denominator can be 0")
                    .with_label(format!("this ranges over {}, which contains 0", show(y)))
                    .with_secondary(span, "in this division")
                    .with_help("keep the denominator away from 0, e.g. `x / (y + 0.01)` or `x / max(y, 0.01)`")
            }
            Fault::ExpOverflow(x) => Diagnostic::error(
                "exp-overflow",
                span_of(operand()),
                "`exp` of this can overflow to infinity",
            )
            .with_label(format!(
                "this can be {}, and exp overflows above 709.78 (range {})",
                bound(x.hi),
                show(x)
            ))
            .with_secondary(span, "in this `exp`")
            .with_help(
                "bound the argument, e.g. `exp(min(x, 20))`, or use `sigmoid(x)` or `tanh(x)`",
            ),
            Fault::LogDomain(x) => Diagnostic::error(
                "log-domain",
                span_of(operand()),
                "`log` of this can be undefined",
            )
            .with_label(format!(
                "this ranges over {}; log is {} there",
                show(x),
                if x.lo < 0.0 {
                    "NaN below 0"
                } else {
                    "-inf at 0"
                }
            ))
            .with_secondary(span, "in this `log`")
            .with_help("keep the argument positive, e.g. `log(x + 1e-6)` or `log(max(x, 1e-6))`"),
            Fault::SqrtDomain(x) => Diagnostic::error(
                "sqrt-domain",
                span_of(operand()),
                "`sqrt` of this can be NaN",
            )
            .with_label(format!("this ranges over {}, which goes below 0", show(x)))
            .with_secondary(span, "in this `sqrt`")
            .with_help("keep the argument non-negative, e.g. `sqrt(max(x, 0))` or `sqrt(abs(x))`"),
            Fault::PowNegativeBase(x) | Fault::PowPole(x) => {
                let Op::Pow(_, k) = node.op else {
                    unreachable!("a pow-domain fault is a power")
                };
                let d = Diagnostic::error(
                    "pow-domain",
                    span_of(operand()),
                    if matches!(f, Fault::PowPole(_)) {
                        format!("`pow(x, {})` at 0 is infinite", num(k))
                    } else {
                        format!("`pow(x, {})` of a negative base is NaN", num(k))
                    },
                );
                if matches!(f, Fault::PowPole(_)) {
                    d.with_label(format!("this ranges over {}, which contains 0", show(x)))
                        .with_secondary(span, "in this `pow`")
                        .with_help(format!(
                            "keep the base away from 0, e.g. `pow(x + 0.01, {})`",
                            num(k)
                        ))
                } else {
                    d.with_label(format!("this ranges over {}, which goes below 0", show(x)))
                        .with_secondary(span, "in this `pow`")
                        .with_help(format!(
                            "keep the base non-negative, e.g. `pow(max(x, 0), {})` or `pow(abs(x), {})`",
                            num(k),
                            num(k)
                        ))
                }
            }
        }
    }
}

/// True when the reduction reads no step on any allowed trajectory.
pub fn reduction_is_empty(program: &Program, window: Window) -> bool {
    super::reduce::always_empty(window, program.horizon())
}
