//! `dac aggregate` never drops data silently: unusable run directories are
//! listed with the reason, counts per algorithm and task are printed,
//! `--strict` fails instead, and flags that would give NaN statistics are
//! refused before anything is written.

mod common;

use std::fs;

use common::*;

#[test]
fn excluded_runs_are_listed_with_reasons_and_bad_flags_refused() {
    let root = scratch("aggregate");
    let out = root.join("grid");
    ok(dac()
        .args([
            "sweep", "--algos", "dac", "--tasks", "pendulum", "--seeds", "4",
        ])
        .args(&TINY[2..])
        .args(["--steps", "400", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let seed = |s: u32| out.join(format!("dac/pendulum/seed{s}"));
    let mut eval = fs::read_to_string(seed(0).join("eval.csv")).unwrap();
    eval.push_str("600,oops,oops\n");
    fs::write(seed(0).join("eval.csv"), eval).unwrap();
    let summary = fs::read_to_string(seed(1).join("summary.json")).unwrap();
    fs::write(seed(1).join("summary.json"), &summary[..summary.len() / 2]).unwrap();
    fs::write(seed(2).join("summary.json"), "").unwrap();

    let agg = |extra: &[&str]| {
        dac()
            .arg("aggregate")
            .arg(&out)
            .args([
                "--normalizer",
                "1",
                "--resamples",
                "100",
                "--curve-resamples",
                "20",
            ])
            .args(extra)
            .output()
            .unwrap()
    };
    for (flags, says) in [
        (&["--normalizer", "0"][..], "--normalizer 0"),
        (&["--normalizer", "nan"][..], "--normalizer NaN"),
        (&["--resamples", "0"][..], "--resamples 0"),
        (&["--curve-resamples", "0"][..], "--curve-resamples 0"),
        (&["--strict"][..], "--strict"),
    ] {
        let e = fails(agg(flags));
        assert!(e.contains(says), "{flags:?}: {e}");
        assert!(!out.join("aggregate").exists(), "{flags:?} wrote output");
    }
    let text = ok(agg(&[]));
    assert!(text.contains("excluded 3 run directories"), "{text}");
    for (s, why) in [
        (0, "eval.csv line 4: mean \"oops\""),
        (1, "summary.json is unreadable"),
        (2, "summary.json is unreadable"),
    ] {
        let line = format!("{}: {why}", seed(s).display());
        assert!(text.contains(&line), "no `{line}` in\n{text}");
    }
    assert!(
        text.contains("aggregating 1 runs: dac/pendulum 1"),
        "{text}"
    );
    fs::remove_dir_all(&root).unwrap();
}

/// `--env-steps` puts the curves on environment steps: a run at action
/// repeat 3 evaluated at agent steps 200 and 400 appears at 600 and 1200,
/// and the aggregate records the axis (which `--plot` labels).
#[test]
fn env_steps_scale_each_run_by_its_action_repeat() {
    let root = scratch("aggregate-env-steps");
    let out = root.join("grid");
    ok(dac()
        .args([
            "sweep", "--algos", "sac", "--tasks", "pendulum", "--seeds", "1",
        ])
        .args(&TINY[2..])
        .args(["--steps", "400", "--action-repeat", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let steps_of = |flags: &[&str], name: &str| {
        let agg = root.join(name);
        ok(dac()
            .arg("aggregate")
            .arg(&out)
            .args([
                "--resamples",
                "50",
                "--curve-resamples",
                "10",
                "--plot",
                "--out",
            ])
            .arg(&agg)
            .args(flags)
            .output()
            .unwrap());
        let curves = fs::read_to_string(agg.join("curves.csv")).unwrap();
        let summary = fs::read_to_string(agg.join("summary.json")).unwrap();
        let steps: Vec<String> = curves
            .lines()
            .filter(|l| l.starts_with("sac,pendulum,mean,"))
            .map(|l| l.split(',').nth(3).unwrap().to_string())
            .collect();
        (steps, summary)
    };
    let (agent, summary) = steps_of(&[], "agent");
    assert_eq!(agent, ["200", "400"]);
    assert!(summary.contains("\"env_steps\": false"), "{summary}");
    let (env, summary) = steps_of(&["--env-steps"], "env");
    assert_eq!(env, ["600", "1200"]);
    assert!(summary.contains("\"env_steps\": true"), "{summary}");
    fs::remove_dir_all(&root).unwrap();
}
