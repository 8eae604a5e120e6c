//! VJPs against central finite differences in f64.
//!
//! Loss `L = sum(output * R)` for a fixed random `R`. Every parameter and
//! every input coordinate is checked element-wise with
//! `|analytic - fd| / max(|analytic|, |fd|, FLOOR) < 1e-4`, `FLOOR = 1e-6`
//! (fourth-order central stencil, step `1e-4`: truncation ~1e-16 and
//! round-off ~1e-12, far below the tolerance even at the floor).
//! On top, a random projection `<grad, v>` is compared against the
//! directional FD of `L` along `v`.

mod common;

use common::{Rng, init_params, spec};
use dac_core::{Backend, MlpSpec};
use dac_nn::Faer;

const TOL: f64 = 1e-4;
const FLOOR: f64 = 1e-6;
const H: f64 = 1e-4;

/// Fourth-order central difference of `f` at 0.
fn fd(f: impl Fn(f64) -> f64) -> f64 {
    (8.0 * (f(H) - f(-H)) - (f(2.0 * H) - f(-2.0 * H))) / (12.0 * H)
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(FLOOR)
}

struct Problem {
    spec: MlpSpec,
    batch: usize,
    theta: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
}

impl Problem {
    fn new(spec: MlpSpec, batch: usize, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let theta = init_params(&spec, &mut rng);
        let x = rng.vec(batch * spec.input, 1.0);
        let r = rng.vec(spec.ensemble * batch * spec.output, 1.0);
        Self {
            spec,
            batch,
            theta,
            x,
            r,
        }
    }

    fn loss(&self, be: &Faer<f64>, theta: &[f64], x: &[f64]) -> f64 {
        let p = be.params_from_host(&self.spec, theta);
        let mut tape = be.new_tape(&self.spec);
        let y = be.mlp_forward(&p, x, self.batch, &mut tape);
        y.iter().zip(&self.r).map(|(a, b)| a * b).sum()
    }

    /// Analytic (parameter gradient in canonical layout, input gradient).
    fn analytic(&self, be: &Faer<f64>) -> (Vec<f64>, Vec<f64>) {
        let p = be.params_from_host(&self.spec, &self.theta);
        let mut tape = be.new_tape(&self.spec);
        be.mlp_forward(&p, &self.x, self.batch, &mut tape);
        let mut g = be.zeros_like(&p);
        let mut gx = vec![0.0; self.x.len()];
        be.mlp_backward(&p, &mut tape, &self.r, Some(&mut g), Some(&mut gx));
        let mut gh = vec![0.0; self.theta.len()];
        be.params_to_host(&g, &mut gh);
        (gh, gx)
    }

    fn fd_param(&self, be: &Faer<f64>, i: usize) -> f64 {
        fd(|s| {
            let mut t = self.theta.clone();
            t[i] += s;
            self.loss(be, &t, &self.x)
        })
    }

    fn fd_input(&self, be: &Faer<f64>, i: usize) -> f64 {
        fd(|s| {
            let mut x = self.x.clone();
            x[i] += s;
            self.loss(be, &self.theta, &x)
        })
    }

    /// Worst element-wise relative errors (params, input) and the projection error.
    fn check(&self, be: &Faer<f64>) -> (f64, f64, f64) {
        let (gp, gx) = self.analytic(be);
        let ep = (0..gp.len())
            .map(|i| rel_err(gp[i], self.fd_param(be, i)))
            .fold(0.0, f64::max);
        let ex = (0..gx.len())
            .map(|i| rel_err(gx[i], self.fd_input(be, i)))
            .fold(0.0, f64::max);
        // Directional derivative along a random v (params and input together).
        let mut rng = Rng::new(99);
        let vp: Vec<f64> = rng.vec(gp.len(), 1.0);
        let vx: Vec<f64> = rng.vec(gx.len(), 1.0);
        let analytic: f64 = gp
            .iter()
            .zip(&vp)
            .chain(gx.iter().zip(&vx))
            .map(|(a, b)| a * b)
            .sum();
        let shift = |s: f64| {
            let t: Vec<f64> = self.theta.iter().zip(&vp).map(|(a, b)| a + s * b).collect();
            let x: Vec<f64> = self.x.iter().zip(&vx).map(|(a, b)| a + s * b).collect();
            self.loss(be, &t, &x)
        };
        (ep, ex, rel_err(analytic, fd(shift)))
    }
}

fn assert_grads(spec: MlpSpec, batch: usize, seed: u64, threads: usize) {
    let be = Faer::<f64>::new(threads).with_min_parallel_macs(0);
    let pb = Problem::new(spec.clone(), batch, seed);
    let (ep, ex, ed) = pb.check(&be);
    eprintln!("{spec:?} batch {batch}: param {ep:.2e} input {ex:.2e} proj {ed:.2e}");
    assert!(
        ep < TOL && ex < TOL && ed < TOL,
        "{spec:?} batch {batch}: param err {ep:.2e}, input err {ex:.2e}, projection err {ed:.2e}"
    );
}

#[test]
fn mlp_without_layer_norm() {
    assert_grads(spec(1, 5, &[7, 9], 3, false), 4, 1, 1);
}

#[test]
fn mlp_with_layer_norm() {
    assert_grads(spec(1, 5, &[7, 9], 3, true), 4, 2, 1);
}

#[test]
fn ensemble_of_two_with_layer_norm() {
    assert_grads(spec(2, 5, &[7, 9], 3, true), 3, 3, 1);
}

#[test]
fn ensemble_of_two_without_layer_norm() {
    assert_grads(spec(2, 5, &[7, 9], 3, false), 3, 4, 1);
}

#[test]
fn ensemble_of_three_parallel() {
    // Three members on two threads: member 2 shares thread 0 with member 0.
    assert_grads(spec(3, 5, &[7, 9], 3, true), 3, 5, 2);
}

#[test]
fn batch_one_single_hidden_layer() {
    assert_grads(spec(2, 4, &[6], 2, true), 1, 6, 1);
}

#[test]
fn scalar_output_wider_layers() {
    // Width >= 16 exercises the multi-accumulator reductions' main loop.
    assert_grads(spec(2, 5, &[33, 18], 1, true), 5, 7, 2);
}

#[test]
fn no_hidden_layer() {
    assert_grads(spec(2, 5, &[], 3, false), 3, 8, 1);
}

/// The checker itself must reject a wrong gradient.
#[test]
fn checker_rejects_a_perturbed_gradient() {
    let be = Faer::<f64>::new(1);
    let pb = Problem::new(spec(1, 5, &[7, 9], 3, true), 4, 2);
    let (gp, _) = pb.analytic(&be);
    let i = gp.len() / 2;
    let fd = pb.fd_param(&be, i);
    assert!(rel_err(gp[i], fd) < TOL);
    assert!(rel_err(gp[i] * (1.0 + 1e-3), fd) > TOL);
}

/// Without weight gradients the input gradient is unchanged, and the
/// gradients overwrite (do not accumulate into) their buffers.
#[test]
fn skipping_weight_grads_and_overwrite_semantics() {
    let be = Faer::<f64>::new(1);
    let pb = Problem::new(spec(2, 5, &[7, 9], 3, true), 4, 11);
    let p = be.params_from_host(&pb.spec, &pb.theta);
    let mut tape = be.new_tape(&pb.spec);
    be.mlp_forward(&p, &pb.x, pb.batch, &mut tape);
    let mut gx_full = vec![0.0; pb.x.len()];
    let mut g = be.params_from_host(&pb.spec, &vec![7.0; pb.theta.len()]);
    be.mlp_backward(&p, &mut tape, &pb.r, Some(&mut g), Some(&mut gx_full));
    let mut gx = vec![5.0; pb.x.len()];
    be.mlp_backward(&p, &mut tape, &pb.r, None, Some(&mut gx));
    assert_eq!(gx, gx_full);
    let (gp_ref, _) = pb.analytic(&be);
    let mut gh = vec![0.0; pb.theta.len()];
    be.params_to_host(&g, &mut gh);
    assert_eq!(gh, gp_ref);
}
