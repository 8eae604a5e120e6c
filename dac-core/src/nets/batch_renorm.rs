//! Batch Renormalization (Ioffe, 2017) as CrossQ's released code runs it
//! (github.com/adityab/CrossQ, `sbx/sac/policies.py`, class `BatchRenorm`):
//! per feature, over the rows of one batch,
//!
//! - batch statistics `mu = mean(x)`, `var = max(0, mean(x^2) - mu^2)`;
//! - during the first `warmup` training passes, plain batch norm:
//!   `m = mu`, `v = var`;
//! - after them, `r = clip(sqrt(var + eps) / sqrt(rv + eps), 1/r_max, r_max)`,
//!   `d = clip((mu - rm) / sqrt(rv + eps), -d_max, d_max)` (both without
//!   gradient), `v = var / r^2`, `m = mu - d sqrt(var) / r`;
//! - `y = (x - m) rsqrt(v + eps) scale + bias`;
//! - the running statistics move towards the batch's:
//!   `rm <- p rm + (1 - p) mu`, `rv <- p rv + (1 - p) var`, and the pass
//!   counter grows by one.
//!
//! In evaluation mode `m = rm`, `v = rv` and nothing moves.
//!
//! The gradient flows through `mu` and `var` (not through `r` and `d`). One
//! deviation from the released code, which only shows on a feature constant
//! over the batch (`var = 0`, a ReLU unit dead on every row): there
//! `sqrt(var)`'s infinite derivative, multiplied by zero, makes the released
//! gradient NaN; here that term is zero.

use crate::real::Real;

/// Batch renormalisation's constants (CrossQ's `train.py` and the layer's
/// defaults).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenormHyper {
    /// Weight of the old running statistics per training pass (0.99).
    pub momentum: f64,
    /// Variance epsilon (0.001, the layer's default).
    pub eps: f64,
    /// Bound on the std ratio `r` (3).
    pub r_max: f64,
    /// Bound on the mean shift `d` (5).
    pub d_max: f64,
    /// Training passes of plain batch norm before renormalisation starts
    /// (100,000, fixed in the released layer).
    pub warmup: u64,
}

impl Default for RenormHyper {
    fn default() -> Self {
        Self {
            momentum: 0.99,
            eps: 1e-3,
            r_max: 3.0,
            d_max: 5.0,
            warmup: 100_000,
        }
    }
}

/// Which statistics a pass normalises with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stats {
    /// The batch's (renormalised once warmed up), moving the running ones
    /// and counting the pass: a training pass.
    Train,
    /// The batch's, as a training pass would, moving nothing (DAC's KL
    /// anchor on CrossQ: pi_c seen as in its own training pass).
    Batch,
    /// The running ones: an evaluation pass.
    Running,
}

/// One batch-renormalisation layer over `features` columns: learnable
/// `scale` and `bias`, running statistics and the training-pass counter.
#[derive(Clone, Debug)]
pub struct BatchRenorm<T> {
    /// Learnable scale (gamma), initially 1.
    pub scale: Vec<T>,
    /// Learnable bias (beta), initially 0.
    pub bias: Vec<T>,
    /// Running mean, initially 0.
    pub running_mean: Vec<T>,
    /// Running variance, initially 1.
    pub running_var: Vec<T>,
    /// Training passes so far (the warm-up counts them).
    pub steps: u64,
    /// The constants.
    pub hyper: RenormHyper,
}

/// What one pass of a [`BatchRenorm`] keeps for its VJP, sized on first use.
#[derive(Clone, Debug, Default)]
pub struct RenormTape<T> {
    rows: usize,
    train: bool,
    /// The input `[rows, features]`.
    x: Vec<T>,
    /// Per feature: the mean `m` subtracted.
    m: Vec<T>,
    /// Per feature: `rsqrt(v + eps)`.
    inv: Vec<T>,
    /// Per feature: the batch mean `mu`.
    mu: Vec<T>,
    /// Per feature: `d / r` (0 before the warm-up ends).
    shift: Vec<T>,
    /// Per feature: `1 / r^2` (1 before the warm-up ends).
    inv_r2: Vec<T>,
    /// Per feature: `sqrt(var)`.
    sigma: Vec<T>,
    /// Per feature: `d max(0, u) / du` at `u = mean(x^2) - mu^2`, as JAX
    /// takes it (1 above, 1/2 at a tie, 0 below).
    clamp: Vec<T>,
    /// Per feature: the input gradient's coefficients (scratch of the VJP).
    coef: Vec<[T; 3]>,
}

impl<T: Real> BatchRenorm<T> {
    /// A fresh layer: scale 1, bias 0, running mean 0 and variance 1.
    pub fn new(features: usize, hyper: RenormHyper) -> Self {
        Self {
            scale: vec![T::one(); features],
            bias: vec![T::zero(); features],
            running_mean: vec![T::zero(); features],
            running_var: vec![T::one(); features],
            steps: 0,
            hyper,
        }
    }

    /// Number of features.
    pub fn features(&self) -> usize {
        self.scale.len()
    }

    /// Whether the next training pass renormalises (the warm-up is over).
    pub fn warmed_up(&self) -> bool {
        self.steps >= self.hyper.warmup
    }

    /// Normalises `x` `[rows, features]` into `out` with the statistics
    /// `stats` names.
    pub fn forward(
        &mut self,
        x: &[T],
        rows: usize,
        stats: Stats,
        tape: &mut RenormTape<T>,
        out: &mut [T],
    ) {
        let f = self.features();
        debug_assert_eq!(x.len(), rows * f);
        tape.resize(rows, f, stats != Stats::Running);
        tape.x.copy_from_slice(x);
        let eps = T::of(self.hyper.eps);
        if stats != Stats::Running {
            self.batch_statistics(x, rows, tape, stats == Stats::Train);
        } else {
            tape.m.copy_from_slice(&self.running_mean);
            for (inv, &rv) in tape.inv.iter_mut().zip(&self.running_var) {
                *inv = T::one() / (rv + eps).sqrt();
            }
        }
        for (row_in, row_out) in x.chunks_exact(f).zip(out.chunks_exact_mut(f)) {
            for j in 0..f {
                // flax's `_normalize`: (x - m) * (rsqrt(v + eps) * scale) + bias.
                row_out[j] = (row_in[j] - tape.m[j]) * (tape.inv[j] * self.scale[j]) + self.bias[j];
            }
        }
    }

    /// The batch's statistics into `tape`; with `moving`, the running ones
    /// moved and the pass counted.
    fn batch_statistics(&mut self, x: &[T], rows: usize, tape: &mut RenormTape<T>, moving: bool) {
        let f = self.features();
        let h = self.hyper;
        let (eps, n) = (T::of(h.eps), T::of(rows as f64));
        let warm = self.warmed_up();
        let p = T::of(h.momentum);
        // Row by row, so that every pass reads memory in order: the sums
        // of x and x^2 per feature (in tape.mu and tape.sigma until the
        // per-feature step below overwrites them).
        tape.mu.fill(T::zero());
        tape.sigma.fill(T::zero());
        for row in x.chunks_exact(f) {
            for ((s, s2), &v) in tape.mu.iter_mut().zip(tape.sigma.iter_mut()).zip(row) {
                *s += v;
                *s2 += v * v;
            }
        }
        for j in 0..f {
            let (s, s2) = (tape.mu[j], tape.sigma[j]);
            let (mu, mu2) = (s / n, s2 / n);
            let u = mu2 - mu * mu;
            let var = if u > T::zero() { u } else { T::zero() };
            tape.clamp[j] = if u > T::zero() {
                T::one()
            } else if u == T::zero() {
                T::of(0.5)
            } else {
                T::zero()
            };
            let (mut m, mut v, mut shift, mut inv_r2) = (mu, var, T::zero(), T::one());
            if warm {
                let ra_std = (self.running_var[j] + eps).sqrt();
                let r = clip(
                    (var + eps).sqrt() / ra_std,
                    T::of(1.0 / h.r_max),
                    T::of(h.r_max),
                );
                let d = clip(
                    (mu - self.running_mean[j]) / ra_std,
                    T::of(-h.d_max),
                    T::of(h.d_max),
                );
                v = var / (r * r);
                m = mu - d * var.sqrt() / r;
                shift = d / r;
                inv_r2 = T::one() / (r * r);
            }
            tape.m[j] = m;
            tape.inv[j] = T::one() / (v + eps).sqrt();
            tape.mu[j] = mu;
            tape.shift[j] = shift;
            tape.inv_r2[j] = inv_r2;
            tape.sigma[j] = var.sqrt();
            if moving {
                self.running_mean[j] = p * self.running_mean[j] + (T::one() - p) * mu;
                self.running_var[j] = p * self.running_var[j] + (T::one() - p) * var;
            }
        }
        if moving {
            self.steps += 1;
        }
    }

    /// VJP of the pass recorded in `tape` for the output gradient `grad_out`:
    /// writes the input gradient into `grad_in` and, for a training pass,
    /// the scale and bias gradients into `grad_scale`, `grad_bias` (an
    /// evaluation pass leaves them untouched: nothing trains through it).
    pub fn backward(
        &self,
        tape: &mut RenormTape<T>,
        grad_out: &[T],
        grad_in: &mut [T],
        grad_scale: &mut [T],
        grad_bias: &mut [T],
    ) {
        let (f, rows) = (self.features(), tape.rows);
        if !tape.train {
            for (gi, go) in grad_in.chunks_exact_mut(f).zip(grad_out.chunks_exact(f)) {
                for j in 0..f {
                    gi[j] = go[j] * (tape.inv[j] * self.scale[j]);
                }
            }
            return;
        }
        let n = T::of(rows as f64);
        let (half, two) = (T::of(0.5), T::of(2.0));
        // Row by row: the sums over rows of g and g (x - m) per feature.
        grad_bias.fill(T::zero());
        grad_scale.fill(T::zero());
        for (xr, gr) in tape.x.chunks_exact(f).zip(grad_out.chunks_exact(f)) {
            for j in 0..f {
                grad_bias[j] += gr[j];
                grad_scale[j] += gr[j] * (xr[j] - tape.m[j]);
            }
        }
        for j in 0..f {
            let (inv, scale) = (tape.inv[j], self.scale[j]);
            let (gb, gxm) = (grad_bias[j], grad_scale[j]);
            grad_scale[j] = gxm * inv;
            // y = (x - m) inv scale: dL/dm = -scale inv sum g; dL/dv = -scale
            // inv^3 / 2 sum g (x - m).
            let d_m = -scale * inv * gb;
            let d_v = -half * scale * inv * inv * inv * gxm;
            // m = mu - (d/r) sqrt(var), v = var / r^2.
            let mut d_var = d_v * tape.inv_r2[j];
            if tape.shift[j] != T::zero() && tape.sigma[j] > T::zero() {
                d_var -= d_m * tape.shift[j] * half / tape.sigma[j];
            }
            // var = max(0, mean(x^2) - mu^2).
            let d_mu2 = d_var * tape.clamp[j];
            let d_mu = d_m - two * tape.mu[j] * d_mu2;
            // dx = g scale inv + d_mu / n + 2 x d_mu2 / n, per feature.
            tape.coef[j] = [scale * inv, d_mu / n, two * d_mu2 / n];
        }
        for ((xr, gr), gi) in tape
            .x
            .chunks_exact(f)
            .zip(grad_out.chunks_exact(f))
            .zip(grad_in.chunks_exact_mut(f))
        {
            for j in 0..f {
                let [a, b, c] = tape.coef[j];
                gi[j] = gr[j] * a + b + xr[j] * c;
            }
        }
    }
}

fn clip<T: Real>(x: T, lo: T, hi: T) -> T {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

impl<T: Real> RenormTape<T> {
    fn resize(&mut self, rows: usize, features: usize, train: bool) {
        self.rows = rows;
        self.train = train;
        self.x.resize(rows * features, T::zero());
        for v in [
            &mut self.m,
            &mut self.inv,
            &mut self.mu,
            &mut self.shift,
            &mut self.inv_r2,
            &mut self.sigma,
            &mut self.clamp,
        ] {
            v.resize(features, T::zero());
        }
        self.coef.resize(features, [T::zero(); 3]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn stats(train: bool) -> Stats {
        if train { Stats::Train } else { Stats::Running }
    }

    /// `sum(g . y)` of a pass from a copy of `layer`; once warmed up, with
    /// `r` and `d` held at `frozen` (they carry no gradient), written out
    /// here from the released layer's lines rather than taken from it.
    fn loss(
        layer: &BatchRenorm<f64>,
        x: &[f64],
        rows: usize,
        train: bool,
        g: &[f64],
        frozen: Option<&(Vec<f64>, Vec<f64>)>,
    ) -> f64 {
        let Some((r, d)) = frozen else {
            let mut l = layer.clone();
            let mut out = vec![0.0; x.len()];
            l.forward(x, rows, stats(train), &mut RenormTape::default(), &mut out);
            return out.iter().zip(g).map(|(a, b)| a * b).sum();
        };
        let f = layer.features();
        let eps = layer.hyper.eps;
        let mut total = 0.0;
        for j in 0..f {
            let col: Vec<f64> = x.iter().skip(j).step_by(f).copied().collect();
            let mu = col.iter().sum::<f64>() / rows as f64;
            let var = (col.iter().map(|v| v * v).sum::<f64>() / rows as f64 - mu * mu).max(0.0);
            let (m, v) = (mu - d[j] * var.sqrt() / r[j], var / (r[j] * r[j]));
            for (i, xv) in col.iter().enumerate() {
                let y = (xv - m) / (v + eps).sqrt() * layer.scale[j] + layer.bias[j];
                total += y * g[i * f + j];
            }
        }
        total
    }

    /// `r` and `d` of a warmed-up layer's training pass over `x`.
    fn r_and_d(layer: &BatchRenorm<f64>, x: &[f64], rows: usize) -> (Vec<f64>, Vec<f64>) {
        let (f, h) = (layer.features(), layer.hyper);
        (0..f)
            .map(|j| {
                let col: Vec<f64> = x.iter().skip(j).step_by(f).copied().collect();
                let mu = col.iter().sum::<f64>() / rows as f64;
                let var = (col.iter().map(|v| v * v).sum::<f64>() / rows as f64 - mu * mu).max(0.0);
                let ra_std = (layer.running_var[j] + h.eps).sqrt();
                let r = ((var + h.eps).sqrt() / ra_std).clamp(1.0 / h.r_max, h.r_max);
                let d = ((mu - layer.running_mean[j]) / ra_std).clamp(-h.d_max, h.d_max);
                (r, d)
            })
            .unzip()
    }

    fn layer(rng: &mut Xoshiro256PlusPlus, f: usize, steps: u64) -> BatchRenorm<f64> {
        let mut l = BatchRenorm::new(f, RenormHyper::default());
        for j in 0..f {
            l.scale[j] = 1.0 + 0.3 * rng.sample::<f64, _>(StandardNormal);
            l.bias[j] = 0.3 * rng.sample::<f64, _>(StandardNormal);
            l.running_mean[j] = 0.5 * rng.sample::<f64, _>(StandardNormal);
            l.running_var[j] = 0.2 + rng.random::<f64>();
        }
        l.steps = steps;
        l
    }

    /// Every gradient of a pass, before the warm-up ends, after it (with
    /// `r` and `d` inside and at their bounds), and in evaluation mode,
    /// against central differences.
    #[test]
    fn vjp_matches_central_differences() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let (rows, f) = (7, 4);
        for (steps, train, spread) in [
            (0, true, 1.0),
            (100_000, true, 1.0),
            (100_000, true, 8.0),
            (0, false, 1.0),
        ] {
            let l = layer(&mut rng, f, steps);
            let x: Vec<f64> = (0..rows * f)
                .map(|i| spread * rng.sample::<f64, _>(StandardNormal) + (i % f) as f64)
                .collect();
            let g: Vec<f64> = (0..rows * f).map(|_| rng.sample(StandardNormal)).collect();
            let mut tape = RenormTape::default();
            let mut out = vec![0.0; x.len()];
            l.clone()
                .forward(&x, rows, stats(train), &mut tape, &mut out);
            let (mut gx, mut gs, mut gb) = (vec![0.0; x.len()], vec![0.0; f], vec![0.0; f]);
            l.backward(&mut tape, &g, &mut gx, &mut gs, &mut gb);
            let frozen = (train && l.warmed_up()).then(|| r_and_d(&l, &x, rows));
            let frozen = frozen.as_ref();
            // The written-out renormalisation is the layer's at the base point.
            let direct: f64 = out.iter().zip(&g).map(|(a, b)| a * b).sum();
            assert!(
                (loss(&l, &x, rows, train, &g, frozen) - direct).abs()
                    < 1e-9 * (1.0 + direct.abs())
            );
            let h = 1e-6;
            let close = |what: &str, a: f64, n: f64| {
                assert!(
                    (a - n).abs() <= 1e-6 * (1.0 + n.abs()),
                    "{what}: analytic {a}, numeric {n} (steps {steps}, train {train})"
                );
            };
            for i in 0..x.len() {
                let (mut p, mut m) = (x.clone(), x.clone());
                p[i] += h;
                m[i] -= h;
                close(
                    "x",
                    gx[i],
                    (loss(&l, &p, rows, train, &g, frozen) - loss(&l, &m, rows, train, &g, frozen))
                        / (2.0 * h),
                );
            }
            if train {
                for j in 0..f {
                    let (mut p, mut m) = (l.clone(), l.clone());
                    p.scale[j] += h;
                    m.scale[j] -= h;
                    close(
                        "scale",
                        gs[j],
                        (loss(&p, &x, rows, train, &g, frozen)
                            - loss(&m, &x, rows, train, &g, frozen))
                            / (2.0 * h),
                    );
                    let (mut p, mut m) = (l.clone(), l.clone());
                    p.bias[j] += h;
                    m.bias[j] -= h;
                    close(
                        "bias",
                        gb[j],
                        (loss(&p, &x, rows, train, &g, frozen)
                            - loss(&m, &x, rows, train, &g, frozen))
                            / (2.0 * h),
                    );
                }
            }
        }
    }

    /// Training passes move the running statistics by the momentum and count
    /// themselves; evaluation passes do neither and use the running ones.
    #[test]
    fn running_statistics_move_in_training_only() {
        let mut l = BatchRenorm::<f64>::new(1, RenormHyper::default());
        let x = [1.0, 3.0];
        let mut out = [0.0; 2];
        l.forward(&x, 2, Stats::Train, &mut RenormTape::default(), &mut out);
        assert_eq!(l.steps, 1);
        assert!((l.running_mean[0] - 0.01 * 2.0).abs() < 1e-15);
        assert!((l.running_var[0] - (0.99 + 0.01 * 1.0)).abs() < 1e-15);
        // Batch statistics: (x - 2) / sqrt(1 + 0.001).
        assert!((out[0] + 1.0 / 1.001f64.sqrt()).abs() < 1e-12);
        let before = l.clone();
        l.forward(&x, 2, Stats::Running, &mut RenormTape::default(), &mut out);
        assert_eq!(
            (l.steps, &l.running_mean),
            (before.steps, &before.running_mean)
        );
        let expect = (1.0 - l.running_mean[0]) / (l.running_var[0] + 1e-3).sqrt();
        assert!((out[0] - expect).abs() < 1e-12);
    }
}
