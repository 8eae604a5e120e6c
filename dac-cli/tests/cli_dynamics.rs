//! `dac plot --dynamics` (the paper's Figure 3): every run's metrics.jsonl
//! under a sweep root is averaged over seeds per (arm, task) into
//! dynamics.csv and drawn into dynamics.png; SAC, which has no adjusters,
//! contributes Q_sigma / Q_mu only.

mod common;

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use common::*;

/// `metric -> step -> value` of one run's metrics.jsonl, as logged.
fn logged(run: &Path, metric: &str) -> BTreeMap<u64, f64> {
    let text = fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    text.lines()
        .filter_map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            Some((v["step"].as_u64()?, v[metric].as_f64()?))
        })
        .collect()
}

// One scenario: one small grid trained; its dynamics drawn and checked against the runs' logs.
#[test]
fn dynamics_average_the_seeds_logged_values_and_draw_four_panels() {
    let root = scratch("dynamics");
    let out = root.join("grid");
    ok(dac()
        .args(["sweep", "--algos", "dac,sac", "--tasks", "pendulum"])
        .args(["--seeds", "2", "--workers", "2"])
        .args(&TINY[2..])
        .args(["--steps", "600", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    let text = ok(dac()
        .args(["plot", "--dynamics"])
        .arg(&out)
        .output()
        .unwrap());
    assert!(text.contains("dynamics.png"), "{text}");
    // A PNG of the figure's size (the IHDR chunk: width, height).
    let png = fs::read(out.join("dynamics.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let size = |at: usize| u32::from_be_bytes(png[at..at + 4].try_into().unwrap());
    assert_eq!((size(16), size(20)), (1400, 1000));

    let mut csv = csv::Reader::from_path(out.join("dynamics.csv")).unwrap();
    let rows: Vec<(String, String, u64, f64, f64, f64, usize)> = csv
        .deserialize()
        .map(|r| r.unwrap())
        .map(|r: (String, String, String, u64, f64, f64, f64, usize)| {
            (r.0, r.2, r.3, r.4, r.5, r.6, r.7)
        })
        .collect();
    let seeds = [
        out.join("dac/pendulum/seed0"),
        out.join("dac/pendulum/seed1"),
    ];
    for metric in ["beta_ub", "tau", "kl"] {
        let (a, b) = (logged(&seeds[0], metric), logged(&seeds[1], metric));
        let mine: Vec<_> = rows
            .iter()
            .filter(|r| r.0 == "dac" && r.1 == metric)
            .collect();
        assert!(mine.len() >= 5, "{metric}: {} rows", mine.len());
        for r in mine {
            let (x, y) = (a[&r.2], b[&r.2]);
            assert!(
                (r.3 - (x + y) / 2.0).abs() < 1e-12,
                "{metric} at {}: mean",
                r.2
            );
            assert_eq!(
                (r.4, r.5, r.6),
                (x.min(y), x.max(y), 2),
                "{metric} at {}",
                r.2
            );
        }
        assert!(
            !rows.iter().any(|r| r.0 == "sac" && r.1 == metric),
            "sac has no {metric}"
        );
    }
    // Q_sigma / |Q_mu| for both algorithms.
    let (s, m) = (logged(&seeds[0], "q_spread"), logged(&seeds[0], "q_mean"));
    let step = *s.keys().next().unwrap();
    let first = rows
        .iter()
        .find(|r| r.0 == "dac" && r.1 == "q_ratio" && r.2 == step)
        .unwrap();
    assert!(
        first.4 <= s[&step] / m[&step].abs() + 1e-15
            && s[&step] / m[&step].abs() <= first.5 + 1e-15
    );
    assert!(rows.iter().any(|r| r.0 == "sac" && r.1 == "q_ratio"));

    // A folder without runs is refused by name.
    let empty = root.join("empty");
    fs::create_dir_all(&empty).unwrap();
    let e = fails(
        dac()
            .args(["plot", "--dynamics"])
            .arg(&empty)
            .output()
            .unwrap(),
    );
    assert!(e.contains("no run directory with a metrics.jsonl"), "{e}");
    let _ = fs::remove_dir_all(&root);
}
