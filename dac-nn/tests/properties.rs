//! Layout round trip, member independence, optimiser agreement with the
//! dac-core host functions, determinism and thread-count invariance.

mod common;

use common::{Rng, actor, critic, init_params, spec};
use dac_core::optim::{AdamHyper, adam_update, polyak_update};
use dac_core::{Backend, MlpSpec};
use dac_nn::Faer;

#[test]
fn host_layout_round_trips() {
    let be = Faer::<f32>::new(1);
    for s in [
        spec(3, 5, &[7, 9], 3, true),
        spec(2, 4, &[6], 1, false),
        critic(),
    ] {
        let mut rng = Rng::new(1);
        let x: Vec<f32> = rng.vec(s.num_params(), 1.0);
        let p = be.params_from_host(&s, &x);
        assert_eq!(be.spec(&p), &s);
        let mut y = vec![0.0f32; x.len()];
        be.params_to_host(&p, &mut y);
        assert_eq!(x, y);
        // Every scalar is placed exactly once (a permutation of the input).
        let mut a = p.as_slice().to_vec();
        let mut b = x.clone();
        a.sort_by(f32::total_cmp);
        b.sort_by(f32::total_cmp);
        assert_eq!(a, b);
    }
}

/// Extracts member `e` of an ensemble's canonical vector as a k=1 vector.
fn member_params(s: &MlpSpec, theta: &[f64], e: usize) -> (MlpSpec, Vec<f64>) {
    let single = MlpSpec {
        ensemble: 1,
        ..s.clone()
    };
    let mut out = Vec::with_capacity(single.num_params());
    for t in s.tensors() {
        let len = t.len() / s.ensemble;
        out.extend_from_slice(&theta[t.offset + e * len..t.offset + (e + 1) * len]);
    }
    assert_eq!(out.len(), single.num_params());
    (single, out)
}

#[test]
fn ensemble_members_are_independent_mlps() {
    let be = Faer::<f64>::new(1);
    let s = spec(3, 5, &[7, 9], 3, true);
    let batch = 4;
    let mut rng = Rng::new(2);
    let theta = init_params::<f64>(&s, &mut rng);
    let x: Vec<f64> = rng.vec(batch * s.input, 1.0);
    let r: Vec<f64> = rng.vec(s.ensemble * batch * s.output, 1.0);
    let p = be.params_from_host(&s, &theta);
    let mut tape = be.new_tape(&s);
    let y = be.mlp_forward(&p, &x, batch, &mut tape).to_vec();
    let mut g = be.zeros_like(&p);
    let mut gx = vec![0.0; x.len()];
    be.mlp_backward(&p, &mut tape, &r, Some(&mut g), Some(&mut gx));
    let mut gh = vec![0.0; theta.len()];
    be.params_to_host(&g, &mut gh);

    let out = batch * s.output;
    let mut gx_sum = vec![0.0; x.len()];
    for e in 0..s.ensemble {
        let (single, th) = member_params(&s, &theta, e);
        let pe = be.params_from_host(&single, &th);
        let mut te = be.new_tape(&single);
        let ye = be.mlp_forward(&pe, &x, batch, &mut te).to_vec();
        assert_eq!(&y[e * out..(e + 1) * out], &ye[..], "member {e} forward");
        let mut ge = be.zeros_like(&pe);
        let mut gxe = vec![0.0; x.len()];
        be.mlp_backward(
            &pe,
            &mut te,
            &r[e * out..(e + 1) * out],
            Some(&mut ge),
            Some(&mut gxe),
        );
        let mut geh = vec![0.0; th.len()];
        be.params_to_host(&ge, &mut geh);
        let (_, mine) = member_params(&s, &gh, e);
        assert_eq!(mine, geh, "member {e} parameter gradient");
        for (a, b) in gx_sum.iter_mut().zip(&gxe) {
            *a += b;
        }
    }
    for (a, b) in gx.iter().zip(&gx_sum) {
        assert!(
            (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
            "input gradient is the member sum"
        );
    }
}

#[test]
fn optimiser_steps_match_the_host_functions() {
    let be = Faer::<f32>::new(1);
    let s = spec(2, 5, &[7, 9], 3, true);
    let n = s.num_params();
    let mut rng = Rng::new(3);
    let theta: Vec<f32> = rng.vec(n, 1.0);
    let grad: Vec<f32> = rng.vec(n, 1.0);
    let src: Vec<f32> = rng.vec(n, 1.0);
    let (mut p, g, mut m, mut v) = (
        be.params_from_host(&s, &theta),
        be.params_from_host(&s, &grad),
        be.params_from_host(&s, &vec![0.0; n]),
        be.params_from_host(&s, &vec![0.0; n]),
    );
    let (mut pr, mut mr, mut vr) = (theta.clone(), vec![0.0f32; n], vec![0.0f32; n]);
    let h = AdamHyper::NETWORK;
    for t in 1..=3 {
        be.adam_step(&mut p, &g, &mut m, &mut v, &h, t);
        adam_update(&mut pr, &grad, &mut mr, &mut vr, &h, t);
    }
    let host = |x: &dac_nn::FaerParams<f32>| {
        let mut o = vec![0.0f32; n];
        be.params_to_host(x, &mut o);
        o
    };
    assert_eq!(host(&p), pr);
    assert_eq!(host(&m), mr);
    assert_eq!(host(&v), vr);

    let sp = be.params_from_host(&s, &src);
    for rate in [0.005f32, 0.5, 1.0] {
        be.polyak(&sp, &mut p, rate);
        polyak_update(&src, &mut pr, rate);
        assert_eq!(host(&p), pr, "polyak rate {rate}");
    }
    be.fill_zero(&mut m);
    assert!(host(&m).iter().all(|&x| x == 0.0));
    assert_eq!(host(&be.zeros_like(&p)), vec![0.0; n]);
}

/// One full forward + backward (with and without weight gradients).
fn pass(
    be: &Faer<f32>,
    s: &MlpSpec,
    batch: usize,
    seed: u64,
) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(seed);
    let theta = init_params::<f32>(s, &mut rng);
    let x: Vec<f32> = rng.vec(batch * s.input, 1.0);
    let r: Vec<f32> = rng.vec(s.ensemble * batch * s.output, 1.0);
    let p = be.params_from_host(s, &theta);
    let mut tape = be.new_tape(s);
    let y = be.mlp_forward(&p, &x, batch, &mut tape).to_vec();
    let mut g = be.zeros_like(&p);
    let mut gx = vec![0.0; x.len()];
    be.mlp_backward(&p, &mut tape, &r, Some(&mut g), Some(&mut gx));
    let mut gx2 = vec![0.0; x.len()];
    be.mlp_backward(&p, &mut tape, &r, None, Some(&mut gx2));
    assert_eq!(gx, gx2);
    (y, g.as_slice().to_vec(), gx, gx2)
}

#[test]
fn results_are_bitwise_reproducible() {
    let be = Faer::<f32>::new(1);
    for s in [critic(), actor()] {
        assert_eq!(pass(&be, &s, 64, 4), pass(&be, &s, 64, 4));
    }
}

/// Whether a pass is split over members (the critic on two threads) or over
/// row chunks (the actor; three members on two threads; anything on three),
/// every element is computed in the same order, so any thread count is
/// bitwise identical.
#[test]
fn thread_count_does_not_change_results() {
    let one = Faer::<f32>::new(1);
    let two = Faer::<f32>::new(2).with_min_parallel_macs(0);
    let three = Faer::<f32>::new(3).with_min_parallel_macs(0);
    for (s, batch) in [
        (critic(), 256),
        (critic(), 1),
        (spec(3, 5, &[7, 9], 3, true), 5),
        (actor(), 32),
        // BroNet: one member (row split), two members (one per thread on
        // two, row split on three).
        (MlpSpec::bronet(1, 5, 8, 2, 3), 37),
        (MlpSpec::bronet(2, 7, 16, 1, 4), 64),
    ] {
        let a = pass(&one, &s, batch, 5);
        let before = two.parallel_passes();
        assert_eq!(a, pass(&two, &s, batch, 5), "{s:?}");
        // The split really ran: for one member (the actor) only the row
        // split can use the second thread.
        assert!(two.parallel_passes() > before, "{s:?} stayed on one thread");
        assert_eq!(a, pass(&three, &s, batch, 5), "{s:?}");
    }
    // Default threshold too (the critic at batch 256 is above it).
    let two_default = Faer::<f32>::new(2);
    assert_eq!(
        pass(&one, &critic(), 256, 6),
        pass(&two_default, &critic(), 256, 6)
    );
}

/// A tape reused across batch sizes gives what a fresh tape gives.
#[test]
fn tape_reuse_across_batch_sizes() {
    let be = Faer::<f32>::new(2).with_min_parallel_macs(0);
    let s = spec(2, 5, &[7, 9], 3, true);
    let mut rng = Rng::new(7);
    let p = be.params_from_host(&s, &init_params::<f32>(&s, &mut rng));
    let mut shared = be.new_tape(&s);
    for batch in [8, 1, 8, 3] {
        let x: Vec<f32> = rng.vec(batch * s.input, 1.0);
        let r: Vec<f32> = rng.vec(s.ensemble * batch * s.output, 1.0);
        let mut fresh = be.new_tape(&s);
        let ya = be.mlp_forward(&p, &x, batch, &mut shared).to_vec();
        let yb = be.mlp_forward(&p, &x, batch, &mut fresh).to_vec();
        assert_eq!(ya, yb);
        let (mut ga, mut gb) = (be.zeros_like(&p), be.zeros_like(&p));
        let (mut xa, mut xb) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        be.mlp_backward(&p, &mut shared, &r, Some(&mut ga), Some(&mut xa));
        be.mlp_backward(&p, &mut fresh, &r, Some(&mut gb), Some(&mut xb));
        assert_eq!(ga, gb);
        assert_eq!(xa, xb);
    }
}

/// f32 agrees with f64 to single precision on the critic shape.
#[test]
fn f32_matches_f64() {
    let s = critic();
    let batch = 16;
    let mut rng = Rng::new(8);
    let theta = init_params::<f64>(&s, &mut rng);
    let x: Vec<f64> = rng.vec(batch * s.input, 1.0);
    let b64 = Faer::<f64>::new(1);
    let b32 = Faer::<f32>::new(1);
    let p64 = b64.params_from_host(&s, &theta);
    let theta32: Vec<f32> = theta.iter().map(|&v| v as f32).collect();
    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    let p32 = b32.params_from_host(&s, &theta32);
    let mut t64 = b64.new_tape(&s);
    let mut t32 = b32.new_tape(&s);
    let y64 = b64.mlp_forward(&p64, &x, batch, &mut t64);
    let y32 = b32.mlp_forward(&p32, &x32, batch, &mut t32);
    for (a, b) in y64.iter().zip(y32) {
        assert!((a - *b as f64).abs() < 1e-3 * (1.0 + a.abs()), "{a} vs {b}");
    }
}

/// The figures `benches/threads.rs` prints, in a tiny version: the pool's
/// synchronisation costs come out as positive, finite times, and a wake-up
/// after the workers parked costs several times a fork-join while they spin
/// (so the probe really lets them park).
#[test]
fn sync_probe_measures_the_pool() {
    let c = dac_nn::probe::sync_costs(2, 200);
    assert_eq!(c.threads, 2);
    for (name, ns) in [
        ("fork-join", c.fork_join_ns),
        ("barrier", c.barrier_ns),
        ("wake-up", c.wake_after_idle_ns),
    ] {
        assert!(ns.is_finite() && ns > 0.0, "{name}: {ns}");
    }
    assert!(c.wake_after_idle_ns > 5.0 * c.fork_join_ns, "{c:?}");
}
