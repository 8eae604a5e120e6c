//! What a run writes as it trains: `metrics.jsonl`, `eval.csv`,
//! `episodes.csv`, TensorBoard's event file (`tensorboard/`), and the
//! progress bar or plain lines on the console.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::{Context, Result, bail};
use dac_core::{AlgoMetrics, EvalRecord, Observer, UpdateMetrics};
use indicatif::{ProgressBar, ProgressState, ProgressStyle};
use serde::Serialize;

use crate::run::tensorboard::RunLog;

/// How a run reports to the console.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Console {
    /// A progress bar on a terminal, plain lines otherwise.
    Interactive,
    /// Plain lines only (evaluations, divergences).
    Plain,
    /// Nothing.
    Quiet,
}

/// The observer of a run: writes the logs and drives the progress bar.
pub(crate) struct Logger {
    pub(crate) bar: ProgressBar,
    pub(crate) console: Console,
    pub(crate) metrics: BufWriter<File>,
    pub(crate) eval: BufWriter<File>,
    pub(crate) episodes: BufWriter<File>,
    /// The session's TensorBoard events (`tensorboard = true`).
    pub(crate) tensorboard: Option<RunLog>,
    pub(crate) metrics_every: u64,
    pub(crate) updates: u64,
    pub(crate) episode_count: u64,
    pub(crate) divergences: u64,
    pub(crate) eval_header: bool,
    pub(crate) last_eval: Option<f64>,
    pub(crate) last_metrics: Option<UpdateMetrics>,
    pub(crate) error: Option<std::io::Error>,
}

#[derive(Serialize)]
struct MetricsLine<'a> {
    update: u64,
    step: u64,
    #[serde(flatten)]
    metrics: &'a UpdateMetrics,
}

impl Logger {
    pub(crate) fn println(&self, line: String) {
        match self.console {
            Console::Quiet => {}
            _ if self.bar.is_hidden() => outln!("{line}"),
            _ => self.bar.println(line),
        }
    }

    pub(crate) fn message(&self) -> String {
        let eval = self
            .last_eval
            .map_or("-".to_string(), |r| format!("{r:.1}"));
        let mut msg = format!("eval {eval}");
        if let Some(m) = &self.last_metrics {
            msg += &format!(" | Q {:.1}", m.q_mean);
            if let Some(t) = m.temperature() {
                msg += &format!(" alpha {:.3}", t.alpha);
            }
            match &m.own {
                AlgoMetrics::Dac(d) => {
                    msg += &format!(" beta_ub {:.2}", d.beta_ub);
                    if let Some(o) = &d.optimistic {
                        msg += &format!(" KL {:.2}", o.kl);
                    }
                }
                AlgoMetrics::Bro(b) => {
                    msg += &format!(" beta_o {:.2} KL {:.2}", b.beta_o, b.optimistic.kl);
                }
                _ => {}
            }
        }
        if self.divergences > 0 {
            msg += &format!(" | diverged {}", self.divergences);
        }
        msg
    }

    fn io(&mut self, r: std::io::Result<()>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }

    /// Flushes every log and returns their sizes (metrics, eval, episodes).
    pub(crate) fn flush(&mut self) -> Result<(u64, u64, u64)> {
        if let Some(e) = self.error.take() {
            return Err(e).context("writing the run logs");
        }
        self.metrics.flush()?;
        self.eval.flush()?;
        self.episodes.flush()?;
        let len = |w: &BufWriter<File>| -> Result<u64> { Ok(w.get_ref().metadata()?.len()) };
        Ok((len(&self.metrics)?, len(&self.eval)?, len(&self.episodes)?))
    }
}

impl Observer for Logger {
    fn on_update(&mut self, step: u64, metrics: &UpdateMetrics) {
        self.updates += 1;
        if self.updates.is_multiple_of(self.metrics_every) {
            let line = MetricsLine {
                update: self.updates,
                step,
                metrics,
            };
            // Through a `Value`, whose map sorts the keys.
            let r = serde_json::to_value(&line)
                .and_then(|v| serde_json::to_writer(&mut self.metrics, &v))
                .map_err(std::io::Error::other)
                .and_then(|_| self.metrics.write_all(b"\n"));
            self.io(r);
            if let Some(tb) = &mut self.tensorboard {
                let r = tb.update(step, self.updates, metrics);
                self.io(r);
            }
            self.last_metrics = Some(metrics.clone());
        }
    }
    fn on_step(&mut self, step: u64) {
        self.bar.set_position(step);
        if step.is_multiple_of(1000) {
            self.bar.set_message(self.message());
        }
    }
    fn on_episode(&mut self, step: u64, episode_return: f64) {
        self.episode_count += 1;
        let r = writeln!(self.episodes, "{step},{episode_return}");
        self.io(r);
        if let Some(tb) = &mut self.tensorboard {
            let r = tb.episode(step, episode_return);
            self.io(r);
        }
    }
    fn on_eval(&mut self, record: &EvalRecord) {
        if !self.eval_header {
            let mut h = String::from("step");
            for i in 0..record.returns.len() {
                h += &format!(",return_{i}");
            }
            h += ",mean";
            let r = writeln!(self.eval, "{h}");
            self.io(r);
            self.eval_header = true;
        }
        let mut row = record.step.to_string();
        for r in &record.returns {
            row += &format!(",{r}");
        }
        row += &format!(",{}", record.mean);
        let r = writeln!(self.eval, "{row}").and_then(|_| self.eval.flush());
        self.io(r);
        if let Some(tb) = &mut self.tensorboard {
            let r = tb.eval(record);
            self.io(r);
        }
        self.last_eval = Some(record.mean);
        self.println(format!(
            "step {:>8}  eval return {:>8.2}",
            record.step, record.mean
        ));
        self.bar.set_message(self.message());
    }
    fn on_divergence(&mut self, step: u64, reason: &str) {
        self.divergences += 1;
        if let Some(tb) = &mut self.tensorboard {
            tb.divergence(step);
        }
        self.println(format!(
            "step {step}: environment diverged ({reason}); reset"
        ));
    }
}

/// Opens a log for appending after cutting it to `len` bytes (what it held
/// at the checkpoint).
pub(crate) fn open_log(path: &Path, len: Option<u64>) -> Result<BufWriter<File>> {
    let f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    if let Some(len) = len {
        let have = f.metadata()?.len();
        if have < len {
            bail!(
                "{} has {have} bytes, less than the {len} the checkpoint recorded; \
                 the run directory was altered",
                path.display()
            );
        }
        f.set_len(len)?;
    } else {
        f.set_len(0)?;
    }
    Ok(BufWriter::new(f))
}

/// Steps per second for the progress bar: whole steps, three significant
/// digits below 100 (`2367 steps/s`, `45.2 steps/s`).
fn rate(per_sec: f64) -> String {
    if per_sec >= 100.0 || per_sec == 0.0 {
        format!("{per_sec:.0} steps/s")
    } else if per_sec >= 10.0 {
        format!("{per_sec:.1} steps/s")
    } else {
        format!("{per_sec:.2} steps/s")
    }
}

pub(crate) fn bar(console: Console, total: u64, start: u64) -> ProgressBar {
    let bar = if console == Console::Interactive {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({rate}, ETA {eta}) {msg}",
        )
        .expect("valid template")
        .with_key("rate", |s: &ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = w.write_str(&rate(s.per_sec()));
        }),
    );
    bar.set_position(start);
    bar.reset_eta();
    bar
}

#[cfg(test)]
mod tests {
    use super::rate;

    #[test]
    fn the_rate_has_a_sensible_precision() {
        assert_eq!(rate(2366.5635), "2367 steps/s");
        assert_eq!(rate(45.234), "45.2 steps/s");
        assert_eq!(rate(2.71), "2.71 steps/s");
        assert_eq!(rate(0.0), "0 steps/s");
    }
}
