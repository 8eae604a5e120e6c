//! After warm-up, forward + backward (with and without weight gradients) +
//! Adam (and AdamW) + Polyak + the Tanh-Normal head allocate nothing, on 1
//! and 2 threads, for the MLPs and for BroNets (BRO's critic ensemble and
//! actor shapes, the critic with 100 quantiles). A counting global allocator sees every thread (the backend's
//! workers included). Runs without the libtest harness so that no other
//! test thread allocates concurrently.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use common::{Rng, actor, critic, init_params};
use dac_core::optim::AdamHyper;
use dac_core::tanh_normal::{HeadGrads, TanhNormalBatch};
use dac_core::{Backend, MlpSpec};
use dac_nn::{Faer, FaerParams, FaerTape};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

struct Net {
    spec: MlpSpec,
    p: FaerParams<f32>,
    target: FaerParams<f32>,
    g: FaerParams<f32>,
    m: FaerParams<f32>,
    v: FaerParams<f32>,
    tape: FaerTape<f32>,
    x: Vec<f32>,
    gy: Vec<f32>,
    gx: Vec<f32>,
}

impl Net {
    fn new(be: &Faer<f32>, spec: MlpSpec, batch: usize, rng: &mut Rng) -> Self {
        let p = be.params_from_host(&spec, &init_params::<f32>(&spec, rng));
        Self {
            target: p.clone(),
            g: be.zeros_like(&p),
            m: be.zeros_like(&p),
            v: be.zeros_like(&p),
            tape: be.new_tape(&spec),
            x: rng.vec(batch * spec.input, 1.0),
            gy: rng.vec(spec.ensemble * batch * spec.output, 1.0),
            gx: vec![0.0; batch * spec.input],
            p,
            spec,
        }
    }

    /// Adam for the MLPs, AdamW (BRO's decay) for the BroNets.
    fn hyper(&self) -> AdamHyper {
        AdamHyper {
            weight_decay: if self.spec.residual { 1e-4 } else { 0.0 },
            ..AdamHyper::NETWORK
        }
    }

    fn step(&mut self, be: &Faer<f32>, batch: usize, t: u64) -> f32 {
        let n_in = batch * self.spec.input;
        let n_out = self.spec.ensemble * batch * self.spec.output;
        let y = be.mlp_forward(&self.p, &self.x[..n_in], batch, &mut self.tape);
        let s = y[0];
        be.mlp_backward(
            &self.p,
            &mut self.tape,
            &self.gy[..n_out],
            None,
            Some(&mut self.gx[..n_in]),
        );
        // The last two input columns alone (an actor's loss through the critic).
        let cols = self.spec.input - 2..self.spec.input;
        be.mlp_backward_input_cols(
            &self.p,
            &mut self.tape,
            &self.gy[..n_out],
            cols,
            &mut self.gx[..batch * 2],
        );
        be.mlp_backward(
            &self.p,
            &mut self.tape,
            &self.gy[..n_out],
            Some(&mut self.g),
            Some(&mut self.gx[..n_in]),
        );
        be.mlp_backward(
            &self.p,
            &mut self.tape,
            &self.gy[..n_out],
            Some(&mut self.g),
            None,
        );
        let hyper = self.hyper();
        be.adam_step(&mut self.p, &self.g, &mut self.m, &mut self.v, &hyper, t);
        be.polyak(&self.p, &mut self.target, 0.005);
        s
    }
}

fn run(threads: usize) {
    let be = Faer::<f32>::new(threads);
    let batch = 256;
    let mut rng = Rng::new(1);
    let mut critic = Net::new(&be, critic(), batch, &mut rng);
    let mut actor = Net::new(&be, actor(), batch, &mut rng);
    let mut bro_critic = Net::new(&be, MlpSpec::bronet(2, 23, 64, 2, 100), batch, &mut rng);
    let mut bro_actor = Net::new(&be, MlpSpec::bronet(1, 17, 32, 1, 12), batch, &mut rng);
    let dim = actor.spec.output / 2;
    let noise: Vec<f32> = rng.vec(batch * dim, 1.0);
    let mut sample = TanhNormalBatch::<f32>::default();
    let mut grad_head = vec![0.0f32; batch * actor.spec.output];
    let g_action: Vec<f32> = rng.vec(batch * dim, 1.0);
    let g_logp: Vec<f32> = rng.vec(batch, 1.0);

    let mut body = |t: u64, acting: bool| {
        let b = if acting { 1 } else { batch };
        let mut s = critic.step(&be, b, t) + actor.step(&be, b, t);
        s += bro_critic.step(&be, b, t) + bro_actor.step(&be, b, t);
        let head = be.mlp_forward(
            &actor.p,
            &actor.x[..b * actor.spec.input],
            b,
            &mut actor.tape,
        );
        be.tanh_normal_forward(head, &noise[..b * dim], dim, 1.0, &mut sample);
        be.tanh_normal_backward(
            &sample,
            HeadGrads {
                action: Some(&g_action[..b * dim]),
                log_prob: Some(&g_logp[..b]),
                mean: None,
                log_std: None,
            },
            &mut grad_head[..b * actor.spec.output],
        );
        s += sample.action[0];
        std::hint::black_box(s);
    };
    // Warm-up: sizes every buffer (tapes, faer's per-thread packing space,
    // the head's buffers) at the largest batch.
    for t in 1..=3 {
        body(t, false);
    }
    COUNTING.store(true, Ordering::SeqCst);
    // Training steps interleaved with batch-1 acting steps.
    for t in 4..=20 {
        body(t, t % 3 == 0);
    }
    COUNTING.store(false, Ordering::SeqCst);
    let n = ALLOCS.swap(0, Ordering::SeqCst);
    assert_eq!(n, 0, "{n} allocations after warm-up on {threads} thread(s)");
    println!("no_alloc: 0 allocations after warm-up on {threads} thread(s)");
}

fn main() {
    run(1);
    run(2);
}
