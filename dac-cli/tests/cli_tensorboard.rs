//! TensorBoard event files of a run, read back here with this test's own
//! TFRecord decoding (its own CRC-32C from the `crc` crate, not the
//! writer's) and `prost` over the messages of tensorflow's event.proto:
//! the framing and checksums of every record, the first event's
//! `file_version`, each session's `SessionLog` START, the tags, steps and
//! values against `episodes.csv`, `eval.csv` and `metrics.jsonl`, and a
//! killed run resumed: after TensorBoard's purge at the START, the same
//! series as an uninterrupted run's. The Python suite
//! (dac-py/tests/python/test_tensorboard.py) reads them with the real
//! `tensorboard` package.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use crc::{CRC_32_ISCSI, Crc};
use dac_run::RunConfig;
use dac_run::run::tensorboard::proto::{Event, SessionStatus, event, summary};
use dac_run::run::training::{Hooks, train_with};
use dac_run::{Console, config::parse_override};
use prost::Message;

mod common;
use common::{dac, ok, scratch};

/// A tiny DAC run on pendulum (200-step episodes): 1200 agent steps, an
/// evaluation every 400, a metrics line every 50 gradient steps, a
/// checkpoint every 500.
fn config(extra: &[&str]) -> RunConfig {
    let mut o: Vec<_> = [
        "task=\"pendulum\"",
        "algo=\"dac\"",
        "threads=1",
        "trainer.total_steps=1200",
        "trainer.initial_steps=200",
        "trainer.eval_every=400",
        "trainer.eval_episodes=1",
        "trainer.replay_capacity=2000",
        "trainer.replay_ratio=1",
        "agent.common.actor_hidden=[16]",
        "agent.common.critic_hidden=[16]",
        "agent.common.batch_size=16",
        "metrics_every=50",
        "checkpoint_every=500",
    ]
    .iter()
    .map(|s| parse_override(s).unwrap())
    .collect();
    o.extend(extra.iter().map(|s| parse_override(s).unwrap()));
    RunConfig::resolve(None, &o).unwrap()
}

fn masked_crc(data: &[u8]) -> u32 {
    let crc = Crc::<u32>::new(&CRC_32_ISCSI).checksum(data);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// The events of one file, each record's two checksums checked.
fn decode(path: &Path) -> Vec<Event> {
    let bytes = fs::read(path).unwrap();
    let mut at = 0;
    let mut out = Vec::new();
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap());
    while at < bytes.len() {
        let len_bytes = &bytes[at..at + 8];
        assert_eq!(u32_at(at + 8), masked_crc(len_bytes), "length crc at {at}");
        let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
        let data = &bytes[at + 12..at + 12 + len];
        assert_eq!(u32_at(at + 12 + len), masked_crc(data), "data crc at {at}");
        out.push(Event::decode(data).unwrap());
        at += 12 + len + 4;
    }
    assert_eq!(at, bytes.len(), "{}", path.display());
    out
}

/// The run's event files in name order.
fn event_files(run: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = fs::read_dir(run.join("tensorboard"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files
}

/// Every scalar as (tag -> [(step, value)]) after TensorBoard's rule for a
/// `SessionLog` START at step s: what was read before it at steps >= s is
/// dropped (event_accumulator's `_Purge`).
type Series = BTreeMap<String, Vec<(i64, f32)>>;

fn series(files: &[PathBuf]) -> Series {
    let mut s = Series::new();
    for f in files {
        let events = decode(f);
        assert_eq!(
            events[0].what,
            Some(event::What::FileVersion("brain.Event:2".into())),
            "{}",
            f.display()
        );
        assert!(events[0].wall_time > 1e9);
        // The second event: the session's START.
        assert!(
            matches!(&events[1].what, Some(event::What::SessionLog(l))
                if l.status == SessionStatus::Start as i32),
            "{:?}",
            events[1]
        );
        for e in &events[1..] {
            match &e.what {
                Some(event::What::SessionLog(_)) => {
                    for v in s.values_mut() {
                        v.retain(|&(step, _)| step < e.step);
                    }
                }
                Some(event::What::Summary(sum)) => {
                    for v in &sum.value {
                        let Some(summary::value::Value::SimpleValue(x)) = v.value else {
                            panic!("{v:?}");
                        };
                        s.entry(v.tag.clone()).or_default().push((e.step, x));
                    }
                }
                other => panic!("unexpected event {other:?}"),
            }
        }
    }
    s
}

fn metrics_lines(run: &Path) -> Vec<serde_json::Value> {
    fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The series of `tag` as `metrics.jsonl` has it: `key` of each line
/// (divided by `div`) at its step, as f32.
fn from_metrics(lines: &[serde_json::Value], key: &str, div: f64) -> Vec<(i64, f32)> {
    lines
        .iter()
        .map(|l| {
            let x = l[key].as_f64().unwrap_or_else(|| panic!("{key} in {l}"));
            (l["step"].as_i64().unwrap(), (x / div) as f32)
        })
        .collect()
}

fn csv_rows(path: &Path) -> Vec<Vec<f64>> {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

#[test]
fn a_run_writes_cleanrl_and_own_tags_at_its_logs_steps() {
    let root = scratch("tb-fresh");
    let run = root.join("run");
    train_with(&run, config(&[]), Console::Quiet, Hooks::default()).unwrap();
    let files = event_files(&run);
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_str().unwrap().to_string();
    let rest = name.strip_prefix("events.out.tfevents.").unwrap();
    let (secs, host) = rest.split_once('.').unwrap();
    assert!(
        secs.parse::<u64>().unwrap() > 1_000_000_000 && !host.is_empty(),
        "{name}"
    );
    let events = decode(&files[0]);
    assert_eq!(events[1].step, 1, "a fresh run's START is at step 1");
    let s = series(&files);

    let episodes = csv_rows(&run.join("episodes.csv"));
    let want: Vec<(i64, f32)> = episodes
        .iter()
        .map(|r| (r[0] as i64, r[1] as f32))
        .collect();
    assert_eq!(want.len(), 6);
    assert_eq!(s["charts/episodic_return"], want);
    let lengths: Vec<(i64, f32)> = want.iter().map(|&(st, _)| (st, 200.0)).collect();
    assert_eq!(s["charts/episodic_length"], lengths);

    let evals = csv_rows(&run.join("eval.csv"));
    let want: Vec<(i64, f32)> = evals
        .iter()
        .map(|r| (r[0] as i64, *r.last().unwrap() as f32))
        .collect();
    assert_eq!(
        want.iter().map(|p| p.0).collect::<Vec<_>>(),
        [400, 800, 1200]
    );
    assert_eq!(s["eval/mean_return"], want);

    let lines = metrics_lines(&run);
    assert_eq!(lines.len(), 20, "1000 gradient steps / 50");
    let critics = 2.0;
    for (tag, key, div) in [
        ("losses/qf_loss", "critic_loss", critics),
        ("losses/qf1_values", "q_mean", 1.0),
        ("losses/q_spread", "q_spread", 1.0),
        ("losses/actor_loss", "actor_loss", 1.0),
        ("losses/alpha", "alpha", 1.0),
        ("losses/entropy", "entropy", 1.0),
        ("optimism/beta_ub", "beta_ub", 1.0),
        ("optimism/actor_loss", "optimistic_loss", 1.0),
        ("optimism/tau", "tau", 1.0),
        ("optimism/kl", "kl", 1.0),
        ("charts/updates", "update", 1.0),
    ] {
        assert_eq!(s[tag], from_metrics(&lines, key, div), "{tag}");
    }
    let steps: Vec<i64> = lines.iter().map(|l| l["step"].as_i64().unwrap()).collect();
    for tag in ["charts/SPS", "charts/train_seconds"] {
        assert_eq!(
            s[tag].iter().map(|p| p.0).collect::<Vec<_>>(),
            steps,
            "{tag}"
        );
        assert!(s[tag].iter().all(|p| p.1 > 0.0), "{tag}: {:?}", s[tag]);
    }
    assert!(
        s["charts/train_seconds"]
            .windows(2)
            .all(|w| w[0].1 <= w[1].1)
    );
    // No other tag: BRO's quantile loss is not a DAC run's.
    assert_eq!(s.len(), 16, "{:?}", s.keys().collect::<Vec<_>>());
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_killed_run_resumed_shows_the_uninterrupted_runs_series() {
    let root = scratch("tb-resume");
    let whole = root.join("whole");
    train_with(&whole, config(&[]), Console::Quiet, Hooks::default()).unwrap();
    // Killed at the evaluation of step 800, after the checkpoint at 500
    // (mid-episode): a panic ends the process's run as a kill would, its
    // events of steps 501-800 left in the first file.
    let cut = root.join("cut");
    killed_at_800(&cut);
    let orphaned = series(&event_files(&cut));
    assert_eq!(
        orphaned["eval/mean_return"].last().unwrap().0,
        800,
        "the first session wrote past its checkpoint"
    );
    dac_run::run::resume::resume(&cut, None, None, Console::Quiet).unwrap();
    let files = event_files(&cut);
    assert_eq!(files.len(), 2, "one file per session: {files:?}");
    assert_eq!(
        decode(&files[1])[1].step,
        501,
        "START after the checkpoint's step"
    );
    let (mut a, mut b) = (series(&event_files(&whole)), series(&files));
    // Timings differ; every other series is the uninterrupted run's.
    for s in [&mut a, &mut b] {
        s.remove("charts/SPS");
        s.remove("charts/train_seconds");
    }
    assert_eq!(a, b);
    // Without the purge the orphans would be there twice.
    let steps = |s: &Series| {
        s["charts/episodic_return"]
            .iter()
            .map(|p| p.0)
            .collect::<Vec<_>>()
    };
    assert_eq!(steps(&b), [200, 400, 600, 800, 1000, 1200]);
    fs::remove_dir_all(&root).unwrap();
}

/// Trains `config(&[])` into `dir` until the evaluation of step 800, where
/// it dies as a killed process would (its checkpoint is at step 500).
fn killed_at_800(dir: &Path) {
    let hooks = Hooks {
        on_eval: Some(Box::new(|r| {
            assert!(r.step < 800, "killed at step {}", r.step);
            Ok(())
        })),
        stop: None,
    };
    let died = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train_with(dir, config(&[]), Console::Quiet, hooks)
    }));
    assert!(died.is_err(), "the run should have died at step 800");
}

#[test]
fn a_resumed_run_may_turn_tensorboard_off() {
    let root = scratch("tb-toggle");
    let run = root.join("run");
    killed_at_800(&run);
    let toml = fs::read_to_string(run.join("config.toml")).unwrap();
    fs::write(
        run.join("config.toml"),
        format!("tensorboard = false\n{toml}"),
    )
    .unwrap();
    dac_run::run::resume::resume(&run, None, None, Console::Quiet).unwrap();
    assert_eq!(
        event_files(&run).len(),
        1,
        "no file for the resumed session"
    );
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn tensorboard_false_writes_no_event_file() {
    let root = scratch("tb-off");
    let run = root.join("run");
    ok(dac()
        .arg("train")
        .args(common::TINY)
        .args([
            "--steps",
            "400",
            "--plain",
            "--set",
            "tensorboard=false",
            "--run-dir",
        ])
        .arg(&run)
        .output()
        .unwrap());
    assert!(run.join("eval.csv").exists());
    assert!(!run.join("tensorboard").exists());
    assert!(
        fs::read_to_string(run.join("config.toml"))
            .unwrap()
            .contains("tensorboard = false")
    );
    let e = common::fails(
        dac()
            .arg("train")
            .args(common::TINY)
            .args(["--steps", "400", "--set", "tensorboard=2", "--run-dir"])
            .arg(root.join("bad"))
            .output()
            .unwrap(),
    );
    assert!(
        e.contains("`tensorboard` = 2") && e.contains("boolean"),
        "{e}"
    );
    fs::remove_dir_all(&root).unwrap();
}
