//! What the update benchmarks share: the sizes, the agents as the
//! registry builds them, their FLOP counts and a fixed batch. Each bench
//! uses part of it.
#![allow(dead_code)]

use dac_core::config::{BroNetShape, CommonConfig};
use dac_core::replay::Batch;
use dac_core::{Agent, Backend, Bro, Dac, MlpSpec};
use dac_core::{BroConfig, DacConfig};
use dac_run::Algo;
use dac_run::algorithms::{DAC, REDQ, SAC, TD3};
use dac_run::backend::AnyBackend;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use toml::Value;

pub const BATCH: usize = 256;
pub const HIDDEN: [usize; 2] = [256, 256];
pub const SIZES: [(&str, usize, usize); 2] = [("cheetah", 17, 6), ("humanoid", 67, 21)];

/// FLOPs of one forward pass (2 per multiply-add) and of its first layer.
pub fn pass(spec: &MlpSpec) -> (u64, u64) {
    pass_at(spec, BATCH)
}

/// [`pass`] at batch `batch`.
pub fn pass_at(spec: &MlpSpec, batch: usize) -> (u64, u64) {
    let total = 2 * spec.forward_macs(batch) as u64;
    let first = 2 * (spec.ensemble * batch * spec.input * spec.widths()[1]) as u64;
    (total, first)
}

/// BRO's batch (docs/references.md, BRO §5).
pub const BRO_BATCH: usize = 128;

/// Matmul FLOPs of one BRO update in docs/references.md's convention (BRO §7)
/// (4.82 GFLOP at cheetah sizes, 4.95 at humanoid's): a VJP into the
/// weights costs dW on every layer plus dX on every layer but the first;
/// through the fixed critic to the action, dX on every layer with the first
/// layer's restricted to its action columns.
pub fn bro_update_flops(obs: usize, act: usize) -> u64 {
    let c = BroConfig::default();
    let critic = MlpSpec::bronet(2, obs + act, 512, 2, c.quantiles);
    let actor = MlpSpec::bronet(1, obs, 256, 1, 2 * act);
    let shift = MlpSpec::bronet(1, obs + act, 256, 1, act);
    let b = BRO_BATCH;
    let ((q, q1), (a, a1), (o, o1)) = (pass_at(&critic, b), pass_at(&actor, b), pass_at(&shift, b));
    let q_to_action = q - q1 + 2 * (2 * b * act * 512) as u64;
    let into = |f: u64, f1: u64| 2 * f - f1;
    // Critic: pi_c(s'), target Q(s', a'), Q(s, a), its dW and dX.
    let critic_step = a + q + q + into(q, q1);
    // pi_c: pi_c(s), Q(s, a), dQ/da, pi_c's dW and dX.
    let actor_step = a + q + q_to_action + into(a, a1);
    // pi_o: pi_c(s), shift(s, mu_c), Q(s, a), dQ/da, the shift's dW and dX.
    let optimistic_step = a + o + q + q_to_action + into(o, o1);
    critic_step + actor_step + optimistic_step
}

/// BRO with the released defaults at full size.
pub fn bro_agent<B: Backend>(backend: B, obs: usize, act: usize) -> Box<dyn Agent> {
    Box::new(Bro::new(
        backend,
        BroConfig::default().check().unwrap(),
        obs,
        act,
        0,
    ))
}

/// DAC with BRO's critic (512 x 2 blocks, scalar head) and AdamW: the
/// preset `dac-bronet`.
pub fn dac_bronet_agent<B: Backend>(backend: B, obs: usize, act: usize) -> Box<dyn Agent> {
    let config = DacConfig {
        common: CommonConfig {
            critic_bronet: Some(BroNetShape::CRITIC),
            weight_decay: 1e-4,
            ..common()
        },
        ..DacConfig::default()
    };
    Box::new(Dac::new(backend, config.check().unwrap(), obs, act, 0))
}

/// DAC's update FLOPs (the convention of [`update_flops`]) with a BroNet critic.
pub fn dac_bronet_update_flops(obs: usize, act: usize) -> u64 {
    let critic = MlpSpec::bronet(2, obs + act, 512, 2, 1);
    let actor = MlpSpec {
        ensemble: 1,
        input: obs,
        hidden: HIDDEN.to_vec(),
        output: 2 * act,
        layer_norm: false,
        residual: false,
        output_bias: true,
    };
    let (critic_step, actor_step, optimistic_step) = steps(&critic, &actor);
    critic_step + actor_step + optimistic_step
}

/// FLOPs of the three steps of a DAC-shaped update (critic, conservative
/// actor, optimistic actor) on these networks. A VJP with weight gradients
/// costs one pass for dW plus one for dX without the first layer's.
pub fn steps(critic: &MlpSpec, actor: &MlpSpec) -> (u64, u64, u64) {
    let ((c, c1), (a, a1)) = (pass(critic), pass(actor));
    let with_weights = |f: u64, f1: u64| 2 * f - f1;
    // Critic step: pi(s') (TD3: the target actor), target Q(s', a'), Q(s, a) and its VJP.
    let critic_step = a + c + c + with_weights(c, c1);
    // Conservative actor: pi_c(s), Q(s, a), VJP to a, VJP into pi_c.
    let actor_step = a + c + c + with_weights(a, a1);
    // Optimistic actor: pi_c(s), pi_o(s), Q(s, a), VJP to a, VJP into pi_o.
    let optimistic_step = a + a + c + c + with_weights(a, a1);
    (critic_step, actor_step, optimistic_step)
}

/// The algorithms benchmarked, from the registry. OAC's update is SAC's
/// (its exploration step differs), so it is not benchmarked separately.
pub const ALGOS: [Algo; 4] = [DAC, SAC, TD3, REDQ];

/// Matmul FLOPs of one update, pass by pass. A VJP with weight gradients
/// costs one pass for dW plus one for dX without the first layer's; a VJP
/// to the input only costs one pass. TD3's actor step (every 2nd update)
/// is counted at half its cost.
pub fn update_flops(obs: usize, act: usize, algo: Algo) -> u64 {
    let critic = MlpSpec {
        ensemble: if algo == REDQ { 10 } else { 2 },
        input: obs + act,
        hidden: HIDDEN.to_vec(),
        output: 1,
        layer_norm: algo == DAC,
        residual: false,
        output_bias: true,
    };
    let actor = MlpSpec {
        ensemble: 1,
        input: obs,
        hidden: HIDDEN.to_vec(),
        output: if algo == TD3 { act } else { 2 * act },
        layer_norm: false,
        residual: false,
        output_bias: true,
    };
    let (critic_step, actor_step, optimistic_step) = steps(&critic, &actor);
    match algo.name() {
        "dac" => critic_step + actor_step + optimistic_step,
        "td3" => critic_step + actor_step / 2,
        _ => critic_step + actor_step,
    }
}

pub fn random_batch(obs: usize, act: usize) -> Batch {
    random_batch_of(BATCH, obs, act)
}

pub fn random_batch_of(size: usize, obs: usize, act: usize) -> Batch {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut b = Batch::new(size, obs, act);
    for x in b.obs.iter_mut().chain(b.next_obs.iter_mut()) {
        *x = rng.random_range(-1.0..1.0);
    }
    for x in &mut b.action {
        *x = rng.random_range(-1.0..1.0);
    }
    for (r, m) in b.reward.iter_mut().zip(&mut b.mask) {
        *r = rng.random_range(0.0..1.0);
        *m = 1.0;
    }
    b
}

pub fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: HIDDEN.to_vec(),
        critic_hidden: HIDDEN.to_vec(),
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

/// DAC (LayerNorm critic), SAC, TD3 or RedQ (plain critics, RedQ's 10)
/// with their registry defaults and the benchmark's sizes, built on
/// `backend` by the registry's recipe.
pub fn agent(backend: AnyBackend, obs: usize, act: usize, algo: Algo) -> Box<dyn Agent> {
    let mut shared = CommonConfig {
        critic_layer_norm: algo == DAC,
        ..common()
    };
    if algo == REDQ {
        shared.num_critics = 10;
    }
    let mut table = algo.defaults();
    table.insert("common".into(), Value::try_from(shared).unwrap());
    let recipe = algo.recipe(&table).unwrap();
    recipe.build(backend, obs, act, 0)
}

/// The first value of `key` in /proc/cpuinfo.
fn cpuinfo(key: &str) -> Option<String> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    text.lines()
        .find(|l| l.split(':').next().map(str::trim) == Some(key))
        .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
}

/// The `model name` of /proc/cpuinfo (what `lscpu` prints) with its family
/// and model numbers, which tell apart cores a virtual machine names alike.
pub fn cpu_model() -> String {
    let name = cpuinfo("model name").unwrap_or_else(|| "unknown".into());
    match (cpuinfo("cpu family"), cpuinfo("model")) {
        (Some(f), Some(m)) => format!("{name} (family {f}, model {m})"),
        _ => name,
    }
}
