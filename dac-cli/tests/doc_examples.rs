//! Every `dac` command shown in docs/cli.md runs, in a tiny version: the
//! examples are read from the document itself (```sh blocks and `$ dac`
//! lines), so an example that stops working fails this test.
//!
//! Tiny means the same command with small budgets appended (the last
//! occurrence of a flag wins): few steps, small networks, one seed, one
//! evaluation episode, few bootstrap resamples. The files and directories an
//! example refers to are made first when no earlier example made them (a
//! config file, an interrupted run for `dac resume`).

mod common;

use std::fs;
use std::path::Path;
use std::process::Stdio;

use common::*;

/// The `dac ...` commands of a Markdown document, in order.
fn examples(md: &str) -> Vec<Vec<String>> {
    let (mut out, mut in_sh, mut pending) = (Vec::new(), false, String::new());
    for line in md.lines() {
        let t = line.trim();
        if t.starts_with("```") {
            in_sh = t == "```sh";
            continue;
        }
        let line = if in_sh {
            t
        } else if let Some(rest) = t.strip_prefix("$ ") {
            rest
        } else {
            continue;
        };
        pending.push_str(line.trim_end_matches('\\'));
        pending.push(' ');
        if line.ends_with('\\') {
            continue;
        }
        let w = words(&pending);
        pending.clear();
        if w.first().is_some_and(|c| c == "dac") {
            out.push(w);
        }
    }
    out
}

fn value_of<'a>(w: &'a [String], flag: &str) -> Option<&'a str> {
    w.iter()
        .position(|x| x == flag)
        .and_then(|i| w.get(i + 1))
        .map(String::as_str)
}

fn set_value(w: &mut [String], flag: &str, value: &str) {
    if let Some(i) = w.iter().position(|x| x == flag) {
        w[i + 1] = value.to_string();
    }
}

const BUDGET: [&str; 14] = [
    "--initial-steps",
    "100",
    "--eval-every",
    "200",
    "--eval-episodes",
    "1",
    "--hidden",
    "16,16",
    "--batch-size",
    "16",
    "--replay-ratio",
    "1",
    "--metrics-every",
    "50",
];

/// BroNets (BRO, and DAC's `dac-bronet` critic) take their shape from
/// `*_bronet`, not `--hidden` (which is refused for them): the budget's
/// `--hidden` becomes tiny BroNet shapes.
fn bronet_tiny(w: &mut Vec<String>) {
    let bro = value_of(w, "--algo") == Some("bro")
        || matches!(value_of(w, "--preset"), Some("bro" | "bro-fast"));
    let critic_only = value_of(w, "--preset") == Some("dac-bronet");
    if !(bro || critic_only) {
        return;
    }
    if let Some(i) = w.iter().rposition(|x| x == "--hidden") {
        w.drain(i..i + 2);
    }
    let shape = "{ width = 16, blocks = 1 }";
    let mut set = |kv: String| w.extend(["--set".to_string(), kv]);
    set(format!("agent.common.critic_bronet={shape}"));
    if bro {
        set(format!("agent.common.actor_bronet={shape}"));
        set(format!("agent.optimistic_bronet={shape}"));
        set("agent.quantiles=5".into());
    }
}

/// Leaves at `dir` a run of the same task and algorithm (pendulum DAC when
/// none is there) killed after its first checkpoint.
fn interrupted(cwd: &Path, dir: &str) {
    let path = cwd.join(dir);
    let config = fs::read_to_string(path.join("config.toml")).ok();
    let _ = fs::remove_dir_all(&path);
    let mut cmd = dac();
    cmd.current_dir(cwd).arg("train").args(BUDGET);
    match config {
        Some(text) => {
            let c = cwd.join("interrupted.toml");
            fs::write(&c, text).unwrap();
            cmd.arg("--config").arg(c);
        }
        None => {
            cmd.args(["--task", "pendulum"]);
        }
    }
    let mut child = cmd
        .args([
            "--steps",
            "3000",
            "--checkpoint-every",
            "100",
            "--run-dir",
            dir,
        ])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("a checkpoint", || {
        path.join("checkpoint.safetensors").exists()
    });
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!path.join("agent.safetensors").exists(), "{dir} finished");
}

/// Writes the config file an example names, unless it exists.
fn config(cwd: &Path, example: &[String]) {
    if let Some(c) = value_of(example, "--config")
        && !cwd.join(c).exists()
    {
        fs::write(cwd.join(c), "metrics_every = 100\n").unwrap();
    }
}

/// The tiny version of one example, after preparing what it refers to.
fn tiny(cwd: &Path, example: &[String]) -> Vec<String> {
    let mut w = example[1..].to_vec();
    match w[0].as_str() {
        "train" => {
            w.extend(BUDGET.map(String::from));
            bronet_tiny(&mut w);
            w.extend(["--steps", "400", "--plain"].map(String::from));
        }
        "sweep" => {
            w.extend(BUDGET.map(String::from));
            w.extend(["--steps", "200", "--seeds", "1"].map(String::from));
        }
        "resume" => {
            let dir = w[1].clone();
            interrupted(cwd, &dir);
            if let Some(ckpt) = value_of(&w, "--checkpoint") {
                let to = cwd.join(ckpt);
                fs::create_dir_all(to.parent().unwrap()).unwrap();
                fs::copy(cwd.join(&dir).join("checkpoint.safetensors"), to).unwrap();
            }
            set_value(&mut w, "--steps", "3400");
            w.push("--plain".into());
        }
        "eval" => set_value(&mut w, "--episodes", "1"),
        "render" => {
            // A tiny trained run of the task the path names, when no
            // earlier example made it.
            let dir = cwd.join(&w[1]);
            if !dir.join("config.toml").exists() {
                let task = if w[1].contains("cheetah") {
                    "cheetah-run"
                } else {
                    "walker-walk"
                };
                ok(dac()
                    .current_dir(cwd)
                    .args(["train", "--task", task])
                    .args(BUDGET)
                    .args(["--steps", "400", "--plain", "--run-dir", &w[1]])
                    .output()
                    .unwrap());
            }
            set_value(&mut w, "--episodes", "1");
            w.extend(["--max-steps", "3", "--width", "32", "--height", "24"].map(String::from));
        }
        "aggregate" => {
            set_value(&mut w, "--resamples", "200");
            w.extend(["--curve-resamples", "50"].map(String::from));
        }
        _ => {}
    }
    w
}

#[test]
fn every_example_of_docs_cli_md_runs() {
    let md = fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/cli.md")).unwrap();
    let all = examples(&md);
    let kinds: Vec<&str> = all.iter().map(|w| w[1].as_str()).collect();
    for k in [
        "tasks",
        "train",
        "resume",
        "eval",
        "render",
        "sweep",
        "aggregate",
        "plot",
    ] {
        assert!(
            kinds.contains(&k),
            "no `dac {k}` example found in {kinds:?}"
        );
    }
    let cwd = scratch("doc-examples");
    for example in &all {
        if matches!(example[1].as_str(), "train" | "sweep") {
            // The example as written must resolve to a valid run (the
            // tiny budget below would hide, e.g., a warm-up longer than
            // the run).
            config(&cwd, example);
            let out = dac()
                .current_dir(&cwd)
                .args(&example[1..])
                .arg("--dry-run")
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "docs/cli.md example `{}` is refused:\n{}",
                example.join(" "),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let args = tiny(&cwd, example);
        let out = dac().current_dir(&cwd).args(&args).output().unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            out.status.success(),
            "docs/cli.md example `{}` failed (tiny version: dac {}):\n{text}",
            example.join(" "),
            args.join(" ")
        );
    }
    fs::remove_dir_all(&cwd).unwrap();
}

#[test]
fn examples_are_found_with_continuations_quotes_and_comments() {
    let md = "x\n```sh\n# c\ndac train --a 1 \\\n    --b '{ k = \"v\" }'  # note\nls\n```\n\
              ```text\n$ dac tasks\ndac not-a-command\n```\n";
    assert_eq!(
        examples(md),
        [
            vec!["dac", "train", "--a", "1", "--b", "{ k = \"v\" }"],
            vec!["dac", "tasks"]
        ]
    );
}

/// The tiny copy of a sweep file of the repository: the same axes cut to
/// their first values (two arms, one task, one seed) and small budgets in
/// `[base]`, written to the same relative path under `cwd`.
fn tiny_sweep_file(cwd: &Path, file: &str) {
    let to = cwd.join(file);
    if to.exists() {
        return;
    }
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = fs::read_to_string(repo.join(file)).unwrap();
    let mut t: toml::Table = toml::from_str(&text).unwrap();
    let base = t
        .entry("base")
        .or_insert_with(|| toml::Value::Table(Default::default()))
        .as_table_mut()
        .unwrap();
    let tiny: toml::Table = toml::from_str(
        "metrics_every = 50\n[trainer]\ntotal_steps = 200\ninitial_steps = 100\n\
         eval_every = 100\neval_episodes = 1\nreplay_ratio = 1\n\
         [agent.common]\nactor_hidden = [16, 16]\ncritic_hidden = [16, 16]\nbatch_size = 16\n",
    )
    .unwrap();
    for (k, v) in tiny {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(v)) => b.extend(v),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
    fn cut(t: &mut toml::Table) {
        for (k, v) in t.iter_mut() {
            match v {
                toml::Value::Table(inner) => cut(inner),
                toml::Value::Array(a) => a.truncate(if k == "preset" { 2 } else { 1 }),
                _ => {}
            }
        }
    }
    let axes = t.get_mut("axes").unwrap().as_table_mut().unwrap();
    cut(axes);
    axes.insert("task".into(), toml::Value::from("cartpole-swingup"));
    axes.insert("seed".into(), toml::Value::from(1));
    fs::create_dir_all(to.parent().unwrap()).unwrap();
    fs::write(&to, toml::to_string(&t).unwrap()).unwrap();
}

/// The tiny version of a docs/cluster.md example (a sweep-file command).
fn tiny_cluster(cwd: &Path, example: &[String]) -> Vec<String> {
    let mut w = example[1..].to_vec();
    let file = w.iter().find(|x| x.ends_with(".toml")).unwrap().clone();
    tiny_sweep_file(cwd, &file);
    set_value(&mut w, "--index", "0");
    set_value(&mut w, "--only", "0");
    // No scheduler here: the script is written, not submitted
    // (dac-cli/tests/slurm_local.rs submits one to a real Slurm).
    w.retain(|x| x != "--submit");
    if w[0] == "aggregate" {
        // Aggregate what a sweep of the file has trained.
        let out = toml::from_str::<toml::Table>(&fs::read_to_string(cwd.join(&file)).unwrap())
            .unwrap()["out"]
            .as_str()
            .unwrap()
            .to_string();
        ok(dac()
            .current_dir(cwd)
            .args(["sweep", "run", &file])
            .output()
            .unwrap());
        set_value(&mut w, "--runs", &out);
        w.extend(["--resamples", "200", "--curve-resamples", "50"].map(String::from));
    }
    w
}

#[test]
fn every_example_of_docs_cluster_md_runs() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let md = fs::read_to_string(repo.join("docs/cluster.md")).unwrap();
    let all = examples(&md);
    let kinds: Vec<String> = all
        .iter()
        .map(|w| {
            if w[1] == "sweep" {
                format!("sweep {}", w[2])
            } else {
                w[1].clone()
            }
        })
        .collect();
    for k in [
        "sweep plan",
        "sweep run",
        "sweep status",
        "sweep slurm",
        "aggregate",
    ] {
        assert!(
            kinds.iter().any(|x| x == k),
            "no `dac {k}` example in docs/cluster.md: {kinds:?}"
        );
    }
    let cwd = scratch("doc-cluster");
    for example in &all {
        // The sweep file as written must resolve, every cell of it.
        let file = example.iter().find(|x| x.ends_with(".toml")).unwrap();
        let plan = dac()
            .current_dir(&repo)
            .args(["sweep", "plan", file])
            .output()
            .unwrap();
        assert!(
            plan.status.success(),
            "docs/cluster.md example `{}`: {file} is refused:\n{}",
            example.join(" "),
            String::from_utf8_lossy(&plan.stderr)
        );
        let args = tiny_cluster(&cwd, example);
        let out = dac().current_dir(&cwd).args(&args).output().unwrap();
        assert!(
            out.status.success(),
            "docs/cluster.md example `{}` failed (tiny version: dac {}):\n{}{}",
            example.join(" "),
            args.join(" "),
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    fs::remove_dir_all(&cwd).unwrap();
}
