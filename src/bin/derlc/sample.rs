//! `derlc sample`: random formulas from the decoding automaton, to debug it and
//! to show what the Meta-Optimizer's search space looks like.

use std::io::Write as _;
use std::path::PathBuf;

use derl::automaton::{Automaton, Grammar, Semantics, Vocab, VocabConfig};
use derl::generate::Rng;
use derl::{Compiler, Options, SourceFile};

use crate::common::{Exit, Out};

/// Arguments of `derlc sample`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The domain whose primitives and signals formulas use.
    #[arg(long, value_name = "NAME")]
    pub domain: String,
    /// Directory searched for `DOMAIN.drl` before the embedded stdlib (repeatable).
    #[arg(long, value_name = "DIR")]
    pub stdlib: Vec<PathBuf>,
    /// How many formulas.
    #[arg(long, default_value_t = 20)]
    pub n: usize,
    /// Most tokens per formula (EOS not counted).
    #[arg(long, default_value_t = 32)]
    pub budget: u32,
    /// Random seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The constant palette, comma-separated (default: 0, 0.1, ..., 1, 2).
    #[arg(long, value_name = "X,Y,...", value_delimiter = ',', value_parser = finite_constant)]
    pub constants: Option<Vec<f64>>,
    /// Also run the checker on each formula and print its verdict and range.
    #[arg(long)]
    pub check: bool,
    /// `designer`: formulas a reward designer would write (what `derl run`
    /// samples by default); `safe`: names in place and guards so formulas pass
    /// the checker; `domain`: names in place only; `syntax`: the grammar alone.
    #[arg(long, value_enum, default_value_t = Mode::Safe)]
    pub semantics: Mode,
}

/// The masks' semantic layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Grammar only.
    Syntax,
    /// Signals, windows and numbers in their place.
    Domain,
    /// `domain` plus checker-safe guards.
    Safe,
    /// No operation on constants only, no leaf read twice, no decided
    /// condition, a read besides the outcome.
    Designer,
}

/// A palette constant: a finite f64 that is not a literal rounded to 0 (the
/// language refuses both, so the automaton could never emit them).
fn finite_constant(text: &str) -> Result<f64, String> {
    let x: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a number"))?;
    if !x.is_finite() {
        return Err(format!("`{text}` is not a finite number"));
    }
    if x == 0.0 && derl::syntax::significand_is_nonzero(text) {
        return Err(format!("`{text}` is too small for an f64 (it rounds to 0)"));
    }
    Ok(x)
}

/// Runs the subcommand; returns the exit code.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    if args.budget == 0 {
        eprintln!("error: --budget must be at least 1 (a formula has at least one token)");
        return Ok(2);
    }
    if let Err(e) = crate::common::check_stdlib_dirs(&args.stdlib) {
        eprintln!("error: {e}");
        return Ok(2);
    }
    let options = Options {
        domain: Some(args.domain.clone()),
        stdlib_dirs: args.stdlib.clone(),
        ..Default::default()
    };
    let probe = derl::compile(
        &SourceFile::new("<sample>", "0"),
        &Options {
            skip_check: true,
            ..options.clone()
        },
    );
    let Some(program) = probe.program else {
        for d in &probe.diagnostics {
            eprintln!("error: {}", d.message);
        }
        return Ok(2);
    };
    let mut config = VocabConfig::default();
    if let Some(c) = &args.constants {
        config.constants = c.clone();
    }
    let semantics = match args.semantics {
        Mode::Syntax => Semantics::Syntax,
        Mode::Domain => Semantics::Domain,
        Mode::Safe => Semantics::Safe,
        Mode::Designer => Semantics::Designer,
    };
    let grammar = match semantics {
        Semantics::Designer => Grammar::designer(),
        _ => Grammar::reward(),
    };
    let vocab = Vocab::for_program(&grammar, &program, &config);
    let automaton = Automaton::new(grammar, vocab, semantics);
    eprintln!(
        "# domain {}: {} tokens in the vocabulary, budget {}",
        args.domain,
        automaton.vocab().len(),
        args.budget
    );
    let compiler = Compiler::new(options);
    let mut rng = Rng::new(args.seed);
    let mut failed = 0;
    for _ in 0..args.n {
        let ids = automaton.sample(&mut rng, args.budget);
        let text = automaton.vocab().detokenize(&ids);
        if args.check {
            let c = compiler.compile(&SourceFile::new("<sample>", text.clone()));
            let verdict = if c.has_errors() {
                failed += 1;
                let codes: Vec<&str> = c
                    .diagnostics
                    .iter()
                    .filter(|d| d.is_error())
                    .map(|d| d.code)
                    .collect();
                format!("error {}", codes.join(","))
            } else {
                match c.range() {
                    Some((lo, hi)) => format!("ok {}", derl::check::fmt::range(lo, hi)),
                    None => "ok".to_string(),
                }
            };
            writeln!(out, "{text}\t# {} tokens, {verdict}", ids.len() - 1)?;
        } else {
            writeln!(out, "{text}")?;
        }
    }
    if args.check {
        eprintln!("# {} of {} pass the checker", args.n - failed, args.n);
    }
    Ok(0)
}
