//! The Cranelift JIT: checked programs become native batched scorers.
//!
//! [`Scorer::compile`] turns a [`Program`] into one native function that scores
//! a whole [`BatchView`] (see `docs/jit.md` for the calling convention, the
//! loops and the SIMD decision). Every result equals the interpreter's
//! ([`crate::interp`]) bit for bit, NaN compared as "any NaN".
//!
//! ```
//! use derl::jit::Scorer;
//! let file = derl::SourceFile::new("r.drl", "0.4 * g1 + 0.3 * g2 + 0.2 * g3 + 0.1 * g4");
//! let options = derl::Options { domain: Some("paper_math".into()), ..Default::default() };
//! let program = derl::compile(&file, &options).program.unwrap();
//! let scorer = Scorer::compile(&program).unwrap();
//!
//! let mut batch = derl::BatchBuf::with_columns(4, 0);
//! batch.push(&[1.0, 1.0, 0.5, 0.0 + 1e-6], &[]);
//! let mut out = [0.0];
//! scorer.score(&batch.view().unwrap(), &mut out).unwrap();
//! let mut expected = [0.0];
//! derl::interp::score(&program, &batch.view().unwrap(), &mut expected).unwrap();
//! assert_eq!(out[0].to_bits(), expected[0].to_bits());
//! ```
//!
//! Memory: each scorer owns its own `JITModule`; when the last handle (a
//! [`Scorer`] is an `Arc`) drops, the module's code pages are unmapped with
//! `free_memory`. [`Cache`] keeps only weak references, so caching never keeps
//! code alive.

mod codegen;
mod libm;

use std::cell::RefCell;
use std::collections::HashMap;
use std::fmt;
use std::mem::MaybeUninit;
use std::sync::{Arc, Mutex, OnceLock, Weak};

use cranelift_codegen::Context;
use cranelift_codegen::isa::OwnedTargetIsa;
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::FunctionBuilderContext;
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{Linkage, Module, default_libcall_names};
use thiserror::Error;

use crate::batch::BatchView;
use crate::program::Program;
use crate::validate::{
    ScoreError, blocks, rows_valid, valid_except, validate, validate_shape, validate_shape_len,
};

pub use libm::{derl_exp, derl_log, derl_pow, derl_sigmoid, derl_tanh};

/// Why a program could not be compiled.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum JitError {
    /// The host is not supported by Cranelift, or its flags were rejected.
    #[error("cannot build a Cranelift target for this host: {0}")]
    Host(String),
    /// Cranelift rejected the generated function (a bug of the JIT).
    #[error("Cranelift could not compile the scorer: {0}")]
    Codegen(String),
}

/// How to compile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct JitOptions {
    /// Use the `f64x2` loop for straight-line formulas (default: true). The
    /// scalar loop is always used for formulas with reductions or calls.
    pub simd: bool,
    /// Compute the fold reductions (`sum`, `mean`, `min`, `max`) that share a
    /// window in one loop (default: true). Results are identical either way;
    /// a fused loop carries several independent add chains, so it is faster
    /// (docs/performance.md).
    pub fuse: bool,
    /// When to run Cranelift's optimizer (default: [`Optimize::Loops`]).
    pub optimize: Optimize,
}

impl Default for JitOptions {
    fn default() -> Self {
        JitOptions {
            simd: true,
            fuse: true,
            optimize: Optimize::Loops,
        }
    }
}

/// When to run Cranelift's optimizer (`opt_level=speed`).
///
/// Measured (docs/performance.md): on straight-line formulas the code
/// generator's own hoisting leaves nothing to gain and optimizing costs about
/// 30% more compile time; on reduction loops it makes scoring 10-40% faster
/// for 10-15% more compile time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Optimize {
    /// Never optimize.
    Never,
    /// Optimize formulas with a `sum`, `mean`, `min` or `max` reduction.
    Loops,
    /// Always optimize.
    Always,
}

impl Optimize {
    fn applies_to(self, program: &Program) -> bool {
        match self {
            Optimize::Never => false,
            Optimize::Loops => codegen::has_folds(program),
            Optimize::Always => true,
        }
    }
}

/// The native entry point: `(prims, sigs, offsets, out, n)`, see `docs/jit.md`.
pub type ScoreFn =
    unsafe extern "C" fn(*const *const f64, *const *const f64, *const u32, *mut f64, u64);

/// The validating variant's entry point: [`ScoreFn`]'s arguments and
/// results, and it returns 0 when every value its plan checks is valid.
type CheckedFn =
    unsafe extern "C" fn(*const *const f64, *const *const f64, *const u32, *mut f64, u64) -> u64;

/// A compiled scorer: a cheap, thread-safe handle (clone it freely) to native
/// code that scores batches for one program.
#[derive(Clone)]
pub struct Scorer {
    inner: Arc<Inner>,
}

struct Inner {
    func: ScoreFn,
    program: Program,
    /// What it was compiled with.
    options: JitOptions,
    /// Whether it runs the `f64x2` loop (`options.simd` and vectorizable).
    simd: bool,
    code_size: usize,
    /// Owns the code `func` points into (held for its `drop`).
    _module: OwnedCode,
    /// The validating variant, compiled on the first [`Scorer::score`]
    /// (`None` if Cranelift refused it: `score` then validates block by
    /// block).
    checked: OnceLock<Option<Checked>>,
}

/// The validating variant of a scorer's function: it scores exactly as
/// [`Inner::func`] does and checks, as it loads them, the values its plan
/// names.
struct Checked {
    func: CheckedFn,
    plan: codegen::CheckPlan,
    /// Owns the code `func` points into (held for its `drop`).
    _module: OwnedCode,
}

/// A module whose code is unmapped on drop. Its owner (an [`Inner`] or a
/// [`Checked`]) holds the only pointer into that code, and is dropped only
/// when no [`Scorer`] handle is left, so no call into the code is running or
/// can start. A `Mutex` only so that its owner is `Sync` (`JITModule` is
/// `Send` but not `Sync`); it is touched only in `drop`.
struct OwnedCode(Mutex<Option<JITModule>>);

impl Drop for OwnedCode {
    fn drop(&mut self) {
        let module = self.0.get_mut().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = module.take() {
            // SAFETY: see the type's documentation: nothing can call into
            // this module's memory any more.
            unsafe { m.free_memory() };
        }
    }
}

impl fmt::Debug for Scorer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Scorer")
            .field("simd", &self.inner.simd)
            .field("code_size", &self.inner.code_size)
            .finish_non_exhaustive()
    }
}

/// The host ISA, built once per process and optimization level (detecting CPU
/// features costs more than compiling a small formula).
fn isa(optimize: bool) -> Result<OwnedTargetIsa, JitError> {
    static ISA: [OnceLock<Result<OwnedTargetIsa, String>>; 2] = [OnceLock::new(), OnceLock::new()];
    ISA[optimize as usize]
        .get_or_init(|| {
            let mut flags = settings::builder();
            let set = |flags: &mut settings::Builder, k: &str, v: &str| {
                flags.set(k, v).map_err(|e| format!("{k}={v}: {e}"))
            };
            set(
                &mut flags,
                "opt_level",
                if optimize { "speed" } else { "none" },
            )?;
            // cranelift-jit requires these two.
            set(&mut flags, "use_colocated_libcalls", "false")?;
            set(&mut flags, "is_pic", "false")?;
            // Scorers never unwind (the imported functions cannot panic), and the
            // verifier is for debug builds: both cost compile time.
            set(&mut flags, "unwind_info", "false")?;
            set(
                &mut flags,
                "enable_verifier",
                if cfg!(debug_assertions) {
                    "true"
                } else {
                    "false"
                },
            )?;
            let builder = cranelift_native::builder().map_err(|e| e.to_string())?;
            builder
                .finish(settings::Flags::new(flags))
                .map_err(|e| e.to_string())
        })
        .clone()
        .map_err(JitError::Host)
}

fn new_module(optimize: bool) -> Result<JITModule, JitError> {
    let mut jb = JITBuilder::with_isa(isa(optimize)?, default_libcall_names());
    for imp in libm::imports() {
        jb.symbol(imp.name, imp.addr);
    }
    Ok(JITModule::new(jb))
}

thread_local! {
    /// Reused compile contexts: their allocations survive between compiles.
    static CONTEXTS: RefCell<(Context, FunctionBuilderContext)> =
        RefCell::new((Context::new(), FunctionBuilderContext::new()));
}

const ENTRY: &str = "derl_score";

impl Scorer {
    /// Compiles `program` with the default [`JitOptions`].
    pub fn compile(program: &Program) -> Result<Scorer, JitError> {
        Scorer::compile_with(program, JitOptions::default())
    }

    /// Compiles `program`.
    pub fn compile_with(program: &Program, options: JitOptions) -> Result<Scorer, JitError> {
        match compile_inner(program, options) {
            Ok(s) => Ok(s),
            // A target without the vector instructions we need: scalar code is
            // always available.
            Err(_) if options.simd && codegen::vectorizable(program) => compile_inner(
                program,
                JitOptions {
                    simd: false,
                    ..options
                },
            ),
            Err(e) => Err(e),
        }
    }

    /// The program this scorer computes.
    pub fn program(&self) -> &Program {
        &self.inner.program
    }

    /// True when the scorer runs the `f64x2` loop.
    pub fn is_simd(&self) -> bool {
        self.inner.simd
    }

    /// Bytes of machine code.
    pub fn code_size(&self) -> usize {
        self.inner.code_size
    }

    /// The native entry point. Prefer [`Scorer::score`]; see
    /// [`Scorer::score_raw`] for the contract. The pointer is valid while any
    /// handle to this scorer lives.
    pub fn entry(&self) -> ScoreFn {
        self.inner.func
    }

    /// Scores every trajectory of `batch` into `out` after validating it
    /// exactly as the interpreter does (shape, finiteness, declared ranges,
    /// horizon), so the checker's guarantees hold for every result.
    ///
    /// Validation is fused into the scoring loop: a second native function,
    /// compiled on the first call, computes exactly what
    /// [`Scorer::score_unvalidated`] computes and checks every value as it
    /// loads it (two or three vector operations per value, see
    /// docs/performance.md), so a batch is read once; what the loop does not load (a column the formula does
    /// not read, the steps of a signal outside its windows, the horizon) is
    /// checked beside it. (Scoring a value before validating it is safe:
    /// memory safety depends only on the shape, checked first.) When a value
    /// is bad, the error is the one [`validate`] reports for the whole batch
    /// (the first bad value in its order: primitives column by column, then
    /// the horizon, then signals), and every slot of `out` is NaN, so no
    /// result of a batch that failed can be taken for a score.
    ///
    /// Formulas with a `sum`, `mean`, `min` or `max` reduction are the
    /// exception: their fold loops are bound by throughput once they check
    /// too, and measured faster when scored and validated block by block
    /// (each block of rows is validated right after it is scored, while its
    /// values are in cache; docs/performance.md, issue 25, item 6).
    pub fn score(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), ScoreError> {
        // SAFETY: `[f64]` and `[MaybeUninit<f64>]` have the same layout, and
        // `score_into` writes only initialised `f64`s through the view, so
        // `out` stays initialised.
        let uninit = unsafe { &mut *(out as *mut [f64] as *mut [MaybeUninit<f64>]) };
        self.score_into(batch, uninit, false).map(|_| ())
    }

    /// [`Scorer::score`] through the fused validating loop for every
    /// formula, reductions included: the same results and errors, for tests
    /// and benchmarks that compare the two ways of validating.
    #[doc(hidden)]
    pub fn score_fused(&self, batch: &BatchView<'_>, out: &mut [f64]) -> Result<(), ScoreError> {
        // SAFETY: as in `score`.
        let uninit = unsafe { &mut *(out as *mut [f64] as *mut [MaybeUninit<f64>]) };
        self.score_into(batch, uninit, true).map(|_| ())
    }

    /// [`Scorer::score`] into a new vector, which is not zeroed first (the
    /// scorer writes every slot): for callers that hand the scores on, like
    /// the Python package, where zeroing 8 MB per 10⁶ rows costs as much as
    /// validating them.
    pub fn score_to_vec(&self, batch: &BatchView<'_>) -> Result<Vec<f64>, ScoreError> {
        let mut v = Vec::with_capacity(batch.len());
        self.score_into(batch, &mut v.spare_capacity_mut()[..batch.len()], false)?;
        // SAFETY: `score_into` returned `Ok`, so it initialised every one of
        // the `len` slots, which the capacity holds.
        unsafe { v.set_len(batch.len()) };
        Ok(v)
    }

    /// The body of [`Scorer::score`] on possibly uninitialised `out`: on
    /// `Ok` every slot holds its score; on a value error every slot is NaN;
    /// on a shape error nothing was written. `fused`: through the fused loop
    /// even for a formula with fold reductions.
    fn score_into<'o>(
        &self,
        batch: &BatchView<'_>,
        out: &'o mut [MaybeUninit<f64>],
        fused: bool,
    ) -> Result<&'o mut [f64], ScoreError> {
        let program = &self.inner.program;
        validate_shape_len(program, batch, out.len())?;
        let checked = if fused || !codegen::has_folds(program) {
            self.checked()
        } else {
            None
        };
        let Some(checked) = checked else {
            return self.score_blocks(batch, out);
        };
        let bad = with_ptrs(batch.primitives(), |prims| {
            with_ptrs(batch.signals(), |sigs| {
                // SAFETY: as in `run` (the validating function reads and
                // writes exactly what the scoring one does); `out` has `len`
                // slots, exclusively ours, and writing one needs no
                // initialised value there.
                unsafe {
                    (checked.func)(
                        prims,
                        sigs,
                        batch.step_offsets().as_ptr(),
                        out.as_mut_ptr().cast::<f64>(),
                        batch.len() as u64,
                    )
                }
            })
        });
        // SAFETY: the function wrote every one of the `len` slots.
        let out = unsafe { &mut *(out as *mut [MaybeUninit<f64>] as *mut [f64]) };
        let plan = &checked.plan;
        let ok = bad == 0
            && valid_except(
                program,
                batch,
                |c| plan.checks_primitive(c),
                |c| plan.checks_signal(c),
            );
        // A "no" may be a false alarm (see `codegen::RangeCheck`): the exact
        // validation decides, and its error is the one to report.
        if !ok && let Err(e) = validate(program, batch, out) {
            out.fill(f64::NAN);
            return Err(e);
        }
        Ok(out)
    }

    /// The validating variant, compiled on first use.
    fn checked(&self) -> Option<&Checked> {
        self.inner
            .checked
            .get_or_init(|| {
                let (program, options) = (&self.inner.program, self.inner.options);
                let plan = codegen::CheckPlan::new(program);
                let (module, ptr, _) = compile_function(program, options, Some(&plan)).ok()?;
                // SAFETY: `ptr` is the finalized code of a function defined
                // with `codegen::signature(.., true)`, which is `CheckedFn` in
                // the host's C calling convention; it stays valid while
                // `module` lives, which `Checked` owns.
                let func = unsafe { std::mem::transmute::<*const u8, CheckedFn>(ptr) };
                Some(Checked {
                    func,
                    plan,
                    _module: OwnedCode(Mutex::new(Some(module))),
                })
            })
            .as_ref()
    }

    /// [`Scorer::score_into`] for formulas with fold reductions, and when
    /// the validating variant is unavailable: scoring and validation alternate by blocks of rows
    /// ([`crate::validate::blocks`], tens of KiB each), so a block is
    /// validated while its values are still in cache.
    fn score_blocks<'o>(
        &self,
        batch: &BatchView<'_>,
        out: &'o mut [MaybeUninit<f64>],
    ) -> Result<&'o mut [f64], ScoreError> {
        let program = &self.inner.program;
        let mut prims = ColumnPtrs::new(batch.primitives());
        let ok = with_ptrs(batch.signals(), |sigs| {
            blocks(program, batch).all(|rows| {
                // SAFETY: as in `run`, for the rows `rows` only: `blocks`
                // yields ranges inside `0..len`, so the shifted primitive
                // pointers have `rows.len()` values each, the shifted
                // offsets `rows.len() + 1` entries (still absolute indices
                // into the signal columns, whose pointers are not shifted),
                // and `out[rows]` is exclusively ours (writing a slot needs
                // no initialised value there).
                unsafe {
                    (self.inner.func)(
                        prims.shifted(rows.start),
                        sigs,
                        batch.step_offsets().as_ptr().add(rows.start),
                        out.as_mut_ptr().add(rows.start).cast::<f64>(),
                        rows.len() as u64,
                    )
                }
                rows_valid(program, batch, rows)
            })
        });
        if !ok {
            for o in out.iter_mut() {
                o.write(f64::NAN);
            }
        }
        // SAFETY: every slot is initialised: the blocks, which cover
        // `0..len`, were all scored (`all` stopped early only on a failing
        // block, and then every slot was just set to NaN).
        let out = unsafe { &mut *(out as *mut [MaybeUninit<f64>] as *mut [f64]) };
        if !ok {
            validate(program, batch, out)?;
            // Unreachable while `rows_valid` agrees with `validate`; were
            // they ever to disagree, `validate` is the rule.
            self.run(batch, out);
        }
        Ok(out)
    }

    /// The unchecked fast path: checks only the shape (column counts and the
    /// output length, O(1)), not the values. For callers that guarantee every
    /// value is finite and inside its declared range (e.g. an environment
    /// that produces them); out-of-range values give whatever the formula
    /// computes on them, NaN and infinities included, exactly as
    /// [`crate::interp::score_unvalidated`] does. Never undefined behaviour:
    /// memory safety depends only on the shape.
    pub fn score_unvalidated(
        &self,
        batch: &BatchView<'_>,
        out: &mut [f64],
    ) -> Result<(), ScoreError> {
        validate_shape(&self.inner.program, batch, out)?;
        self.run(batch, out);
        Ok(())
    }

    /// Calls the native function on raw columns (for FFI callers holding
    /// tensors).
    ///
    /// # Safety
    /// `prims` points to one pointer per declared primitive, each to `n`
    /// readable `f64`s; `offsets` to `n + 1` non-decreasing `u32`s; `sigs` to
    /// one pointer per declared signal, each to `offsets[n]` readable `f64`s;
    /// `out` to `n` writable `f64`s not overlapping any input. Pointers of
    /// columns the formula does not read are never dereferenced.
    pub unsafe fn score_raw(
        &self,
        prims: *const *const f64,
        sigs: *const *const f64,
        offsets: *const u32,
        out: *mut f64,
        n: usize,
    ) {
        // SAFETY: the caller upholds the contract above, which is exactly what
        // the generated code reads and writes (docs/jit.md).
        unsafe { (self.inner.func)(prims, sigs, offsets, out, n as u64) }
    }

    fn run(&self, batch: &BatchView<'_>, out: &mut [f64]) {
        with_ptrs(batch.primitives(), |prims| {
            with_ptrs(batch.signals(), |sigs| {
                // SAFETY: `BatchView::new` checked that every primitive column
                // has `len` values, that the `len + 1` offsets start at 0 and
                // never decrease, and that every signal column has
                // `offsets[len]` values; `validate_shape` checked that the
                // column counts are the program's and that `out` has `len`
                // slots. The generated code reads only those elements (window
                // bounds are clamped into each trajectory's steps) and writes
                // only `out[0..len]`, which `&mut` makes exclusive.
                unsafe {
                    (self.inner.func)(
                        prims,
                        sigs,
                        batch.step_offsets().as_ptr(),
                        out.as_mut_ptr(),
                        batch.len() as u64,
                    )
                }
            })
        })
    }

    /// The CLIF of this scorer's function, before Cranelift's optimizations:
    /// what `derlc compile --emit clif` prints.
    pub fn clif(&self) -> String {
        clif_with(&self.inner.program, self.inner.options).unwrap_or_else(|e| format!("; {e}\n"))
    }
}

/// The CLIF a program compiles to (without compiling it).
pub fn clif(program: &Program) -> Result<String, JitError> {
    clif_with(program, JitOptions::default())
}

/// The CLIF a program compiles to with `options`.
pub fn clif_with(program: &Program, options: JitOptions) -> Result<String, JitError> {
    let mut module = new_module(options.optimize.applies_to(program))?;
    let sig = codegen::signature(&module, false);
    let mut func = cranelift_codegen::ir::Function::with_name_signature(
        cranelift_codegen::ir::UserFuncName::testcase(ENTRY),
        sig,
    );
    let mut fctx = FunctionBuilderContext::new();
    codegen::build(&mut module, &mut func, &mut fctx, program, options, None)?;
    let mut text = String::new();
    for (i, name) in imported_names(program).iter().enumerate() {
        text.push_str(&format!("; fn{i} = {name}\n"));
    }
    text.push_str(&func.display().to_string());
    Ok(text)
}

fn imported_names(program: &Program) -> Vec<&'static str> {
    let mut names = Vec::new();
    for n in program.nodes() {
        if let Some(name) = codegen::import_name(&n.op)
            && !names.contains(&name)
        {
            names.push(name);
        }
    }
    names
}

fn compile_inner(program: &Program, options: JitOptions) -> Result<Scorer, JitError> {
    let (module, ptr, code_size) = compile_function(program, options, None)?;
    // SAFETY: `ptr` is the finalized (executable) code of a function defined
    // with `codegen::signature(.., false)`, which is `ScoreFn` in the host's C
    // calling convention; it stays valid until `module.free_memory`, which
    // only `OwnedCode::drop` calls.
    let func = unsafe { std::mem::transmute::<*const u8, ScoreFn>(ptr) };
    Ok(Scorer {
        inner: Arc::new(Inner {
            func,
            program: program.clone(),
            options,
            simd: options.simd && codegen::vectorizable(program),
            code_size,
            _module: OwnedCode(Mutex::new(Some(module))),
            checked: OnceLock::new(),
        }),
    })
}

/// Compiles the scorer's function (the validating variant with `check`)
/// into a module of its own: the module, the function's code and its size.
fn compile_function(
    program: &Program,
    options: JitOptions,
    check: Option<&codegen::CheckPlan>,
) -> Result<(JITModule, *const u8, usize), JitError> {
    let cg = |e: cranelift_module::ModuleError| JitError::Codegen(e.to_string());
    let mut module = new_module(options.optimize.applies_to(program))?;
    let sig = codegen::signature(&module, check.is_some());
    let id = module
        .declare_function(ENTRY, Linkage::Local, &sig)
        .map_err(cg)?;
    let code_size = CONTEXTS.with(|c| -> Result<usize, JitError> {
        let mut c = c.borrow_mut();
        let (ctx, fctx) = &mut *c;
        ctx.clear();
        ctx.func.signature = sig;
        let r = codegen::build(&mut module, &mut ctx.func, fctx, program, options, check).and_then(
            |()| {
                module
                    .define_function(id, ctx)
                    .map_err(|e| JitError::Codegen(e.to_string()))
            },
        );
        let size = ctx
            .compiled_code()
            .map_or(0, |code| code.code_info().total_size as usize);
        ctx.clear();
        r?;
        Ok(size)
    })?;
    module.finalize_definitions().map_err(cg)?;
    let ptr = module.get_finalized_function(id);
    Ok((module, ptr, code_size))
}

/// Calls `f` with a pointer to an array of the columns' base pointers (on the
/// stack for up to 16 columns).
fn with_ptrs<R>(cols: &[&[f64]], f: impl FnOnce(*const *const f64) -> R) -> R {
    const STACK: usize = 16;
    if cols.len() <= STACK {
        let mut a = [std::ptr::null::<f64>(); STACK];
        for (p, c) in a.iter_mut().zip(cols) {
            *p = c.as_ptr();
        }
        f(a.as_ptr())
    } else {
        let v: Vec<*const f64> = cols.iter().map(|c| c.as_ptr()).collect();
        f(v.as_ptr())
    }
}

/// The primitive columns' base pointers, shifted to a block's first row
/// without allocating per block (on the stack for up to 16 columns).
struct ColumnPtrs<'a> {
    cols: &'a [&'a [f64]],
    stack: [*const f64; 16],
    heap: Vec<*const f64>,
}

impl<'a> ColumnPtrs<'a> {
    fn new(cols: &'a [&'a [f64]]) -> ColumnPtrs<'a> {
        let heap = if cols.len() > 16 {
            vec![std::ptr::null(); cols.len()]
        } else {
            Vec::new()
        };
        ColumnPtrs {
            cols,
            stack: [std::ptr::null(); 16],
            heap,
        }
    }

    /// The array of `col[row..]` pointers; `row` must be at most every
    /// column's length.
    fn shifted(&mut self, row: usize) -> *const *const f64 {
        let ptrs: &mut [*const f64] = if self.cols.len() > 16 {
            &mut self.heap
        } else {
            &mut self.stack
        };
        for (p, c) in ptrs.iter_mut().zip(self.cols) {
            *p = c[row..].as_ptr();
        }
        ptrs.as_ptr()
    }
}

/// A compile cache keyed by the program's canonical form (and the options).
///
/// It holds only weak references: the same formula compiled while a handle to
/// it lives returns that scorer; once every handle is dropped the code is
/// freed and the next request compiles again. Thread-safe; compiles run
/// outside the lock.
#[derive(Debug, Default)]
pub struct Cache {
    options: JitOptions,
    state: Mutex<CacheState>,
}

#[derive(Debug, Default)]
struct CacheState {
    map: HashMap<String, Weak<Inner>>,
    /// Prune dead entries when the map grows past this size.
    prune_at: usize,
    hits: u64,
    misses: u64,
}

/// Counters of a [`Cache`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CacheStats {
    /// Requests answered with a live scorer.
    pub hits: u64,
    /// Requests that compiled.
    pub misses: u64,
    /// Entries whose scorer is still alive.
    pub live: usize,
}

impl Cache {
    /// An empty cache with default options.
    pub fn new() -> Cache {
        Cache::default()
    }

    /// An empty cache compiling with `options`.
    pub fn with_options(options: JitOptions) -> Cache {
        Cache {
            options,
            state: Mutex::default(),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, CacheState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The live scorer of `program`'s canonical form, or a new one.
    pub fn get_or_compile(&self, program: &Program) -> Result<Scorer, JitError> {
        let key = program.canonical_form();
        {
            let mut st = self.lock();
            if let Some(inner) = st.map.get(&key).and_then(Weak::upgrade) {
                st.hits += 1;
                return Ok(Scorer { inner });
            }
        }
        let scorer = Scorer::compile_with(program, self.options)?;
        let mut st = self.lock();
        // Another thread may have compiled the same formula meanwhile: keep
        // the first so that both callers share one copy of the code.
        if let Some(inner) = st.map.get(&key).and_then(Weak::upgrade) {
            st.hits += 1;
            return Ok(Scorer { inner });
        }
        st.misses += 1;
        st.map.insert(key, Arc::downgrade(&scorer.inner));
        if st.map.len() > st.prune_at {
            // Amortised O(1): prune only after the map doubled since the last
            // prune, so dead keys never outnumber live ones by much.
            st.map.retain(|_, w| w.strong_count() > 0);
            st.prune_at = (2 * st.map.len()).max(64);
        }
        Ok(scorer)
    }

    /// Hit, miss and live-entry counts.
    pub fn stats(&self) -> CacheStats {
        let st = self.lock();
        CacheStats {
            hits: st.hits,
            misses: st.misses,
            live: st.map.values().filter(|w| w.strong_count() > 0).count(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_send_sync<T: Send + Sync>() {}

    #[test]
    fn handles_are_send_and_sync() {
        assert_send_sync::<Scorer>();
        assert_send_sync::<Cache>();
    }
}
