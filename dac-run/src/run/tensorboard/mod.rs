//! TensorBoard event files: what a run writes into `tensorboard/` of its
//! directory (`tensorboard = true`, the default; docs/cli.md has the tags).
//!
//! One file per session, `events.out.tfevents.<unix-seconds>.<hostname>`:
//! TFRecords (a `u64` little-endian length, the masked CRC-32C of those 8
//! bytes, the data, the masked CRC-32C of the data), each holding one
//! protobuf `Event` of tensorflow's `event.proto`. The first event carries
//! `file_version = "brain.Event:2"`; the second a `SessionLog` START at the
//! first step the session writes, which makes TensorBoard drop what an
//! earlier session wrote at that step and after (the events of a killed
//! session past its last checkpoint); then one event per
//! [`EventWriter::scalars`] call, a `Summary` of `simple_value`s. The
//! messages are declared below with `prost`'s derive, under the field
//! numbers of tensorflow's `event.proto` and `summary.proto`: no generated
//! code, no `protoc`.

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use crc::{CRC_32_ISCSI, Crc};
use dac_core::{AlgoMetrics, EvalRecord, UpdateMetrics};
use prost::Message;

use proto::{Event, SessionLog, SessionStatus, Summary, event, summary};

pub mod proto;

/// `file_version` of the first event.
pub const FILE_VERSION: &str = "brain.Event:2";

/// The folder of a run directory the event files go to.
pub const FOLDER: &str = "tensorboard";

/// The prefix of an event file's name (TensorBoard reads files whose name
/// holds `tfevents`).
pub const FILE_PREFIX: &str = "events.out.tfevents.";

const CASTAGNOLI: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// CRC-32C (Castagnoli, iSCSI) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    CASTAGNOLI.checksum(data)
}

/// The TFRecord checksum of `data`: its CRC-32C rotated right by 15 bits
/// plus `0xa282ead8`.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    crc32c(data).rotate_right(15).wrapping_add(0xa282_ead8)
}

/// Appends `data` to `out` as one TFRecord.
pub fn frame(data: &[u8], out: &mut Vec<u8>) {
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
}

/// The records of a TFRecord file's bytes; an error names the first record
/// that is truncated or fails a checksum.
pub fn records(bytes: &[u8]) -> Result<Vec<&[u8]>, String> {
    let mut out = Vec::new();
    let mut rest = bytes;
    while !rest.is_empty() {
        let n = out.len();
        let word = |b: &[u8]| u32::from_le_bytes(b.try_into().expect("4 bytes"));
        if rest.len() < 12 {
            return Err(format!("record {n}: truncated header"));
        }
        let (len_bytes, tail) = rest.split_at(8);
        if word(&tail[..4]) != masked_crc32c(len_bytes) {
            return Err(format!("record {n}: length checksum mismatch"));
        }
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes"));
        let tail = &tail[4..];
        let len = usize::try_from(len)
            .ok()
            .filter(|&l| l.checked_add(4).is_some_and(|t| t <= tail.len()))
            .ok_or_else(|| format!("record {n}: truncated data"))?;
        let (data, tail) = tail.split_at(len);
        if word(&tail[..4]) != masked_crc32c(data) {
            return Err(format!("record {n}: data checksum mismatch"));
        }
        out.push(data);
        rest = &tail[4..];
    }
    Ok(out)
}

/// Every event of the event file at `path`, checksums checked.
pub fn read_events(path: &Path) -> anyhow::Result<Vec<Event>> {
    let bytes = fs::read(path)?;
    let records = records(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    records.into_iter().map(|r| Ok(Event::decode(r)?)).collect()
}

/// The event files in `dir`, in the order TensorBoard reads them (by
/// name; [`EventWriter::create`] names each after every earlier one).
pub fn event_files(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = match fs::read_dir(dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(FILE_PREFIX))
            })
            .collect(),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e),
    };
    files.sort();
    Ok(files)
}

/// The `<unix-seconds>` of an event file's name.
fn seconds_of(path: &Path) -> Option<u64> {
    let name = path.file_name()?.to_str()?.strip_prefix(FILE_PREFIX)?;
    name.split('.').next()?.parse().ok()
}

/// This machine's host name (`localhost` if it has none), with characters
/// that do not belong in a file name replaced.
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `buf.len()` bytes into `buf`.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name: String = String::from_utf8_lossy(&buf[..end])
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if rc != 0 || name.is_empty() {
        "localhost".to_string()
    } else {
        name
    }
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// One session's event file, written record by record (each event reaches
/// the file when it is written: TensorBoard shows a running run, and a
/// killed one loses nothing).
pub struct EventWriter {
    file: File,
    path: PathBuf,
    data: Vec<u8>,
    record: Vec<u8>,
}

impl EventWriter {
    /// Creates a new event file in `dir` (created if need be) and writes
    /// its `file_version` event. Its `<unix-seconds>` is now, or one past
    /// the latest file already there, so that TensorBoard, which reads the
    /// files in name order, reads the sessions in order.
    pub fn create(dir: &Path) -> io::Result<Self> {
        fs::create_dir_all(dir)?;
        let wall = now();
        let mut seconds = wall as u64;
        for f in event_files(dir)? {
            if let Some(s) = seconds_of(&f)
                && s >= seconds
            {
                seconds = s + 1;
            }
        }
        let path = dir.join(format!("{FILE_PREFIX}{seconds}.{}", hostname()));
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)?;
        let mut w = Self {
            file,
            path,
            data: Vec::new(),
            record: Vec::new(),
        };
        w.write(&Event {
            wall_time: wall,
            step: 0,
            what: Some(event::What::FileVersion(FILE_VERSION.to_string())),
        })?;
        Ok(w)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `event` as one record.
    pub fn write(&mut self, event: &Event) -> io::Result<()> {
        self.data.clear();
        event.encode(&mut self.data).map_err(io::Error::other)?;
        self.record.clear();
        frame(&self.data, &mut self.record);
        self.file.write_all(&self.record)
    }

    /// Writes a `SessionLog` START at `step`: a reader drops the events it
    /// read earlier at `step` and after.
    pub fn session_start(&mut self, step: u64) -> io::Result<()> {
        self.write(&Event {
            wall_time: now(),
            step: step_i64(step),
            what: Some(event::What::SessionLog(SessionLog {
                status: SessionStatus::Start as i32,
                checkpoint_path: String::new(),
                msg: String::new(),
            })),
        })
    }

    /// Writes `values` (tag, value) at `step` as one event (values as
    /// `f32`, the type of `simple_value`). Nothing is written for none.
    pub fn scalars(&mut self, step: u64, values: &[(&str, f64)]) -> io::Result<()> {
        if values.is_empty() {
            return Ok(());
        }
        let value = values
            .iter()
            .map(|&(tag, x)| summary::Value {
                tag: tag.to_string(),
                value: Some(summary::value::Value::SimpleValue(x as f32)),
            })
            .collect();
        self.write(&Event {
            wall_time: now(),
            step: step_i64(step),
            what: Some(event::What::Summary(Summary { value })),
        })
    }
}

fn step_i64(step: u64) -> i64 {
    i64::try_from(step).unwrap_or(i64::MAX)
}

/// The tags a run writes: CleanRL's (`sac_continuous_action.py`) for the
/// quantities it shares, this project's own for the rest (docs/cli.md,
/// "TensorBoard").
pub mod tags {
    /// A training episode's return (CleanRL's), at its last agent step.
    pub const EPISODIC_RETURN: &str = "charts/episodic_return";
    /// A training episode's length in agent steps (CleanRL's).
    pub const EPISODIC_LENGTH: &str = "charts/episodic_length";
    /// Agent steps per second of the session so far (CleanRL's).
    pub const SPS: &str = "charts/SPS";
    /// Training seconds, summed over sessions (the run's wall time).
    pub const TRAIN_SECONDS: &str = "charts/train_seconds";
    /// Gradient steps so far.
    pub const UPDATES: &str = "charts/updates";
    /// The mean return of an evaluation.
    pub const EVAL_MEAN_RETURN: &str = "eval/mean_return";
    /// The critic's TD loss per member (CleanRL's `qf_loss`, the mean of
    /// its two critics' losses); not BRO's.
    pub const QF_LOSS: &str = "losses/qf_loss";
    /// BRO's quantile critic loss (metrics.jsonl's `critic_loss`).
    pub const QUANTILE_LOSS: &str = "losses/quantile_loss";
    /// The batch mean of the ensemble's mean Q (CleanRL's `qf1_values`,
    /// critic 1's mean Q).
    pub const QF1_VALUES: &str = "losses/qf1_values";
    /// The batch mean of the ensemble's spread.
    pub const Q_SPREAD: &str = "losses/q_spread";
    /// The (conservative) actor's loss (CleanRL's).
    pub const ACTOR_LOSS: &str = "losses/actor_loss";
    /// The temperature (CleanRL's).
    pub const ALPHA: &str = "losses/alpha";
    /// The conservative actor's entropy estimate.
    pub const ENTROPY: &str = "losses/entropy";
    /// DAC's optimism beta_ub.
    pub const BETA_UB: &str = "optimism/beta_ub";
    /// BRO's optimism beta_o.
    pub const BETA_O: &str = "optimism/beta_o";
    /// The optimistic actor's loss.
    pub const OPTIMISTIC_LOSS: &str = "optimism/actor_loss";
    /// DAC's KL weight tau.
    pub const TAU: &str = "optimism/tau";
    /// BRO's KL weight tau_kl.
    pub const TAU_KL: &str = "optimism/tau_kl";
    /// KL per action dimension between the actors.
    pub const KL: &str = "optimism/kl";
}

/// The scalars of one gradient step's metrics, under [`tags`], into `out`
/// (cleared first): every quantity of metrics.jsonl but `kl_per_dim`.
/// `critics` is the number of critic members (`common.num_critics`).
pub fn update_scalars(m: &UpdateMetrics, critics: usize, out: &mut Vec<(&'static str, f64)>) {
    out.clear();
    match &m.own {
        AlgoMetrics::Bro(_) => out.push((tags::QUANTILE_LOSS, m.critic_loss)),
        _ => out.push((tags::QF_LOSS, m.critic_loss / critics.max(1) as f64)),
    }
    out.push((tags::QF1_VALUES, m.q_mean));
    out.push((tags::Q_SPREAD, m.q_spread));
    out.push((tags::ACTOR_LOSS, m.actor_loss));
    if let Some(t) = m.temperature() {
        out.push((tags::ALPHA, t.alpha));
        out.push((tags::ENTROPY, t.entropy));
    }
    let (beta, tau) = match &m.own {
        AlgoMetrics::Dac(d) => ((tags::BETA_UB, d.beta_ub), tags::TAU),
        AlgoMetrics::Bro(b) => ((tags::BETA_O, b.beta_o), tags::TAU_KL),
        _ => return,
    };
    out.push(beta);
    if let Some(o) = m.optimistic() {
        out.push((tags::OPTIMISTIC_LOSS, o.loss));
        out.push((tau, o.tau));
        out.push((tags::KL, o.kl));
    }
}

/// What a session writes to TensorBoard, at the cadences of the other logs:
/// every `metrics_every` gradient steps, every episode, every evaluation.
pub(crate) struct RunLog {
    writer: EventWriter,
    started: Instant,
    start_step: u64,
    seconds_before: f64,
    episode_start: u64,
    critics: usize,
    values: Vec<(&'static str, f64)>,
}

impl RunLog {
    /// Opens the session's event file in `dir` for a session starting at
    /// agent step `step` (its `SessionLog` START at `step + 1`, the first
    /// step it writes: what an earlier session wrote after its checkpoint
    /// at `step` is then dropped, what it wrote up to it kept).
    /// `seconds_before`: training seconds of the earlier sessions;
    /// `episode_start`: the agent step the running episode started after.
    pub(crate) fn open(
        dir: &Path,
        step: u64,
        seconds_before: f64,
        episode_start: u64,
        critics: usize,
    ) -> io::Result<Self> {
        let mut writer = EventWriter::create(dir)?;
        writer.session_start(step + 1)?;
        Ok(Self {
            writer,
            started: Instant::now(),
            start_step: step,
            seconds_before,
            episode_start,
            critics,
            values: Vec::with_capacity(16),
        })
    }

    /// A metrics line's scalars, with the session's speed and wall time.
    pub(crate) fn update(&mut self, step: u64, updates: u64, m: &UpdateMetrics) -> io::Result<()> {
        update_scalars(m, self.critics, &mut self.values);
        let seconds = self.started.elapsed().as_secs_f64();
        let sps = if seconds > 0.0 {
            step.saturating_sub(self.start_step) as f64 / seconds
        } else {
            0.0
        };
        self.values.push((tags::SPS, sps));
        self.values
            .push((tags::TRAIN_SECONDS, self.seconds_before + seconds));
        self.values.push((tags::UPDATES, updates as f64));
        self.writer.scalars(step, &self.values)
    }

    /// A training episode that ended at `step`.
    pub(crate) fn episode(&mut self, step: u64, episode_return: f64) -> io::Result<()> {
        let length = step.saturating_sub(self.episode_start) as f64;
        self.episode_start = step;
        self.writer.scalars(
            step,
            &[
                (tags::EPISODIC_RETURN, episode_return),
                (tags::EPISODIC_LENGTH, length),
            ],
        )
    }

    /// A diverged episode, dropped at `step`: the next starts there.
    pub(crate) fn divergence(&mut self, step: u64) {
        self.episode_start = step;
    }

    /// An evaluation.
    pub(crate) fn eval(&mut self, record: &EvalRecord) -> io::Result<()> {
        self.writer
            .scalars(record.step, &[(tags::EVAL_MEAN_RETURN, record.mean)])
    }
}

/// The agent step the last training episode in `episodes.csv` (`step,return`
/// rows after a header) ended at; 0 if none did.
pub(crate) fn last_episode_end(episodes_csv: &Path) -> u64 {
    fs::read_to_string(episodes_csv)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find_map(|l| l.split(',').next()?.parse::<u64>().ok())
        })
        .unwrap_or(0)
}

#[cfg(test)]
mod tests;
