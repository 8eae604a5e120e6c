//! Evaluation statistics as RLiable (Agarwal et al., 2021) computes them,
//! and the paper's "max average performance" protocol.
//!
//! Scores of one algorithm are given per task, then per seed (run):
//! `scores[task][seed]`. Tasks may have different numbers of seeds. DMC
//! returns are normalised by [`DMC_MAX_RETURN`] (1000) so that the optimality
//! gap's threshold `gamma = 1` means a perfect score.
//!
//! Aggregates over tasks x seeds follow `rliable.metrics`, where `scores` is a
//! `(runs, tasks)` matrix:
//! - [`Aggregate::Mean`]: the mean over tasks of each task's mean over seeds;
//! - [`Aggregate::Median`]: the median over tasks of each task's mean over seeds;
//! - [`Aggregate::Iqm`]: the interquartile mean of all task x seed scores
//!   pooled, `scipy.stats.trim_mean(scores, 0.25, axis=None)`: sort, drop
//!   `floor(0.25 n)` scores at each end, average the rest;
//! - [`Aggregate::OptimalityGap`]: `gamma - mean(min(score, gamma))`, i.e. the
//!   mean of `max(gamma - score, 0)` over all scores, `gamma = 1`.
//!
//! Confidence intervals are percentile intervals of the stratified bootstrap
//! (`rliable.library.get_interval_estimates`): each resample draws, for every
//! task independently, as many seeds as the task has, with replacement, from
//! that task's seeds; the statistic is recomputed on the resample; the
//! interval is the `(1 - c)/2` and `(1 + c)/2` percentiles (numpy's linear
//! interpolation) of the resampled statistics. RLiable's default is 50,000
//! resamples ([`DEFAULT_RESAMPLES`]); the generator is seeded, so intervals are
//! reproducible.
//!
//! For one task alone ([`Aggregate::per_task`]) the same statistics are taken
//! over that task's seeds (the median is then the median over seeds).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// The return that normalises a DMC task's score to `[0, 1]`.
pub const DMC_MAX_RETURN: f64 = 1000.0;

/// RLiable's default number of bootstrap resamples.
pub const DEFAULT_RESAMPLES: usize = 50_000;

/// The optimality gap's threshold on normalised scores.
pub const OPTIMALITY_GAP_GAMMA: f64 = 1.0;

/// Arithmetic mean (NaN for an empty slice).
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Median, averaging the two middle values of an even count (numpy's).
pub fn median(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// `scipy.stats.trim_mean(x, proportion)`: sorts, drops
/// `floor(proportion * n)` values at each end and averages the rest.
pub fn trim_mean(x: &[f64], proportion: f64) -> f64 {
    let mut s = x.to_vec();
    s.sort_by(f64::total_cmp);
    trim_mean_sorted(&s, proportion)
}

fn trim_mean_sorted(s: &[f64], proportion: f64) -> f64 {
    let n = s.len();
    let cut = (proportion * n as f64).floor() as usize;
    if 2 * cut >= n {
        return f64::NAN;
    }
    mean(&s[cut..n - cut])
}

/// Interquartile mean: [`trim_mean`] with 25% cut at each end.
pub fn iqm(x: &[f64]) -> f64 {
    trim_mean(x, 0.25)
}

/// `gamma - mean(min(x, gamma))`: the mean shortfall below `gamma`.
pub fn optimality_gap(x: &[f64], gamma: f64) -> f64 {
    gamma - mean(&x.iter().map(|&v| v.min(gamma)).collect::<Vec<_>>())
}

/// The `q`-th percentile (`0 <= q <= 100`) of sorted values, with numpy's
/// default linear interpolation.
pub fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let pos = q / 100.0 * (n - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(n - 1);
    let frac = pos - lo as f64;
    sorted[lo] + (sorted[hi] - sorted[lo]) * frac
}

/// An aggregate statistic of RLiable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Aggregate {
    /// Mean over tasks of the per-task mean.
    Mean,
    /// Median over tasks of the per-task mean.
    Median,
    /// Interquartile mean of all scores pooled.
    Iqm,
    /// Mean of `max(1 - score, 0)` over all scores (lower is better).
    OptimalityGap,
}

impl Aggregate {
    /// All four, in the order RLiable's plots show them.
    pub const ALL: [Aggregate; 4] = [
        Aggregate::Median,
        Aggregate::Iqm,
        Aggregate::Mean,
        Aggregate::OptimalityGap,
    ];

    /// Short name: `median`, `iqm`, `mean`, `optimality_gap`.
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Median => "median",
            Aggregate::Iqm => "iqm",
            Aggregate::OptimalityGap => "optimality_gap",
        }
    }

    /// Human-readable label, as on RLiable's plots.
    pub fn label(self) -> &'static str {
        match self {
            Aggregate::Mean => "Mean",
            Aggregate::Median => "Median",
            Aggregate::Iqm => "IQM",
            Aggregate::OptimalityGap => "Optimality Gap",
        }
    }

    /// The statistic over tasks x seeds, `scores[task][seed]`.
    pub fn compute(self, scores: &[Vec<f64>]) -> f64 {
        match self {
            Aggregate::Mean => mean(&task_means(scores)),
            Aggregate::Median => median(&task_means(scores)),
            Aggregate::Iqm => iqm(&pooled(scores)),
            Aggregate::OptimalityGap => optimality_gap(&pooled(scores), OPTIMALITY_GAP_GAMMA),
        }
    }

    /// The statistic over the seeds of one task.
    pub fn per_task(self, seeds: &[f64]) -> f64 {
        match self {
            Aggregate::Mean => mean(seeds),
            Aggregate::Median => median(seeds),
            Aggregate::Iqm => iqm(seeds),
            Aggregate::OptimalityGap => optimality_gap(seeds, OPTIMALITY_GAP_GAMMA),
        }
    }
}

fn task_means(scores: &[Vec<f64>]) -> Vec<f64> {
    scores.iter().map(|t| mean(t)).collect()
}

fn pooled(scores: &[Vec<f64>]) -> Vec<f64> {
    scores.iter().flatten().copied().collect()
}

/// A point estimate with a confidence interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The statistic on the data.
    pub point: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end of the interval.
    pub high: f64,
}

/// Settings of the stratified bootstrap.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bootstrap {
    /// Number of resamples (RLiable: 50,000).
    pub resamples: usize,
    /// Confidence level of the percentile interval (0.95).
    pub confidence: f64,
    /// Seed of the resampling generator.
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Self {
        Self {
            resamples: DEFAULT_RESAMPLES,
            confidence: 0.95,
            seed: 0,
        }
    }
}

impl Bootstrap {
    /// Percentile intervals of every statistic in `stats` over tasks x seeds
    /// (`scores[task][seed]`), all from the same stratified resamples.
    pub fn aggregate(&self, scores: &[Vec<f64>], stats: &[Aggregate]) -> Vec<Interval> {
        self.run(scores, stats.len(), |s, out| {
            for (o, a) in out.iter_mut().zip(stats) {
                *o = a.compute(s);
            }
        })
    }

    /// Percentile intervals of each per-task statistic in `stats` over one
    /// task's seeds.
    pub fn per_task(&self, seeds: &[f64], stats: &[Aggregate]) -> Vec<Interval> {
        self.run(
            std::slice::from_ref(&seeds.to_vec()),
            stats.len(),
            |s, out| {
                for (o, a) in out.iter_mut().zip(stats) {
                    *o = a.per_task(&s[0]);
                }
            },
        )
    }

    fn run(
        &self,
        scores: &[Vec<f64>],
        k: usize,
        mut stat: impl FnMut(&[Vec<f64>], &mut [f64]),
    ) -> Vec<Interval> {
        let mut point = vec![0.0; k];
        stat(scores, &mut point);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.seed);
        let mut sample: Vec<Vec<f64>> = scores.iter().map(|t| vec![0.0; t.len()]).collect();
        let mut draws = vec![Vec::with_capacity(self.resamples); k];
        let mut out = vec![0.0; k];
        for _ in 0..self.resamples {
            for (task, dst) in scores.iter().zip(&mut sample) {
                for d in dst.iter_mut() {
                    *d = task[rng.random_range(0..task.len())];
                }
            }
            stat(&sample, &mut out);
            for (d, &o) in draws.iter_mut().zip(&out) {
                d.push(o);
            }
        }
        let tail = 100.0 * (1.0 - self.confidence) / 2.0;
        draws
            .into_iter()
            .zip(point)
            .map(|(mut d, point)| {
                d.sort_by(f64::total_cmp);
                Interval {
                    point,
                    low: percentile_sorted(&d, tail),
                    high: percentile_sorted(&d, 100.0 - tail),
                }
            })
            .collect()
    }

    /// A learning curve with a band: at each evaluation point `p`, the
    /// statistic over tasks x seeds of `curves[task][seed][p]` with its
    /// stratified-bootstrap interval. Points past the shortest curve are
    /// dropped.
    pub fn curve(&self, curves: &[Vec<Vec<f64>>], stat: Aggregate) -> Vec<Interval> {
        let len = common_len(curves);
        (0..len)
            .map(|p| {
                let at: Vec<Vec<f64>> = curves
                    .iter()
                    .map(|t| t.iter().map(|s| s[p]).collect())
                    .collect();
                let b = Bootstrap {
                    seed: self.seed.wrapping_add(p as u64),
                    ..*self
                };
                b.aggregate(&at, &[stat])[0]
            })
            .collect()
    }
}

fn common_len(curves: &[Vec<Vec<f64>>]) -> usize {
    curves.iter().flatten().map(Vec::len).min().unwrap_or(0)
}

/// The paper's "max average performance": average the curves
/// `curves[task][seed][point]` over seeds, then over tasks, at every
/// evaluation point, and take the best point. Returns the index of that point
/// and the average there; `None` without data. Points past the shortest curve
/// are dropped.
pub fn max_average(curves: &[Vec<Vec<f64>>]) -> Option<(usize, f64)> {
    let len = common_len(curves);
    (0..len)
        .map(|p| {
            let tasks: Vec<f64> = curves
                .iter()
                .map(|t| mean(&t.iter().map(|s| s[p]).collect::<Vec<_>>()))
                .collect();
            (p, mean(&tasks))
        })
        .filter(|(_, v)| !v.is_nan())
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trim_mean_follows_scipy() {
        // n = 10: floor(2.5) = 2 cut at each end -> mean(2..=7) = 4.5.
        let x = [1000.0, 0.0, 1.0, 7.0, 2.0, 3.0, 100.0, 4.0, 5.0, 6.0];
        assert_eq!(trim_mean(&x, 0.25), 4.5);
        // n = 7: floor(1.75) = 1 -> mean of the middle five (2,3,4,5,6) = 4.
        assert_eq!(iqm(&[9.0, 2.0, 3.0, 4.0, 5.0, 6.0, -50.0]), 4.0);
        // n = 3: floor(0.75) = 0, nothing is cut.
        assert_eq!(iqm(&[0.0, 0.0, 3.0]), 1.0);
        // n = 4: one cut each end -> mean(2, 3).
        assert_eq!(iqm(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn percentile_follows_numpy_linear() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile_sorted(&s, 25.0), 1.75);
        assert_eq!(percentile_sorted(&s, 50.0), 2.5);
        assert_eq!(percentile_sorted(&s, 0.0), 1.0);
        assert_eq!(percentile_sorted(&s, 100.0), 4.0);
        assert!((percentile_sorted(&s, 97.5) - 3.925).abs() < 1e-12);
    }

    /// Three tasks x four seeds of normalised scores, statistics by hand.
    fn fixture() -> Vec<Vec<f64>> {
        vec![
            vec![0.2, 0.4, 0.6, 0.8], // mean 0.5
            vec![0.9, 1.1, 0.7, 0.5], // mean 0.8
            vec![0.0, 0.1, 0.0, 0.3], // mean 0.1
        ]
    }

    #[test]
    fn aggregates_match_hand_values() {
        let s = fixture();
        let close = |a: f64, b: f64| assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        // Mean of task means (0.5, 0.8, 0.1).
        close(Aggregate::Mean.compute(&s), (0.5 + 0.8 + 0.1) / 3.0);
        // Median of task means.
        close(Aggregate::Median.compute(&s), 0.5);
        // IQM of the 12 pooled scores: sorted
        // 0.0 0.0 0.1 | 0.2 0.3 0.4 0.5 0.6 0.7 | 0.8 0.9 1.1, cut 3 each end.
        close(
            Aggregate::Iqm.compute(&s),
            (0.2 + 0.3 + 0.4 + 0.5 + 0.6 + 0.7) / 6.0,
        );
        // Optimality gap: shortfalls below 1 of all 12 (1.1 counts 0).
        let gaps = 0.8 + 0.6 + 0.4 + 0.2 + 0.1 + 0.0 + 0.3 + 0.5 + 1.0 + 0.9 + 1.0 + 0.7;
        close(Aggregate::OptimalityGap.compute(&s), gaps / 12.0);
        // Per task: the second task over its seeds.
        close(Aggregate::Median.per_task(&s[1]), 0.8);
        close(Aggregate::Iqm.per_task(&s[1]), 0.8);
        close(
            Aggregate::OptimalityGap.per_task(&s[1]),
            (0.1 + 0.3 + 0.5) / 4.0,
        );
    }

    #[test]
    fn bootstrap_resamples_within_tasks() {
        // A task with one seed is the same in every stratified resample, so
        // the mean over tasks varies only through the second task; a pooled
        // (unstratified) bootstrap would mix the 5.0 into the second task.
        let b = Bootstrap {
            resamples: 2000,
            ..Bootstrap::default()
        };
        let s = vec![vec![5.0], vec![1.0, 1.0, 1.0]];
        let ci = b.aggregate(&s, &[Aggregate::Mean])[0];
        assert_eq!((ci.point, ci.low, ci.high), (3.0, 3.0, 3.0));
        // Two seeds {0, 1}: resampled means are 0, 0.5, 1 with probabilities
        // 1/4, 1/2, 1/4, so the 95% percentile interval is [0, 1].
        let ci = b.per_task(&[0.0, 1.0], &[Aggregate::Mean])[0];
        assert_eq!((ci.point, ci.low, ci.high), (0.5, 0.0, 1.0));
    }

    #[test]
    fn bootstrap_interval_has_the_expected_width_and_is_seeded() {
        // 200 seeds alternating 0 and 1: the mean's standard error is
        // 0.5 / sqrt(200) = 0.0354, so a 95% interval is about +-0.069.
        let seeds: Vec<f64> = (0..200).map(|i| (i % 2) as f64).collect();
        let b = Bootstrap {
            resamples: 4000,
            ..Bootstrap::default()
        };
        let ci = b.per_task(&seeds, &[Aggregate::Mean])[0];
        assert_eq!(ci.point, 0.5);
        assert!(
            (ci.high - ci.low - 2.0 * 1.96 * 0.0354).abs() < 0.015,
            "{ci:?}"
        );
        assert_eq!(ci, b.per_task(&seeds, &[Aggregate::Mean])[0]);
        let other = Bootstrap { seed: 1, ..b }.per_task(&seeds, &[Aggregate::Mean])[0];
        assert_ne!(ci, other);
    }

    #[test]
    fn max_average_averages_seeds_and_tasks_first() {
        // Task 0 peaks at point 2, task 1 at point 0; the average peaks at 1.
        let curves = vec![
            vec![vec![0.0, 0.5, 0.9], vec![0.0, 0.5, 0.7]], // seed means 0, .5, .8
            vec![vec![0.9, 0.6, 0.0], vec![0.7, 0.6, 0.0]], // seed means .8, .6, 0
        ];
        let (p, v) = max_average(&curves).unwrap();
        assert_eq!(p, 1);
        assert!((v - 0.55).abs() < 1e-12);
        // Curves of unequal length are cut to the shortest.
        let ragged = vec![vec![vec![0.1, 0.2, 0.9], vec![0.3, 0.4]]];
        assert_eq!(max_average(&ragged), Some((1, 0.30000000000000004)));
        assert_eq!(max_average(&[]), None);
    }

    #[test]
    fn curve_bands_contain_the_point() {
        let curves = vec![vec![vec![0.0, 1.0], vec![0.2, 0.6], vec![0.4, 0.8]]];
        let b = Bootstrap {
            resamples: 500,
            ..Bootstrap::default()
        };
        let c = b.curve(&curves, Aggregate::Mean);
        assert_eq!(c.len(), 2);
        assert!((c[0].point - 0.2).abs() < 1e-12 && (c[1].point - 0.8).abs() < 1e-12);
        for i in c {
            assert!(i.low <= i.point && i.point <= i.high, "{i:?}");
        }
    }
}
