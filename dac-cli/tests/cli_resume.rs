//! The `dac` binary end to end: a training process killed with SIGKILL and
//! resumed ends with the same parameters and logs, bit for bit, as an
//! uninterrupted run; corrupt, truncated and mismatched checkpoints are
//! refused with an error saying which.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn dac() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dac"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-cli-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    fs::create_dir_all(&d).unwrap();
    d
}

/// Small pendulum DAC run: ~2-4 s, a checkpoint every 1050 steps
/// (pendulum episodes are 200 steps, so most checkpoints are mid-episode).
fn train_args(dir: &Path, extra: &[&str]) -> Vec<String> {
    let mut a: Vec<String> = [
        "train",
        "--task",
        "pendulum",
        "--algo",
        "dac",
        "--steps",
        "8000",
        "--initial-steps",
        "400",
        "--replay-ratio",
        "2",
        "--eval-every",
        "800",
        "--eval-episodes",
        "2",
        "--hidden",
        "48,48",
        "--batch-size",
        "32",
        "--checkpoint-every",
        "1050",
        "--metrics-every",
        "50",
        "--plain",
        "--set",
        "trainer.replay_capacity=5000",
        "--run-dir",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    a.push(dir.display().to_string());
    if !extra.contains(&"algo=sac") {
        // Exercise DAC's copy of the conservative actor inside the run.
        a.push("--set".into());
        a.push("dac.copy_schedule={ kind = \"every\", every = 3000 }".into());
    }
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

fn ok(out: Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "dac failed:\n{text}");
    text
}

fn fails(out: Output) -> String {
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!out.status.success(), "dac should have failed:\n{text}");
    text
}

const FILES: [&str; 4] = [
    "agent.safetensors",
    "eval.csv",
    "metrics.jsonl",
    "episodes.csv",
];

/// Starts `dac` with `args` (a run into `cut`), waits for its second
/// checkpoint (which replaces the first atomically) and SIGKILLs it mid-run.
fn kill_after_two_checkpoints(args: Vec<String>, cut: &Path) {
    let mut child = dac()
        .args(args)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the second checkpoint (it replaces the first atomically),
    // then kill the process mid-run.
    let ckpt = cut.join("checkpoint.safetensors");
    let start = Instant::now();
    let mut seen = 0;
    let mut last_len = None;
    while seen < 2 {
        if let Ok(m) = fs::metadata(&ckpt) {
            let stamp = m.modified().ok();
            if last_len != Some(stamp) {
                seen += 1;
                last_len = Some(stamp);
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no checkpoint appeared"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it could be killed; make it longer"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(150));
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(!status.success());
    assert!(
        !cut.join("summary.json").exists()
            || !fs::read_to_string(cut.join("summary.json"))
                .unwrap()
                .contains("\"complete\": true"),
        "the run finished before the kill"
    );
    assert!(
        !cut.join("agent.safetensors").exists(),
        "the run finished before the kill"
    );
}

// One scenario end to end: train, SIGKILL, resume, compare; its steps share the run directories.
#[test]
fn sigkill_then_resume_equals_an_uninterrupted_run() {
    let root = scratch("resume");
    let whole = root.join("whole");
    ok(dac().args(train_args(&whole, &[])).output().unwrap());

    let cut = root.join("cut");
    kill_after_two_checkpoints(train_args(&cut, &[]), &cut);

    let text = ok(dac()
        .args(["resume", cut.to_str().unwrap(), "--plain"])
        .output()
        .unwrap());
    assert!(text.contains("resuming dac on pendulum at step"), "{text}");
    for f in FILES {
        let a = fs::read(whole.join(f)).unwrap();
        let b = fs::read(cut.join(f)).unwrap();
        assert!(
            a == b,
            "{f} differs between the uninterrupted and the resumed run"
        );
    }
    let summary = fs::read_to_string(cut.join("summary.json")).unwrap();
    assert!(summary.contains("\"complete\": true") && summary.contains("\"resumes\": 1"));
    // A complete run is not resumed again; the checkpoint was removed.
    assert!(!cut.join("checkpoint.safetensors").exists());
    let e = fails(
        dac()
            .args(["resume", cut.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert!(e.contains("already complete"), "{e}");

    // The saved agent evaluates.
    let text = ok(dac()
        .args(["eval", whole.to_str().unwrap(), "--episodes", "2"])
        .output()
        .unwrap());
    assert!(text.contains("mean return"), "{text}");
    fs::remove_dir_all(&root).unwrap();
}

/// A run that keeps its final checkpoint, for the refusal tests.
fn kept(root: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let dir = root.join(name);
    let mut args = train_args(&dir, extra);
    for (i, a) in args.clone().iter().enumerate() {
        if a == "--steps" {
            args[i + 1] = "1200".into();
        }
    }
    args.extend(["--set".into(), "keep_checkpoint=true".into()]);
    ok(dac().args(args).output().unwrap());
    assert!(dir.join("checkpoint.safetensors").exists());
    dir
}

fn resume_with(dir: &Path, ckpt: &Path) -> String {
    fails(
        dac()
            .args([
                "resume",
                dir.to_str().unwrap(),
                "--checkpoint",
                ckpt.to_str().unwrap(),
            ])
            .output()
            .unwrap(),
    )
}

#[test]
fn bad_checkpoints_are_refused_naming_why() {
    let root = scratch("refuse");
    let dac_run = kept(&root, "dac", &[]);
    let ckpt = dac_run.join("checkpoint.safetensors");
    let bytes = fs::read(&ckpt).unwrap();

    // Truncated.
    let t = root.join("truncated.safetensors");
    fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
    let e = resume_with(&dac_run, &t);
    assert!(e.contains("corrupt or truncated"), "{e}");
    // Corrupt: one flipped bit in the tensor data still parses.
    let c = root.join("corrupt.safetensors");
    let mut flipped = bytes.clone();
    let n = flipped.len();
    flipped[n - 100] ^= 0x10;
    fs::write(&c, &flipped).unwrap();
    let e = resume_with(&dac_run, &c);
    assert!(e.contains("checksum"), "{e}");
    // Not a checkpoint at all.
    let g = root.join("garbage.safetensors");
    fs::write(&g, b"hello").unwrap();
    let e = resume_with(&dac_run, &g);
    assert!(e.contains("corrupt or truncated"), "{e}");

    // Other algorithm.
    let sac_run = kept(&root, "sac", &["--set", "algo=sac"]);
    let e = resume_with(&sac_run, &ckpt);
    assert!(e.contains("algorithm dac") && e.contains("sac"), "{e}");
    // Other network layout (hidden widths).
    let narrow = kept(&root, "narrow", &["--hidden", "16,16"]);
    let e = resume_with(&narrow, &ckpt);
    assert!(
        e.contains("`dac.common.actor_hidden` [48, 48] -> [16, 16]"),
        "{e}"
    );
    // Other task: DMC pendulum-swingup has the gym pendulum's sizes (3, 1),
    // so only the task name tells them apart. Needs the DMC models.
    if dac_env::make("pendulum-swingup", 0).is_ok() {
        let dmc = kept(
            &root,
            "dmc",
            &["--set", "task=pendulum-swingup", "--set", "action_repeat=1"],
        );
        let e = resume_with(&dmc, &ckpt);
        assert!(
            e.contains("task pendulum") && e.contains("pendulum-swingup"),
            "{e}"
        );
    }
    // The run directory's own checkpoint still resumes after all that.
    let e = fails(
        dac()
            .args(["resume", dac_run.to_str().unwrap()])
            .output()
            .unwrap(),
    );
    assert!(e.contains("already complete"), "{e}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn config_errors_name_the_key() {
    let root = scratch("config");
    let cfg = root.join("bad.toml");
    fs::write(&cfg, "task = \"pendulum\"\n[trainer]\nreplay_rato = 3\n").unwrap();
    let e = fails(
        dac()
            .args(["train", "--config", cfg.to_str().unwrap(), "--run-dir"])
            .arg(root.join("x"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("replay_rato"), "{e}");
    let e = fails(
        dac()
            .args([
                "train",
                "--task",
                "pendulum",
                "--set",
                "agent.common.discount=2",
                "--run-dir",
            ])
            .arg(root.join("y"))
            .output()
            .unwrap(),
    );
    assert!(
        e.contains("dac.common.discount") && e.contains("(0, 1]"),
        "{e}"
    );
    let out = ok(dac().arg("tasks").output().unwrap());
    assert!(out.contains("cheetah-run") && out.contains("17"), "{out}");
    fs::remove_dir_all(&root).unwrap();
}

fn mean_return(text: &str) -> f64 {
    let line = text
        .lines()
        .find(|l| l.starts_with("mean return"))
        .unwrap_or_else(|| panic!("no mean in {text}"));
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

#[test]
fn checkpoints_load_across_backends() {
    let root = scratch("backends");
    let faer = kept(&root, "faer", &[]);
    let candle = kept(&root, "candle", &["--backend", "candle"]);
    // A faer agent evaluated by candle and the other way round: the same
    // canonical tensors, so the same policy up to f32 rounding.
    for dir in [&faer, &candle] {
        let on = |b: &str| {
            mean_return(&ok(dac()
                .args(["eval", dir.to_str().unwrap(), "--episodes", "2"])
                .args(["--backend", b])
                .output()
                .unwrap()))
        };
        let (f, c) = (on("faer"), on("candle"));
        assert!(
            (f - c).abs() <= 1e-3 * f.abs().max(1.0),
            "faer {f} vs candle {c}"
        );
    }
    // A candle run continues from a faer checkpoint (with the faer run's
    // logs, which the checkpoint's log offsets refer to).
    for f in ["eval.csv", "metrics.jsonl", "episodes.csv"] {
        fs::copy(faer.join(f), candle.join(f)).unwrap();
    }
    let text = ok(dac()
        .args(["resume", candle.to_str().unwrap(), "--checkpoint"])
        .arg(faer.join("checkpoint.safetensors"))
        .output()
        .unwrap());
    assert!(text.contains("written by the faer backend"), "{text}");
    fs::remove_dir_all(&root).unwrap();
}

#[test]
fn sweep_skips_complete_runs_then_aggregates_and_plots() {
    let root = scratch("sweep");
    let out = root.join("grid");
    let args = [
        "sweep",
        "--algos",
        "dac,sac",
        "--tasks",
        "pendulum",
        "--seeds",
        "2",
        "--workers",
        "2",
        "--steps",
        "1200",
        "--initial-steps",
        "300",
        "--eval-every",
        "300",
        "--eval-episodes",
        "1",
        "--hidden",
        "16,16",
        "--batch-size",
        "16",
        "--replay-ratio",
        "1",
        "--out",
    ];
    let text = ok(dac().args(args).arg(&out).output().unwrap());
    assert!(text.contains("4 trained, 0 skipped"), "{text}");
    for algo in ["dac", "sac"] {
        for seed in 0..2 {
            let s =
                fs::read_to_string(out.join(format!("{algo}/pendulum/seed{seed}/summary.json")))
                    .unwrap();
            assert!(s.contains("\"complete\": true"), "{s}");
        }
    }
    let text = ok(dac().args(args).arg(&out).output().unwrap());
    assert!(text.contains("0 trained, 4 skipped"), "{text}");
    // A changed config for the same cells is refused.
    let mut changed = args.to_vec();
    changed[12] = "200"; // --initial-steps
    let e = fails(dac().args(&changed).arg(&out).output().unwrap());
    assert!(e.contains("another config"), "{e}");

    let text = ok(dac()
        .arg("aggregate")
        .arg(&out)
        .args(["--normalizer", "1", "--resamples", "500", "--plot"])
        .output()
        .unwrap());
    assert!(text.contains("max average performance"), "{text}");
    for f in [
        "curves.csv",
        "aggregate.csv",
        "per_task.csv",
        "scores.csv",
        "summary.json",
        "curves_pendulum.png",
        "curves_all_mean.png",
        "aggregate.png",
    ] {
        let p = out.join("aggregate").join(f);
        assert!(
            fs::metadata(&p).map(|m| m.len() > 100).unwrap_or(false),
            "{f}"
        );
    }
    let png = fs::read(out.join("aggregate/aggregate.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    fs::remove_dir_all(&root).unwrap();
}

/// CrossQ with DAC's optimistic actor (batch-renorm statistics, pi_o, the
/// adjusters) and SimbaV2 with its normalisers (their statistics and the
/// held transition) resume from a SIGKILL to the bytes of an uninterrupted
/// run.
#[test]
fn new_algorithms_resume_exactly_after_sigkill() {
    let root = scratch("resume-new");
    for (name, preset) in [("dac-crossq", "dac-crossq"), ("simbav2", "simbav2")] {
        let args = |dir: &Path| {
            // The pendulum run without DAC's copy schedule (the marker
            // `algo=sac` leaves it out, then goes), its algorithm and its
            // `--hidden` (these size their own networks).
            let mut a = train_args(dir, &["algo=sac"]);
            a.pop();
            for flag in ["--hidden", "--algo"] {
                let at = a.iter().position(|x| x == flag).unwrap();
                a.drain(at..at + 2);
            }
            a.push("--preset".into());
            a.push(preset.into());
            let sizes: &[&str] = if preset == "simbav2" {
                &[
                    "agent.actor.hidden=16",
                    "agent.critic.hidden=16",
                    "agent.bins=11",
                ]
            } else {
                &[
                    "agent.common.actor_hidden=[32, 32]",
                    "agent.common.critic_hidden=[32, 32]",
                ]
            };
            for s in sizes {
                a.push("--set".into());
                a.push(s.to_string());
            }
            a
        };
        let whole = root.join(format!("{name}-whole"));
        ok(dac().args(args(&whole)).output().unwrap());
        let cut = root.join(format!("{name}-cut"));
        kill_after_two_checkpoints(args(&cut), &cut);
        ok(dac()
            .args(["resume", cut.to_str().unwrap(), "--plain"])
            .output()
            .unwrap());
        for f in FILES {
            let (a, b) = (
                fs::read(whole.join(f)).unwrap(),
                fs::read(cut.join(f)).unwrap(),
            );
            assert!(
                a == b,
                "{name}: {f} differs between the uninterrupted and the resumed run"
            );
        }
    }
    fs::remove_dir_all(&root).unwrap();
}
