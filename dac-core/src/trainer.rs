//! The training loop: uniform-random warm-up, then per agent step one
//! exploration action, one stored transition and `replay_ratio` gradient
//! steps; deterministic evaluation on a separate environment every
//! `eval_every` steps; the agent's own schedules (DAC's copy) after each step.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::agents::{Agent, UpdateMetrics};
use crate::config::{Checked, TrainerConfig};
use crate::env::{ActionSpec, Env, EnvError};
use crate::replay::{Batch, ReplayBuffer};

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
    /// A gradient step produced a non-finite loss or statistic.
    #[error("non-finite {what} after update at step {step}: the networks diverged")]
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
    first_reset: bool,
    eval_seeded: bool,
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
        let capacity = config
            .replay_capacity
            .min(config.total_steps as usize)
            .max(1);
        Ok(Self {
            buffer: ReplayBuffer::new(capacity, o, a),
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
            first_reset: true,
            eval_seeded: false,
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
        let seed = self.first_reset.then_some(self.config.seed);
        self.first_reset = false;
        self.env
            .reset(seed, &mut self.obs)
            .map_err(|source| TrainError::Env {
                step: self.step,
                source,
            })?;
        self.episode_return = 0.0;
        self.needs_reset = false;
        Ok(())
    }

    /// One agent step: act, store, learn, schedule, maybe evaluate.
    pub fn advance(&mut self, observer: &mut impl Observer) -> Result<(), TrainError> {
        if self.needs_reset {
            self.reset_env()?;
        }
        if self.step < self.config.initial_steps {
            for a in &mut self.action {
                *a = self.rng.random_range(-1.0f32..=1.0);
            }
        } else {
            self.agent.explore(&self.obs, &mut self.action);
        }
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
        std::mem::swap(&mut self.obs, &mut self.next_obs);
        self.step += 1;
        if outcome.done() {
            observer.on_episode(self.step, self.episode_return);
            self.needs_reset = true;
        }
        if self.step > self.config.initial_steps {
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
        }
        self.agent.on_agent_step(self.step);
        observer.on_step(self.step);
        if self.step.is_multiple_of(self.config.eval_every) {
            let record = self.evaluate()?;
            observer.on_eval(&record);
            self.history.push(record);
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

    /// Runs `eval_episodes` deterministic episodes of the agent's evaluation
    /// policy on the evaluation environment (seeded once from the run seed).
    pub fn evaluate(&mut self) -> Result<EvalRecord, TrainError> {
        let mut returns = Vec::with_capacity(self.config.eval_episodes);
        let mut obs = vec![0.0; self.obs.len()];
        let mut action = vec![0.0; self.action.len()];
        let mut env_action = vec![0.0; self.action.len()];
        let step = self.step;
        let env_err = |source| TrainError::Env { step, source };
        while returns.len() < self.config.eval_episodes {
            let seed = (!self.eval_seeded).then(|| self.config.seed.wrapping_add(1_000_003));
            self.eval_seeded = true;
            self.eval_env.reset(seed, &mut obs).map_err(env_err)?;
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

fn non_finite(m: &UpdateMetrics) -> Option<&'static str> {
    let checks = [
        ("critic_loss", m.critic_loss),
        ("actor_loss", m.actor_loss),
        ("q_mean", m.q_mean),
        ("alpha", m.alpha),
        ("optimistic_loss", m.optimistic_loss.unwrap_or(0.0)),
        ("kl", m.kl.unwrap_or(0.0)),
    ];
    checks
        .into_iter()
        .find(|(_, v)| !v.is_finite())
        .map(|(n, _)| n)
}
