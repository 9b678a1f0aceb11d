//! Normal forms of reward formulas modulo the reward transforms an advantage
//! estimator cannot see.
//!
//! GRPO with group or batch scaling turns rewards into advantages
//! `(r - mean) / (std + eps)`: a reward `f` and `a * f + b` (`a > 0`) give the
//! same advantages up to the estimator's `eps`, so to a search they are one
//! formula. With `scale_rewards = "none"` (`r - mean`) only the offset `b`
//! cancels. [`Invariance`] names which of the two a configured estimator
//! ignores; [`normal_form`] rewrites a [`Program`] into one representative of
//! its class, so two formulas with the same [`NormalForm::key`] train
//! identically (docs/derl-run.md has the proof sketch).
//!
//! The rewriting is the same for every invariance below the root: each
//! maximal linear sub-expression becomes `c1 * t1 + ... + cn * tn + c0` with
//! its terms merged and sorted (`x / 4` and `0.25 * x` are one form, so are
//! `s + m` and `m + s`), constant sub-expressions are folded, products,
//! `min`, `max`, `and`, `or` are flattened and sorted, `a > b` becomes
//! `b < a`. Only the root's linear form is then quotiented: its constant is
//! dropped where offsets are invisible, and its coefficients are divided by
//! the largest magnitude among them where positive scales are (then rounded to
//! 10 significant digits, so `0.2 * s + 0.1 * m` and `0.6 * s + 0.3 * m` meet
//! despite binary rounding).
//!
//! The normal form is sound, not complete: the same key means the same
//! advantages (up to the estimator's `eps` and floating-point reassociation,
//! about an ulp per operation), but some equivalent formulas keep different
//! keys (`min(2 * x, 2 * y)` and `min(x, y)` under scaling). Its text is a
//! formula of the language over the same names, which the checker accepts
//! whenever it accepted the original (`tests/normal_form.rs` holds this on
//! random formulas); its proven range is the original's, mapped by the
//! transform it was normalised by ([`NormalForm::scale`], [`NormalForm::offset`]).

use std::cmp::Ordering;
use std::collections::HashMap;
use std::fmt::Write as _;

use crate::program::{BinOp, CmpOp, Func1, NodeId, Op, Program, Reducer, Window};
use crate::semantics;

/// The reward transforms an advantage estimator is invariant to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Invariance {
    /// `a * r + b` with `a > 0`: GRPO with group or batch scaling, GiGPO's
    /// `mean_std_norm` when its step level sees no discount (`gamma = 1`) or
    /// has weight 0.
    Affine,
    /// `a * r` with `a > 0` only: GiGPO's `mean_std_norm` with `gamma < 1`
    /// (a discounted offset `gamma^k * b` differs between the steps of one
    /// anchor group).
    Scale,
    /// `r + b` only: GRPO with `scale_rewards = "none"`, GiGPO's `mean_norm`
    /// without discount.
    Offset,
    /// None: the formula's own canonical rewriting only (GiGPO's `mean_norm`
    /// with `gamma < 1`, an external trainer whose estimator is unknown).
    Exact,
}

impl Invariance {
    /// Whether positive scales are invisible.
    pub fn scale(self) -> bool {
        matches!(self, Invariance::Affine | Invariance::Scale)
    }

    /// Whether offsets are invisible.
    pub fn offset(self) -> bool {
        matches!(self, Invariance::Affine | Invariance::Offset)
    }

    /// The invariance of GRPO under `scale_rewards` (`group`, `batch`, `none`).
    pub fn of_scale_rewards(scale: &str) -> Option<Invariance> {
        match scale {
            "group" | "batch" => Some(Invariance::Affine),
            "none" => Some(Invariance::Offset),
            _ => None,
        }
    }

    /// Its name in keys and messages.
    pub fn name(self) -> &'static str {
        match self {
            Invariance::Affine => "affine",
            Invariance::Scale => "scale",
            Invariance::Offset => "offset",
            Invariance::Exact => "exact",
        }
    }
}

/// A formula's normal form under an [`Invariance`].
#[derive(Debug, Clone, PartialEq)]
pub struct NormalForm {
    /// The invariance it was taken under.
    pub invariance: Invariance,
    /// The formula as text: a bare expression, or `let`s for shared
    /// sub-expressions and a `reward` item.
    pub text: String,
    /// The original is `scale * normal + offset` (up to rounding): `scale > 0`.
    pub scale: f64,
    /// See [`NormalForm::scale`].
    pub offset: f64,
}

impl NormalForm {
    /// The identity the search reuses scores by: the invariance and the text.
    pub fn key(&self) -> String {
        format!("{}: {}", self.invariance.name(), self.text)
    }

    /// The normal form as a reward file that compiles as `program`'s did
    /// under the domain `implied` (`--domain`): a `use` line for every other
    /// domain its names come from, the file's own declarations, then the
    /// formula (a bare expression when nothing needs declaring). A file that
    /// declares its own names and uses a domain keeps the domain's horizon.
    pub fn source(&self, program: &Program, implied: Option<&str>) -> String {
        let mut head = String::new();
        let mut used: Vec<&str> = Vec::new();
        let domains = program
            .primitives()
            .iter()
            .map(|p| p.domain.as_deref())
            .chain(program.signals().iter().map(|s| s.domain.as_deref()));
        for d in domains.flatten() {
            if Some(d) != implied && !used.contains(&d) {
                used.push(d);
                let _ = writeln!(head, "use {d};");
            }
        }
        let mut local = false;
        for p in program.primitives().iter().filter(|p| p.domain.is_none()) {
            local = true;
            let outcome = if p.outcome { "outcome " } else { "" };
            let (lo, hi) = (p.range.lo, p.range.hi);
            let _ = writeln!(head, "{outcome}primitive {}: [{lo:?}, {hi:?}];", p.name);
        }
        for s in program.signals().iter().filter(|s| s.domain.is_none()) {
            local = true;
            let (lo, hi) = (s.range.lo, s.range.hi);
            let _ = writeln!(head, "signal {}: [{lo:?}, {hi:?}];", s.name);
        }
        if let Some(h) = program.horizon()
            && local
            && used.is_empty()
            && implied.is_none()
        {
            let _ = writeln!(head, "horizon {h};");
        }
        if head.is_empty() {
            return self.text.clone();
        }
        if self.text.ends_with(';') {
            format!("{head}\n{}", self.text)
        } else {
            format!("{head}\nreward {};", self.text)
        }
    }
}

/// The normal form of `program` modulo `invariance`.
pub fn normal_form(program: &Program, invariance: Invariance) -> NormalForm {
    let mut b = Builder::default();
    let mut map: Vec<Id> = Vec::with_capacity(program.nodes().len());
    for node in program.nodes() {
        let id = b.lower(&node.op, &map);
        map.push(id);
    }
    let root = map[program.root().index()];
    let (root, scale, offset) = b.quotient(root, invariance);
    NormalForm {
        invariance,
        text: Printer::new(&b, program).print(root),
        scale,
        offset,
    }
}

/// Index of a term in [`Builder::terms`]; operands have smaller ids.
type Id = usize;

/// A window as a hashable key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Win {
    All,
    Early,
    Mid,
    Late,
    Frac(u64, u64),
}

/// A normalised term. Floats are stored as bits (finite, `-0` as `+0`), so
/// terms hash and compare exactly.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Term {
    Const(u64),
    /// A folded condition; never printed (its users fold it away).
    Bool(bool),
    Prim(u32),
    Reduce(Reducer, u32, Win),
    /// `Σ coef * term + c0`: terms sorted and distinct, coefficients non-zero,
    /// never a bare constant or a single term with coefficient 1 and no offset.
    Lin(Vec<(u64, Id)>, u64),
    /// A product of at least two factors, none constant, sorted.
    Mul(Vec<Id>),
    /// A division by a non-constant denominator.
    Div(Id, Id),
    Call(Func1, Id),
    /// At least two operands, sorted, distinct; at most one constant.
    Min(Vec<Id>),
    Max(Vec<Id>),
    Clamp(Id, Id, Id),
    Pow(Id, u64),
    /// `Lt`, `Le`, `Eq` or `Ne` (`Eq`, `Ne`: operands sorted).
    Cmp(CmpOp, Id, Id),
    And(Vec<Id>),
    Or(Vec<Id>),
    Not(Id),
    Select(Id, Id, Id),
}

impl Term {
    /// The variant's rank, then its scalar fields: the first keys of the order.
    fn scalars(&self) -> (u8, Vec<u64>) {
        match self {
            Term::Const(c) => (0, vec![*c]),
            Term::Bool(v) => (1, vec![u64::from(*v)]),
            Term::Prim(p) => (2, vec![u64::from(*p)]),
            Term::Reduce(r, s, w) => {
                let (wk, a, b) = match *w {
                    Win::All => (0, 0, 0),
                    Win::Early => (1, 0, 0),
                    Win::Mid => (2, 0, 0),
                    Win::Late => (3, 0, 0),
                    Win::Frac(a, b) => (4, a, b),
                };
                (3, vec![*r as u64, u64::from(*s), wk, a, b])
            }
            Term::Lin(ts, c0) => {
                let mut v = vec![ts.len() as u64, *c0];
                v.extend(ts.iter().map(|t| t.0));
                (4, v)
            }
            Term::Mul(xs) => (5, vec![xs.len() as u64]),
            Term::Div(..) => (6, Vec::new()),
            Term::Call(f, _) => (7, vec![*f as u64]),
            Term::Min(xs) => (8, vec![xs.len() as u64]),
            Term::Max(xs) => (9, vec![xs.len() as u64]),
            Term::Clamp(..) => (10, Vec::new()),
            Term::Pow(_, k) => (11, vec![*k]),
            Term::Cmp(op, ..) => (12, vec![*op as u64]),
            Term::And(xs) => (13, vec![xs.len() as u64]),
            Term::Or(xs) => (14, vec![xs.len() as u64]),
            Term::Not(_) => (15, Vec::new()),
            Term::Select(..) => (16, Vec::new()),
        }
    }

    /// Operands, in order.
    fn children(&self) -> Vec<Id> {
        match self {
            Term::Const(_) | Term::Bool(_) | Term::Prim(_) | Term::Reduce(..) => Vec::new(),
            Term::Lin(ts, _) => ts.iter().map(|t| t.1).collect(),
            Term::Mul(xs) | Term::Min(xs) | Term::Max(xs) | Term::And(xs) | Term::Or(xs) => {
                xs.clone()
            }
            Term::Div(a, b) | Term::Cmp(_, a, b) => vec![*a, *b],
            Term::Call(_, a) | Term::Pow(a, _) | Term::Not(a) => vec![*a],
            Term::Clamp(a, b, c) | Term::Select(a, b, c) => vec![*a, *b, *c],
        }
    }

    fn is_condition(&self) -> bool {
        matches!(
            self,
            Term::Bool(_) | Term::Cmp(..) | Term::And(_) | Term::Or(_) | Term::Not(_)
        )
    }
}

/// Float bits with `-0` as `+0`.
fn bits(x: f64) -> u64 {
    if x == 0.0 { 0 } else { x.to_bits() }
}

/// `x` rounded to 10 significant digits: coefficients a division made meet
/// their equals despite binary rounding (`0.1 / 0.2` and `0.3 / 0.6`).
fn snap(x: f64) -> f64 {
    format!("{x:.9e}").parse().unwrap_or(x)
}

/// The hash-consed arena of terms: structurally equal terms are one id.
#[derive(Default)]
struct Builder {
    terms: Vec<Term>,
    ids: HashMap<Term, Id>,
}

impl Builder {
    fn intern(&mut self, t: Term) -> Id {
        if let Some(&id) = self.ids.get(&t) {
            return id;
        }
        let id = self.terms.len();
        self.terms.push(t.clone());
        self.ids.insert(t, id);
        id
    }

    fn konst(&mut self, x: f64) -> Id {
        self.intern(Term::Const(bits(x)))
    }

    fn boolean(&mut self, v: bool) -> Id {
        self.intern(Term::Bool(v))
    }

    fn constant(&self, id: Id) -> Option<f64> {
        match self.terms[id] {
            Term::Const(c) => Some(f64::from_bits(c)),
            _ => None,
        }
    }

    fn truth(&self, id: Id) -> Option<bool> {
        match self.terms[id] {
            Term::Bool(v) => Some(v),
            _ => None,
        }
    }

    /// The total order of terms: variant, scalars, then operands in order
    /// (recursively). Equal terms share an id, so the walk follows one path
    /// down and needs no stack.
    fn order(&self, mut a: Id, mut b: Id) -> Ordering {
        loop {
            if a == b {
                return Ordering::Equal;
            }
            let (ta, tb) = (&self.terms[a], &self.terms[b]);
            let o = ta.scalars().cmp(&tb.scalars());
            if o != Ordering::Equal {
                return o;
            }
            let (ca, cb) = (ta.children(), tb.children());
            match ca.iter().zip(&cb).find(|(x, y)| x != y) {
                Some((&x, &y)) => (a, b) = (x, y),
                None => return ca.len().cmp(&cb.len()),
            }
        }
    }

    fn sort(&self, xs: &mut Vec<Id>, dedup: bool) {
        xs.sort_by(|&x, &y| self.order(x, y));
        if dedup {
            xs.dedup();
        }
    }

    /// `id` as a linear form `(terms, c0)`.
    fn as_lin(&self, id: Id) -> (Vec<(f64, Id)>, f64) {
        match &self.terms[id] {
            Term::Const(c) => (Vec::new(), f64::from_bits(*c)),
            Term::Lin(ts, c0) => (
                ts.iter().map(|&(c, t)| (f64::from_bits(c), t)).collect(),
                f64::from_bits(*c0),
            ),
            _ => (vec![(1.0, id)], 0.0),
        }
    }

    /// The term of a linear form: like terms merged, zero ones dropped, sorted.
    fn lin(&mut self, mut terms: Vec<(f64, Id)>, c0: f64) -> Id {
        terms.sort_by(|x, y| self.order(x.1, y.1));
        let mut merged: Vec<(f64, Id)> = Vec::with_capacity(terms.len());
        for (c, t) in terms {
            match merged.last_mut() {
                Some(last) if last.1 == t => last.0 += c,
                _ => merged.push((c, t)),
            }
        }
        merged.retain(|t| t.0 != 0.0);
        match merged.as_slice() {
            [] => self.konst(c0),
            [(c, t)] if *c == 1.0 && c0 == 0.0 => *t,
            _ => {
                let ts = merged.iter().map(|&(c, t)| (bits(c), t)).collect();
                self.intern(Term::Lin(ts, bits(c0)))
            }
        }
    }

    fn scaled(&mut self, id: Id, k: f64) -> Id {
        let (ts, c0) = self.as_lin(id);
        let ts = ts.into_iter().map(|(c, t)| (c * k, t)).collect();
        self.lin(ts, c0 * k)
    }

    fn add(&mut self, a: Id, b: Id, sign: f64) -> Id {
        let (mut ts, c0) = self.as_lin(a);
        let (tb, cb) = self.as_lin(b);
        ts.extend(tb.into_iter().map(|(c, t)| (sign * c, t)));
        self.lin(ts, c0 + sign * cb)
    }

    /// `id` as `k * rest` when it is one scaled term without offset.
    fn split_scale(&self, id: Id) -> (f64, Id) {
        match &self.terms[id] {
            Term::Lin(ts, 0) if ts.len() == 1 => (f64::from_bits(ts[0].0), ts[0].1),
            _ => (1.0, id),
        }
    }

    /// A constant result, when it is finite; `None` leaves the operation be.
    fn folded(&mut self, x: f64) -> Option<Id> {
        x.is_finite().then(|| self.konst(x))
    }

    /// The normalised term of one IR operation over already lowered operands.
    fn lower(&mut self, op: &Op, map: &[Id]) -> Id {
        let m = |n: NodeId| map[n.index()];
        match *op {
            Op::Const(c) => self.konst(c),
            Op::Primitive(p) => self.intern(Term::Prim(p)),
            Op::Reduce { op, signal, window } => {
                let w = match window {
                    Window::All => Win::All,
                    Window::Early => Win::Early,
                    Window::Mid => Win::Mid,
                    Window::Late => Win::Late,
                    Window::Frac(a, b) => Win::Frac(bits(a), bits(b)),
                };
                self.intern(Term::Reduce(op, signal, w))
            }
            Op::Neg(a) => self.scaled(m(a), -1.0),
            Op::Binary(BinOp::Add, a, b) => self.add(m(a), m(b), 1.0),
            Op::Binary(BinOp::Sub, a, b) => self.add(m(a), m(b), -1.0),
            Op::Binary(BinOp::Mul, a, b) => self.mul(m(a), m(b)),
            Op::Binary(BinOp::Div, a, b) => self.div(m(a), m(b)),
            Op::Call1(f, a) => self.call(f, m(a)),
            Op::Min(a, b) => self.extremum(m(a), m(b), true),
            Op::Max(a, b) => self.extremum(m(a), m(b), false),
            Op::Clamp(x, lo, hi) => {
                let (x, lo, hi) = (m(x), m(lo), m(hi));
                match (self.constant(x), self.constant(lo), self.constant(hi)) {
                    (Some(a), Some(b), Some(c)) => self
                        .folded(semantics::clamp(a, b, c))
                        .unwrap_or_else(|| self.intern(Term::Clamp(x, lo, hi))),
                    _ => self.intern(Term::Clamp(x, lo, hi)),
                }
            }
            Op::Pow(a, k) => {
                let a = m(a);
                match self
                    .constant(a)
                    .and_then(|x| self.folded(semantics::pow(x, k)))
                {
                    Some(id) => id,
                    None => self.intern(Term::Pow(a, bits(k))),
                }
            }
            Op::Compare(op, a, b) => self.compare(op, m(a), m(b)),
            Op::And(a, b) => self.junction(m(a), m(b), true),
            Op::Or(a, b) => self.junction(m(a), m(b), false),
            Op::Not(a) => {
                let a = m(a);
                match (&self.terms[a], self.truth(a)) {
                    (_, Some(v)) => self.boolean(!v),
                    (Term::Not(inner), _) => *inner,
                    _ => self.intern(Term::Not(a)),
                }
            }
            Op::Select(c, a, b) => self.select(m(c), m(a), m(b)),
        }
    }

    fn mul(&mut self, a: Id, b: Id) -> Id {
        match (self.constant(a), self.constant(b)) {
            (Some(x), Some(y)) => {
                return self
                    .folded(x * y)
                    .unwrap_or_else(|| self.intern(Term::Mul(vec![a, b])));
            }
            (Some(x), None) => return self.scaled(b, x),
            (None, Some(y)) => return self.scaled(a, y),
            (None, None) => {}
        }
        let (ka, a) = self.split_scale(a);
        let (kb, b) = self.split_scale(b);
        let mut factors = Vec::new();
        for x in [a, b] {
            match &self.terms[x] {
                Term::Mul(xs) => factors.extend(xs.iter().copied()),
                _ => factors.push(x),
            }
        }
        self.sort(&mut factors, false);
        let product = self.intern(Term::Mul(factors));
        self.scaled(product, ka * kb)
    }

    fn div(&mut self, a: Id, b: Id) -> Id {
        if let Some(y) = self.constant(b) {
            if let Some(x) = self.constant(a)
                && let Some(id) = self.folded(x / y)
            {
                return id;
            }
            let r = 1.0 / y;
            // A reciprocal that does not exist leaves the division as written
            // (the checker has already refused such a formula).
            if r.is_finite() && r != 0.0 {
                return self.scaled(a, r);
            }
            return self.intern(Term::Div(a, b));
        }
        let (k, a) = self.split_scale(a);
        let q = self.intern(Term::Div(a, b));
        self.scaled(q, k)
    }

    fn call(&mut self, f: Func1, a: Id) -> Id {
        if let Some(x) = self.constant(a) {
            let y = match f {
                Func1::Abs => x.abs(),
                Func1::Exp => x.exp(),
                Func1::Log => x.ln(),
                Func1::Sqrt => x.sqrt(),
                Func1::Tanh => x.tanh(),
                Func1::Sigmoid => semantics::sigmoid(x),
            };
            if let Some(id) = self.folded(y) {
                return id;
            }
        }
        self.intern(Term::Call(f, a))
    }

    /// `min` (`is_min`) or `max`: flattened, constants folded into one, sorted.
    fn extremum(&mut self, a: Id, b: Id, is_min: bool) -> Id {
        let pick = |x: f64, y: f64| {
            if is_min {
                semantics::min(x, y)
            } else {
                semantics::max(x, y)
            }
        };
        let mut xs = Vec::new();
        let mut konst: Option<f64> = None;
        for x in [a, b] {
            let flat = match (&self.terms[x], is_min) {
                (Term::Min(ys), true) | (Term::Max(ys), false) => ys.clone(),
                _ => vec![x],
            };
            for y in flat {
                match self.constant(y) {
                    Some(c) => konst = Some(konst.map_or(c, |k| pick(k, c))),
                    None => xs.push(y),
                }
            }
        }
        if let Some(c) = konst {
            xs.push(self.konst(c));
        }
        self.sort(&mut xs, true);
        match xs.as_slice() {
            [x] => *x,
            _ if is_min => self.intern(Term::Min(xs)),
            _ => self.intern(Term::Max(xs)),
        }
    }

    fn compare(&mut self, op: CmpOp, a: Id, b: Id) -> Id {
        if let (Some(x), Some(y)) = (self.constant(a), self.constant(b)) {
            let v = match op {
                CmpOp::Lt => x < y,
                CmpOp::Le => x <= y,
                CmpOp::Gt => x > y,
                CmpOp::Ge => x >= y,
                CmpOp::Eq => x == y,
                CmpOp::Ne => x != y,
            };
            return self.boolean(v);
        }
        let (op, a, b) = match op {
            CmpOp::Gt => (CmpOp::Lt, b, a),
            CmpOp::Ge => (CmpOp::Le, b, a),
            CmpOp::Eq | CmpOp::Ne if self.order(b, a) == Ordering::Less => (op, b, a),
            _ => (op, a, b),
        };
        self.intern(Term::Cmp(op, a, b))
    }

    /// `and` (`is_and`) or `or`: flattened, constant truths folded, sorted.
    fn junction(&mut self, a: Id, b: Id, is_and: bool) -> Id {
        let mut xs = Vec::new();
        for x in [a, b] {
            let flat = match (&self.terms[x], is_and) {
                (Term::And(ys), true) | (Term::Or(ys), false) => ys.clone(),
                _ => vec![x],
            };
            for y in flat {
                match self.truth(y) {
                    // `false and p` is false; `true or p` is true.
                    Some(v) if v != is_and => return self.boolean(v),
                    Some(_) => {}
                    None => xs.push(y),
                }
            }
        }
        self.sort(&mut xs, true);
        match xs.as_slice() {
            [] => self.boolean(is_and),
            [x] => *x,
            _ if is_and => self.intern(Term::And(xs)),
            _ => self.intern(Term::Or(xs)),
        }
    }

    fn select(&mut self, c: Id, a: Id, b: Id) -> Id {
        if let Some(v) = self.truth(c) {
            return if v { a } else { b };
        }
        if a == b {
            return a;
        }
        match self.terms[c] {
            Term::Not(inner) => self.intern(Term::Select(inner, b, a)),
            _ => self.intern(Term::Select(c, a, b)),
        }
    }

    /// The root's linear form quotiented by `inv`: `(root, scale, offset)`
    /// with the original `scale * root + offset`.
    fn quotient(&mut self, root: Id, inv: Invariance) -> (Id, f64, f64) {
        let (ts, c0) = self.as_lin(root);
        let (c0, offset) = if inv.offset() { (0.0, c0) } else { (c0, 0.0) };
        if !inv.scale() {
            return (self.lin(ts, c0), 1.0, offset);
        }
        let m = ts.iter().map(|t| t.0.abs()).fold(0.0, f64::max);
        let m = if m > 0.0 { m } else { c0.abs() };
        let normal: Vec<(f64, Id)> = ts.iter().map(|&(c, t)| (snap(c / m), t)).collect();
        let n0 = snap(c0 / m);
        if !(m > 0.0 && n0.is_finite() && normal.iter().all(|t| t.0.is_finite())) {
            // A zero reward, or one whose scaled offset would overflow: as is.
            return (self.lin(ts, c0), 1.0, offset);
        }
        (self.lin(normal, n0), m, offset)
    }
}

/// Precedence levels of the grammar's ladder, loosest first.
const IF: u8 = 0;
const OR: u8 = 1;
const AND: u8 = 2;
const NOT: u8 = 3;
const CMP: u8 = 4;
const SUM: u8 = 5;
const PRODUCT: u8 = 6;
const UNARY: u8 = 7;
const ATOM: u8 = 8;

/// Prints terms as reward-language text, bottom-up (no recursion): a term
/// used more than once becomes a `let`.
struct Printer<'a> {
    b: &'a Builder,
    program: &'a Program,
}

impl<'a> Printer<'a> {
    fn new(b: &'a Builder, program: &'a Program) -> Printer<'a> {
        Printer { b, program }
    }

    fn print(&self, root: Id) -> String {
        let n = root + 1;
        // Uses of every term reachable from the root (operands have smaller ids).
        let mut uses = vec![0usize; n];
        uses[root] = 1;
        for id in (0..n).rev() {
            if uses[id] > 0 {
                for c in self.b.terms[id].children() {
                    uses[c] += 1;
                }
            }
        }
        let taken: Vec<&str> = self
            .program
            .primitives()
            .iter()
            .map(|p| p.name.as_str())
            .chain(self.program.signals().iter().map(|s| s.name.as_str()))
            .collect();
        let mut prefix = String::from("_");
        while taken.iter().any(|t| t.starts_with(&prefix)) {
            prefix.push('_');
        }
        let mut text: Vec<Option<(String, u8)>> = vec![None; n];
        let mut lets = String::new();
        let mut count = 0;
        for id in 0..n {
            if uses[id] == 0 {
                continue;
            }
            let t = &self.b.terms[id];
            let (s, level) = self.term(t, &text);
            let leaf = t.children().is_empty();
            text[id] = if id != root && uses[id] > 1 && !leaf && !t.is_condition() {
                count += 1;
                let name = format!("{prefix}{count}");
                let _ = writeln!(lets, "let {name} = {s};");
                Some((name, ATOM))
            } else {
                Some((s, level))
            };
        }
        let body = text[root].take().map(|t| t.0).unwrap_or_default();
        if lets.is_empty() {
            body
        } else {
            format!("{lets}reward {body};")
        }
    }

    /// The text of `t` and its level, over its operands' texts.
    fn term(&self, t: &Term, text: &[Option<(String, u8)>]) -> (String, u8) {
        let at = |id: Id, min: u8| {
            let (s, level) = text[id].as_ref().expect("operands print first");
            if *level >= min {
                s.clone()
            } else {
                format!("({s})")
            }
        };
        let list = |xs: &[Id]| xs.iter().map(|&x| at(x, IF)).collect::<Vec<_>>().join(", ");
        let joined = |xs: &[Id], sep: &str, min: u8| {
            xs.iter().map(|&x| at(x, min)).collect::<Vec<_>>().join(sep)
        };
        match t {
            Term::Const(c) => {
                let x = f64::from_bits(*c);
                if x < 0.0 {
                    (format!("-{:?}", -x), UNARY)
                } else {
                    (format!("{x:?}"), ATOM)
                }
            }
            // Never reached: a folded condition is folded away by its user.
            Term::Bool(v) => (if *v { "0 == 0" } else { "0 != 0" }.into(), CMP),
            Term::Prim(p) => (self.program.primitives()[*p as usize].name.clone(), ATOM),
            Term::Reduce(r, s, w) => {
                let w = match *w {
                    Win::All => "all".to_string(),
                    Win::Early => "early".to_string(),
                    Win::Mid => "mid".to_string(),
                    Win::Late => "late".to_string(),
                    Win::Frac(a, b) => {
                        format!("frac({:?}, {:?})", f64::from_bits(a), f64::from_bits(b))
                    }
                };
                let name = &self.program.signals()[*s as usize].name;
                (format!("{}({name}, {w})", r.name()), ATOM)
            }
            Term::Lin(ts, c0) => (self.lin(ts, f64::from_bits(*c0), &at), SUM),
            Term::Mul(xs) => (joined(xs, " * ", UNARY), PRODUCT),
            Term::Div(a, b) => (format!("{} / {}", at(*a, PRODUCT), at(*b, UNARY)), PRODUCT),
            Term::Call(f, a) => (format!("{}({})", f.name(), at(*a, IF)), ATOM),
            Term::Min(xs) => (format!("min({})", list(xs)), ATOM),
            Term::Max(xs) => (format!("max({})", list(xs)), ATOM),
            Term::Clamp(a, b, c) => (format!("clamp({})", list(&[*a, *b, *c])), ATOM),
            Term::Pow(a, k) => (
                format!("pow({}, {:?})", at(*a, IF), f64::from_bits(*k)),
                ATOM,
            ),
            Term::Cmp(op, a, b) => (
                format!("{} {} {}", at(*a, SUM), op.symbol(), at(*b, SUM)),
                CMP,
            ),
            Term::And(xs) => (joined(xs, " and ", NOT), AND),
            Term::Or(xs) => (joined(xs, " or ", AND), OR),
            Term::Not(a) => (format!("not {}", at(*a, CMP)), NOT),
            Term::Select(c, a, b) => (
                format!("if {} then {} else {}", at(*c, OR), at(*a, IF), at(*b, IF)),
                IF,
            ),
        }
    }

    /// `c1 * t1 - c2 * t2 + c0`: a coefficient of magnitude 1 is left out.
    fn lin(&self, ts: &[(u64, Id)], c0: f64, at: &dyn Fn(Id, u8) -> String) -> String {
        let mut s = String::new();
        for (k, &(c, t)) in ts.iter().enumerate() {
            let c = f64::from_bits(c);
            let sign = match (k, c < 0.0) {
                (0, true) => "-",
                (0, false) => "",
                (_, true) => " - ",
                (_, false) => " + ",
            };
            s.push_str(sign);
            if c.abs() == 1.0 {
                s.push_str(&at(t, UNARY));
            } else {
                let _ = write!(s, "{:?} * {}", c.abs(), at(t, UNARY));
            }
        }
        if c0 != 0.0 {
            let _ = write!(s, " {} {:?}", if c0 < 0.0 { "-" } else { "+" }, c0.abs());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Options, SourceFile, compile};

    fn program(text: &str, domain: &str) -> Program {
        let options = Options {
            domain: Some(domain.into()),
            ..Default::default()
        };
        let c = compile(&SourceFile::new("t.drl", text), &options);
        assert!(!c.has_errors(), "{text}: {:?}", c.diagnostics);
        c.program.expect("a reward")
    }

    fn normal(text: &str, inv: Invariance) -> NormalForm {
        normal_form(&program(text, "household"), inv)
    }

    fn key(text: &str, inv: Invariance) -> String {
        normal(text, inv).key()
    }

    const S: &str = "mean(subgoal, all)";

    /// The three formulas: one under group/batch scaling; under
    /// `scale_rewards = "none"` only the offset apart ones meet.
    #[test]
    fn positive_affine_maps_meet_where_the_estimator_is_blind_to_them() {
        let a = format!("0.2 * {S} + 0.1 * steps_used");
        let b = format!("0.6 * {S} + 0.3 * steps_used");
        let c = format!("0.6 * {S} + 0.3 * steps_used + 1");
        let affine = key(&a, Invariance::Affine);
        assert_eq!(affine, key(&b, Invariance::Affine));
        assert_eq!(affine, key(&c, Invariance::Affine));
        assert_eq!(
            normal(&a, Invariance::Affine).text,
            "0.5 * steps_used + mean(subgoal, all)"
        );
        assert_ne!(key(&a, Invariance::Offset), key(&b, Invariance::Offset));
        assert_eq!(key(&b, Invariance::Offset), key(&c, Invariance::Offset));
        assert_eq!(key(&a, Invariance::Scale), key(&b, Invariance::Scale));
        assert_ne!(key(&b, Invariance::Scale), key(&c, Invariance::Scale));
        assert_ne!(key(&a, Invariance::Exact), key(&b, Invariance::Exact));
        // The transform is recorded: b = 0.6 * normal + 0 (scale 0.6).
        let n = normal(&c, Invariance::Affine);
        assert!((n.scale - 0.6).abs() < 1e-15 && n.offset == 1.0, "{n:?}");
    }

    #[test]
    fn a_negative_scale_is_another_formula() {
        assert_ne!(
            key("success", Invariance::Affine),
            key("-success", Invariance::Affine)
        );
        assert_eq!(
            key("-success", Invariance::Affine),
            key("-3 * success + 2", Invariance::Affine)
        );
        assert_eq!(normal("1 - success", Invariance::Affine).text, "-success");
    }

    /// Rewrites that hold under every invariance, `Exact` included.
    #[test]
    fn one_form_for_one_function() {
        let same = [
            ("success / 4", "0.25 * success"),
            ("success + steps_used", "steps_used + success"),
            ("min(success, steps_used)", "min(steps_used, success)"),
            (
                "max(success, max(steps_used, 1))",
                "max(1, steps_used, success)",
            ),
            (
                "if success > steps_used then 1 else 0",
                "if steps_used < success then 1 else 0",
            ),
            (
                "success * 2 * steps_used",
                "steps_used * (success + success)",
            ),
            (
                "success - (steps_used - success)",
                "2 * success - steps_used",
            ),
            ("exp(0) * success + 2 * 3", "success + 6"),
            ("if 1 < 2 then success else steps_used", "success"),
            (
                "if not (success > 0.5) then 1 else steps_used",
                "if 0.5 < success then steps_used else 1",
            ),
        ];
        for (a, b) in same {
            assert_eq!(
                key(a, Invariance::Exact),
                key(b, Invariance::Exact),
                "{a} vs {b}"
            );
        }
        assert_eq!(
            normal("success / 4", Invariance::Exact).text,
            "0.25 * success"
        );
        assert_ne!(
            key("success", Invariance::Exact),
            key("success + 1", Invariance::Exact)
        );
    }

    /// A constant reward is no signal under offsets; under scale only its
    /// sign survives.
    #[test]
    fn constants() {
        assert_eq!(normal("3", Invariance::Affine).text, "0.0");
        assert_eq!(normal("3", Invariance::Scale).text, "1.0");
        assert_eq!(normal("-3", Invariance::Scale).text, "-1.0");
        assert_eq!(normal("3", Invariance::Exact).text, "3.0");
        assert_eq!(normal("0", Invariance::Scale).text, "0.0");
    }

    /// Shared sub-expressions print once, as `let`s; the text compiles again
    /// to the same normal form.
    #[test]
    fn shared_terms_become_lets_and_the_text_is_a_fixed_point() {
        let text =
            format!("let a = sqrt({S} + steps_used);\nreward 2 * a * a + min(a, success) + 1;");
        let n = normal(&text, Invariance::Affine);
        assert!(n.text.starts_with("let _1 = sqrt("), "{}", n.text);
        assert!(n.text.ends_with(';'), "{}", n.text);
        let again = normal_form(&program(&n.text, "household"), Invariance::Affine);
        assert_eq!(again.text, n.text);
        assert_eq!((again.scale, again.offset), (1.0, 0.0));
    }

    /// A file with its own `use` and declarations prints as a file that
    /// compiles alone; under `--domain` the bare expression suffices.
    #[test]
    fn the_source_compiles_as_the_original_did() {
        let bare = program("0.5 * success + 2", "household");
        let n = normal_form(&bare, Invariance::Affine);
        assert_eq!(n.source(&bare, Some("household")), "success");
        assert_eq!(n.source(&bare, None), "use household;\n\nreward success;");
        let text = "horizon 5;\noutcome primitive ok: [0, 1];\nsignal s: [-1, 2];\n\
                    reward 3 * sum(s, all) + ok;";
        let c = compile(&SourceFile::new("own.drl", text), &Options::default());
        let own = c.program.expect("a reward");
        let n = normal_form(&own, Invariance::Affine);
        let src = n.source(&own, None);
        assert_eq!(
            src,
            "outcome primitive ok: [0.0, 1.0];\nsignal s: [-1.0, 2.0];\nhorizon 5;\n\n\
             reward 0.3333333333 * ok + sum(s, all);"
        );
        let again = compile(&SourceFile::new("n.drl", &src), &Options::default());
        assert!(!again.has_errors(), "{src}: {:?}", again.diagnostics);
    }

    #[test]
    fn invariance_of_grpo_scaling() {
        assert_eq!(
            Invariance::of_scale_rewards("group"),
            Some(Invariance::Affine)
        );
        assert_eq!(
            Invariance::of_scale_rewards("batch"),
            Some(Invariance::Affine)
        );
        assert_eq!(
            Invariance::of_scale_rewards("none"),
            Some(Invariance::Offset)
        );
        assert_eq!(Invariance::of_scale_rewards("x"), None);
        assert!(Invariance::Scale.scale() && !Invariance::Scale.offset());
    }
}
