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
use dac_core::replay::ReplayBuffer;
use dac_core::state::{AgentMeta, AgentState, Tensor, TensorData, TensorMap};
use dac_core::trainer::{TrainerMeta, TrainerState};
use safetensors::tensor::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use crate::fnv;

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
fn write_atomic_with(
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

/// Borrowed values of one tensor to write.
#[derive(Clone, Copy, Debug)]
pub enum Values<'a> {
    /// f32 values.
    F32(&'a [f32]),
    /// f64 values.
    F64(&'a [f64]),
}

impl<'a> Values<'a> {
    fn of(data: &'a TensorData) -> Self {
        match data {
            TensorData::F32(v) => Values::F32(v),
            TensorData::F64(v) => Values::F64(v),
        }
    }
    fn dtype(self) -> Dtype {
        match self {
            Values::F32(_) => Dtype::F32,
            Values::F64(_) => Dtype::F64,
        }
    }
    fn len(self) -> usize {
        match self {
            Values::F32(v) => v.len(),
            Values::F64(v) => v.len(),
        }
    }
    fn byte_len(self) -> usize {
        match self {
            Values::F32(v) => 4 * v.len(),
            Values::F64(v) => 8 * v.len(),
        }
    }
    /// Feeds the little-endian bytes to `sink` in chunks of at most 64 KiB
    /// through one small reused buffer: a tensor is never copied whole.
    fn for_each_chunk(
        self,
        mut sink: impl FnMut(&[u8]) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        const VALUES: usize = 8192;
        let mut buf = Vec::with_capacity(8 * VALUES);
        match self {
            Values::F32(v) => {
                for c in v.chunks(VALUES) {
                    buf.clear();
                    buf.extend(c.iter().flat_map(|x| x.to_le_bytes()));
                    sink(&buf)?;
                }
            }
            Values::F64(v) => {
                for c in v.chunks(VALUES) {
                    buf.clear();
                    buf.extend(c.iter().flat_map(|x| x.to_le_bytes()));
                    sink(&buf)?;
                }
            }
        }
        Ok(())
    }
}

/// One tensor to write: full name, shape, borrowed values.
#[derive(Clone, Debug)]
pub struct Entry<'a> {
    /// Full name (`agent.<name>`, `replay.<name>`).
    pub name: String,
    /// Shape.
    pub shape: Vec<usize>,
    /// Values.
    pub values: Values<'a>,
}

fn finish_checksum(mut h: u64, meta: &HashMap<String, String>) -> String {
    let mut keys: Vec<_> = meta.keys().filter(|k| *k != "checksum").collect();
    keys.sort();
    for k in keys {
        fnv::extend(&mut h, k.as_bytes());
        fnv::extend(&mut h, meta[k].as_bytes());
    }
    format!("{h:016x}")
}

fn checksum_entries(entries: &[Entry<'_>], meta: &HashMap<String, String>) -> String {
    let mut h = fnv::OFFSET_BASIS;
    for e in entries {
        fnv::extend(&mut h, e.name.as_bytes());
        for s in &e.shape {
            fnv::extend(&mut h, &(*s as u64).to_le_bytes());
        }
        fnv::extend(&mut h, format!("{:?}", e.values.dtype()).as_bytes());
        e.values
            .for_each_chunk(|b| {
                fnv::extend(&mut h, b);
                Ok(())
            })
            .expect("hashing cannot fail");
    }
    finish_checksum(h, meta)
}

fn checksum<'a>(
    tensors: impl Iterator<Item = (&'a str, &'a [usize], Dtype, &'a [u8])>,
    meta: &HashMap<String, String>,
) -> String {
    let mut h = fnv::OFFSET_BASIS;
    for (name, shape, dtype, bytes) in tensors {
        fnv::extend(&mut h, name.as_bytes());
        for s in shape {
            fnv::extend(&mut h, &(*s as u64).to_le_bytes());
        }
        fnv::extend(&mut h, format!("{dtype:?}").as_bytes());
        fnv::extend(&mut h, bytes);
    }
    finish_checksum(h, meta)
}

/// Writes `entries` and `meta` as a safetensors file at `path`, atomically,
/// streaming each tensor's bytes from the borrowed values: beyond the values
/// it takes the header and a 64 KiB chunk, however large the replay buffer.
/// The checksum (in the header, which comes first) is computed in a first
/// pass over the same values.
///
/// Layout (the safetensors format): an 8-byte little-endian header length,
/// the JSON header (tensor name -> dtype, shape, data offsets; and
/// `__metadata__`) padded with spaces to a multiple of 8 bytes, then the
/// tensors' bytes in name order.
pub fn write_entries(
    path: &Path,
    mut entries: Vec<Entry<'_>>,
    mut meta: HashMap<String, String>,
) -> Result<()> {
    entries.sort_by(|a, b| a.name.cmp(&b.name));
    for e in &entries {
        let n: usize = e.shape.iter().product();
        if n != e.values.len() {
            bail!(
                "tensor `{}` has {} values for shape {:?}",
                e.name,
                e.values.len(),
                e.shape
            );
        }
    }
    meta.insert("format".into(), FORMAT.into());
    let sum = checksum_entries(&entries, &meta);
    meta.insert("checksum".into(), sum);
    // One metadata entry holding a sorted JSON map: equal checkpoints are
    // equal bytes.
    let sorted: std::collections::BTreeMap<String, String> = meta.into_iter().collect();
    let mut header = serde_json::Map::new();
    header.insert(
        "__metadata__".into(),
        serde_json::json!({ HEADER_KEY: json(&sorted) }),
    );
    let mut offset = 0usize;
    for e in &entries {
        let end = offset + e.values.byte_len();
        header.insert(
            e.name.clone(),
            serde_json::json!({
                "dtype": format!("{:?}", e.values.dtype()),
                "shape": e.shape,
                "data_offsets": [offset, end],
            }),
        );
        offset = end;
    }
    let mut text = serde_json::to_string(&serde_json::Value::Object(header))?.into_bytes();
    while !text.len().is_multiple_of(8) {
        text.push(b' ');
    }
    write_atomic_with(path, |f| {
        let mut w = std::io::BufWriter::with_capacity(1 << 16, f);
        w.write_all(&(text.len() as u64).to_le_bytes())?;
        w.write_all(&text)?;
        for e in &entries {
            e.values.for_each_chunk(|b| w.write_all(b))?;
        }
        w.flush()
    })
}

fn agent_entries(agent: &AgentState) -> impl Iterator<Item = Entry<'_>> {
    agent.tensors.iter().map(|(n, t)| Entry {
        name: format!("agent.{n}"),
        shape: t.shape.clone(),
        values: Values::of(&t.data),
    })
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
    let entries = agent_entries(&state.agent)
        .chain(state.replay.iter().map(|(n, t)| Entry {
            name: n.clone(),
            shape: t.shape.clone(),
            values: Values::of(&t.data),
        }))
        .collect();
    let meta = trainer_meta(&state.meta, &state.agent.meta, info);
    write_entries(path, entries, meta)
}

/// Writes a checkpoint of a live trainer: its counters `meta`, the agent
/// snapshot, and the replay buffer's rows streamed from `buffer` itself (no
/// copy of the buffer is made). The same file as [`save_trainer`] of the
/// trainer's `state()`.
pub fn save_checkpoint(
    path: &Path,
    meta: &TrainerMeta,
    agent: &AgentState,
    buffer: &ReplayBuffer,
    info: &RunInfo,
) -> Result<()> {
    let entries = agent_entries(agent)
        .chain(
            buffer
                .columns()
                .into_iter()
                .map(|(name, rows, width)| Entry {
                    name: name.to_string(),
                    shape: vec![buffer.len(), width],
                    values: Values::F32(rows),
                }),
        )
        .collect();
    write_entries(path, entries, trainer_meta(meta, &agent.meta, info))
}

fn trainer_meta(meta: &TrainerMeta, agent: &AgentMeta, info: &RunInfo) -> HashMap<String, String> {
    HashMap::from([
        ("run".to_string(), json(info)),
        ("trainer".to_string(), json(meta)),
        ("agent".to_string(), json(agent)),
    ])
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
    let meta = HashMap::from([
        ("run".to_string(), json(info)),
        ("agent".to_string(), json(&state.meta)),
    ]);
    write_entries(path, agent_entries(state).collect(), meta)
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
