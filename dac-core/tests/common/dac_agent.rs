//! The small f64 DAC that dac_behaviour.rs and dac_ablations.rs examine, and
//! the references they build by hand: its config, construction and
//! training, its actors' parameters, mean and std, the KL of eq. 8 and the
//! TD loss of eq. 1 from scratch.

use dac_core::config::CommonConfig;
use dac_core::losses;
use dac_core::nets::Actor;
use dac_core::replay::Batch;
use dac_core::{Agent, CopySchedule, Dac, DacConfig, OptimisticInit};
use dac_nn::Faer;

pub const OBS: usize = 3;

pub const ACT: usize = 2;

pub const BATCH: usize = 64;

pub fn random_batch(seed: u64) -> Batch {
    super::random_batch(seed, BATCH, OBS, ACT)
}

pub type Agent64 = Dac<Faer<f64>>;

pub fn config(init: OptimisticInit, schedule: CopySchedule) -> DacConfig {
    DacConfig {
        common: CommonConfig {
            actor_hidden: vec![32, 32],
            critic_hidden: vec![32, 32],
            batch_size: BATCH,
            ..CommonConfig::default()
        },
        optimistic_init: init,
        copy_schedule: schedule,
        ..DacConfig::default()
    }
}

pub fn agent(init: OptimisticInit, schedule: CopySchedule, seed: u64) -> Agent64 {
    Dac::new(
        Faer::<f64>::new(1),
        config(init, schedule).check().unwrap(),
        OBS,
        ACT,
        seed,
    )
}

/// `n` gradient steps on seeded random batches, so that both actors, the
/// Adam moments and the adjusters have all moved away from their start.
pub fn train(dac: &mut Agent64, n: u64) {
    for i in 0..n {
        dac.update(&random_batch(100 + i));
    }
}

pub fn pi_c(dac: &Agent64) -> Vec<f64> {
    dac.core.actor.model.to_host(&dac.core.backend)
}

pub fn pi_o(dac: &Agent64) -> Vec<f64> {
    dac.optimistic.model.to_host(&dac.core.backend)
}

/// `(mean, std)` of an actor at one observation (temperature 1, the
/// unscaled std).
pub fn mean_std(actor: &mut Actor<Faer<f64>>, b: &Faer<f64>, obs: &[f32]) -> (Vec<f64>, Vec<f64>) {
    actor.forward(b, obs, &[0.0; ACT], 1.0);
    (actor.sample.mean.clone(), actor.sample.std.clone())
}

/// Batch-mean KL(pi_o || pi_c) per action dimension on `obs` (eq. 8).
pub fn kl_per_dim(o: &mut Actor<Faer<f64>>, c: &mut Actor<Faer<f64>>, obs: &[f32]) -> f64 {
    let b = Faer::<f64>::new(1);
    let noise = vec![0.0; BATCH * ACT];
    o.forward(&b, obs, &noise, 1.0);
    c.forward(&b, obs, &noise, 1.0);
    let (os, cs) = (&o.sample, &c.sample);
    let n = BATCH * ACT;
    let (mut gm, mut gl, mut pd) = (vec![0.0; n], vec![0.0; n], vec![0.0; ACT]);
    losses::kl_penalty(
        losses::NormalPair {
            mean_o: &os.mean,
            log_std_o: &os.log_std,
            mean_c: &cs.mean,
            log_std_c: &cs.log_std,
            dim: ACT,
        },
        1.0,
        &mut gm,
        &mut gl,
        &mut pd,
    ) / ACT as f64
}

/// Eq. 1's loss from scratch on `batch`, with `a' ~ actor(.|s')` drawn from
/// `noise`, the target critic and temperature of `critic_of`.
pub fn td_loss(
    critic_of: &mut Agent64,
    actor: &mut Actor<Faer<f64>>,
    batch: &Batch,
    noise: &[f64],
) -> f64 {
    let alpha = critic_of.core.alpha();
    td_loss_with(critic_of, actor, batch, noise, alpha)
}

/// [`td_loss`] with the entropy term's temperature given (0: none).
pub fn td_loss_with(
    critic_of: &mut Agent64,
    actor: &mut Actor<Faer<f64>>,
    batch: &Batch,
    noise: &[f64],
    alpha: f64,
) -> f64 {
    let b = Faer::<f64>::new(1);
    let c = critic_of.config().common.clone();
    actor.forward(&b, &batch.next_obs, noise, 1.0);
    let core = &mut critic_of.core;
    core.critic
        .forward_target(&b, &batch.next_obs, &actor.sample.action);
    let mut y = vec![0.0; BATCH];
    losses::td_target(
        &batch.reward,
        &batch.mask,
        &core.critic.q_target,
        c.num_critics,
        &actor.sample.log_prob,
        losses::Bootstrap {
            alpha,
            discount: c.discount,
            pessimism: c.pessimism,
        },
        &mut y,
    );
    let action: Vec<f64> = batch.action.iter().map(|&x| x as f64).collect();
    core.critic.forward(&b, &batch.obs, &action);
    let mut g = vec![0.0; c.num_critics * BATCH];
    losses::critic_loss(&core.critic.q, &y, c.num_critics, &mut g)
}

/// A standalone copy of pi_c (or pi_o) of `dac`.
pub fn snapshot_actor(dac: &Agent64, optimistic: bool) -> Actor<Faer<f64>> {
    let (spec, values) = if optimistic {
        (dac.optimistic.spec.clone(), pi_o(dac))
    } else {
        (dac.core.actor.spec.clone(), pi_c(dac))
    };
    Actor::new(
        &Faer::<f64>::new(1),
        spec,
        &values,
        dac_core::optim::AdamHyper::NETWORK,
    )
}
