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

/// Checks column counts and the output length only (the unchecked fast paths
/// still need this much to stay memory-safe).
pub fn validate_shape(
    program: &Program,
    batch: &BatchView<'_>,
    out: &[f64],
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
    if out.len() != batch.len() {
        return Err(ScoreError::OutputLength {
            found: out.len(),
            expected: batch.len(),
        });
    }
    Ok(())
}

/// True when every value lies in `[lo, hi]` (NaN never does).
fn all_in(col: &[f64], lo: f64, hi: f64) -> bool {
    col.iter().fold(true, |ok, &v| ok & (v >= lo) & (v <= hi))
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
