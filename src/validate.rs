//! Validation of batch values against a program's declarations, shared by the
//! interpreter and the JIT's safe entry points.

use thiserror::Error;

use crate::batch::{BatchError, BatchView};
use crate::program::Program;

/// Why a batch cannot be scored.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScoreError {
    /// The batch's shape is wrong.
    #[error(transparent)]
    Batch(#[from] BatchError),
    /// The output slice has the wrong length.
    #[error("output has room for {found} rewards; the batch has {expected} trajectories")]
    OutputLength {
        /// Slots in the output.
        found: usize,
        /// Trajectories in the batch.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("{kind} `{name}` of trajectory {trajectory} is {value}, not a finite number")]
    NotFinite {
        /// `"primitive"` or `"signal"`.
        kind: &'static str,
        /// The column's name.
        name: String,
        /// The trajectory.
        trajectory: usize,
        /// The value.
        value: f64,
    },
    /// A value lies outside its declared range.
    #[error(
        "{kind} `{name}` of trajectory {trajectory} is {value}, outside its declared range [{lo}, {hi}]"
    )]
    OutOfRange {
        /// `"primitive"` or `"signal"`.
        kind: &'static str,
        /// The column's name.
        name: String,
        /// The trajectory.
        trajectory: usize,
        /// The value.
        value: f64,
        /// Declared lower bound.
        lo: f64,
        /// Declared upper bound.
        hi: f64,
    },
    /// A trajectory has more steps than the domain's horizon.
    #[error("trajectory {trajectory} has {steps} steps; the domain's horizon is {horizon}")]
    TooLong {
        /// The trajectory.
        trajectory: usize,
        /// Its steps.
        steps: usize,
        /// The horizon.
        horizon: u32,
    },
}

/// Checks that the batch has the program's columns, that `out` fits, and that
/// every value is finite, inside its declared range, and no trajectory exceeds
/// the horizon. Only then are the checker's guarantees valid for the batch.
pub fn validate(program: &Program, batch: &BatchView<'_>, out: &[f64]) -> Result<(), ScoreError> {
    validate_shape(program, batch, out)?;
    for (c, p) in program.primitives().iter().enumerate() {
        let col = batch.primitives()[c];
        // The fast path is a branch-free scan that vectorises (NaN fails both
        // comparisons); only a failing column is walked again for the culprit.
        if !all_in(col, p.range.lo, p.range.hi) {
            for (t, &v) in col.iter().enumerate() {
                check_value("primitive", &p.name, t, v, p.range.lo, p.range.hi)?;
            }
        }
    }
    if let Some(h) = program.horizon() {
        for t in 0..batch.len() {
            let steps = batch.steps(t).len();
            if steps > h as usize {
                return Err(ScoreError::TooLong {
                    trajectory: t,
                    steps,
                    horizon: h,
                });
            }
        }
    }
    for (c, s) in program.signals().iter().enumerate() {
        let col = batch.signals()[c];
        // Steps outside every trajectory's range cannot exist (offsets end at the
        // column's length), so one scan of the column covers every step.
        if all_in(col, s.range.lo, s.range.hi) {
            continue;
        }
        for t in 0..batch.len() {
            for &v in &col[batch.steps(t)] {
                check_value("signal", &s.name, t, v, s.range.lo, s.range.hi)?;
            }
        }
    }
    Ok(())
}

/// Bytes of batch values in one block of [`blocks`]: a block just scored is
/// still in the core's first- or second-level cache when [`rows_valid`]
/// reads it right after, so each value comes from memory once.
const BLOCK_BYTES: usize = 32 * 1024;

/// The consecutive row ranges, covering `0..batch.len()` in order, in which
/// [`crate::jit::Scorer::score`] scores and validates a batch: about
/// [`BLOCK_BYTES`] of values each (at least one row), an even number of rows
/// where the budget allows (the JIT's vector loop scores rows in pairs).
pub fn blocks<'a>(program: &Program, batch: &BatchView<'a>) -> Blocks<'a> {
    let per_row = 8 * program.primitives().len().max(1);
    let steps = match program.signals().len() {
        0 => usize::MAX,
        ns => (BLOCK_BYTES / (8 * ns)).max(1),
    };
    Blocks {
        offsets: batch.step_offsets(),
        len: batch.len(),
        next: 0,
        rows: (BLOCK_BYTES / per_row).max(16) & !15,
        steps,
    }
}

/// The iterator of [`blocks`].
#[derive(Debug, Clone)]
pub struct Blocks<'a> {
    offsets: &'a [u32],
    len: usize,
    next: usize,
    /// Most rows per block.
    rows: usize,
    /// Most signal steps per block (one row may exceed it alone).
    steps: usize,
}

impl Iterator for Blocks<'_> {
    type Item = std::ops::Range<usize>;

    fn next(&mut self) -> Option<Self::Item> {
        let a = self.next;
        if a >= self.len {
            return None;
        }
        let mut b = self.len.min(a + self.rows);
        if self.steps != usize::MAX {
            let first = self.offsets[a] as usize;
            // Offsets never decrease, so the rows within the step budget are
            // a prefix of `a + 1..=b`.
            let fit =
                self.offsets[a + 1..=b].partition_point(|&o| o as usize - first <= self.steps);
            b = a + fit.max(1);
        }
        self.next = b;
        Some(a..b)
    }
}

/// True when every value of the rows `rows` is valid: exactly when
/// [`validate`] would find no error in those rows (primitives in range,
/// steps within the horizon, every step of every signal in range). The
/// batch's shape must have passed [`validate_shape`].
pub fn rows_valid(program: &Program, batch: &BatchView<'_>, rows: std::ops::Range<usize>) -> bool {
    let prims_ok = program
        .primitives()
        .iter()
        .zip(batch.primitives())
        .all(|(p, col)| all_in(&col[rows.clone()], p.range.lo, p.range.hi));
    if !prims_ok {
        return false;
    }
    let offsets = &batch.step_offsets()[rows.start..=rows.end];
    if !within_horizon(program, offsets) {
        return false;
    }
    let steps = offsets[0] as usize..offsets[offsets.len() - 1] as usize;
    program
        .signals()
        .iter()
        .zip(batch.signals())
        .all(|(s, col)| all_in(&col[steps.clone()], s.range.lo, s.range.hi))
}

/// True when no row of `offsets` (non-decreasing, at least one entry) has
/// more steps than the program's horizon.
fn within_horizon(program: &Program, offsets: &[u32]) -> bool {
    let (first, last) = (offsets[0], offsets[offsets.len() - 1]);
    // No row has more steps than all of them together: one subtraction
    // settles a batch of short rows (and every primitives-only batch).
    match program.horizon() {
        Some(h) if last - first > h => offsets
            .windows(2)
            .fold(true, |ok, w| ok & (w[1] - w[0] <= h)),
        _ => true,
    }
}

/// True when [`validate`] would find no error in the values that the caller
/// has not checked itself (the primitive columns `c` with `checked_prim(c)`
/// and the signal columns with `checked_sig(c)`, which it has checked in
/// full): the other columns, and the horizon. The batch's shape must have
/// passed [`validate_shape`].
pub(crate) fn valid_except(
    program: &Program,
    batch: &BatchView<'_>,
    checked_prim: impl Fn(usize) -> bool,
    checked_sig: impl Fn(usize) -> bool,
) -> bool {
    let columns_ok = |decls: &mut dyn Iterator<Item = crate::program::ValueRange>,
                      cols: &[&[f64]],
                      checked: &dyn Fn(usize) -> bool| {
        decls
            .zip(cols)
            .enumerate()
            .all(|(c, (r, col))| checked(c) || all_in(col, r.lo, r.hi))
    };
    columns_ok(
        &mut program.primitives().iter().map(|p| p.range),
        batch.primitives(),
        &checked_prim,
    ) && within_horizon(program, batch.step_offsets())
        && columns_ok(
            &mut program.signals().iter().map(|s| s.range),
            batch.signals(),
            &checked_sig,
        )
}

/// Checks column counts and the output length only (the unchecked fast paths
/// still need this much to stay memory-safe).
pub fn validate_shape(
    program: &Program,
    batch: &BatchView<'_>,
    out: &[f64],
) -> Result<(), ScoreError> {
    validate_shape_len(program, batch, out.len())
}

/// [`validate_shape`] for an output of `out_len` slots (which may not be
/// initialised yet).
pub(crate) fn validate_shape_len(
    program: &Program,
    batch: &BatchView<'_>,
    out_len: usize,
) -> Result<(), ScoreError> {
    if batch.primitives().len() != program.primitives().len() {
        return Err(BatchError::ColumnCount {
            kind: "primitive",
            found: batch.primitives().len(),
            expected: program.primitives().len(),
        }
        .into());
    }
    if batch.signals().len() != program.signals().len() {
        return Err(BatchError::ColumnCount {
            kind: "signal",
            found: batch.signals().len(),
            expected: program.signals().len(),
        }
        .into());
    }
    if out_len != batch.len() {
        return Err(ScoreError::OutputLength {
            found: out_len,
            expected: batch.len(),
        });
    }
    Ok(())
}

/// True when every value lies in `[lo, hi]` (NaN never does).
///
/// On x86-64 with AVX a 256-bit kernel answers first; it says "yes" only
/// when every value is certainly inside, so whenever it cannot say (a bad
/// value, or the sum it keeps for NaN overflowed) the exact scalar scan
/// decides. The answer is therefore always the scalar scan's.
pub fn all_in(col: &[f64], lo: f64, hi: f64) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (checked just above).
        if unsafe { avx::certainly_all_in(col, lo, hi) } {
            return true;
        }
    }
    all_in_exact(col, lo, hi)
}

/// The definition of [`all_in`]: a branch-free scan (NaN fails both
/// comparisons).
fn all_in_exact(col: &[f64], lo: f64, hi: f64) -> bool {
    col.iter().fold(true, |ok, &v| ok & (v >= lo) & (v <= hi))
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use std::arch::x86_64::*;

    /// Vectors per iteration: independent accumulators, so the loop is bound
    /// by throughput, not by the latency of one min/max/add chain.
    const LANES: usize = 4;

    /// True only when every value of `col` certainly lies in `[lo, hi]`:
    /// the minimum is `>= lo` and the maximum `<= hi` (`vminpd`/`vmaxpd` are
    /// exact on numbers, and `-0.0`/`0.0` compare equal), and the sum of the
    /// values is not NaN (a NaN makes it NaN for good; `vminpd`/`vmaxpd`
    /// may drop one). False may be a false alarm (the sum of huge or
    /// infinite values): the caller then scans exactly. Three vector
    /// operations per four values, against four for two compares and two
    /// `and`s.
    ///
    /// # Safety
    /// The CPU must have AVX.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn certainly_all_in(col: &[f64], lo: f64, hi: f64) -> bool {
        let chunks = col.chunks_exact(4 * LANES);
        let rest = chunks.remainder();
        let mut mn = [_mm256_set1_pd(f64::INFINITY); LANES];
        let mut mx = [_mm256_set1_pd(f64::NEG_INFINITY); LANES];
        let mut sum = [_mm256_setzero_pd(); LANES];
        for chunk in chunks {
            for k in 0..LANES {
                // SAFETY: `chunk` holds `4 * LANES` values, so `4 * k + 3`
                // is in bounds; `loadu` needs no alignment.
                let v = unsafe { _mm256_loadu_pd(chunk.as_ptr().add(4 * k)) };
                mn[k] = _mm256_min_pd(mn[k], v);
                mx[k] = _mm256_max_pd(mx[k], v);
                sum[k] = _mm256_add_pd(sum[k], v);
            }
        }
        let mn = _mm256_min_pd(_mm256_min_pd(mn[0], mn[1]), _mm256_min_pd(mn[2], mn[3]));
        let mx = _mm256_max_pd(_mm256_max_pd(mx[0], mx[1]), _mm256_max_pd(mx[2], mx[3]));
        let sum = _mm256_add_pd(_mm256_add_pd(sum[0], sum[1]), _mm256_add_pd(sum[2], sum[3]));
        // "Not >= lo" and "not <= hi" are also true on NaN. Without a full
        // chunk the accumulators keep +inf, -inf and 0, which pass.
        let below = _mm256_cmp_pd::<_CMP_NGE_UQ>(mn, _mm256_set1_pd(lo));
        let above = _mm256_cmp_pd::<_CMP_NLE_UQ>(mx, _mm256_set1_pd(hi));
        let nan = _mm256_cmp_pd::<_CMP_UNORD_Q>(sum, sum);
        let bad = _mm256_or_pd(_mm256_or_pd(below, above), nan);
        _mm256_movemask_pd(bad) == 0 && super::all_in_exact(rest, lo, hi)
    }
}

fn check_value(
    kind: &'static str,
    name: &str,
    t: usize,
    v: f64,
    lo: f64,
    hi: f64,
) -> Result<(), ScoreError> {
    if !v.is_finite() {
        return Err(ScoreError::NotFinite {
            kind,
            name: name.to_string(),
            trajectory: t,
            value: v,
        });
    }
    if !(lo <= v && v <= hi) {
        return Err(ScoreError::OutOfRange {
            kind,
            name: name.to_string(),
            trajectory: t,
            value: v,
            lo,
            hi,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::BatchBuf;
    use crate::{Options, SourceFile, compile};
    use proptest::prelude::*;

    /// Values where a vector kernel could differ from the scalar definition.
    const ODD: &[f64] = &[
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.5,
        1e-6,
        1.0 + 1e-6,
        5e-324,
        -5e-324,
        1e308,
        -1e308,
        f64::MAX,
        f64::MIN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
    ];

    proptest! {
        /// The AVX kernel never changes the answer: `all_in` is the scalar
        /// definition on every length (tails included), every mix of odd
        /// values and every range, including infinite bounds.
        #[test]
        fn all_in_is_the_scalar_scan(
            picks in proptest::collection::vec(0..ODD.len(), 0..70),
            bad_at in proptest::option::of(0usize..70),
            lo in 0..ODD.len() - 2,
            hi in 0..ODD.len() - 2,
        ) {
            let mut col: Vec<f64> = picks.iter().map(|&i| ODD[i]).collect();
            let (lo, hi) = (ODD[lo], ODD[hi]);
            // Mostly in-range columns, so the fast "yes" is exercised too.
            for v in &mut col {
                if !(*v >= lo && *v <= hi) && lo <= hi {
                    *v = lo;
                }
            }
            if let Some(k) = bad_at.filter(|&k| k < col.len()) {
                col[k] = ODD[k % ODD.len()];
            }
            prop_assert_eq!(all_in(&col, lo, hi), all_in_exact(&col, lo, hi));
        }
    }

    #[test]
    fn all_in_finds_one_bad_value_anywhere() {
        for len in [1, 15, 16, 17, 64, 100] {
            for at in 0..len {
                for bad in [f64::NAN, -f64::NAN, 2.0, -0.5, f64::INFINITY] {
                    let mut col = vec![0.25; len];
                    col[at] = bad;
                    assert!(!all_in(&col, 0.0, 1.0), "{len} {at} {bad}");
                }
            }
            assert!(all_in(&vec![1.0; len], 0.0, 1.0));
            assert!(all_in(&vec![-0.0; len], 0.0, 1.0));
        }
        // Huge values whose sum overflows: a false alarm for the kernel,
        // still "all in" for the answer.
        let col = vec![f64::MAX; 32];
        assert!(all_in(&col, 0.0, f64::MAX));
        let col: Vec<f64> = (0..32)
            .map(|i| {
                if i % 2 == 0 {
                    f64::INFINITY
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        assert!(all_in(&col, f64::NEG_INFINITY, f64::INFINITY));
    }

    fn ragged(steps: &[u32]) -> Vec<u32> {
        let mut offsets = vec![0];
        for s in steps {
            offsets.push(offsets.last().unwrap() + s);
        }
        offsets
    }

    #[test]
    fn blocks_cover_every_row_once_within_the_budget() {
        let p = household();
        let (np, ns) = (p.primitives().len(), p.signals().len());
        // Empty rows, short rows, and one row longer than a block's budget.
        let lengths: Vec<u32> = (0..3000u32)
            .map(|i| if i == 1234 { 5000 } else { i % 7 * 9 })
            .collect();
        let offsets = ragged(&lengths);
        let steps = *offsets.last().unwrap() as usize;
        let prim = vec![0.5; lengths.len()];
        let sig = vec![0.5; steps];
        let view =
            BatchView::new(lengths.len(), vec![&prim; np], &offsets, vec![&sig; ns]).unwrap();
        let mut next = 0;
        for rows in blocks(&p, &view) {
            assert_eq!(rows.start, next);
            assert!(rows.end > rows.start);
            let s = (offsets[rows.end] - offsets[rows.start]) as usize;
            assert!(
                rows.len() == 1 || s <= BLOCK_BYTES / (8 * ns),
                "{rows:?}: {s} steps"
            );
            next = rows.end;
        }
        assert_eq!(next, lengths.len());
        assert_eq!(
            blocks(
                &p,
                &BatchView::new(0, vec![&[][..]; np], &[0], vec![&[][..]; ns]).unwrap()
            )
            .count(),
            0
        );
    }

    #[test]
    fn rows_valid_agrees_with_validate_row_by_row() {
        let p = household();
        let (np, ns) = (p.primitives().len(), p.signals().len());
        let offsets = ragged(&[3, 0, 2, 4]);
        let prim = [0.5, 0.5, f64::NAN, 0.5];
        let good = vec![0.5; 9];
        let mut sig = good.clone();
        sig[7] = 2.0; // row 3's second step
        let mut prims = vec![&prim[..]; np];
        prims[1..].fill(&good[..4]);
        let mut sigs = vec![&good[..]; ns];
        sigs[ns - 1] = &sig;
        let view = BatchView::new(4, prims, &offsets, sigs).unwrap();
        let valid: Vec<bool> = (0..4).map(|r| rows_valid(&p, &view, r..r + 1)).collect();
        assert_eq!(valid, [true, true, false, false]);
        assert!(rows_valid(&p, &view, 0..2));
        assert!(!rows_valid(&p, &view, 0..4));
        let e = validate(&p, &view, &[0.0; 4]).unwrap_err();
        assert!(
            matches!(e, ScoreError::NotFinite { trajectory: 2, .. }),
            "{e}"
        );
    }

    fn household() -> Program {
        let options = Options {
            domain: Some("household".into()),
            ..Default::default()
        };
        compile(
            &SourceFile::new("v.drl", "success + mean(subgoal, all)"),
            &options,
        )
        .program
        .unwrap()
    }

    #[test]
    fn bad_values_name_their_column_and_trajectory() {
        let p = household();
        let (np, ns) = (p.primitives().len(), p.signals().len());
        let steps = |v: f64| vec![v; 3];
        let ok = steps(0.5);
        let mut b = BatchBuf::with_columns(np, ns);
        let sigs: Vec<&[f64]> = (0..ns).map(|_| ok.as_slice()).collect();
        b.push(&vec![0.5; np], &sigs);
        let mut prims = vec![0.5; np];
        prims[0] = f64::NAN;
        b.push(&prims, &sigs);
        let out = vec![0.0; 2];
        let e = validate(&p, &b.view().unwrap(), &out).unwrap_err();
        assert!(
            matches!(
                e,
                ScoreError::NotFinite {
                    kind: "primitive",
                    trajectory: 1,
                    ..
                }
            ),
            "{e}"
        );

        let mut b = BatchBuf::with_columns(np, ns);
        b.push(&vec![0.5; np], &sigs);
        let bad = vec![0.5, 2.0, 0.5];
        let mut sigs2 = sigs.clone();
        sigs2[0] = &bad;
        b.push(&vec![0.5; np], &sigs2);
        let e = validate(&p, &b.view().unwrap(), &out).unwrap_err();
        assert!(
            matches!(&e, ScoreError::OutOfRange { kind: "signal", trajectory: 1, value, .. } if *value == 2.0),
            "{e}"
        );
        assert!(
            validate(&p, &b.view().unwrap(), &[0.0]).is_err(),
            "output length"
        );
    }
}
