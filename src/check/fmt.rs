//! How the checker writes numbers in messages: short, and exact enough to be
//! pasted back into a formula.

use super::interval::Interval;

/// A number the way a person would write it: the shortest text that reads
/// back as the same f64, in exponent form when very small or large.
pub fn num(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    let a = x.abs();
    if (1e-4..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// `[lo, hi]`.
pub fn interval(i: Interval) -> String {
    format!("[{}, {}]", num(i.lo), num(i.hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_back() {
        assert_eq!(num(1e-6), "1e-6");
        assert_eq!(num(1.000001), "1.000001");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(2e20), "2e20");
        assert_eq!(interval(Interval::new(0.0, 0.5)), "[0, 0.5]");
    }
}
