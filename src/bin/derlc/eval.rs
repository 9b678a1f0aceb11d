//! `derlc eval`: a reward over trajectories given as JSON lines.
//!
//! Each input line is an object: primitive names map to numbers, signal names
//! to arrays of numbers (one per step, the same length for every signal).
//! Names the formula does not read may be left out. Every line is validated
//! before anything is printed, so output line N always belongs to input line N.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use derl::check::fmt::num;
use derl::{BatchBuf, Program, ReadError, SourceFile};
use serde_json::{Map, Value};

use crate::common::{CompileFlags, Exit, Out};

/// Which engine scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// The Cranelift JIT.
    Jit,
    /// The reference interpreter.
    Interp,
}

/// Arguments of `derlc eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    flags: CompileFlags,
    /// Engine that scores the trajectories.
    #[arg(long, value_enum, default_value_t = Engine::Jit)]
    engine: Engine,
    /// Trajectories, one JSON object per line.
    #[arg(long, value_name = "DATA.jsonl")]
    input: PathBuf,
    /// The reward file.
    #[arg(value_name = "FILE")]
    file: PathBuf,
}

/// Evaluates; 1 on formula errors or bad data, 2 on I/O errors.
pub fn run(args: &Args, out: &mut Out) -> Exit {
    let program = match args.flags.reward(&args.file, "evaluate") {
        Ok(p) => p,
        Err(code) => return Ok(code),
    };
    // Read as source files are: a UTF-8 byte-order mark at the start is not
    // part of line 1, and bytes that are not UTF-8 are bad data (exit 1).
    let text = match SourceFile::read(&args.input) {
        Ok(file) => file.text,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(match e {
                ReadError::Io { .. } => 2,
                ReadError::NotUtf8(_) => 1,
            });
        }
    };
    let batch = match read_batch(&program, &args.input, &text) {
        Ok(b) => b,
        Err(errors) => {
            for e in errors.iter().take(20) {
                eprintln!("error: {e}");
            }
            if errors.len() > 20 {
                eprintln!("error: ... and {} more bad lines", errors.len() - 20);
            }
            return Ok(1);
        }
    };
    let mut rewards = vec![0.0; batch.len()];
    let view = match batch.view() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(1);
        }
    };
    let scored = match args.engine {
        Engine::Interp => {
            derl::interp::score(&program, &view, &mut rewards).map_err(|e| e.to_string())
        }
        Engine::Jit => score_jit(&program, &view, &mut rewards),
    };
    if let Err(e) = scored {
        eprintln!("error: {}: {e}", args.input.display());
        return Ok(1);
    }
    let mut stdout = String::with_capacity(rewards.len() * 24);
    for r in rewards {
        stdout.push_str("{\"reward\":");
        stdout.push_str(&serde_json::to_string(&r).unwrap_or_else(|_| "null".into()));
        stdout.push_str("}\n");
    }
    out.write_all(stdout.as_bytes())?;
    Ok(0)
}

fn score_jit(program: &Program, view: &derl::BatchView<'_>, out: &mut [f64]) -> Result<(), String> {
    let scorer =
        derl::jit::Scorer::compile(program).map_err(|e| format!("JIT compile failed: {e}"))?;
    scorer.score(view, out).map_err(|e| e.to_string())
}

/// Parses and validates every line; all errors, each naming line and field.
fn read_batch(program: &Program, path: &Path, text: &str) -> Result<BatchBuf, Vec<String>> {
    let mut batch = BatchBuf::with_columns(program.primitives().len(), program.signals().len());
    let mut errors = Vec::new();
    let used_prims = program.columns_read();
    let mut prims = vec![0.0; program.primitives().len()];
    let mut sigs: Vec<Vec<f64>> = vec![Vec::new(); program.signals().len()];
    for (i, line) in text.lines().enumerate() {
        let at = format!("{}:{}", path.display(), i + 1);
        if line.trim().is_empty() {
            continue;
        }
        let obj = match parse_object(line.as_bytes()) {
            Ok(o) => o,
            Err(e) => {
                errors.push(format!("{at}: {e}"));
                continue;
            }
        };
        match read_line(program, &used_prims, &obj, &mut prims, &mut sigs) {
            Ok(()) => {
                let refs: Vec<&[f64]> = sigs.iter().map(Vec::as_slice).collect();
                batch.push(&prims, &refs);
            }
            Err(e) => errors.push(format!("{at}: {e}")),
        }
    }
    if errors.is_empty() {
        Ok(batch)
    } else {
        Err(errors)
    }
}

/// Parses one input line as a JSON object, refusing a key that appears twice
/// in any object of it (serde_json would silently keep the last value).
pub(crate) fn parse_object(line: &[u8]) -> Result<Map<String, Value>, String> {
    match serde_json::from_slice::<Unique>(line) {
        Ok(Unique(Value::Object(o))) => Ok(o),
        Ok(Unique(v)) => Err(format!("not a JSON object: found {}", kind(&v))),
        // The duplicate-key error is the only data error the visitor raises.
        Err(e) if e.is_data() => Err(e.to_string()),
        Err(e) => Err(format!("not a JSON object: {e}")),
    }
}

/// A JSON value whose objects have distinct keys.
struct Unique(Value);

impl<'de> serde::Deserialize<'de> for Unique {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(UniqueVisitor).map(Unique)
    }
}

struct UniqueVisitor;

impl<'de> serde::de::Visitor<'de> for UniqueVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, b: bool) -> Result<Value, E> {
        Ok(Value::Bool(b))
    }

    fn visit_i64<E>(self, x: i64) -> Result<Value, E> {
        Ok(Value::from(x))
    }

    fn visit_u64<E>(self, x: u64) -> Result<Value, E> {
        Ok(Value::from(x))
    }

    fn visit_f64<E>(self, x: f64) -> Result<Value, E> {
        Ok(serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number))
    }

    fn visit_str<E>(self, s: &str) -> Result<Value, E> {
        Ok(Value::String(s.to_string()))
    }

    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut v = Vec::new();
        while let Some(Unique(x)) = seq.next_element()? {
            v.push(x);
        }
        Ok(Value::Array(v))
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut o = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if o.contains_key(&key) {
                return Err(serde::de::Error::custom(format!(
                    "field `{key}` appears twice (which value is meant?)"
                )));
            }
            let Unique(v) = map.next_value()?;
            o.insert(key, v);
        }
        Ok(Value::Object(o))
    }
}

/// Reads one input line (an object of primitive numbers and signal arrays)
/// into `prims` and `sigs`; the error names the field. `derlc score` reads
/// its lines with it too.
pub(crate) fn read_line(
    program: &Program,
    (used_p, used_s): &(Vec<bool>, Vec<bool>),
    obj: &Map<String, Value>,
    prims: &mut [f64],
    sigs: &mut [Vec<f64>],
) -> Result<(), String> {
    for key in obj.keys() {
        if program.primitive_index(key).is_none() && program.signal_index(key).is_none() {
            let names: Vec<&str> = program
                .primitives()
                .iter()
                .map(|p| p.name.as_str())
                .chain(program.signals().iter().map(|s| s.name.as_str()))
                .collect();
            let hint = derl::resolve::did_you_mean(key, &names)
                .map(|n| format!(" (did you mean `{n}`?)"))
                .unwrap_or_default();
            return Err(format!(
                "field `{key}`: not a primitive or signal of this domain{hint}"
            ));
        }
    }
    for (i, p) in program.primitives().iter().enumerate() {
        prims[i] = match obj.get(&p.name) {
            None if used_p[i] => {
                return Err(format!(
                    "field `{}`: missing (the reward reads this primitive)",
                    p.name
                ));
            }
            None => p.range.lo,
            Some(v) => {
                let x = v.as_f64().ok_or_else(|| {
                    format!("field `{}`: expected a number, found {}", p.name, kind(v))
                })?;
                in_range(&p.name, x, p.range, None)?;
                x
            }
        };
    }
    let mut steps: Option<(usize, &str)> = None;
    for (i, s) in program.signals().iter().enumerate() {
        sigs[i].clear();
        match obj.get(&s.name) {
            None if used_s[i] => {
                return Err(format!(
                    "field `{}`: missing (the reward reads this signal)",
                    s.name
                ));
            }
            None => {}
            Some(Value::Array(xs)) => {
                if let Some((n, other)) = steps
                    && n != xs.len()
                {
                    return Err(format!(
                        "field `{}`: has {} steps but `{other}` has {n}; every signal needs one value per step",
                        s.name,
                        xs.len()
                    ));
                }
                steps = Some((xs.len(), &s.name));
                for (t, v) in xs.iter().enumerate() {
                    let x = v.as_f64().ok_or_else(|| {
                        format!(
                            "field `{}`: step {t}: expected a number, found {}",
                            s.name,
                            kind(v)
                        )
                    })?;
                    in_range(&s.name, x, s.range, Some(t))?;
                    sigs[i].push(x);
                }
            }
            Some(v) => {
                return Err(format!(
                    "field `{}`: expected an array of numbers (one per step), found {}",
                    s.name,
                    kind(v)
                ));
            }
        }
    }
    let n = steps.map_or(0, |(n, _)| n);
    if let Some(h) = program.horizon()
        && n > h as usize
    {
        return Err(format!(
            "trajectory has {n} steps; the domain's horizon is {h}"
        ));
    }
    // Signals the reward does not read get their lower bound at every step.
    for (i, s) in program.signals().iter().enumerate() {
        if !obj.contains_key(&s.name) {
            sigs[i].resize(n, s.range.lo);
        }
    }
    Ok(())
}

fn in_range(
    name: &str,
    x: f64,
    r: derl::program::ValueRange,
    step: Option<usize>,
) -> Result<(), String> {
    if r.contains(x) {
        return Ok(());
    }
    let at = step.map(|t| format!(" step {t}:")).unwrap_or_default();
    // Short forms (`1e308`, not 309 digits); the declared bounds as written.
    Err(format!(
        "field `{name}`:{at} {} is outside the declared range [{}, {}]",
        num(x),
        num(r.lo),
        num(r.hi)
    ))
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}
