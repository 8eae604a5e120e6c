//! ND-TOP's bandit (Moskovitz et al., 2021, `bandit.py`): an Exp3-like
//! choice of the optimism coefficient beta per episode, fed by the change
//! of the episode return.
//!
//! - choose: `p_k = exp(w_k) / sum_j exp(w_j)`, `k ~ p`, `beta = arms[k]`;
//! - update with the episode's return R: `f = R - R_prev`, `R_prev = R`;
//!   F keeps the last `window` values of f; `f_hat = (f - mean F) /
//!   (std F + 1e-4)` (population std; 0 while F holds one value); only the
//!   played arm moves: `w_k = decay w_k`, then
//!   `w_k += lr f_hat / max(exp(w_k), 1e-4)`.

use std::collections::VecDeque;

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::state::{AgentMeta, StateError, Tensor, TensorData, TensorMap, get_f64};

/// The bandit's hyperparameters (Table 1 and TOP's code).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BanditConfig {
    /// The arms: values of beta in the paper's additive convention
    /// (Table 1's [0, 1] in the code's subtractive one: beta in {-1, 0}, A7).
    pub arms: Vec<f64>,
    /// Learning rate eta (Table 1: 0.1).
    pub learning_rate: f64,
    /// Feedback window (5).
    pub window: usize,
    /// Weight decay of the played arm (0.9).
    pub decay: f64,
    /// Whether a full-parameter reset also resets the bandit (A11: kept).
    pub reset_with_agent: bool,
}

impl Default for BanditConfig {
    fn default() -> Self {
        Self {
            arms: vec![-1.0, 0.0],
            learning_rate: 0.1,
            window: 5,
            decay: 0.9,
            reset_with_agent: false,
        }
    }
}

/// The bandit's state.
#[derive(Clone, Debug)]
pub struct Bandit {
    config: BanditConfig,
    weights: Vec<f64>,
    feedback: VecDeque<f64>,
    previous_return: f64,
    arm: usize,
    rng: Xoshiro256PlusPlus,
}

impl Bandit {
    /// Equal weights, an empty window, and the first episode's arm drawn.
    pub fn new(config: BanditConfig, seed: u64) -> Self {
        let mut b = Self {
            weights: vec![0.0; config.arms.len()],
            feedback: VecDeque::with_capacity(config.window + 1),
            previous_return: 0.0,
            arm: 0,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            config,
        };
        b.choose();
        b
    }

    /// Back to the initial weights and window (the RNG keeps running).
    pub fn reset(&mut self) {
        self.weights.fill(0.0);
        self.feedback.clear();
        self.previous_return = 0.0;
        self.choose();
    }

    /// The arm probabilities `softmax(w)`.
    pub fn probabilities(&self) -> Vec<f64> {
        let max = self
            .weights
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = self.weights.iter().map(|w| (w - max).exp()).collect();
        let total: f64 = e.iter().sum();
        e.iter().map(|x| x / total).collect()
    }

    /// The arm played in the current episode.
    pub fn arm(&self) -> usize {
        self.arm
    }

    /// beta of the current episode.
    pub fn beta(&self) -> f64 {
        self.config.arms[self.arm]
    }

    /// The arm weights w.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    fn choose(&mut self) {
        let (max, n) = (
            self.weights
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max),
            self.weights.len(),
        );
        let total: f64 = self.weights.iter().map(|w| (w - max).exp()).sum();
        let mut u = self.rng.random::<f64>() * total;
        self.arm = n - 1;
        for (k, w) in self.weights.iter().enumerate() {
            u -= (w - max).exp();
            if u < 0.0 {
                self.arm = k;
                break;
            }
        }
    }

    /// Feeds the return of the episode just ended to the arm played in it,
    /// then draws the next episode's arm.
    pub fn update(&mut self, episode_return: f64) {
        let f = episode_return - self.previous_return;
        self.previous_return = episode_return;
        self.feedback.push_back(f);
        while self.feedback.len() > self.config.window {
            self.feedback.pop_front();
        }
        let n = self.feedback.len() as f64;
        let mean = self.feedback.iter().sum::<f64>() / n;
        let f_hat = if self.feedback.len() > 1 {
            let var = self
                .feedback
                .iter()
                .map(|x| (x - mean).powi(2))
                .sum::<f64>()
                / n;
            (f - mean) / (var.sqrt() + 1e-4)
        } else {
            0.0
        };
        let w = &mut self.weights[self.arm];
        *w *= self.config.decay;
        *w += self.config.learning_rate * f_hat / w.exp().max(1e-4);
        self.choose();
    }

    /// Adds the bandit (`bandit.weights`, `bandit.window`, `bandit.state` =
    /// [previous return, arm], RNG `bandit`) to a snapshot.
    pub fn export(&self, tensors: &mut TensorMap, meta: &mut AgentMeta) {
        let mut put = |name: &str, data: Vec<f64>| {
            tensors.insert(
                name.to_string(),
                Tensor {
                    shape: vec![data.len()],
                    data: TensorData::F64(data),
                },
            );
        };
        put("bandit.weights", self.weights.clone());
        put("bandit.window", self.feedback.iter().copied().collect());
        put("bandit.state", vec![self.previous_return, self.arm as f64]);
        meta.rngs.insert("bandit".into(), self.rng.clone());
    }

    /// Restores what [`Self::export`] wrote.
    pub fn import(&mut self, tensors: &TensorMap, meta: &AgentMeta) -> Result<(), StateError> {
        let weights = get_f64(tensors, "bandit.weights", &[self.weights.len()])?.to_vec();
        let len = tensors
            .get("bandit.window")
            .ok_or_else(|| StateError::Missing("bandit.window".into()))?
            .shape
            .first()
            .copied()
            .unwrap_or(0);
        if len > self.config.window {
            return Err(StateError::Meta(format!(
                "bandit window of {len} values, more than the configured {}",
                self.config.window
            )));
        }
        let window = get_f64(tensors, "bandit.window", &[len])?;
        let state = get_f64(tensors, "bandit.state", &[2])?;
        let arm = state[1] as usize;
        if arm >= self.weights.len() {
            return Err(StateError::Meta(format!("bandit arm {arm} out of range")));
        }
        self.weights = weights;
        self.feedback = window.iter().copied().collect();
        self.previous_return = state[0];
        self.arm = arm;
        self.rng = meta.rng("bandit")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn improving_returns_raise_the_played_arm_and_only_it() {
        let mut b = Bandit::new(BanditConfig::default(), 1);
        let p0 = b.probabilities();
        assert_eq!(p0, vec![0.5, 0.5]);
        // Always feed arm 0 rising returns: force the arm each time.
        let mut r = 0.0;
        for i in 0..20 {
            b.arm = 0;
            r += 10.0 + i as f64;
            let other = b.weights[1];
            b.update(r);
            assert_eq!(b.weights[1], other, "an unplayed arm moved");
        }
        assert!(b.probabilities()[0] > 0.5, "{:?}", b.probabilities());
        assert!(b.feedback.len() <= 5);
    }

    #[test]
    fn equal_returns_give_no_nan_and_the_first_feedback_is_neutral() {
        let mut b = Bandit::new(BanditConfig::default(), 2);
        b.update(0.0);
        assert_eq!(b.weights, vec![0.0, 0.0], "one feedback value: f_hat = 0");
        for _ in 0..10 {
            b.update(0.0);
        }
        assert!(b.weights.iter().all(|w| w.is_finite()));
        assert!(b.probabilities().iter().all(|p| p.is_finite()));
    }

    #[test]
    fn arms_are_drawn_by_their_probabilities() {
        let mut b = Bandit::new(BanditConfig::default(), 3);
        b.weights = vec![(3.0f64).ln(), 0.0]; // p = [0.75, 0.25]
        let mut zeros = 0;
        for _ in 0..20_000 {
            b.choose();
            zeros += usize::from(b.arm == 0);
        }
        let share = zeros as f64 / 20_000.0;
        assert!((share - 0.75).abs() < 0.02, "{share}");
    }

    #[test]
    fn snapshots_round_trip() {
        let mut b = Bandit::new(BanditConfig::default(), 4);
        for r in [3.0, 7.0, 2.0] {
            b.update(r);
        }
        let (mut t, mut m) = (TensorMap::new(), AgentMeta::default());
        b.export(&mut t, &mut m);
        let mut c = Bandit::new(BanditConfig::default(), 9);
        c.import(&t, &m).unwrap();
        b.update(5.0);
        c.update(5.0);
        assert_eq!((b.weights.clone(), b.arm), (c.weights.clone(), c.arm));
    }
}
