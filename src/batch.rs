//! Columnar batches of trajectories: the one input format every engine reads.
//!
//! A batch holds `len` trajectories. Each episode primitive is one `f64` column of
//! length `len`. Per-step signals are ragged: trajectory `i` has the steps
//! `step_offsets[i] .. step_offsets[i + 1]`, and every signal is one flat column of
//! `step_offsets[len]` values indexed by those steps. All signals of a trajectory
//! have the same number of steps, so one offsets array serves them all.
//!
//! Column order is the declaration order of the program that reads the batch
//! (`Program::primitives()` / `Program::signals()`). [`BatchView`] borrows its
//! columns, so a caller that already stores trajectories columnar (the runtime)
//! hands them to the interpreter or the JIT without copying.

use thiserror::Error;

/// What is wrong with the shape of a batch (lengths and offsets, not values).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum BatchError {
    /// `step_offsets` must have `len + 1` entries.
    #[error("step offsets have {found} entries; a batch of {len} trajectories needs {}", len + 1)]
    OffsetsLength {
        /// Number of trajectories.
        len: usize,
        /// Number of offsets found.
        found: usize,
    },
    /// Offsets must start at 0 and never decrease.
    #[error("step offsets must start at 0 and never decrease (trajectory {trajectory})")]
    OffsetsNotMonotone {
        /// First trajectory whose offsets are out of order.
        trajectory: usize,
    },
    /// A primitive column does not have one value per trajectory.
    #[error("primitive column {column} has {found} values; expected {expected}")]
    PrimitiveLength {
        /// Column index.
        column: usize,
        /// Values found.
        found: usize,
        /// Values expected (the batch length).
        expected: usize,
    },
    /// A signal column does not have one value per step.
    #[error("signal column {column} has {found} values; expected {expected} (one per step)")]
    SignalLength {
        /// Column index.
        column: usize,
        /// Values found.
        found: usize,
        /// Values expected (the last offset).
        expected: usize,
    },
    /// The batch has a different number of columns than the program declares.
    #[error("batch has {found} {kind} columns; the program declares {expected}")]
    ColumnCount {
        /// `"primitive"` or `"signal"`.
        kind: &'static str,
        /// Columns found.
        found: usize,
        /// Columns declared.
        expected: usize,
    },
}

/// A borrowed, shape-checked batch of trajectories.
#[derive(Debug, Clone)]
pub struct BatchView<'a> {
    len: usize,
    primitives: Vec<&'a [f64]>,
    step_offsets: &'a [u32],
    signals: Vec<&'a [f64]>,
}

impl<'a> BatchView<'a> {
    /// Checks the shape (not the values) and builds the view.
    pub fn new(
        len: usize,
        primitives: Vec<&'a [f64]>,
        step_offsets: &'a [u32],
        signals: Vec<&'a [f64]>,
    ) -> Result<Self, BatchError> {
        if step_offsets.len() != len + 1 {
            return Err(BatchError::OffsetsLength {
                len,
                found: step_offsets.len(),
            });
        }
        if step_offsets[0] != 0 {
            return Err(BatchError::OffsetsNotMonotone { trajectory: 0 });
        }
        if let Some(i) = first_decrease(step_offsets) {
            return Err(BatchError::OffsetsNotMonotone { trajectory: i });
        }
        for (column, c) in primitives.iter().enumerate() {
            if c.len() != len {
                return Err(BatchError::PrimitiveLength {
                    column,
                    found: c.len(),
                    expected: len,
                });
            }
        }
        let steps = step_offsets[len] as usize;
        for (column, c) in signals.iter().enumerate() {
            if c.len() != steps {
                return Err(BatchError::SignalLength {
                    column,
                    found: c.len(),
                    expected: steps,
                });
            }
        }
        Ok(BatchView {
            len,
            primitives,
            step_offsets,
            signals,
        })
    }

    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the batch holds no trajectory.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The primitive columns, in declaration order.
    pub fn primitives(&self) -> &[&'a [f64]] {
        &self.primitives
    }

    /// The signal columns, in declaration order.
    pub fn signals(&self) -> &[&'a [f64]] {
        &self.signals
    }

    /// `len + 1` step offsets into every signal column.
    pub fn step_offsets(&self) -> &'a [u32] {
        self.step_offsets
    }

    /// The step range of trajectory `i`.
    pub fn steps(&self, i: usize) -> std::ops::Range<usize> {
        self.step_offsets[i] as usize..self.step_offsets[i + 1] as usize
    }
}

/// The first `i` with `offsets[i + 1] < offsets[i]`. Every batch pays this
/// scan (a Python call builds a view per call), so it runs branch-free over
/// chunks, which vectorises, and searches only a chunk that failed.
fn first_decrease(offsets: &[u32]) -> Option<usize> {
    const CHUNK: usize = 1024;
    let mut base = 0;
    while base + 1 < offsets.len() {
        let end = offsets.len().min(base + CHUNK + 1);
        let s = &offsets[base..end];
        let ok = s[1..]
            .iter()
            .zip(s)
            .fold(true, |ok, (next, prev)| ok & (next >= prev));
        if !ok {
            return s.windows(2).position(|w| w[1] < w[0]).map(|i| base + i);
        }
        base = end - 1;
    }
    None
}

/// An owned batch, for tests, `derlc eval` and benchmarks.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BatchBuf {
    /// One column per primitive, each `len` long.
    pub primitives: Vec<Vec<f64>>,
    /// `len + 1` offsets; starts with 0.
    pub step_offsets: Vec<u32>,
    /// One column per signal, each `step_offsets[len]` long.
    pub signals: Vec<Vec<f64>>,
}

impl BatchBuf {
    /// An empty batch with the given numbers of primitive and signal columns.
    pub fn with_columns(primitives: usize, signals: usize) -> Self {
        BatchBuf {
            primitives: vec![Vec::new(); primitives],
            step_offsets: vec![0],
            signals: vec![Vec::new(); signals],
        }
    }

    /// Appends one trajectory: one value per primitive, and per signal its steps
    /// (every signal must have the same number of steps).
    ///
    /// # Panics
    /// When the column counts or the step counts disagree: this is a programming
    /// error of the caller, not bad user data (user data goes through `derlc eval`'s
    /// validating reader).
    pub fn push(&mut self, primitives: &[f64], signals: &[&[f64]]) {
        assert_eq!(primitives.len(), self.primitives.len(), "primitive count");
        assert_eq!(signals.len(), self.signals.len(), "signal count");
        let steps = signals.first().map_or(0, |s| s.len());
        for (col, v) in self.primitives.iter_mut().zip(primitives) {
            col.push(*v);
        }
        for (col, s) in self.signals.iter_mut().zip(signals) {
            assert_eq!(
                s.len(),
                steps,
                "every signal needs the same number of steps"
            );
            col.extend_from_slice(s);
        }
        let last = *self.step_offsets.last().expect("offsets start with 0");
        self.step_offsets.push(last + steps as u32);
    }

    /// Number of trajectories.
    pub fn len(&self) -> usize {
        self.step_offsets.len() - 1
    }

    /// True when the batch holds no trajectory.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Borrows the batch as a view.
    pub fn view(&self) -> Result<BatchView<'_>, BatchError> {
        BatchView::new(
            self.len(),
            self.primitives.iter().map(Vec::as_slice).collect(),
            &self.step_offsets,
            self.signals.iter().map(Vec::as_slice).collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_builds_ragged_offsets() {
        let mut b = BatchBuf::with_columns(1, 2);
        b.push(&[1.0], &[&[0.0, 1.0], &[1.0, 1.0]]);
        b.push(&[0.0], &[&[], &[]]);
        b.push(&[0.5], &[&[1.0], &[0.0]]);
        assert_eq!(b.step_offsets, vec![0, 2, 2, 3]);
        let v = b.view().unwrap();
        assert_eq!(v.len(), 3);
        assert_eq!(v.steps(0), 0..2);
        assert_eq!(v.steps(1), 2..2);
        assert_eq!(v.signals()[1][v.steps(2)], [0.0]);
    }

    #[test]
    fn the_first_decrease_is_found_in_every_chunk() {
        let mut offsets: Vec<u32> = (0..5000).collect();
        assert_eq!(first_decrease(&offsets), None);
        assert_eq!(first_decrease(&[]), None);
        assert_eq!(first_decrease(&[0]), None);
        for at in [0, 1, 1023, 1024, 1025, 2047, 2048, 4998] {
            let saved = offsets[at + 1];
            offsets[at + 1] = offsets[at] - 1.min(offsets[at]);
            if offsets[at + 1] < offsets[at] {
                assert_eq!(first_decrease(&offsets), Some(at), "{at}");
            }
            // A second, later decrease does not hide the first.
            offsets[4999] = 0;
            if offsets[at + 1] < offsets[at] {
                assert_eq!(first_decrease(&offsets), Some(at), "{at}");
            }
            offsets[4999] = 4999;
            offsets[at + 1] = saved;
        }
        offsets[3000] = 0;
        assert_eq!(first_decrease(&offsets), Some(2999));
    }

    #[test]
    fn shape_errors_are_reported() {
        let offsets = [0u32, 2, 1];
        let e = BatchView::new(2, vec![], &offsets, vec![]).unwrap_err();
        assert_eq!(e, BatchError::OffsetsNotMonotone { trajectory: 1 });
        let e = BatchView::new(3, vec![], &offsets, vec![]).unwrap_err();
        assert!(matches!(e, BatchError::OffsetsLength { len: 3, found: 3 }));
        let col = [1.0];
        let e = BatchView::new(2, vec![&col], &[0, 0, 0], vec![]).unwrap_err();
        assert!(matches!(e, BatchError::PrimitiveLength { column: 0, .. }));
        let e = BatchView::new(1, vec![], &[0, 2], vec![&col]).unwrap_err();
        assert!(matches!(
            e,
            BatchError::SignalLength {
                column: 0,
                found: 1,
                expected: 2
            }
        ));
    }
}
