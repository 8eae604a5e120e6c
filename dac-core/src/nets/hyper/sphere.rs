//! The hypersphere's pieces of [`super::HyperNet`] on host rows: the
//! learnable per-feature [`Scaler`] and the row normalisation `l2n` with its
//! VJP.

use crate::real::Real;

/// `l2n`'s floor on the norm (`simbaV2_update.py`'s `EPS`).
const NORM_EPS: f64 = 1e-8;

/// A learnable per-feature scale `s (init / scale)` with its Adam state.
#[derive(Clone, Debug)]
pub struct Scaler<T> {
    /// The parameter `s`.
    pub value: Vec<T>,
    /// `init / scale`: the factor the parameterisation multiplies `s` by.
    pub(super) factor: T,
    /// Its gradient from the last backward pass.
    pub grad: Vec<T>,
    /// Adam's first moment.
    pub(super) m: Vec<T>,
    /// Adam's second moment.
    pub(super) v: Vec<T>,
}

impl<T: Real> Scaler<T> {
    pub(super) fn new(width: usize, init: f64, scale: f64) -> Self {
        let z = vec![T::zero(); width];
        Self {
            value: vec![T::of(scale); width],
            factor: T::of(init / scale),
            grad: z.clone(),
            m: z.clone(),
            v: z,
        }
    }

    pub(super) fn forward(&self, x: &[T], out: &mut Vec<T>) {
        let f = self.value.len();
        out.resize(x.len(), T::zero());
        for (o, xr) in out.chunks_exact_mut(f).zip(x.chunks_exact(f)) {
            for j in 0..f {
                o[j] = self.value[j] * self.factor * xr[j];
            }
        }
    }

    /// `g_x = g s factor`; the parameter's gradient `sum_rows g x factor`.
    pub(super) fn backward(&mut self, x: &[T], g: &[T], gx: &mut Vec<T>) {
        let f = self.value.len();
        gx.resize(g.len(), T::zero());
        self.grad.fill(T::zero());
        for ((gxr, gr), xr) in gx
            .chunks_exact_mut(f)
            .zip(g.chunks_exact(f))
            .zip(x.chunks_exact(f))
        {
            for j in 0..f {
                gxr[j] = gr[j] * (self.value[j] * self.factor);
                self.grad[j] += gr[j] * xr[j];
            }
        }
        for g in &mut self.grad {
            *g *= self.factor;
        }
    }
}

/// `out = x / max(||x||, eps)` per row of width `f`; the norms into `norms`.
pub(super) fn l2n<T: Real>(x: &[T], f: usize, out: &mut Vec<T>, norms: &mut Vec<T>) {
    let eps = T::of(NORM_EPS);
    out.resize(x.len(), T::zero());
    norms.resize(x.len() / f, T::zero());
    for ((o, xr), n) in out
        .chunks_exact_mut(f)
        .zip(x.chunks_exact(f))
        .zip(norms.iter_mut())
    {
        let norm = xr.iter().map(|&v| v * v).sum::<T>().sqrt();
        *n = norm;
        let d = if norm > eps { norm } else { eps };
        for (o, &v) in o.iter_mut().zip(xr) {
            *o = v / d;
        }
    }
}

/// VJP of [`l2n`]: `g_x = (g - y (y . g)) / ||x||`, or `g / eps` where the
/// floor held.
pub(super) fn l2n_backward<T: Real>(y: &[T], norms: &[T], g: &[T], f: usize, gx: &mut Vec<T>) {
    let eps = T::of(NORM_EPS);
    gx.resize(g.len(), T::zero());
    for (((gxr, gr), yr), &n) in gx
        .chunks_exact_mut(f)
        .zip(g.chunks_exact(f))
        .zip(y.chunks_exact(f))
        .zip(norms)
    {
        if n > eps {
            let dot = yr.iter().zip(gr).map(|(&a, &b)| a * b).sum::<T>();
            for j in 0..f {
                gxr[j] = (gr[j] - yr[j] * dot) / n;
            }
        } else {
            for j in 0..f {
                gxr[j] = gr[j] / eps;
            }
        }
    }
}
