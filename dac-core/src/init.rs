//! Parameter initialisation in the canonical layout: orthogonal weights with
//! per-layer gains, zero biases, LayerNorm scale 1 and shift 0 (as the
//! reference code).

use rand::RngExt;
use rand_distr::StandardNormal;

use crate::backend::MlpSpec;
use crate::real::Real;

/// Gain of orthogonal initialisation for ReLU layers, `sqrt(2)`.
pub(crate) const RELU_GAIN: f64 = std::f64::consts::SQRT_2;

/// How the output layer's columns are initialised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum OutputInit {
    /// One orthogonal matrix with this gain (the critic: `sqrt(2)`).
    Gain(f64),
    /// Actor heads: the first half of the columns (mean) with `mean_gain`,
    /// the second half (raw log-std) with `log_std_gain`, each its own
    /// orthogonal matrix.
    TwoHeads {
        /// Gain of the mean head.
        mean_gain: f64,
        /// Gain of the log-std head.
        log_std_gain: f64,
    },
}

/// Initial parameters of `spec` in the canonical flat layout. Hidden layers
/// get orthogonal weights with gain `sqrt(2)`; every ensemble member is drawn
/// independently.
pub(crate) fn init_mlp<T: Real, R: rand::Rng + ?Sized>(
    spec: &MlpSpec,
    output: OutputInit,
    rng: &mut R,
) -> Vec<T> {
    let mut flat = vec![T::zero(); spec.num_params()];
    let last = spec.layers() - 1;
    for info in spec.tensors() {
        let dst = &mut flat[info.offset..info.offset + info.len()];
        let layer: usize = info.name[5..info.name.find('.').unwrap()].parse().unwrap();
        if info.name.ends_with(".weight") {
            let (rows, cols) = (info.shape[1], info.shape[2]);
            for member in dst.chunks_exact_mut(rows * cols) {
                match (layer == last, output) {
                    (false, _) => orthogonal_into(member, rows, cols, 0, cols, RELU_GAIN, rng),
                    (true, OutputInit::Gain(g)) => {
                        orthogonal_into(member, rows, cols, 0, cols, g, rng)
                    }
                    (
                        true,
                        OutputInit::TwoHeads {
                            mean_gain,
                            log_std_gain,
                        },
                    ) => {
                        let half = cols / 2;
                        orthogonal_into(member, rows, cols, 0, half, mean_gain, rng);
                        orthogonal_into(member, rows, cols, half, cols - half, log_std_gain, rng);
                    }
                }
            }
        } else if info.name.ends_with(".ln_scale") {
            dst.fill(T::one());
        }
    }
    flat
}

/// Writes a `rows x width` orthogonal block (scaled by `gain`) into columns
/// `col0..col0 + width` of the row-major `rows x cols` matrix `dst`.
/// Orthogonal means orthonormal columns when `rows >= width`, orthonormal
/// rows otherwise, as `jax.nn.initializers.orthogonal`.
fn orthogonal_into<T: Real, R: rand::Rng + ?Sized>(
    dst: &mut [T],
    rows: usize,
    cols: usize,
    col0: usize,
    width: usize,
    gain: f64,
    rng: &mut R,
) {
    let q = orthogonal(rows, width, rng);
    for r in 0..rows {
        for c in 0..width {
            dst[r * cols + col0 + c] = T::of(gain * q[r * width + c]);
        }
    }
}

/// A `rows x cols` row-major matrix with orthonormal columns (or rows, if
/// wider than tall): Gram-Schmidt QR of a Gaussian matrix, which yields the
/// sign-corrected Q (positive diagonal of R), i.e. Haar-distributed.
pub fn orthogonal<R: rand::Rng + ?Sized>(rows: usize, cols: usize, rng: &mut R) -> Vec<f64> {
    let (n, k) = (rows.max(cols), rows.min(cols));
    // Columns of an n x k Gaussian matrix, orthonormalised in place.
    let mut a: Vec<Vec<f64>> = (0..k)
        .map(|_| (0..n).map(|_| rng.sample(StandardNormal)).collect())
        .collect();
    for j in 0..k {
        // Two passes of modified Gram-Schmidt for numerical orthogonality.
        for _ in 0..2 {
            for i in 0..j {
                let (done, rest) = a.split_at_mut(j);
                let (qi, aj) = (&done[i], &mut rest[0]);
                let dot: f64 = qi.iter().zip(aj.iter()).map(|(x, y)| x * y).sum();
                for (y, x) in aj.iter_mut().zip(qi) {
                    *y -= dot * x;
                }
            }
        }
        let norm = a[j].iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in &mut a[j] {
            *x /= norm;
        }
    }
    let mut out = vec![0.0; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            // Tall: Q is rows x cols, entry (r, c) = a[c][r]. Wide: Q^T.
            out[r * cols + c] = if rows >= cols { a[c][r] } else { a[r][c] };
        }
    }
    out
}

/// flax's default `Dense` initialisation for a one-layer `spec` (CrossQ's
/// networks): weights from `lecun_normal`, a normal of std
/// `sqrt(1 / fan_in) / 0.8796...` truncated to two of its stds (so the
/// truncated distribution's std is `sqrt(1 / fan_in)`), biases zero.
pub(crate) fn lecun_dense<T: Real, R: rand::Rng + ?Sized>(spec: &MlpSpec, rng: &mut R) -> Vec<T> {
    // The std of a standard normal truncated to [-2, 2], which
    // `variance_scaling` divides by.
    const TRUNCATED_STD: f64 = 0.879_625_661_034_239_8;
    let mut flat = vec![T::zero(); spec.num_params()];
    let std = (1.0 / spec.input as f64).sqrt() / TRUNCATED_STD;
    for info in spec.tensors() {
        if info.name.ends_with(".weight") {
            for w in &mut flat[info.offset..info.offset + info.len()] {
                let z = loop {
                    let z: f64 = rng.sample(StandardNormal);
                    if z.abs() <= 2.0 {
                        break z;
                    }
                };
                *w = T::of(std * z);
            }
        }
    }
    flat
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn gram(m: &[f64], rows: usize, cols: usize, by_cols: bool) -> Vec<f64> {
        let k = if by_cols { cols } else { rows };
        let mut g = vec![0.0; k * k];
        for i in 0..k {
            for j in 0..k {
                g[i * k + j] = if by_cols {
                    (0..rows).map(|r| m[r * cols + i] * m[r * cols + j]).sum()
                } else {
                    (0..cols).map(|c| m[i * cols + c] * m[j * cols + c]).sum()
                };
            }
        }
        g
    }

    #[test]
    fn orthogonal_is_orthonormal_tall_and_wide() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
        for (rows, cols) in [(7, 3), (3, 7), (5, 5)] {
            let q = orthogonal(rows, cols, &mut rng);
            let g = gram(&q, rows, cols, rows >= cols);
            let k = rows.min(cols);
            for i in 0..k {
                for j in 0..k {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((g[i * k + j] - want).abs() < 1e-12, "{rows}x{cols}");
                }
            }
        }
    }

    #[test]
    fn actor_heads_get_their_gains_and_ln_scale_is_one() {
        let spec = MlpSpec {
            ensemble: 1,
            input: 4,
            hidden: vec![8],
            output: 6,
            layer_norm: true,
            residual: false,
            output_bias: true,
        };
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(2);
        let p: Vec<f64> = init_mlp(
            &spec,
            OutputInit::TwoHeads {
                mean_gain: 2.0,
                log_std_gain: 1.0,
            },
            &mut rng,
        );
        let t = spec.tensors();
        let w1 = &t[4];
        assert_eq!(w1.name, "layer1.weight");
        let w = &p[w1.offset..w1.offset + w1.len()];
        // Columns of an 8x3 orthogonal head have norm equal to the gain.
        for (c, gain) in [(0, 2.0), (4, 1.0)] {
            let norm: f64 = (0..8).map(|r| w[r * 6 + c].powi(2)).sum::<f64>().sqrt();
            assert!((norm - gain).abs() < 1e-12);
        }
        let scale = &t[2];
        assert_eq!(scale.name, "layer0.ln_scale");
        assert!(p[scale.offset..scale.offset + 8].iter().all(|&x| x == 1.0));
        let bias = &t[1];
        assert!(p[bias.offset..bias.offset + 8].iter().all(|&x| x == 0.0));
    }
}
