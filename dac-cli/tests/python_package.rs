//! The Python package end to end: builds the dac_rs wheel into a virtual
//! environment (scripts/python-setup.sh, numpy, gymnasium, pytest and
//! tensorboard from PyPI) and runs dac-py/tests/python with pytest. First
//! it writes what the Python side must equal, computed here in Rust by the
//! libraries: trajectories of every task (`dac_env::make` plus dac-core's
//! `ActionRepeat`), and updates of every algorithm (dac-run's
//! `make_agent`) with their metrics and saved agent files. pytest gets
//! them and the `dac` binary through `DAC_PY_REFERENCE` and `DAC_BIN`, and
//! every test must run: a skipped test fails this one.

use std::path::{Path, PathBuf};
use std::process::Command;

use dac_core::env::Env;
use dac_core::replay::Batch;
use dac_core::{ActionRepeat, UpdateMetrics};
use dac_run::RunConfig;
use dac_run::run::checkpoint::{self, RunInfo};
use serde_json::{Value, json};
use toml::Value as T;

/// The agent the Python tests build: `Agent(algo, OBS, ACT, seed=SEED)`.
const OBS: usize = 5;
const ACT: usize = 2;
const SEED: u64 = 3;
const UPDATES: usize = 3;

fn target_dir() -> PathBuf {
    // .../target/release/dac -> .../target
    let bin = Path::new(env!("CARGO_BIN_EXE_dac"));
    bin.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf()
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A batch of exactly representable values (so numpy's float32 copy of
/// the JSON equals it bit for bit).
fn batch(n: usize) -> Batch {
    let mut b = Batch::new(n, OBS, ACT);
    for i in 0..n {
        for k in 0..OBS {
            b.obs[i * OBS + k] = ((i * 13 + k * 7) % 17) as f32 / 8.0 - 1.0;
            b.next_obs[i * OBS + k] = ((i * 11 + k * 5 + 3) % 17) as f32 / 8.0 - 1.0;
        }
        for k in 0..ACT {
            b.action[i * ACT + k] = ((i * 5 + k * 3) % 9) as f32 / 4.0 - 1.0;
        }
        b.reward[i] = (i % 7) as f32 / 4.0;
        b.mask[i] = if i % 10 == 0 { 0.0 } else { 1.0 };
    }
    b
}

/// Metrics with floats as their exact bits' decimal (JSON's f64 round
/// trip): the keys metrics.jsonl writes.
fn metrics_json(m: &UpdateMetrics) -> Value {
    serde_json::to_value(m).unwrap()
}

/// For every algorithm: `UPDATES` updates on one batch, their metrics, the
/// evaluation action on the batch's first observation, and the agent file
/// `Agent.save` must reproduce byte for byte.
fn write_agents(dir: &Path) {
    for algo in dac_run::Algo::all() {
        // The overrides dac_rs.Agent passes, in its order.
        let overrides = vec![
            ("algo".to_string(), T::String(algo.name().into())),
            ("backend".to_string(), T::String("faer".into())),
            ("threads".to_string(), T::Integer(1)),
            ("trainer.seed".to_string(), T::Integer(SEED as i64)),
        ];
        let config = RunConfig::resolve(None, &overrides).expect("config");
        let mut agent = dac_run::build::make_agent(&config, OBS, ACT).expect("agent");
        let b = batch(agent.batch_size());
        let metrics: Vec<Value> = (0..UPDATES)
            .map(|_| metrics_json(agent.update(&b)))
            .collect();
        let mut action = vec![0.0f32; ACT];
        agent.act(&b.obs[..OBS], &mut action);
        let info = RunInfo {
            task: config.task.clone(),
            algo: algo.name().to_string(),
            backend: "faer".into(),
            obs_dim: OBS,
            action_dim: ACT,
            metrics_bytes: 0,
            eval_bytes: 0,
            episodes_bytes: 0,
            updates: UPDATES as u64,
            train_seconds: 0.0,
            config: Some(config.to_toml()),
        };
        let file = dir.join(format!("{}.safetensors", algo.name()));
        checkpoint::save_agent(&file, &agent.export_state(), &info).expect("save");
        let record = json!({
            "algo": algo.name(), "obs_dim": OBS, "action_dim": ACT, "seed": SEED,
            "batch": {
                "obs": b.obs, "action": b.action, "reward": b.reward,
                "next_obs": b.next_obs, "mask": b.mask,
            },
            "metrics": metrics, "act": action, "file": file,
        });
        std::fs::write(
            dir.join(format!("{}.json", algo.name())),
            serde_json::to_string(&record).expect("json"),
        )
        .expect("write");
    }
}

/// For every task: an episode and a bit of the next at action repeat 2,
/// seed 7, actions from a fixed pattern (exact in f32).
fn write_envs(dir: &Path) {
    let mut tasks = vec!["pendulum", "cheetah-run@reward_scale=10"];
    tasks.extend(dac_env::task_names());
    for task in tasks {
        let base = dac_run::registry::current().make_env(task, 7).expect("env");
        let mut env = ActionRepeat::new(base, 2).expect("repeat");
        let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
        let steps = if task == "pendulum" { 210 } else { 520 };
        let mut obs = vec![0.0f32; o];
        env.reset(None, &mut obs).expect("reset");
        let mut rows = vec![obs.clone()];
        let (mut actions, mut rewards, mut terms, mut truncs) = (vec![], vec![], vec![], vec![]);
        for t in 0..steps {
            let action: Vec<f32> = (0..a)
                .map(|j| ((t * 7 + j * 3) % 11) as f32 / 5.0 - 1.0)
                .collect();
            let out = env.step(&action, &mut obs).expect("step");
            if out.done() {
                // The Python side resets here too (and records the reset obs
                // as the next row).
                rows.push(obs.clone());
                env.reset(None, &mut obs).expect("reset");
            }
            rows.push(obs.clone());
            actions.push(action);
            rewards.push(out.reward);
            terms.push(out.terminated);
            truncs.push(out.truncated);
        }
        let record = json!({
            "task": task, "seed": 7, "action_repeat": 2, "actions": actions, "obs": rows,
            "reward": rewards, "terminated": terms, "truncated": truncs,
        });
        let name = task.replace(['@', '='], "_");
        std::fs::write(
            dir.join(format!("env-{name}.json")),
            serde_json::to_string(&record).expect("json"),
        )
        .expect("write");
    }
}

fn run(cmd: &mut Command, what: &str) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{what}: {e}"));
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

#[test]
fn python_package_passes_its_tests() {
    let target = target_dir();
    let refs = target.join("python-reference");
    let _ = std::fs::remove_dir_all(&refs);
    std::fs::create_dir_all(refs.join("agents")).expect("mkdir");
    std::fs::create_dir_all(refs.join("envs")).expect("mkdir");
    write_agents(&refs.join("agents"));
    write_envs(&refs.join("envs"));

    let venv = target.join("python-venv");
    // The wheel is built in this build's own target directory: its crate
    // graph (same profile, same features) is already compiled, so maturin
    // compiles only pyo3, numpy and dac-py again.
    run(
        Command::new(root().join("scripts/python-setup.sh"))
            .arg("--test-hooks")
            .arg(&venv)
            .env("CARGO_TARGET_DIR", &target),
        "scripts/python-setup.sh",
    );
    let out = run(
        Command::new(venv.join("bin/python"))
            .args(["-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider"])
            .arg(root().join("dac-py/tests/python"))
            .env("DAC_BIN", env!("CARGO_BIN_EXE_dac"))
            .env("DAC_PY_REFERENCE", &refs)
            .current_dir(root()),
        "pytest dac-py/tests/python",
    );
    println!("{out}");
    assert!(
        !out.contains("skipped"),
        "every Python test must run here; pytest skipped some:\n{out}"
    );
}
