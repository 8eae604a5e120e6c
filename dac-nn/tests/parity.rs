//! faer vs candle from the same initial parameters, batches and noise.
//!
//! * One MLP pass at the design's sizes (critic ensemble k = 2, 23 -> 256
//!   -> 256 -> 1 with LayerNorm; actor 17 -> 256 -> 256 -> 12; BRO's
//!   BroNet critic k = 2, 23 -> 512 x 2 blocks -> 100 and actor 17 -> 256 x
//!   1 block -> 12), batch 256:
//!   forward outputs, parameter gradients and input gradients.
//! * 100 DAC, SAC, TD3 and RedQ (10 critics) updates (`Agent::update`) of agents built with the
//!   same seed (so the same initial parameters and the same noise stream:
//!   the agents draw noise from their own RNG) on the same seeded batches:
//!   every network, target network and scalar adjuster afterwards.
//!
//! Both run in f64, where the backends differ only by the order of
//! floating-point sums (GEMM blocking, LayerNorm reductions), and in f32.
//! A difference is `max |a - b| / max(max |a|, 1)` over a whole tensor set;
//! after updates also relative to how far the parameters moved,
//! `max |a - b| / max |a - a_0|`. Tolerances (observed values in
//! docs/backends.md; f32 eps = 1.19e-7):
//! * f64: 1e-9 everywhere (observed <= 7e-16 for one pass, <= 3e-16 after
//!   100 updates): the backends compute the same function;
//! * f32, one pass: 2e-6, about 17 eps (observed <= 6.2e-7, 5 eps): a
//!   256-term dot product rounds to ~sqrt(256) eps relative in the worst
//!   case, through three layers, the LayerNorm's mean/variance and rsqrt;
//! * f32, 100 updates: 1e-6, about 8 eps, of the parameters' scale
//!   (observed <= 6.2e-8, half an ulp at 1), and 1e-4 of the distance
//!   moved (observed ~2e-6). Each Adam step is lr-sized (3e-4) and
//!   `m / sqrt(v)` is insensitive to relative gradient errors of ~1e-6, so
//!   after 100 steps the parameters differ by the rounding of `p - step`
//!   itself. The f64 runs (~1e-16) prove that this gap is f32 round-off,
//!   not a different computation.

mod common;

use common::{Rng, init_params, spec};
use dac_core::config::CommonConfig;
use dac_core::real::Zero;
use dac_core::replay::Batch;
use dac_core::{Agent, Backend, Dac, MlpSpec, Real, Sac};
use dac_core::{DacConfig, SacConfig};
use dac_nn::{Candle, CandleScalar, Faer, FaerScalar, Vjp};

const OBS: usize = 17;
const ACT: usize = 6;
const BATCH: usize = 64;

/// `max |a - b| / max(max |a|, 1)`.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().fold(1.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

fn to_f64<T: Real>(v: &[T]) -> Vec<f64> {
    v.iter().map(|x| x.f64()).collect()
}

/// Output, parameter gradient and input gradient of one pass.
fn pass<B: Backend>(be: &B, s: &MlpSpec, batch: usize, seed: u64) -> [Vec<f64>; 3] {
    let mut rng = Rng::new(seed);
    let theta: Vec<B::Scalar> = init_params(s, &mut rng);
    let x: Vec<B::Scalar> = rng.vec(batch * s.input, 1.0);
    let r: Vec<B::Scalar> = rng.vec(s.ensemble * batch * s.output, 1.0);
    let p = be.params_from_host(s, &theta);
    let mut tape = be.new_tape(s);
    let y = to_f64(be.mlp_forward(&p, &x, batch, &mut tape));
    let mut g = be.zeros_like(&p);
    let mut gx = vec![B::Scalar::zero(); x.len()];
    be.mlp_backward(&p, &mut tape, &r, Some(&mut g), Some(&mut gx));
    let mut gh = vec![B::Scalar::zero(); theta.len()];
    be.params_to_host(&g, &mut gh);
    [y, to_f64(&gh), to_f64(&gx)]
}

fn pass_parity<A: Backend, B: Backend>(a: &A, b: &B, tol: f64) {
    for (s, seed) in [
        (spec(2, 23, &[256, 256], 1, true), 1),
        (spec(1, 17, &[256, 256], 12, false), 2),
        // BRO's critic (cheetah sizes, 100 quantiles) and actor.
        (MlpSpec::bronet(2, 23, 512, 2, 100), 3),
        (MlpSpec::bronet(1, 17, 256, 1, 12), 4),
    ] {
        let (pa, pb) = (pass(a, &s, 256, seed), pass(b, &s, 256, seed));
        for (what, x, y) in [
            ("output", &pa[0], &pb[0]),
            ("param grad", &pa[1], &pb[1]),
            ("input grad", &pa[2], &pb[2]),
        ] {
            let d = rel_diff(x, y);
            eprintln!(
                "{} vs {} ({}): {what} of {s:?}: {d:.2e}",
                a.name(),
                b.name(),
                std::any::type_name::<A::Scalar>()
            );
            assert!(d < tol, "{what} of {s:?}: {d:.2e} >= {tol:.0e}");
        }
    }
}

#[test]
fn one_pass_f64() {
    pass_parity(&Faer::<f64>::new(1), &Candle::<f64>::cpu(), 1e-9);
    pass_parity(
        &Faer::<f64>::new(1),
        &Candle::<f64>::cpu().with_vjp(Vjp::Autograd),
        1e-9,
    );
}

#[test]
fn one_pass_f32() {
    pass_parity(&Faer::<f32>::new(1), &Candle::<f32>::cpu(), 2e-6);
    pass_parity(
        &Faer::<f32>::new(1),
        &Candle::<f32>::cpu().with_vjp(Vjp::Autograd),
        2e-6,
    );
}

fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![64, 64],
        critic_hidden: vec![64, 64],
        batch_size: BATCH,
        ..CommonConfig::default()
    }
}

/// A seeded batch: observations in [-1, 1], actions in [-0.9, 0.9],
/// rewards in [0, 1], every 7th transition terminal.
fn batch(step: u64) -> Batch {
    let mut rng = Rng::new(1000 + step);
    let mut b = Batch::new(BATCH, OBS, ACT);
    for x in b.obs.iter_mut().chain(b.next_obs.iter_mut()) {
        *x = rng.uniform() as f32;
    }
    for x in &mut b.action {
        *x = 0.9 * rng.uniform() as f32;
    }
    for (i, (r, m)) in b.reward.iter_mut().zip(&mut b.mask).enumerate() {
        *r = 0.5 + 0.5 * rng.uniform() as f32;
        *m = if i % 7 == 3 { 0.0 } else { 1.0 };
    }
    b
}

/// Everything an agent learned: networks (critic, target critic, actors)
/// and scalar log-parameters.
struct Snapshot {
    nets: Vec<(&'static str, Vec<f64>)>,
    scalars: Vec<f64>,
}

fn params<B: Backend>(be: &B, p: &B::Params) -> Vec<f64> {
    let mut out = vec![B::Scalar::zero(); be.spec(p).num_params()];
    be.params_to_host(p, &mut out);
    to_f64(&out)
}

/// The agents the parity runs compare.
#[derive(Clone, Copy, Debug)]
enum Algo {
    Dac,
    Sac,
    Td3,
    Redq,
}

impl Algo {
    fn name(self) -> &'static str {
        match self {
            Algo::Dac => "DAC",
            Algo::Sac => "SAC",
            Algo::Td3 => "TD3",
            Algo::Redq => "RedQ",
        }
    }
}

/// `agent` after `steps` updates on the seeded batches.
fn trained<A: Agent>(mut agent: A, steps: u64) -> A {
    for t in 0..steps {
        agent.update(&batch(t));
    }
    agent
}

// Long: one short arm per algorithm (its config, its agent, its networks).
/// What `algo` on `be` learned in `steps` updates (the paper's DAC defaults;
/// the baselines without critic LayerNorm, RedQ with 10 critics).
fn run<B: Backend>(algo: Algo, be: B, steps: u64) -> Snapshot {
    let plain = CommonConfig {
        critic_layer_norm: false,
        ..common()
    };
    match algo {
        Algo::Dac => {
            let config = DacConfig {
                common: common(),
                ..DacConfig::default()
            };
            let agent = trained(Dac::new(be, config.check().unwrap(), OBS, ACT, 42), steps);
            let c = &agent.core;
            let be = &c.backend;
            Snapshot {
                nets: vec![
                    ("critic", params(be, &c.critic.model.params)),
                    ("target critic", params(be, &c.critic.target)),
                    ("conservative actor", params(be, &c.actor.model.params)),
                    (
                        "optimistic actor",
                        params(be, &agent.optimistic.model.params),
                    ),
                ],
                scalars: vec![
                    c.log_alpha.value,
                    agent.adjusters.optimism.value,
                    agent.adjusters.kl_weight.value,
                ],
            }
        }
        Algo::Sac => {
            let config = SacConfig { common: plain };
            let agent = trained(Sac::new(be, config.check().unwrap(), OBS, ACT, 42), steps);
            let c = &agent.core;
            let be = &c.backend;
            Snapshot {
                nets: vec![
                    ("critic", params(be, &c.critic.model.params)),
                    ("target critic", params(be, &c.critic.target)),
                    ("actor", params(be, &c.actor.model.params)),
                ],
                scalars: vec![c.log_alpha.value],
            }
        }
        Algo::Td3 => {
            let config = dac_core::Td3Config {
                common: plain,
                ..dac_core::Td3Config::default()
            };
            let agent = dac_core::Td3::new(be, config.check().unwrap(), OBS, ACT, 42);
            let agent = trained(agent, steps);
            let be = &agent.backend;
            Snapshot {
                nets: vec![
                    ("critic", params(be, &agent.critic.model.params)),
                    ("target critic", params(be, &agent.critic.target)),
                    ("actor", params(be, &agent.actor.model.params)),
                    ("target actor", params(be, &agent.actor.target)),
                ],
                scalars: vec![],
            }
        }
        Algo::Redq => {
            let config = dac_core::RedqConfig {
                common: CommonConfig {
                    num_critics: 10,
                    ..plain
                },
                ..dac_core::RedqConfig::default()
            };
            let agent = dac_core::Redq::new(be, config.check().unwrap(), OBS, ACT, 42);
            let agent = trained(agent, steps);
            let c = &agent.core;
            let be = &c.backend;
            Snapshot {
                nets: vec![
                    ("critic", params(be, &c.critic.model.params)),
                    ("target critic", params(be, &c.critic.target)),
                    ("actor", params(be, &c.actor.model.params)),
                ],
                scalars: vec![c.log_alpha.value],
            }
        }
    }
}

/// Compares two snapshots after updates; `start` is the initial state.
fn compare(what: &str, start: &Snapshot, a: &Snapshot, b: &Snapshot, tol: f64, tol_moved: f64) {
    let mut worst = 0.0f64;
    let mut worst_moved = 0.0f64;
    for (((name, x), (_, y)), (_, x0)) in a.nets.iter().zip(&b.nets).zip(&start.nets) {
        let d = rel_diff(x, y);
        let diff = x
            .iter()
            .zip(y)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        let moved = x
            .iter()
            .zip(x0)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        let dm = diff / moved;
        eprintln!("{what}: {name}: {d:.2e} of scale, {dm:.2e} of the distance moved ({moved:.2e})");
        worst = worst.max(d);
        worst_moved = worst_moved.max(dm);
    }
    let ds = if a.scalars.is_empty() {
        0.0
    } else {
        rel_diff(&a.scalars, &b.scalars)
    };
    eprintln!("{what}: scalar log-parameters: {ds:.2e}");
    assert!(
        worst < tol,
        "{what}: networks differ by {worst:.2e} >= {tol:.0e}"
    );
    assert!(
        worst_moved < tol_moved,
        "{what}: networks differ by {worst_moved:.2e} of the distance moved >= {tol_moved:.0e}"
    );
    assert!(ds < tol, "{what}: scalars differ by {ds:.2e} >= {tol:.0e}");
}

/// Faer and Candle in scalar `T` after 100 updates of `algo` on the same
/// batches, within `tol` of scale and `tol_moved` of the distance moved.
fn updates_agree<T: FaerScalar + CandleScalar>(algo: Algo, tol: f64, tol_moved: f64) {
    let start = run(algo, Faer::<T>::new(1), 0);
    let (a, b) = (
        run(algo, Faer::<T>::new(1), 100),
        run(algo, Candle::<T>::cpu(), 100),
    );
    let what = format!(
        "{} {}, 100 updates",
        algo.name(),
        std::any::type_name::<T>()
    );
    compare(&what, &start, &a, &b, tol, tol_moved);
}

#[test]
fn dac_100_updates_f64() {
    updates_agree::<f64>(Algo::Dac, 1e-9, 1e-7);
}

#[test]
fn sac_100_updates_f64() {
    updates_agree::<f64>(Algo::Sac, 1e-9, 1e-7);
}

#[test]
fn dac_100_updates_f32() {
    updates_agree::<f32>(Algo::Dac, 1e-6, 1e-4);
}

#[test]
fn sac_100_updates_f32() {
    updates_agree::<f32>(Algo::Sac, 1e-6, 1e-4);
}

#[test]
fn td3_100_updates_f64() {
    updates_agree::<f64>(Algo::Td3, 1e-9, 1e-7);
}

#[test]
fn td3_100_updates_f32() {
    updates_agree::<f32>(Algo::Td3, 1e-6, 1e-4);
}

#[test]
fn redq_100_updates_f64() {
    updates_agree::<f64>(Algo::Redq, 1e-9, 1e-7);
}

#[test]
fn redq_100_updates_f32() {
    updates_agree::<f32>(Algo::Redq, 1e-6, 1e-4);
}

/// OAC trains as SAC (compared above); its exploration step, the shifted
/// mean from the critics' gradient, agrees across backends after 20
/// updates on the same batches.
#[test]
fn oac_shift_f64() {
    let run = |be: &mut dyn FnMut() -> Vec<f64>| be();
    let make = |candle: bool| -> Vec<f64> {
        let config = dac_core::OacConfig {
            common: CommonConfig {
                critic_layer_norm: false,
                ..common()
            },
            ..dac_core::OacConfig::default()
        }
        .check()
        .unwrap();
        fn go<B: Backend>(be: B, config: dac_core::Checked<dac_core::OacConfig>) -> Vec<f64> {
            let mut agent = dac_core::Oac::new(be, config, OBS, ACT, 42);
            for t in 0..20 {
                agent.update(&batch(t));
            }
            let mut out = Vec::new();
            for t in 0..5 {
                agent.optimistic_shift(&batch(100 + t).obs[..OBS]);
                out.extend(&agent.shifted_mean);
                out.extend(&agent.grad);
            }
            out
        }
        if candle {
            go(Candle::<f64>::cpu(), config)
        } else {
            go(Faer::<f64>::new(1), config)
        }
    };
    let (a, b) = (run(&mut || make(false)), run(&mut || make(true)));
    let d = rel_diff(&a, &b);
    eprintln!("OAC f64: shifted means and gradients differ by {d:.2e}");
    assert!(d < 1e-9, "{d:.2e}");
}

/// The agents move: after 100 updates the parameters are far (relative to
/// the tolerances above) from where they started, so the parity is not
/// vacuous.
#[test]
fn updates_move_the_parameters() {
    let (a, b) = (
        run(Algo::Dac, Faer::<f64>::new(1), 0),
        run(Algo::Dac, Faer::<f64>::new(1), 100),
    );
    for ((name, x), (_, y)) in a.nets.iter().zip(&b.nets) {
        let d = rel_diff(x, y);
        assert!(d > 1e-3, "{name} moved only {d:.2e}");
    }
    let (a, b) = (
        run(Algo::Td3, Faer::<f64>::new(1), 0),
        run(Algo::Td3, Faer::<f64>::new(1), 100),
    );
    for ((name, x), (_, y)) in a.nets.iter().zip(&b.nets) {
        let d = rel_diff(x, y);
        assert!(d > 1e-3, "TD3 {name} moved only {d:.2e}");
    }
}

/// The autograd VJP drives the agents to the same place.
#[test]
fn dac_autograd_vjp_f64() {
    let start = run(Algo::Dac, Faer::<f64>::new(1), 0);
    let (a, b) = (
        run(Algo::Dac, Faer::<f64>::new(1), 20),
        run(Algo::Dac, Candle::<f64>::cpu().with_vjp(Vjp::Autograd), 20),
    );
    compare(
        "DAC f64, autograd VJP, 20 updates",
        &start,
        &a,
        &b,
        1e-9,
        1e-7,
    );
}
