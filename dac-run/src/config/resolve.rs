//! Resolving a run config: the algorithm's defaults, the preset, the
//! file and the overrides, in one pass, into a checked [`RunConfig`].

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use toml::{Table, Value};

use super::table::{merge, set_path};
use super::{RunConfig, other_table};
use crate::registry;
use crate::registry::algorithm::Algo;
use crate::registry::preset::Preset;

impl RunConfig {
    /// Resolves defaults, the preset (`preset` in the file or the
    /// overrides), the TOML text `file` (if any) and `overrides`
    /// (`key.path=value`), in this order, into a config, then checks it.
    pub fn resolve(file: Option<&str>, overrides: &[(String, Value)]) -> Result<Self> {
        let mut user = match file {
            Some(text) => toml::from_str::<Table>(text).map_err(|e| anyhow!("{e}"))?,
            None => Table::new(),
        };
        // The run keys that choose the defaults come first.
        let mut rest = Vec::new();
        for (key, value) in overrides {
            if key == "algo" || key == "task" || key == "preset" {
                set_path(&mut user, key, value.clone())?;
            } else {
                rest.push((key, value));
            }
        }
        let reg = registry::current();
        let preset = match user.get("preset") {
            None => None,
            Some(Value::String(s)) => Some(reg.preset(s)?),
            Some(v) => bail!("invalid config: `preset` = {v}; allowed: a preset name"),
        };
        let algo = chosen_algo(&user, preset)?;
        if let Some(text) = file {
            let others: Vec<&'static str> = Algo::all()
                .iter()
                .map(|a| a.name())
                .filter(|&n| n != algo.name())
                .collect();
            check_tensorboard(text)?;
            algo.check_file(text, &others).map_err(|e| anyhow!("{e}"))?;
        }
        let task = match user.get("task") {
            None => "cheetah-run".to_string(),
            Some(Value::String(s)) => s.clone(),
            Some(v) => {
                bail!("invalid config: `task` = {v}; allowed: a task name (see `dac tasks`)")
            }
        };
        if let Some(other) = other_algo_in(&user, algo) {
            bail!("invalid config: {}", other_table(other.name(), algo));
        }
        let mut defaults = Table::try_from(Self::defaults(&task, algo))?;
        if let Some((_, p)) = preset {
            merge(&mut defaults, p.table());
        }
        set_overrides(&mut user, &defaults, rest, algo)?;
        let mut merged = defaults;
        merge(&mut merged, user);
        let config: RunConfig = Value::Table(merged)
            .try_into()
            .map_err(|e: toml::de::Error| anyhow!("invalid config: {}", e.message()))?;
        config.check()?;
        config.refuse_unused_widths(overrides)?;
        Ok(config)
    }

    /// An MLP width override (`--hidden`, `--set ...critic_hidden=`) on a
    /// network that is a BroNet would change nothing: refused, naming the
    /// field that sets the BroNet's shape.
    fn refuse_unused_widths(&self, overrides: &[(String, Value)]) -> Result<()> {
        let c = self.common();
        for (net, bronet) in [
            ("critic", c.critic_bronet.is_some()),
            ("actor", c.actor_bronet.is_some()),
        ] {
            let hidden = format!("common.{net}_hidden");
            let given = overrides
                .iter()
                .any(|(k, _)| k.ends_with(&hidden) && k.split('.').count() == 3);
            if bronet && given {
                bail!(
                    "invalid config: `{}.{hidden}` has no effect: this config's {net} is a \
                     BroNet; allowed: its shape, e.g. --set agent.common.{net}_bronet={{ width = \
                     64, blocks = 1 }}",
                    self.algo.name()
                );
            }
        }
        Ok(())
    }

    /// Reads and resolves a TOML file.
    pub fn from_file(path: &Path, overrides: &[(String, Value)]) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::resolve(Some(&text), overrides).with_context(|| format!("in {}", path.display()))
    }
}

/// Refuses a `tensorboard` that is not a boolean, naming the key (the
/// registry's file check would name only the types).
fn check_tensorboard(text: &str) -> Result<()> {
    let t = toml::from_str::<Table>(text).map_err(|e| anyhow!("{e}"))?;
    match t.get("tensorboard") {
        None | Some(Value::Boolean(_)) => Ok(()),
        Some(v) => bail!("invalid config: `tensorboard` = {v}; allowed: true or false"),
    }
}

/// The algorithm of a config: the user's `algo`, else the preset's, else
/// DAC; an error if the two disagree.
fn chosen_algo(user: &Table, preset: Option<(Algo, &Preset)>) -> Result<Algo> {
    Ok(match (user.get("algo"), preset) {
        (None, None) => crate::registry::algorithms::DAC,
        (None, Some((a, _))) => a,
        (Some(Value::String(s)), p) => {
            let algo = Algo::parse(s)?;
            if let Some((pa, p)) = p.filter(|(pa, _)| *pa != algo) {
                bail!(
                    "invalid config: `preset` = {:?} is for `algo` = {:?}, but `algo` = {s:?}; \
                     allowed: `algo` = {:?} or no `algo`",
                    p.name,
                    pa.name(),
                    pa.name()
                );
            }
            algo
        }
        (Some(v), _) => bail!("invalid config: `algo` = {v}; allowed: {}", Algo::allowed()),
    })
}

/// Another algorithm than `algo` whose table `t` holds, if any.
fn other_algo_in(t: &Table, algo: Algo) -> Option<Algo> {
    Algo::all()
        .iter()
        .copied()
        .find(|o| *o != algo && t.contains_key(o.name()))
}

/// Sets the overrides other than the run keys in the user's table, in one
/// pass: each is checked alone on the defaults (a wrongly typed value is
/// then reported with its key; serde's message names only types), then set
/// in the user's table.
fn set_overrides(
    user: &mut Table,
    defaults: &Table,
    rest: Vec<(&String, &Value)>,
    algo: Algo,
) -> Result<()> {
    for (key, value) in rest {
        let key = match key.strip_prefix("agent.") {
            Some(tail) => format!("{}.{tail}", algo.name()),
            None => key.clone(),
        };
        let mut one = Table::new();
        set_path(&mut one, &key, value.clone())?;
        if let Some(other) = other_algo_in(&one, algo) {
            bail!("invalid config: {}", other_table(other.name(), algo));
        }
        let mut t = defaults.clone();
        merge(&mut t, one);
        if let Err(e) = Value::Table(t).try_into::<RunConfig>() {
            bail!("invalid config: `{key}` = {value}: {}", e.message());
        }
        set_path(user, &key, value.clone())?;
    }
    Ok(())
}
