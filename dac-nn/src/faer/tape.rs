//! [`FaerTape`]: the activations and backward scratch of one pass, and the
//! raw views ([`RowBuf`]) through which the threads sharing a pass write
//! their own rows; [`MemberPass`], one member's pass as its layers see it.

use std::ops::Range;
use std::sync::Arc;

use dac_core::MlpSpec;

use super::FaerScalar;
use super::layout::Layout;
use super::pool::ROW_CHUNKS;

/// Activations of one forward pass plus backward scratch.
#[derive(Debug)]
pub struct FaerTape<T> {
    pub(super) layout: Arc<Layout>,
    /// Batch size the buffers are sized for (0 before the first forward).
    pub(super) batch: usize,
    /// Copy of the last forward's input `[batch, input]`.
    pub(super) input: Vec<T>,
    /// Output `[ensemble, batch, output]`.
    pub(super) output: Vec<T>,
    /// A raw view of `output` (see [`MemberTape::views`]).
    pub(super) output_view: RowBuf<T>,
    pub(super) members: Vec<MemberTape<T>>,
}

/// One member's activations and backward scratch.
#[derive(Debug, Default)]
pub(super) struct MemberTape<T> {
    /// Per hidden layer: post-ReLU activation `[batch, width]`.
    act: Vec<Vec<T>>,
    /// Per hidden layer with LayerNorm: normalised pre-activation.
    xhat: Vec<Vec<T>>,
    /// Per hidden layer with LayerNorm: `1 / sqrt(var + eps)` per row.
    rstd: Vec<Vec<T>>,
    /// Backward ping-pong buffers `[batch, max_hidden]`.
    ga: Vec<T>,
    gb: Vec<T>,
    /// BroNet only: the skip's share of the gradient at a residual add.
    gc: Vec<T>,
    /// This member's input gradient (members `1..`; member 0 writes straight
    /// into the caller's buffer).
    pub(super) gin: Vec<T>,
    /// Per hidden layer with LayerNorm: the scale and shift gradients of
    /// each row chunk, `[ROW_CHUNKS, 2, width]`, summed across chunks in
    /// order (so every thread count adds in the same order).
    ln_part: Vec<Vec<T>>,
    /// Raw views of the buffers above for passes the threads share, taken
    /// when the buffers were last sized (they do not move until then).
    pub(super) views: MemberViews<T>,
}

/// One member's pass as its layers see it: the layout, this member's
/// parameters, the pass's input `[batch, input]` and its tape views.
pub(super) struct MemberPass<'a, T> {
    pub(super) lay: &'a Layout,
    pub(super) p: &'a [T],
    pub(super) input: &'a [T],
    pub(super) batch: usize,
    pub(super) mv: &'a MemberViews<T>,
}

impl<'a, T> MemberPass<'a, T> {
    /// Member `e`'s pass: its block of the ensemble's parameters `params`
    /// and its buffers of the tape's `members`.
    pub(super) fn of(
        lay: &'a Layout,
        params: &'a [T],
        input: &'a [T],
        batch: usize,
        members: &'a [MemberTape<T>],
        e: usize,
    ) -> Self {
        Self {
            lay,
            p: &params[e * lay.per_member..(e + 1) * lay.per_member],
            input,
            batch,
            mv: &members[e].views,
        }
    }
}

impl<T> Clone for MemberPass<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for MemberPass<'_, T> {}

/// Raw views of one member's tape buffers (see [`RowBuf`]).
#[derive(Debug)]
pub(super) struct MemberViews<T> {
    pub(super) act: Vec<RowBuf<T>>,
    pub(super) xhat: Vec<RowBuf<T>>,
    pub(super) rstd: Vec<RowBuf<T>>,
    pub(super) ln_part: Vec<RowBuf<T>>,
    pub(super) ga: RowBuf<T>,
    pub(super) gb: RowBuf<T>,
    pub(super) gc: RowBuf<T>,
    pub(super) gin: RowBuf<T>,
}

impl<T> Default for MemberViews<T> {
    fn default() -> Self {
        Self {
            act: Vec::new(),
            xhat: Vec::new(),
            rstd: Vec::new(),
            ln_part: Vec::new(),
            ga: RowBuf::EMPTY,
            gb: RowBuf::EMPTY,
            gc: RowBuf::EMPTY,
            gin: RowBuf::EMPTY,
        }
    }
}

/// Points `views` at `bufs`, reusing its storage.
fn refill<T>(views: &mut Vec<RowBuf<T>>, bufs: &mut [Vec<T>]) {
    views.clear();
    views.extend(bufs.iter_mut().map(|b| RowBuf::of(b)));
}

/// A `[rows, width]` row-major buffer that the threads of one pass share:
/// each writes only its own rows, and reads all rows only after a barrier
/// that follows the last write.
pub(super) struct RowBuf<T> {
    ptr: *mut T,
    len: usize,
}

impl<T> Clone for RowBuf<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for RowBuf<T> {}
// SAFETY: see the type's contract; the passes keep it.
unsafe impl<T: Send> Sync for RowBuf<T> {}
unsafe impl<T: Send> Send for RowBuf<T> {}
impl<T> std::fmt::Debug for RowBuf<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "RowBuf({})", self.len)
    }
}

impl<T> RowBuf<T> {
    const EMPTY: Self = Self {
        ptr: std::ptr::NonNull::dangling().as_ptr(),
        len: 0,
    };

    /// Elements `start..start + len` as a buffer of their own.
    #[inline(always)]
    pub(super) fn sub(self, start: usize, len: usize) -> Self {
        assert!(start + len <= self.len, "RowBuf sub");
        // SAFETY: in bounds of the same allocation.
        Self {
            ptr: unsafe { self.ptr.add(start) },
            len,
        }
    }

    pub(super) fn of(v: &mut [T]) -> Self {
        Self {
            ptr: v.as_mut_ptr(),
            len: v.len(),
        }
    }

    /// Elements `r`.
    ///
    /// # Safety
    /// No thread writes them while the slice lives.
    #[inline(always)]
    pub(super) unsafe fn range<'a>(self, r: Range<usize>) -> &'a [T] {
        assert!(r.start <= r.end && r.end <= self.len, "RowBuf range");
        unsafe { std::slice::from_raw_parts(self.ptr.add(r.start), r.end - r.start) }
    }

    /// Elements `r`, mutably.
    ///
    /// # Safety
    /// No other thread touches them while the slice lives.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(super) unsafe fn range_mut<'a>(self, r: Range<usize>) -> &'a mut [T] {
        assert!(r.start <= r.end && r.end <= self.len, "RowBuf range");
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(r.start), r.end - r.start) }
    }

    /// Rows `r` of width `w`.
    ///
    /// # Safety
    /// As [`Self::range`].
    #[inline(always)]
    pub(super) unsafe fn rows<'a>(self, w: usize, r: Range<usize>) -> &'a [T] {
        unsafe { self.range(r.start * w..r.end * w) }
    }

    /// Rows `r` of width `w`, mutably.
    ///
    /// # Safety
    /// As [`Self::range_mut`].
    #[inline(always)]
    pub(super) unsafe fn rows_mut<'a>(self, w: usize, r: Range<usize>) -> &'a mut [T] {
        unsafe { self.range_mut(r.start * w..r.end * w) }
    }
}

impl<T: FaerScalar> FaerTape<T> {
    /// An empty tape for `spec`, sized on its first pass.
    pub(super) fn new(spec: &MlpSpec) -> Self {
        FaerTape {
            layout: Arc::new(Layout::new(spec)),
            batch: 0,
            input: Vec::new(),
            output: Vec::new(),
            output_view: RowBuf::EMPTY,
            members: (0..spec.ensemble).map(|_| MemberTape::default()).collect(),
        }
    }

    /// Sizes every buffer for `batch` rows (nothing to do at the batch
    /// size of the last pass) and retakes the views.
    pub(super) fn ensure(&mut self, batch: usize) {
        if self.batch == batch {
            return;
        }
        let lay = &*self.layout;
        let spec = &lay.spec;
        let z = T::zero();
        self.input.resize(batch * spec.input, z);
        self.output.resize(spec.ensemble * batch * spec.output, z);
        let hidden = &spec.hidden;
        for (e, m) in self.members.iter_mut().enumerate() {
            m.act.resize_with(hidden.len(), Vec::new);
            let nln = if spec.layer_norm { hidden.len() } else { 0 };
            m.xhat.resize_with(nln, Vec::new);
            m.rstd.resize_with(nln, Vec::new);
            for (l, &h) in hidden.iter().enumerate() {
                m.act[l].resize(batch * h, z);
                if spec.layer_norm {
                    m.xhat[l].resize(batch * h, z);
                    m.rstd[l].resize(batch, z);
                }
            }
            m.ga.resize(batch * lay.max_hidden, z);
            m.gb.resize(batch * lay.max_hidden, z);
            m.gc.resize(
                if spec.residual {
                    batch * lay.max_hidden
                } else {
                    0
                },
                z,
            );
            m.gin.resize(if e == 0 { 0 } else { batch * spec.input }, z);
            m.ln_part.resize_with(nln, Vec::new);
            for (part, &h) in m.ln_part.iter_mut().zip(hidden) {
                part.resize(ROW_CHUNKS * 2 * h, z);
            }
            // Refilled in place: a batch change (acting vs training) must not
            // allocate once both sizes have been seen.
            let v = &mut m.views;
            refill(&mut v.act, &mut m.act);
            refill(&mut v.xhat, &mut m.xhat);
            refill(&mut v.rstd, &mut m.rstd);
            refill(&mut v.ln_part, &mut m.ln_part);
            v.ga = RowBuf::of(&mut m.ga);
            v.gb = RowBuf::of(&mut m.gb);
            v.gc = RowBuf::of(&mut m.gc);
            v.gin = RowBuf::of(&mut m.gin);
        }
        self.output_view = RowBuf::of(&mut self.output);
        self.batch = batch;
    }
}
