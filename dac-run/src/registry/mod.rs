//! The registry: every algorithm and every environment a run can name.
//!
//! [`Registry::builtin`] holds dac-core's algorithms ([`crate::registry::algorithms`]),
//! the DMC tasks of dac-env and the pure-Rust `pendulum`. A program of its
//! own adds environments (and algorithms) and hands the registry to the
//! runner:
//!
//! ```no_run
//! # fn my_env(seed: u64) -> anyhow::Result<Box<dyn dac_core::Env + Send>> { unimplemented!() }
//! fn main() -> std::process::ExitCode {
//!     dac_run::Registry::builtin().env("my-task", my_env).main()
//! }
//! ```
//!
//! The registry is installed once per process ([`Registry::install`]);
//! everything that resolves a name (configs, sweeps, resume) reads the
//! installed one through [`current`], the built-in one if none was.

pub mod algorithm;
pub mod algorithms;
pub mod preset;

use std::sync::{Arc, OnceLock};

use anyhow::{Context, Result, anyhow, bail};
use dac_core::Env;

use crate::registry::algorithm::{Algo, Algorithm};
use crate::registry::algorithms::BUILTIN;
use crate::registry::preset::Preset;

/// Builds one instance of an environment from a seed.
pub type EnvFactory = Arc<dyn Fn(u64) -> Result<Box<dyn Env + Send>> + Send + Sync>;

/// A user's environment: a name and its factory.
#[derive(Clone)]
pub struct EnvEntry {
    /// The `task` name.
    pub name: String,
    /// Builds an instance from a seed.
    pub factory: EnvFactory,
}

/// Algorithms and environments by name.
#[derive(Clone)]
pub struct Registry {
    algorithms: Vec<Algo>,
    envs: Vec<EnvEntry>,
}

static INSTALLED: OnceLock<Registry> = OnceLock::new();

/// The installed registry ([`Registry::install`]), or the built-in one.
pub fn current() -> &'static Registry {
    INSTALLED.get_or_init(Registry::builtin)
}

impl Registry {
    /// dac-core's algorithms, the DMC tasks and `pendulum`.
    pub fn builtin() -> Self {
        Self {
            algorithms: BUILTIN.to_vec(),
            envs: Vec::new(),
        }
    }

    /// Adds an environment under `name` (refused at [`Self::install`] if it
    /// shadows a built-in task or another environment).
    pub fn env(
        mut self,
        name: &str,
        factory: impl Fn(u64) -> Result<Box<dyn Env + Send>> + Send + Sync + 'static,
    ) -> Self {
        self.envs.push(EnvEntry {
            name: name.to_string(),
            factory: Arc::new(factory),
        });
        self
    }

    /// Adds an algorithm (for example an [`crate::registry::algorithm::Entry`] of a
    /// config type of the user's own).
    pub fn algorithm(mut self, algorithm: &'static dyn Algorithm) -> Self {
        self.algorithms.push(Algo::new(algorithm));
        self
    }

    /// Makes this the registry of the process. Refuses duplicate names, and
    /// a second install of a different registry.
    pub fn install(self) -> Result<()> {
        self.check()?;
        let names = |r: &Registry| {
            (
                r.algorithms.iter().map(|a| a.name()).collect::<Vec<_>>(),
                r.envs.iter().map(|e| e.name.clone()).collect::<Vec<_>>(),
            )
        };
        let want = names(&self);
        let got = names(INSTALLED.get_or_init(|| self));
        if got != want {
            bail!("a different registry is already installed in this process");
        }
        Ok(())
    }

    fn check(&self) -> Result<()> {
        for (i, a) in self.algorithms.iter().enumerate() {
            if self.algorithms[..i].contains(a) {
                bail!("algorithm {:?} is registered twice", a.name());
            }
        }
        for (i, e) in self.envs.iter().enumerate() {
            if self.envs[..i].iter().any(|o| o.name == e.name) || is_builtin_task(&e.name) {
                bail!(
                    "environment {:?} is registered twice (or is a built-in task)",
                    e.name
                );
            }
            if e.name.contains('@') {
                bail!("environment {:?}: a name may not hold `@`", e.name);
            }
        }
        Ok(())
    }

    /// The algorithm called `name`.
    pub fn algorithm_named(&self, name: &str) -> Option<Algo> {
        self.algorithms.iter().copied().find(|a| a.name() == name)
    }

    /// The algorithms, in registration order.
    pub fn algorithms(&self) -> &[Algo] {
        &self.algorithms
    }

    /// The user's environments.
    pub fn envs(&self) -> &[EnvEntry] {
        &self.envs
    }

    /// The user's environment called `name`, if any.
    pub fn user_env(&self, name: &str) -> Option<&EnvEntry> {
        self.envs.iter().find(|e| e.name == name)
    }

    /// The preset called `name` with its algorithm, or an error listing the
    /// allowed names.
    pub fn preset(&self, name: &str) -> Result<(Algo, &'static Preset)> {
        self.presets().find(|(_, p)| p.name == name).ok_or_else(|| {
            let names: Vec<_> = self
                .presets()
                .map(|(_, p)| format!("{:?}", p.name))
                .collect();
            anyhow!(
                "invalid config: `preset` = {name:?}; allowed: {}",
                names.join(", ")
            )
        })
    }

    /// Every preset with its algorithm.
    pub fn presets(&self) -> impl Iterator<Item = (Algo, &'static Preset)> + '_ {
        self.algorithms
            .iter()
            .flat_map(|&a| a.presets().iter().map(move |p| (a, p)))
    }
}

impl Registry {
    /// `Ok` if `task` names a task of this registry: `pendulum`, a DMC
    /// task (with or without a reward variant) or a user's environment;
    /// otherwise what is allowed, for the error.
    pub fn check_task(&self, task: &str) -> Result<(), String> {
        if task == "pendulum" || self.user_env(task).is_some() {
            return Ok(());
        }
        match dac_env::task_info(task) {
            Ok(_) => Ok(()),
            // The variant's own message names the bad key or value.
            Err(e) if task.contains('@') => Err(e.to_string()),
            Err(_) => {
                let mut names = vec!["pendulum"];
                names.extend(self.envs.iter().map(|e| e.name.as_str()));
                names.extend(dac_env::task_names());
                names.extend(dac_env::ALIASES.iter().map(|a| a.0));
                Err(format!(
                    "{}, optionally with a variant TASK@key=value (keys {})",
                    names.join(", "),
                    dac_env::variants::VARIANT_KEYS.join(", ")
                ))
            }
        }
    }

    /// Whether `task` is a DMC task (then it runs at action repeat 2 by
    /// default and has a renderer, MuJoCo's); `pendulum` and the user's
    /// environments are not.
    pub fn is_dmc(&self, task: &str) -> bool {
        task != "pendulum" && self.user_env(task).is_none()
    }

    /// A fresh instance of `task` whose initial states are drawn from
    /// `seed`: a user's environment, `pendulum`, or a DMC task.
    pub fn make_env(&self, task: &str, seed: u64) -> Result<Box<dyn Env + Send>> {
        if let Some(e) = self.user_env(task) {
            return (e.factory)(seed).with_context(|| format!("building environment {task:?}"));
        }
        if task == "pendulum" {
            return Ok(Box::new(dac_core::envs::Pendulum::new()));
        }
        dac_env::make(task, seed).map_err(|e| match missing_common() {
            Some(why) => anyhow!("{why}"),
            None => anyhow!("{e}"),
        })
    }
}

impl Algo {
    /// The algorithm called `s` in the installed registry
    /// ([`crate::registry::current`]), or an error listing the names.
    pub fn parse(s: &str) -> Result<Self> {
        crate::registry::current()
            .algorithm_named(s)
            .ok_or_else(|| {
                anyhow!(
                    "invalid config: `algo` = {s:?}; allowed: {}",
                    Self::allowed()
                )
            })
    }

    /// Every algorithm of the installed registry, in its order.
    pub fn all() -> &'static [Algo] {
        crate::registry::current().algorithms()
    }

    /// The allowed names, quoted, for error messages.
    pub fn allowed() -> String {
        let names: Vec<_> = Self::all()
            .iter()
            .map(|a| format!("{:?}", a.name()))
            .collect();
        names.join(", ")
    }
}

impl<'de> serde::Deserialize<'de> for Algo {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        crate::registry::current()
            .algorithm_named(&s)
            .ok_or_else(|| {
                serde::de::Error::custom(format!(
                    "unknown variant `{s}`, expected one of {}",
                    Algo::all()
                        .iter()
                        .map(|a| format!("`{}`", a.name()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            })
    }
}

/// Why the DMC models cannot load when the suite folder exists but its
/// `common/` folder (included by every task's XML) does not: MuJoCo's own
/// error then names the task file, which is there.
pub fn missing_common() -> Option<String> {
    let suite = dac_env::assets::suite_dir();
    let common = suite.join("common");
    let complete = ["materials.xml", "skybox.xml", "visual.xml"]
        .iter()
        .all(|f| common.join(f).is_file());
    (suite.is_dir() && !complete).then(|| {
        format!(
            "the DMC model folder {} is missing or incomplete (it needs materials.xml, \
             skybox.xml and visual.xml, which every task's XML includes); fetch the model \
             files again with `{}` or set {} to a complete copy",
            common.display(),
            dac_env::assets::FETCH_COMMAND,
            dac_env::assets::MODELS_ENV
        )
    })
}

/// `pendulum` or a DMC task (with or without a variant).
fn is_builtin_task(name: &str) -> bool {
    name == "pendulum" || dac_env::task_info(name).is_ok()
}
