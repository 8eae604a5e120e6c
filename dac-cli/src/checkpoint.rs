//! Checkpoint files: one safetensors file holding every tensor of a trainer
//! snapshot (agent parameters, target networks, Adam moments in f64, the
//! replay buffer in f32), with the serde metadata as JSON strings in the
//! safetensors header, written atomically.
//!
//! The safetensors header metadata holds one entry, `dac-rs`, whose value is
//! a JSON object (keys sorted, so equal snapshots are equal bytes) of:
//! - `format`: [`FORMAT`];
//! - `run`: [`RunInfo`] as JSON (task, algorithm, backend, sizes, log offsets);
//! - `trainer`: `dac_core::trainer::TrainerMeta` as JSON (counters, RNG,
//!   evaluation history), absent in an agent-only file;
//! - `agent`: `dac_core::state::AgentMeta` as JSON (scalar Adams, Adam step
//!   counts, RNG states);
//! - `checksum`: FNV-1a 64 of every tensor's name, shape and bytes and of the
//!   other metadata, in hex: detects corrupted data that still parses.
//!
//! Tensor names: `agent.<name>` for the agent's, `replay.<name>` for the
//! replay buffer's (names as dac-core gives them, canonical layout).

use std::collections::HashMap;
use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, anyhow, bail};
use dac_core::state::{AgentMeta, AgentState, Tensor, TensorData, TensorMap};
use dac_core::trainer::{TrainerMeta, TrainerState};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

/// The one safetensors header metadata key; its value is a JSON object of
/// the keys below.
pub const HEADER_KEY: &str = "dac-rs";

/// Value of the `format` metadata key.
pub const FORMAT: &str = "dac-rs-checkpoint-v1";

/// What a checkpoint was written for, and where the logs stood.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Task name.
    pub task: String,
    /// Algorithm name.
    pub algo: String,
    /// Backend that wrote it (the tensors are backend-independent).
    pub backend: String,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub action_dim: usize,
    /// Bytes of `metrics.jsonl` when written.
    pub metrics_bytes: u64,
    /// Bytes of `eval.csv` when written.
    pub eval_bytes: u64,
    /// Bytes of `episodes.csv` when written.
    pub episodes_bytes: u64,
    /// Gradient steps taken so far.
    pub updates: u64,
    /// Training seconds so far (wall clock, summed over sessions).
    pub train_seconds: f64,
    /// The resolved config (TOML) the file was written with; a resume
    /// refuses a run directory whose `config.toml` has changed since.
    /// Absent in files written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<String>,
}

/// A temporary name next to `path`, unique to this process and call
/// (`.<name>.<pid>-<n>.tmp`): two writers never share one, and the run
/// directory lock removes leftovers of a failed write on the next start.
fn temporary(path: &Path) -> Result<PathBuf> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .ok_or_else(|| anyhow!("{} has no file name", path.display()))?;
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    Ok(path.with_file_name(format!(
        ".{}.{}-{n}.tmp",
        name.to_string_lossy(),
        std::process::id()
    )))
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder,
/// fsync, rename over `path`, fsync of the folder. A crash leaves either the
/// old file or the new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// [`write_atomic`] with the content written by `write` into the temporary
/// file (so that large content can be streamed rather than built in memory).
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut File) -> std::io::Result<()>,
) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let tmp = temporary(path)?;
    let written = (|| -> Result<()> {
        let mut f = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        write(&mut f).with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all()
            .with_context(|| format!("syncing {}", tmp.display()))?;
        fs::rename(&tmp, path).with_context(|| format!("renaming onto {}", path.display()))
    })();
    if written.is_err() {
        // A full disk or a bad path: leave no partial file behind.
        let _ = fs::remove_file(&tmp);
    }
    written?;
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing folder {}", dir.display()))?;
    Ok(())
}

fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *hash ^= b as u64;
        *hash = hash.wrapping_mul(0x0000_0100_0000_01B3);
    }
}

fn to_bytes(data: &TensorData) -> (Dtype, Vec<u8>) {
    match data {
        TensorData::F32(v) => (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        TensorData::F64(v) => (Dtype::F64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
    }
}

fn checksum<'a>(
    tensors: impl Iterator<Item = (&'a str, &'a [usize], Dtype, &'a [u8])>,
    meta: &HashMap<String, String>,
) -> String {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for (name, shape, dtype, bytes) in tensors {
        fnv1a(&mut h, name.as_bytes());
        for s in shape {
            fnv1a(&mut h, &(*s as u64).to_le_bytes());
        }
        fnv1a(&mut h, format!("{dtype:?}").as_bytes());
        fnv1a(&mut h, bytes);
    }
    let mut keys: Vec<_> = meta.keys().filter(|k| *k != "checksum").collect();
    keys.sort();
    for k in keys {
        fnv1a(&mut h, k.as_bytes());
        fnv1a(&mut h, meta[k].as_bytes());
    }
    format!("{h:016x}")
}

/// Serialises tensors and metadata into safetensors bytes (with checksum).
fn encode(tensors: &[(String, &Tensor)], mut meta: HashMap<String, String>) -> Result<Vec<u8>> {
    let bytes: Vec<(String, Vec<usize>, Dtype, Vec<u8>)> = tensors
        .iter()
        .map(|(n, t)| {
            let (d, b) = to_bytes(&t.data);
            (n.clone(), t.shape.clone(), d, b)
        })
        .collect();
    meta.insert("format".into(), FORMAT.into());
    let sum = checksum(
        bytes
            .iter()
            .map(|(n, s, d, b)| (n.as_str(), s.as_slice(), *d, b.as_slice())),
        &meta,
    );
    meta.insert("checksum".into(), sum);
    let views = bytes
        .iter()
        .map(|(n, s, d, b)| Ok((n.clone(), TensorView::new(*d, s.clone(), b)?)))
        .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
    // One header entry holding a sorted JSON map: a HashMap of several
    // entries would be written in a random order, and equal checkpoints
    // would not be equal bytes.
    let sorted: std::collections::BTreeMap<String, String> = meta.into_iter().collect();
    let header = HashMap::from([(HEADER_KEY.to_string(), json(&sorted))]);
    Ok(safetensors::serialize(views, Some(header))?)
}

/// A decoded checkpoint or agent file.
pub struct Decoded {
    /// Header metadata.
    pub meta: HashMap<String, String>,
    /// Every tensor by full name.
    pub tensors: TensorMap,
}

/// Parses and verifies safetensors bytes written by this module.
pub fn decode(bytes: &[u8], what: &Path) -> Result<Decoded> {
    let corrupt = |why: String| {
        anyhow!(
            "{} is corrupt or truncated ({why}); delete it to start over",
            what.display()
        )
    };
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| corrupt(e.to_string()))?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| corrupt(e.to_string()))?;
    let meta: HashMap<String, String> =
        match header.metadata().as_ref().and_then(|m| m.get(HEADER_KEY)) {
            Some(text) => serde_json::from_str(text)
                .map_err(|e| corrupt(format!("metadata `{HEADER_KEY}`: {e}")))?,
            None => bail!(
                "{} is not a dac-rs checkpoint (no `{HEADER_KEY}` metadata)",
                what.display()
            ),
        };
    match meta.get("format") {
        Some(f) if f == FORMAT => {}
        Some(f) => bail!(
            "{} has format {f:?}; this dac reads {FORMAT:?}",
            what.display()
        ),
        None => bail!(
            "{} is not a dac-rs checkpoint (no `format`)",
            what.display()
        ),
    }
    let mut names: Vec<String> = st.names().into_iter().map(str::to_string).collect();
    names.sort();
    let mut tensors = TensorMap::new();
    let mut raw = Vec::new();
    for name in &names {
        let v = st.tensor(name).map_err(|e| corrupt(e.to_string()))?;
        let data = match v.dtype() {
            Dtype::F32 => TensorData::F32(
                v.data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
                    .collect(),
            ),
            Dtype::F64 => TensorData::F64(
                v.data()
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
                    .collect(),
            ),
            d => return Err(corrupt(format!("tensor `{name}` has dtype {d:?}"))),
        };
        raw.push((name.clone(), v.shape().to_vec(), v.dtype(), v.data()));
        tensors.insert(
            name.clone(),
            Tensor {
                shape: v.shape().to_vec(),
                data,
            },
        );
    }
    let expected = checksum(
        raw.iter()
            .map(|(n, s, d, b)| (n.as_str(), s.as_slice(), *d, *b)),
        &meta,
    );
    match meta.get("checksum") {
        Some(c) if *c == expected => {}
        Some(_) => return Err(corrupt("checksum mismatch".into())),
        None => return Err(corrupt("no checksum".into())),
    }
    Ok(Decoded { meta, tensors })
}

fn json<T: Serialize>(x: &T) -> String {
    serde_json::to_string(x).expect("metadata serialises")
}

fn from_json<T: for<'de> Deserialize<'de>>(d: &Decoded, key: &str, what: &Path) -> Result<T> {
    let s = d
        .meta
        .get(key)
        .ok_or_else(|| anyhow!("{} lacks metadata `{key}`", what.display()))?;
    serde_json::from_str(s).with_context(|| format!("metadata `{key}` of {}", what.display()))
}

/// Writes a full trainer snapshot atomically to `path`.
pub fn save_trainer(path: &Path, state: &TrainerState, info: &RunInfo) -> Result<()> {
    let names: Vec<(String, &Tensor)> = state
        .agent
        .tensors
        .iter()
        .map(|(n, t)| (format!("agent.{n}"), t))
        .chain(state.replay.iter().map(|(n, t)| (n.clone(), t)))
        .collect();
    let meta = HashMap::from([
        ("run".to_string(), json(info)),
        ("trainer".to_string(), json(&state.meta)),
        ("agent".to_string(), json(&state.agent.meta)),
    ]);
    write_atomic(path, &encode(&names, meta)?)
}

fn split(tensors: TensorMap) -> (TensorMap, TensorMap) {
    let mut agent = TensorMap::new();
    let mut rest = TensorMap::new();
    for (n, t) in tensors {
        match n.strip_prefix("agent.") {
            Some(a) => {
                agent.insert(a.to_string(), t);
            }
            None => {
                rest.insert(n, t);
            }
        }
    }
    (agent, rest)
}

/// Reads a trainer snapshot and its run info from `path`.
pub fn load_trainer(path: &Path) -> Result<(TrainerState, RunInfo)> {
    let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let d = decode(&bytes, path)?;
    let info: RunInfo = from_json(&d, "run", path)?;
    let meta: TrainerMeta = from_json(&d, "trainer", path)?;
    let agent_meta: AgentMeta = from_json(&d, "agent", path)?;
    let (agent, replay) = split(d.tensors);
    Ok((
        TrainerState {
            meta,
            agent: AgentState {
                meta: agent_meta,
                tensors: agent,
            },
            replay,
        },
        info,
    ))
}

/// Writes an agent snapshot (no replay buffer) atomically to `path`.
pub fn save_agent(path: &Path, state: &AgentState, info: &RunInfo) -> Result<()> {
    let names: Vec<(String, &Tensor)> = state
        .tensors
        .iter()
        .map(|(n, t)| (format!("agent.{n}"), t))
        .collect();
    let meta = HashMap::from([
        ("run".to_string(), json(info)),
        ("agent".to_string(), json(&state.meta)),
    ]);
    write_atomic(path, &encode(&names, meta)?)
}

/// Reads an agent snapshot from an agent file or a full checkpoint.
pub fn load_agent(path: &Path) -> Result<(AgentState, RunInfo)> {
    let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let d = decode(&bytes, path)?;
    let info: RunInfo = from_json(&d, "run", path)?;
    let meta: AgentMeta = from_json(&d, "agent", path)?;
    let (agent, _) = split(d.tensors);
    Ok((
        AgentState {
            meta,
            tensors: agent,
        },
        info,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> (AgentState, RunInfo) {
        let mut tensors = TensorMap::new();
        tensors.insert(
            "actor.layer0.weight".into(),
            Tensor {
                shape: vec![1, 2, 3],
                data: TensorData::F64(vec![1.0, -2.5, 3.0, 0.1, 1e-300, f64::MAX]),
            },
        );
        let state = AgentState {
            meta: AgentMeta {
                algo: "dac".into(),
                ..AgentMeta::default()
            },
            tensors,
        };
        let info = RunInfo {
            task: "pendulum".into(),
            algo: "dac".into(),
            backend: "faer".into(),
            obs_dim: 3,
            action_dim: 1,
            metrics_bytes: 0,
            eval_bytes: 0,
            episodes_bytes: 0,
            updates: 0,
            train_seconds: 0.0,
            config: Some("task = \"pendulum\"\n".into()),
        };
        (state, info)
    }

    #[test]
    fn round_trip_and_corruption_detection() {
        let dir = std::env::temp_dir().join(format!("dac-ckpt-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("agent.safetensors");
        let (state, info) = sample();
        save_agent(&path, &state, &info).unwrap();
        let (back, info2) = load_agent(&path).unwrap();
        assert_eq!(back, state);
        assert_eq!(info2, info);

        let bytes = fs::read(&path).unwrap();
        // Flip one bit of the last tensor byte: still parses, checksum fails.
        let mut flipped = bytes.clone();
        *flipped.last_mut().unwrap() ^= 1;
        let e = decode(&flipped, &path).err().unwrap().to_string();
        assert!(e.contains("checksum"), "{e}");
        // Truncated.
        let e = decode(&bytes[..bytes.len() - 5], &path)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("corrupt or truncated"), "{e}");
        let e = decode(&bytes[..4], &path).err().unwrap().to_string();
        assert!(e.contains("corrupt or truncated"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
