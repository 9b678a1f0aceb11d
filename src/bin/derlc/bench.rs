//! `derlc bench [--domain D] FILE [--batch N] [--format json]`: what a reward
//! costs. Scores N random trajectories drawn inside the declared ranges with
//! the JIT and the interpreter (checking that they agree bit for bit) and
//! prints ns per trajectory for each, their ratio, and the parse + check +
//! compile latency.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use derl::generate::{self, Rng};
use derl::jit::Scorer;
use serde::Serialize;

use crate::common::{CompileFlags, Exit, Format, Out, print_diagnostics, read_source_or_exit};

/// Arguments of `derlc bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// Trajectories per batch.
    #[arg(long, default_value_t = 4096)]
    batch: usize,
    /// Most steps per trajectory (capped by the domain's horizon).
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Seed of the random batch.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    format: Format,
    /// The reward file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
}

#[derive(Serialize)]
struct Report {
    file: String,
    batch: usize,
    mean_steps: f64,
    simd: bool,
    jit_ns_per_traj: f64,
    jit_validated_ns_per_traj: f64,
    interp_ns_per_traj: f64,
    /// `interp_ns_per_traj / jit_ns_per_traj`.
    ratio: f64,
    /// Parse + check + JIT compile, median of repeated compiles.
    compile_us: f64,
    parse_check_us: f64,
    jit_compile_us: f64,
    code_bytes: usize,
}

/// Median wall time of `f` over repeated runs (at least 5 runs and about
/// `budget` of time).
fn median_time(budget: Duration, mut f: impl FnMut()) -> Duration {
    f(); // warm caches and pages
    let mut times = Vec::new();
    let start = Instant::now();
    while times.len() < 5 || (start.elapsed() < budget && times.len() < 10_000) {
        let t = Instant::now();
        f();
        times.push(t.elapsed());
    }
    times.sort();
    times[times.len() / 2]
}

/// Generated trajectories may take at most this much memory.
const MAX_BATCH_BYTES: u64 = 4 << 30;

/// Refuses a batch that is empty or too large to generate in memory, before
/// anything is allocated. (Under the cap, 512 Mi values, the total step count
/// always fits the `u32` step offsets.)
fn check_batch_size(args: &Args, program: &derl::Program) -> Result<(), String> {
    if args.batch == 0 {
        return Err("--batch must be at least 1".into());
    }
    // Trajectories are never longer than the horizon (see `generate::batch`).
    let steps = program
        .horizon()
        .map_or(args.steps, |h| args.steps.min(h as usize));
    let (n, steps) = (args.batch as u64, steps as u64);
    let signals = program.signals().len() as u64;
    let steps = if signals == 0 { 0 } else { steps };
    // Primitives, offsets and both engines' outputs per trajectory, plus
    // every signal at every step; f64 or smaller each.
    let per_traj = program.primitives().len() as u64 + 3 + steps * signals;
    let bytes = n.saturating_mul(per_traj).saturating_mul(8);
    if bytes > MAX_BATCH_BYTES {
        let fits = (MAX_BATCH_BYTES / (8 * per_traj)).max(1);
        return Err(format!(
            "--batch {} with up to {} steps needs about {:.1} GiB for the generated \
             trajectories; the limit is {} GiB (try --batch {fits})",
            args.batch,
            steps,
            bytes as f64 / f64::from(1u32 << 30),
            MAX_BATCH_BYTES >> 30
        ));
    }
    Ok(())
}

/// Runs the benchmark; 0 on success, 1 on formula errors (or a file that
/// is not UTF-8) or an engine mismatch, 2 on I/O errors or a batch size it
/// refuses.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    match measure(args) {
        Ok(report) => {
            print_report(&report, args.format, out)?;
            Ok(0)
        }
        Err(code) => Ok(code),
    }
}

/// Compiles the file and measures it; `Err` holds the exit code after
/// printing why.
fn measure(args: &Args) -> Result<Report, i32> {
    let src = read_source_or_exit(&args.file)?;
    let Ok(options) = args.flags.options() else {
        return Err(2);
    };
    let compiler = derl::Compiler::new(options);
    let compiled = compiler.compile(&src);
    print_diagnostics(&compiled);
    if compiled.has_errors() {
        return Err(1);
    }
    let Some(program) = compiled.program else {
        eprintln!("error: {} has no `reward` to bench", args.file.display());
        return Err(1);
    };
    if let Err(e) = check_batch_size(args, &program) {
        eprintln!("error: {e}");
        return Err(2);
    }
    let scorer = match Scorer::compile(&program) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return Err(1);
        }
    };

    // Latency: the compiler keeps its parsed domain, as a search loop would.
    let budget = Duration::from_millis(300);
    let parse_check = median_time(budget, || {
        std::hint::black_box(compiler.compile(&src));
    });
    let jit = median_time(budget, || {
        std::hint::black_box(Scorer::compile(&program).ok());
    });
    let total = median_time(budget, || {
        let c = compiler.compile(&src);
        std::hint::black_box(c.program.as_ref().map(Scorer::compile));
    });

    let mut rng = Rng::new(args.seed);
    let batch = generate::batch(&mut rng, &program, args.batch, args.steps);
    let view = match batch.view() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return Err(1);
        }
    };
    let mut want = vec![0.0; view.len()];
    let mut got = vec![0.0; view.len()];
    if let Err(e) = derl::interp::score(&program, &view, &mut want) {
        eprintln!("error: {e}");
        return Err(1);
    }
    if let Err(e) = scorer.score(&view, &mut got) {
        eprintln!("error: {e}");
        return Err(1);
    }
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    if let Some(t) = (0..want.len()).find(|&t| !same(want[t], got[t])) {
        eprintln!(
            "error: engines disagree on trajectory {t}: interpreter {:?}, JIT {:?} (please report this bug)",
            want[t], got[t]
        );
        return Err(1);
    }
    let budget = Duration::from_millis(500);
    let per = |d: Duration| d.as_nanos() as f64 / args.batch.max(1) as f64;
    let jit_ns = per(median_time(budget, || {
        scorer
            .score_unvalidated(&view, &mut got)
            .expect("shape checked")
    }));
    let jit_validated_ns = per(median_time(budget, || {
        scorer.score(&view, &mut got).expect("values checked")
    }));
    let interp_ns = per(median_time(budget, || {
        derl::interp::score_unvalidated(&program, &view, &mut want).expect("shape checked")
    }));
    let steps = batch.step_offsets.last().copied().unwrap_or(0) as f64;
    let report = Report {
        file: args.file.display().to_string(),
        batch: args.batch,
        mean_steps: steps / args.batch.max(1) as f64,
        simd: scorer.is_simd(),
        jit_ns_per_traj: jit_ns,
        jit_validated_ns_per_traj: jit_validated_ns,
        interp_ns_per_traj: interp_ns,
        ratio: interp_ns / jit_ns,
        compile_us: total.as_secs_f64() * 1e6,
        parse_check_us: parse_check.as_secs_f64() * 1e6,
        jit_compile_us: jit.as_secs_f64() * 1e6,
        code_bytes: scorer.code_size(),
    };
    Ok(report)
}

/// Prints the report: one JSON line, or a few lines for people.
fn print_report(report: &Report, format: Format, out: &mut Out) -> std::io::Result<()> {
    match format {
        Format::Json => writeln!(
            out,
            "{}",
            // Plain numbers and strings: serializing cannot fail (NaN is `null`).
            serde_json::to_string(report).unwrap_or_default()
        )?,
        Format::Human => {
            writeln!(
                out,
                "{}: {} trajectories, {:.1} steps on average{}",
                report.file,
                report.batch,
                report.mean_steps,
                if report.simd { ", f64x2 loop" } else { "" }
            )?;
            writeln!(
                out,
                "  jit     {:>10.2} ns/trajectory ({:.2} validated)",
                report.jit_ns_per_traj, report.jit_validated_ns_per_traj
            )?;
            writeln!(
                out,
                "  interp  {:>10.2} ns/trajectory",
                report.interp_ns_per_traj
            )?;
            writeln!(out, "  ratio   {:>10.1}x", report.ratio)?;
            writeln!(
                out,
                "  compile {:>10.1} us (parse + check {:.1}, jit {:.1}; {} bytes of code)",
                report.compile_us, report.parse_check_us, report.jit_compile_us, report.code_bytes
            )?;
        }
    }
    Ok(())
}
