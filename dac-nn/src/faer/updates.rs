//! Adam and Polyak over a whole parameter vector, split among the threads
//! in ranges when the vector is long enough (element-wise, so any split
//! gives the sequential result bit for bit).

use std::ops::Range;

use dac_core::optim::{AdamHyper, adam_update, polyak_update};

use super::layout::FaerParams;
use super::tape::RowBuf;
use super::{Faer, FaerScalar};

/// Length from which Adam and Polyak split a parameter vector among the
/// threads.
const PARALLEL_MIN_ELEMENTS: usize = 1 << 15;

impl<T: FaerScalar> Faer<T> {
    /// Runs `f(range)` over `0..n` split among the threads (ranges aligned
    /// to 16 elements) when `n` is large enough to pay for it.
    fn for_ranges(&self, n: usize, f: &(dyn Fn(Range<usize>) + Sync)) {
        if self.pool.threads() == 1 || n < PARALLEL_MIN_ELEMENTS {
            f(0..n);
            return;
        }
        self.pool.run_team(&|team| {
            let edge = |i: usize| {
                if i == team.size {
                    n
                } else {
                    (i * n / team.size) & !15
                }
            };
            f(edge(team.id)..edge(team.id + 1));
        });
    }

    /// [`dac_core::Backend::adam_step`] on the threads.
    pub(super) fn adam_split(
        &self,
        params: &mut FaerParams<T>,
        grads: &FaerParams<T>,
        m: &mut FaerParams<T>,
        v: &mut FaerParams<T>,
        hyper: &AdamHyper,
        t: u64,
    ) {
        let n = params.data.len();
        assert!(
            grads.data.len() == n && m.data.len() == n && v.data.len() == n,
            "adam_step: shapes"
        );
        let (pb, mb, vb) = (
            RowBuf::of(&mut params.data),
            RowBuf::of(&mut m.data),
            RowBuf::of(&mut v.data),
        );
        let g = &grads.data[..];
        // Element-wise, so any split gives the sequential result bit for bit.
        self.for_ranges(n, &|r| {
            // SAFETY: each thread updates its own disjoint range.
            let (p, m, v) = unsafe {
                (
                    pb.range_mut(r.clone()),
                    mb.range_mut(r.clone()),
                    vb.range_mut(r.clone()),
                )
            };
            adam_update(p, &g[r], m, v, hyper, t);
        });
    }

    /// [`dac_core::Backend::polyak`] on the threads.
    pub(super) fn polyak_split(&self, source: &FaerParams<T>, target: &mut FaerParams<T>, rate: T) {
        assert_eq!(source.data.len(), target.data.len(), "polyak: shapes");
        if rate == T::one() {
            target.data.copy_from_slice(&source.data);
            return;
        }
        let tb = RowBuf::of(&mut target.data);
        let src = &source.data[..];
        self.for_ranges(src.len(), &|r| {
            // SAFETY: each thread blends its own disjoint range.
            polyak_update(&src[r.clone()], unsafe { tb.range_mut(r) }, rate);
        });
    }
}
