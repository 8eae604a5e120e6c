//! One BRO update (Nauman et al., 2024; the released `bro_learner.py`'s
//! `update`) rebuilt from its public steps in the code's order: critic and
//! Polyak, pi_c with the new critic, pi_o with the new pi_c, then alpha and
//! the adjusters from pi_c's and pi_o's pre-update estimates; and pi_o's KL,
//! `sum_k shift_k^2 / (2 std_c_k^2)` per state, against a hand computation.
//! f64 backend.

use dac_core::BroConfig;
use dac_core::replay::Batch;
use dac_core::{Agent, AlgoMetrics, Backend, Bro};
use dac_nn::Faer;

mod common;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_xoshiro::Xoshiro256PlusPlus;

const OBS: usize = 4;
const ACT: usize = 2;
const BATCH: usize = 8;

type F = Faer<f64>;

fn random_batch(seed: u64) -> Batch {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut b = Batch::new(BATCH, OBS, ACT);
    for x in b.obs.iter_mut().chain(b.next_obs.iter_mut()) {
        *x = rng.sample::<f32, _>(StandardNormal);
    }
    for x in &mut b.action {
        *x = rng.random_range(-0.9f32..0.9);
    }
    for r in &mut b.reward {
        *r = rng.random_range(0.0f32..1.0);
    }
    b.mask.fill(1.0);
    b
}

fn bro(seed: u64) -> Bro<F> {
    let config = BroConfig {
        // A visible shift, so that the KL is far from 0.
        shift_gain: 1.0,
        ..common::small_bro(8, 1, BATCH, 5)
    };
    Bro::new(F::new(1), config.check().unwrap(), OBS, ACT, seed)
}

/// Standard-normal draws, as the agent's noise stream makes them.
fn fill(rng: &mut Xoshiro256PlusPlus, buf: &mut [f64]) {
    for x in buf {
        *x = rng.sample::<f64, _>(StandardNormal);
    }
}

/// pi_o's KL per action dimension, `mean_b sum_k shift^2 / (2 std_c^2) /
/// |A|`, with pi_c's mean and std and the shift network's output computed
/// here from the agent's current parameters.
fn hand_kl(a: &mut Bro<F>, batch: &Batch) -> f64 {
    let b = F::new(1);
    let noise = vec![0.0; BATCH * ACT];
    a.core.actor.forward(&b, &batch.obs, &noise, 1.0);
    let (mu, sd) = (
        a.core.actor.sample.mean.clone(),
        a.core.actor.sample.std.clone(),
    );
    let mut input = Vec::new();
    for j in 0..BATCH {
        input.extend(batch.obs[j * OBS..(j + 1) * OBS].iter().map(|&x| x as f64));
        input.extend_from_slice(&mu[j * ACT..(j + 1) * ACT]);
    }
    let mut tape = b.new_tape(&a.optimistic.spec);
    let shift = b
        .mlp_forward(&a.optimistic.model.params, &input, BATCH, &mut tape)
        .to_vec();
    let kl: f64 = shift
        .iter()
        .zip(&sd)
        .map(|(s, d)| s * s / (2.0 * d * d))
        .sum();
    kl / BATCH as f64 / ACT as f64
}

#[test]
fn one_update_follows_the_released_order_and_its_kl() {
    let mut a = bro(31);
    for t in 0..3 {
        a.update(&random_batch(t));
    }
    let before = a.export_state();
    let batch = random_batch(77);
    let mut twin = bro(31);
    twin.import_state(&before).unwrap();
    let mut stale = bro(31);
    stale.import_state(&before).unwrap();
    let m = a.update(&batch).clone();

    // The same update from its steps, with the agent's noise stream.
    let mut rng = before.meta.rngs["noise"].clone();
    fill(&mut rng, &mut twin.core.noise);
    let (critic_loss, _, _) = twin.critic_loss_grad(&batch);
    twin.core.critic.model.step(&twin.core.backend);
    twin.core.critic.update_target(&twin.core.backend, 0.005);
    fill(&mut rng, &mut twin.core.noise);
    let (actor_loss, entropy) = twin.actor_loss_grad(&batch);
    twin.core.actor.model.step(&twin.core.backend);
    let actor_noise = twin.core.noise.clone();
    // pi_o's KL is against the just-updated pi_c and the pre-update pi_o.
    let kl_hand = hand_kl(&mut twin, &batch);
    twin.core.noise.copy_from_slice(&actor_noise);
    fill(&mut rng, &mut twin.optimistic_noise);
    let (optimistic_loss, kl) = twin.optimistic_loss_grad(&batch);
    twin.optimistic.model.step(&twin.core.backend);
    twin.core.temperature_step(entropy);
    twin.adjuster_step(kl);

    assert_eq!(m.critic_loss, critic_loss, "critic step");
    assert_eq!(m.actor_loss, actor_loss, "pi_c step");
    let AlgoMetrics::Bro(own) = &m.own else {
        panic!("BRO reports BRO's metrics: {:?}", m.own);
    };
    assert_eq!(own.optimistic.loss, optimistic_loss, "pi_o step");
    assert_eq!(own.optimistic.kl, kl, "the KL fed to the adjusters");
    assert!(
        (kl - kl_hand).abs() < 1e-12 * kl_hand,
        "KL / |A| {kl} vs sum shift^2 / (2 std_c^2) = {kl_hand}"
    );
    assert!(kl_hand > 1e-3, "the test needs a visible shift: {kl_hand}");
    // Against pi_c before its step the KL would differ: the order matters.
    let kl_stale = hand_kl(&mut stale, &batch);
    assert!(
        (kl_stale - kl).abs() > 1e-9 * kl,
        "pi_c's step does not change the KL: {kl_stale} vs {kl}"
    );
    assert_eq!(
        (own.beta_o, own.optimistic.tau),
        (twin.beta_o(), twin.tau())
    );
    assert_eq!(own.temperature.alpha, twin.core.alpha());
    assert!(
        a.export_state().tensors == twin.export_state().tensors,
        "the parameters after the update differ from the rebuilt order's"
    );
}
