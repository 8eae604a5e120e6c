//! Peak memory of one checkpoint of a 1M-transition humanoid run, with the
//! streaming writer `dac` uses and with the copying writer it replaced.
//!
//! ```sh
//! cargo run --release -p dac-cli --example checkpoint_memory
//! ```
//!
//! Each writer runs in its own child process (peak RSS is per process).
//! A child fills a 1,000,000-row replay buffer of humanoid-run's sizes
//! (observation 67, action 21; the values are synthetic, the memory is
//! not), builds the default DAC agent (256x256, on faer) and its trainer
//! after one real episode, resets the kernel's peak-RSS mark
//! (`/proc/self/clear_refs`), then snapshots the agent and writes the
//! checkpoint, and reports the RSS before and the peak during (`VmHWM`). Needs Linux and the
//! DMC model files.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use anyhow::{Context, Result, bail};
use dac_core::replay::ReplayBuffer;
use dac_core::state::{AgentState, TensorData, TensorMap};
use dac_core::trainer::TrainerMeta;
use dac_run::build::make_trainer;
use dac_run::config::{RunConfig, parse_override};
use dac_run::run::checkpoint::{self, RunInfo};
use safetensors::tensor::{Dtype, TensorView};

const ROWS: usize = 1_000_000;

fn status_kib(key: &str) -> Result<u64> {
    let text = std::fs::read_to_string("/proc/self/status")?;
    let line = text
        .lines()
        .find(|l| l.starts_with(key))
        .with_context(|| format!("no {key} in /proc/self/status"))?;
    Ok(line.split_whitespace().nth(1).unwrap_or("0").parse()?)
}

/// The writer before streaming (dac-cli until this change): every tensor
/// converted to a byte vector, `safetensors::serialize` into one more
/// vector, then written. (Checksum metadata omitted: it allocates nothing.)
fn copying_write(path: &Path, tensors: &TensorMap, meta: HashMap<String, String>) -> Result<()> {
    let bytes: Vec<(String, Vec<usize>, Dtype, Vec<u8>)> = tensors
        .iter()
        .map(|(n, t)| {
            let (d, b) = match &t.data {
                TensorData::F32(v) => {
                    (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect())
                }
                TensorData::F64(v) => {
                    (Dtype::F64, v.iter().flat_map(|x| x.to_le_bytes()).collect())
                }
            };
            (n.clone(), t.shape.clone(), d, b)
        })
        .collect();
    let views = bytes
        .iter()
        .map(|(n, s, d, b)| Ok((n.clone(), TensorView::new(*d, s.clone(), b)?)))
        .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
    checkpoint::write_atomic(path, &safetensors::serialize(views, Some(meta))?)
}

/// glibc's malloc tuned as the dac binary tunes it (dac-run/src/cli/mod.rs).
fn tune_malloc() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: glibc malloc tuning before any other thread exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 64 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}

/// One writer's child: fills the buffer, measures one checkpoint, prints
/// its row of the table.
fn child(mode: &str) -> Result<()> {
    tune_malloc();
    let task = dac_env::task_info("humanoid-run").map_err(|e| anyhow::anyhow!("{e}"))?;
    let (o, a) = (task.obs_dim, task.action_dim);
    let overrides: Vec<_> = [
        "task=humanoid-run",
        "trainer.total_steps=1000000",
        "trainer.initial_steps=999999",
    ]
    .iter()
    .map(|s| parse_override(s))
    .collect::<Result<_>>()?;
    let config = RunConfig::resolve(None, &overrides)?;
    let mut t = make_trainer(&config)?;
    while t.step_count() == 0 || !t.at_episode_boundary() {
        t.advance(&mut ())?;
    }
    let mut meta = t.meta()?;
    // The agent stays live: its snapshot is taken inside the measured
    // region, as a checkpoint during training does.
    let live = t.agent;
    let mut buffer = ReplayBuffer::new(ROWS, o, a);
    let (obs, act) = (vec![0.5f32; o], vec![0.1f32; a]);
    for i in 0..ROWS {
        buffer.push(&obs, &act, i as f32, false, &obs);
    }
    (meta.replay_len, meta.replay_next) = (buffer.len(), buffer.next_row());
    let info = RunInfo {
        task: task.name.into(),
        algo: "dac".into(),
        backend: "faer".into(),
        obs_dim: o,
        action_dim: a,
        metrics_bytes: 0,
        eval_bytes: 0,
        episodes_bytes: 0,
        updates: 0,
        train_seconds: 0.0,
        config: Some(config.to_toml()),
    };
    let dir = std::env::temp_dir().join(format!("dac-checkpoint-memory-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("checkpoint.safetensors");
    let buffer_bytes = 4 * ROWS * (2 * o + a + 2);
    std::fs::write("/proc/self/clear_refs", b"5").context("resetting the peak RSS")?;
    let before = status_kib("VmRSS:")?;
    let agent = live.export_state();
    write_with(mode, &path, &meta, &agent, &buffer, &info)?;
    let peak = status_kib("VmHWM:")?;
    let file = std::fs::metadata(&path)?.len();
    std::fs::remove_dir_all(&dir)?;
    println!(
        "{mode:<10} {:>8.0} {:>10.0} {:>10.0} {:>10.0} {:>9.0}",
        buffer_bytes as f64 / 1e6,
        before as f64 * 1024.0 / 1e6,
        peak as f64 * 1024.0 / 1e6,
        (peak.saturating_sub(before)) as f64 * 1024.0 / 1e6,
        file as f64 / 1e6
    );
    Ok(())
}

/// The checkpoint written by `mode`'s writer: `streaming` (dac's) or
/// `copying` (the one it replaced).
fn write_with(
    mode: &str,
    path: &Path,
    meta: &TrainerMeta,
    agent: &AgentState,
    buffer: &ReplayBuffer,
    info: &RunInfo,
) -> Result<()> {
    match mode {
        "streaming" => checkpoint::save_checkpoint(path, meta, agent, buffer, info)?,
        "copying" => {
            // Trainer::state() then the old writer.
            let mut tensors: TensorMap = agent
                .tensors
                .iter()
                .map(|(n, t)| (format!("agent.{n}"), t.clone()))
                .collect();
            buffer.export(&mut tensors);
            let meta = HashMap::from([("dac-rs".to_string(), serde_json::to_string(meta)?)]);
            copying_write(path, &tensors, meta)?;
        }
        _ => bail!("unknown mode {mode:?}"),
    }
    Ok(())
}

fn main() -> Result<()> {
    if let Some(mode) = std::env::args().nth(1) {
        return child(&mode);
    }
    println!("checkpoint of a 1M-transition humanoid-run replay buffer (MB = 1e6 bytes)");
    println!(
        "{:<10} {:>8} {:>10} {:>10} {:>10} {:>9}",
        "writer", "buffer", "RSS before", "peak RSS", "transient", "file"
    );
    let exe = std::env::current_exe()?;
    for mode in ["copying", "streaming"] {
        let out = Command::new(&exe).arg(mode).output()?;
        print!("{}", String::from_utf8_lossy(&out.stdout));
        if !out.status.success() {
            bail!("{mode}: {}", String::from_utf8_lossy(&out.stderr));
        }
    }
    Ok(())
}
