//! A sweep file on a real Slurm: a one-node cluster on this machine
//! (scripts/slurm-local.sh: Debian's slurmctld, slurmd and munge), the
//! sweep submitted as a job array with `dac sweep slurm --submit`, one
//! running array task requeued with `scontrol requeue` mid-run. Every cell
//! must complete, the requeued one bit-identical to a local run, and
//! `dac aggregate` over the Slurm results equal to the aggregate of the same
//! sweep run locally with `--workers`. The daemons this test started are
//! stopped at its end, pass or fail; every wait has a limit.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::{dac, ok, scratch};

const STEPS: u64 = 20_000;
const CELLS: usize = 8;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/slurm-local.sh")
}

fn slurm_conf() -> PathBuf {
    let d = std::env::var_os("DAC_SLURM_DIR").map_or("/tmp/dac-slurm".into(), PathBuf::from);
    d.join("slurm.conf")
}

/// Runs `cmd args` under `timeout secs`, with this cluster's SLURM_CONF.
fn run(secs: u64, cmd: &str, args: &[&str]) -> Output {
    Command::new("timeout")
        .arg(secs.to_string())
        .arg(cmd)
        .args(args)
        .env("SLURM_CONF", slurm_conf())
        .output()
        .unwrap_or_else(|e| panic!("running {cmd}: {e}"))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The cluster while the test runs: cancels the test's jobs and stops the
/// daemons it started when dropped (also on a panic).
struct Cluster {
    started: bool,
    job: Option<String>,
}

impl Cluster {
    fn up() -> Cluster {
        let st = text(&run(30, "bash", &[script().to_str().unwrap(), "status"]));
        let running = st.contains("slurmctld: running") && st.contains("slurmd: running");
        let out = run(600, "bash", &[script().to_str().unwrap(), "start"]);
        if !out.status.success() && !running {
            // Leave nothing behind of a half-started cluster.
            let _ = run(60, "bash", &[script().to_str().unwrap(), "stop"]);
        }
        assert!(
            out.status.success(),
            "scripts/slurm-local.sh start failed (status {:?}; 124 is its 600 s limit):\n{}",
            out.status.code(),
            text(&out)
        );
        Cluster {
            started: !running,
            job: None,
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if let Some(j) = &self.job {
            let _ = run(30, "scancel", &[j]);
            let t = Instant::now();
            while t.elapsed() < Duration::from_secs(60)
                && !text(&run(10, "squeue", &["-h", "-j", j])).trim().is_empty()
            {
                std::thread::sleep(Duration::from_millis(500));
            }
        }
        if self.started {
            let out = run(60, "bash", &[script().to_str().unwrap(), "stop"]);
            eprintln!("{}", text(&out));
        }
    }
}

/// Waits for `cond` at most `secs`, else panics naming `what` and `why()`.
fn wait(what: &str, secs: u64, mut cond: impl FnMut() -> bool, why: impl Fn() -> String) {
    let t = Instant::now();
    while !cond() {
        if t.elapsed() > Duration::from_secs(secs) {
            panic!("timed out after {secs} s waiting for {what}\n{}", why());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn sweep_file(dir: &Path) -> PathBuf {
    let text = format!(
        "out = \"runs\"\n\
         [base]\n\
         trainer.total_steps = {STEPS}\n\
         trainer.initial_steps = 500\n\
         trainer.eval_every = 5000\n\
         trainer.eval_episodes = 1\n\
         checkpoint_every = 1000\n\
         metrics_every = 100\n\
         agent.common.actor_hidden = [16, 16]\n\
         agent.common.critic_hidden = [16, 16]\n\
         agent.common.batch_size = 16\n\
         [axes]\n\
         algo = [\"dac\", \"sac\"]\n\
         task = [\"cartpole-swingup\", \"pendulum\"]\n\
         seed = 2\n"
    );
    let p = dir.join("grid.toml");
    fs::write(&p, text).unwrap();
    p
}

/// Cell run directories from `dac sweep plan`.
fn dirs(cwd: &Path, file: &str, out: &str) -> Vec<PathBuf> {
    let plan = ok(dac()
        .current_dir(cwd)
        .args(["sweep", "plan", file, "--out", out])
        .output()
        .unwrap());
    let d: Vec<PathBuf> = plan
        .lines()
        .skip(2)
        .map(|l| cwd.join(l.split_whitespace().last().unwrap()))
        .collect();
    assert_eq!(d.len(), CELLS, "{plan}");
    d
}

fn summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for e in fs::read_dir(dir).into_iter().flatten().flatten() {
        let n = e.file_name().to_string_lossy().to_string();
        if n.starts_with("slurm-") && n.ends_with(".log") {
            s += &fs::read_to_string(e.path()).unwrap_or_default();
        }
    }
    s
}

// One scenario end to end: submit, requeue two cells, finish, rerun locally, compare the bytes.
#[test]
fn a_sweep_runs_as_a_slurm_array_survives_a_requeue_and_equals_the_local_run() {
    let cluster = &mut Cluster::up();
    let d = scratch("slurm-local");
    let file = sweep_file(&d);
    let f = file.to_str().unwrap();
    let cells = dirs(&d, f, "slurm");
    let sub = ok(dac()
        .current_dir(&d)
        .args([
            "sweep",
            "slurm",
            f,
            "--out",
            "slurm",
            "--cpus-per-task",
            "1",
        ])
        .args(["--max-concurrent", "2", "--submit"])
        .env("SLURM_CONF", slurm_conf())
        .output()
        .unwrap());
    let job = sub
        .split("submitted job array ")
        .nth(1)
        .and_then(|s| s.split(';').next())
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|| panic!("no job id in:\n{sub}"));
    cluster.job = Some(job.clone());
    let queue = || text(&run(10, "squeue", &["-j", &job]));

    // A running cell on cartpole (a DMC task: its checkpoint lands
    // mid-episode) past its warm-up and well before its end. The first is
    // requeued by `scontrol requeue` (SIGTERM to the job); the second gets
    // what `--signal=B:USR1@120` sends before a time limit (SIGUSR1 to the
    // batch shell), so that the script itself must requeue it.
    let mut done: Vec<(usize, u64)> = Vec::new();
    for how in ["scontrol requeue", "SIGUSR1 to the batch shell"] {
        let mut target = None;
        wait(
            &format!("a running cartpole cell between 1000 and 10000 steps for {how}"),
            240,
            || {
                target = [0, 1, 4, 5].into_iter().find(|&i| {
                    !done.iter().any(|&(j, _)| j == i)
                        && summary(&cells[i]).is_some_and(|s| {
                            let st = s["steps"].as_u64().unwrap_or(0);
                            !s["complete"].as_bool().unwrap_or(true)
                                && (1000..=10_000).contains(&st)
                        })
                        && dac_run::run::lock::is_held(&cells[i])
                });
                target.is_some()
            },
            queue,
        );
        let i = target.unwrap();
        let task = format!("{job}_{i}");
        // scancel --batch retries while the job is in transition, and so
        // would signal the requeued run again once it starts: it runs in
        // the background, is ended as soon as the requeue is seen, and the
        // requeue is checked by its effects.
        let mut signal = None;
        if how == "scontrol requeue" {
            let r = run(30, "scontrol", &["requeue", &task]);
            assert!(r.status.success(), "{how} {task}: {}", text(&r));
        } else {
            signal = Some(
                Command::new("scancel")
                    .args(["--signal=USR1", "--batch", &task])
                    .env("SLURM_CONF", slurm_conf())
                    .spawn()
                    .unwrap(),
            );
        }
        wait(
            &format!("cell {i} to checkpoint after {how} and its task to be pending again"),
            60,
            || {
                let s = text(&run(10, "scontrol", &["show", "job", &task]));
                s.contains("JobState=PENDING") && s.contains("Restarts=1")
            },
            || {
                format!(
                    "{}\n{}",
                    text(&run(10, "scontrol", &["show", "job", &task])),
                    logs(&cells[i])
                )
            },
        );
        if let Some(mut c) = signal {
            let _ = c.kill();
            let _ = c.wait();
            // The script, not the scheduler, requeued this one.
            let log = logs(&cells[i]);
            assert!(
                log.contains("checkpointed on SIGUSR1; requeueing job")
                    && !log.contains("requeue refused"),
                "cell {i}: the batch script did not requeue itself:\n{log}"
            );
        }
        let mid = summary(&cells[i]).unwrap();
        let stopped = mid["steps"].as_u64().unwrap();
        assert!(
            !mid["complete"].as_bool().unwrap() && stopped < STEPS,
            "cell {i} was not stopped mid-run by {how}: {mid}"
        );
        // Slurm holds a requeued batch job for about two minutes before it
        // is eligible again; let it start now.
        let r = run(
            30,
            "scontrol",
            &["update", &format!("jobid={task}"), "StartTime=now"],
        );
        assert!(
            r.status.success(),
            "scontrol update StartTime=now: {}",
            text(&r)
        );
        done.push((i, stopped));
    }
    wait(
        "the job array to finish",
        300,
        || {
            text(&run(10, "squeue", &["-h", "-j", &job]))
                .trim()
                .is_empty()
        },
        queue,
    );
    cluster.job = None;

    let status = ok(dac()
        .current_dir(&d)
        .args(["sweep", "status", f, "--out", "slurm"])
        .output()
        .unwrap());
    assert!(status.contains("complete          8: 0-7"), "{status}");
    for &(i, _) in &done {
        let log = logs(&cells[i]);
        assert!(log.contains("checkpointed on SIG"), "cell {i}:\n{log}");
        assert!(log.contains("restart 1"), "cell {i}:\n{log}");
        let s = summary(&cells[i]).unwrap();
        assert_eq!(s["resumes"].as_u64(), Some(1), "cell {i}: {s}");
    }

    // The same sweep locally, on a worker pool: the same bytes (with the
    // threads the Slurm script passes, `--cpus-per-task` 1, so that
    // config.toml is the same too).
    ok(dac()
        .current_dir(&d)
        .args(["sweep", "run", f, "--out", "local", "--workers", "2"])
        .args(["--threads", "1"])
        .output()
        .unwrap());
    let local = dirs(&d, f, "local");
    for (a, b) in cells.iter().zip(&local) {
        for name in [
            "config.toml",
            "eval.csv",
            "episodes.csv",
            "metrics.jsonl",
            "agent.safetensors",
        ] {
            assert!(
                fs::read(a.join(name)).unwrap() == fs::read(b.join(name)).unwrap(),
                "{name} differs between {} and {} (requeued cells, step stopped at: {done:?})",
                a.display(),
                b.display()
            );
        }
    }
    for root in ["slurm", "local"] {
        ok(dac()
            .current_dir(&d)
            .args([
                "aggregate",
                f,
                "--runs",
                root,
                "--strict",
                "--resamples",
                "2000",
            ])
            .args(["--curve-resamples", "200"])
            .output()
            .unwrap());
    }
    for name in [
        "aggregate.csv",
        "per_task.csv",
        "curves.csv",
        "scores.csv",
        "summary.json",
    ] {
        let a = fs::read(d.join("slurm/aggregate").join(name)).unwrap();
        let b = fs::read(d.join("local/aggregate").join(name)).unwrap();
        assert!(
            a == b,
            "aggregate {name} differs between the Slurm and the local sweep"
        );
    }
    fs::remove_dir_all(&d).unwrap();
}
