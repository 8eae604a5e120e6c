//! What one gradient step measured: four quantities every agent has, and
//! each algorithm's own under its own names ([`AlgoMetrics`]), so no field
//! is reused under another meaning and none is a placeholder.
//!
//! [`UpdateMetrics::visit`] lists exactly the quantities an algorithm
//! measured; the run logs (`metrics.jsonl`, format 2) and the Python
//! package's dicts are written from it, so they hold the same keys.

use serde::ser::{Serialize, SerializeMap, Serializer};

/// What one gradient step measured (the quantities of the paper's Figure 3).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateMetrics {
    /// Critic TD loss (eq. 1), summed over members.
    pub critic_loss: f64,
    /// The (conservative) actor's loss (eq. 2; TD3: -Q of the actor's action).
    pub actor_loss: f64,
    /// Batch mean of the ensemble mean Q_mu on replayed (s, a).
    pub q_mean: f64,
    /// Batch mean of the ensemble spread Q_sigma on replayed (s, a).
    pub q_spread: f64,
    /// What only this algorithm measures.
    pub own: AlgoMetrics,
}

/// The quantities of one algorithm family, each under its paper's name.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum AlgoMetrics {
    /// TD3 and ND-TOP: a deterministic actor, no temperature.
    #[default]
    Deterministic,
    /// SAC, RedQ and OAC: the entropy and the temperature.
    Soft(Temperature),
    /// DAC: its temperature, optimism beta_ub and optimistic step.
    Dac(DacMetrics),
    /// BRO: its temperature, optimism beta_o and optimistic step.
    Bro(BroMetrics),
}

/// A maximum-entropy actor's entropy and temperature.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Temperature {
    /// Entropy estimate -mean(log pi_c) before the actor step.
    pub entropy: f64,
    /// Temperature alpha after the step.
    pub alpha: f64,
}

/// The optimistic actor's step (DAC's eqs. 7-10; BRO's steps 3 and 5).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OptimisticStep {
    /// Optimistic actor loss (DAC's eq. 7).
    pub loss: f64,
    /// KL penalty weight after the step (DAC's tau, BRO's tau_kl).
    pub tau: f64,
    /// Empirical KL per action dimension, KL / |A| (eq. 9).
    pub kl: f64,
    /// Batch-mean KL of each action dimension.
    pub kl_per_dim: Vec<f64>,
}

impl OptimisticStep {
    /// Overwrites the step's values, reusing the per-dimension buffer.
    pub(crate) fn record(
        &mut self,
        loss: f64,
        tau: f64,
        kl: f64,
        per_dim: impl Iterator<Item = f64>,
    ) {
        (self.loss, self.tau, self.kl) = (loss, tau, kl);
        self.kl_per_dim.clear();
        self.kl_per_dim.extend(per_dim);
    }

    /// A copy of the step in `buf` (a previous step's buffer, from
    /// [`UpdateMetrics::take_kl_buffer`]), so a step's metrics are
    /// reported without allocating.
    pub(crate) fn copied_into(&self, mut buf: Vec<f64>) -> OptimisticStep {
        buf.clear();
        buf.extend_from_slice(&self.kl_per_dim);
        OptimisticStep {
            loss: self.loss,
            tau: self.tau,
            kl: self.kl,
            kl_per_dim: buf,
        }
    }
}

/// DAC's own quantities.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DacMetrics {
    /// pi_c's entropy and alpha.
    pub temperature: Temperature,
    /// Optimism beta_ub after the step (fixed in "-pi" and "-beta").
    pub beta_ub: f64,
    /// pi_o's step; `None` for "-pi", which trains no pi_o.
    pub optimistic: Option<OptimisticStep>,
}

/// BRO's own quantities.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BroMetrics {
    /// pi_c's entropy and alpha.
    pub temperature: Temperature,
    /// Optimism beta_o after the step.
    pub beta_o: f64,
    /// pi_o's step (its KL weight is tau_kl).
    pub optimistic: OptimisticStep,
}

/// One measured quantity, as [`UpdateMetrics::visit`] hands it out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Metric<'a> {
    /// A number.
    Scalar(f64),
    /// One number per action dimension.
    PerDim(&'a [f64]),
}

impl UpdateMetrics {
    /// Calls `f` with the name and value of every quantity this step
    /// measured: the four common ones, then the algorithm's own.
    pub fn visit(&self, mut f: impl FnMut(&'static str, Metric<'_>)) {
        let mut scalar = |name, x| f(name, Metric::Scalar(x));
        scalar("critic_loss", self.critic_loss);
        scalar("actor_loss", self.actor_loss);
        scalar("q_mean", self.q_mean);
        scalar("q_spread", self.q_spread);
        let temperature = |t: &Temperature, f: &mut dyn FnMut(&'static str, Metric<'_>)| {
            f("entropy", Metric::Scalar(t.entropy));
            f("alpha", Metric::Scalar(t.alpha));
        };
        let optimistic = |o: &OptimisticStep, tau, f: &mut dyn FnMut(&'static str, Metric<'_>)| {
            f("optimistic_loss", Metric::Scalar(o.loss));
            f(tau, Metric::Scalar(o.tau));
            f("kl", Metric::Scalar(o.kl));
            f("kl_per_dim", Metric::PerDim(&o.kl_per_dim));
        };
        match &self.own {
            AlgoMetrics::Deterministic => {}
            AlgoMetrics::Soft(t) => temperature(t, &mut f),
            AlgoMetrics::Dac(d) => {
                temperature(&d.temperature, &mut f);
                f("beta_ub", Metric::Scalar(d.beta_ub));
                if let Some(o) = &d.optimistic {
                    optimistic(o, "tau", &mut f);
                }
            }
            AlgoMetrics::Bro(b) => {
                temperature(&b.temperature, &mut f);
                f("beta_o", Metric::Scalar(b.beta_o));
                optimistic(&b.optimistic, "tau_kl", &mut f);
            }
        }
    }

    /// The temperature, for the algorithms that have one.
    pub fn temperature(&self) -> Option<&Temperature> {
        match &self.own {
            AlgoMetrics::Deterministic => None,
            AlgoMetrics::Soft(t) => Some(t),
            AlgoMetrics::Dac(d) => Some(&d.temperature),
            AlgoMetrics::Bro(b) => Some(&b.temperature),
        }
    }

    /// The optimistic actor's step, for the algorithms that train one.
    pub fn optimistic(&self) -> Option<&OptimisticStep> {
        match &self.own {
            AlgoMetrics::Dac(d) => d.optimistic.as_ref(),
            AlgoMetrics::Bro(b) => Some(&b.optimistic),
            _ => None,
        }
    }

    /// DAC's own quantities, if these are DAC's metrics.
    pub fn dac(&self) -> Option<&DacMetrics> {
        match &self.own {
            AlgoMetrics::Dac(d) => Some(d),
            _ => None,
        }
    }

    /// The per-dimension KL buffer of the previous step, emptied, so the
    /// next step refills it without allocating.
    pub(crate) fn take_kl_buffer(&mut self) -> Vec<f64> {
        let mut buf = match &mut self.own {
            AlgoMetrics::Dac(DacMetrics {
                optimistic: Some(o),
                ..
            }) => std::mem::take(&mut o.kl_per_dim),
            AlgoMetrics::Bro(b) => std::mem::take(&mut b.optimistic.kl_per_dim),
            _ => Vec::new(),
        };
        buf.clear();
        buf
    }
}

/// A map of exactly the quantities [`UpdateMetrics::visit`] lists.
impl Serialize for UpdateMetrics {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(None)?;
        let mut result = Ok(());
        self.visit(|name, value| {
            if result.is_ok() {
                result = match value {
                    Metric::Scalar(x) => map.serialize_entry(name, &x),
                    Metric::PerDim(xs) => map.serialize_entry(name, xs),
                };
            }
        });
        result?;
        map.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(m: &UpdateMetrics) -> Vec<&'static str> {
        let mut out = Vec::new();
        m.visit(|name, _| out.push(name));
        out
    }

    fn step() -> OptimisticStep {
        OptimisticStep {
            loss: 1.0,
            tau: 2.0,
            kl: 3.0,
            kl_per_dim: vec![3.0, 3.0],
        }
    }

    #[test]
    fn each_algorithm_lists_its_own_keys_once() {
        let common = ["critic_loss", "actor_loss", "q_mean", "q_spread"];
        let t = Temperature::default();
        let cases: [(AlgoMetrics, &[&str]); 5] = [
            (AlgoMetrics::Deterministic, &[]),
            (AlgoMetrics::Soft(t), &["entropy", "alpha"]),
            (
                AlgoMetrics::Dac(DacMetrics {
                    temperature: t,
                    beta_ub: 0.5,
                    optimistic: Some(step()),
                }),
                &[
                    "entropy",
                    "alpha",
                    "beta_ub",
                    "optimistic_loss",
                    "tau",
                    "kl",
                    "kl_per_dim",
                ],
            ),
            (
                AlgoMetrics::Dac(DacMetrics {
                    temperature: t,
                    beta_ub: 0.5,
                    optimistic: None,
                }),
                &["entropy", "alpha", "beta_ub"],
            ),
            (
                AlgoMetrics::Bro(BroMetrics {
                    temperature: t,
                    beta_o: 0.5,
                    optimistic: step(),
                }),
                &[
                    "entropy",
                    "alpha",
                    "beta_o",
                    "optimistic_loss",
                    "tau_kl",
                    "kl",
                    "kl_per_dim",
                ],
            ),
        ];
        for (own, want) in cases {
            let m = UpdateMetrics {
                own,
                ..UpdateMetrics::default()
            };
            let mut expected = common.to_vec();
            expected.extend(want);
            assert_eq!(keys(&m), expected, "{:?}", m.own);
        }
    }

    #[test]
    fn serialises_as_the_visited_map() {
        let m = UpdateMetrics {
            critic_loss: 1.5,
            q_mean: f64::NAN,
            own: AlgoMetrics::Bro(BroMetrics {
                temperature: Temperature {
                    entropy: -1.0,
                    alpha: 0.25,
                },
                beta_o: 0.5,
                optimistic: step(),
            }),
            ..UpdateMetrics::default()
        };
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(
            json,
            "{\"critic_loss\":1.5,\"actor_loss\":0.0,\"q_mean\":null,\"q_spread\":0.0,\
             \"entropy\":-1.0,\"alpha\":0.25,\"beta_o\":0.5,\"optimistic_loss\":1.0,\
             \"tau_kl\":2.0,\"kl\":3.0,\"kl_per_dim\":[3.0,3.0]}"
        );
    }
}
