//! What the run machinery needs of an algorithm: [`Algorithm`], the
//! object-safe face of one registry entry, and [`Entry`], the entry of any
//! [`AlgoConfig`] type. The algorithms themselves are in
//! [`crate::registry::algorithms`], one file each.

use dac_core::config::{Checked, CommonConfig};
use dac_core::nets::Footprint;
use dac_core::{Agent, AlgoConfig, Backend, ConfigError};
use serde::de::{DeserializeSeed, IgnoredAny, MapAccess, Visitor};
use toml::{Table, Value};

use crate::backend::{AnyBackend, OnBackend};
use crate::registry::preset::Preset;

/// One algorithm of the registry: its name (also the name of its config
/// table), its defaults, its presets and how to build its agent.
pub trait Algorithm: Send + Sync + 'static {
    /// `dac`, `sac`, ...: the `algo` value and the name of the config table.
    fn name(&self) -> &'static str;
    /// One line for `--help` and the docs: the paper and what it is.
    fn about(&self) -> &'static str;
    /// Its named presets (`--preset`).
    fn presets(&self) -> &'static [Preset];
    /// The action repeat it runs DMC tasks at, if not the default 2.
    fn action_repeat(&self) -> Option<usize> {
        None
    }
    /// Its defaults as a config table.
    fn defaults(&self) -> Table;
    /// Its table in normal form: parsed into its config type (every key
    /// present, defaults filled in) and written back.
    fn normalize(&self, table: &Table) -> Result<Table, String>;
    /// The shared hyperparameters of its table (defaults where it does not
    /// parse: the table is checked elsewhere).
    fn common(&self, table: &Table) -> CommonConfig;
    /// Parses its resolved table (every key present) into a checked recipe;
    /// the error names the field (without the table's prefix).
    fn recipe(&self, table: &Table) -> Result<Box<dyn Recipe>, ConfigError>;
    /// Type-checks a user's config file for a run of this algorithm: its
    /// own table against its config type, the run keys against theirs,
    /// unknown keys refused; errors carry the file's line. Tables of the
    /// algorithms in `others` are skipped (the resolver refuses them with
    /// its own message).
    fn check_file(&self, text: &str, others: &[&'static str]) -> Result<(), toml::de::Error>;
}

/// A checked config of one algorithm, ready to build agents.
pub trait Recipe {
    /// The hyperparameters every agent shares.
    fn common(&self) -> &CommonConfig;
    /// The networks the agent trains, for the memory check
    /// ([`AlgoConfig::footprint`]).
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint;
    /// The agent on `backend`, initial parameters drawn from `seed`.
    fn build(
        &self,
        backend: AnyBackend,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Box<dyn Agent>;
}

/// The registry entry of an algorithm whose hyperparameters are `C`.
pub struct Entry<C: AlgoConfig> {
    /// The `algo` name and config table name.
    pub name: &'static str,
    /// One line: the paper and what it is.
    pub about: &'static str,
    /// Its defaults (ND-TOP: `Td3Config::nd_top`, TD3's type).
    pub defaults: fn() -> C,
    /// Its presets.
    pub presets: &'static [Preset],
    /// Its DMC action repeat, if not 2.
    pub action_repeat: Option<usize>,
}

impl<C: AlgoConfig> Algorithm for Entry<C> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn about(&self) -> &'static str {
        self.about
    }
    fn presets(&self) -> &'static [Preset] {
        self.presets
    }
    fn action_repeat(&self) -> Option<usize> {
        self.action_repeat
    }
    fn defaults(&self) -> Table {
        Table::try_from((self.defaults)()).expect("an algorithm's defaults serialise to TOML")
    }
    fn normalize(&self, table: &Table) -> Result<Table, String> {
        let config = parse::<C>(table)?;
        Table::try_from(config).map_err(|e| e.to_string())
    }
    fn common(&self, table: &Table) -> CommonConfig {
        parse::<C>(table)
            .unwrap_or_else(|_| (self.defaults)())
            .common()
            .clone()
    }
    fn recipe(&self, table: &Table) -> Result<Box<dyn Recipe>, ConfigError> {
        let config = parse::<C>(table).map_err(|allowed| ConfigError {
            field: String::new(),
            value: String::new(),
            allowed,
        })?;
        Ok(Box::new(config.check()?))
    }
    fn check_file(&self, text: &str, others: &[&'static str]) -> Result<(), toml::de::Error> {
        let file = FileCheck::<C> {
            name: self.name,
            others,
            config: std::marker::PhantomData,
        };
        file.deserialize(toml::de::Deserializer::parse(text)?)
    }
}

/// `table` as a `C`, or serde's message.
fn parse<C: AlgoConfig>(table: &Table) -> Result<C, String> {
    Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())
}

impl<C: AlgoConfig> Recipe for Checked<C> {
    fn common(&self) -> &CommonConfig {
        (**self).common()
    }
    fn footprint(&self, obs_dim: usize, action_dim: usize) -> Footprint {
        (**self).footprint(obs_dim, action_dim)
    }
    fn build(
        &self,
        backend: AnyBackend,
        obs_dim: usize,
        action_dim: usize,
        seed: u64,
    ) -> Box<dyn Agent> {
        backend.run(BuildAgent {
            config: self.clone(),
            obs_dim,
            action_dim,
            seed,
        })
    }
}

/// [`Recipe::build`]'s work, on whichever backend the run chose.
struct BuildAgent<C: AlgoConfig> {
    config: Checked<C>,
    obs_dim: usize,
    action_dim: usize,
    seed: u64,
}

impl<C: AlgoConfig> OnBackend for BuildAgent<C> {
    type Output = Box<dyn Agent>;
    fn run<B: Backend + 'static>(self, backend: B) -> Box<dyn Agent> {
        let agent = C::build(
            backend,
            self.config,
            self.obs_dim,
            self.action_dim,
            self.seed,
        );
        Box::new(agent)
    }
}

/// The keys of a run config outside the algorithm's table; a config file
/// may hold any of them.
pub const RUN_KEYS: [&str; 12] = [
    "task",
    "algo",
    "preset",
    "backend",
    "threads",
    "action_repeat",
    "metrics_every",
    "checkpoint_every",
    "keep_checkpoint",
    "video_every",
    "tensorboard",
    "trainer",
];

/// A config file's check for algorithm `C` (see [`Algorithm::check_file`]).
struct FileCheck<'a, C> {
    name: &'static str,
    others: &'a [&'static str],
    config: std::marker::PhantomData<C>,
}

impl<'de, C: AlgoConfig> DeserializeSeed<'de> for FileCheck<'_, C> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de, C: AlgoConfig> Visitor<'de> for FileCheck<'_, C> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a run config table")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        use crate::backend::BackendKind;
        use crate::threads::Threads;
        use dac_core::TrainerConfig;
        while let Some(key) = map.next_key::<String>()? {
            match key.as_str() {
                "task" | "algo" | "preset" => map.next_value::<String>().map(drop)?,
                "backend" => map.next_value::<BackendKind>().map(drop)?,
                "threads" => map.next_value::<Threads>().map(drop)?,
                "action_repeat" => map.next_value::<usize>().map(drop)?,
                "metrics_every" | "checkpoint_every" | "video_every" => {
                    map.next_value::<u64>().map(drop)?
                }
                "keep_checkpoint" | "tensorboard" => map.next_value::<bool>().map(drop)?,
                "trainer" => map.next_value::<TrainerConfig>().map(drop)?,
                k if k == self.name => map.next_value::<C>().map(drop)?,
                k if self.others.contains(&k) => map.next_value::<IgnoredAny>().map(drop)?,
                k => {
                    let mut expected: Vec<&'static str> = RUN_KEYS.to_vec();
                    expected.push(self.name);
                    return Err(serde::de::Error::custom(format!(
                        "unknown field `{k}`, expected one of {}",
                        expected
                            .iter()
                            .map(|e| format!("`{e}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )));
                }
            }
        }
        Ok(())
    }
}

/// A handle to one algorithm of the registry: compares, prints and
/// serialises as its name.
#[derive(Clone, Copy)]
pub struct Algo(&'static dyn Algorithm);

impl Algo {
    /// The handle of `algorithm`.
    pub const fn new(algorithm: &'static dyn Algorithm) -> Self {
        Self(algorithm)
    }

    /// Its name (`dac`, `sac`, ...), also the name of its config table.
    pub fn name(self) -> &'static str {
        self.0.name()
    }
}

impl std::ops::Deref for Algo {
    type Target = dyn Algorithm;
    fn deref(&self) -> &(dyn Algorithm + 'static) {
        self.0
    }
}

impl PartialEq for Algo {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for Algo {}

impl std::fmt::Debug for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Algo({})", self.name())
    }
}

impl serde::Serialize for Algo {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}
