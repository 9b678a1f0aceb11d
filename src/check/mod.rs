//! The checker: sound interval analysis (boundedness, finiteness) and the
//! reward-hacking lints. (Being written: see issue B.)

use crate::diag::Diagnostic;
use crate::program::Program;

/// Thresholds of the analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckOptions {
    /// `amplification` fires when |∂reward/∂x| can exceed this.
    pub amplification_threshold: f64,
    /// `unbounded` fires when the reward's magnitude can exceed this.
    pub max_magnitude: f64,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            amplification_threshold: 100.0,
            max_magnitude: 1e6,
        }
    }
}

/// What the checker proved and found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// A sound enclosure `[lo, hi]` of every reward the program can produce on
    /// inputs inside their declared ranges; `None` when none could be proven.
    pub range: Option<(f64, f64)>,
    /// Errors and lints.
    pub diagnostics: Vec<Diagnostic>,
}

/// Checks a resolved program.
pub fn check(program: &Program, options: &CheckOptions) -> Report {
    let _ = (program, options);
    Report::default()
}
