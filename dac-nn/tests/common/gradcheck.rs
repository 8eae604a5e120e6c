//! The gradient checks every backend's VJP is held to: central finite
//! differences in f64 of `L = sum(output * r)`, element-wise against every
//! parameter and input coordinate, and along a random direction.

use dac_core::{Backend, MlpSpec};

use super::{Rng, init_params, spec};

/// Element-wise relative tolerance.
pub const TOL: f64 = 1e-4;
/// The magnitude below which errors are absolute.
pub const FLOOR: f64 = 1e-6;
/// The finite-difference step.
pub const H: f64 = 1e-4;

/// Fourth-order central difference of `f` at 0.
pub fn fd(f: impl Fn(f64) -> f64) -> f64 {
    (8.0 * (f(H) - f(-H)) - (f(2.0 * H) - f(-2.0 * H))) / (12.0 * H)
}

/// `|a - b|` relative to the larger magnitude (at least `FLOOR`).
pub fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(FLOOR)
}

/// `L = sum(output * r)` for fixed random parameters, input and `r`.
pub struct Problem {
    pub spec: MlpSpec,
    pub batch: usize,
    pub theta: Vec<f64>,
    pub x: Vec<f64>,
    pub r: Vec<f64>,
}

impl Problem {
    pub fn new(spec: MlpSpec, batch: usize, seed: u64) -> Self {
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

    pub fn loss<B: Backend<Scalar = f64>>(&self, be: &B, theta: &[f64], x: &[f64]) -> f64 {
        let p = be.params_from_host(&self.spec, theta);
        let mut tape = be.new_tape(&self.spec);
        let y = be.mlp_forward(&p, x, self.batch, &mut tape);
        y.iter().zip(&self.r).map(|(a, b)| a * b).sum()
    }

    /// Analytic (parameter gradient in canonical layout, input gradient).
    pub fn analytic<B: Backend<Scalar = f64>>(&self, be: &B) -> (Vec<f64>, Vec<f64>) {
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

    pub fn fd_param<B: Backend<Scalar = f64>>(&self, be: &B, i: usize) -> f64 {
        fd(|s| {
            let mut t = self.theta.clone();
            t[i] += s;
            self.loss(be, &t, &self.x)
        })
    }

    pub fn fd_input<B: Backend<Scalar = f64>>(&self, be: &B, i: usize) -> f64 {
        fd(|s| {
            let mut x = self.x.clone();
            x[i] += s;
            self.loss(be, &self.theta, &x)
        })
    }

    /// Worst element-wise relative errors (params, input) and the
    /// directional-derivative error.
    pub fn check<B: Backend<Scalar = f64>>(&self, be: &B) -> (f64, f64, f64) {
        let (gp, gx) = self.analytic(be);
        let ep = (0..gp.len())
            .map(|i| rel_err(gp[i], self.fd_param(be, i)))
            .fold(0.0, f64::max);
        let ex = (0..gx.len())
            .map(|i| rel_err(gx[i], self.fd_input(be, i)))
            .fold(0.0, f64::max);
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

/// Panics unless every gradient of `spec` at `batch` agrees with finite
/// differences (see [`Problem::check`]).
pub fn assert_grads<B: Backend<Scalar = f64>>(be: &B, spec: MlpSpec, batch: usize, seed: u64) {
    let pb = Problem::new(spec.clone(), batch, seed);
    let (ep, ex, ed) = pb.check(be);
    eprintln!(
        "{}: {spec:?} batch {batch}: param {ep:.2e} input {ex:.2e} proj {ed:.2e}",
        be.name()
    );
    assert!(
        ep < TOL && ex < TOL && ed < TOL,
        "{}: {spec:?} batch {batch}: param err {ep:.2e}, input err {ex:.2e}, projection err {ed:.2e}",
        be.name()
    );
}

/// The checker must reject a gradient off by 0.1%.
pub fn checker_rejects_a_perturbed_gradient<B: Backend<Scalar = f64>>(be: &B) {
    let pb = Problem::new(spec(2, 5, &[7, 9], 3, true), 4, 2);
    let (gp, _) = pb.analytic(be);
    for i in [0, gp.len() / 2, gp.len() - 1] {
        let fd = pb.fd_param(be, i);
        assert!(rel_err(gp[i], fd) < TOL);
        assert!(rel_err(gp[i] * (1.0 + 1e-3), fd) > TOL);
    }
}

/// Skipping weight gradients leaves the input gradient unchanged (and vice
/// versa); gradients overwrite their buffers.
pub fn skipping_and_overwrite<B: Backend<Scalar = f64>>(be: &B) {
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
    let mut g2 = be.zeros_like(&p);
    be.mlp_backward(&p, &mut tape, &pb.r, Some(&mut g2), None);
    let (gp_ref, _) = pb.analytic(be);
    let (mut gh, mut gh2) = (vec![0.0; pb.theta.len()], vec![0.0; pb.theta.len()]);
    be.params_to_host(&g, &mut gh);
    be.params_to_host(&g2, &mut gh2);
    assert_eq!(gh, gp_ref);
    assert_eq!(gh2, gp_ref);
}
