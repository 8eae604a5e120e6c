//! The keys whose values differ between two configs (what `dac resume`
//! reports and refuses).

use toml::{Table, Value};

use super::RunConfig;

/// One key whose value differs between two configs.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Change {
    /// Dotted key, e.g. `dac.common.learning_rate`.
    pub key: String,
    /// The first config's value (`-` when absent).
    pub from: String,
    /// The second config's value (`-` when absent).
    pub to: String,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}` {} -> {}", self.key, self.from, self.to)
    }
}

/// Every key whose value differs between `a` and `b`, in key order. An enum
/// table such as `copy_schedule` (it has a `kind`) compares as one value.
pub(crate) fn changed_keys(a: &RunConfig, b: &RunConfig) -> Vec<Change> {
    fn walk(prefix: &str, a: Option<&Value>, b: Option<&Value>, out: &mut Vec<Change>) {
        let is_table =
            |v: Option<&Value>| matches!(v, Some(Value::Table(t)) if !t.contains_key("kind"));
        if is_table(a) || is_table(b) {
            let empty = Table::new();
            let ta = a.and_then(Value::as_table).unwrap_or(&empty);
            let tb = b.and_then(Value::as_table).unwrap_or(&empty);
            let keys: std::collections::BTreeSet<&String> = ta.keys().chain(tb.keys()).collect();
            for k in keys {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(&key, ta.get(k), tb.get(k), out);
            }
        } else if a != b {
            let show = |v: Option<&Value>| v.map_or("-".to_string(), |v| v.to_string());
            out.push(Change {
                key: prefix.to_string(),
                from: show(a),
                to: show(b),
            });
        }
    }
    let table = |c: &RunConfig| Value::try_from(c).expect("a RunConfig serialises");
    let mut out = Vec::new();
    walk("", Some(&table(a)), Some(&table(b)), &mut out);
    out
}
