//! Observation and reward normalisers as a wrapper any agent can wear,
//! after SimbaV2's `scale_rl/agents/wrappers/normalization.py`
//! (github.com/dojeon-ai/SimbaV2):
//!
//! - observations: `(o - mean) / sqrt(var + 1e-8)` with Gymnasium's running
//!   mean and variance (`RunningMeanStd`, count starting at 1e-4) of every
//!   training observation;
//! - rewards: `r / max(sqrt(var(G) + 1e-8), max |G| / g_max)` with `G` the
//!   running discounted return, `G <- gamma (1 - done) G + r` with the
//!   transition's own `done` (so a terminal transition restarts `G` at its
//!   reward, as the released wrapper and Gymnasium's `NormalizeReward`), and
//!   `var(G)` its running variance.
//!
//! The statistics move only with training transitions ([`Agent::observe`]),
//! the uniform warm-up's included, and one transition late, as the released
//! loop feeds each step's transition to the wrappers when the next action
//! is chosen: the minibatches of a step are normalised with the statistics
//! of every transition before it. Acting (training and evaluation) and the
//! minibatches use the statistics of that moment. The observation a
//! transition brings is its next observation (at an episode's end, its last
//! one, where the released loop takes the reset's first).

use super::{Agent, UpdateMetrics};
use crate::config::ResetInit;
use crate::replay::Batch;
use crate::state::{AgentState, StateError, Tensor, TensorData, TensorMap, get_f64};

/// The variance epsilon of both normalisers (1e-8).
const EPS: f64 = 1e-8;

/// Gymnasium's `RunningMeanStd`: the parallel-variance update of a mean,
/// variance and count, one sample at a time.
#[derive(Clone, Debug, PartialEq)]
pub struct RunningMeanStd {
    /// Per-coordinate mean (initially 0).
    pub mean: Vec<f64>,
    /// Per-coordinate variance (initially 1).
    pub var: Vec<f64>,
    /// Samples seen, plus the initial 1e-4.
    pub count: f64,
}

impl RunningMeanStd {
    /// Mean 0, variance 1, count 1e-4.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
        }
    }

    /// `update_mean_var_count_from_moments` with one sample (batch mean
    /// `x`, batch variance 0, batch count 1).
    pub fn update(&mut self, x: impl Iterator<Item = f64>) {
        let tot = self.count + 1.0;
        let ratio = 1.0 / tot;
        for ((m, v), x) in self.mean.iter_mut().zip(&mut self.var).zip(x) {
            let delta = x - *m;
            let m2 = *v * self.count + delta * delta * self.count * ratio;
            *m += delta * ratio;
            *v = m2 / tot;
        }
        self.count = tot;
    }
}

/// Which normalisers a [`Normalized`] agent applies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NormalizeConfig {
    /// Normalise observations.
    pub observations: bool,
    /// Scale rewards, with this `g_max` (SimbaV2: 5).
    pub rewards: Option<f64>,
    /// The discount of the running return (the agent's).
    pub discount: f64,
}

/// A transition's share of the statistics, held until the next one.
#[derive(Clone, Debug, Default, PartialEq)]
struct Pending {
    obs: Vec<f64>,
    reward: f64,
    done: bool,
}

/// An agent behind observation and reward normalisers.
pub struct Normalized<A: Agent> {
    inner: A,
    config: NormalizeConfig,
    obs_stats: RunningMeanStd,
    ret: f64,
    ret_stats: RunningMeanStd,
    ret_max: f64,
    pending: Option<Pending>,
    obs: Vec<f32>,
    batch: Batch,
}

impl<A: Agent> Normalized<A> {
    /// `inner` behind the normalisers `config` names, with fresh statistics.
    pub fn new(inner: A, config: NormalizeConfig) -> Self {
        let (o, a) = (inner.obs_dim(), inner.action_dim());
        Self {
            obs_stats: RunningMeanStd::new(o),
            ret: 0.0,
            ret_stats: RunningMeanStd::new(1),
            ret_max: 0.0,
            pending: None,
            obs: vec![0.0; o],
            batch: Batch::new(inner.batch_size(), o, a),
            inner,
            config,
        }
    }

    /// The wrapped agent.
    pub fn inner(&self) -> &A {
        &self.inner
    }

    /// The observation statistics.
    pub fn observation_stats(&self) -> &RunningMeanStd {
        &self.obs_stats
    }

    /// What rewards are divided by now.
    pub fn reward_divisor(&self) -> f64 {
        match self.config.rewards {
            Some(g_max) => (self.ret_stats.var[0] + EPS)
                .sqrt()
                .max(self.ret_max / g_max),
            None => 1.0,
        }
    }

    fn normalize_into(&self, obs: &[f32], out: &mut [f32]) {
        normalize(
            self.config.observations.then_some(&self.obs_stats),
            obs,
            out,
        );
    }

    /// The held transition into the statistics.
    fn apply(&mut self, p: &Pending) {
        if self.config.observations {
            self.obs_stats.update(p.obs.iter().copied());
        }
        if self.config.rewards.is_some() {
            let keep = if p.done { 0.0 } else { self.config.discount };
            self.ret = keep * self.ret + p.reward;
            self.ret_stats.update(std::iter::once(self.ret));
            self.ret_max = self.ret_max.max(self.ret.abs());
        }
    }
}

/// `(o - mean) / sqrt(var + 1e-8)` with `stats`, or a copy without.
fn normalize(stats: Option<&RunningMeanStd>, obs: &[f32], out: &mut [f32]) {
    let Some(s) = stats else {
        out.copy_from_slice(obs);
        return;
    };
    for (((o, &x), m), v) in out.iter_mut().zip(obs).zip(&s.mean).zip(&s.var) {
        *o = ((f64::from(x) - m) / (v + EPS).sqrt()) as f32;
    }
}

fn vector(v: &[f64]) -> Tensor {
    Tensor {
        shape: vec![v.len()],
        data: TensorData::F64(v.to_vec()),
    }
}

impl<A: Agent> Agent for Normalized<A> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn batch_size(&self) -> usize {
        self.inner.batch_size()
    }

    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        let mut o = std::mem::take(&mut self.obs);
        self.normalize_into(obs, &mut o);
        self.inner.explore(&o, action);
        self.obs = o;
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        let mut o = std::mem::take(&mut self.obs);
        self.normalize_into(obs, &mut o);
        self.inner.act(&o, action);
        self.obs = o;
    }

    fn update(&mut self, batch: &Batch) -> &UpdateMetrics {
        let divisor = self.reward_divisor();
        let stats = self.config.observations.then_some(&self.obs_stats);
        let (b, d) = (&mut self.batch, self.inner.obs_dim());
        b.size = batch.size;
        for (dst, src) in [(&mut b.obs, &batch.obs), (&mut b.next_obs, &batch.next_obs)] {
            dst.resize(src.len(), 0.0);
            for (o, x) in dst.chunks_exact_mut(d).zip(src.chunks_exact(d)) {
                normalize(stats, x, o);
            }
        }
        b.reward.clear();
        b.reward.extend(
            batch
                .reward
                .iter()
                .map(|&r| (f64::from(r) / divisor) as f32),
        );
        b.action.clone_from(&batch.action);
        b.mask.clone_from(&batch.mask);
        self.inner.update(&self.batch)
    }

    fn observe(&mut self, next_obs: &[f32], reward: f64, terminated: bool, truncated: bool) {
        let mut p = self.pending.take().unwrap_or_default();
        if !p.obs.is_empty() {
            self.apply(&p);
        }
        p.obs.clear();
        p.obs.extend(next_obs.iter().map(|&x| f64::from(x)));
        p.reward = reward;
        p.done = terminated || truncated;
        self.pending = Some(p);
        self.inner.observe(next_obs, reward, terminated, truncated);
    }

    fn on_agent_step(&mut self, step: u64) {
        self.inner.on_agent_step(step)
    }

    /// The wrapped agent's reset; the statistics are the data's and stay.
    fn reset(&mut self, init: ResetInit, step: u64) {
        self.inner.reset(init, step)
    }

    fn on_episode_end(&mut self, episode_return: f64) {
        self.inner.on_episode_end(episode_return)
    }

    fn export_state(&self) -> AgentState {
        let mut state = self.inner.export_state();
        let t = &mut state.tensors;
        t.insert("normalizer.obs_mean".into(), vector(&self.obs_stats.mean));
        t.insert("normalizer.obs_var".into(), vector(&self.obs_stats.var));
        let p = self.pending.clone();
        t.insert(
            "normalizer.scalars".into(),
            vector(&[
                self.obs_stats.count,
                self.ret,
                self.ret_stats.mean[0],
                self.ret_stats.var[0],
                self.ret_stats.count,
                self.ret_max,
                p.as_ref().map_or(0.0, |p| p.reward),
                f64::from(u8::from(p.as_ref().is_some_and(|p| p.done))),
                f64::from(u8::from(p.is_some())),
            ]),
        );
        let obs = p.map_or_else(|| vec![0.0; self.inner.obs_dim()], |p| p.obs);
        t.insert("normalizer.pending_obs".into(), vector(&obs));
        state
    }

    fn import_state(&mut self, state: &AgentState) -> Result<(), StateError> {
        self.inner.import_state(state)?;
        let t: &TensorMap = &state.tensors;
        let d = self.inner.obs_dim();
        self.obs_stats.mean = get_f64(t, "normalizer.obs_mean", &[d])?.to_vec();
        self.obs_stats.var = get_f64(t, "normalizer.obs_var", &[d])?.to_vec();
        let s = get_f64(t, "normalizer.scalars", &[9])?;
        self.obs_stats.count = s[0];
        self.ret = s[1];
        self.ret_stats.mean[0] = s[2];
        self.ret_stats.var[0] = s[3];
        self.ret_stats.count = s[4];
        self.ret_max = s[5];
        self.pending = (s[8] != 0.0).then(|| Pending {
            obs: get_f64(t, "normalizer.pending_obs", &[d])
                .map(<[f64]>::to_vec)
                .unwrap_or_default(),
            reward: s[6],
            done: s[7] != 0.0,
        });
        Ok(())
    }
}
