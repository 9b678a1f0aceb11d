//! `derlc score`: a compiled reward behind a pipe, for any language.
//!
//! Each input line is `{"primitives": {NAME: number, ...}, "signals": {NAME:
//! [number, ...], ...}}` (either part may be left out when the formula reads
//! none of it); each answer is one line `{"reward": x}`, written as soon as
//! the line is scored. A bad line answers `{"error": "...", "line": N}` in its
//! place (and on stderr), so answer N always belongs to input line N, and the
//! exit code is 1 at the end. Blank lines are skipped. Memory stays constant:
//! one line is read, scored and answered at a time.

use std::io::{BufRead as _, BufReader, Read, Write};
use std::path::PathBuf;

use derl::jit::Scorer;
use derl::{BatchView, Program};
use serde_json::{Map, Value};

use crate::common::CompileFlags;

/// Arguments of `derlc score`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// Trajectories as JSON lines (default: standard input).
    #[arg(long, value_name = "DATA.jsonl")]
    input: Option<PathBuf>,
    /// The reward file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
}

/// Scores every line; 1 on formula errors or any bad line, 2 on I/O errors.
pub fn run(args: &Args) -> i32 {
    let program = match args.flags.reward(&args.file, "score") {
        Ok(p) => p,
        Err(code) => return code,
    };
    let scorer = match Scorer::compile(&program) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: JIT compile failed: {e}");
            return 1;
        }
    };
    let (input, name): (Box<dyn Read>, String) = match &args.input {
        None => (Box::new(std::io::stdin().lock()), "<stdin>".into()),
        Some(p) => match std::fs::File::open(p) {
            Ok(f) => (Box::new(f), p.display().to_string()),
            Err(e) => {
                eprintln!("error: {}: {e}", p.display());
                return 2;
            }
        },
    };
    let stdout = std::io::stdout().lock();
    match Pipe::new(&program, &scorer).run(BufReader::new(input), stdout, &name) {
        Ok(0) => 0,
        Ok(_) => 1,
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => 0,
        Err(e) => {
            eprintln!("error: {name}: {e}");
            2
        }
    }
}

/// The per-line state, reused so that scoring a line allocates nothing
/// beyond the parsed JSON.
struct Pipe<'a> {
    program: &'a Program,
    scorer: &'a Scorer,
    reads: (Vec<bool>, Vec<bool>),
    prims: Vec<f64>,
    sigs: Vec<Vec<f64>>,
}

impl<'a> Pipe<'a> {
    fn new(program: &'a Program, scorer: &'a Scorer) -> Pipe<'a> {
        Pipe {
            program,
            scorer,
            reads: program.columns_read(),
            prims: vec![0.0; program.primitives().len()],
            sigs: vec![Vec::new(); program.signals().len()],
        }
    }

    /// Answers every line; the number of bad lines.
    fn run(
        &mut self,
        mut input: BufReader<impl Read>,
        out: impl Write,
        name: &str,
    ) -> std::io::Result<usize> {
        let mut out = std::io::BufWriter::new(out);
        let mut line = Vec::new();
        let mut bad = 0;
        for number in 1.. {
            // Flush before a read that may block, so a peer that writes one
            // line and waits for its answer gets it; a full input buffer is
            // answered in bulk.
            if !input.buffer().contains(&b'\n') {
                out.flush()?;
            }
            line.clear();
            if input.read_until(b'\n', &mut line)? == 0 {
                break;
            }
            if number == 1 && line.starts_with(b"\xEF\xBB\xBF") {
                line.drain(..3); // a UTF-8 byte-order mark is not data
            }
            if line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            match self.score(&line) {
                Ok(r) => {
                    out.write_all(b"{\"reward\":")?;
                    out.write_all(
                        serde_json::to_string(&r)
                            .unwrap_or("null".into())
                            .as_bytes(),
                    )?;
                    out.write_all(b"}\n")?;
                }
                Err(e) => {
                    bad += 1;
                    eprintln!("error: {name}:{number}: {e}");
                    let answer = serde_json::json!({ "error": e, "line": number });
                    writeln!(out, "{answer}")?;
                }
            }
        }
        out.flush()?;
        Ok(bad)
    }

    fn score(&mut self, line: &[u8]) -> Result<f64, String> {
        let obj = crate::eval::parse_object(line)?;
        let mut fields = Map::new();
        for (key, value) in obj {
            let signals = match key.as_str() {
                "primitives" => false,
                "signals" => true,
                _ => {
                    return Err(format!(
                        "field `{key}`: expected only `primitives` and `signals`"
                    ));
                }
            };
            let Value::Object(values) = value else {
                return Err(format!(
                    "field `{key}`: expected an object from name to value"
                ));
            };
            for (name, v) in values {
                let is_signal = self.program.signal_index(&name).is_some();
                if self.program.primitive_index(&name).is_some() && signals {
                    return Err(format!(
                        "signals: `{name}` is a primitive; put it under `primitives`"
                    ));
                }
                if is_signal && !signals {
                    return Err(format!(
                        "primitives: `{name}` is a signal; put it under `signals`"
                    ));
                }
                fields.insert(name, v);
            }
        }
        crate::eval::read_line(
            self.program,
            &self.reads,
            &fields,
            &mut self.prims,
            &mut self.sigs,
        )?;
        let steps = self.sigs.first().map_or(0, Vec::len) as u32;
        let offsets = [0, steps];
        let view = BatchView::new(
            1,
            self.prims.iter().map(std::slice::from_ref).collect(),
            &offsets,
            self.sigs.iter().map(Vec::as_slice).collect(),
        )
        .map_err(|e| e.to_string())?;
        let mut out = [0.0];
        self.scorer
            .score(&view, &mut out)
            .map_err(|e| e.to_string())?;
        Ok(out[0])
    }
}
