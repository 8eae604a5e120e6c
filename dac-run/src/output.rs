//! Standard output that never panics: `println!` panics when stdout is
//! closed (`dac tasks | head -1`) or full (`dac tasks > /dev/full`). Every
//! line the runner prints goes through [`line()`] (the crate's `outln!`):
//! after the first failed write the rest are dropped, the command's work
//! goes on (a training run is not lost to its log), and [`finish`] turns
//! the failure into the command's error. A closed pipe is not one: the
//! reader has what it wanted, the command ends with its own status.

use std::fmt;
use std::io::{ErrorKind, Write};
use std::sync::Mutex;

/// How stdout stands: writable, closed by its reader, or failed.
#[derive(Clone, Debug, PartialEq, Eq)]
enum State {
    Open,
    Closed,
    Failed(String),
}

static STATE: Mutex<State> = Mutex::new(State::Open);

fn record(e: std::io::Error) {
    let mut s = STATE.lock().unwrap_or_else(|p| p.into_inner());
    if *s == State::Open {
        *s = if e.kind() == ErrorKind::BrokenPipe {
            State::Closed
        } else {
            State::Failed(e.to_string())
        };
    }
}

/// Writes `text` to stdout and flushes it, unless an earlier write failed.
pub fn text(text: &str) {
    if *STATE.lock().unwrap_or_else(|p| p.into_inner()) != State::Open {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        record(e);
    }
}

/// Writes one line to stdout (what `outln!` calls).
pub fn line(args: fmt::Arguments<'_>) {
    text(&format!("{args}\n"));
}

/// Flushes stdout; an error if a write to it failed (other than a closed
/// pipe), naming the cause.
pub fn finish() -> anyhow::Result<()> {
    if let Err(e) = std::io::stdout().lock().flush() {
        record(e);
    }
    match &*STATE.lock().unwrap_or_else(|p| p.into_inner()) {
        State::Failed(e) => anyhow::bail!("writing to standard output: {e}"),
        State::Open | State::Closed => Ok(()),
    }
}
