//! How numbers are written for people: short, in exponent form when very
//! small or large (`4e-7`, not `0.0000004`).
//!
//! Two kinds of numbers, two rules:
//! - [`num`]: values someone may paste back (witness inputs, rewards the
//!   interpreter computed, declared bounds): the shortest text that reads
//!   back as the same f64.
//! - [`bound`]: one value the analysis proved, which carries rounding noise
//!   in its last digits (`400000.39999999997`, `1.0000002000000001`): the
//!   shortest decimal within [`SLACK_ULPS`] f64 steps of it (`400000.4`,
//!   `1.0000002`).
//! - [`interval`] and [`range`]: ranges the analysis proved, with at most
//!   [`RANGE_DIGITS`] significant digits per bound, rounded outward (the
//!   lower bound down, the upper up), so the printed range, read back,
//!   still contains the proven one: `[1.4e-12, 1.0000025]` for
//!   `[1.4e-12, 1.0000024000014]`.
//!
//! Machine-readable output (JSON) keeps the exact f64s.

use std::fmt::Write as _;

use super::interval::Interval;

/// How far (in f64 steps) a printed bound may be from the proven one.
pub const SLACK_ULPS: u32 = 4;

/// A number the way a person would write it: the shortest text that reads
/// back as the same f64, in exponent form below 1e-4 and from 1e15 on.
pub fn num(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    let a = x.abs();
    if (1.0..1e15).contains(&a) && a.fract() == 0.0 {
        // An integer: its digits are its shortest text (`{x}` writes no
        // fraction), without the float formatter.
        let mut s = String::with_capacity(16);
        if x < 0.0 {
            s.push('-');
        }
        let _ = write!(s, "{}", a as u64);
        return s;
    }
    if let Some((m, exp)) = short_decimal(a) {
        return num_of_decimal(x < 0.0, m, exp);
    }
    if !x.is_finite() || (1e-4..1e15).contains(&a) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

/// Powers of ten that are exact f64s.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// The decimal `m × 10^exp` with at most 15 digits that reads back as `a`
/// (positive and normal, below 1e15), found without the float formatter;
/// `None` when `a` needs more digits. Two decimals of at most 15 digits
/// never read back as one normal f64, so the one found, trailing zeros
/// dropped, is `a`'s shortest text. (`a × 10^k` is within a quarter of the
/// decimal's mantissa when there is one at `k`, so rounding finds it.)
fn short_decimal(a: f64) -> Option<(u64, i32)> {
    if !a.is_normal() || a >= 1e15 {
        return None;
    }
    for (k, p) in POW10.iter().enumerate() {
        let m = (a * p).round();
        if m >= 1e15 {
            return None;
        }
        let exp = -(k as i32);
        if m >= 1.0 && read_decimal(m as u64, exp) == a {
            return Some((m as u64, exp));
        }
    }
    None
}

/// [`num`] of a normal f64 whose shortest round-trip digits are `m`'s
/// (trailing zeros aside) times `10^exp`, without converting it again.
fn num_of_decimal(negative: bool, m0: u64, exp0: i32) -> String {
    let (mut m, mut exp) = (m0, exp0);
    while m >= 10 && m % 10 == 0 {
        m /= 10;
        exp += 1;
    }
    let mut d = Digits {
        digits: [0; 17],
        len: 0,
        exp: 0,
    };
    let mut rev = [0u8; 20];
    while m > 0 || d.len == 0 {
        rev[d.len] = (m % 10) as u8;
        m /= 10;
        d.len += 1;
    }
    if d.len > d.digits.len() {
        let y = read_decimal(m0, exp0);
        return num(if negative { -y } else { y });
    }
    for (k, &digit) in rev[..d.len].iter().rev().enumerate() {
        d.digits[k] = digit;
    }
    d.exp = exp + d.len as i32 - 1;
    d.text(negative)
}

/// A proven bound, as the shortest decimal within [`SLACK_ULPS`] f64 steps
/// of it (never crossing 0).
pub fn bound(x: f64) -> String {
    let (a, negative) = (x.abs(), x < 0.0);
    if x.is_finite()
        && x != 0.0
        && let Some(digits) = Digits::shortest(a)
    {
        // [`shortest_near`]'s first steps, writing the digits they settle
        // on instead of converting the result again.
        if digits.len <= 14 {
            return digits.text(negative);
        }
        match digits.short_neighbour(a) {
            Some(y) if y == a => return digits.text(negative),
            // The 14-digit decimal `y` was read from (normal).
            Some(_) => {
                if let Some((m, exp)) = digits.rounded(14) {
                    return num_of_decimal(negative, m, exp);
                }
            }
            None => {}
        }
    }
    num(shortest_near(x))
}

/// Most significant digits of a bound in a range printed for people.
pub const RANGE_DIGITS: usize = 8;

/// `[lo, hi]` of a proven range (see [`range`]).
pub fn interval(i: Interval) -> String {
    range(i.lo, i.hi)
}

/// `[lo, hi]` of a proven range, from its bounds: each with at most
/// [`RANGE_DIGITS`] significant digits, `lo` rounded down and `hi` up, so
/// that the printed bounds read back as f64s `≤ lo` and `≥ hi`.
pub fn range(lo: f64, hi: f64) -> String {
    let (a, b) = (outward(lo, false), outward(hi, true));
    let mut s = String::with_capacity(a.len() + b.len() + 4);
    s.push('[');
    s.push_str(&a);
    s.push_str(", ");
    s.push_str(&b);
    s.push(']');
    s
}

/// `x` with at most [`RANGE_DIGITS`] significant digits, rounded toward
/// +∞ when `up` (toward −∞ otherwise): the text reads back as an f64 on
/// that side of `x` (or `x` itself).
fn outward(x: f64, up: bool) -> String {
    if !x.is_finite() || x == 0.0 {
        return num(x);
    }
    let Some(digits) = Digits::shortest(x.abs()) else {
        return num(x);
    };
    if digits.len <= RANGE_DIGITS {
        return digits.text(x < 0.0);
    }
    if x < 0.0 {
        // Rounding −x the other way, then negating, rounds x this way.
        return format!("-{}", outward(-x, !up));
    }
    // The nearest decimal of RANGE_DIGITS digits, `mantissa × 10^exp`.
    let Some((mut mantissa, exp)) = digits.nearest(x).or_else(|| nearest_exact(x)) else {
        return num(x);
    };
    let read = |m: u64| read_decimal(m, exp);
    // The nearest decimal is within half a unit of its last digit, so one
    // unit outward is past `x`, and reads back past it (or at it): reading
    // back rounds to the nearest f64, and `x` is one.
    let y = read(mantissa);
    if up && y < x {
        mantissa += 1;
    } else if !up && y > x {
        // mantissa ≥ 10^(RANGE_DIGITS−1) > 1: this never reaches 0.
        mantissa -= 1;
    }
    match read(mantissa) {
        // The shortest text of the f64 it reads back as: no trailing zeros,
        // and never more digits than the decimal it came from. For a normal
        // f64 that is the decimal's own digits: two decimals of at most 15
        // digits never read back as one normal f64.
        y if y.is_normal() => num_of_decimal(false, mantissa, exp),
        y if y.is_finite() => num(y),
        // Rounded up past f64::MAX: the decimal itself (it reads back as ∞).
        _ => {
            let m = mantissa.to_string();
            let (first, rest) = m.split_at(1);
            let rest = rest.trim_end_matches('0');
            let point = if rest.is_empty() { "" } else { "." };
            format!("{first}{point}{rest}e{}", exp + m.len() as i32 - 1)
        }
    }
}

/// The decimal of [`RANGE_DIGITS`] digits nearest `x` (finite, positive),
/// as `(mantissa, exp)` with `10^(RANGE_DIGITS−1) ≤ mantissa < 10^RANGE_DIGITS`,
/// correctly rounded from the exact binary value by `{:.N$e}` (Dragon4's
/// slow path for many values: [`Digits::nearest`] answers first).
fn nearest_exact(x: f64) -> Option<(u64, i32)> {
    let text = format!("{x:.prec$e}", prec = RANGE_DIGITS - 1);
    let (digits, exp) = text.split_once('e')?;
    let mantissa = digits.replace('.', "").parse::<u64>().ok()?;
    let exp = exp.parse::<i32>().ok()?;
    Some((mantissa, exp - (RANGE_DIGITS as i32 - 1)))
}

/// `m × 10^exp` read as an f64 (correctly rounded, as `str::parse` does).
fn read_decimal(m: u64, exp: i32) -> f64 {
    // Clinger's fast path (the one `str::parse` takes first): `m` and
    // `10^|exp|` are exact f64s, so one correctly rounded operation gives
    // the correctly rounded result.
    if m < 1 << 53 && exp.unsigned_abs() < 23 {
        let p = POW10[exp.unsigned_abs() as usize];
        return if exp >= 0 { m as f64 * p } else { m as f64 / p };
    }
    let mut buf = StackText::new();
    if write!(buf, "{m}e{exp}").is_err() {
        return f64::NAN;
    }
    buf.as_str().parse::<f64>().unwrap_or(f64::NAN)
}

/// Text written into a stack buffer (numbers only: `{:e}` of an f64 and
/// `{u64}e{i32}` are at most 32 bytes).
struct StackText {
    bytes: [u8; 32],
    len: usize,
}

impl StackText {
    fn new() -> Self {
        StackText {
            bytes: [0; 32],
            len: 0,
        }
    }

    fn as_str(&self) -> &str {
        // Only `str`s are ever written in (`write_str`), whole.
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or("")
    }
}

impl std::fmt::Write for StackText {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        self.bytes
            .get_mut(self.len..end)
            .ok_or(std::fmt::Error)?
            .copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// The significant digits of the shortest text that reads back as an f64:
/// `x = 0.d₁d₂…d_len × 10^(exp + 1)`, i.e. `d₁.d₂… × 10^exp`.
struct Digits {
    digits: [u8; 17],
    len: usize,
    exp: i32,
}

impl Digits {
    /// What [`num`] writes for the f64 these are the shortest digits of
    /// (negated when `negative`): decimal notation from 1e-4 up to 1e15,
    /// exponent notation outside, as `{}` and `{:e}` write f64s.
    fn text(&self, negative: bool) -> String {
        let digits = &self.digits[..self.len];
        let mut s = String::with_capacity(self.len + 8);
        if negative {
            s.push('-');
        }
        let push = |s: &mut String, ds: &[u8]| ds.iter().for_each(|&d| s.push((b'0' + d) as char));
        if (-4..15).contains(&self.exp) {
            if self.exp < 0 {
                s.push_str("0.");
                (0..-self.exp - 1).for_each(|_| s.push('0'));
                push(&mut s, digits);
            } else {
                let int = self.exp as usize + 1;
                push(&mut s, &digits[..int.min(self.len)]);
                (self.len..int).for_each(|_| s.push('0'));
                if self.len > int {
                    s.push('.');
                    push(&mut s, &digits[int..]);
                }
            }
        } else {
            push(&mut s, &digits[..1]);
            if self.len > 1 {
                s.push('.');
                push(&mut s, &digits[1..]);
            }
            let _ = write!(s, "e{}", self.exp);
        }
        s
    }

    /// The shortest round-trip digits of `x` (finite, positive).
    fn shortest(x: f64) -> Option<Digits> {
        let mut buf = StackText::new();
        write!(buf, "{x:e}").ok()?;
        let (mantissa, exp) = buf.as_str().split_once('e')?;
        let mut d = Digits {
            digits: [0; 17],
            len: 0,
            exp: exp.parse().ok()?,
        };
        for b in mantissa.bytes().filter(u8::is_ascii_digit) {
            *d.digits.get_mut(d.len)? = b - b'0';
            d.len += 1;
        }
        Some(d)
    }

    /// [`nearest_exact`] of the `x` these are the digits of, from the
    /// digits, when that is certain: `x` is normal and the digits beyond the
    /// [`RANGE_DIGITS`]th are not exactly a half. Then the rounding boundary
    /// `B` (a decimal of RANGE_DIGITS + 1 digits) is not the shortest text
    /// `S`, so it is not in `x`'s rounding interval (were it in, the
    /// shortest text would be `B`: any other decimal that short is more than
    /// an f64 step away from it), and `x` and `S`, both in that interval,
    /// round the same way.
    fn nearest(&self, x: f64) -> Option<(u64, i32)> {
        if !x.is_normal() {
            return None;
        }
        self.rounded(RANGE_DIGITS)
    }

    /// These digits rounded to `n < len` digits, as `(mantissa, exp)` with
    /// `10^(n−1) ≤ mantissa < 10^n`; `None` at an exact tie (the digits
    /// beyond the `n`th are a half).
    fn rounded(&self, n: usize) -> Option<(u64, i32)> {
        if self.len <= n || (self.len == n + 1 && self.digits[n] == 5) {
            return None;
        }
        let mut mantissa = self.digits[..n]
            .iter()
            .fold(0u64, |m, &d| m * 10 + u64::from(d));
        let mut exp = self.exp;
        if self.digits[n] >= 5 {
            mantissa += 1;
            if mantissa == 10u64.pow(n as u32) {
                mantissa /= 10;
                exp += 1;
            }
        }
        Some((mantissa, exp - (n as i32 - 1)))
    }

    /// [`shortest_near`] of the `x` these are the digits of (normal, with
    /// at least 15 digits), when deciding it takes no conversion of the
    /// neighbours; `None` when the neighbours must be looked at.
    ///
    /// Decimals of at most 14 digits are more than 40 f64 steps apart, so
    /// at most one lies within the slack of `x`, and then it is the nearest
    /// 14-digit decimal to `x`: its f64 is the only neighbour that short,
    /// hence the answer. That decimal is [`Digits::rounded`]`(14)` (as in
    /// [`Digits::nearest`], `x` and its shortest text round alike unless
    /// the text is the tie itself, and a tie of 15 digits is half a unit of
    /// the 14th digit, far outside the slack, from any 14-digit decimal).
    /// Without one, a 15-digit `x` has no shorter neighbour, and keeps.
    fn short_neighbour(&self, x: f64) -> Option<f64> {
        let (mut below, mut above) = (x, x);
        for _ in 0..SLACK_ULPS {
            below = below.next_down();
            above = above.next_up();
        }
        if !x.is_normal() || !below.is_normal() || !above.is_finite() || self.len < 15 {
            return None;
        }
        if let Some((m, exp)) = self.rounded(14) {
            let y = read_decimal(m, exp);
            if below <= y && y <= above {
                return Some(y);
            }
        }
        (self.len == 15).then_some(x)
    }
}

/// The f64 within [`SLACK_ULPS`] steps of `x`, on `x`'s side of 0, whose
/// shortest round-trip text has the fewest significant digits (the closest
/// to `x` among those). The shortest decimal in that range of reals reads
/// back as one of these f64s, so this is the shortest decimal within the
/// slack. The checker formats a few bounds per diagnostic, so this keeps to
/// 2·SLACK_ULPS + 1 shortest-digit conversions and no allocation.
fn shortest_near(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    if x < 0.0 {
        return -shortest_near(-x);
    }
    let Some(digits) = Digits::shortest(x) else {
        return x;
    };
    // Decimals of at most 14 significant digits are more than 40 f64 steps
    // apart, so one that short is already the shortest within the slack.
    if digits.len <= 14 {
        return x;
    }
    if let Some(y) = digits.short_neighbour(x) {
        return y;
    }
    let mut best = (digits.len, x);
    let (mut below, mut above) = (x, x);
    for _ in 0..SLACK_ULPS {
        below = below.next_down();
        above = above.next_up();
        for y in [below, above] {
            if y > 0.0 && y.is_finite() {
                let d = significant_digits(y);
                if d < best.0 {
                    best = (d, y);
                }
            }
        }
    }
    best.1
}

/// Significant digits of the shortest text that reads back as `x` (finite,
/// positive).
fn significant_digits(x: f64) -> usize {
    Digits::shortest(x).map_or(usize::MAX, |d| d.len)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steps(mut x: f64, n: u32, up: bool) -> f64 {
        for _ in 0..n {
            x = if up { x.next_up() } else { x.next_down() };
        }
        x
    }

    #[test]
    fn numbers_read_back() {
        assert_eq!(num(1e-6), "1e-6");
        assert_eq!(num(4e-7), "4e-7");
        assert_eq!(num(1.000001), "1.000001");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(2e20), "2e20");
        assert_eq!(num(3.999996000004e-7), "3.999996000004e-7");
        for x in [0.1, 1.0 / 3.0, 400000.39999999997, 5e-324, -2.5e300] {
            assert_eq!(num(x).parse::<f64>().unwrap(), x, "{x}");
        }
    }

    #[test]
    fn bounds_drop_rounding_noise() {
        assert_eq!(bound(400000.39999999997), "400000.4");
        assert_eq!(bound(1.0000002000000001), "1.0000002");
        assert_eq!(bound(0.30000000000000004), "0.3");
        assert_eq!(bound(-0.19999999999999996), "-0.2");
        assert_eq!(bound(0.5), "0.5");
        // No shorter decimal is that close: the bound stays as it is.
        assert_eq!(bound(3.999996000004e-7), "3.999996000004e-7");
        assert_eq!(bound(5e-324), "5e-324");
        assert_eq!(bound(-1.066336746937686), "-1.066336746937686");
        // Every bound reads back within the slack, on its side of 0.
        for x in [
            1e-300,
            0.1 + 0.2,
            2.0 / 3.0,
            1e15 + 0.3,
            123456.789e-9,
            f64::MAX,
        ] {
            let b: f64 = bound(x).parse().unwrap();
            assert!(
                b >= steps(x, SLACK_ULPS, false) && b <= steps(x, SLACK_ULPS, true),
                "{x}"
            );
        }
        // Never more than SLACK_ULPS steps away.
        let x = 400000.39999999997f64;
        let b: f64 = bound(x).parse().unwrap();
        assert!(b >= steps(x, SLACK_ULPS, false) && b <= steps(x, SLACK_ULPS, true));
    }

    #[test]
    fn ranges_round_outward_to_eight_digits() {
        assert_eq!(interval(Interval::new(0.0, 0.5)), "[0, 0.5]");
        assert_eq!(range(1.4e-12, 1.0000024000014), "[1.4e-12, 1.0000025]");
        assert_eq!(range(1e-6, 1.0000010000000001), "[1e-6, 1.0000011]");
        // One f64 step below 1.4e-12 is below it as a decimal too.
        assert_eq!(
            range(1.4e-12f64.next_down(), 1.0f64.next_up()),
            "[1.3999999e-12, 1.0000001]"
        );
        assert_eq!(range(4e-7, 0.4000003999999999), "[4e-7, 0.4000004]");
        assert_eq!(range(-0.09910068950189543, 1.0), "[-0.09910069, 1]");
        assert_eq!(
            range(-1.0000010000000001, -0.30000000000000004),
            "[-1.0000011, -0.3]"
        );
        assert_eq!(range(0.1 + 0.2, 2.0 / 3.0), "[0.3, 0.66666667]");
        assert_eq!(range(123456789.0, 1e300), "[123456780, 1e300]");
        assert_eq!(
            range(-f64::MAX, f64::MAX),
            "[-1.7976932e308, 1.7976932e308]"
        );
        assert_eq!(range(5e-324, 1.2345678901e-310), "[5e-324, 1.2345679e-310]");
    }

    /// Significant digits of a printed number (leading and trailing zeros
    /// not counted).
    fn printed_digits(text: &str) -> usize {
        let mantissa = text.split('e').next().unwrap_or("");
        let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
        digits.trim_start_matches('0').trim_end_matches('0').len()
    }

    /// An f64 of any magnitude and sign, from its bits (NaN and ±∞ folded
    /// to finite values).
    fn any_finite() -> impl proptest::strategy::Strategy<Value = f64> {
        use proptest::prelude::*;
        prop_oneof![
            any::<u64>().prop_map(|b| {
                let x = f64::from_bits(b);
                if x.is_finite() {
                    x
                } else {
                    f64::from_bits(b >> 12)
                }
            }),
            // Values like the analysis computes: sums and products of short
            // decimals, with rounding noise in the last digits.
            (-1e6f64..1e6, -1e3f64..1e3).prop_map(|(a, b)| a * 1e-3 + b / 7.0),
        ]
    }

    /// [`num`]'s definition: the float formatter's text.
    fn num_slow(x: f64) -> String {
        if x == 0.0 {
            return "0".to_string();
        }
        let a = x.abs();
        if !x.is_finite() || (1e-4..1e15).contains(&a) {
            format!("{x}")
        } else {
            format!("{x:e}")
        }
    }

    /// [`bound`]'s definition.
    fn bound_slow(x: f64) -> String {
        num_slow(shortest_near_slow(x))
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]
        /// The shortcuts write what the float formatter writes.
        #[test]
        fn texts_are_the_formatters(x in any_finite(), k in -20i32..20, m in 1u64..1_000_000_000_000_000) {
            let int = x.trunc();
            for y in [x, int, int * 1e-3, (m as f64) * 10f64.powi(k)] {
                proptest::prop_assert_eq!(num(y), num_slow(y));
                proptest::prop_assert_eq!(bound(y), bound_slow(y));
                proptest::prop_assert_eq!(bound(-y), bound_slow(-y));
            }
        }

        /// A decimal's digits are the shortest text of the normal f64 it
        /// reads back as, and the fast path reads it as `str::parse` does.
        #[test]
        fn decimals_read_and_write_back(m in 1u64..100_000_000_000_000, k in -330i32..310, short in proptest::bool::ANY) {
            let m = if short { m % 1_000_000_000 + 1 } else { m };
            let y = read_decimal(m, k);
            let parsed: f64 = format!("{m}e{k}").parse().unwrap();
            proptest::prop_assert_eq!(y.to_bits(), parsed.to_bits());
            if y.is_normal() {
                proptest::prop_assert_eq!(num_of_decimal(false, m, k), num_slow(y));
                proptest::prop_assert_eq!(num_of_decimal(true, m, k), num_slow(-y));
            }
        }
    }

    #[test]
    fn texts_at_the_notation_edges() {
        for x in [
            1e-4,
            1e-4f64.next_down(),
            1e15,
            1e15f64.next_down(),
            999999999999999.0,
            0.5,
            1.0,
            -3.0,
            123.456,
            1e22,
            1e-7,
            5e-324,
            f64::MAX,
            f64::MIN_POSITIVE,
            0.1 + 0.2,
        ] {
            assert_eq!(num(x), num_slow(x), "{x:e}");
            assert_eq!(bound(x), bound_slow(x), "{x:e}");
        }
    }

    /// [`shortest_near`]'s definition: every neighbour's digits counted.
    fn shortest_near_slow(x: f64) -> f64 {
        if x == 0.0 || !x.is_finite() {
            return x;
        }
        if x < 0.0 {
            return -shortest_near_slow(-x);
        }
        let mut best = (significant_digits(x), x);
        let (mut below, mut above) = (x, x);
        for _ in 0..SLACK_ULPS {
            below = below.next_down();
            above = above.next_up();
            for y in [below, above] {
                if y > 0.0 && y.is_finite() {
                    let d = significant_digits(y);
                    if d < best.0 {
                        best = (d, y);
                    }
                }
            }
        }
        best.1
    }

    #[test]
    fn nearest_from_shortest_digits_is_the_exact_rounding() {
        // Ties of the shortest text, carries to a new power of ten, the
        // largest f64, and values whose binary expansion is just off a tie.
        let xs = [
            1.00000005,
            1.000000050000001,
            1.00000005f64.next_down(),
            1.00000005f64.next_up(),
            9.99999995,
            9.999999951,
            99999999.5,
            0.6000009999993999,
            4.999995000002499e-7,
            f64::MAX,
            f64::MIN_POSITIVE,
            2.0f64.powi(-1000) * 3.0,
        ];
        for x in xs {
            let d = Digits::shortest(x).unwrap();
            if let Some(n) = d.nearest(x) {
                assert_eq!(Some(n), nearest_exact(x), "{x:e}");
            }
        }
        assert_eq!(
            Digits::shortest(1.00000005).unwrap().nearest(1.00000005),
            None
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4096))]
        #[test]
        fn nearest_digits_agree_with_the_exact_rounding(x in any_finite()) {
            let x = x.abs();
            if x > 0.0 && let Some(d) = Digits::shortest(x) && let Some(n) = d.nearest(x) {
                proptest::prop_assert_eq!(Some(n), nearest_exact(x), "{:e}", x);
            }
        }

        /// The shortcut never changes a bound: [`shortest_near`] is the
        /// search over every neighbour, near short decimals too.
        #[test]
        fn shortest_near_is_the_neighbour_search(m in 1u64..100_000_000_000_000, k in -30i32..30, step in 0u32..12, up in proptest::bool::ANY) {
            let x: f64 = format!("{m}e{k}").parse().unwrap();
            let x = steps(x, step, up);
            proptest::prop_assert_eq!(shortest_near(x).to_bits(), shortest_near_slow(x).to_bits(), "{:e}", x);
        }

        #[test]
        fn shortest_near_is_the_neighbour_search_anywhere(x in any_finite()) {
            proptest::prop_assert_eq!(shortest_near(x).to_bits(), shortest_near_slow(x).to_bits(), "{:e}", x);
        }

        /// Decimals of RANGE_DIGITS + 1 digits (ties among them), and one
        /// f64 step either side of them.
        #[test]
        fn nearest_digits_agree_near_ties(m in 100_000_000u64..1_000_000_000, k in -30i32..30, step in 0usize..3) {
            let x: f64 = format!("{m}e{k}").parse().unwrap();
            let x = [x, x.next_up(), x.next_down()][step];
            if let Some(d) = Digits::shortest(x) && let Some(n) = d.nearest(x) {
                proptest::prop_assert_eq!(Some(n), nearest_exact(x), "{:e}", x);
            }
        }

        #[test]
        fn printed_ranges_contain_the_proven_ones(a in any_finite(), b in any_finite()) {
            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
            let text = range(lo, hi);
            let inner = text.strip_prefix('[').and_then(|t| t.strip_suffix(']')).unwrap();
            let (plo, phi) = inner.split_once(", ").unwrap();
            let (rlo, rhi): (f64, f64) = (plo.parse().unwrap(), phi.parse().unwrap());
            proptest::prop_assert!(rlo <= lo && rhi >= hi, "{text} for [{lo:e}, {hi:e}]");
            proptest::prop_assert!(printed_digits(plo) <= RANGE_DIGITS, "{text}");
            proptest::prop_assert!(printed_digits(phi) <= RANGE_DIGITS, "{text}");
            // Outward by less than one unit in the eighth digit: tight, on
            // the same side of 0.
            for (x, r) in [(lo, rlo), (hi, rhi)] {
                if r.is_finite() {
                    // (1e-323: two steps of the subnormal spacing.)
                    proptest::prop_assert!((r - x).abs() <= x.abs() * 1e-7 + 1e-323, "{text}");
                }
            }
        }
    }
}
