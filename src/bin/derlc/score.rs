//! `derlc score`: a compiled reward behind a pipe, for any language.
//!
//! Each input line is `{"primitives": {NAME: number, ...}, "signals": {NAME:
//! [number, ...], ...}}` (either part may be left out when the formula reads
//! none of it); each answer is one line `{"reward": x}`, written as soon as
//! the line is scored. A bad line answers `{"error": "...", "line": N}` in its
//! place (and on stderr), so answer N always belongs to input line N, and the
//! exit code is 1 at the end. Blank lines are skipped. Memory stays bounded:
//! one line is read, scored and answered at a time, and a line longer than
//! `--max-line-bytes` (16 MiB by default) is answered with an error without
//! being held in memory.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;

use derl::jit::Scorer;
use derl::{BatchView, Program};
use serde_json::{Map, Value};

use crate::common::{CompileFlags, Exit, Out};

/// The default longest input line, in bytes (newline not counted): 16 MiB,
/// some four million signal values. Parsing a line takes about 12 times its
/// size in memory, so this bounds `derlc score` at about 200 MB.
pub const MAX_LINE_BYTES: usize = 16 << 20;

/// Arguments of `derlc score`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// Trajectories as JSON lines (default: standard input).
    #[arg(long, value_name = "DATA.jsonl")]
    input: Option<PathBuf>,
    /// Longest input line, in bytes: a longer one is answered with an error
    /// (it is not read into memory).
    #[arg(long, value_name = "BYTES", default_value_t = MAX_LINE_BYTES)]
    max_line_bytes: usize,
    /// The reward file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
}

/// Scores every line; 1 on formula errors or any bad line, 2 on I/O errors.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    let program = match args.flags.reward(&args.file, "score") {
        Ok(p) => p,
        Err(code) => return Ok(code),
    };
    let scorer = match Scorer::compile(&program) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: JIT compile failed: {e}");
            return Ok(1);
        }
    };
    let (input, name): (Box<dyn Read>, String) = match &args.input {
        None => (Box::new(std::io::stdin().lock()), "<stdin>".into()),
        Some(p) => match std::fs::File::open(p) {
            Ok(f) => (Box::new(f), p.display().to_string()),
            Err(e) => {
                eprintln!("error: {}: {e}", p.display());
                return Ok(2);
            }
        },
    };
    let mut pipe = Pipe::new(&program, &scorer, args.max_line_bytes);
    match pipe.run(BufReader::new(input), &mut *out, &name) {
        Ok(0) => Ok(0),
        Ok(_) => Ok(1),
        // `Out::finish` says why stdout failed.
        Err(e) if out.has_failed() => Err(e),
        Err(e) => {
            eprintln!("error: {name}: {e}");
            Ok(2)
        }
    }
}

/// How much of a line [`read_bounded`] found.
enum Line {
    /// No more input.
    End,
    /// A line of at most the limit, in the buffer.
    Read,
    /// A line of this many bytes (newline not counted), longer than the
    /// limit; the buffer holds its start only.
    TooLong(usize),
}

/// Reads one line into `line` (cleared first), keeping at most `limit + 1`
/// bytes of it in memory: the rest of a longer line is read and dropped.
fn read_bounded(
    input: &mut impl BufRead,
    line: &mut Vec<u8>,
    limit: usize,
) -> std::io::Result<Line> {
    line.clear();
    let (mut total, mut newline) = (0, false);
    while !newline {
        let buf = match input.fill_buf() {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if buf.is_empty() {
            break;
        }
        let n = match buf.iter().position(|&b| b == b'\n') {
            Some(i) => {
                newline = true;
                i + 1
            }
            None => buf.len(),
        };
        let keep = n.min((limit + 1).saturating_sub(line.len()));
        line.extend_from_slice(&buf[..keep]);
        input.consume(n);
        total += n;
    }
    if total == 0 {
        return Ok(Line::End);
    }
    let content = total - usize::from(newline);
    Ok(if content > limit {
        Line::TooLong(content)
    } else {
        Line::Read
    })
}

/// The per-line state, reused so that scoring a line allocates nothing
/// beyond the parsed JSON.
struct Pipe<'a> {
    program: &'a Program,
    scorer: &'a Scorer,
    max_line: usize,
    reads: (Vec<bool>, Vec<bool>),
    prims: Vec<f64>,
    sigs: Vec<Vec<f64>>,
}

impl<'a> Pipe<'a> {
    fn new(program: &'a Program, scorer: &'a Scorer, max_line: usize) -> Pipe<'a> {
        Pipe {
            program,
            scorer,
            max_line,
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
            let scored = match read_bounded(&mut input, &mut line, self.max_line)? {
                Line::End => break,
                Line::TooLong(n) => Err(format!(
                    "the line is {n} bytes, over the limit of {} bytes: split the \
                     trajectory, or raise the limit with --max-line-bytes",
                    self.max_line
                )),
                Line::Read => {
                    if number == 1 && line.starts_with(b"\xEF\xBB\xBF") {
                        line.drain(..3); // a UTF-8 byte-order mark is not data
                    }
                    if line.iter().all(u8::is_ascii_whitespace) {
                        continue;
                    }
                    self.score(&line)
                }
            };
            match scored {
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
