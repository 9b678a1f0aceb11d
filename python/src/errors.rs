//! Raising the package's exceptions, which are Python classes (`derl/errors.py`)
//! so that they carry typed attributes (`column`, `row`, `diagnostics`).

use pyo3::prelude::*;
use pyo3::types::PyTuple;

/// Why an input batch was refused: the message, and where (column, row).
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// What is wrong and how to fix it.
    pub message: String,
    /// The primitive or signal column at fault, when one is.
    pub column: Option<String>,
    /// The row (trajectory index) at fault, when one is.
    pub row: Option<usize>,
}

impl InputError {
    /// An error about a whole column.
    pub fn column(column: &str, message: impl Into<String>) -> InputError {
        InputError {
            message: message.into(),
            column: Some(column.to_string()),
            row: None,
        }
    }

    /// An error about no particular column.
    pub fn general(message: impl Into<String>) -> InputError {
        InputError {
            message: message.into(),
            column: None,
            row: None,
        }
    }

    /// As a Python `derl.InputError`.
    pub fn into_py(self, py: Python<'_>) -> PyErr {
        raise(
            py,
            "InputError",
            (self.message, self.column, self.row).into_pyobject(py),
        )
    }
}

/// A `derl.CompileError(message, diagnostics)`.
pub fn compile_error(py: Python<'_>, message: String, diagnostics: Vec<Py<PyAny>>) -> PyErr {
    raise(py, "CompileError", (message, diagnostics).into_pyobject(py))
}

/// A `derl.UsageError(message)`: an option `derlc` refuses with exit code 2.
pub fn usage_error(py: Python<'_>, message: String) -> PyErr {
    raise(py, "UsageError", (message,).into_pyobject(py))
}

/// A `derl.FileError(message, path, line, column)`: a file that cannot be
/// read as a formula (`line`/`column` locate a byte that is not UTF-8).
pub fn file_error(
    py: Python<'_>,
    message: String,
    path: &str,
    at: Option<(usize, usize)>,
) -> PyErr {
    let (line, column) = (at.map(|a| a.0), at.map(|a| a.1));
    raise(
        py,
        "FileError",
        (message, path, line, column).into_pyobject(py),
    )
}

fn raise(py: Python<'_>, class: &str, args: PyResult<Bound<'_, PyTuple>>) -> PyErr {
    let made = args.and_then(|args| {
        py.import("derl.errors")?
            .getattr(class)?
            .call1(args)
            .map(PyErr::from_value)
    });
    made.unwrap_or_else(|e| e)
}
