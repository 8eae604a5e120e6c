//! Sweep files end to end: `dac sweep plan|run|status|slurm FILE`,
//! `dac aggregate FILE`, and preemption by real signals (SIGUSR1, SIGTERM)
//! with a bit-identical resume.

mod common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use common::{dac, fails, ok, scratch, wait_for};

/// A tiny DAC/SAC x cartpole x 2 seeds grid; `steps` agent steps per cell.
fn sweep_file(dir: &Path, steps: u64) -> PathBuf {
    let text = format!(
        "out = \"runs\"\n\
         [base]\n\
         trainer.total_steps = {steps}\n\
         trainer.initial_steps = 100\n\
         trainer.eval_every = 1000\n\
         trainer.eval_episodes = 1\n\
         checkpoint_every = 500\n\
         metrics_every = 50\n\
         agent.common.actor_hidden = [16, 16]\n\
         agent.common.critic_hidden = [16, 16]\n\
         agent.common.batch_size = 16\n\
         [axes]\n\
         algo = [\"dac\", \"sac\"]\n\
         task = [\"cartpole-swingup\"]\n\
         seed = 2\n"
    );
    let p = dir.join("grid.toml");
    fs::write(&p, text).unwrap();
    p
}

fn sweep(cwd: &Path, args: &[&str]) -> Command {
    let mut c = dac();
    c.current_dir(cwd).arg("sweep").args(args);
    c
}

/// The run directory of cell `i` (from `dac sweep plan`'s table).
fn cell_dir(cwd: &Path, file: &Path, out: &str, i: usize) -> PathBuf {
    let plan = ok(sweep(cwd, &["plan"])
        .arg(file)
        .args(["--out", out])
        .output()
        .unwrap());
    let line = plan
        .lines()
        .find(|l| l.split_whitespace().next() == Some(&i.to_string()))
        .unwrap_or_else(|| panic!("no cell {i} in the plan:\n{plan}"));
    cwd.join(line.split_whitespace().last().unwrap())
}

/// The files a run writes that must be equal bit for bit between equal runs
/// (not summary.json, which holds wall-clock times and the resume count).
const OUTPUTS: [&str; 5] = [
    "config.toml",
    "eval.csv",
    "episodes.csv",
    "metrics.jsonl",
    "agent.safetensors",
];

fn assert_same_outputs(a: &Path, b: &Path) {
    for f in OUTPUTS {
        let (x, y) = (fs::read(a.join(f)).unwrap(), fs::read(b.join(f)).unwrap());
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: kill sends a signal to a child this test spawned.
    assert_eq!(unsafe { libc::kill(pid as i32, sig) }, 0);
}

/// Starts `args`, waits until `dir` has trained past its warm-up (its
/// metrics log has a line), runs `while_running`, sends `sig`, and returns
/// the exit status.
fn interrupt(
    cwd: &Path,
    args: &[&str],
    dir: &Path,
    sig: i32,
    while_running: impl FnOnce(),
) -> std::process::ExitStatus {
    let mut child = sweep(cwd, args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let metrics = dir.join("metrics.jsonl");
    wait_for("the cell to start learning", || {
        fs::metadata(&metrics).is_ok_and(|m| m.len() > 0)
    });
    while_running();
    signal(child.id(), sig);
    child.wait().unwrap()
}

#[test]
fn sigusr1_checkpoints_exits_75_and_the_rerun_ends_bit_identical() {
    let d = scratch("sweepfile-usr1");
    let file = sweep_file(&d, 6000);
    let f = file.to_str().unwrap();
    let cell = cell_dir(&d, &file, "a", 2);
    let status = interrupt(
        &d,
        &["run", f, "--out", "a", "--index", "2"],
        &cell,
        libc::SIGUSR1,
        || {
            let st = ok(sweep(&d, &["status", f, "--out", "a"]).output().unwrap());
            assert!(st.contains("running           1: 2"), "{st}");
        },
    );
    assert_eq!(status.code(), Some(75), "the requeue status after SIGUSR1");
    let s = summary(&cell);
    let step = s["steps"].as_u64().unwrap();
    assert!(!s["complete"].as_bool().unwrap());
    assert!(
        step > 100 && step < 6000,
        "stopped at step {step}: not mid-run"
    );
    assert!(cell.join("checkpoint.safetensors").exists());
    let st = ok(sweep(&d, &["status", f, "--out", "a"]).output().unwrap());
    assert!(st.contains("interrupted       1: 2"), "{st}");
    assert!(st.contains("resubmit: 0-3"), "{st}");
    // The same command again resumes the cell from its checkpoint.
    let out = ok(sweep(&d, &["run", f, "--out", "a", "--index", "2"])
        .output()
        .unwrap());
    assert!(out.contains("done"), "{out}");
    let s = summary(&cell);
    assert!(s["complete"].as_bool().unwrap());
    assert_eq!(s["resumes"].as_u64(), Some(1));
    // An uninterrupted run of the same cell elsewhere.
    ok(sweep(&d, &["run", f, "--out", "b", "--index", "2"])
        .output()
        .unwrap());
    assert_same_outputs(&cell, &cell_dir(&d, &file, "b", 2));
    fs::remove_dir_all(&d).unwrap();
}

#[test]
fn sigterm_stops_a_worker_pool_and_the_next_sweep_resumes_it_exactly() {
    let d = scratch("sweepfile-term");
    let file = sweep_file(&d, 4000);
    let f = file.to_str().unwrap();
    let first = cell_dir(&d, &file, "a", 0);
    let status = interrupt(
        &d,
        &["run", f, "--out", "a", "--workers", "2"],
        &first,
        libc::SIGTERM,
        || {},
    );
    assert_eq!(status.code(), Some(75), "the requeue status after SIGTERM");
    let st = ok(sweep(&d, &["status", f, "--out", "a"]).output().unwrap());
    assert!(!st.contains("complete          4"), "{st}");
    assert!(st.contains("interrupted"), "{st}");
    // The rest, then the whole grid uninterrupted, elsewhere.
    ok(sweep(&d, &["run", f, "--out", "a", "--workers", "2"])
        .output()
        .unwrap());
    ok(sweep(&d, &["run", f, "--out", "b", "--shard", "0/2"])
        .output()
        .unwrap());
    ok(sweep(&d, &["run", f, "--out", "b", "--shard", "1/2"])
        .output()
        .unwrap());
    assert!(summary(&first)["resumes"].as_u64().unwrap() >= 1);
    // `threads = "auto"` (the default): two workers share the cores, one
    // worker gets them all.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    for i in 0..4 {
        let (a, b) = (cell_dir(&d, &file, "a", i), cell_dir(&d, &file, "b", i));
        assert_eq!(summary(&a)["threads"].as_u64(), Some((cores / 2).max(1)));
        assert_eq!(summary(&b)["threads"].as_u64(), Some(cores));
        assert_same_outputs(&a, &b);
    }
    // A complete grid is skipped, not retrained.
    let again = ok(sweep(&d, &["run", f, "--out", "b"]).output().unwrap());
    assert!(again.contains("4 skipped"), "{again}");
    fs::remove_dir_all(&d).unwrap();
}

#[test]
fn plan_lists_cells_keyed_by_config_and_aggregate_groups_by_axis() {
    let d = scratch("sweepfile-plan");
    let text = "out = \"runs\"\n[base]\ntrainer.total_steps = 300\ntrainer.initial_steps = 100\n\
        trainer.eval_every = 150\ntrainer.eval_episodes = 1\nagent.common.actor_hidden = [16]\n\
        agent.common.critic_hidden = [16]\nagent.common.batch_size = 16\n\
        [axes]\nalgo = [\"dac\"]\ntask = [\"pendulum\", \"cartpole-swingup\"]\nseed = [0]\n\
        dac.target_kl = [0.1, 1.0]\n";
    let file = d.join("kl.toml");
    fs::write(&file, text).unwrap();
    let f = file.to_str().unwrap();
    let plan = ok(sweep(&d, &["plan", f]).output().unwrap());
    assert!(
        plan.starts_with("4 cells (1 arm x 2 dac.target_kl x 2 task x 1 seed)"),
        "{plan}"
    );
    assert!(
        plan.contains("runs/dac/dac.target_kl=1.0/cartpole-swingup/seed0-"),
        "{plan}"
    );
    // Only two cells run: aggregate reports the others by index.
    ok(sweep(&d, &["run", f, "--index", "0,2"]).output().unwrap());
    let agg = ok(dac()
        .current_dir(&d)
        .args(["aggregate", f, "--by", "dac.target_kl", "--resamples", "50"])
        .args(["--curve-resamples", "20"])
        .output()
        .unwrap());
    assert!(
        agg.contains("2 of 4 cells not aggregated, by index: 1,3"),
        "{agg}"
    );
    let rows = fs::read_to_string(d.join("runs/aggregate/aggregate.csv")).unwrap();
    assert!(rows.contains("dac.target_kl=0.1,iqm"), "{rows}");
    assert!(rows.contains("dac.target_kl=1.0,iqm"), "{rows}");
    let strict = fails(
        dac()
            .current_dir(&d)
            .args(["aggregate", f, "--strict", "--resamples", "50"])
            .output()
            .unwrap(),
    );
    assert!(strict.contains("cell 1: missing"), "{strict}");
    let bad = fails(
        dac()
            .current_dir(&d)
            .args(["aggregate", f, "--by", "dac.nope"])
            .output()
            .unwrap(),
    );
    assert!(
        bad.contains("dac.target_kl") && bad.contains("dac.nope"),
        "{bad}"
    );
    // A changed base config names new directories: old results never mix.
    fs::write(
        &file,
        text.replace("total_steps = 300", "total_steps = 301"),
    )
    .unwrap();
    let st = ok(sweep(&d, &["status", f]).output().unwrap());
    assert!(st.contains("missing           4: 0-3"), "{st}");
    fs::remove_dir_all(&d).unwrap();
}

// One scenario: one sweep file's array script written, checked, run by bash, then made stale.
#[test]
fn slurm_writes_an_array_script_and_submit_needs_sbatch() {
    let d = scratch("sweepfile-slurm");
    let file = sweep_file(&d, 300);
    let f = file.to_str().unwrap();
    let args = [
        "slurm",
        f,
        "--partition",
        "p1",
        "--time",
        "01:00:00",
        "--cpus-per-task",
        "4",
        "--mem",
        "2G",
        "--max-concurrent",
        "3",
        "--cells-per-task",
        "3",
        "--account",
        "acc",
        "--extra",
        "--qos=long",
    ];
    ok(sweep(&d, &args).output().unwrap());
    let s = fs::read_to_string(d.join("runs/slurm/sweep.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-1%3",
        "#SBATCH --cpus-per-task=4",
        "#SBATCH --time=01:00:00",
        "#SBATCH --mem=2G",
        "#SBATCH --partition=p1",
        "#SBATCH --account=acc",
        "#SBATCH --qos=long",
        "#SBATCH --requeue",
        "#SBATCH --signal=B:USR1@120",
        "REQUEUE=75",
        "PER_TASK=3",
    ] {
        assert!(s.lines().any(|l| l == line), "no {line:?} in\n{s}");
    }
    assert_eq!(
        s.matches("/runs/dac/cartpole-swingup/seed").count(),
        2,
        "{s}"
    );
    // bash accepts it.
    let n = Command::new("bash")
        .arg("-n")
        .arg(d.join("runs/slurm/sweep.sbatch"))
        .status();
    assert!(n.unwrap().success());
    let only = ok(
        sweep(&d, &["slurm", f, "--only", "3", "--script", "x.sbatch"])
            .output()
            .unwrap(),
    );
    assert!(only.contains("1 array tasks"), "{only}");
    assert!(
        fs::read_to_string(d.join("x.sbatch"))
            .unwrap()
            .contains("--array=3\n")
    );
    let e = fails(
        sweep(&d, &["slurm", f, "--submit"])
            .env("PATH", d.join("empty"))
            .output()
            .unwrap(),
    );
    assert!(e.contains("sbatch is not on the PATH"), "{e}");
    let e = fails(
        sweep(&d, &["slurm", f, "--cpus-per-task", "0"])
            .output()
            .unwrap(),
    );
    assert!(e.contains("--cpus-per-task 0"), "{e}");
    // A script run against an edited sweep file refuses to run its indices.
    let plan = s.lines().find_map(|l| l.strip_prefix("PLAN=")).unwrap();
    fs::write(
        &file,
        fs::read_to_string(&file)
            .unwrap()
            .replace("seed = 2", "seed = 3"),
    )
    .unwrap();
    let e = fails(
        sweep(&d, &["run", f, "--index", "0", "--plan", plan])
            .output()
            .unwrap(),
    );
    assert!(e.contains("no longer has the plan"), "{e}");
    fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_example_sweep_files_have_the_papers_grids() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (file, head) in [
        ("figure4.toml", "1100 cells (11 arm x 10 task x 10 seed)"),
        (
            "figure5-kl.toml",
            "400 cells (1 arm x 4 dac.target_kl x 10 task x 10 seed)",
        ),
        (
            "figure5-sigma.toml",
            "500 cells (1 arm x 5 dac.std_multiplier x 10 task x 10 seed)",
        ),
        (
            "figure5-copy.toml",
            "500 cells (1 arm x 5 dac.copy_schedule x 10 task x 10 seed)",
        ),
    ] {
        let plan = ok(dac()
            .current_dir(&repo)
            .args(["sweep", "plan"])
            .arg(Path::new("examples/sweeps").join(file))
            .output()
            .unwrap());
        assert!(
            plan.starts_with(head),
            "{file}: {}",
            plan.lines().next().unwrap()
        );
    }
    // The Figure 4 arms are DAC's defaults and the ten ablation presets.
    let plan = ok(dac()
        .current_dir(&repo)
        .args(["sweep", "plan", "examples/sweeps/figure4.toml"])
        .output()
        .unwrap());
    for arm in [
        "dac ",
        "dac+plus-kl",
        "dac+minus-pi",
        "dac+minus-kl",
        "dac+plus-det",
        "dac+minus-tau ",
        "dac+minus-beta",
        "dac+minus-tau-beta",
        "dac+minus-copy",
        "dac+minus-sigma",
        "dac+minus-ln",
    ] {
        assert!(plan.contains(arm), "no arm {arm:?}");
    }
}
