//! The observation and reward normalisers ([`Normalized`], after SimbaV2's
//! `scale_rl/agents/wrappers`): their statistics against closed forms
//! computed here, one transition late; what the wrapped agent sees when it
//! acts and learns; that acting moves nothing; the trainer feeding them
//! during the uniform warm-up; and an exact snapshot restore.

use dac_core::config::ResetInit;
use dac_core::envs::Pendulum;
use dac_core::replay::Batch;
use dac_core::{
    Agent, AgentState, NormalizeConfig, Normalized, RunningMeanStd, StateError, Trainer,
    TrainerConfig, UpdateMetrics,
};

/// An agent that records what it is given.
#[derive(Default)]
struct Probe {
    obs: Vec<f32>,
    batch: Option<Batch>,
    metrics: UpdateMetrics,
}

impl Agent for Probe {
    fn name(&self) -> &'static str {
        "probe"
    }
    fn obs_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn batch_size(&self) -> usize {
        2
    }
    fn explore(&mut self, obs: &[f32], action: &mut [f32]) {
        self.obs = obs.to_vec();
        action.fill(0.0);
    }
    fn act(&mut self, obs: &[f32], action: &mut [f32]) {
        self.explore(obs, action)
    }
    fn update(&mut self, batch: &Batch) -> &UpdateMetrics {
        self.batch = Some(batch.clone());
        &self.metrics
    }
    fn reset(&mut self, _: ResetInit, _: u64) {}
    fn export_state(&self) -> AgentState {
        let mut s = AgentState::default();
        s.meta.algo = "probe".into();
        s
    }
    fn import_state(&mut self, _: &AgentState) -> Result<(), StateError> {
        Ok(())
    }
}

const GAMMA: f64 = 0.99;

fn wrapped() -> Normalized<Probe> {
    Normalized::new(
        Probe::default(),
        NormalizeConfig {
            observations: true,
            rewards: Some(5.0),
            discount: GAMMA,
        },
    )
}

/// The transitions the tests feed: (next observation, reward, done).
fn transitions() -> Vec<([f32; 3], f64, bool)> {
    vec![
        ([1.0, -2.0, 0.5], 1.5, false),
        ([3.0, 0.0, -1.0], -0.5, false),
        ([2.0, 4.0, 2.5], 2.0, true),
        ([0.5, 1.0, 1.0], 0.25, false),
        ([-1.0, 2.0, 0.0], 1.0, false),
    ]
}

/// Gymnasium's running statistics combine the initial pseudo-sample (weight
/// 1e-4, mean 0, variance 1) with the samples: the combined mean and the
/// combined second moment about it.
fn closed_form(samples: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let c0 = 1e-4;
    let n = samples.len() as f64 + c0;
    let d = samples[0].len();
    let mean: Vec<f64> = (0..d)
        .map(|j| samples.iter().map(|s| s[j]).sum::<f64>() / n)
        .collect();
    let var = (0..d)
        .map(|j| {
            (c0 * (1.0 + mean[j] * mean[j])
                + samples
                    .iter()
                    .map(|s| (s[j] - mean[j]).powi(2))
                    .sum::<f64>())
                / n
        })
        .collect();
    (mean, var)
}

#[test]
fn running_mean_std_equals_the_pooled_closed_form() {
    let samples: Vec<Vec<f64>> = transitions()
        .iter()
        .map(|t| t.0.iter().map(|&x| f64::from(x)).collect())
        .collect();
    let mut rms = RunningMeanStd::new(3);
    for s in &samples {
        rms.update(s.iter().copied());
    }
    let (mean, var) = closed_form(&samples);
    for j in 0..3 {
        assert!((rms.mean[j] - mean[j]).abs() < 1e-12 && (rms.var[j] - var[j]).abs() < 1e-12);
    }
    assert!((rms.count - (5.0 + 1e-4)).abs() < 1e-12);
}

/// Each transition enters the statistics when the next one arrives, so the
/// minibatch and the actions of a step see every transition before it; the
/// wrapped agent learns from normalised observations and rewards divided by
/// `max(sqrt(var(G) + 1e-8), max|G| / g_max)`, `G` the discounted return,
/// which a done transition restarts at its own reward.
#[test]
fn statistics_trail_by_one_transition_and_reach_the_agent() {
    let mut a = wrapped();
    let ts = transitions();
    a.observe(&ts[0].0, ts[0].1, false, ts[0].2);
    assert_eq!(
        a.observation_stats(),
        &RunningMeanStd::new(3),
        "the first transition waits"
    );
    for t in &ts[1..] {
        a.observe(&t.0, t.1, false, t.2);
    }
    // Four transitions applied, the fifth held.
    let applied: Vec<Vec<f64>> = ts[..4]
        .iter()
        .map(|t| t.0.iter().map(|&x| f64::from(x)).collect())
        .collect();
    let (mean, var) = closed_form(&applied);
    let s = a.observation_stats();
    for j in 0..3 {
        assert!((s.mean[j] - mean[j]).abs() < 1e-12 && (s.var[j] - var[j]).abs() < 1e-12);
    }
    // `G <- gamma (1 - done) G + r` with the transition's own done, as the
    // released wrapper (and Gymnasium's NormalizeReward).
    let mut g = 0.0;
    let mut gs = Vec::new();
    for t in &ts[..4] {
        g = if t.2 { 0.0 } else { GAMMA * g } + t.1;
        gs.push(vec![g]);
    }
    let (_, g_var) = closed_form(&gs);
    let g_max = gs.iter().map(|g| g[0].abs()).fold(0.0, f64::max);
    let divisor = (g_var[0] + 1e-8).sqrt().max(g_max / 5.0);
    assert!((a.reward_divisor() - divisor).abs() < 1e-12);
    // A minibatch reaches the agent normalised.
    let mut b = Batch::new(2, 3, 1);
    b.obs = vec![1.0, 2.0, 3.0, -1.0, 0.0, 1.0];
    b.next_obs = vec![0.0, 0.5, 1.0, 2.0, 2.0, 2.0];
    b.reward = vec![1.0, -3.0];
    b.mask = vec![1.0, 0.0];
    a.update(&b);
    let seen = a.inner().batch.clone().unwrap();
    for (k, (&got, &raw)) in seen.obs.iter().zip(&b.obs).enumerate() {
        let want = (f64::from(raw) - mean[k % 3]) / (var[k % 3] + 1e-8).sqrt();
        assert!((f64::from(got) - want).abs() < 1e-6, "obs {k}");
    }
    for (&got, &raw) in seen.reward.iter().zip(&b.reward) {
        assert!((f64::from(got) - f64::from(raw) / divisor).abs() < 1e-6);
    }
    assert_eq!(seen.mask, b.mask);
    // Acting normalises too, and moves nothing.
    let before = a.observation_stats().clone();
    let mut action = [0.0f32];
    a.act(&[1.0, 2.0, 3.0], &mut action);
    assert!((f64::from(a.inner().obs[0]) - (1.0 - mean[0]) / (var[0] + 1e-8).sqrt()).abs() < 1e-6);
    assert_eq!(a.observation_stats(), &before);
}

/// The trainer feeds every transition, the uniform warm-up's included: after
/// 50 warm-up steps 49 observations are in the statistics.
#[test]
fn the_trainer_feeds_the_warm_up_too() {
    let config = TrainerConfig {
        total_steps: 50,
        initial_steps: 100,
        eval_every: 1000,
        eval_episodes: 1,
        ..TrainerConfig::default()
    };
    let agent = Normalized::new(
        Probe::default(),
        NormalizeConfig {
            observations: true,
            rewards: Some(5.0),
            discount: GAMMA,
        },
    );
    let mut t = Trainer::new(
        config.check().unwrap(),
        agent,
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap();
    t.run(&mut ()).unwrap();
    assert!((t.agent.observation_stats().count - (49.0 + 1e-4)).abs() < 1e-9);
}

/// A snapshot (statistics and the held transition) restores exactly.
#[test]
fn a_snapshot_restores_the_statistics_and_the_held_transition() {
    let ts = transitions();
    let mut a = wrapped();
    for t in &ts[..3] {
        a.observe(&t.0, t.1, false, t.2);
    }
    let mut b = wrapped();
    b.import_state(&a.export_state()).unwrap();
    for t in &ts[3..] {
        a.observe(&t.0, t.1, false, t.2);
        b.observe(&t.0, t.1, false, t.2);
    }
    assert_eq!(a.observation_stats(), b.observation_stats());
    assert_eq!(a.reward_divisor().to_bits(), b.reward_divisor().to_bits());
    assert_eq!(a.export_state().tensors, b.export_state().tensors);
}
