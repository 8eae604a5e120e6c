//! The backend's thread count of a run: a count or `auto`, and how `auto`
//! shares the cores among the runs a process trains at once.

use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

/// The backend's threads: a count, or `auto`, the cores this process may
/// run on ([`available_cores`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Threads {
    /// As many as [`available_cores`].
    Auto,
    /// Exactly this many (>= 1).
    Count(usize),
}

impl Threads {
    /// The thread count to build the backend with: `auto` is this process's
    /// cores divided among the runs it trains at once ([`share_cores`]); a
    /// count above [`available_cores`] is capped to it, with a one-line
    /// warning on stderr (once per process): more threads than cores only
    /// spin against each other, and thousands exhaust the system's threads.
    pub fn resolve(self) -> usize {
        match self {
            Threads::Auto => (available_cores() / CONCURRENT_RUNS.load(Ordering::Relaxed)).max(1),
            Threads::Count(n) => {
                let cores = available_cores();
                if n > cores {
                    static WARNED: std::sync::Once = std::sync::Once::new();
                    WARNED.call_once(|| {
                        eprintln!(
                            "warning: threads = {n} is more than the {cores} cores this process \
                             may use; using {cores}"
                        )
                    });
                    cores
                } else {
                    n
                }
            }
        }
    }
}

/// Runs this process trains at once (`dac sweep --workers`), which divide
/// the cores that `threads = "auto"` gives each run.
static CONCURRENT_RUNS: AtomicUsize = AtomicUsize::new(1);

/// Declares that `runs` runs train at once in this process from now on, so
/// that `auto` threads give each `cores / runs` (at least 1) and `runs`
/// runs on a `runs`-core node never oversubscribe it.
pub fn share_cores(runs: usize) {
    CONCURRENT_RUNS.store(runs.max(1), Ordering::Relaxed);
}

impl std::str::FromStr for Threads {
    type Err = String;

    /// `auto` or a count (a count of 0 is refused by [`crate::RunConfig::check`],
    /// naming the field).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => Ok(Threads::Auto),
            _ => s
                .parse()
                .map(Threads::Count)
                .map_err(|_| format!("threads: got {s:?}, expected {THREADS_ALLOWED}")),
        }
    }
}

/// The values `threads` takes, as errors name them.
pub(crate) const THREADS_ALLOWED: &str = "an integer >= 1 or \"auto\"";

/// The cores this process may run on: its CPU affinity mask and, on Linux,
/// its cgroup's CPU quota (what `std::thread::available_parallelism`
/// reads); 1 if neither can be read.
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

impl Serialize for Threads {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Threads::Auto => s.serialize_str("auto"),
            Threads::Count(n) => s.serialize_u64(*n as u64),
        }
    }
}

impl<'de> Deserialize<'de> for Threads {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Count(u64),
            Name(String),
        }
        match Raw::deserialize(d)
            .map_err(|_| serde::de::Error::custom(format!("threads: expected {THREADS_ALLOWED}")))?
        {
            Raw::Count(n) => Ok(Threads::Count(n as usize)),
            Raw::Name(s) => s.parse().map_err(serde::de::Error::custom),
        }
    }
}
