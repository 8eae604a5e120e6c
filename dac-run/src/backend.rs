//! The tensor backends a run can choose: every backend is named here and
//! nowhere else in the run machinery (docs/architecture.md, "How to add a
//! backend").

use clap::ValueEnum;
use dac_core::Backend;
use serde::{Deserialize, Serialize};

/// Declares every backend, one line each: its [`BackendKind`] variant and
/// name, its [`AnyBackend`] variant and type, and how it is built from the
/// run's thread count.
macro_rules! backends {
    ($(
        $(#[$doc:meta])*
        $kind:ident = $name:literal : $ty:ty => $build:expr
    ),* $(,)?) => {
        /// The tensor backend of a run.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ValueEnum)]
        pub enum BackendKind {
            $(
                $(#[$doc])*
                #[serde(rename = $name)]
                #[value(name = $name)]
                $kind,
            )*
        }

        /// A backend of any kind, built and configured: what a
        /// [`crate::registry::algorithm::Recipe`] builds its agent on.
        pub enum AnyBackend {
            $(
                $(#[$doc])*
                $kind($ty),
            )*
        }

        impl AnyBackend {
            /// `work` on the backend this holds.
            pub fn run<W: OnBackend>(self, work: W) -> W::Output {
                match self {
                    $(AnyBackend::$kind(b) => work.run(b),)*
                }
            }
        }

        impl BackendKind {
            /// The backend of this kind for a run of `threads` threads (faer
            /// uses them; candle chooses its own CPU threads). An error if
            /// the system refuses a worker thread.
            pub fn build(self, threads: usize) -> anyhow::Result<AnyBackend> {
                match self {
                    $(BackendKind::$kind => {
                        let build: fn(usize) -> anyhow::Result<$ty> = $build;
                        build(threads).map(AnyBackend::$kind)
                    })*
                }
            }

            /// Its name in configs and on the command line.
            pub fn name(self) -> &'static str {
                match self {
                    $(BackendKind::$kind => $name,)*
                }
            }
        }
    };
}

backends! {
    /// `dac_nn::Faer<f32>`: hand-derived gradients on the CPU, on the run's threads.
    Faer = "faer": dac_nn::Faer<f32> => |threads| {
        dac_nn::Faer::try_new(threads).map_err(|e| {
            anyhow::anyhow!(
                "{e}; allowed: fewer threads (the system refused {threads}; see ulimit -u)"
            )
        })
    },
    /// `dac_nn::Candle<f32>`: candle's autograd on the CPU.
    Candle = "candle": dac_nn::Candle<f32> => |_threads| Ok(dac_nn::Candle::cpu()),
}

/// Work generic over the backend type, run on whichever backend an
/// [`AnyBackend`] holds ([`AnyBackend::run`]): how generic code (an
/// algorithm's `build`) reaches every backend without naming them.
pub trait OnBackend {
    /// What the work returns.
    type Output;
    /// The work on `backend`.
    fn run<B: Backend + 'static>(self, backend: B) -> Self::Output;
}

impl BackendKind {
    /// The backend called `name`, or an error naming the allowed ones.
    pub fn parse(name: &str) -> Result<Self, String> {
        Self::value_variants()
            .iter()
            .copied()
            .find(|k| k.name() == name)
            .ok_or_else(|| {
                let allowed: Vec<&str> = Self::value_variants().iter().map(|k| k.name()).collect();
                format!("backend: {name:?}; allowed: {}", allowed.join(", "))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_backend_parses_by_its_name_and_serde_agrees() {
        for &k in BackendKind::value_variants() {
            assert_eq!(BackendKind::parse(k.name()), Ok(k));
            let v = toml::Value::try_from(k).unwrap();
            assert_eq!(v.as_str(), Some(k.name()));
            assert_eq!(k.to_possible_value().unwrap().get_name(), k.name());
        }
        let e = BackendKind::parse("cuda").unwrap_err();
        assert!(e.contains("\"cuda\"") && e.contains("faer, candle"), "{e}");
    }
}
