//! The training loop: uniform-random warm-up, then per agent step one
//! exploration action, one stored transition and `replay_ratio` gradient
//! steps; deterministic evaluation on a separate environment every
//! `eval_every` steps and at the last step (every run ends with its final
//! evaluation, whatever `eval_every` is). The agent's own schedules (DAC's
//! copy) run after each environment step, before that step's gradient steps
//! (Algorithm 1's order); full-parameter resets at `reset_steps` come after
//! the step's gradient steps and its evaluation, as in the DAC authors'
//! `train_parallel.py`, or before the gradient steps
//! ([`ResetTiming::BeforeUpdates`], BRO's released loop).

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::agents::{Agent, Metric, UpdateMetrics};
use crate::config::{Checked, ResetTiming, TrainerConfig};
use crate::env::{ActionSpec, Env, EnvError, EnvSnapshot};
use crate::replay::{Batch, ReplayBuffer};
use crate::state::{AgentState, StateError, TensorMap};

/// One evaluation: every episode's undiscounted return and their mean.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalRecord {
    /// Agent steps taken when evaluated.
    pub step: u64,
    /// Return of each episode.
    pub returns: Vec<f64>,
    /// Mean of `returns`.
    pub mean: f64,
}

/// Receives what the trainer measures. Every method defaults to doing nothing.
pub trait Observer {
    /// After each gradient step.
    fn on_update(&mut self, _step: u64, _metrics: &UpdateMetrics) {}
    /// After each agent step.
    fn on_step(&mut self, _step: u64) {}
    /// When a training episode ends, with its return.
    fn on_episode(&mut self, _step: u64, _episode_return: f64) {}
    /// After each evaluation.
    fn on_eval(&mut self, _record: &EvalRecord) {}
    /// When the environment diverged and was reset (the step was dropped).
    fn on_divergence(&mut self, _step: u64, _reason: &str) {}
}

impl Observer for () {}

/// Why training stopped early.
#[derive(Debug, Error)]
pub enum TrainError {
    /// The environment failed in a way a reset does not cure.
    #[error("environment error at step {step}: {source}")]
    Env {
        /// Agent step.
        step: u64,
        /// The error.
        #[source]
        source: EnvError,
    },
    /// A gradient step produced a non-finite loss or statistic, or the
    /// policy a non-finite action.
    #[error("non-finite {what} at step {step}: the networks diverged")]
    NonFinite {
        /// Agent step.
        step: u64,
        /// Which metric.
        what: &'static str,
    },
    /// The agent and environment disagree on sizes.
    #[error("size mismatch: env {what} is {env}, agent expects {agent}")]
    Mismatch {
        /// Which size.
        what: &'static str,
        /// The environment's.
        env: usize,
        /// The agent's.
        agent: usize,
    },
    /// Too many consecutive divergences.
    #[error("environment diverged {count} times in a row at step {step}; last: {reason}")]
    Diverging {
        /// Agent step.
        step: u64,
        /// Consecutive divergences.
        count: usize,
        /// The last reason.
        reason: String,
    },
}

const MAX_CONSECUTIVE_DIVERGENCES: usize = 100;

/// Seed of episode `index` of `stream` (training or evaluation): every
/// reset is seeded, so an episode boundary is a complete checkpoint of the
/// environments (SplitMix64 finaliser over the combined inputs).
pub(crate) fn episode_seed(seed: u64, stream: u64, index: u64) -> u64 {
    let mut z = seed
        ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93)
        ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

const TRAIN_STREAM: u64 = 1;
const EVAL_STREAM: u64 = 2;

/// Serde metadata of a trainer snapshot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainerMeta {
    /// Agent steps taken.
    pub step: u64,
    /// Training episodes started.
    pub episodes: u64,
    /// Evaluation episodes started.
    pub eval_episodes: u64,
    /// Replay-sampling and warm-up RNG.
    pub rng: Xoshiro256PlusPlus,
    /// Every evaluation so far.
    pub history: Vec<EvalRecord>,
    /// Replay rows stored.
    pub replay_len: usize,
    /// Next replay row to write.
    pub replay_next: usize,
    /// Replay capacity the run was made with.
    pub replay_capacity: usize,
    /// Run seed.
    pub seed: u64,
    /// The running training episode, when snapshotted mid-episode (`None`
    /// between episodes, and in checkpoints of earlier versions).
    #[serde(default)]
    pub episode: Option<EpisodeState>,
}

/// A training episode in progress: what a mid-episode snapshot adds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeState {
    /// The training environment's state.
    pub env: EnvSnapshot,
    /// The current observation (f32 values widened to f64: exact in JSON).
    pub obs: Vec<f64>,
    /// Return so far.
    pub episode_return: f64,
}

/// A complete trainer snapshot, taken between episodes or, when the
/// training environment supports [`Env::snapshot`], mid-episode.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainerState {
    /// Counters, RNG, history.
    pub meta: TrainerMeta,
    /// The agent.
    pub agent: AgentState,
    /// The replay buffer's tensors (`replay.*`).
    pub replay: TensorMap,
}

/// Drives an [`Agent`] on a training and an evaluation [`Env`].
pub struct Trainer<A, E> {
    config: Checked<TrainerConfig>,
    /// The agent being trained.
    pub agent: A,
    env: E,
    eval_env: E,
    buffer: ReplayBuffer,
    batch: Batch,
    rng: Xoshiro256PlusPlus,
    spec: ActionSpec,
    step: u64,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    action: Vec<f32>,
    env_action: Vec<f32>,
    episode_return: f64,
    needs_reset: bool,
    episodes: u64,
    eval_episodes: u64,
    divergences: usize,
    history: Vec<EvalRecord>,
}

impl<A: Agent, E: Env> Trainer<A, E> {
    /// A trainer; `env` and `eval_env` must be separate instances of the same task.
    pub fn new(
        config: Checked<TrainerConfig>,
        agent: A,
        env: E,
        eval_env: E,
    ) -> Result<Self, TrainError> {
        let (o, a) = (env.observation_spec().dim, env.action_spec().dim());
        if o != agent.obs_dim() {
            return Err(TrainError::Mismatch {
                what: "observation size",
                env: o,
                agent: agent.obs_dim(),
            });
        }
        if a != agent.action_dim() {
            return Err(TrainError::Mismatch {
                what: "action size",
                env: a,
                agent: agent.action_dim(),
            });
        }
        // The configured capacity, not min(capacity, total_steps): a run
        // extended past its first total_steps continues with the same ring.
        // The rows are zeroed allocations, so the pages a short run never
        // writes are never resident.
        Ok(Self {
            buffer: ReplayBuffer::new(config.replay_capacity, o, a),
            batch: Batch::new(agent.batch_size(), o, a),
            rng: Xoshiro256PlusPlus::seed_from_u64(config.seed.wrapping_add(0x5EED)),
            spec: env.action_spec(),
            step: 0,
            obs: vec![0.0; o],
            next_obs: vec![0.0; o],
            action: vec![0.0; a],
            env_action: vec![0.0; a],
            episode_return: 0.0,
            needs_reset: true,
            episodes: 0,
            eval_episodes: 0,
            divergences: 0,
            history: Vec::new(),
            config,
            agent,
            env,
            eval_env,
        })
    }

    /// Agent steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// Every evaluation so far.
    pub fn eval_history(&self) -> &[EvalRecord] {
        &self.history
    }

    /// The replay buffer.
    pub fn buffer(&self) -> &ReplayBuffer {
        &self.buffer
    }

    /// Trains until `total_steps`, reporting to `observer`.
    pub fn run(&mut self, observer: &mut impl Observer) -> Result<(), TrainError> {
        while self.step < self.config.total_steps {
            self.advance(observer)?;
        }
        Ok(())
    }

    fn reset_env(&mut self) -> Result<(), TrainError> {
        let seed = episode_seed(self.config.seed, TRAIN_STREAM, self.episodes);
        self.episodes += 1;
        self.env
            .reset(Some(seed), &mut self.obs)
            .map_err(|source| TrainError::Env {
                step: self.step,
                source,
            })?;
        self.episode_return = 0.0;
        self.needs_reset = false;
        Ok(())
    }

    /// One agent step: act, store, schedule, learn, maybe evaluate, maybe
    /// reset (see [`ResetTiming`] for where the reset falls).
    pub fn advance(&mut self, observer: &mut impl Observer) -> Result<(), TrainError> {
        if self.needs_reset {
            self.reset_env()?;
        }
        self.choose_action()?;
        self.spec
            .rescale_from_unit(&self.action, &mut self.env_action);
        let outcome = match self.env.step(&self.env_action, &mut self.next_obs) {
            Ok(o) if o.reward.is_finite() && self.next_obs.iter().all(|x| x.is_finite()) => o,
            Ok(_) => return self.diverged(observer, "non-finite observation or reward".into()),
            Err(EnvError::Diverged { reason }) => return self.diverged(observer, reason),
            Err(source) => {
                return Err(TrainError::Env {
                    step: self.step,
                    source,
                });
            }
        };
        self.divergences = 0;
        self.buffer.push(
            &self.obs,
            &self.action,
            outcome.reward as f32,
            outcome.terminated,
            &self.next_obs,
        );
        self.episode_return += outcome.reward;
        self.agent.observe(
            &self.next_obs,
            outcome.reward,
            outcome.terminated,
            outcome.truncated,
        );
        std::mem::swap(&mut self.obs, &mut self.next_obs);
        self.step += 1;
        if outcome.done() {
            observer.on_episode(self.step, self.episode_return);
            self.agent.on_episode_end(self.episode_return);
            self.needs_reset = true;
        }
        // A full-parameter reset (SR- variants) at this step: BRO's loop
        // re-initialises before the step's gradient steps (and before the
        // agent's own schedule, so a copy there copies the fresh pi_c); the
        // DAC authors' loop after the step's updates and evaluation (below).
        let reset = self.config.reset_steps.contains(&self.step);
        if reset && self.config.reset_timing == ResetTiming::BeforeUpdates {
            self.agent.reset(self.config.reset_init, self.step);
        }
        // Algorithm 1, lines 5-7: the agent's schedules (DAC's copy) run
        // after BUFFER.ADD and before this step's gradient steps.
        self.agent.on_agent_step(self.step);
        if self.step > self.config.initial_steps {
            self.learn(observer)?;
        }
        observer.on_step(self.step);
        if self.step.is_multiple_of(self.config.eval_every) || self.step == self.config.total_steps
        {
            let record = self.evaluate()?;
            observer.on_eval(&record);
            self.history.push(record);
        }
        // The released `train_parallel.py`: `agent.update`, then
        // `evaluate_if_time_to`, then `if i in reset_list_: agent.reset()`.
        // The evaluation at a reset step scores the agent that trained up
        // to it; the next step acts with the re-initialised one.
        if reset && self.config.reset_timing == ResetTiming::AfterEvaluation {
            self.agent.reset(self.config.reset_init, self.step);
        }
        Ok(())
    }

    /// The step's action in `[-1, 1]`: uniform before `initial_steps`, the
    /// agent's exploration action after.
    fn choose_action(&mut self) -> Result<(), TrainError> {
        if self.step < self.config.initial_steps {
            for a in &mut self.action {
                *a = self.rng.random_range(-1.0f32..=1.0);
            }
        } else {
            self.agent.explore(&self.obs, &mut self.action);
            // A diverged policy is a network failure, not a bad env input.
            if !self.action.iter().all(|a| a.is_finite()) {
                return Err(TrainError::NonFinite {
                    step: self.step,
                    what: "exploration action",
                });
            }
        }
        Ok(())
    }

    /// The step's `replay_ratio` gradient steps, each on a fresh minibatch.
    fn learn(&mut self, observer: &mut impl Observer) -> Result<(), TrainError> {
        for _ in 0..self.config.replay_ratio {
            self.buffer.sample(&mut self.rng, &mut self.batch);
            let m = self.agent.update(&self.batch);
            if let Some(what) = non_finite(m) {
                return Err(TrainError::NonFinite {
                    step: self.step,
                    what,
                });
            }
            observer.on_update(self.step, m);
        }
        Ok(())
    }

    fn diverged(&mut self, observer: &mut impl Observer, reason: String) -> Result<(), TrainError> {
        self.divergences += 1;
        observer.on_divergence(self.step, &reason);
        if self.divergences >= MAX_CONSECUTIVE_DIVERGENCES {
            return Err(TrainError::Diverging {
                step: self.step,
                count: self.divergences,
                reason,
            });
        }
        self.needs_reset = true;
        Ok(())
    }

    /// Whether the trainer sits between episodes, where [`Self::state`]
    /// works whatever the environment.
    pub fn at_episode_boundary(&self) -> bool {
        self.needs_reset
    }

    /// A snapshot from which [`Self::restore`] continues bit for bit.
    /// Between episodes no environment state is saved (every reset is
    /// seeded from the episode counter); mid-episode the training
    /// environment's [`Env::snapshot`] is saved with the current observation
    /// and return, and an environment without one gives
    /// [`StateError::NotAtBoundary`]. The evaluation environment is always
    /// between episodes here.
    pub fn state(&self) -> Result<TrainerState, StateError> {
        let meta = self.meta()?;
        let mut replay = TensorMap::new();
        self.buffer.export(&mut replay);
        Ok(TrainerState {
            meta,
            agent: self.agent.export_state(),
            replay,
        })
    }

    /// The counters, RNG and history of [`Self::state`] without copying the
    /// replay buffer: with [`Self::buffer`] and the agent's `export_state`,
    /// a checkpoint writer streams the buffer from where it lies.
    pub fn meta(&self) -> Result<TrainerMeta, StateError> {
        let episode = if self.needs_reset {
            None
        } else {
            Some(EpisodeState {
                env: self.env.snapshot().ok_or(StateError::NotAtBoundary)?,
                obs: self.obs.iter().map(|&x| f64::from(x)).collect(),
                episode_return: self.episode_return,
            })
        };
        Ok(TrainerMeta {
            step: self.step,
            episodes: self.episodes,
            eval_episodes: self.eval_episodes,
            rng: self.rng.clone(),
            history: self.history.clone(),
            replay_len: self.buffer.len(),
            replay_next: self.buffer.next_row(),
            replay_capacity: self.buffer.capacity(),
            seed: self.config.seed,
            episode,
        })
    }

    /// Continues from a [`Self::state`] snapshot of a run with the same
    /// config; refuses a mismatched one, naming what differs.
    pub fn restore(&mut self, state: &TrainerState) -> Result<(), StateError> {
        let m = &state.meta;
        if m.replay_capacity != self.buffer.capacity() {
            return Err(StateError::Meta(format!(
                "replay capacity {} differs from this run's {}",
                m.replay_capacity,
                self.buffer.capacity()
            )));
        }
        if m.seed != self.config.seed {
            return Err(StateError::Meta(format!(
                "seed {} differs from this run's {}",
                m.seed, self.config.seed
            )));
        }
        if let Some(e) = &m.episode
            && e.obs.len() != self.obs.len()
        {
            return Err(StateError::Meta(format!(
                "episode observation has {} values, this task's has {}",
                e.obs.len(),
                self.obs.len()
            )));
        }
        self.agent.import_state(&state.agent)?;
        self.buffer
            .import(&state.replay, m.replay_len, m.replay_next)?;
        match &m.episode {
            Some(e) => {
                self.env
                    .restore(&e.env)
                    .map_err(|err| StateError::Meta(format!("training environment: {err}")))?;
                for (o, &x) in self.obs.iter_mut().zip(&e.obs) {
                    *o = x as f32;
                }
                self.episode_return = e.episode_return;
                self.needs_reset = false;
            }
            None => {
                self.episode_return = 0.0;
                self.needs_reset = true;
            }
        }
        self.step = m.step;
        self.episodes = m.episodes;
        self.eval_episodes = m.eval_episodes;
        self.rng = m.rng.clone();
        self.history = m.history.clone();
        self.divergences = 0;
        Ok(())
    }

    /// Runs `eval_episodes` deterministic episodes of the agent's evaluation
    /// policy on the evaluation environment (seeded once from the run seed).
    pub fn evaluate(&mut self) -> Result<EvalRecord, TrainError> {
        let mut returns = Vec::with_capacity(self.config.eval_episodes);
        let mut obs = vec![0.0; self.obs.len()];
        let mut action = vec![0.0; self.action.len()];
        let mut env_action = vec![0.0; self.action.len()];
        let step = self.step;
        let env_err = |source| TrainError::Env { step, source };
        let first_attempt = self.eval_episodes;
        let attempts_limit = first_attempt + 10 * self.config.eval_episodes as u64;
        while returns.len() < self.config.eval_episodes {
            if self.eval_episodes >= attempts_limit {
                return Err(TrainError::Diverging {
                    step,
                    count: (self.eval_episodes - first_attempt) as usize,
                    reason: "evaluation episodes keep diverging".into(),
                });
            }
            let seed = episode_seed(self.config.seed, EVAL_STREAM, self.eval_episodes);
            self.eval_episodes += 1;
            self.eval_env.reset(Some(seed), &mut obs).map_err(env_err)?;
            let mut total = 0.0;
            loop {
                self.agent.act(&obs, &mut action);
                self.spec.rescale_from_unit(&action, &mut env_action);
                match self.eval_env.step(&env_action, &mut obs) {
                    Ok(o) => {
                        total += o.reward;
                        if o.done() {
                            returns.push(total);
                            break;
                        }
                    }
                    // A diverged evaluation episode is dropped and rerun.
                    Err(EnvError::Diverged { .. }) => break,
                    Err(e) => return Err(env_err(e)),
                }
            }
        }
        let mean = returns.iter().sum::<f64>() / returns.len() as f64;
        Ok(EvalRecord {
            step,
            returns,
            mean,
        })
    }
}

/// The first quantity of `m` that is NaN or infinite, if any.
fn non_finite(m: &UpdateMetrics) -> Option<&'static str> {
    let mut first = None;
    m.visit(|name, value| {
        let finite = match value {
            Metric::Scalar(x) => x.is_finite(),
            Metric::PerDim(xs) => xs.iter().all(|x| x.is_finite()),
        };
        if !finite && first.is_none() {
            first = Some(name);
        }
    });
    first
}
