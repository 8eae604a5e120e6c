//! Faer backend throughput. Every benchmark's throughput is set to its FLOP
//! count (2 m n k per GEMM, element-wise work not counted), so criterion's
//! `elem/s` reads as FLOP/s.
//!
//! `cargo bench -p dac-nn --bench mlp -- --warm-up-time 1 --measurement-time 3`
//! (one group: append its name, e.g. `layer_norm_row_sums`)

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use dac_core::optim::AdamHyper;
use dac_core::{Backend, MlpSpec};
use dac_nn::Faer;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

const BATCH: usize = 256;

fn critic() -> MlpSpec {
    MlpSpec {
        ensemble: 2,
        input: 23,
        hidden: vec![256, 256],
        output: 1,
        layer_norm: true,
        residual: false,
        output_bias: true,
    }
}

fn actor() -> MlpSpec {
    MlpSpec {
        ensemble: 1,
        input: 17,
        hidden: vec![256, 256],
        output: 12,
        layer_norm: false,
        residual: false,
        output_bias: true,
    }
}

/// Deterministic pseudo-random values in [-scale, scale).
fn values(n: usize, seed: u64, scale: f32) -> Vec<f32> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
        })
        .collect()
}

#[derive(Clone, Copy)]
enum Pass {
    /// Forward + backward with weight gradients, no input gradient.
    Train,
    /// Forward + backward for the input gradient only (critic in actor loss).
    InputGrad,
}

fn flops(spec: &MlpSpec, batch: usize, pass: Pass) -> u64 {
    let f = spec.forward_macs(batch) as u64;
    let first = (spec.ensemble * batch * spec.input * spec.widths()[1]) as u64;
    2 * match pass {
        // forward + dW for every layer + dX for every layer but the first.
        Pass::Train => 3 * f - first,
        // forward + dX for every layer.
        Pass::InputGrad => 2 * f,
    }
}

fn bench_mlp(c: &mut Criterion, name: &str, spec: MlpSpec, pass: Pass) {
    let mut group = c.benchmark_group(name);
    group.throughput(Throughput::Elements(flops(&spec, BATCH, pass)));
    for threads in [1, 2] {
        let be = Faer::<f32>::new(threads);
        let theta: Vec<f32> = values(spec.num_params(), 1, 0.1);
        let p = be.params_from_host(&spec, &theta);
        let mut g = be.zeros_like(&p);
        let mut tape = be.new_tape(&spec);
        let x = values(BATCH * spec.input, 2, 1.0);
        let gy = values(spec.ensemble * BATCH * spec.output, 3, 1.0);
        let mut gx = vec![0.0f32; x.len()];
        group.bench_function(BenchmarkId::from_parameter(format!("{threads}t")), |b| {
            b.iter(|| {
                black_box(be.mlp_forward(&p, &x, BATCH, &mut tape));
                match pass {
                    Pass::Train => be.mlp_backward(&p, &mut tape, &gy, Some(&mut g), None),
                    Pass::InputGrad => be.mlp_backward(&p, &mut tape, &gy, None, Some(&mut gx)),
                }
                black_box((&g, &gx));
            })
        });
    }
    group.finish();
}

fn gemm_256(c: &mut Criterion) {
    let n = 256;
    let a = Mat::<f32>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f32 - 5.0);
    let b = Mat::<f32>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f32 - 6.0);
    let mut dst = Mat::<f32>::zeros(n, n);
    let mut group = c.benchmark_group("faer_gemm_256");
    group.throughput(Throughput::Elements(2 * (n * n * n) as u64));
    group.bench_function("seq", |bch| {
        bch.iter(|| {
            matmul(
                dst.as_mut(),
                Accum::Replace,
                a.as_ref(),
                b.as_ref(),
                1.0f32,
                Par::Seq,
            );
            black_box(&dst);
        })
    });
    group.finish();
}

/// Adam over the critic's parameters, alone and right after a GEMM (an AVX-512
/// kernel): the second minus a bare GEMM should equal the first.
fn adam(c: &mut Criterion) {
    let be = Faer::<f32>::new(1);
    let spec = critic();
    let n = spec.num_params();
    let mut p = be.params_from_host(&spec, &values(n, 4, 0.1));
    let g = be.params_from_host(&spec, &values(n, 5, 1.0));
    let mut m = be.zeros_like(&p);
    let mut v = be.zeros_like(&p);
    let h = AdamHyper::NETWORK;
    let k = 256;
    let a = Mat::<f32>::from_fn(k, k, |i, j| ((i + j) % 7) as f32);
    let mut dst = Mat::<f32>::zeros(k, k);
    let mut group = c.benchmark_group("adam_critic");
    group.throughput(Throughput::Elements(n as u64));
    group.bench_function("alone", |b| {
        b.iter(|| be.adam_step(&mut p, &g, &mut m, &mut v, &h, 10))
    });
    group.bench_function("gemm_only", |b| {
        b.iter(|| {
            matmul(
                dst.as_mut(),
                Accum::Replace,
                a.as_ref(),
                a.as_ref(),
                1.0f32,
                Par::Seq,
            );
            black_box(&dst);
        })
    });
    group.bench_function("after_gemm", |b| {
        b.iter(|| {
            matmul(
                dst.as_mut(),
                Accum::Replace,
                a.as_ref(),
                a.as_ref(),
                1.0f32,
                Par::Seq,
            );
            black_box(&dst);
            be.adam_step(&mut p, &g, &mut m, &mut v, &h, 10);
        })
    });
    #[cfg(target_arch = "x86_64")]
    group.bench_function("after_gemm_vzeroupper", |b| {
        b.iter(|| {
            matmul(
                dst.as_mut(),
                Accum::Replace,
                a.as_ref(),
                a.as_ref(),
                1.0f32,
                Par::Seq,
            );
            black_box(&dst);
            // SAFETY: AVX is part of the x86-64-v3 baseline this crate builds for.
            unsafe { std::arch::x86_64::_mm256_zeroupper() };
            be.adam_step(&mut p, &g, &mut m, &mut v, &h, 10);
        })
    });
    group.bench_function("polyak", |b| {
        let src = be.zeros_like(&p);
        b.iter(|| be.polyak(&src, &mut p, 0.005))
    });
    group.finish();
}

/// Small batches: where splitting members over threads stops paying
/// (`parallel` forces the split, `auto` uses the backend's threshold).
fn small_batches(c: &mut Criterion) {
    let spec = critic();
    let mut group = c.benchmark_group("critic_small_batch");
    for batch in [4, 16, 64] {
        for (name, be) in [
            ("1t", Faer::<f32>::new(1)),
            ("2t_parallel", Faer::<f32>::new(2).with_min_parallel_macs(0)),
            ("2t_auto", Faer::<f32>::new(2)),
        ] {
            let p = be.params_from_host(&spec, &values(spec.num_params(), 1, 0.1));
            let mut tape = be.new_tape(&spec);
            let x = values(batch * spec.input, 2, 1.0);
            let gy = values(spec.ensemble * batch * spec.output, 3, 1.0);
            let mut gx = vec![0.0f32; x.len()];
            group.throughput(Throughput::Elements(flops(&spec, batch, Pass::InputGrad)));
            group.bench_function(BenchmarkId::new(name, batch), |b| {
                b.iter(|| {
                    black_box(be.mlp_forward(&p, &x, batch, &mut tape));
                    be.mlp_backward(&p, &mut tape, &gy, None, Some(&mut gx));
                })
            });
        }
    }
    group.finish();
}

/// The LayerNorm forward's two row sums over a hidden layer's output at
/// batch 256 (256 x 256), by the vector loops and by the portable loops
/// they replaced (the same bits, `dac-nn/src/faer/kernels.rs`); throughput
/// in elements.
fn layer_norm_rows(c: &mut Criterion) {
    let (rows, width) = (BATCH, 256);
    let mut group = c.benchmark_group("layer_norm_row_sums");
    group.throughput(Throughput::Elements((rows * width) as u64));
    let mut block = dac_nn::probe::LayerNormRows::new(rows, width);
    for (name, vector) in [("portable", false), ("vector", true)] {
        block.reset();
        group.bench_function(name, |b| b.iter(|| black_box(block.run(vector))));
    }
    group.finish();
}

fn benches(c: &mut Criterion) {
    gemm_256(c);
    bench_mlp(c, "critic_train", critic(), Pass::Train);
    bench_mlp(c, "critic_input_grad", critic(), Pass::InputGrad);
    bench_mlp(c, "actor_train", actor(), Pass::Train);
    bench_mlp(c, "actor_input_grad", actor(), Pass::InputGrad);
    adam(c);
    small_batches(c);
    layer_norm_rows(c);
}

criterion_group!(mlp, benches);
criterion_main!(mlp);
