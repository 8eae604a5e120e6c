//! The reproduction examples' scales, as docs/reproduction.md lists them:
//! `figure1a --tasks S --scale P --list` prints the planned cells of every
//! task set and scale without training (the tiny version of those commands;
//! the full ones are hours to weeks). The example binary is the one
//! `cargo test` builds next to this test.

use std::path::PathBuf;
use std::process::Command;

fn example(name: &str) -> PathBuf {
    // target/<profile>/deps/<this test> -> target/<profile>/examples/<name>
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap().join("examples");
    dir.join(name)
}

#[test]
fn every_figure1a_set_and_preset_plans_its_cells() {
    let bin = example("figure1a");
    assert!(bin.exists(), "{} not built", bin.display());
    for (set, tasks) in [("table2", 10), ("table3", 17), ("dog", 4)] {
        for preset in ["full", "two-hour", "tiny"] {
            let out = Command::new(&bin)
                .args(["--tasks", set, "--scale", preset, "--list"])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(
                out.status.success(),
                "{set}/{preset}: {text}{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let first = text.lines().next().unwrap_or_default();
            assert!(first.contains(&format!("scale {preset}")), "{first}");
            if preset == "full" {
                assert!(
                    first.contains(&format!("{tasks} tasks")),
                    "{set} full should cover {tasks} tasks: {first}"
                );
            }
        }
    }
    // An unknown set is refused, naming the allowed ones.
    let out = Command::new(&bin)
        .args(["--tasks", "nope", "--list"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("table3"), "{err}");
}

/// `figure4` and `figure1b` plan every scale with their arms; `figure1a`
/// takes any arms through `--algos`/`--presets`.
#[test]
fn figure4_figure1b_and_figure1a_arms_plan_their_cells() {
    for (name, arms, first_arm) in [
        ("figure4", 11, "dac, dac+plus-kl"),
        ("figure1b", 4, "sac+sr-sac"),
    ] {
        let bin = example(name);
        assert!(bin.exists(), "{} not built", bin.display());
        for preset in ["full", "two-hour", "tiny"] {
            let out = Command::new(&bin)
                .args(["--scale", preset, "--list"])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "{name}/{preset}: {text}");
            let first = text.lines().next().unwrap_or_default();
            assert!(first.contains(&format!("x {arms} arms")), "{first}");
            assert!(text.contains(&format!("arms: {first_arm}")), "{text}");
            if preset == "full" {
                assert!(first.contains("10 tasks x 10 seeds"), "{first}");
            }
        }
        let out = Command::new(&bin)
            .args(["--scale", "nope"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(String::from_utf8_lossy(&out.stderr).contains("two-hour"));
    }
    let out = Command::new(example("figure1a"))
        .args([
            "--scale",
            "tiny",
            "--algos",
            "dac",
            "--presets",
            "none,sr-dac,minus-pi",
            "--list",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("arms: dac, dac+sr-dac, dac+minus-pi"),
        "{text}"
    );
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dac-example-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Tiny networks for the given algorithms' tables, as `--override` flags.
fn tiny_networks(algos: &[&str]) -> Vec<String> {
    let mut a = Vec::new();
    for algo in algos {
        for net in ["actor_hidden", "critic_hidden"] {
            a.push("--override".to_string());
            a.push(format!("{algo}.common.{net}=[16,16]"));
        }
    }
    a
}

/// The docs' `figure1b --scale tiny`, end to end with 16-wide networks:
/// every SR- arm trains at replay ratio 15 with its reset inside the run
/// (SR-DAC with its two copies), and the aggregate and figure are written.
#[test]
fn figure1b_tiny_runs_the_high_replay_arms_with_their_resets() {
    let dir = scratch("figure1b");
    let out = Command::new(example("figure1b"))
        .args(["--scale", "tiny", "--resamples", "200", "--out"])
        .arg(&dir)
        .args(tiny_networks(&["sac", "dac", "oac", "top"]))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for arm in ["sac+sr-sac", "dac+sr-dac", "oac+sr-oac", "top+sr-top"] {
        let run = dir.join(arm).join("pendulum-swingup").join("seed0");
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(config.contains("replay_ratio = 15"), "{arm}: {config}");
        assert!(config.contains("reset_steps = [600]"), "{arm}: {config}");
        assert!(
            config.contains("actor_hidden = [16, 16]"),
            "{arm}: {config}"
        );
        let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
        assert!(summary.contains("\"complete\": true"), "{arm}: {summary}");
    }
    let dac =
        std::fs::read_to_string(dir.join("dac+sr-dac/pendulum-swingup/seed0/config.toml")).unwrap();
    assert!(dac.contains("steps = [450, 800]"), "{dac}");
    assert!(dir.join("figure1b.png").is_file());
    let agg = std::fs::read_to_string(dir.join("aggregate/aggregate.csv")).unwrap();
    assert!(
        agg.contains("dac+sr-dac") && agg.contains("top+sr-top"),
        "{agg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The docs' `figure4 --scale tiny`, end to end with 16-wide networks:
/// DAC and its ten ablations, each run with its own switch.
#[test]
fn figure4_tiny_runs_dac_and_its_ten_ablations() {
    let dir = scratch("figure4");
    let out = Command::new(example("figure4"))
        .args(["--scale", "tiny", "--resamples", "200", "--out"])
        .arg(&dir)
        .args(tiny_networks(&["dac"]))
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for (arm, switch) in [
        ("dac", "single_actor = false"),
        ("dac+plus-kl", "kl_on_conservative = true"),
        ("dac+minus-pi", "single_actor = true"),
        ("dac+plus-det", "deterministic_conservative = true"),
        ("dac+minus-kl", "kl_penalty = false"),
        ("dac+minus-tau", "adjust_kl_weight = false"),
        ("dac+minus-beta", "adjust_optimism = false"),
        ("dac+minus-tau-beta", "adjust_optimism = false"),
        ("dac+minus-copy", "kind = \"never\""),
        ("dac+minus-sigma", "std_multiplier = 1.0"),
        ("dac+minus-ln", "critic_layer_norm = false"),
    ] {
        let run = dir.join(arm).join("pendulum-swingup").join("seed0");
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(config.contains(switch), "{arm}: {config}");
        assert!(config.contains("replay_ratio = 3"), "{arm}: {config}");
        let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
        assert!(summary.contains("\"complete\": true"), "{arm}: {summary}");
    }
    assert!(dir.join("figure4.png").is_file());
    // App. G.1's scoring by default.
    assert!(
        text.contains("scores read at each arm's max-average step"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The docs' `figure3 --scale tiny`, end to end with 16-wide networks:
/// DAC on the three cheetah-run versions, and the dynamics figure drawn
/// from their metrics with one series per version.
#[test]
fn figure3_tiny_trains_three_cheetah_versions_and_draws_their_dynamics() {
    let bin = example("figure3");
    let listed = Command::new(&bin)
        .args(["--scale", "full", "--list"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&listed.stdout);
    assert!(
        text.contains("30 runs (3 tasks x 10 seeds x 1 arms)"),
        "{text}"
    );
    let dir = scratch("figure3");
    let out = Command::new(&bin)
        .args([
            "--scale",
            "tiny",
            "--resamples",
            "200",
            "--reward-scale",
            "5",
            "--out",
        ])
        .arg(&dir)
        .args(tiny_networks(&["dac"]))
        .args(["--override", "metrics_every=100"])
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(dir.join("figure3.png").is_file() && dir.join("figure3-returns.png").is_file());
    let csv = std::fs::read_to_string(dir.join("dynamics.csv")).unwrap();
    for task in [
        "dac,cheetah-run,beta_ub",
        "dac,cheetah-run@reward_scale=5,tau",
        "dac,cheetah-run@reward_noise=0.5,kl",
        "dac,cheetah-run,q_ratio",
    ] {
        assert!(csv.contains(task), "no {task} rows in dynamics.csv");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The docs' `figure2`, with fewer steps: the three panels and the grid's
/// numbers are written, every density and Q_sigma is finite and
/// non-negative, and a second run of the same seed writes the same bytes.
#[test]
fn figure2_draws_the_pendulum_panels_deterministically() {
    let bin = example("figure2");
    let run = |dir: &PathBuf| {
        let out = Command::new(&bin)
            .args(["--steps", "1200", "--out"])
            .arg(dir)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let (a, b) = (scratch("figure2-a"), scratch("figure2-b"));
    let text = run(&a);
    assert!(
        text.contains("mean Q_sigma at the samples' cells"),
        "{text}"
    );
    run(&b);
    let png = std::fs::read(a.join("figure2.png")).unwrap();
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    assert_eq!(width, 3 * 560, "three panels");
    assert_eq!(png, std::fs::read(b.join("figure2.png")).unwrap());
    let csv = std::fs::read_to_string(a.join("figure2.csv")).unwrap();
    assert_eq!(csv, std::fs::read_to_string(b.join("figure2.csv")).unwrap());
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 120 * 100);
    for r in rows {
        let v: Vec<f64> = r.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(v[2..].iter().all(|x| x.is_finite() && *x >= 0.0), "{r}");
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

/// The docs' `bro --scale tiny`, end to end with 16-wide networks: BRO
/// (Fast) runs at action repeat 1 and DAC and SAC at 2 for the same number
/// of environment steps (half as many agent steps), and the aggregate puts
/// every curve on environment steps, so that the arms share one x axis.
#[test]
fn bro_tiny_compares_the_arms_at_equal_environment_steps() {
    for preset in ["full", "two-hour", "tiny"] {
        let out = Command::new(example("bro"))
            .args(["--scale", preset, "--list"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{preset}: {text}");
        assert!(text.contains("x 3 arms"), "{text}");
        assert!(text.contains("arms: bro+bro-fast, dac, sac"), "{text}");
    }
    let out = Command::new(example("bro"))
        .args(["--scale", "nope"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("two-hour"));
    let dir = scratch("bro");
    let bronet = "{width=16,blocks=1}";
    let mut flags = tiny_networks(&["dac", "sac"]);
    for net in [
        "common.critic_bronet",
        "common.actor_bronet",
        "optimistic_bronet",
    ] {
        flags.push("--override".to_string());
        flags.push(format!("bro.{net}={bronet}"));
    }
    let out = Command::new(example("bro"))
        .args(["--scale", "tiny", "--resamples", "200", "--out"])
        .arg(&dir)
        .args(&flags)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    for (arm, repeat, steps, rr) in [
        ("bro+bro-fast", 1, 2000, 2),
        ("dac", 2, 1000, 3),
        ("sac", 2, 1000, 3),
    ] {
        let run = dir.join(arm).join("pendulum-swingup").join("seed0");
        let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
        assert!(
            config.contains(&format!("action_repeat = {repeat}\n")),
            "{arm}: {config}"
        );
        assert!(
            config.contains(&format!("total_steps = {steps}\n")),
            "{arm}: {config}"
        );
        assert!(
            config.contains(&format!("replay_ratio = {rr}\n")),
            "{arm}: {config}"
        );
        let eval = std::fs::read_to_string(run.join("eval.csv")).unwrap();
        let last = eval.lines().last().unwrap();
        assert!(last.starts_with(&format!("{steps},")), "{arm}: {eval}");
    }
    // Every arm's curve ends at 2,000 environment steps.
    let curves = std::fs::read_to_string(dir.join("aggregate").join("curves.csv")).unwrap();
    for arm in ["bro+bro-fast", "dac", "sac"] {
        let steps: Vec<&str> = curves
            .lines()
            .filter(|l| l.starts_with(&format!("{arm},pendulum-swingup,mean,")))
            .map(|l| l.split(',').nth(3).unwrap())
            .collect();
        assert_eq!(steps, ["1000", "2000"], "{arm}: {curves}");
    }
    let summary = std::fs::read_to_string(dir.join("aggregate").join("summary.json")).unwrap();
    assert!(summary.contains("\"env_steps\": true"), "{summary}");
    assert!(dir.join("bro.png").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The old spellings (`--preset` for the sizing, figure1a's `--set` for the
/// task set, figure3's numeric `--scale` for the reward scale) are errors
/// that name the new flag, never silently another meaning.
#[test]
fn old_flag_spellings_are_errors_that_name_the_new_ones() {
    let cases: &[(&str, &[&str], &str)] = &[
        (
            "figure1a",
            &["--preset", "tiny", "--list"],
            "--preset is now --scale",
        ),
        (
            "figure1a",
            &["--set", "table3", "--list"],
            "--set is now --tasks",
        ),
        (
            "figure1b",
            &["--preset", "tiny", "--list"],
            "--preset is now --scale",
        ),
        (
            "figure3",
            &["--preset", "tiny", "--list"],
            "--preset is now --scale",
        ),
        ("figure3", &["--scale", "10", "--list"], "--reward-scale"),
        (
            "figure4",
            &["--preset", "tiny", "--list"],
            "--preset is now --scale",
        ),
        (
            "bro",
            &["--preset", "tiny", "--list"],
            "--preset is now --scale",
        ),
    ];
    for (name, args, says) in cases {
        let out = Command::new(example(name)).args(*args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name} {args:?}: {err}");
        assert!(
            err.contains(says),
            "{name} {args:?} should say {says:?}: {err}"
        );
        assert!(out.stdout.is_empty(), "{name} {args:?} planned something");
    }
}
