//! Fused, in-place CPU kernels for the candle backend, as candle
//! [`InplaceOp2`]/[`InplaceOp3`]/[`InplaceOp1`] ops: each is one pass over
//! the parameter tensor that neither allocates nor builds a graph node,
//! where the same update written in candle ops takes 5-8 passes and as many
//! fresh tensors. The arithmetic is exactly that of
//! [`dac_core::optim::adam_update`] and [`dac_core::optim::polyak_update`],
//! so the two backends' parameter updates agree bit for bit.

use candle_core::{CpuStorage, InplaceOp1, InplaceOp2, InplaceOp3, Layout, Result, bail};

use super::CandleScalar;

/// The contiguous range of a layout, or an error.
fn range(l: &Layout, name: &str) -> Result<(usize, usize)> {
    match l.contiguous_offsets() {
        Some(r) => Ok(r),
        None => bail!("{name}: operands must be contiguous"),
    }
}

fn slice<'a, T: CandleScalar>(s: &'a CpuStorage, l: &Layout, name: &str) -> Result<&'a [T]> {
    let (a, b) = range(l, name)?;
    match T::cpu_slice(s) {
        Some(v) => Ok(&v[a..b]),
        None => bail!("{name}: dtype mismatch"),
    }
}

fn slice_mut<'a, T: CandleScalar>(
    s: &'a mut CpuStorage,
    l: &Layout,
    name: &str,
) -> Result<&'a mut [T]> {
    let (a, b) = range(l, name)?;
    match T::cpu_slice_mut(s) {
        Some(v) => Ok(&mut v[a..b]),
        None => bail!("{name}: dtype mismatch"),
    }
}

/// `m <- b1 m + (1 - b1) g` (first moment), or with `square` set
/// `v <- b2 v + (1 - b2) g g` (second moment).
pub(crate) struct Moment<T> {
    pub decay: T,
    pub square: bool,
}

impl<T: CandleScalar> InplaceOp2 for Moment<T> {
    fn name(&self) -> &'static str {
        "dac-adam-moment"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let m = slice_mut::<T>(s1, l1, self.name())?;
        let g = slice::<T>(s2, l2, self.name())?;
        if m.len() != g.len() {
            bail!("{}: length mismatch", self.name());
        }
        let (b, c) = (self.decay, T::one() - self.decay);
        if self.square {
            for (v, &g) in m.iter_mut().zip(g) {
                *v = b * *v + c * g * g;
            }
        } else {
            for (m, &g) in m.iter_mut().zip(g) {
                *m = b * *m + c * g;
            }
        }
        Ok(())
    }
}

/// `p <- p - step m / (sqrt(v) + eps_hat)` (the bias-corrected Adam step).
pub(crate) struct AdamApply<T> {
    pub step: T,
    pub eps_hat: T,
    /// `lr * weight_decay` (0: Adam, the original loop).
    pub decay: T,
}

impl<T: CandleScalar> InplaceOp3 for AdamApply<T> {
    fn name(&self) -> &'static str {
        "dac-adam-apply"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<()> {
        let p = slice_mut::<T>(s1, l1, self.name())?;
        let m = slice::<T>(s2, l2, self.name())?;
        let v = slice::<T>(s3, l3, self.name())?;
        if p.len() != m.len() || p.len() != v.len() {
            bail!("{}: length mismatch", self.name());
        }
        let (step, eps, decay) = (self.step, self.eps_hat, self.decay);
        if decay != T::zero() {
            for ((p, &m), &v) in p.iter_mut().zip(m).zip(v) {
                let x = *p;
                *p = x - (step * m / (v.sqrt() + eps) + decay * x);
            }
            return Ok(());
        }
        for ((p, &m), &v) in p.iter_mut().zip(m).zip(v) {
            *p -= step * m / (v.sqrt() + eps);
        }
        Ok(())
    }
}

/// `target <- rate * source + (1 - rate) * target`; `rate = 1` copies.
pub(crate) struct Polyak<T> {
    pub rate: T,
}

impl<T: CandleScalar> InplaceOp2 for Polyak<T> {
    fn name(&self) -> &'static str {
        "dac-polyak"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let t = slice_mut::<T>(s1, l1, self.name())?;
        let s = slice::<T>(s2, l2, self.name())?;
        if t.len() != s.len() {
            bail!("{}: length mismatch", self.name());
        }
        if self.rate == T::one() {
            t.copy_from_slice(s);
        } else {
            let (rate, keep) = (self.rate, T::one() - self.rate);
            for (t, &s) in t.iter_mut().zip(s) {
                *t = rate * s + keep * *t;
            }
        }
        Ok(())
    }
}

/// Sets every element to zero.
pub(crate) struct Zero<T>(pub std::marker::PhantomData<fn() -> T>);

impl<T: CandleScalar> InplaceOp1 for Zero<T> {
    fn name(&self) -> &'static str {
        "dac-zero"
    }
    fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> Result<()> {
        slice_mut::<T>(s, l, self.name())?.fill(T::zero());
        Ok(())
    }
}
