//! Concrete trajectories ("witnesses") and a small search over them.
//!
//! The interval analysis over-approximates, so a lint that claims something
//! *can happen* (`hackable`, `veto`, `anti-aligned`) must show it happening: the
//! search proposes concrete in-range trajectories, and the reference
//! interpreter, run on a validated one-trajectory batch, decides. The search is
//! a coordinate ascent over a few candidate values per input (the range
//! endpoints, 0, the midpoint, and the program's constants that fall inside
//! the range), over trajectory lengths, and over whole segments of steps
//! between window boundaries (so `mean(s, late)` can be pushed up while
//! `mean(s, early)` is pushed down). It is a heuristic: when it finds nothing,
//! the lint stays silent.

use std::fmt::Write as _;

use crate::batch::{BatchBuf, BatchView};
use crate::interp;
use crate::program::{Op, Program, Window};
use crate::semantics;

use super::analysis::Threshold;
use super::fmt::num;

/// One trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// One value per primitive.
    pub prims: Vec<f64>,
    /// Per signal, one value per step (all the same length).
    pub signals: Vec<Vec<f64>>,
}

impl Point {
    /// Number of steps.
    pub fn steps(&self) -> usize {
        self.signals.first().map_or(0, Vec::len)
    }

    fn set_steps(&mut self, t: usize, fill: &[f64]) {
        for (s, f) in self.signals.iter_mut().zip(fill) {
            s.resize(t, *f);
        }
    }

    /// `name = value` for every primitive, and every signal the program reads,
    /// steps run-length encoded.
    pub fn describe(&self, program: &Program) -> String {
        let mut s = String::new();
        for (p, v) in program.primitives().iter().zip(&self.prims) {
            if !s.is_empty() {
                s.push_str(", ");
            }
            s.push_str(&p.name);
            s.push_str(" = ");
            s.push_str(&num(*v));
        }
        if program.uses_signals() {
            let _ = write!(s, "; {} steps", self.steps());
            for (i, sig) in program.signals().iter().enumerate() {
                let used = program
                    .nodes()
                    .iter()
                    .any(|n| matches!(n.op, Op::Reduce { signal, .. } if signal as usize == i));
                if !used || self.steps() == 0 {
                    continue;
                }
                let _ = write!(s, "; {} = [", sig.name);
                let vals = &self.signals[i];
                let mut j = 0;
                let mut first = true;
                while j < vals.len() {
                    let mut k = j;
                    while k < vals.len() && vals[k] == vals[j] {
                        k += 1;
                    }
                    if !first {
                        s.push_str(", ");
                    }
                    first = false;
                    let _ = write!(s, "{} × {}", num(vals[j]), k - j);
                    j = k;
                }
                s.push(']');
            }
        }
        s
    }
}

/// Evaluates points with the reference interpreter.
#[derive(Debug)]
pub struct Evaluator<'p> {
    program: &'p Program,
    scratch: Vec<f64>,
    /// Evaluations left before the search gives up (bounds the checker's time).
    pub budget: usize,
}

impl<'p> Evaluator<'p> {
    /// An evaluator with room for `budget` evaluations.
    pub fn new(program: &'p Program, budget: usize) -> Self {
        Evaluator {
            program,
            scratch: vec![0.0; program.nodes().len()],
            budget,
        }
    }

    /// Every node's value on `p` (unvalidated: the search only builds in-range
    /// points, and [`confirm`] re-validates whatever is reported).
    pub fn eval(&mut self, p: &Point) -> &[f64] {
        self.budget = self.budget.saturating_sub(1);
        let offsets = [0u32, p.steps() as u32];
        let prims: Vec<&[f64]> = p.prims.chunks(1).collect();
        let sigs: Vec<&[f64]> = p.signals.iter().map(Vec::as_slice).collect();
        let view = BatchView::new(1, prims, &offsets, sigs).expect("a point is one trajectory");
        interp::eval_trajectory(self.program, &view, 0, &mut self.scratch);
        &self.scratch
    }

    /// The reward on `p`.
    pub fn reward(&mut self, p: &Point) -> f64 {
        let r = self.program.root().index();
        self.eval(p)[r]
    }
}

/// Scores `points` with the validating interpreter ([`interp::score`]): the
/// final word on a witness. `None` when a point is not a valid trajectory.
pub fn confirm(program: &Program, points: &[&Point]) -> Option<Vec<f64>> {
    let mut b = BatchBuf::with_columns(program.primitives().len(), program.signals().len());
    for p in points {
        let sigs: Vec<&[f64]> = p.signals.iter().map(Vec::as_slice).collect();
        b.push(&p.prims, &sigs);
    }
    let mut out = vec![0.0; points.len()];
    interp::score(program, &b.view().ok()?, &mut out).ok()?;
    Some(out)
}

/// Candidate values and lengths the search tries.
#[derive(Debug, Clone)]
pub struct Space {
    prims: Vec<Vec<f64>>,
    signals: Vec<Vec<f64>>,
    steps: Vec<usize>,
    windows: Vec<Window>,
    used_signals: Vec<usize>,
}

fn candidates(lo: f64, hi: f64, edges: &[f64], consts: &[f64]) -> Vec<f64> {
    let mut c = vec![lo, hi, lo + (hi - lo) / 2.0];
    if lo < 0.0 && hi > 0.0 {
        c.push(0.0);
    }
    // The edges of ranges that conditions narrow: on each side of a threshold
    // a different branch is taken.
    for &e in edges {
        if lo <= e && e <= hi && c.len() < 8 && !c.contains(&e) {
            c.push(e);
        }
    }
    for &k in consts {
        for v in [k, -k] {
            if lo < v && v < hi && c.len() < 12 {
                c.push(v);
            }
        }
    }
    c.retain(|v| lo <= *v && *v <= hi);
    c.dedup();
    c
}

impl Space {
    /// The search space of `program`'s domain; `thresholds` are the edges of
    /// the ranges that its conditions narrow (see [`super::analysis::Analysis::thresholds`]).
    pub fn of(program: &Program, thresholds: &[Threshold]) -> Space {
        let mut consts: Vec<f64> = program
            .nodes()
            .iter()
            .filter_map(|n| match n.op {
                Op::Const(c) => Some(c),
                _ => None,
            })
            .collect();
        consts.sort_by(f64::total_cmp);
        consts.dedup();
        let edges = |want: &dyn Fn(&Threshold) -> Option<f64>| -> Vec<f64> {
            thresholds.iter().filter_map(want).collect()
        };
        let prims = program
            .primitives()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let e = edges(&|t| match *t {
                    Threshold::Primitive(j, x) if j == i => Some(x),
                    _ => None,
                });
                candidates(p.range.lo, p.range.hi, &e, &consts)
            })
            .collect();
        let signals = program
            .signals()
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let e = edges(&|t| match *t {
                    Threshold::Signal(j, x) if j == i => Some(x),
                    _ => None,
                });
                candidates(s.range.lo, s.range.hi, &e, &consts)
            })
            .collect();
        let mut windows = Vec::new();
        let mut used_signals = Vec::new();
        for n in program.nodes() {
            if let Op::Reduce { signal, window, .. } = n.op {
                if !windows.contains(&window) {
                    windows.push(window);
                }
                if !used_signals.contains(&(signal as usize)) {
                    used_signals.push(signal as usize);
                }
            }
        }
        let steps = if used_signals.is_empty() {
            vec![0]
        } else {
            let h = program.horizon().map_or(12, |h| h as usize);
            let mut s: Vec<usize> = [h, 0, 1, 2, 3, 4, 5, 6, 9, 12]
                .into_iter()
                .filter(|&t| t <= h)
                .collect();
            s.dedup();
            s
        };
        Space {
            prims,
            signals,
            steps,
            windows,
            used_signals,
        }
    }

    /// A point with every primitive at `prim(i, candidates)` and every signal,
    /// over the longest length tried, at `sig(j, candidates)`.
    pub fn point(
        &self,
        prim: impl Fn(usize, &[f64]) -> f64,
        sig: impl Fn(usize, &[f64]) -> f64,
    ) -> Point {
        let t = self.steps[0];
        Point {
            prims: self
                .prims
                .iter()
                .enumerate()
                .map(|(i, c)| prim(i, c))
                .collect(),
            signals: self
                .signals
                .iter()
                .enumerate()
                .map(|(j, c)| vec![sig(j, c); t])
                .collect(),
        }
    }

    /// The step segments between window boundaries at length `t`.
    fn segments(&self, t: usize) -> Vec<(usize, usize)> {
        let mut cuts = vec![0, t];
        for &w in &self.windows {
            let (s, e) = semantics::window_range(w, t);
            cuts.push(s);
            cuts.push(e);
        }
        cuts.sort_unstable();
        cuts.dedup();
        cuts.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Coordinate ascent from `start`, maximizing `objective` (NaN counts as
    /// -inf), never moving the primitives marked `fixed`; stops once the
    /// objective reaches `target` or the evaluator's budget runs out.
    pub fn climb(
        &self,
        ev: &mut Evaluator<'_>,
        start: Point,
        fixed: &[bool],
        target: f64,
        objective: &mut dyn FnMut(&mut Evaluator<'_>, &Point) -> f64,
    ) -> (Point, f64) {
        let score = |x: f64| if x.is_nan() { f64::NEG_INFINITY } else { x };
        let mut best = start;
        let mut best_v = score(objective(ev, &best));
        let mut improved = true;
        let mut rounds = 0;
        while improved && best_v < target && ev.budget > 0 && rounds < 8 {
            improved = false;
            rounds += 1;
            for (i, cands) in self.prims.iter().enumerate() {
                if fixed.get(i).copied().unwrap_or(false) {
                    continue;
                }
                for &c in cands {
                    if best.prims[i] == c || best_v >= target || ev.budget == 0 {
                        continue;
                    }
                    // Tried in place (the objective only reads the point),
                    // and put back unless it is better.
                    let was = best.prims[i];
                    best.prims[i] = c;
                    let v = score(objective(ev, &best));
                    if v > best_v {
                        best_v = v;
                        improved = true;
                    } else {
                        best.prims[i] = was;
                    }
                }
            }
            if self.used_signals.is_empty() {
                continue;
            }
            let mut try_point =
                |p: Point, best: &mut Point, best_v: &mut f64, ev: &mut Evaluator<'_>| {
                    let v = score(objective(ev, &p));
                    if v > *best_v {
                        *best = p;
                        *best_v = v;
                        true
                    } else {
                        false
                    }
                };
            for &t in &self.steps {
                if best.steps() == t || best_v >= target || ev.budget == 0 {
                    continue;
                }
                let fill: Vec<f64> = best
                    .signals
                    .iter()
                    .zip(&self.signals)
                    .map(|(s, c)| s.last().copied().unwrap_or(c[0]))
                    .collect();
                let mut p = best.clone();
                p.set_steps(t, &fill);
                improved |= try_point(p, &mut best, &mut best_v, ev);
            }
            for &s in &self.used_signals {
                for (a, b) in self.segments(best.steps()) {
                    for &c in &self.signals[s] {
                        if best_v >= target || ev.budget == 0 {
                            continue;
                        }
                        if best.signals[s][a..b].iter().all(|&v| v == c) {
                            continue;
                        }
                        let mut p = best.clone();
                        p.signals[s][a..b].fill(c);
                        improved |= try_point(p, &mut best, &mut best_v, ev);
                    }
                }
            }
        }
        (best, best_v)
    }
}
