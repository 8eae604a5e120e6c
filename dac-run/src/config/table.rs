//! The TOML tables configs are made of: deep merge, dotted paths, and
//! `key.path=value` overrides.

use anyhow::{Result, anyhow, bail};
use toml::{Table, Value};

/// Deep-merges `over` into `base` (tables merge key by key, other values
/// replace; a table with a `kind` key, an enum variant such as
/// `copy_schedule`, replaces as a whole).
pub fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if !o.contains_key("kind") => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Sets `a.b.c` in `table`, creating intermediate tables.
pub(crate) fn set_path(table: &mut Table, path: &str, value: Value) -> Result<()> {
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty());
    let Some(last) = last else {
        bail!("invalid override key {path:?}");
    };
    let mut t = table;
    for p in parts {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        t = match entry {
            Value::Table(inner) => inner,
            _ => bail!("invalid override {path:?}: `{p}` is not a table"),
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Parses `key=value`; the value is TOML (`3e-4`, `[256, 256]`, `true`,
/// `"text"`), and a bare word is taken as a string.
pub fn parse_override(s: &str) -> Result<(String, Value)> {
    let (key, value) = s
        .split_once('=')
        .ok_or_else(|| anyhow!("invalid override {s:?}: expected key=value"))?;
    let key = key.trim().to_string();
    let value = value.trim();
    let parsed = toml::from_str::<Table>(&format!("v = {value}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(value.to_string()));
    Ok((key, parsed))
}
