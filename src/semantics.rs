//! The exact f64 semantics of every operation, in one place.
//!
//! The interpreter calls these functions, and the JIT either emits instructions
//! proven equal to them or calls them through `extern "C"` wrappers, so both
//! engines agree bit for bit by construction (NaN results are compared as "any
//! NaN": payloads are not part of the semantics). `docs/language.md` states the
//! same rules for users.

use crate::program::{Reducer, Window};

/// IEEE 754-2019 `minimum`: NaN if either operand is NaN; `-0 < +0`.
/// (Rust's `f64::min` returns the other operand for NaN; Cranelift's `fmin`
/// propagates NaN. We pick the propagating one: a NaN must never hide.)
#[inline]
pub fn min(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if a == b {
        // Equal values differ at most in the sign of zero.
        if a.is_sign_negative() { a } else { b }
    } else if a < b {
        a
    } else {
        b
    }
}

/// IEEE 754-2019 `maximum`: NaN if either operand is NaN; `+0 > -0`.
#[inline]
pub fn max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else if a == b {
        if a.is_sign_positive() { a } else { b }
    } else if a > b {
        a
    } else {
        b
    }
}

/// `clamp(x, lo, hi) = min(max(x, lo), hi)`. Unlike `f64::clamp` it never
/// panics: with `lo > hi` the result is `hi`.
#[inline]
pub fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    min(max(x, lo), hi)
}

/// `sigmoid(x) = 1 / (1 + exp(-x))`, exactly in that order of operations.
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// `pow(x, k) = x.powf(k)` (the platform libm's `pow`).
#[inline]
pub fn pow(x: f64, k: f64) -> f64 {
    x.powf(k)
}

/// The step range `start..end` that `window` selects in a trajectory of `steps`
/// steps. With `T = steps`: `all` = `0..T`; `early` = `0..T/3`; `mid` =
/// `T/3..2T/3`; `late` = `2T/3..T` (integer division, so the last step is always
/// `late`); `frac(a, b)` = `floor(a*T)..floor(b*T)` computed in f64 and kept
/// inside `0..T`.
#[inline]
pub fn window_range(window: Window, steps: usize) -> (usize, usize) {
    let t = steps;
    match window {
        Window::All => (0, t),
        Window::Early => (0, t / 3),
        Window::Mid => (t / 3, 2 * t / 3),
        Window::Late => (2 * t / 3, t),
        Window::Frac(a, b) => {
            let at = |f: f64| {
                let x = (f * t as f64).floor();
                // `as` saturates and maps NaN to 0; then keep inside the trajectory.
                (x as usize).min(t)
            };
            let (s, e) = (at(a), at(b));
            (s, e.max(s))
        }
    }
}

/// Reduces the steps of one window. Over an empty window every reducer gives 0.
/// `mean` is the left-to-right sum divided by the count; `min`/`max` fold with
/// [`min`]/[`max`] from the first step.
#[inline]
pub fn reduce(op: Reducer, values: &[f64]) -> f64 {
    let Some((&first, rest)) = values.split_first() else {
        return 0.0;
    };
    match op {
        Reducer::Sum => rest.iter().fold(first, |acc, &v| acc + v),
        Reducer::Mean => rest.iter().fold(first, |acc, &v| acc + v) / values.len() as f64,
        Reducer::Min => rest.iter().fold(first, |acc, &v| min(acc, v)),
        Reducer::Max => rest.iter().fold(first, |acc, &v| max(acc, v)),
        Reducer::First => first,
        Reducer::Last => *values.last().unwrap_or(&first),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_propagate_nan_and_order_zeros() {
        assert!(min(f64::NAN, 1.0).is_nan());
        assert!(min(1.0, f64::NAN).is_nan());
        assert!(max(f64::NAN, 1.0).is_nan());
        assert!(min(0.0, -0.0).is_sign_negative());
        assert!(min(-0.0, 0.0).is_sign_negative());
        assert!(max(0.0, -0.0).is_sign_positive());
        assert!(max(-0.0, 0.0).is_sign_positive());
        assert_eq!(min(1.0, 2.0), 1.0);
        assert_eq!(max(1.0, 2.0), 2.0);
    }

    #[test]
    fn clamp_never_panics() {
        assert_eq!(clamp(5.0, 0.0, 1.0), 1.0);
        assert_eq!(clamp(-5.0, 0.0, 1.0), 0.0);
        assert_eq!(clamp(0.5, 1.0, 0.0), 0.0);
        assert!(clamp(f64::NAN, 0.0, 1.0).is_nan());
    }

    #[test]
    fn windows_split_into_thirds() {
        assert_eq!(window_range(Window::Early, 9), (0, 3));
        assert_eq!(window_range(Window::Mid, 9), (3, 6));
        assert_eq!(window_range(Window::Late, 9), (6, 9));
        assert_eq!(window_range(Window::Early, 1), (0, 0));
        assert_eq!(window_range(Window::Late, 1), (0, 1));
        assert_eq!(window_range(Window::Mid, 2), (0, 1));
        assert_eq!(window_range(Window::Late, 0), (0, 0));
        assert_eq!(window_range(Window::Frac(0.5, 1.0), 5), (2, 5));
        assert_eq!(window_range(Window::Frac(0.0, 0.1), 5), (0, 0));
    }

    #[test]
    fn reductions_of_empty_windows_are_zero() {
        for op in [
            Reducer::Mean,
            Reducer::Sum,
            Reducer::Min,
            Reducer::Max,
            Reducer::First,
            Reducer::Last,
        ] {
            assert_eq!(reduce(op, &[]), 0.0);
        }
        assert_eq!(reduce(Reducer::Mean, &[1.0, 0.0, 0.5]), 0.5);
        assert_eq!(reduce(Reducer::Last, &[1.0, 0.0, 0.5]), 0.5);
        assert_eq!(reduce(Reducer::Min, &[1.0, 0.0, 0.5]), 0.0);
    }
}
