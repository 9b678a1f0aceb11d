//! numpy arrays → a `derl::BatchView`, in place where the layout allows.
//!
//! A 1-D contiguous float64 array, and each column of a Fortran-ordered 2-D
//! float64 array, is lent to the JIT as it is. Only strided layouts (a C-ordered
//! 2-D array, a slice with a step) are copied, once per column; columns the
//! formula does not read may be left out and are filled with their lower bound.
//! Values are validated by `derl::validate` inside `Scorer::score`, exactly as
//! for `derlc eval`; this module checks names, dtypes and shapes, and turns
//! every failure into an [`InputError`] naming the column (and row).

use std::sync::{Arc, Mutex};

use derl::program::ValueRange;
use derl::validate::ScoreError;
use derl::{BatchError, BatchView, Program};
use numpy::{
    PyArray1, PyArray2, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::errors::InputError;

/// Primitives or signals: what a column is, for messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Primitive,
    Signal,
}

impl Kind {
    fn noun(self) -> &'static str {
        match self {
            Kind::Primitive => "primitive",
            Kind::Signal => "signal",
        }
    }
    fn argument(self) -> &'static str {
        match self {
            Kind::Primitive => "primitives",
            Kind::Signal => "signals",
        }
    }
    /// What one value of the column stands for.
    fn unit(self) -> &'static str {
        match self {
            Kind::Primitive => "rows",
            Kind::Signal => "steps",
        }
    }
}

/// One declared column: its name, range, and whether the formula reads it.
struct Decl<'a> {
    name: &'a str,
    range: ValueRange,
    read: bool,
}

/// Where a column's values are.
enum Column<'py> {
    /// A contiguous 1-D array, read in place.
    Array(PyReadonlyArray1<'py, f64>),
    /// `len` values from `start` of Fortran-ordered matrix `matrix`, in place.
    InMatrix {
        matrix: usize,
        start: usize,
        len: usize,
    },
    /// A copy of a strided column, or the filler of a column left out.
    Owned(Vec<f64>),
}

/// Step offsets: computed from `lengths`, or all zero without signals, lent
/// from one process-wide buffer so that a primitives-only batch allocates and
/// touches no `len + 1` offsets per call.
enum Offsets {
    Computed(Vec<u32>),
    Zero(Arc<[u32]>, usize),
}

impl Offsets {
    fn zero(len: usize) -> Offsets {
        static ZEROS: Mutex<Option<Arc<[u32]>>> = Mutex::new(None);
        let mut z = ZEROS.lock().unwrap_or_else(|e| e.into_inner());
        let zeros = match &*z {
            Some(a) if a.len() > len => a.clone(),
            _ => {
                let a: Arc<[u32]> = vec![0; (len + 1).next_power_of_two()].into();
                *z = Some(a.clone());
                a
            }
        };
        Offsets::Zero(zeros, len + 1)
    }

    fn as_slice(&self) -> &[u32] {
        match self {
            Offsets::Computed(v) => v,
            Offsets::Zero(a, n) => &a[..*n],
        }
    }
}

/// The batch the arguments of `Reward.score` describe, borrowing the arrays.
pub struct Inputs<'py> {
    len: usize,
    matrices: Vec<PyReadonlyArray2<'py, f64>>,
    primitives: Vec<Column<'py>>,
    offsets: Offsets,
    signals: Vec<Column<'py>>,
}

impl<'py> Inputs<'py> {
    /// Reads and shape-checks the arguments against the program's columns.
    pub fn read(
        program: &Program,
        primitives: Option<&Bound<'py, PyAny>>,
        signals: Option<&Bound<'py, PyAny>>,
        lengths: Option<&Bound<'py, PyAny>>,
    ) -> Result<Inputs<'py>, InputError> {
        let (read_p, read_s) = program.columns_read();
        let prim_decls: Vec<Decl<'_>> = program
            .primitives()
            .iter()
            .zip(read_p)
            .map(|(p, read)| Decl {
                name: &p.name,
                range: p.range,
                read,
            })
            .collect();
        let sig_decls: Vec<Decl<'_>> = program
            .signals()
            .iter()
            .zip(read_s)
            .map(|(s, read)| Decl {
                name: &s.name,
                range: s.range,
                read,
            })
            .collect();
        let mut matrices = Vec::new();
        let mut group = |kind, obj, decls: &[Decl<'_>], other: &[Decl<'_>], want| {
            Group {
                kind,
                decls,
                other,
                matrices: &mut matrices,
            }
            .read(obj, want)
        };
        let prims = group(Kind::Primitive, primitives, &prim_decls, &sig_decls, None)?;
        let lengths = lengths.map(read_lengths).transpose()?;
        let len = match (prims.len, &lengths) {
            (Some(n), Some(l)) if l.len() != n => {
                return Err(InputError::column(
                    "lengths",
                    format!(
                        "lengths has {} entries; the primitives have {n} rows (one length per row)",
                        l.len()
                    ),
                ));
            }
            (Some(n), _) => n,
            (None, Some(l)) => l.len(),
            (None, None) => {
                return Err(InputError::general(
                    "cannot tell how many rows to score: pass at least one primitive column, or lengths=",
                ));
            }
        };
        let offsets = offsets(lengths.as_deref(), len)?;
        if signals.is_some() && lengths.is_none() {
            return Err(InputError::column(
                "lengths",
                "signals need lengths= (the number of steps of each row)",
            ));
        }
        let steps = offsets.as_slice()[len] as usize;
        let sigs = group(Kind::Signal, signals, &sig_decls, &prim_decls, Some(steps))?;
        Ok(Inputs {
            len,
            primitives: prims.fill(&prim_decls, len),
            offsets,
            signals: sigs.fill(&sig_decls, steps),
            matrices,
        })
    }

    /// The batch as the JIT reads it.
    pub fn view(&self) -> Result<BatchView<'_>, BatchError> {
        BatchView::new(
            self.len,
            self.primitives.iter().map(|c| self.slice(c)).collect(),
            self.offsets.as_slice(),
            self.signals.iter().map(|c| self.slice(c)).collect(),
        )
    }

    fn slice<'s>(&'s self, c: &'s Column<'py>) -> &'s [f64] {
        match c {
            // A column is only stored as `Array` or `InMatrix` after `as_slice`
            // succeeded; were it to fail now, the empty slice fails
            // `BatchView::new`'s length check rather than being read.
            Column::Array(a) => a.as_slice().unwrap_or(&[]),
            Column::InMatrix { matrix, start, len } => self.matrices[*matrix]
                .as_slice()
                .ok()
                .and_then(|s| s.get(*start..start + len))
                .unwrap_or(&[]),
            Column::Owned(v) => v,
        }
    }
}

/// The columns read for one argument; `None` for a column left out.
struct Read<'py> {
    columns: Vec<Option<Column<'py>>>,
    /// Values per column, when any column was given.
    len: Option<usize>,
}

impl<'py> Read<'py> {
    /// Fills the columns left out (which the formula does not read) with their
    /// lower bound: valid values that cannot change the result.
    fn fill(self, decls: &[Decl<'_>], len: usize) -> Vec<Column<'py>> {
        self.columns
            .into_iter()
            .zip(decls)
            .map(|(c, d)| c.unwrap_or_else(|| Column::Owned(vec![d.range.lo; len])))
            .collect()
    }
}

struct Group<'a, 'm, 'py> {
    kind: Kind,
    decls: &'a [Decl<'a>],
    /// The other kind's columns, to say "pass it in signals=" for a misplaced name.
    other: &'a [Decl<'a>],
    matrices: &'m mut Vec<PyReadonlyArray2<'py, f64>>,
}

impl<'py> Group<'_, '_, 'py> {
    fn read(
        &mut self,
        obj: Option<&Bound<'py, PyAny>>,
        want: Option<usize>,
    ) -> Result<Read<'py>, InputError> {
        let mut read = Read {
            columns: (0..self.decls.len()).map(|_| None).collect(),
            len: None,
        };
        match obj {
            None => {}
            Some(o) if o.is_instance_of::<PyDict>() => {
                self.read_dict(o.cast()?, &mut read, want)?
            }
            Some(o) if o.cast::<PyUntypedArray>().is_ok_and(|a| a.ndim() == 2) => {
                self.read_matrix(o, &mut read)?
            }
            Some(o) => {
                return Err(InputError::general(format!(
                    "{}: expected a dict from name to a 1-D float64 numpy array, or a 2-D float64 \
                     numpy array with one column per {} ({}); found {}",
                    self.kind.argument(),
                    self.kind.noun(),
                    self.names(),
                    type_name(o)
                )));
            }
        }
        // A dict's columns were each compared with `want` as they were read,
        // so a mismatch left here is a 2-D array's: all its columns at once.
        if let (Some(n), Some(w)) = (read.len, want)
            && n != w
        {
            return Err(InputError::column(
                self.kind.argument(),
                format!(
                    "{}: the 2-D array has {n} rows (steps); lengths add up to {w} (each \
                     column holds every row's steps one after the other)",
                    self.kind.argument()
                ),
            ));
        }
        for (d, c) in self.decls.iter().zip(&read.columns) {
            if d.read && c.is_none() {
                return Err(InputError::column(
                    d.name,
                    format!(
                        "{} `{}` is missing: the formula reads it",
                        self.kind.noun(),
                        d.name
                    ),
                ));
            }
        }
        Ok(read)
    }

    fn names(&self) -> String {
        let names: Vec<&str> = self.decls.iter().map(|d| d.name).collect();
        if names.is_empty() {
            "the domain declares none".to_string()
        } else {
            names.join(", ")
        }
    }

    fn read_dict(
        &mut self,
        dict: &Bound<'py, PyDict>,
        read: &mut Read<'py>,
        want: Option<usize>,
    ) -> Result<(), InputError> {
        for (key, value) in dict.iter() {
            let Ok(key) = key.cast::<PyString>() else {
                return Err(InputError::general(format!(
                    "{}: keys must be column names (str); found {}",
                    self.kind.argument(),
                    type_name(&key)
                )));
            };
            let name = key.to_string();
            let Some(i) = self.decls.iter().position(|d| d.name == name) else {
                return Err(self.unknown(&name));
            };
            let column = self.column(&name, &value)?;
            self.agree(&name, column.1, read, want)?;
            read.columns[i] = Some(column.0);
        }
        Ok(())
    }

    /// Every column must have as many values as `want` (the steps `lengths`
    /// adds up to, known for signals), so that the column at fault is the one
    /// named; without `want`, as many as the first one given.
    fn agree(
        &self,
        name: &str,
        n: usize,
        read: &mut Read<'py>,
        want: Option<usize>,
    ) -> Result<(), InputError> {
        if let Some(w) = want
            && n != w
        {
            return Err(InputError::column(
                name,
                format!(
                    "{} `{name}` has {n} {}; lengths add up to {w} (each signal holds every \
                     row's steps one after the other)",
                    self.kind.noun(),
                    self.kind.unit()
                ),
            ));
        }
        match read.len {
            Some(m) if m != n => Err(InputError::column(
                name,
                format!(
                    "{} `{name}` has {n} {}; the other {} have {m}",
                    self.kind.noun(),
                    self.kind.unit(),
                    self.kind.argument()
                ),
            )),
            _ => {
                read.len = Some(n);
                Ok(())
            }
        }
    }

    fn unknown(&self, name: &str) -> InputError {
        if self.other.iter().any(|d| d.name == name) {
            let other = match self.kind {
                Kind::Primitive => Kind::Signal,
                Kind::Signal => Kind::Primitive,
            };
            return InputError::column(
                name,
                format!(
                    "`{name}` is a {} of this domain: pass it in {}=",
                    other.noun(),
                    other.argument()
                ),
            );
        }
        let names: Vec<&str> = self.decls.iter().map(|d| d.name).collect();
        let hint = match derl::resolve::did_you_mean(name, &names) {
            Some(best) => format!("did you mean `{best}`?"),
            None => format!("the {} are: {}", self.kind.argument(), self.names()),
        };
        InputError::column(
            name,
            format!(
                "`{name}` is not a {} of this domain; {hint}",
                self.kind.noun()
            ),
        )
    }

    /// A 1-D float64 column and its length.
    fn column(
        &self,
        name: &str,
        value: &Bound<'py, PyAny>,
    ) -> Result<(Column<'py>, usize), InputError> {
        let what = format!("{} `{name}`", self.kind.noun());
        let untyped = value.cast::<PyUntypedArray>().map_err(|_| {
            InputError::column(
                name,
                format!(
                    "{what}: expected a 1-D float64 numpy array, found {} (convert with numpy.asarray(x, dtype=numpy.float64))",
                    type_name(value)
                ),
            )
        })?;
        if untyped.ndim() != 1 {
            return Err(InputError::column(
                name,
                format!(
                    "{what}: expected a 1-D array (one value per {}), found shape {:?}",
                    &self.kind.unit()[..self.kind.unit().len() - 1],
                    untyped.shape()
                ),
            ));
        }
        let array = value
            .cast::<PyArray1<f64>>()
            .map_err(|_| wrong_dtype(name, &what, untyped))?;
        let ro = array
            .try_readonly()
            .map_err(|e| InputError::column(name, format!("{what}: cannot be read: {e}")))?;
        let n = ro.len();
        if ro.as_slice().is_ok() {
            Ok((Column::Array(ro), n))
        } else {
            Ok((Column::Owned(ro.as_array().to_vec()), n))
        }
    }

    /// A 2-D array with one column per declared column, in declaration order.
    fn read_matrix(
        &mut self,
        value: &Bound<'py, PyAny>,
        read: &mut Read<'py>,
    ) -> Result<(), InputError> {
        let arg = self.kind.argument();
        let untyped = value.cast::<PyUntypedArray>().map_err(|e| {
            InputError::general(format!("{arg}: expected a 2-D float64 numpy array: {e}"))
        })?;
        let array = value
            .cast::<PyArray2<f64>>()
            .map_err(|_| wrong_dtype(arg, arg, untyped))?;
        let ro = array
            .try_readonly()
            .map_err(|e| InputError::general(format!("{arg}: cannot be read: {e}")))?;
        let [rows, cols] = [ro.shape()[0], ro.shape()[1]];
        if cols != self.decls.len() {
            return Err(InputError::general(format!(
                "{arg}: a 2-D array needs one column per {} of the domain, in its order ({}: {}); \
                 found {cols} columns",
                self.kind.noun(),
                self.names(),
                self.decls.len()
            )));
        }
        read.len = Some(rows);
        if ro.is_fortran_contiguous() && ro.as_slice().is_ok() {
            let matrix = self.matrices.len();
            for (j, c) in read.columns.iter_mut().enumerate() {
                *c = Some(Column::InMatrix {
                    matrix,
                    start: j * rows,
                    len: rows,
                });
            }
            self.matrices.push(ro);
        } else {
            let view = ro.as_array();
            for (j, c) in read.columns.iter_mut().enumerate() {
                *c = Some(Column::Owned(view.column(j).to_vec()));
            }
        }
        Ok(())
    }
}

fn wrong_dtype(column: &str, what: &str, array: &Bound<'_, PyUntypedArray>) -> InputError {
    let dtype = array
        .dtype()
        .str()
        .map(|s| s.to_string())
        .unwrap_or_else(|_| "unknown".into());
    InputError::column(
        column,
        format!("{what}: dtype is {dtype}; expected float64 (convert with .astype(numpy.float64))"),
    )
}

fn type_name(o: &Bound<'_, PyAny>) -> String {
    o.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an object".into())
}

/// `lengths` as integers: any integer numpy array (or sequence of ints).
fn read_lengths(obj: &Bound<'_, PyAny>) -> Result<Vec<i64>, InputError> {
    let bad = |why: String| InputError::column("lengths", format!("lengths: {why}"));
    // The common case, read with one copy rather than through `astype`.
    if let Ok(a) = obj.cast::<PyArray1<i64>>()
        && let Ok(ro) = a.try_readonly()
        && let Ok(s) = ro.as_slice()
    {
        return Ok(s.to_vec());
    }
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let kind = a.dtype().kind();
        if kind != b'i' && kind != b'u' {
            return Err(wrong_dtype("lengths", "lengths", a).with_message(|m| {
                m.replace(
                    "expected float64 (convert with .astype(numpy.float64))",
                    "expected integers (convert with .astype(numpy.int64))",
                )
            }));
        }
        if a.ndim() != 1 {
            return Err(bad(format!(
                "expected a 1-D array (one length per row), found shape {:?}",
                a.shape()
            )));
        }
        let as_i64 = obj
            .call_method1("astype", ("int64",))
            .and_then(|x| Ok(x.cast_into::<PyArray1<i64>>()?.to_vec()?))
            .map_err(|e| bad(e.to_string()))?;
        return Ok(as_i64);
    }
    obj.extract::<Vec<i64>>().map_err(|_| {
        bad(format!(
            "expected a 1-D integer numpy array or a list of ints (one length per row), \
             found {}",
            first_non_int(obj)
        ))
    })
}

/// What is not an integer in a `lengths` that is not an array: the first
/// entry that is not, or the whole object when it is not a sequence.
fn first_non_int(obj: &Bound<'_, PyAny>) -> String {
    if !obj.is_instance_of::<PyString>()
        && let Ok(items) = obj.try_iter()
    {
        for (i, item) in items.flatten().enumerate() {
            if item.extract::<i64>().is_err() {
                return format!(
                    "{} with {} at index {i}",
                    type_name(obj),
                    crate::compile::short_repr(&item)
                );
            }
        }
    }
    crate::compile::short_repr(obj)
}

/// `len + 1` step offsets from per-row lengths (all 0 without `lengths`).
fn offsets(lengths: Option<&[i64]>, len: usize) -> Result<Offsets, InputError> {
    let Some(lengths) = lengths else {
        return Ok(Offsets::zero(len));
    };
    let mut offsets = Vec::with_capacity(len + 1);
    offsets.push(0u32);
    let mut total: u32 = 0;
    for (row, &l) in lengths.iter().enumerate() {
        let at = |message: String| InputError {
            message,
            column: Some("lengths".into()),
            row: Some(row),
        };
        let l = u32::try_from(l).map_err(|_| {
            at(format!(
                "lengths, row {row}: {l} is not a step count (>= 0)"
            ))
        })?;
        total = total.checked_add(l).ok_or_else(|| {
            at(format!(
                "lengths, row {row}: the steps add up to more than {} (split the batch)",
                u32::MAX
            ))
        })?;
        offsets.push(total);
    }
    Ok(Offsets::Computed(offsets))
}

impl InputError {
    fn with_message(mut self, f: impl FnOnce(&str) -> String) -> InputError {
        self.message = f(&self.message);
        self
    }
}

/// `out=` of `Reward.score`: a writable, contiguous float64 array of `len`.
/// Each refusal says what was passed: its type, shape, dtype or strides.
pub fn output<'py>(
    out: &Bound<'py, PyAny>,
    len: usize,
) -> Result<Bound<'py, PyArray1<f64>>, InputError> {
    let bad = |why: String| InputError::column("out", format!("out: {why}"));
    let untyped = out.cast::<PyUntypedArray>().map_err(|_| {
        bad(format!(
            "expected a float64 numpy array of {len} values (one per row), found {}",
            crate::compile::short_repr(out)
        ))
    })?;
    if untyped.ndim() != 1 || untyped.shape()[0] != len {
        return Err(bad(format!(
            "expected a 1-D array of {len} values (one per row), found shape {:?}",
            untyped.shape()
        )));
    }
    let array = out
        .cast::<PyArray1<f64>>()
        .map_err(|_| wrong_dtype("out", "out", untyped))?;
    if !array.is_contiguous() {
        return Err(bad(format!(
            "expected a contiguous array, found strides {:?} (a view with a step); pass \
             numpy.empty({len}) or a contiguous slice",
            untyped.strides()
        )));
    }
    let writeable = out
        .getattr("flags")
        .and_then(|f| f.getattr("writeable"))
        .and_then(|w| w.extract::<bool>())
        .unwrap_or(true);
    if !writeable {
        return Err(bad(
            "the array is read-only (flags.writeable is False); pass a writable array".into(),
        ));
    }
    Ok(array.clone())
}

/// A validation failure of `Scorer::score` as an error naming column and row.
pub fn score_error(e: ScoreError) -> InputError {
    match e {
        ScoreError::NotFinite {
            kind,
            name,
            trajectory,
            value,
        } => InputError {
            message: format!("{kind} `{name}`, row {trajectory}: {value} is not a finite number"),
            column: Some(name),
            row: Some(trajectory),
        },
        ScoreError::OutOfRange {
            kind,
            name,
            trajectory,
            value,
            lo,
            hi,
        } => InputError {
            message: format!(
                "{kind} `{name}`, row {trajectory}: {value} is outside its declared range [{lo}, {hi}]"
            ),
            column: Some(name),
            row: Some(trajectory),
        },
        ScoreError::TooLong {
            trajectory,
            steps,
            horizon,
        } => InputError {
            message: format!(
                "lengths, row {trajectory}: {steps} steps; the domain's horizon is {horizon}"
            ),
            column: Some("lengths".into()),
            row: Some(trajectory),
        },
        other => InputError::general(other.to_string()),
    }
}

impl From<pyo3::CastError<'_, '_>> for InputError {
    fn from(e: pyo3::CastError<'_, '_>) -> InputError {
        InputError::general(e.to_string())
    }
}
