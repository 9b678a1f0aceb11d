//! Writing to stdout: a closed pipe ends the output quietly (`derl report
//! … | head -1` exits 0), any other failure (a full disk) is an error that
//! names `<stdout>` and exits 2, as in `derlc`, and nothing panics.

use std::fmt;
use std::io::Write;
use std::process::ExitCode;

/// Writing to stdout failed.
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl fmt::Display for StdoutError {
    /// `<stdout>: No space left on device`, as `derlc` says it (the OS
    /// error number left out).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let text = self.0.to_string();
        let reason = match self.0.raw_os_error() {
            Some(code) => text
                .strip_suffix(&format!(" (os error {code})"))
                .unwrap_or(&text),
            None => &text,
        };
        write!(f, "<stdout>: {reason}")
    }
}

impl std::error::Error for StdoutError {}

impl StdoutError {
    /// The reader closed the pipe: not an error, the output just ends.
    pub fn is_closed_pipe(&self) -> bool {
        self.0.kind() == std::io::ErrorKind::BrokenPipe
    }
}

/// Writes `args` and a newline to stdout.
pub fn line(args: fmt::Arguments<'_>) -> Result<(), StdoutError> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .map_err(StdoutError)
}

/// Flushes stdout (what is buffered must reach its file before exit 0).
pub fn flush() -> Result<(), StdoutError> {
    std::io::stdout().lock().flush().map_err(StdoutError)
}

/// The exit of a command that failed with `e`: a closed pipe exits 0
/// quietly; another stdout failure prints `error: <stdout>: …` and exits 2;
/// anything else prints the error chain and exits 1.
pub fn exit_with(e: &anyhow::Error) -> ExitCode {
    match e.downcast_ref::<StdoutError>() {
        Some(s) if s.is_closed_pipe() => ExitCode::SUCCESS,
        Some(s) => {
            eprintln!("error: {s}");
            ExitCode::from(2)
        }
        None => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `println!` through [`line`], returning its error with `?`.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::output::line(format_args!($($arg)*))?
    };
}
