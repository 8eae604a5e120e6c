//! The fused loops against the unfused passes they replaced, bit for bit.
use super::*;

/// The separate pass `add_bias_sum` fuses with the bias: `sum(x)` with
/// [`LANES`] independent accumulators.
fn sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let chunks = x.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    reduce(acc) + rest.iter().fold(0.0, |t, &v| t + v)
}

#[test]
fn vector_row_sums_equal_the_portable_loops_bit_for_bit() {
    // Many rows of values of mixed magnitude, so that a different
    // rounding (a fused multiply-add, another summation order) shows.
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let u = (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0;
        u * [1.0, 3.7, 0.01, 250.0][(s & 3) as usize]
    };
    for w in [1, 7, 15, 16, 17, 23, 64, 256, 300] {
        for _ in 0..64 {
            let x: Vec<f32> = (0..w).map(|_| next()).collect();
            let bias: Vec<f32> = (0..w).map(|_| next()).collect();
            let (mut a, mut b) = (x.clone(), x.clone());
            let sa = add_bias_sum(&mut a, &bias);
            let sb = portable_add_bias_sum(&mut b, &bias);
            assert_eq!(sa.to_bits(), sb.to_bits(), "add_bias_sum, width {w}");
            assert_eq!(a, b, "x + bias, width {w}");
            let mean = sa / w as f32;
            assert_eq!(
                centered_sq_sum(&a, mean).to_bits(),
                portable_centered_sq_sum(&a, mean).to_bits(),
                "centered_sq_sum, width {w}"
            );
        }
    }
}

/// Bias, LayerNorm and ReLU as three passes (bias, mean, the rest).
fn bias_ln_relu_unfused(z: &mut [f32], rstd: &mut [f32], act: &mut [f32], l: NormedBias<'_, f32>) {
    let w = l.bias.len();
    let inv_w = 1.0 / w as f32;
    for ((zr, ar), rs) in z.chunks_exact_mut(w).zip(act.chunks_exact_mut(w)).zip(rstd) {
        for (d, &b) in zr.iter_mut().zip(l.bias) {
            *d += b;
        }
        let mean = sum(zr) * inv_w;
        let var = centered_sq_sum(zr, mean) * inv_w;
        let r = 1.0 / (var + l.eps).sqrt();
        *rs = r;
        for (((d, a), &g), &s) in zr.iter_mut().zip(ar.iter_mut()).zip(l.scale).zip(l.shift) {
            let xh = (*d - mean) * r;
            *d = xh;
            *a = (xh * g + s).max(0.0);
        }
    }
}

/// LayerNorm and ReLU backward with the parameter gradients as a pass
/// of their own before the input gradient's.
fn ln_relu_backward_unfused(
    g: &mut [f32],
    act: &[f32],
    xhat: &[f32],
    rstd: &[f32],
    scale: &[f32],
    (dscale, dshift): (&mut [f32], &mut [f32]),
) {
    let w = scale.len();
    let inv_w = 1.0 / w as f32;
    for (((gr, ar), xr), &r) in g
        .chunks_exact_mut(w)
        .zip(act.chunks_exact(w))
        .zip(xhat.chunks_exact(w))
        .zip(rstd)
    {
        for ((((&d, &a), &xh), ds), dt) in gr
            .iter()
            .zip(ar)
            .zip(xr)
            .zip(dscale.iter_mut())
            .zip(dshift.iter_mut())
        {
            let dy = if a > 0.0 { d } else { 0.0 };
            *ds += dy * xh;
            *dt += dy;
        }
        let (s1, s2) = dxhat_sums(gr, ar, xr, scale);
        let (m1, m2) = (s1 * inv_w, s2 * inv_w);
        for (d, &xh) in gr.iter_mut().zip(xr) {
            *d = r * (*d - m1 - xh * m2);
        }
    }
}

/// Deterministic values in [-1, 1) with exact zeros and both signs.
fn values(n: usize, seed: usize) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let k = (i * 2654435761 + seed * 40503) % 1000;
            if k.is_multiple_of(13) {
                0.0
            } else {
                k as f32 / 500.0 - 1.0
            }
        })
        .collect()
}

fn bits(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn fused_bias_ln_relu_equals_the_three_passes_bit_for_bit() {
    for (w, rows) in [(256, 7), (37, 5), (5, 3), (16, 2)] {
        let (bias, scale, shift) = (values(w, 1), values(w, 2), values(w, 3));
        let layer = NormedBias {
            bias: &bias,
            scale: &scale,
            shift: &shift,
            eps: 1e-6,
        };
        let z0 = values(rows * w, 4);
        let (mut z, mut rstd, mut act) = (z0.clone(), vec![0.0; rows], vec![0.0; rows * w]);
        bias_ln_relu(&mut z, &mut rstd, &mut act, layer);
        let (mut zr, mut rr, mut ar) = (z0, vec![0.0; rows], vec![0.0; rows * w]);
        bias_ln_relu_unfused(&mut zr, &mut rr, &mut ar, layer);
        assert_eq!(
            (bits(&z), bits(&rstd), bits(&act)),
            (bits(&zr), bits(&rr), bits(&ar)),
            "width {w}"
        );
    }
}

#[test]
fn fused_ln_relu_backward_equals_the_two_passes_bit_for_bit() {
    for (w, rows) in [(256, 7), (37, 5), (5, 3), (16, 2)] {
        let (act, xhat, scale) = (values(rows * w, 5), values(rows * w, 6), values(w, 7));
        let rstd = values(rows, 8);
        let g0 = values(rows * w, 9);
        let (ds0, dt0) = (values(w, 10), values(w, 11));
        let (mut g, mut ds, mut dt) = (g0.clone(), ds0.clone(), dt0.clone());
        ln_relu_backward(&mut g, &act, &xhat, &rstd, &scale, Some((&mut ds, &mut dt)));
        let (mut gr, mut dsr, mut dtr) = (g0.clone(), ds0, dt0);
        ln_relu_backward_unfused(&mut gr, &act, &xhat, &rstd, &scale, (&mut dsr, &mut dtr));
        assert_eq!(
            (bits(&g), bits(&ds), bits(&dt)),
            (bits(&gr), bits(&dsr), bits(&dtr)),
            "width {w}"
        );
        // Without the parameters: the input gradient alone, unchanged.
        let mut g2 = g0;
        ln_relu_backward(&mut g2, &act, &xhat, &rstd, &scale, None);
        assert_eq!(bits(&g2), bits(&gr), "width {w}, no parameters");
    }
}
