//! The hardware floor an update is measured against: this core's peak f32
//! FMA throughput on its widest vector unit, and the products' rate at the
//! shapes the update's layers actually multiply, through the same row-major
//! views and code the backend's passes use, or faer's GEMM alone for
//! comparison, with the operands in cache or not (`benches/floor.rs`,
//! docs/performance.md).
//!
//! The peak is the best over several counts of independent accumulator
//! chains: one FMA's latency (4 cycles on current x86 cores) over the
//! number of FMA ports (2) means at least 8 chains in flight, and AVX2's 16
//! vector registers cap the count below 16 (two hold the operands) where
//! AVX-512's 32 allow more.

use std::hint::black_box;
use std::time::Instant;

use super::products::{
    GemmKind, Route, forward_product, input_product, narrow_shape, rm, weight_product,
};

/// The vector units [`fma_peak`] can measure, widest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VectorUnit {
    /// 512-bit `zmm` registers, 32 of them (`avx512f`).
    Avx512,
    /// 256-bit `ymm` registers with FMA, 16 of them (`avx2`, `fma`).
    Avx2,
}

impl VectorUnit {
    /// The units this CPU has, widest first (none off x86-64).
    pub fn available() -> Vec<VectorUnit> {
        let mut out = Vec::new();
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                out.push(VectorUnit::Avx512);
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                out.push(VectorUnit::Avx2);
            }
        }
        out
    }

    /// Its name as `lscpu` lists the flag.
    pub fn name(self) -> &'static str {
        match self {
            VectorUnit::Avx512 => "avx512f",
            VectorUnit::Avx2 => "avx2+fma",
        }
    }

    /// f32 lanes per register.
    pub fn lanes(self) -> usize {
        match self {
            VectorUnit::Avx512 => 16,
            VectorUnit::Avx2 => 8,
        }
    }

    /// The accumulator-chain counts measured: up to what its registers hold
    /// besides the two operands.
    pub(crate) fn chain_counts(self) -> &'static [usize] {
        match self {
            VectorUnit::Avx512 => &[4, 8, 10, 12, 16, 20, 24],
            VectorUnit::Avx2 => &[4, 8, 10, 12, 14],
        }
    }

    /// Runs `iters` rounds of one FMA on each of `chains` accumulators
    /// (`acc = acc * x + y`, every lane, accumulators starting at 1) and
    /// returns the sum of all lanes of all accumulators at the end; `None`
    /// for a chain count not in [`Self::chain_counts`] or a unit this CPU
    /// lacks.
    pub(crate) fn fma_chains(self, chains: usize, iters: u64, x: f32, y: f32) -> Option<f32> {
        if !Self::available().contains(&self) {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        {
            macro_rules! dispatch {
                ($f:ident, $($c:literal),*) => {
                    match chains {
                        // SAFETY: the unit's features were detected above.
                        $($c => Some(unsafe { x86::$f::<$c>(iters, x, y) }),)*
                        _ => None,
                    }
                };
            }
            match self {
                VectorUnit::Avx512 => dispatch!(avx512, 4, 8, 10, 12, 16, 20, 24),
                VectorUnit::Avx2 => dispatch!(avx2, 4, 8, 10, 12, 14),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (chains, iters, x, y);
            None
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    /// `C` independent chains of 512-bit FMAs.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn avx512<const C: usize>(iters: u64, x: f32, y: f32) -> f32 {
        let (xv, yv) = (_mm512_set1_ps(x), _mm512_set1_ps(y));
        let mut acc = [_mm512_set1_ps(1.0); C];
        for _ in 0..iters {
            for a in acc.iter_mut() {
                *a = _mm512_fmadd_ps(*a, xv, yv);
            }
        }
        let mut s = _mm512_setzero_ps();
        for a in acc {
            s = _mm512_add_ps(s, a);
        }
        _mm512_reduce_add_ps(s)
    }

    /// `C` independent chains of 256-bit FMAs.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn avx2<const C: usize>(iters: u64, x: f32, y: f32) -> f32 {
        let (xv, yv) = (_mm256_set1_ps(x), _mm256_set1_ps(y));
        let mut acc = [_mm256_set1_ps(1.0); C];
        for _ in 0..iters {
            for a in acc.iter_mut() {
                *a = _mm256_fmadd_ps(*a, xv, yv);
            }
        }
        let mut s = _mm256_setzero_ps();
        for a in acc {
            s = _mm256_add_ps(s, a);
        }
        let mut lanes = [0f32; 8];
        // SAFETY: `lanes` holds the register's 8 f32s.
        unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), s) };
        lanes.iter().sum()
    }
}

/// One vector unit's peak: GFLOP/s (2 per FMA lane) at each chain count.
#[derive(Clone, Debug)]
pub struct FmaPeak {
    /// The unit measured.
    pub unit: VectorUnit,
    /// `(chains, GFLOP/s)`, best of the repetitions, per chain count.
    pub per_chains: Vec<(usize, f64)>,
}

impl FmaPeak {
    /// The best chain count and its GFLOP/s: the unit's peak.
    pub fn best(&self) -> (usize, f64) {
        self.per_chains
            .iter()
            .copied()
            .fold((0, 0.0), |b, c| if c.1 > b.1 { c } else { b })
    }
}

/// Measures `unit`'s peak on this thread: each chain count for about
/// `seconds`, best of `reps` (a peak is a floor, so the best run is the
/// one the host disturbed least). `None` where the CPU lacks the unit.
pub fn fma_peak(unit: VectorUnit, seconds: f64, reps: usize) -> Option<FmaPeak> {
    let mut per_chains = Vec::new();
    for &chains in unit.chain_counts() {
        per_chains.push((chains, fma_rate(unit, chains, seconds, reps)?));
    }
    Some(FmaPeak { unit, per_chains })
}

/// GFLOP/s of `unit` at `chains` chains: rounds calibrated to a tenth of
/// `seconds`, then the best of `reps` timed runs of that many. `None` for
/// a unit this CPU lacks or a chain count it does not measure.
pub fn fma_rate(unit: VectorUnit, chains: usize, seconds: f64, reps: usize) -> Option<f64> {
    let run = |iters: u64| -> Option<f64> {
        let t = Instant::now();
        black_box(unit.fma_chains(chains, black_box(iters), 0.999_999, 1e-7)?);
        Some(t.elapsed().as_secs_f64())
    };
    let mut iters = 1u64 << 12;
    while run(iters)? < seconds / 10.0 && iters < 1 << 40 {
        iters *= 2;
    }
    let mut best = 0.0f64;
    for _ in 0..reps.max(1) {
        let flops = 2.0 * (iters as f64) * (chains * unit.lanes()) as f64;
        best = best.max(flops / run(iters)? * 1e-9);
    }
    Some(best)
}

/// The two row sums of the LayerNorm forward (`bias_ln_relu`: the biased
/// row's sum, then its centred squares) over a `[rows, width]` block, by
/// the vector loops or the portable ones they replaced, for the MLP bench.
pub struct LayerNormRows {
    z0: Vec<f32>,
    z: Vec<f32>,
    bias: Vec<f32>,
    width: usize,
}

impl LayerNormRows {
    /// A block of deterministic values and a bias.
    pub fn new(rows: usize, width: usize) -> Self {
        let z0: Vec<f32> = (0..rows * width)
            .map(|i| ((i * 7) % 13) as f32 * 0.1 - 0.6)
            .collect();
        Self {
            z: z0.clone(),
            z0,
            bias: (0..width).map(|i| (i % 5) as f32 * 0.01).collect(),
            width,
        }
    }

    /// Both sums of every row, the bias added in place as the pass adds it
    /// (so the block drifts by the bias each call; [`Self::reset`] restores
    /// it); returns the variances' total.
    pub fn run(&mut self, vector: bool) -> f32 {
        use super::layernorm::{
            add_bias_sum, centered_sq_sum, portable_add_bias_sum, portable_centered_sq_sum,
        };
        let inv_w = 1.0 / self.width as f32;
        let mut total = 0.0;
        for row in self.z.chunks_exact_mut(self.width) {
            total += if vector {
                let mean = add_bias_sum(row, &self.bias) * inv_w;
                centered_sq_sum(row, mean)
            } else {
                let mean = portable_add_bias_sum(row, &self.bias) * inv_w;
                portable_centered_sq_sum(row, mean)
            };
        }
        total
    }

    /// The block as [`Self::new`] made it.
    pub fn reset(&mut self) {
        self.z.copy_from_slice(&self.z0);
    }
}

/// The buffers of one layer's products, allocated once.
pub struct LayerGemm {
    kind: GemmKind,
    rows: usize,
    fan_in: usize,
    fan_out: usize,
    route: Route,
    /// `copies` operand sets `a`, `b` and `out` end to end; each product
    /// takes the next set, so with enough copies every operand is out of
    /// cache.
    a: Vec<f32>,
    b: Vec<f32>,
    out: Vec<f32>,
    copies: usize,
    next: usize,
}

impl LayerGemm {
    /// A layer of `fan_in -> fan_out` on `rows` rows, for `kind`, with
    /// deterministic operands, through the backend's own choice of kernel
    /// for the shape (faer's GEMM or a narrow kernel of `narrow`).
    pub fn new(kind: GemmKind, rows: usize, fan_in: usize, fan_out: usize) -> Self {
        let fill = |n: usize, k: usize| -> Vec<f32> {
            (0..n).map(|i| ((i * k) % 17) as f32 * 0.05 - 0.4).collect()
        };
        let (a, b, out) = Self::sizes(kind, rows, fan_in, fan_out);
        Self {
            kind,
            rows,
            fan_in,
            fan_out,
            route: Route::Backend,
            a: fill(a, 7),
            b: fill(b, 5),
            out: vec![0.0; out],
            copies: 1,
            next: 0,
        }
    }

    fn sizes(kind: GemmKind, rows: usize, fan_in: usize, fan_out: usize) -> (usize, usize, usize) {
        match kind {
            GemmKind::Forward => (rows * fan_in, fan_in * fan_out, rows * fan_out),
            GemmKind::InputGrad => (rows * fan_out, fan_in * fan_out, rows * fan_in),
            GemmKind::WeightGrad => (rows * fan_in, rows * fan_out, fan_in * fan_out),
        }
    }

    /// The same product by faer's GEMM at every shape.
    pub fn through_faer(mut self) -> Self {
        self.route = Route::Faer;
        self
    }

    /// Whether this product runs faer's GEMM (rather than a narrow kernel).
    pub fn runs_faer(&self) -> bool {
        self.route == Route::Faer || !narrow_shape(self.kind, self.fan_out)
    }

    /// `copies` copies of the operands and output, taken in turn, so that
    /// each product finds its data where a pass inside an update does: out
    /// of the caches the other passes' data took (`copies` sets of about
    /// `bytes()` each). Copy `k` of an operand is the first plus `k / 1024`
    /// per element, so a product that read the wrong copy would show.
    pub fn cold(mut self, copies: usize) -> Self {
        let copies = copies.max(1);
        let tile = |v: &Vec<f32>| -> Vec<f32> {
            (0..copies)
                .flat_map(|k| v.iter().map(move |&x| x + k as f32 / 1024.0))
                .collect()
        };
        self.a = tile(&self.a);
        self.b = tile(&self.b);
        self.out = vec![0.0; self.out.len() * copies];
        self.copies = copies;
        self
    }

    /// [`Self::cold`] with as many copies as make `total` bytes (at least
    /// one).
    pub fn cold_over(self, total: usize) -> Self {
        let copies = total.div_ceil(self.bytes().max(1));
        self.cold(copies)
    }

    /// Bytes of one operand set (both inputs and the output).
    pub fn bytes(&self) -> usize {
        let (a, b, out) = Self::sizes(self.kind, self.rows, self.fan_in, self.fan_out);
        4 * (a + b + out)
    }

    /// FLOPs of one product (2 per multiply-add).
    pub(crate) fn flops(&self) -> f64 {
        2.0 * (self.rows * self.fan_in * self.fan_out) as f64
    }

    /// One product, through the backend's views and kernels.
    pub fn run(&mut self) {
        let (r, i, o) = (self.rows, self.fan_in, self.fan_out);
        let (na, nb, nout) = Self::sizes(self.kind, r, i, o);
        let k = self.next;
        self.next = (self.next + 1) % self.copies;
        let a = &self.a[k * na..(k + 1) * na];
        let b = &self.b[k * nb..(k + 1) * nb];
        let out = &mut self.out[k * nout..(k + 1) * nout];
        match self.kind {
            GemmKind::Forward => forward_product(out, rm(a, r, i), rm(b, i, o), self.route),
            GemmKind::InputGrad => input_product(out, rm(a, r, o), rm(b, i, o)),
            GemmKind::WeightGrad => weight_product(out, rm(a, r, i), rm(b, r, o), self.route),
        }
    }

    /// The last product's output (row major).
    #[cfg(test)]
    pub(crate) fn output(&self) -> &[f32] {
        let n = self.out.len() / self.copies;
        let last = (self.next + self.copies - 1) % self.copies;
        &self.out[last * n..(last + 1) * n]
    }

    /// [`Self::rate`] of a product built for one measurement.
    pub fn rate_of(mut self, seconds: f64, reps: usize) -> f64 {
        self.rate(seconds, reps)
    }

    /// GFLOP/s over about `seconds` of back-to-back products, best of
    /// `reps` timed runs.
    pub fn rate(&mut self, seconds: f64, reps: usize) -> f64 {
        let mut n = 1usize;
        loop {
            let t = Instant::now();
            for _ in 0..n {
                self.run();
            }
            if t.elapsed().as_secs_f64() > seconds / 10.0 || n > 1 << 30 {
                break;
            }
            n *= 2;
        }
        let mut best = 0.0f64;
        for _ in 0..reps.max(1) {
            let t = Instant::now();
            for _ in 0..n {
                self.run();
            }
            best = best.max(self.flops() * n as f64 / t.elapsed().as_secs_f64() * 1e-9);
        }
        black_box(&self.out);
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chain_kernel_runs_every_chain_on_every_lane() {
        // acc = acc * 1 + 1 from 1: each lane ends at 1 + iters, exactly.
        for unit in VectorUnit::available() {
            for &c in unit.chain_counts() {
                let sum = unit.fma_chains(c, 1000, 1.0, 1.0).unwrap();
                assert_eq!(sum, (c * unit.lanes()) as f32 * 1001.0, "{unit:?} {c}");
            }
            assert_eq!(unit.fma_chains(3, 10, 1.0, 1.0), None);
        }
    }

    #[test]
    fn the_peak_lists_every_chain_count_with_a_finite_rate() {
        for unit in VectorUnit::available() {
            let p = fma_peak(unit, 1e-3, 1).unwrap();
            let counts: Vec<usize> = p.per_chains.iter().map(|c| c.0).collect();
            assert_eq!(counts, unit.chain_counts());
            assert!(p.per_chains.iter().all(|c| c.1.is_finite() && c.1 > 0.0));
            assert!(unit.chain_counts().contains(&p.best().0));
        }
    }

    #[test]
    fn each_layer_product_is_the_one_named_by_either_route() {
        // A one-output layer (the backend's own kernels for two of its
        // products), a 12-wide head and a general shape, by faer's GEMM
        // and by the backend, operands hot and over copies that differ.
        for (r, i, o) in [(3, 2, 4), (7, 33, 1), (6, 40, 12)] {
            for kind in GemmKind::ALL {
                for faer in [false, true] {
                    for copies in [1, 3] {
                        let mut g = LayerGemm::new(kind, r, i, o).cold(copies);
                        if faer {
                            g = g.through_faer();
                        }
                        assert_eq!(g.runs_faer(), faer || !narrow_shape(kind, o));
                        g.run();
                        let (a, b) = (g.a.clone(), g.b.clone());
                        let want: Vec<f32> = match kind {
                            GemmKind::Forward => (0..r * o)
                                .map(|n| (0..i).map(|k| a[n / o * i + k] * b[k * o + n % o]).sum())
                                .collect(),
                            GemmKind::InputGrad => (0..r * i)
                                .map(|n| (0..o).map(|k| a[n / i * o + k] * b[n % i * o + k]).sum())
                                .collect(),
                            GemmKind::WeightGrad => (0..i * o)
                                .map(|n| (0..r).map(|k| a[k * i + n / o] * b[k * o + n % o]).sum())
                                .collect(),
                        };
                        assert_eq!(g.output().len(), want.len());
                        for (x, y) in g.output().iter().zip(&want) {
                            assert!((x - y).abs() < 1e-5, "{kind:?} {r}x{i}x{o}: {x} vs {y}");
                        }
                        assert!(g.rate(1e-3, 1) > 0.0);
                    }
                }
            }
        }
    }
}
