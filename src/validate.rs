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
        for (t, &v) in batch.primitives()[c].iter().enumerate() {
            check_value("primitive", &p.name, t, v, p.range.lo, p.range.hi)?;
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
