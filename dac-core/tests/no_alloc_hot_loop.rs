//! The training hot loop allocates nothing after warm-up: a DAC, SAC, TD3,
//! RedQ, OAC, BRO, CrossQ and SimbaV2 gradient step and exploration step
//! (and DAC with a BroNet critic and AdamW, DAC's optimistic actor on
//! CrossQ and on SimbaV2, and SimbaV2 inside its observation and reward
//! normalisers), and whole trainer steps (act, env step, store, sample,
//! update), counted by a global allocator. A `harness = false` test: the
//! counter is process-wide, and libtest's own threads allocate while they
//! report, so the checks run one after the other in `main`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dac_core::config::BroNetShape;
use dac_core::config::{CommonConfig, TrainerConfig};
use dac_core::envs::Pendulum;
use dac_core::replay::Batch;
use dac_core::{
    Agent, Bro, CrossQ, CrossQConfig, Dac, NormalizeConfig, Normalized, Oac, OptimismConfig, Redq,
    Sac, SimbaV2, SimbaV2Config, Td3, Trainer,
};
use dac_core::{DacConfig, OacConfig, RedqConfig, SacConfig, Td3Config};
use dac_nn::Faer;

mod common;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations(f: impl FnOnce()) -> usize {
    let before = ALLOCS.load(Ordering::SeqCst);
    f();
    ALLOCS.load(Ordering::SeqCst) - before
}

fn common() -> CommonConfig {
    CommonConfig {
        actor_hidden: vec![32, 32],
        critic_hidden: vec![32, 32],
        batch_size: 64,
        ..CommonConfig::default()
    }
}

fn batch() -> Batch {
    let mut b = Batch::new(64, 3, 1);
    for (i, x) in b.obs.iter_mut().chain(b.next_obs.iter_mut()).enumerate() {
        *x = ((i * 37) % 17) as f32 / 17.0 - 0.5;
    }
    b.mask.fill(1.0);
    b
}

/// Every algorithm's agent at small sizes (DAC and BRO on two threads).
struct Agents {
    dac: Dac<Faer<f32>>,
    sac: Sac<Faer<f32>>,
    td3: Td3<Faer<f32>>,
    redq: Redq<Faer<f32>>,
    oac: Oac<Faer<f32>>,
    bro: Bro<Faer<f32>>,
    dac_bronet: Dac<Faer<f32>>,
    crossq: CrossQ<Faer<f32>>,
    dac_crossq: CrossQ<Faer<f32>>,
    simbav2: Normalized<SimbaV2<Faer<f32>>>,
    dac_simbav2: SimbaV2<Faer<f32>>,
}

/// CrossQ at small sizes, with DAC's optimistic actor when `optimism`.
fn crossq(optimism: bool) -> CrossQ<Faer<f32>> {
    let mut c = CrossQConfig::default();
    c.common.actor_hidden = vec![32, 32];
    c.common.critic_hidden = vec![64, 64];
    c.common.batch_size = 64;
    c.optimism = optimism.then(OptimismConfig::default);
    CrossQ::new(Faer::<f32>::new(1), c.check().unwrap(), 3, 1, 0)
}

/// SimbaV2 at small sizes inside its observation and reward normalisers.
fn normalised_simbav2() -> Normalized<SimbaV2<Faer<f32>>> {
    let normalize = NormalizeConfig {
        observations: true,
        rewards: Some(5.0),
        discount: 0.99,
    };
    Normalized::new(simbav2(false), normalize)
}

/// SimbaV2 at small sizes, with DAC's optimistic actor when `optimism`.
fn simbav2(optimism: bool) -> SimbaV2<Faer<f32>> {
    let mut c = SimbaV2Config::default();
    c.common.batch_size = 64;
    c.actor.hidden = 16;
    c.critic.hidden = 32;
    c.bins = 11;
    // DAC's bound takes the two critics' spread, so clipped double Q.
    c.clipped_double_q = optimism;
    c.optimism = optimism.then(OptimismConfig::default);
    SimbaV2::new(Faer::<f32>::new(1), c.check().unwrap(), 3, 1, 0)
}

impl Agents {
    // Long because it is seven constructor calls in a row, one per agent, each with its config.
    fn new() -> Agents {
        // Two threads, so the backend's parallel path is covered too.
        let config = DacConfig {
            common: common(),
            ..DacConfig::default()
        };
        let dac = Dac::new(
            Faer::<f32>::new(2).with_min_parallel_macs(0),
            config.check().unwrap(),
            3,
            1,
            0,
        );
        let sac = Sac::new(
            Faer::<f32>::new(1),
            SacConfig { common: common() }.check().unwrap(),
            3,
            1,
            0,
        );
        let td3 = Td3::new(
            Faer::<f32>::new(1),
            Td3Config {
                common: common(),
                ..Td3Config::default()
            }
            .check()
            .unwrap(),
            3,
            1,
            0,
        );
        let redq = Redq::new(
            Faer::<f32>::new(1),
            RedqConfig {
                common: CommonConfig {
                    num_critics: 10,
                    ..common()
                },
                ..RedqConfig::default()
            }
            .check()
            .unwrap(),
            3,
            1,
            0,
        );
        let oac = Oac::new(
            Faer::<f32>::new(1),
            OacConfig {
                common: common(),
                ..OacConfig::default()
            }
            .check()
            .unwrap(),
            3,
            1,
            0,
        );
        // BRO at small sizes on two threads (its two critic members in parallel).
        let bro = Bro::new(
            Faer::<f32>::new(2).with_min_parallel_macs(0),
            common::small_bro(32, 2, 64, 20).check().unwrap(),
            3,
            1,
            0,
        );
        // DAC with a BroNet critic of the same shape, and AdamW.
        let shape = BroNetShape {
            width: 32,
            blocks: 2,
        };
        let dac_bronet = Dac::new(
            Faer::<f32>::new(1),
            DacConfig {
                common: CommonConfig {
                    critic_bronet: Some(shape),
                    weight_decay: 1e-4,
                    ..common()
                },
                ..DacConfig::default()
            }
            .check()
            .unwrap(),
            3,
            1,
            0,
        );
        Agents {
            dac,
            sac,
            td3,
            redq,
            oac,
            bro,
            dac_bronet,
            crossq: crossq(false),
            dac_crossq: crossq(true),
            simbav2: normalised_simbav2(),
            dac_simbav2: simbav2(true),
        }
    }

    /// One round: every agent's gradient step and exploration (and
    /// evaluation) step.
    fn round(&mut self, b: &Batch, action: &mut [f32]) {
        self.bro.update(b);
        self.bro.explore(&b.obs[..3], action);
        self.bro.act(&b.obs[..3], action);
        self.dac_bronet.update(b);
        self.dac.update(b);
        self.sac.update(b);
        self.td3.update(b);
        self.redq.update(b);
        self.redq.explore(&b.obs[..3], action);
        self.oac.update(b);
        self.oac.explore(&b.obs[..3], action);
        self.dac.explore(&b.obs[..3], action);
        self.dac.act(&b.obs[..3], action);
        self.td3.explore(&b.obs[..3], action);
        self.td3.act(&b.obs[..3], action);
        self.crossq.update(b);
        self.crossq.explore(&b.obs[..3], action);
        self.crossq.act(&b.obs[..3], action);
        self.dac_crossq.update(b);
        self.dac_crossq.explore(&b.obs[..3], action);
        self.simbav2.update(b);
        self.simbav2.observe(&b.next_obs[..3], 0.5, false, false);
        self.simbav2.explore(&b.obs[..3], action);
        self.simbav2.act(&b.obs[..3], action);
        self.dac_simbav2.update(b);
        self.dac_simbav2.explore(&b.obs[..3], action);
    }
}

fn updates_allocate_nothing_after_warm_up() {
    let mut agents = Agents::new();
    let b = batch();
    let mut action = [0.0f32];
    let mut round = || agents.round(&b, &mut action);
    for _ in 0..3 {
        round();
    }
    let n = allocations(|| {
        for _ in 0..10 {
            round();
        }
    });
    assert_eq!(n, 0, "{n} allocations in 10 updates");
}

/// Allocations in 400 trainer steps of `agent` on the pendulum after 150
/// steps of warm-up: steps 150..550 cross two episode boundaries (resets)
/// and no evaluation.
fn trainer_allocations(agent: impl Agent) -> usize {
    let schedule = TrainerConfig {
        total_steps: 10_000,
        initial_steps: 100,
        replay_ratio: 2,
        eval_every: 10_000,
        ..TrainerConfig::default()
    };
    let mut t = Trainer::new(
        schedule.check().unwrap(),
        agent,
        Pendulum::new(),
        Pendulum::new(),
    )
    .unwrap();
    for _ in 0..150 {
        t.advance(&mut ()).unwrap();
    }
    allocations(|| {
        for _ in 0..400 {
            t.advance(&mut ()).unwrap();
        }
    })
}

fn trainer_steps_allocate_nothing_after_warm_up() {
    let config = DacConfig {
        common: common(),
        ..DacConfig::default()
    };
    let agent = Dac::new(Faer::<f32>::new(1), config.check().unwrap(), 3, 1, 0);
    let n = trainer_allocations(agent);
    assert_eq!(n, 0, "{n} allocations in 400 trainer steps");
}

/// SimbaV2 in its normalisers through the trainer, which feeds them every
/// transition (`Agent::observe`) and acts through them.
fn normalised_trainer_steps_allocate_nothing_after_warm_up() {
    let n = trainer_allocations(normalised_simbav2());
    assert_eq!(n, 0, "{n} allocations in 400 trainer steps of SimbaV2");
}

fn main() {
    updates_allocate_nothing_after_warm_up();
    println!("updates_allocate_nothing_after_warm_up ... ok");
    trainer_steps_allocate_nothing_after_warm_up();
    println!("trainer_steps_allocate_nothing_after_warm_up ... ok");
    normalised_trainer_steps_allocate_nothing_after_warm_up();
    println!("normalised_trainer_steps_allocate_nothing_after_warm_up ... ok");
}
