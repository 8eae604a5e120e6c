//! One DAC, SAC, TD3 and RedQ (10 critics, every actor step) gradient step (batch 256, hidden (256, 256)),
//! one BRO step (batch 128, BroNet critics 512 x 2 blocks with 100 quantiles, BroNet actors 256 x 1,
//! AdamW) and one DAC step with BRO's critic and AdamW (preset `dac-bronet`, batch 256) at
//! cheetah-run sizes (obs 17, action 6) and humanoid sizes (obs 67, action
//! 21) on one and two threads, next to faer's own 256x256x256 GEMM, all
//! reported as FLOP/s ("elem/s" in criterion's output is FLOP/s) so that
//! each update reads as a fraction of the GEMM rate. See docs/performance.md.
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
        for kind in ALGOS {
            let algo = kind.name();
            let flops = update_flops(obs, act, kind);
            println!(
                "{algo} update at {name} sizes: {:.3} GFLOP",
                flops as f64 * 1e-9
            );
            let mut group = c.benchmark_group(format!("{algo}_update_{name}"));
            group.throughput(Throughput::Elements(flops));
            for threads in [1, 2] {
                let backend = AnyBackend::Faer(Faer::<f32>::new(threads));
                let mut agent = agent(backend, obs, act, kind);
                let batch = random_batch(obs, act);
                group.bench_function(BenchmarkId::new("threads", threads), |b| {
                    b.iter(|| {
                        agent.update(&batch);
                    })
                });
            }
            group.finish();
        }
    }
}

/// BRO's update (batch 128) and DAC's with BRO's critic (batch 256), on
/// one and two threads. Two threads split the two critic members (faer's
/// split is over ensemble members), not the layers.
fn bro_updates(c: &mut Criterion) {
    type Make = fn(Faer<f32>, usize, usize) -> Box<dyn Agent>;
    type Flops = fn(usize, usize) -> u64;
    let cases: [(&str, Make, Flops, usize); 2] = [
        ("bro", bro_agent::<Faer<f32>>, bro_update_flops, BRO_BATCH),
        (
            "dac_bronet",
            dac_bronet_agent::<Faer<f32>>,
            dac_bronet_update_flops,
            BATCH,
        ),
    ];
    for (name, obs, act) in SIZES {
        for (algo, make, flops_of, batch_size) in cases {
            let flops = flops_of(obs, act);
            println!(
                "{algo} update at {name} sizes: {:.3} GFLOP",
                flops as f64 * 1e-9
            );
            let mut group = c.benchmark_group(format!("{algo}_update_{name}"));
            group.throughput(Throughput::Elements(flops));
            for threads in [1, 2] {
                let mut agent = make(Faer::<f32>::new(threads), obs, act);
                let batch = random_batch_of(batch_size, obs, act);
                group.bench_function(BenchmarkId::new("threads", threads), |b| {
                    b.iter(|| {
                        agent.update(&batch);
                    })
                });
            }
            group.finish();
        }
    }
}

/// The same updates on the candle CPU backend: its default (hand-written
/// VJP, fused in-place Adam/Polyak), candle's autograd VJP, and the
/// parameter updates as plain candle ops. candle's matmuls use
/// `RAYON_NUM_THREADS` threads (default: all cores); its element-wise ops
/// run on the calling thread.
fn candle_updates(c: &mut Criterion) {
    for (name, obs, act) in SIZES {
        for kind in ALGOS {
            let algo = kind.name();
            let flops = update_flops(obs, act, kind);
            let mut group = c.benchmark_group(format!("{algo}_update_{name}_candle"));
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
                let mut agent = agent(backend, obs, act, kind);
                let batch = random_batch(obs, act);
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
    targets = gemm, updates, bro_updates, candle_updates
}
criterion_main!(benches);
