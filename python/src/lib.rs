//! `derl._derl`: the native half of the `derl` Python package.
//!
//! It is a thin layer over the compiler crate: [`compile`] wraps
//! `derl::Compiler`, [`columns`] lends numpy arrays to the JIT as a
//! `derl::BatchView` without copying them, [`options`] checks options and
//! reads files as `derlc` does, and [`errors`] raises the package's Python
//! exceptions. Nothing here re-implements the language: diagnostics come
//! from `Diagnostic::to_json` (what `derlc check --format json` prints) and
//! scores from `derl::jit::Scorer::score` (what `derlc eval` runs).

use pyo3::prelude::*;

mod columns;
mod compile;
mod errors;
mod options;

/// The extension module. `derl/__init__.py` re-exports what users call.
#[pymodule]
fn _derl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(compile::compile, m)?)?;
    m.add_function(wrap_pyfunction!(compile::check, m)?)?;
    m.add_function(wrap_pyfunction!(compile::rebuild, m)?)?;
    m.add_function(wrap_pyfunction!(compile::read_source, m)?)?;
    m.add_class::<compile::Reward>()?;
    m.add_class::<compile::Diagnostic>()?;
    m.add_class::<compile::Report>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
