//! Where the candle backend spends its time: individual candle ops at the
//! critic's sizes (k = 2, batch 256, 256 wide), timed one by one, next to
//! a whole forward pass and VJP. Run with
//! `cargo test -p dac-nn --release --test candle_profile -- --ignored --nocapture`.

use std::time::Instant;

use dac_core::{Backend, MlpSpec};
use dac_nn::Candle;
use dac_nn::candle::candle_core::{Device, Tensor};

fn time(name: &str, reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let t = Instant::now();
    for _ in 0..reps {
        f();
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
    eprintln!("{name:<48} {us:>10.1} us");
    us
}

#[test]
#[ignore = "timing report, not a check"]
fn candle_op_costs() {
    let dev = Device::Cpu;
    let (e, b, w, i) = (2usize, 256usize, 256usize, 23usize);
    let x = Tensor::randn(0f32, 1.0, (b, i), &dev).unwrap();
    let w0 = Tensor::randn(0f32, 1.0, (e, i, w), &dev).unwrap();
    let w1 = Tensor::randn(0f32, 1.0, (e, w, w), &dev).unwrap();
    let h = Tensor::randn(0f32, 1.0, (e, b, w), &dev).unwrap();
    let bias = Tensor::randn(0f32, 1.0, (e, 1, w), &dev).unwrap();
    let r = 20;
    time("matmul [2,256,23] bcast x [2,23,256]", r, || {
        x.broadcast_as((e, b, i)).unwrap().matmul(&w0).unwrap();
    });
    time("matmul [2,256,256] x [2,256,256]", r, || {
        h.matmul(&w1).unwrap();
    });
    time("matmul h^T (strided) x du  (dW)", r, || {
        h.transpose(1, 2).unwrap().matmul(&h).unwrap();
    });
    time("matmul du x W^T (strided)  (dX)", r, || {
        h.matmul(&w1.transpose(1, 2).unwrap()).unwrap();
    });
    time("broadcast_add bias", r, || {
        h.broadcast_add(&bias).unwrap();
    });
    time("relu", r, || {
        h.relu().unwrap();
    });
    time("gt(0) + to_dtype (relu mask)", r, || {
        h.gt(0.0)
            .unwrap()
            .to_dtype(dac_nn::candle::candle_core::DType::F32)
            .unwrap();
    });
    time("mul (same shape)", r, || {
        (&h * &h).unwrap();
    });
    time("mean_keepdim(2)", r, || {
        h.mean_keepdim(2).unwrap();
    });
    time("sum(1)", r, || {
        h.sum(1).unwrap();
    });
    time("tanh", r, || {
        h.tanh().unwrap();
    });
    time("exp", r, || {
        h.exp().unwrap();
    });
    time("contiguous copy of transpose", r, || {
        h.transpose(1, 2).unwrap().contiguous().unwrap();
    });
    time("Tensor::zeros [2,256,256]", r, || {
        Tensor::zeros((e, b, w), dac_nn::candle::candle_core::DType::F32, &dev).unwrap();
    });

    let be = Candle::<f32>::cpu();
    for ln in [true, false] {
        let spec = MlpSpec {
            ensemble: 2,
            input: 23,
            hidden: vec![256, 256],
            output: 1,
            layer_norm: ln,
            residual: false,
            output_bias: true,
        };
        let vals: Vec<f32> = (0..spec.num_params())
            .map(|k| ((k as f32) * 0.37).sin() * 0.1)
            .collect();
        let p = be.params_from_host(&spec, &vals);
        let mut g = be.zeros_like(&p);
        let (mut m, mut v) = (be.zeros_like(&p), be.zeros_like(&p));
        let input: Vec<f32> = (0..b * 23).map(|k| ((k as f32) * 0.11).cos()).collect();
        let go = vec![1.0f32; 2 * b];
        let mut gi = vec![0.0f32; b * 23];
        let mut tape = be.new_tape(&spec);
        time(&format!("critic forward (ln={ln})"), r, || {
            be.mlp_forward(&p, &input, b, &mut tape);
        });
        time(&format!("critic VJP, params + input (ln={ln})"), r, || {
            be.mlp_backward(&p, &mut tape, &go, Some(&mut g), Some(&mut gi));
        });
        time(&format!("critic VJP, input only (ln={ln})"), r, || {
            be.mlp_backward(&p, &mut tape, &go, None, Some(&mut gi));
        });
        let mut pp = be.params_from_host(&spec, &vals);
        time("adam step (fused, in place)", r, || {
            be.adam_step(
                &mut pp,
                &g,
                &mut m,
                &mut v,
                &dac_core::optim::AdamHyper::NETWORK,
                1,
            );
        });
        let unf = Candle::<f32>::cpu().with_fused_updates(false);
        time("adam step (candle ops)", r, || {
            unf.adam_step(
                &mut pp,
                &g,
                &mut m,
                &mut v,
                &dac_core::optim::AdamHyper::NETWORK,
                1,
            );
        });
    }
}
