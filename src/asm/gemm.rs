//! The network's matrix products: weights packed once at load, inputs written in panels.
//!
//! A layer computes `C = W·X + b` (then ReLU for a convolution) with `W` its `m × k`
//! weights and `X` a `k × n` matrix (the im2col columns of a convolution, one per output
//! pixel). A general product ([`matrixmultiply`]) copies both `W` and `X` into its own
//! blocked order on every call, which on this network cost as much as the arithmetic.
//! Here both are already in the order the kernel reads:
//!
//! - [`PackedWeights`]: `W` in blocks of [`MR`] rows; block `i` holds, for each `p < k`,
//!   the `MR` values `W[i·MR + r][p]` one after another (rows past `m` are zero).
//! - [`Panels`]: `X` in panels of [`NR`] columns; panel `q` holds, for each `p < k`, the
//!   `NR` values `X[p][q·NR + l]` one after another (what an im2col writes directly).
//!
//! The kernel keeps an `MR × NR` block of `C` in registers and adds, for each `p`, the
//! outer product of the `MR` weights and the `NR` inputs: `MR·NR` multiply-adds for
//! `MR + NR` values read, all of them in order.
//!
//! ```
//! use facemirror::asm::gemm::{multiply, PackedWeights, Panels};
//! // W = [[1, 2], [3, 4], [5, 6]] (m = 3, k = 2), X = [[1, 0, 2], [0, 1, 3]] (n = 3).
//! let w = PackedWeights::new(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &[0.0, 0.5, -100.0], 3, 2);
//! let x = Panels::from_rows(&[1.0, 0.0, 2.0, 0.0, 1.0, 3.0], 2, 3);
//! let mut c = Vec::new();
//! multiply(&w, &x, false, &mut c);
//! assert_eq!(c, [1.0, 2.0, 8.0, 3.5, 4.5, 18.5, -95.0, -94.0, -72.0]);
//! multiply(&w, &x, true, &mut c); // with ReLU
//! assert_eq!(&c[6..], [0.0, 0.0, 0.0]);
//! ```

/// Rows of `C` a kernel call computes.
pub const MR: usize = 4;
/// Columns of `C` a kernel call computes (two 8-lane registers).
pub const NR: usize = 16;
/// Bytes of panels one pass over the weight blocks works through, so that they stay in
/// the second-level cache while each weight block stays in the first.
const PANEL_GROUP_BYTES: usize = 128 * 1024;

/// A layer's `m × k` weights in blocks of [`MR`] rows, and its biases.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedWeights {
    pub m: usize,
    pub k: usize,
    data: Vec<f32>,
    bias: Vec<f32>,
}

impl PackedWeights {
    /// Packs row-major `weights` (`m × k`) and `bias` (`m`).
    pub fn new(weights: &[f32], bias: &[f32], m: usize, k: usize) -> PackedWeights {
        assert_eq!(weights.len(), m * k, "weights are m × k");
        assert_eq!(bias.len(), m, "one bias per row");
        let blocks = m.div_ceil(MR);
        let mut data = vec![0.0; blocks * k * MR];
        for (row, w) in weights.chunks_exact(k.max(1)).enumerate().take(m) {
            let (block, r) = (row / MR, row % MR);
            let dst = &mut data[block * k * MR..][..k * MR];
            for (p, &v) in w.iter().enumerate() {
                dst[p * MR + r] = v;
            }
        }
        PackedWeights {
            m,
            k,
            data,
            bias: bias.to_vec(),
        }
    }
}

/// A `k × n` matrix in panels of [`NR`] columns (the last panel's lanes past `n` are
/// never read back).
#[derive(Debug, Clone, Default)]
pub struct Panels {
    pub k: usize,
    pub n: usize,
    data: Vec<f32>,
}

impl Panels {
    /// Empty panels, to be sized by [`Self::reset`].
    pub fn new() -> Panels {
        Panels::default()
    }

    /// Resizes for a `k × n` matrix, keeping the allocation (values are left as they are:
    /// the writer sets every one it will read).
    pub fn reset(&mut self, k: usize, n: usize) {
        self.k = k;
        self.n = n;
        self.data.resize(n.div_ceil(NR) * k * NR, 0.0);
    }

    /// Panels of a row-major `k × n` matrix.
    pub fn from_rows(rows: &[f32], k: usize, n: usize) -> Panels {
        let mut p = Panels::new();
        p.reset(k, n);
        for (i, row) in rows.chunks_exact(n).enumerate().take(k) {
            // Row i's columns q·NR.. are in panel q, at row i.
            for (q, part) in row.chunks(NR).enumerate() {
                let at = (q * k + i) * NR;
                p.data[at..at + part.len()].copy_from_slice(part);
            }
        }
        p
    }

    /// Panel `q`: `k` rows of [`NR`] values.
    #[inline]
    pub fn panel_mut(&mut self, q: usize) -> &mut [f32] {
        &mut self.data[q * self.k * NR..][..self.k * NR]
    }
}

/// `C = W·X + b`, with ReLU if `relu`, into `out` as a row-major `m × n` matrix.
pub fn multiply(w: &PackedWeights, x: &Panels, relu: bool, out: &mut Vec<f32>) {
    assert_eq!(w.k, x.k, "the weights take as many rows as the panels hold");
    let (m, k, n) = (w.m, w.k, x.n);
    // Every value is stored below; only new length needs filling.
    out.resize(m * n, 0.0);
    let panels = n.div_ceil(NR);
    let group = (PANEL_GROUP_BYTES / (k * NR * 4).max(1)).max(1);
    let fma = crate::cpu::has_avx2_fma();
    let mut acc = [[0f32; NR]; MR];
    for g0 in (0..panels).step_by(group) {
        for (block, a) in w.data.chunks_exact(k * MR).enumerate() {
            for q in g0..(g0 + group).min(panels) {
                let b = &x.data[q * k * NR..][..k * NR];
                if fma {
                    // SAFETY: the processor has AVX2 and FMA (checked at run time).
                    unsafe { kernel_fma(a, b, &mut acc) }
                } else {
                    kernel(a, b, &mut acc);
                }
                store(&acc, &w.bias, relu, block * MR, q * NR, m, n, out);
            }
        }
    }
}

/// The block's sums, written from nothing: `acc[r][l] = Σₚ a[p·MR + r]·b[p·NR + l]`.
#[inline(always)]
fn kernel_body<const FUSED: bool>(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    let mut s = [[0f32; NR]; MR];
    for (ap, bp) in a.chunks_exact(MR).zip(b.chunks_exact(NR)) {
        for r in 0..MR {
            for l in 0..NR {
                s[r][l] = if FUSED {
                    ap[r].mul_add(bp[l], s[r][l])
                } else {
                    s[r][l] + ap[r] * bp[l]
                };
            }
        }
    }
    *acc = s;
}

fn kernel(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    kernel_body::<false>(a, b, acc)
}

/// The same sums compiled for AVX2 and FMA: the `NR` lanes are two registers and each
/// `mul_add` one instruction.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn kernel_fma(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    kernel_body::<true>(a, b, acc)
}

#[cfg(not(target_arch = "x86_64"))]
unsafe fn kernel_fma(a: &[f32], b: &[f32], acc: &mut [[f32; NR]; MR]) {
    kernel(a, b, acc)
}

/// Adds the bias to the block at rows `i0..`, columns `j0..` and writes the part inside
/// the `m × n` matrix.
#[allow(clippy::too_many_arguments)]
#[inline]
fn store(
    acc: &[[f32; NR]; MR],
    bias: &[f32],
    relu: bool,
    i0: usize,
    j0: usize,
    m: usize,
    n: usize,
    out: &mut [f32],
) {
    let cols = NR.min(n - j0);
    for (r, row) in acc.iter().enumerate().take(m.saturating_sub(i0)) {
        let b = bias[i0 + r];
        let dst = &mut out[(i0 + r) * n + j0..][..cols];
        for (d, &v) in dst.iter_mut().zip(row) {
            let v = v + b;
            *d = if relu { v.max(0.0) } else { v };
        }
    }
}

/// `W·x + b` for one column `x` (a linear layer): row-major `weights` (`m × k`), each
/// row's dot product summed in 8 lanes.
pub fn multiply_vector(weights: &[f32], bias: &[f32], x: &[f32]) -> Vec<f32> {
    assert_eq!(weights.len(), bias.len() * x.len(), "weights are m × k");
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::has_avx2_fma() {
        // SAFETY: the processor has AVX2 and FMA.
        return unsafe { multiply_vector_avx2(weights, bias, x) };
    }
    multiply_vector_body(weights, bias, x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn multiply_vector_avx2(weights: &[f32], bias: &[f32], x: &[f32]) -> Vec<f32> {
    multiply_vector_body(weights, bias, x)
}

#[inline(always)]
fn multiply_vector_body(weights: &[f32], bias: &[f32], x: &[f32]) -> Vec<f32> {
    weights
        .chunks_exact(x.len().max(1))
        .zip(bias)
        .map(|(row, &b)| {
            let mut lanes = [0f32; 8];
            let (rc, xc) = (row.chunks_exact(8), x.chunks_exact(8));
            let (rr, xr) = (rc.remainder(), xc.remainder());
            for (w8, x8) in rc.zip(xc) {
                for l in 0..8 {
                    lanes[l] += w8[l] * x8[l];
                }
            }
            let tail: f32 = rr.iter().zip(xr).map(|(w, v)| w * v).sum();
            b + lanes.iter().sum::<f32>() + tail
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(w: &[f32], b: &[f32], x: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let s: f64 = (0..k)
                    .map(|p| w[i * k + p] as f64 * x[p * n + j] as f64)
                    .sum();
                c[i * n + j] = s as f32 + b[i];
            }
        }
        c
    }

    fn values(len: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).max(1);
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn products_of_every_shape_match_the_naive_sum() {
        // Sizes below, at and past a block or panel, the network's own among them.
        for &(m, k, n) in &[
            (1, 1, 1),
            (3, 2, 3),
            (4, 9, 16),
            (5, 7, 17),
            (8, 9, 12544),
            (64, 576, 196),
            (136, 1, 7),
            (204, 128, 49),
            (7, 33, 40),
        ] {
            let (w, b, x) = (values(m * k, 1), values(m, 2), values(k * n, 3));
            let want = naive(&w, &b, &x, m, k, n);
            let mut got = Vec::new();
            multiply(
                &PackedWeights::new(&w, &b, m, k),
                &Panels::from_rows(&x, k, n),
                false,
                &mut got,
            );
            assert_eq!(got.len(), m * n);
            for (i, (g, e)) in got.iter().zip(&want).enumerate() {
                assert!(
                    (g - e).abs() <= 1e-4 * (1.0 + k as f32).sqrt(),
                    "{m}×{k}×{n} at {i}: {g} vs {e}"
                );
            }
        }
    }

    #[test]
    fn the_fused_and_plain_kernels_agree() {
        let (a, b) = (values(MR * 300, 4), values(NR * 300, 5));
        let (mut plain, mut fused) = ([[0f32; NR]; MR], [[0f32; NR]; MR]);
        kernel(&a, &b, &mut plain);
        if crate::cpu::has_avx2_fma() {
            // SAFETY: checked just above.
            unsafe { kernel_fma(&a, &b, &mut fused) };
        } else {
            kernel(&a, &b, &mut fused);
        }
        for (p, f) in plain.iter().flatten().zip(fused.iter().flatten()) {
            assert!((p - f).abs() < 1e-3, "{p} vs {f}");
        }
    }

    #[test]
    fn a_vector_product_matches_the_naive_sum() {
        for &(m, k) in &[(1, 1), (3, 7), (136, 6272), (5, 17)] {
            let (w, b, x) = (values(m * k, 6), values(m, 7), values(k, 8));
            let want = naive(&w, &b, &x, m, k, 1);
            let got = multiply_vector(&w, &b, &x);
            for (g, e) in got.iter().zip(&want) {
                assert!(
                    (g - e).abs() <= 1e-4 * (1.0 + k as f32).sqrt(),
                    "{g} vs {e}"
                );
            }
        }
    }
}
