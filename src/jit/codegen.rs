//! Program → CLIF: one function that scores a whole batch.
//!
//! The function's signature is
//! `fn(prims: *const *const f64, sigs: *const *const f64, offsets: *const u32,
//! out: *mut f64, n: u64)` in the platform's C calling convention (see
//! `docs/jit.md`). Its shape:
//!
//! * the entry block loads the column base pointers the formula reads and
//!   computes every batch-invariant node (constants and anything built only
//!   from constants) once;
//! * a straight-line formula (no reduction, no imported call) runs a loop of
//!   `f64x2` vectors, [`UNROLL`] vectors per iteration, then a scalar tail;
//! * every other formula runs a scalar loop, one trajectory per iteration:
//!   the fold reductions (`sum`, `mean`, `min`, `max`) that share a window
//!   are computed by one fused loop over its steps, with one accumulator
//!   each; `first`/`last` are single loads.
//!
//! The serial left-to-right fold of every reduction is part of the semantics,
//! so one reduction is a chain of dependent adds; a fused loop gives the CPU
//! independent chains to overlap without changing any result (docs/jit.md).
//!
//! Every instruction used is bit-identical to the interpreter's operation
//! (IEEE-754 basic operations, `sqrt`, `fabs`, `fneg`, Cranelift's `fmin`/`fmax`
//! which are IEEE 754-2019 `minimum`/`maximum` exactly like
//! [`crate::semantics::min`]); everything else is a call into
//! [`super::libm`].

use std::collections::HashMap;

use cranelift_codegen::ir::condcodes::{FloatCC, IntCC};
use cranelift_codegen::ir::{
    self, AbiParam, BlockArg, Endianness, FuncRef, InstBuilder, MemFlagsData, Signature, Type,
    Value, types,
};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext, Variable};
use cranelift_module::{Linkage, Module, ModuleError};

use super::{JitError, JitOptions};
use crate::program::{BinOp, CmpOp, Func1, Op, Program, Reducer, ValueRange, Window};

/// Vectors per iteration of the SIMD loop. Unrolling to 2 measured no gain
/// (the loop is bound by loads: 4 loads + 1 store per trajectory of the paper
/// formula) and costs compile time, so one vector per iteration.
pub(crate) const UNROLL: usize = 1;

/// Reductions one fused loop may carry: more accumulators would spill out of
/// the 16 vector registers of x86-64.
const MAX_FUSED: usize = 12;

/// The signature of every scorer; a validating one ([`build`] with a
/// [`CheckPlan`]) also returns a `u64`, 0 when every value it checked is valid.
pub(crate) fn signature(module: &dyn Module, checked: bool) -> Signature {
    let ptr = module.target_config().pointer_type();
    let mut sig = module.make_signature();
    for _ in 0..4 {
        sig.params.push(AbiParam::new(ptr));
    }
    sig.params.push(AbiParam::new(types::I64));
    if checked {
        sig.returns.push(AbiParam::new(types::I64));
    }
    sig
}

/// How the validating loop checks that a value `v` lies in a finite range
/// `[lo, hi]` with two subtractions and no compare: `d = v - lo` and
/// `e = hi - v` are both `>= +0` (sign bit clear) exactly when `v` is in
/// range, and on NaN they are NaN, whose exponent is all ones. Scaled by a
/// power of two so that every in-range `d` and `e` is below 2 (bit 62, the
/// top exponent bit, clear), the OR of their bit patterns over a whole batch
/// has bits 63 and 62 clear only when every value was in range and none was
/// NaN (infinities are out of a finite range). A set bit may also be a false
/// alarm (`v = -0.0` when `lo` is `0.0`); the caller then runs the exact
/// [`crate::validate::validate`], so the answer is always its answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RangeCheck {
    lo: f64,
    hi: f64,
    /// `2^-k`, when `hi - lo >= 2`.
    scale: Option<f64>,
}

/// Bits 63 (sign) and 62 (top exponent bit) of [`RangeCheck`]'s OR.
const BAD_BITS: i64 = 0xC000_0000_0000_0000u64 as i64;

impl RangeCheck {
    /// For a range with `lo >= 0`, whose values are exactly the bit patterns
    /// `lo_bits..=hi_bits` read as unsigned integers (`-0.0` aside, a false
    /// alarm): `(k, t)` such that `v` is in range exactly when
    /// `bits(v) + k <= t` as signed 64-bit integers (wrapping add). That is
    /// `bits(v) - lo_bits <= hi_bits - lo_bits` unsigned, with both sides'
    /// top bit flipped, which turns it into the signed compare SSE4.2 has.
    fn integer(&self) -> Option<(i64, i64)> {
        // `lo` is finite (see `new`), never NaN.
        if self.lo < 0.0 {
            return None;
        }
        // `+ 0.0` turns a `-0.0` bound into `0.0`, which admits the same values.
        let lo = (self.lo + 0.0).to_bits();
        let width = (self.hi + 0.0).to_bits() - lo;
        let flip = 1u64 << 63;
        Some((flip.wrapping_sub(lo) as i64, (width ^ flip) as i64))
    }

    /// The check of `range`, or `None` when a bound is not finite (the
    /// caller validates such a column itself).
    pub(crate) fn new(range: ValueRange) -> Option<RangeCheck> {
        let (lo, hi) = (range.lo, range.hi);
        let width = hi - lo;
        if !(lo.is_finite() && hi.is_finite() && width.is_finite() && lo <= hi) {
            return None;
        }
        let mut scale = 1.0f64;
        // Powers of two down to 2^-1024 (subnormal) reach any finite width.
        while width * scale >= 2.0 {
            scale *= 0.5;
        }
        Some(RangeCheck {
            lo,
            hi,
            scale: (scale != 1.0).then_some(scale),
        })
    }
}

/// What the validating variant checks inside its loops; the caller checks
/// the rest (the horizon, and every column marked `None` here).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CheckPlan {
    /// Per primitive column: the check applied to every value the loop loads
    /// (every row's, since every primitive node is computed for every row).
    prims: Vec<Option<RangeCheck>>,
    /// Per signal column: the check and the windows whose fold loops check
    /// every one of their steps (together: every step of every row).
    sigs: Vec<Option<(RangeCheck, Vec<Window>)>>,
}

impl CheckPlan {
    /// The plan for `program`: a primitive is checked where the formula
    /// loads it; a signal in fold loops whose windows cover every step (`all`,
    /// or `early`, `mid` and `late`), loading it there for the check alone
    /// where the formula does not.
    pub(crate) fn new(program: &Program) -> CheckPlan {
        let (prims_read, _) = program.columns_read();
        let prims = program
            .primitives()
            .iter()
            .zip(prims_read)
            .map(|(p, read)| RangeCheck::new(p.range).filter(|_| read))
            .collect();
        // Windows that have a fold loop, and per signal those it folds over.
        let mut loops: Vec<Window> = Vec::new();
        let mut folded = vec![Vec::new(); program.signals().len()];
        for n in program.nodes() {
            if let Op::Reduce { op, signal, window } = n.op
                && is_fold(op)
            {
                if !loops.contains(&window) {
                    loops.push(window);
                }
                folded[signal as usize].push(window);
            }
        }
        let thirds = [Window::Early, Window::Mid, Window::Late];
        let sigs = program
            .signals()
            .iter()
            .zip(folded)
            .map(|(s, folded)| {
                let check = RangeCheck::new(s.range)?;
                let windows = if folded.contains(&Window::All) {
                    vec![Window::All]
                } else if thirds
                    .iter()
                    .all(|w| folded.contains(w) || loops.contains(w))
                {
                    thirds.to_vec()
                } else if loops.contains(&Window::All) {
                    vec![Window::All]
                } else {
                    return None;
                };
                Some((check, windows))
            })
            .collect();
        CheckPlan { prims, sigs }
    }

    /// True when the loop checks every value of primitive column `c`.
    pub(crate) fn checks_primitive(&self, c: usize) -> bool {
        self.prims[c].is_some()
    }

    /// True when the loops check every step of signal column `c`.
    pub(crate) fn checks_signal(&self, c: usize) -> bool {
        self.sigs[c].is_some()
    }
}

/// True when the formula is straight-line arithmetic that the `f64x2` loop
/// computes with instructions bit-identical to the scalar ones: no reductions
/// (their loops have per-trajectory trip counts) and no imported calls (a libm
/// call per lane would cost more than the vector saves).
pub(crate) fn vectorizable(program: &Program) -> bool {
    program.nodes().iter().all(|n| match n.op {
        Op::Reduce { .. } | Op::Pow(..) => false,
        Op::Call1(f, _) => matches!(f, Func1::Abs | Func1::Sqrt),
        _ => true,
    })
}

/// True when the formula has a fold reduction, i.e. a loop over steps.
pub(crate) fn has_folds(program: &Program) -> bool {
    program
        .nodes()
        .iter()
        .any(|n| matches!(n.op, Op::Reduce { op, .. } if is_fold(op)))
}

/// `sum`, `mean`, `min` and `max` fold over their window; `first` and `last`
/// read one step.
fn is_fold(op: Reducer) -> bool {
    !matches!(op, Reducer::First | Reducer::Last)
}

/// The import a node calls, if any.
pub(crate) fn import_name(op: &Op) -> Option<&'static str> {
    match op {
        Op::Call1(Func1::Exp, _) => Some("derl_exp"),
        Op::Call1(Func1::Log, _) => Some("derl_log"),
        Op::Call1(Func1::Tanh, _) => Some("derl_tanh"),
        Op::Call1(Func1::Sigmoid, _) => Some("derl_sigmoid"),
        Op::Pow(..) => Some("derl_pow"),
        _ => None,
    }
}

/// A computed node: a number, or a condition (`i8` 0/1 in scalar code, an
/// all-ones/all-zeros `i64x2` mask in vector code).
#[derive(Debug, Clone, Copy)]
enum Val {
    Num(Value),
    Cond(Value),
}

/// How many trajectories one value covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Lanes {
    One,
    Two,
}

/// Per-trajectory values shared by every reduction of the trajectory.
struct Steps {
    /// First step (absolute index into the signal columns).
    start: Value,
    /// Number of steps `T`.
    len: Value,
    /// `T / 3` and `2T / 3`, once needed.
    thirds: Option<(Value, Value)>,
    /// `T` as f64, once needed.
    len_f: Option<Value>,
}

struct Gen<'a, 'b> {
    b: FunctionBuilder<'b>,
    program: &'a Program,
    ptr: Type,
    prim_base: Vec<Option<Value>>,
    sig_base: Vec<Option<Value>>,
    offsets: Value,
    imports: HashMap<&'static str, FuncRef>,
    /// Fold reductions per loop: [`MAX_FUSED`], or 1 when not fusing.
    per_loop: usize,
    /// The validating variant's state.
    check: Option<CheckGen>,
}

/// The type of a check constant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Kind {
    F64,
    F64X2,
    I64X2,
}

/// The validating variant's plan and accumulators.
struct CheckGen {
    plan: CheckPlan,
    /// The OR of every check of the scalar loop (`f64`) and of the vector
    /// loop (`f64x2`, when there is one).
    scalar_acc: Variable,
    vector_acc: Option<Variable>,
    /// Batch-invariant constants of the checks, by bit pattern and kind,
    /// made in the entry block.
    consts: HashMap<(u64, Kind), Value>,
    /// Checks of the trajectory being emitted, not yet in an accumulator.
    pending: Vec<Value>,
}

/// Builds the scorer's body into `func` (whose signature must be
/// [`signature`]). `options.simd` asks for the vector loop, used only when the
/// program is [`vectorizable`]; `options.fuse` for fused reduction loops.
/// With `check`, the function also checks the values `check` names as it
/// loads them, computing the same scores (the checks only read the values),
/// and returns 0 when all were valid (see [`RangeCheck`]).
pub(crate) fn build(
    module: &mut dyn Module,
    func: &mut ir::Function,
    fctx: &mut FunctionBuilderContext,
    program: &Program,
    options: JitOptions,
    check: Option<&CheckPlan>,
) -> Result<(), JitError> {
    let cg = |e: ModuleError| JitError::Codegen(e.to_string());
    let ptr = module.target_config().pointer_type();
    // Declare imports first, in node order, so the CLIF text is deterministic.
    let mut import_ids = Vec::new();
    for n in program.nodes() {
        if let Some(name) = import_name(&n.op)
            && !import_ids.iter().any(|(m, _)| *m == name)
        {
            let mut sig = module.make_signature();
            let arity = if name == "derl_pow" { 2 } else { 1 };
            for _ in 0..arity {
                sig.params.push(AbiParam::new(types::F64));
            }
            sig.returns.push(AbiParam::new(types::F64));
            let id = module
                .declare_function(name, Linkage::Import, &sig)
                .map_err(cg)?;
            import_ids.push((name, id));
        }
    }
    let mut imports = HashMap::new();
    for (name, id) in import_ids {
        imports.insert(name, module.declare_func_in_func(id, func));
    }

    let mut b = FunctionBuilder::new(func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    b.switch_to_block(entry);
    let params = b.block_params(entry).to_vec();
    let (prims, sigs, offsets, out, n) = (params[0], params[1], params[2], params[3], params[4]);

    // Column base pointers, loaded once per batch.
    let mut prim_base = vec![None; program.primitives().len()];
    let mut sig_base = vec![None; program.signals().len()];
    for node in program.nodes() {
        match node.op {
            Op::Primitive(c) if prim_base[c as usize].is_none() => {
                let off = (c as usize * ptr.bytes() as usize) as i32;
                prim_base[c as usize] =
                    Some(b.ins().load(ptr, MemFlagsData::trusted(), prims, off));
            }
            Op::Reduce { signal, .. } if sig_base[signal as usize].is_none() => {
                let off = (signal as usize * ptr.bytes() as usize) as i32;
                sig_base[signal as usize] =
                    Some(b.ins().load(ptr, MemFlagsData::trusted(), sigs, off));
            }
            _ => {}
        }
    }
    // The validating variant may load a signal that no reduction reads.
    for (c, plan) in check.map_or(&[][..], |p| &p.sigs[..]).iter().enumerate() {
        if plan.is_some() && sig_base[c].is_none() {
            let off = (c * ptr.bytes() as usize) as i32;
            sig_base[c] = Some(b.ins().load(ptr, MemFlagsData::trusted(), sigs, off));
        }
    }
    let mut g = Gen {
        b,
        program,
        ptr,
        prim_base,
        sig_base,
        offsets,
        imports,
        per_loop: if options.fuse { MAX_FUSED } else { 1 },
        check: None,
    };

    // Batch-invariant nodes, computed in the entry block.
    let invariant = invariant_nodes(program);
    let simd = options.simd && vectorizable(program) && cfg!(target_endian = "little");
    if let Some(plan) = check {
        g.start_checks(plan, simd);
    }
    let inv_scalar = g.invariants(&invariant, Lanes::One);
    let inv_vector = if simd {
        Some(g.invariants(&invariant, Lanes::Two))
    } else {
        None
    };

    let zero = g.b.ins().iconst(types::I64, 0);
    let exit = g.b.create_block();
    let scalar = g.b.create_block();
    g.b.append_block_param(scalar, types::I64);

    if let Some(inv_vector) = inv_vector {
        // Vector loop over the first `n - n % (2 * UNROLL)` trajectories.
        let step = (2 * UNROLL) as i64;
        let nv = g.b.ins().band_imm_s(n, -step);
        let tail = g.b.create_block();
        g.b.append_block_param(tail, types::I64);
        let vbody = g.b.create_block();
        g.b.append_block_param(vbody, types::I64);
        let any = g.b.ins().icmp(IntCC::UnsignedLessThan, zero, nv);
        g.b.ins()
            .brif(any, vbody, &[zero.into()], tail, &[zero.into()]);

        g.b.switch_to_block(vbody);
        let i = g.b.block_params(vbody)[0];
        for u in 0..UNROLL {
            let iu = if u == 0 {
                i
            } else {
                g.b.ins().iadd_imm_s(i, 2 * u as i64)
            };
            let mut traj = Traj::new(iu);
            let r = g.trajectory(inv_vector.clone(), Lanes::Two, &mut traj);
            g.store(out, &mut traj, r, Lanes::Two);
            g.flush_checks(Lanes::Two);
        }
        let next = g.b.ins().iadd_imm_s(i, step);
        let more = g.b.ins().icmp(IntCC::UnsignedLessThan, next, nv);
        g.b.ins()
            .brif(more, vbody, &[next.into()], tail, &[next.into()]);

        g.b.switch_to_block(tail);
        let i = g.b.block_params(tail)[0];
        let any = g.b.ins().icmp(IntCC::UnsignedLessThan, i, n);
        g.b.ins().brif(any, scalar, &[i.into()], exit, &[]);
    } else {
        let any = g.b.ins().icmp(IntCC::UnsignedLessThan, zero, n);
        g.b.ins().brif(any, scalar, &[zero.into()], exit, &[]);
    }

    // Scalar loop: one trajectory per iteration (a do-while: the guard above
    // ensures at least one trajectory remains).
    g.b.switch_to_block(scalar);
    let i = g.b.block_params(scalar)[0];
    let mut traj = Traj::new(i);
    let r = g.scalar_trajectory(&inv_scalar, &mut traj);
    g.store(out, &mut traj, r, Lanes::One);
    g.flush_checks(Lanes::One);
    let next = g.b.ins().iadd_imm_s(i, 1);
    let more = g.b.ins().icmp(IntCC::UnsignedLessThan, next, n);
    g.b.ins().brif(more, scalar, &[next.into()], exit, &[]);

    g.b.switch_to_block(exit);
    match g.check_result() {
        Some(bad) => g.b.ins().return_(&[bad]),
        None => g.b.ins().return_(&[]),
    };
    g.b.seal_all_blocks();
    let cfg = module.target_config();
    g.b.finalize(cfg);
    Ok(())
}

/// Nodes whose value is the same for every trajectory: constants and nodes
/// computed only from them.
fn invariant_nodes(program: &Program) -> Vec<bool> {
    let mut inv = vec![false; program.nodes().len()];
    for (i, n) in program.nodes().iter().enumerate() {
        inv[i] = match n.op {
            Op::Const(_) => true,
            Op::Primitive(_) | Op::Reduce { .. } => false,
            ref op => op.operands().all(|o| inv[o.index()]),
        };
    }
    inv
}

impl Gen<'_, '_> {
    /// Sets up the validating variant (in the entry block): the zeroed
    /// accumulators and every check's constants.
    fn start_checks(&mut self, plan: &CheckPlan, simd: bool) {
        let scalar_acc = self.b.declare_var(types::F64);
        let zero = self.b.ins().f64const(0.0);
        self.b.def_var(scalar_acc, zero);
        let vector_acc = simd.then(|| {
            let v = self.b.declare_var(types::F64X2);
            let zero = self.b.ins().splat(types::F64X2, zero);
            self.b.def_var(v, zero);
            v
        });
        let mut consts = HashMap::new();
        let mut wanted = Vec::new();
        for rc in plan.prims.iter().flatten() {
            for x in [Some(rc.lo), Some(rc.hi), rc.scale].into_iter().flatten() {
                wanted.push((x.to_bits(), Kind::F64));
                if simd && rc.integer().is_none() {
                    wanted.push((x.to_bits(), Kind::F64X2));
                }
            }
            if let Some((k, t)) = rc.integer().filter(|_| simd) {
                wanted.push((k as u64, Kind::I64X2));
                wanted.push((t as u64, Kind::I64X2));
            }
        }
        for (rc, _) in plan.sigs.iter().flatten() {
            for x in [Some(rc.lo), Some(rc.hi), rc.scale].into_iter().flatten() {
                wanted.push((x.to_bits(), Kind::F64));
            }
        }
        for key @ (bits, kind) in wanted {
            if consts.contains_key(&key) {
                continue;
            }
            let c = match kind {
                Kind::F64 => self.b.ins().f64const(f64::from_bits(bits)),
                Kind::F64X2 => {
                    let c = self.b.ins().f64const(f64::from_bits(bits));
                    self.b.ins().splat(types::F64X2, c)
                }
                Kind::I64X2 => {
                    let c = self.b.ins().iconst(types::I64, bits as i64);
                    self.b.ins().splat(types::I64X2, c)
                }
            };
            consts.insert(key, c);
        }
        self.check = Some(CheckGen {
            plan: plan.clone(),
            scalar_acc,
            vector_acc,
            consts,
            pending: Vec::new(),
        });
    }

    /// The [`RangeCheck`] of the loaded value `v`: `(v - lo) | (hi - v)`,
    /// scaled, or in vectors for a range with `lo >= 0` the integer compare
    /// of [`RangeCheck::integer`]; an in-range value leaves bits 63 and 62
    /// clear.
    fn range_check(&mut self, v: Value, rc: RangeCheck, lanes: Lanes) -> Value {
        let kind = match lanes {
            Lanes::One => Kind::F64,
            Lanes::Two => Kind::F64X2,
        };
        let consts = &self.check.as_ref().expect("checking").consts;
        let konst = |x: f64| consts[&(x.to_bits(), kind)];
        if let (Lanes::Two, Some((k, t))) = (lanes, rc.integer()) {
            let (k, t) = (
                consts[&(k as u64, Kind::I64X2)],
                consts[&(t as u64, Kind::I64X2)],
            );
            let little = MemFlagsData::new().with_endianness(Endianness::Little);
            let u = self.b.ins().bitcast(types::I64X2, little, v);
            let y = self.b.ins().iadd(u, k);
            let bad = self.b.ins().icmp(IntCC::SignedGreaterThan, y, t);
            return self.b.ins().bitcast(types::F64X2, little, bad);
        }
        let (hi, lo, scale) = (konst(rc.hi), konst(rc.lo), rc.scale.map(konst));
        // `v - 0.0` is `v` bit for bit (`-0.0 - 0.0` is `-0.0`).
        let mut d = if rc.lo == 0.0 && rc.lo.is_sign_positive() {
            v
        } else {
            self.b.ins().fsub(v, lo)
        };
        let mut e = self.b.ins().fsub(hi, v);
        if let Some(k) = scale {
            d = self.b.ins().fmul(d, k);
            e = self.b.ins().fmul(e, k);
        }
        self.b.ins().bor(d, e)
    }

    /// The OR of `vals` as a balanced tree (a short dependency chain).
    fn or_tree(&mut self, mut vals: Vec<Value>) -> Option<Value> {
        while vals.len() > 1 {
            let next = vals
                .chunks(2)
                .map(|p| match *p {
                    [a, b] => self.b.ins().bor(a, b),
                    [a] => a,
                    _ => unreachable!("chunks of two"),
                })
                .collect();
            vals = next;
        }
        vals.pop()
    }

    /// ORs `checks` into the accumulator of `lanes`.
    fn accumulate(&mut self, checks: Vec<Value>, lanes: Lanes) {
        let Some(t) = self.or_tree(checks) else {
            return;
        };
        let c = self.check.as_ref().expect("checking");
        let var = match lanes {
            Lanes::One => c.scalar_acc,
            Lanes::Two => c.vector_acc.expect("a vector loop"),
        };
        let acc = self.b.use_var(var);
        let acc = self.b.ins().bor(acc, t);
        self.b.def_var(var, acc);
    }

    /// Accumulates the checks of the trajectory just emitted.
    fn flush_checks(&mut self, lanes: Lanes) {
        if let Some(c) = self.check.as_mut() {
            let pending = std::mem::take(&mut c.pending);
            self.accumulate(pending, lanes);
        }
    }

    /// At the exit: bits 63 and 62 of the OR of both accumulators, as `i64`.
    fn check_result(&mut self) -> Option<Value> {
        let c = self.check.as_ref()?;
        let (scalar, vector) = (c.scalar_acc, c.vector_acc);
        let s = self.b.use_var(scalar);
        let mut bits = self.b.ins().bitcast(types::I64, MemFlagsData::new(), s);
        if let Some(v) = vector {
            let v = self.b.use_var(v);
            let v = self.b.ins().bitcast(
                types::I64X2,
                MemFlagsData::new().with_endianness(Endianness::Little),
                v,
            );
            for lane in 0..2 {
                let x = self.b.ins().extractlane(v, lane);
                bits = self.b.ins().bor(bits, x);
            }
        }
        Some(self.b.ins().band_imm_s(bits, BAD_BITS))
    }

    fn invariants(&mut self, invariant: &[bool], lanes: Lanes) -> Vec<Option<Val>> {
        let mut vals = vec![None; invariant.len()];
        for (i, &is_inv) in invariant.iter().enumerate() {
            if is_inv {
                let op = self.program.nodes()[i].op;
                // Invariant nodes never read the batch, so no trajectory index
                // or step data is needed.
                vals[i] = Some(self.node(&op, &vals, lanes, None));
            }
        }
        vals
    }

    /// Emits the reward of the trajectory (or `f64x2` pair) `traj`, computing
    /// every node not already in `vals`.
    fn trajectory(&mut self, mut vals: Vec<Option<Val>>, lanes: Lanes, traj: &mut Traj) -> Value {
        for k in 0..vals.len() {
            if vals[k].is_none() {
                let op = self.program.nodes()[k].op;
                vals[k] = Some(self.node(&op, &vals, lanes, Some(traj)));
            }
        }
        let root = vals[self.program.root().index()].expect("every node is computed");
        self.num(root, lanes)
    }

    /// Emits the reward of one scalar trajectory: first its reductions (folds
    /// fused per window), then the rest of the formula.
    fn scalar_trajectory(&mut self, invariants: &[Option<Val>], traj: &mut Traj) -> Value {
        let mut vals = invariants.to_vec();
        // Folds grouped by window, in node order (the CLIF is deterministic).
        let mut classes: Vec<(Window, Vec<Fold>)> = Vec::new();
        for (k, node) in self.program.nodes().iter().enumerate() {
            if let Op::Reduce { op, signal, window } = node.op {
                if is_fold(op) {
                    let fold = Fold {
                        node: Some(k),
                        op,
                        signal,
                        check: None,
                    };
                    match classes.iter_mut().find(|(w, _)| *w == window) {
                        Some((_, folds)) => folds.push(fold),
                        None => classes.push((window, vec![fold])),
                    }
                } else {
                    vals[k] = Some(Val::Num(self.pick(op, signal, window, traj)));
                }
            }
        }
        for (window, mut folds) in classes {
            self.plan_fold_checks(window, &mut folds);
            for chunk in folds.chunks(self.per_loop) {
                let results = self.fused_folds(window, chunk, traj);
                let nodes = chunk.iter().filter_map(|f| f.node);
                for (node, r) in nodes.zip(results) {
                    vals[node] = Some(Val::Num(r));
                }
            }
        }
        self.trajectory(vals, Lanes::One, traj)
    }

    /// In the validating variant: marks the first fold of each signal that
    /// the plan checks over `window` to check its steps, and adds a
    /// check-only member for such a signal that no fold of the window reads.
    fn plan_fold_checks(&mut self, window: Window, folds: &mut Vec<Fold>) {
        let Some(c) = self.check.as_ref() else {
            return;
        };
        for (signal, plan) in c.plan.sigs.iter().enumerate() {
            let Some((rc, windows)) = plan else {
                continue;
            };
            if !windows.contains(&window) {
                continue;
            }
            match folds.iter_mut().find(|f| f.signal as usize == signal) {
                Some(f) => f.check = Some(*rc),
                None => folds.push(Fold {
                    node: None,
                    op: Reducer::Sum,
                    signal: signal as u32,
                    check: Some(*rc),
                }),
            }
        }
    }

    fn store(&mut self, out: Value, traj: &mut Traj, v: Value, lanes: Lanes) {
        let off = self.byte_offset(traj);
        let addr = self.b.ins().iadd(out, off);
        let flags = match lanes {
            Lanes::One => MemFlagsData::trusted(),
            // Only 8-byte aligned: `trusted` would claim 16.
            Lanes::Two => MemFlagsData::new().with_notrap(),
        };
        self.b.ins().store(flags, v, addr, 0);
    }

    /// `8 * i` for the trajectory, computed once and shared by its primitive
    /// loads and its store (without the optimizer, nothing else would merge
    /// them).
    fn byte_offset(&mut self, traj: &mut Traj) -> Value {
        if let Some(off) = traj.byte_offset {
            return off;
        }
        let off = self.b.ins().ishl_imm_u(traj.i, 3);
        let off = if self.ptr == types::I64 {
            off
        } else {
            self.b.ins().ireduce(self.ptr, off)
        };
        traj.byte_offset = Some(off);
        off
    }

    fn elem_addr(&mut self, base: Value, i: Value, shift: i64) -> Value {
        let off = self.b.ins().ishl_imm_u(i, shift);
        let off = if self.ptr == types::I64 {
            off
        } else {
            self.b.ins().ireduce(self.ptr, off)
        };
        self.b.ins().iadd(base, off)
    }

    fn f64const(&mut self, x: f64, lanes: Lanes) -> Value {
        let c = self.b.ins().f64const(x);
        match lanes {
            Lanes::One => c,
            Lanes::Two => self.b.ins().splat(types::F64X2, c),
        }
    }

    /// A condition as a number: 1.0 or 0.0 (how the interpreter stores it).
    fn num(&mut self, v: Val, lanes: Lanes) -> Value {
        match v {
            Val::Num(x) => x,
            Val::Cond(c) => {
                let one = self.f64const(1.0, lanes);
                let zero = self.f64const(0.0, lanes);
                self.select(c, one, zero, lanes)
            }
        }
    }

    /// A number as a condition: `x != 0` (true for NaN, as in the interpreter).
    fn cond(&mut self, v: Val, lanes: Lanes) -> Value {
        match v {
            Val::Cond(c) => c,
            Val::Num(x) => {
                let zero = self.f64const(0.0, lanes);
                self.b.ins().fcmp(FloatCC::NotEqual, x, zero)
            }
        }
    }

    fn select(&mut self, c: Value, a: Value, b: Value, lanes: Lanes) -> Value {
        match lanes {
            Lanes::One => self.b.ins().select(c, a, b),
            Lanes::Two => {
                let mask = self.b.ins().bitcast(
                    types::F64X2,
                    MemFlagsData::new().with_endianness(Endianness::Little),
                    c,
                );
                self.b.ins().bitselect(mask, a, b)
            }
        }
    }

    fn node(
        &mut self,
        op: &Op,
        vals: &[Option<Val>],
        lanes: Lanes,
        traj: Option<&mut Traj>,
    ) -> Val {
        let get = |id: crate::program::NodeId| vals[id.index()].expect("operands come first");
        match *op {
            Op::Const(c) => Val::Num(self.f64const(c, lanes)),
            Op::Primitive(c) => {
                let traj = traj.expect("primitives are never invariant");
                let base = self.prim_base[c as usize].expect("base loaded in entry");
                let off = self.byte_offset(traj);
                let addr = self.b.ins().iadd(base, off);
                let v = match lanes {
                    Lanes::One => self
                        .b
                        .ins()
                        .load(types::F64, MemFlagsData::trusted(), addr, 0),
                    Lanes::Two => {
                        self.b
                            .ins()
                            .load(types::F64X2, MemFlagsData::new().with_notrap(), addr, 0)
                    }
                };
                if let Some(rc) = self.check.as_ref().and_then(|k| k.plan.prims[c as usize]) {
                    let t = self.range_check(v, rc, lanes);
                    self.check.as_mut().expect("checking").pending.push(t);
                }
                Val::Num(v)
            }
            Op::Reduce { .. } => {
                unreachable!("`lanes` computes every reduction before the other nodes")
            }
            Op::Neg(a) => {
                let x = self.num(get(a), lanes);
                Val::Num(self.b.ins().fneg(x))
            }
            Op::Binary(bop, a, c) => {
                let x = self.num(get(a), lanes);
                let y = self.num(get(c), lanes);
                Val::Num(match bop {
                    BinOp::Add => self.b.ins().fadd(x, y),
                    BinOp::Sub => self.b.ins().fsub(x, y),
                    BinOp::Mul => self.b.ins().fmul(x, y),
                    BinOp::Div => self.b.ins().fdiv(x, y),
                })
            }
            Op::Call1(f, a) => {
                let x = self.num(get(a), lanes);
                Val::Num(match f {
                    Func1::Abs => self.b.ins().fabs(x),
                    Func1::Sqrt => self.b.ins().sqrt(x),
                    _ => {
                        assert_eq!(lanes, Lanes::One, "calls are scalar");
                        let name = import_name(op).expect("an imported function");
                        self.call(name, &[x])
                    }
                })
            }
            Op::Pow(a, k) => {
                assert_eq!(lanes, Lanes::One, "calls are scalar");
                let x = self.num(get(a), lanes);
                let k = self.b.ins().f64const(k);
                Val::Num(self.call("derl_pow", &[x, k]))
            }
            Op::Min(a, c) => {
                let x = self.num(get(a), lanes);
                let y = self.num(get(c), lanes);
                Val::Num(self.b.ins().fmin(x, y))
            }
            Op::Max(a, c) => {
                let x = self.num(get(a), lanes);
                let y = self.num(get(c), lanes);
                Val::Num(self.b.ins().fmax(x, y))
            }
            Op::Clamp(x, lo, hi) => {
                let x = self.num(get(x), lanes);
                let lo = self.num(get(lo), lanes);
                let hi = self.num(get(hi), lanes);
                let m = self.b.ins().fmax(x, lo);
                Val::Num(self.b.ins().fmin(m, hi))
            }
            Op::Compare(cop, a, c) => {
                let x = self.num(get(a), lanes);
                let y = self.num(get(c), lanes);
                // Ordered comparisons are false on NaN; `NotEqual` is
                // "unordered or not equal", so true on NaN: Rust's `!=`.
                let cc = match cop {
                    CmpOp::Lt => FloatCC::LessThan,
                    CmpOp::Le => FloatCC::LessThanOrEqual,
                    CmpOp::Gt => FloatCC::GreaterThan,
                    CmpOp::Ge => FloatCC::GreaterThanOrEqual,
                    CmpOp::Eq => FloatCC::Equal,
                    CmpOp::Ne => FloatCC::NotEqual,
                };
                Val::Cond(self.b.ins().fcmp(cc, x, y))
            }
            Op::And(a, c) => {
                let p = self.cond(get(a), lanes);
                let q = self.cond(get(c), lanes);
                Val::Cond(self.b.ins().band(p, q))
            }
            Op::Or(a, c) => {
                let p = self.cond(get(a), lanes);
                let q = self.cond(get(c), lanes);
                Val::Cond(self.b.ins().bor(p, q))
            }
            Op::Not(a) => {
                let p = self.cond(get(a), lanes);
                Val::Cond(match lanes {
                    Lanes::One => self.b.ins().bxor_imm_u(p, 1),
                    Lanes::Two => self.b.ins().bnot(p),
                })
            }
            Op::Select(c, a, d) => {
                let p = self.cond(get(c), lanes);
                let x = self.num(get(a), lanes);
                let y = self.num(get(d), lanes);
                Val::Num(self.select(p, x, y, lanes))
            }
        }
    }

    fn call(&mut self, name: &'static str, args: &[Value]) -> Value {
        let f = self.imports[name];
        let inst = self.b.ins().call(f, args);
        self.b.inst_results(inst)[0]
    }

    /// `x / 3` for every `u64` `x`: multiply by `ceil(2^65 / 3)` and keep the
    /// top 63 bits of the 128-bit product (exact for all 64-bit inputs; see the
    /// unit test), avoiding a 64-bit `udiv` per trajectory.
    fn div3(&mut self, x: Value) -> Value {
        let m = self
            .b
            .ins()
            .iconst(types::I64, 0xAAAA_AAAA_AAAA_AAABu64 as i64);
        let hi = self.b.ins().umulhi(x, m);
        self.b.ins().ushr_imm_u(hi, 1)
    }

    fn steps(&mut self, traj: &mut Traj) -> (Value, Value) {
        if traj.steps.is_none() {
            let addr = self.elem_addr(self.offsets, traj.i, 2);
            let s = self
                .b
                .ins()
                .load(types::I32, MemFlagsData::trusted(), addr, 0);
            let e = self
                .b
                .ins()
                .load(types::I32, MemFlagsData::trusted(), addr, 4);
            let s = self.b.ins().uextend(types::I64, s);
            let e = self.b.ins().uextend(types::I64, e);
            let len = self.b.ins().isub(e, s);
            traj.steps = Some(Steps {
                start: s,
                len,
                thirds: None,
                len_f: None,
            });
        }
        let st = traj.steps.as_ref().expect("just set");
        (st.start, st.len)
    }

    /// The window's step range relative to the trajectory's first step, as in
    /// [`crate::semantics::window_range`].
    fn window(&mut self, window: Window, traj: &mut Traj) -> (Value, Value) {
        let (_, t) = self.steps(traj);
        let thirds = |g: &mut Self, traj: &mut Traj| {
            let st = traj.steps.as_mut().expect("steps loaded");
            if let Some(th) = st.thirds {
                return th;
            }
            let t3 = g.div3(t);
            // T < 2^32 (u32 offsets), so 2T cannot overflow.
            let t2 = g.b.ins().ishl_imm_u(t, 1);
            let t23 = g.div3(t2);
            traj.steps.as_mut().expect("steps loaded").thirds = Some((t3, t23));
            (t3, t23)
        };
        match window {
            Window::All => {
                let z = self.b.ins().iconst(types::I64, 0);
                (z, t)
            }
            Window::Early => {
                let z = self.b.ins().iconst(types::I64, 0);
                (z, thirds(self, traj).0)
            }
            Window::Mid => thirds(self, traj),
            Window::Late => (thirds(self, traj).1, t),
            Window::Frac(a, b) => {
                let tf = match traj.steps.as_ref().and_then(|s| s.len_f) {
                    Some(tf) => tf,
                    None => {
                        let tf = self.b.ins().fcvt_from_uint(types::F64, t);
                        traj.steps.as_mut().expect("steps loaded").len_f = Some(tf);
                        tf
                    }
                };
                let mut at = |f: f64| {
                    // floor(f * T) in f64, then Rust's saturating `as usize`
                    // (NaN and negatives to 0) and `.min(T)`.
                    let c = self.b.ins().f64const(f);
                    let x = self.b.ins().fmul(c, tf);
                    let x = self.b.ins().floor(x);
                    let x = self.b.ins().fcvt_to_uint_sat(types::I64, x);
                    self.b.ins().umin(x, t)
                };
                let s = at(a);
                let e = at(b);
                let e = self.b.ins().umax(e, s);
                (s, e)
            }
        }
    }

    /// `first` / `last` of a window: one load, or 0 for an empty window.
    fn pick(&mut self, op: Reducer, signal: u32, window: Window, traj: &mut Traj) -> Value {
        let (start, _) = self.steps(traj);
        let (ws, we) = self.window(window, traj);
        let lo = self.b.ins().iadd(start, ws);
        let hi = self.b.ins().iadd(start, we);
        let base = self.sig_base[signal as usize].expect("base loaded in entry");
        let join = self.b.create_block();
        self.b.append_block_param(join, types::F64);
        let zero = self.b.ins().f64const(0.0);
        let nonempty = self.b.ins().icmp(IntCC::UnsignedLessThan, lo, hi);
        let pick = self.b.create_block();
        self.b.ins().brif(nonempty, pick, &[], join, &[zero.into()]);
        self.b.switch_to_block(pick);
        let k = if op == Reducer::First {
            lo
        } else {
            self.b.ins().iadd_imm_s(hi, -1)
        };
        let v = self.load_step(base, k);
        self.b.ins().jump(join, &[v.into()]);
        self.b.switch_to_block(join);
        self.b.block_params(join)[0]
    }

    fn load_step(&mut self, base: Value, k: Value) -> Value {
        let addr = self.elem_addr(base, k, 3);
        self.b
            .ins()
            .load(types::F64, MemFlagsData::trusted(), addr, 0)
    }

    /// The fold reductions `folds`, all over `window`, of one trajectory, in
    /// one loop over the window's steps.
    ///
    /// Each accumulator starts from its operation's identity (`-0.0` for
    /// sums, `-inf` for `max`, `+inf` for `min`: `identity ⊕ x` is `x` bit
    /// for bit, NaN and signed zeros included), so folding from the first
    /// step computes exactly the interpreter's `fold(first, ...)`; an empty
    /// window gives 0.
    fn fused_folds(&mut self, window: Window, folds: &[Fold], traj: &mut Traj) -> Vec<Value> {
        let (start, _) = self.steps(traj);
        let (ws, we) = self.window(window, traj);
        let lo = self.b.ins().iadd(start, ws);
        let count = self.b.ins().isub(we, ws);
        let members: Vec<Member> = folds
            .iter()
            .map(|f| Member {
                base: self.sig_base[f.signal as usize].expect("base loaded in entry"),
                op: f.node.map(|_| f.op),
                check: f.check,
            })
            .collect();
        let ops: Vec<Reducer> = members.iter().filter_map(|m| m.op).collect();
        let identities: Vec<Value> = ops
            .iter()
            .map(|&op| {
                let id = match op {
                    Reducer::Min => f64::INFINITY,
                    Reducer::Max => f64::NEG_INFINITY,
                    _ => -0.0,
                };
                self.b.ins().f64const(id)
            })
            .collect();
        let zero = self.b.ins().iconst(types::I64, 0);
        let accs = self.fold_loop(lo, zero, count, &members, identities);
        let fzero = self.b.ins().f64const(0.0);
        let nonempty = self.b.ins().icmp(IntCC::UnsignedLessThan, zero, count);
        let mut count_f = None;
        ops.iter()
            .zip(accs)
            .map(|(&op, acc)| {
                let v = if op == Reducer::Mean {
                    let c = *count_f
                        .get_or_insert_with(|| self.b.ins().fcvt_from_uint(types::F64, count));
                    self.b.ins().fdiv(acc, c)
                } else {
                    acc
                };
                self.b.ins().select(nonempty, v, fzero)
            })
            .collect()
    }

    /// Emits `for j in from..to { acc[f] ⊕= signal_f[lo + j] }` for every
    /// member `f` that folds (checking the loaded value of every member that
    /// checks) and returns the accumulators after the loop.
    fn fold_loop(
        &mut self,
        lo: Value,
        from: Value,
        to: Value,
        members: &[Member],
        accs: Vec<Value>,
    ) -> Vec<Value> {
        let body = self.b.create_block();
        self.b.append_block_param(body, types::I64);
        let done = self.b.create_block();
        for _ in &accs {
            self.b.append_block_param(body, types::F64);
            self.b.append_block_param(done, types::F64);
        }
        let args = |j: Option<Value>, accs: &[Value]| -> Vec<BlockArg> {
            j.into_iter()
                .chain(accs.iter().copied())
                .map(BlockArg::from)
                .collect()
        };
        // `j < to`: an iteration from step `j`; else the loop is done.
        let step_or_done = |g: &mut Self, j: Value, accs: &[Value]| {
            let more = g.b.ins().icmp(IntCC::UnsignedLessThan, j, to);
            g.b.ins()
                .brif(more, body, &args(Some(j), accs), done, &args(None, accs));
        };
        step_or_done(self, from, &accs);

        self.b.switch_to_block(body);
        let params = self.b.block_params(body).to_vec();
        let (j, accs) = (params[0], &params[1..]);
        let k = self.b.ins().iadd(lo, j);
        let mut accs = accs.iter();
        let mut new_accs = Vec::new();
        let mut checks = Vec::new();
        for m in members {
            let x = self.load_step(m.base, k);
            if let Some(rc) = m.check {
                checks.push(self.range_check(x, rc, Lanes::One));
            }
            if let Some(op) = m.op {
                let acc = *accs.next().expect("one accumulator per fold");
                new_accs.push(match op {
                    Reducer::Min => self.b.ins().fmin(acc, x),
                    Reducer::Max => self.b.ins().fmax(acc, x),
                    _ => self.b.ins().fadd(acc, x),
                });
            }
        }
        self.accumulate(checks, Lanes::One);
        let accs = new_accs;
        let next = self.b.ins().iadd_imm_s(j, 1);
        step_or_done(self, next, &accs);

        self.b.switch_to_block(done);
        self.b.block_params(done).to_vec()
    }
}

/// A fold reduction of the program: its node, operation and signal; with
/// no node, a load of the signal only for `check`.
struct Fold {
    node: Option<usize>,
    op: Reducer,
    signal: u32,
    /// The check of every step the loop loads, in the validating variant.
    check: Option<RangeCheck>,
}

/// One load of a fold loop: its column, what it folds into, how it is checked.
struct Member {
    base: Value,
    op: Option<Reducer>,
    check: Option<RangeCheck>,
}

/// The trajectory being emitted.
struct Traj {
    /// Its index.
    i: Value,
    /// Its steps, once a reduction needed them.
    steps: Option<Steps>,
    /// `8 * i`, once a primitive load or the store needed it.
    byte_offset: Option<Value>,
}

impl Traj {
    fn new(i: Value) -> Traj {
        Traj {
            i,
            steps: None,
            byte_offset: None,
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn div3_by_multiplication_is_exact() {
        let div3 = |x: u64| ((((x as u128) * 0xAAAA_AAAA_AAAA_AAABu128) >> 64) as u64) >> 1;
        for x in 0..100_000u64 {
            assert_eq!(div3(x), x / 3, "{x}");
        }
        for x in [
            u32::MAX as u64,
            2 * u32::MAX as u64,
            u64::MAX,
            u64::MAX - 1,
            1 << 63,
        ] {
            assert_eq!(div3(x), x / 3, "{x}");
        }
    }
}
