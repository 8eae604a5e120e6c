//! One gradient step of every algorithm of the registry at its defaults
//! (DAC, SAC, TD3, ND-TOP and OAC at batch 256 with (256, 256) networks,
//! RedQ with 10 critics and an actor step per update, BRO at batch 128 with
//! BroNet critics 512 x 2 blocks of 100 quantiles, BroNet actors 256 x 1
//! and AdamW) and of the preset `dac-bronet` (DAC with BRO's critic and
//! AdamW, batch 256), at cheetah-run sizes (obs 17, action 6) and humanoid
//! sizes (obs 67, action 21), on one and two threads, next to faer's own
//! 256x256x256 GEMM. Each update's FLOPs are the products the faer backend
//! counts while it runs them (`common::update_flops`), so an algorithm
//! added to the registry is benchmarked with no line here; all are reported
//! as FLOP/s ("elem/s" in criterion's output is FLOP/s) so that each update
//! reads as a fraction of the GEMM rate. See docs/performance.md.
//! The `*_candle` groups run the same updates on the candle CPU backend
//! (see docs/backends.md).

mod common;

use common::*;
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dac_core::Agent;
use dac_nn::{Candle, Faer, Vjp};
use dac_run::backend::AnyBackend;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

fn updates(c: &mut Criterion) {
    for (name, obs, act) in SIZES {
        for &algo in algorithms() {
            let make = |backend| agent(backend, obs, act, algo);
            bench_update(c, &format!("{}_update_{name}", algo.name()), make, obs, act);
        }
    }
}

/// The presets benchmarked beside the algorithms' defaults: DAC with BRO's
/// critic and AdamW.
const PRESETS: [&str; 1] = ["dac-bronet"];

fn preset_updates(c: &mut Criterion) {
    for (name, obs, act) in SIZES {
        for preset in PRESETS {
            let make = |backend| preset_agent(backend, obs, act, preset);
            let group = format!("{}_update_{name}", preset.replace('-', "_"));
            bench_update(c, &group, make, obs, act);
        }
    }
}

/// The update of the agent `make` builds, on one and two faer threads, its
/// FLOPs counted by the backend. Two threads split the critic members
/// (faer's split is over ensemble members), not the layers.
fn bench_update(
    c: &mut Criterion,
    group_name: &str,
    make: impl Fn(AnyBackend) -> Box<dyn Agent>,
    obs: usize,
    act: usize,
) {
    let flops = update_flops(&make, obs, act);
    println!("{group_name}: {:.3} GFLOP", flops as f64 * 1e-9);
    let mut group = c.benchmark_group(group_name);
    group.throughput(Throughput::Elements(flops));
    for threads in [1, 2] {
        let mut agent = make(AnyBackend::Faer(Faer::<f32>::new(threads)));
        let batch = random_batch_of(agent.batch_size(), obs, act);
        group.bench_function(BenchmarkId::new("threads", threads), |b| {
            b.iter(|| {
                agent.update(&batch);
            })
        });
    }
    group.finish();
}

/// The same updates on the candle CPU backend: its default (hand-written
/// VJP, fused in-place Adam/Polyak), candle's autograd VJP, and the
/// parameter updates as plain candle ops. candle's matmuls use
/// `RAYON_NUM_THREADS` threads (default: all cores); its element-wise ops
/// run on the calling thread.
fn candle_updates(c: &mut Criterion) {
    for (name, obs, act) in SIZES {
        for &algo in algorithms() {
            let make = |backend| agent(backend, obs, act, algo);
            let flops = update_flops(make, obs, act);
            let mut group = c.benchmark_group(format!("{}_update_{name}_candle", algo.name()));
            group.throughput(Throughput::Elements(flops));
            let variants = [
                ("manual_vjp", Candle::<f32>::cpu()),
                ("autograd_vjp", Candle::<f32>::cpu().with_vjp(Vjp::Autograd)),
                (
                    "unfused_updates",
                    Candle::<f32>::cpu().with_fused_updates(false),
                ),
            ]
            .map(|(v, b)| (v, AnyBackend::Candle(b)));
            for (variant, backend) in variants {
                let mut agent = agent(backend, obs, act, algo);
                let batch = random_batch_of(agent.batch_size(), obs, act);
                group.bench_function(variant, |b| {
                    b.iter(|| {
                        agent.update(&batch);
                    })
                });
            }
            group.finish();
        }
    }
}

fn gemm(c: &mut Criterion) {
    let n = 256;
    let a = Mat::<f32>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Mat::<f32>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut out = Mat::<f32>::zeros(n, n);
    let mut group = c.benchmark_group("faer_gemm_256");
    group.throughput(Throughput::Elements(2 * (n * n * n) as u64));
    group.bench_function("threads/1", |bench| {
        bench.iter(|| {
            matmul(
                out.as_mut(),
                Accum::Replace,
                a.as_ref(),
                b.as_ref(),
                1.0,
                Par::Seq,
            )
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots().sample_size(30);
    targets = gemm, updates, preset_updates, candle_updates
}
criterion_main!(benches);
