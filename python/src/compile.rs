//! `derl.compile`, `derl.check` and the objects they return: [`Reward`] (a
//! compiled, checked formula with its native scorer), [`Diagnostic`] and
//! [`Report`].

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use derl::diag::JsonDiagnostic;
use derl::jit::{Cache, Scorer};
use derl::{Compiled, Compiler, LintLevels, Options, Severity, SourceFile};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyOSError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::columns::Inputs;
use crate::errors::{InputError, compile_error, file_error, usage_error};
use crate::options;

/// One process-wide JIT cache: the same formula compiled twice shares its code.
fn jit_cache() -> &'static Cache {
    static CACHE: OnceLock<Cache> = OnceLock::new();
    CACHE.get_or_init(Cache::new)
}

/// What a compile was asked for: the options of `derlc`, checked as it
/// checks its flags.
#[derive(Debug, Clone)]
struct Settings {
    domain: Option<String>,
    stdlib: Vec<PathBuf>,
    /// Lint codes, normalised (`allow=["warnings"]` spelled out), so that a
    /// pickled `Reward` is rebuilt with exactly these levels.
    deny: Vec<String>,
    allow: Vec<String>,
}

impl Settings {
    fn options(&self) -> Options {
        Options {
            domain: self.domain.clone(),
            stdlib_dirs: self.stdlib.clone(),
            lints: LintLevels::from_flags(&self.deny, &self.allow),
            ..Default::default()
        }
    }

    /// The settings users pass (`stdlib` one path or a sequence of paths);
    /// raises `derl.UsageError` where `derlc` exits 2: an unknown lint code,
    /// a `stdlib` entry that is not a directory.
    fn new(
        py: Python<'_>,
        domain: Option<String>,
        stdlib: Option<&Bound<'_, PyAny>>,
        deny: Option<Vec<String>>,
        allow: Option<Vec<String>>,
    ) -> PyResult<Settings> {
        let stdlib = match stdlib {
            None => Vec::new(),
            Some(s) => match s.extract::<PathBuf>() {
                Ok(one) => vec![one],
                Err(_) => s.extract::<Vec<PathBuf>>().map_err(|_| {
                    usage_error(
                        py,
                        format!(
                            "stdlib: expected a directory path or a sequence of directory \
                             paths, found {}",
                            short_repr(s)
                        ),
                    )
                })?,
            },
        };
        options::check_stdlib_dirs(&stdlib).map_err(|e| usage_error(py, e))?;
        let (deny, allow) =
            options::lint_levels(&deny.unwrap_or_default(), &allow.unwrap_or_default())
                .map_err(|e| usage_error(py, e))?;
        Ok(Settings {
            domain,
            stdlib,
            deny,
            allow,
        })
    }
}

/// `repr(o)`, cut to a line, for messages that say what was passed.
pub fn short_repr(o: &Bound<'_, PyAny>) -> String {
    let type_name = o
        .get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "object".into());
    let text = o.repr().map(|r| r.to_string()).unwrap_or_default();
    let text = match text.char_indices().nth(60) {
        Some((i, _)) => format!("{}...", &text[..i]),
        None => text,
    };
    format!("{type_name} {text}")
}

/// The text of a domain a formula used, kept so that a pickled [`Reward`]
/// carries its domain rather than the path of a directory that the process
/// unpickling it (a Ray worker) may not have.
#[derive(Debug, Clone)]
struct DomainCopy {
    /// The name `use` refers to (the file's stem).
    name: String,
    /// How diagnostics name the file (its path, or `<stdlib>/NAME.drl`).
    shown: String,
    /// The `.drl` text.
    text: String,
}

impl DomainCopy {
    /// The domains of a compile: every file but the compiled one.
    fn of(c: &Compiled) -> Vec<DomainCopy> {
        c.files
            .iter()
            .skip(1)
            .map(|f| DomainCopy {
                name: Path::new(&f.name)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                shown: f.name.clone(),
                text: f.text.clone(),
            })
            .collect()
    }
}

/// One error or warning, with the fields of `derlc check --format json`
/// (1-based lines and columns), the file it is about, and the rendered report.
#[pyclass(frozen, module = "derl")]
pub struct Diagnostic {
    json: JsonDiagnostic,
    file: String,
    rendered: String,
}

#[pymethods]
impl Diagnostic {
    /// `"error"` or `"warning"`.
    #[getter]
    fn severity(&self) -> &'static str {
        severity_name(self.json.severity)
    }
    /// The stable kebab-case code (`derlc explain CODE` explains it).
    #[getter]
    fn code(&self) -> &'static str {
        self.json.code
    }
    /// One line saying what is wrong.
    #[getter]
    fn message(&self) -> &str {
        &self.json.message
    }
    /// 1-based line of the span's start.
    #[getter]
    fn line(&self) -> usize {
        self.json.line
    }
    /// 1-based column of the span's start.
    #[getter]
    fn column(&self) -> usize {
        self.json.column
    }
    /// 1-based line of the span's end.
    #[getter]
    fn end_line(&self) -> usize {
        self.json.end_line
    }
    /// 1-based column of the span's end.
    #[getter]
    fn end_column(&self) -> usize {
        self.json.end_column
    }
    /// How to fix it, when a fix is known.
    #[getter]
    fn help(&self) -> Option<&str> {
        self.json.help.as_deref()
    }
    /// Extra facts (e.g. the witness values of a lint).
    #[getter]
    fn notes(&self) -> Vec<String> {
        self.json.notes.clone()
    }
    /// The file the positions refer to: the compiled source's name, or a
    /// domain file it uses (`<stdlib>/household.drl`).
    #[getter]
    fn file(&self) -> &str {
        &self.file
    }
    /// The rustc-style report, as `derlc check` prints it (without colour).
    #[getter]
    fn rendered(&self) -> &str {
        &self.rendered
    }
    /// The object `derlc check --format json` prints for this diagnostic.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(py, &self.json)
    }
    fn __str__(&self) -> &str {
        &self.rendered
    }
    fn __repr__(&self) -> String {
        format!(
            "Diagnostic({} {} at {}:{}:{}: {})",
            severity_name(self.json.severity),
            self.json.code,
            self.file,
            self.json.line,
            self.json.column,
            self.json.message
        )
    }
}

fn severity_name(s: Severity) -> &'static str {
    match s {
        Severity::Error => "error",
        Severity::Warning => "warning",
        Severity::Note => "note",
    }
}

/// A serde value as the Python object `json.loads` makes of it: exactly what
/// `derlc` prints, with no second serializer to drift from it.
fn json_to_py<'py>(py: Python<'py>, value: &impl serde::Serialize) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot serialize: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

fn diagnostics(py: Python<'_>, c: &Compiled) -> PyResult<Vec<Py<Diagnostic>>> {
    c.diagnostics
        .iter()
        .map(|d| {
            let f = &c.files[d.file.min(c.files.len() - 1)];
            Py::new(
                py,
                Diagnostic {
                    json: c.json(d),
                    file: f.name.clone(),
                    rendered: c.render(d, false),
                },
            )
        })
        .collect()
}

fn to_objects(py: Python<'_>, diags: &[Py<Diagnostic>]) -> Vec<Py<PyAny>> {
    diags.iter().map(|d| d.clone_ref(py).into_any()).collect()
}

/// A compiled, checked reward formula and its native scorer.
#[pyclass(frozen, module = "derl")]
pub struct Reward {
    scorer: Scorer,
    source: String,
    name: String,
    settings: Settings,
    domains: Vec<DomainCopy>,
    formatted: String,
    range: Option<(f64, f64)>,
    diagnostics: Vec<Py<Diagnostic>>,
}

/// Compiles a formula; raises `derl.CompileError` with the rendered
/// diagnostics when it has errors, `derl.UsageError` for options `derlc`
/// refuses.
#[pyfunction]
#[pyo3(signature = (source, *, domain=None, stdlib=None, deny=None, allow=None, name=None))]
pub fn compile(
    py: Python<'_>,
    source: String,
    domain: Option<String>,
    stdlib: Option<&Bound<'_, PyAny>>,
    deny: Option<Vec<String>>,
    allow: Option<Vec<String>>,
    name: Option<String>,
) -> PyResult<Reward> {
    let settings = Settings::new(py, domain, stdlib, deny, allow)?;
    let name = name.unwrap_or_else(|| "<formula>".to_string());
    build(py, SourceFile::new(name, source), settings, &[])
}

/// Compiles `file` into a [`Reward`]. `renames` maps the path a domain was
/// read from to the name its diagnostics should show (an unpickled reward's
/// domains are read from a temporary directory but keep their names).
fn build(
    py: Python<'_>,
    file: SourceFile,
    settings: Settings,
    renames: &[(String, String)],
) -> PyResult<Reward> {
    let name = file.name.clone();
    let options = settings.options();
    let mut compiled = py.detach(|| Compiler::new(options).compile(&file));
    for f in compiled.files.iter_mut().skip(1) {
        if let Some((_, shown)) = renames.iter().find(|(read, _)| *read == f.name) {
            f.name = shown.clone();
        }
    }
    let diags = diagnostics(py, &compiled)?;
    if compiled.has_errors() {
        let rendered: String = diags.iter().map(|d| d.get().rendered.clone()).collect();
        let errors = diags
            .iter()
            .filter(|d| d.get().json.severity == Severity::Error);
        let message = format!(
            "{name}: {} error(s) in the formula\n{rendered}",
            errors.count()
        );
        return Err(compile_error(py, message, to_objects(py, &diags)));
    }
    let Some(program) = compiled.program.as_ref() else {
        return Err(compile_error(
            py,
            format!("{name}: declares a domain but has no `reward` to score"),
            to_objects(py, &diags),
        ));
    };
    let formatted = compiled
        .module
        .as_ref()
        .map(derl::format::format_module)
        .unwrap_or_default();
    let scorer = py
        .detach(|| jit_cache().get_or_compile(program))
        .map_err(|e| PyRuntimeError::new_err(format!("{name}: JIT compile failed: {e}")))?;
    Ok(Reward {
        scorer,
        source: file.text,
        name,
        domains: DomainCopy::of(&compiled),
        settings,
        formatted,
        range: compiled.range(),
        diagnostics: diags,
    })
}

/// Removes a directory when dropped, whatever happened in between.
struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        // Nothing to report to: a temporary directory left behind is harmless.
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Rebuilds a pickled [`Reward`]: its source compiled against the texts of
/// the domains it used, written to a temporary directory for the compile
/// and removed after it. (The pickle of `Reward.__reduce__`.)
#[pyfunction]
#[pyo3(name = "_rebuild")]
pub fn rebuild(
    py: Python<'_>,
    source: String,
    name: String,
    domain: Option<String>,
    deny: Vec<String>,
    allow: Vec<String>,
    domains: Vec<(String, String, String)>,
) -> PyResult<Reward> {
    let mut renames = Vec::new();
    let mut stdlib = Vec::new();
    let mut _guard = None;
    if !domains.is_empty() {
        let tempfile = py.import("tempfile")?;
        let kwargs = PyDict::new(py);
        kwargs.set_item("prefix", "derl-domains-")?;
        let dir: PathBuf = tempfile
            .call_method("mkdtemp", (), Some(&kwargs))?
            .extract()?;
        _guard = Some(RemoveOnDrop(dir.clone()));
        for (domain_name, shown, text) in &domains {
            // A name `use` can refer to: never a path out of the directory.
            if domain_name.is_empty()
                || !domain_name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_')
            {
                return Err(PyRuntimeError::new_err(format!(
                    "cannot unpickle {name}: {domain_name:?} is not a domain name"
                )));
            }
            let path = dir.join(format!("{domain_name}.drl"));
            std::fs::write(&path, text)
                .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?;
            renames.push((path.display().to_string(), shown.clone()));
        }
        stdlib.push(dir);
    }
    let settings = Settings {
        domain,
        stdlib,
        deny,
        allow,
    };
    build(py, SourceFile::new(name, source), settings, &renames)
}

/// The text of a formula file, read as `derlc` reads it: raises
/// `derl.FileError` for a file that is missing, unreadable or not UTF-8
/// (with the line and column of its first bad byte).
#[pyfunction]
#[pyo3(name = "_read_source")]
pub fn read_source(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    read_file(py, &path).map(|f| f.text)
}

fn read_file(py: Python<'_>, path: &Path) -> PyResult<SourceFile> {
    options::read_source(path)
        .map_err(|e| file_error(py, e.message, &path.display().to_string(), e.at))
}

#[pymethods]
impl Reward {
    /// Scores a batch of trajectories: one float64 per row.
    ///
    /// `primitives`: a dict from primitive name to a 1-D float64 array (one
    /// value per row), or one 2-D float64 array with a column per primitive in
    /// the domain's order. `signals`: the same for per-step signals, each
    /// column holding every row's steps one after the other; `lengths`: the
    /// number of steps of each row (integers). Contiguous float64 columns (a
    /// 2-D array in Fortran order) are read in place; the GIL is released
    /// while the JIT scores. `out`: a contiguous float64 array of one slot per
    /// row to write into (and return) instead of a new one.
    #[pyo3(signature = (primitives=None, signals=None, lengths=None, *, out=None))]
    fn score<'py>(
        &self,
        py: Python<'py>,
        primitives: Option<&Bound<'py, PyAny>>,
        signals: Option<&Bound<'py, PyAny>>,
        lengths: Option<&Bound<'py, PyAny>>,
        out: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let program = self.scorer.program();
        let inputs =
            Inputs::read(program, primitives, signals, lengths).map_err(|e| e.into_py(py))?;
        let view = inputs
            .view()
            .map_err(|e| InputError::general(e.to_string()).into_py(py))?;
        let scorer = &self.scorer;
        let run = |slice: &mut [f64]| {
            py.detach(|| scorer.score(&view, slice))
                .map_err(|e| crate::columns::score_error(e).into_py(py))
        };
        let Some(out) = out else {
            // A Rust vector handed to numpy without a copy, not zeroed first
            // (the scorer writes every slot).
            let fresh = py
                .detach(|| scorer.score_to_vec(&view))
                .map_err(|e| crate::columns::score_error(e).into_py(py))?;
            return Ok(PyArray1::from_vec(py, fresh).into_any());
        };
        let array = crate::columns::output(out, view.len()).map_err(|e| e.into_py(py))?;
        {
            let mut rw = array.try_readwrite().map_err(|e| {
                let why = match e {
                    numpy::BorrowError::AlreadyBorrowed => {
                        "the array is borrowed elsewhere (is it also one of the inputs?); \
                         pass a separate array"
                            .to_string()
                    }
                    other => other.to_string(),
                };
                InputError::column("out", format!("out: {why}")).into_py(py)
            })?;
            let slice = rw
                .as_slice_mut()
                .map_err(|e| InputError::column("out", format!("out: {e}")).into_py(py))?;
            run(slice)?;
        }
        Ok(array.into_any())
    }

    /// The proven reward range `(lo, hi)`, or None when the checker proved none.
    #[getter]
    fn range(&self) -> Option<(f64, f64)> {
        self.range
    }
    /// The program's canonical form (the IR as text): equal for formulas that
    /// compute the same function however they are written, so it is the key
    /// to deduplicate candidates by.
    #[getter]
    fn canonical(&self) -> String {
        self.scorer.program().canonical_form()
    }
    /// The source in `derlc fmt`'s canonical formatting.
    #[getter]
    fn formatted(&self) -> &str {
        &self.formatted
    }
    /// The source as given.
    #[getter]
    fn source(&self) -> &str {
        &self.source
    }
    /// The name diagnostics use for the source.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }
    /// The warnings of the compile (a formula with errors does not compile).
    #[getter]
    fn diagnostics(&self, py: Python<'_>) -> Vec<Py<Diagnostic>> {
        self.diagnostics.iter().map(|d| d.clone_ref(py)).collect()
    }
    /// The primitive names, in the column order of a 2-D `primitives` array.
    #[getter]
    fn primitives(&self) -> Vec<String> {
        let p = self.scorer.program().primitives();
        p.iter().map(|p| p.name.clone()).collect()
    }
    /// The signal names, in the column order of a 2-D `signals` array.
    #[getter]
    fn signals(&self) -> Vec<String> {
        let s = self.scorer.program().signals();
        s.iter().map(|s| s.name.clone()).collect()
    }
    /// The declared `(lo, hi)` of every primitive and signal, by name.
    #[getter]
    fn bounds<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let p = self.scorer.program();
        for x in p.primitives() {
            d.set_item(&x.name, (x.range.lo, x.range.hi))?;
        }
        for x in p.signals() {
            d.set_item(&x.name, (x.range.lo, x.range.hi))?;
        }
        Ok(d)
    }
    /// The names the formula reads (the only columns `score` requires).
    #[getter]
    fn reads(&self) -> Vec<String> {
        let p = self.scorer.program();
        let (rp, rs) = p.columns_read();
        let prims = p.primitives().iter().zip(rp).filter(|(_, r)| *r);
        let sigs = p.signals().iter().zip(rs).filter(|(_, r)| *r);
        prims
            .map(|(x, _)| x.name.clone())
            .chain(sigs.map(|(x, _)| x.name.clone()))
            .collect()
    }
    /// The domain's horizon (the most steps a row may have), if it has one.
    #[getter]
    fn horizon(&self) -> Option<u32> {
        self.scorer.program().horizon()
    }
    /// Pickles as the source, the options and the text of every domain the
    /// formula used (never a `stdlib` path, which the unpickling process may
    /// not have): [`rebuild`] compiles it again, to the same bounds.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let rebuild = py.import("derl._derl")?.getattr("_rebuild")?;
        let domains: Vec<(String, String, String)> = self
            .domains
            .iter()
            .map(|d| (d.name.clone(), d.shown.clone(), d.text.clone()))
            .collect();
        let args = (
            self.source.clone(),
            self.name.clone(),
            self.settings.domain.clone(),
            self.settings.deny.clone(),
            self.settings.allow.clone(),
            domains,
        );
        (rebuild, args).into_pyobject(py)
    }
    fn __repr__(&self) -> String {
        let range = match self.range {
            Some((lo, hi)) => format!(", range=[{lo}, {hi}]"),
            None => String::new(),
        };
        format!("Reward({:?}{range})", self.formatted.trim_end())
    }
}

/// What `derl.check` found in one file: the fields of one line of `derlc
/// check --format json`.
#[pyclass(frozen, module = "derl")]
pub struct Report {
    file: String,
    ok: bool,
    range: Option<(f64, f64)>,
    diagnostics: Vec<Py<Diagnostic>>,
}

#[pymethods]
impl Report {
    /// The path, as given.
    #[getter]
    fn file(&self) -> &str {
        &self.file
    }
    /// True when the file has no error.
    #[getter]
    fn ok(&self) -> bool {
        self.ok
    }
    /// The proven reward range, if the file has a reward and it was proven.
    #[getter]
    fn range(&self) -> Option<(f64, f64)> {
        self.range
    }
    /// Every error and warning, in source order.
    #[getter]
    fn diagnostics(&self, py: Python<'_>) -> Vec<Py<Diagnostic>> {
        self.diagnostics.iter().map(|d| d.clone_ref(py)).collect()
    }
    /// The object `derlc check --format json` prints for this file.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("file", &self.file)?;
        d.set_item("ok", self.ok)?;
        d.set_item("range", self.range.map(|(lo, hi)| vec![lo, hi]))?;
        let diags: PyResult<Vec<_>> = self
            .diagnostics
            .iter()
            .map(|x| x.get().to_dict(py))
            .collect();
        d.set_item("diagnostics", diags?)?;
        Ok(d)
    }
    fn __repr__(&self) -> String {
        format!(
            "Report(file={:?}, ok={}, {} diagnostic(s))",
            self.file,
            self.ok,
            self.diagnostics.len()
        )
    }
}

/// Checks a reward or domain file, as `derlc check` does: never raises for
/// errors in the formula (they are in the report), only for a file that
/// cannot be read (`derl.FileError`) and for options `derlc` refuses
/// (`derl.UsageError`).
#[pyfunction]
#[pyo3(signature = (path, *, domain=None, stdlib=None, deny=None, allow=None))]
pub fn check(
    py: Python<'_>,
    path: PathBuf,
    domain: Option<String>,
    stdlib: Option<&Bound<'_, PyAny>>,
    deny: Option<Vec<String>>,
    allow: Option<Vec<String>>,
) -> PyResult<Report> {
    let settings = Settings::new(py, domain, stdlib, deny, allow)?;
    let file = read_file(py, &path)?;
    let shown = file.name.clone();
    let options = settings.options();
    let compiled = py.detach(|| Compiler::new(options).compile(&file));
    Ok(Report {
        file: shown,
        ok: !compiled.has_errors(),
        range: compiled.range(),
        diagnostics: diagnostics(py, &compiled)?,
    })
}
