//! `derlc compile FILE --emit clif|ast|ranges|ir|normal`: shows a compiled
//! form of a reward file.

use std::io::Write as _;
use std::path::PathBuf;

use crate::common::{CompileFlags, Exit, Out};

/// What to print.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    /// Cranelift IR of the JIT's batched scorer (before Cranelift optimizes it).
    Clif,
    /// The syntax tree as an S-expression.
    Ast,
    /// The declared input ranges and the reward range the checker proved.
    Ranges,
    /// The resolved program (the IR every engine reads).
    Ir,
    /// The formula's normal form modulo what GRPO's advantages cannot see
    /// under `--scale` (docs/derl-run.md, *Equivalent rewards*).
    Normal,
}

/// GRPO's `scale_rewards`, for `--emit normal`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scale {
    /// Group scaling: positive affine maps are one formula.
    Group,
    /// Batch scaling: positive affine maps are one formula.
    Batch,
    /// No scaling: offsets are one formula.
    None,
}

/// Arguments of `derlc compile`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// The form to print.
    #[arg(long, value_enum, default_value_t = Emit::Clif)]
    emit: Emit,
    /// Use the scalar loop even where the `f64x2` loop applies (for `--emit clif`).
    #[arg(long)]
    no_simd: bool,
    /// The advantage scaling the normal form is taken under (for `--emit normal`).
    #[arg(long, value_enum, default_value_t = Scale::Group)]
    scale: Scale,
    /// The reward file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
}

/// Runs the subcommand; 0 on success, 1 when the file has errors, 2 on I/O errors.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    let compiled = match args.flags.compile(&args.file) {
        Ok(c) => c,
        Err(code) => return Ok(code),
    };
    if args.emit == Emit::Ast {
        match &compiled.module {
            Some(m) => {
                writeln!(out, "{}", derl::syntax::sexpr(m))?;
                return Ok(0);
            }
            None => return Ok(1),
        }
    }
    let Some(program) = &compiled.program else {
        eprintln!("error: {} has no `reward` to compile", args.file.display());
        return Ok(1);
    };
    match args.emit {
        Emit::Ast => unreachable!("handled above"),
        Emit::Ir => write!(out, "{program}")?,
        Emit::Normal => {
            use derl::normal::{Invariance, normal_form};
            let inv = match args.scale {
                Scale::Group | Scale::Batch => Invariance::Affine,
                Scale::None => Invariance::Offset,
            };
            let n = normal_form(program, inv);
            writeln!(out, "{}", n.source(program, args.flags.domain.as_deref()))?;
        }
        Emit::Ranges => {
            // Declared bounds exactly (they read back as written); the proven
            // range in 8 digits, rounded outward (`derlc check --format json`
            // has the exact f64s).
            use derl::check::fmt::{num, range};
            for p in program.primitives() {
                writeln!(
                    out,
                    "primitive {}: [{}, {}]",
                    p.name,
                    num(p.range.lo),
                    num(p.range.hi)
                )?;
            }
            for s in program.signals() {
                writeln!(
                    out,
                    "signal {}: [{}, {}]",
                    s.name,
                    num(s.range.lo),
                    num(s.range.hi)
                )?;
            }
            match compiled.range() {
                Some((lo, hi)) => writeln!(out, "reward: {}", range(lo, hi))?,
                None if compiled.report.is_none() => writeln!(out, "reward: not checked")?,
                None => writeln!(out, "reward: no range proven")?,
            }
        }
        Emit::Clif => {
            let options = derl::jit::JitOptions {
                simd: !args.no_simd,
                ..Default::default()
            };
            match derl::jit::clif_with(program, options) {
                Ok(text) => write!(out, "{text}")?,
                Err(e) => {
                    eprintln!("error: {e}");
                    return Ok(1);
                }
            }
        }
    }
    Ok(0)
}
