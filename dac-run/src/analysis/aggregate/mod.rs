//! RLiable statistics over the run directories under a root: learning
//! curves with 95% bootstrap bands, per-task and aggregate scores with 95%
//! stratified bootstrap intervals, and the paper's max average performance.
//!
//! Scores are evaluation mean returns divided by `normalizer` (1000 for DMC).
//! The score of a run is taken at its last evaluation common to every run of
//! the algorithm ("final"), or at the algorithm's max-average step.
//!
//! Files written to the output folder:
//! - `curves.csv`: `algo,task,metric,step,value,ci_low,ci_high,seeds`; per task
//!   `metric = mean` of raw returns over seeds with a bootstrap band over seeds;
//!   `task = all`, `metric = mean` and `iqm` of normalised scores over tasks x
//!   seeds with stratified bootstrap bands;
//! - `scores.csv`: `algo,task,seed,step,score` (normalised, at the chosen point);
//! - `per_task.csv`: `algo,task,metric,value,ci_low,ci_high`;
//! - `aggregate.csv`: `algo,metric,value,ci_low,ci_high` (median, IQM, mean,
//!   optimality gap);
//! - `summary.json`: the settings and, per algorithm, the max average
//!   performance and the aggregates.

mod read;
mod score;
mod write;

pub use read::*;
pub use score::*;
pub use write::*;
