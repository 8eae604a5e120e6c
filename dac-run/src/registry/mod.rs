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
//!
//! A host that learns its environments late (the Python package, whose
//! user hands `dac_rs.train` a Gymnasium environment) provides one for as
//! long as a [`Provided`] guard lives ([`provide_env`]); the registry then
//! resolves the name like a registered one.

pub mod algorithm;
pub mod algorithms;
pub mod preset;

use std::sync::{Arc, OnceLock, RwLock};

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

/// Environments provided at run time ([`provide_env`]), each with the id of
/// the guard that removes it.
static PROVIDED: RwLock<Vec<(u64, EnvEntry)>> = RwLock::new(Vec::new());

/// Removes its environment from the registry when dropped ([`provide_env`]).
#[must_use = "the environment is provided only while the guard lives"]
pub struct Provided {
    id: u64,
}

impl Drop for Provided {
    fn drop(&mut self) {
        let mut provided = PROVIDED.write().unwrap_or_else(|e| e.into_inner());
        provided.retain(|(id, _)| *id != self.id);
    }
}

/// Makes `name` resolve to `factory` in [`current`] until the returned
/// guard drops, so that configs, runs, resumes and sweeps can name it.
/// Refuses a name that is a built-in task, an installed environment or one
/// already provided (two live providers of one name could not both be
/// right), and a name holding `@`.
pub fn provide_env(
    name: &str,
    factory: impl Fn(u64) -> Result<Box<dyn Env + Send>> + Send + Sync + 'static,
) -> Result<Provided> {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    if name.is_empty() || name.contains('@') {
        bail!("environment name {name:?}: allowed: a non-empty name without `@`");
    }
    if is_builtin_task(name) || current().envs.iter().any(|e| e.name == name) {
        bail!(
            "environment name {name:?} is a built-in task or a registered environment; \
             allowed: a name of its own"
        );
    }
    let mut provided = PROVIDED.write().unwrap_or_else(|e| e.into_inner());
    if provided.iter().any(|(_, e)| e.name == name) {
        bail!(
            "environment {name:?} is already provided by a run in progress in this process; \
             allowed: another name, or after that run ends"
        );
    }
    let id = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    provided.push((
        id,
        EnvEntry {
            name: name.to_string(),
            factory: Arc::new(factory),
        },
    ));
    Ok(Provided { id })
}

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

    /// The user's environment called `name`, if any: a registered one, or
    /// one provided while its guard lives ([`provide_env`]).
    pub fn user_env(&self, name: &str) -> Option<EnvEntry> {
        if let Some(e) = self.envs.iter().find(|e| e.name == name) {
            return Some(e.clone());
        }
        let provided = PROVIDED.read().unwrap_or_else(|e| e.into_inner());
        provided
            .iter()
            .find(|(_, e)| e.name == name)
            .map(|(_, e)| e.clone())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn pendulum(_seed: u64) -> Result<Box<dyn Env + Send>> {
        Ok(Box::new(dac_core::envs::Pendulum::new()))
    }

    #[test]
    fn a_provided_env_resolves_while_its_guard_lives() {
        let name = "provided-for-a-test";
        assert!(current().check_task(name).is_err());
        let guard = provide_env(name, pendulum).expect("provided");
        assert!(current().check_task(name).is_ok());
        assert!(!current().is_dmc(name));
        let env = current().make_env(name, 3).expect("built");
        assert_eq!(env.observation_spec().dim, 3);
        let again = provide_env(name, pendulum).err().expect("refused");
        assert!(format!("{again}").contains("already provided"), "{again}");
        drop(guard);
        assert!(current().check_task(name).is_err());
        assert!(current().user_env(name).is_none());
        // Free again once the guard is gone.
        drop(provide_env(name, pendulum).expect("provided again"));
    }

    #[test]
    fn a_provided_env_may_not_shadow_a_task() {
        for name in [
            "pendulum",
            "cheetah-run",
            "cheetah-run@reward_scale=10",
            "",
            "a@b",
        ] {
            let e = provide_env(name, pendulum).err().expect("refused");
            assert!(format!("{e}").contains("allowed"), "{name}: {e}");
        }
    }
}
