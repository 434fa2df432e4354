//! Multi-output ridge regression, solved in whichever of the primal or dual form is
//! smaller.
//!
//! With centred features `X` (`n × f`) and targets `Y` (`n × k`) the weights minimise
//! `|XW − Y|² + λ|W|²`: `W = (XᵀX + λI)⁻¹XᵀY` (primal, an `f × f` system) or, equally,
//! `W = Xᵀ(XXᵀ + λI)⁻¹Y` (dual, `n × n`). `λ` is `alpha` times the mean diagonal of
//! `XᵀX`, so that `alpha` does not depend on the feature scale.
//!
//! The systems are symmetric positive definite and thousands of unknowns wide (68
//! descriptors of 128 values), so they are solved by a blocked Cholesky factorisation
//! whose work is in matrix products (see [`solve_spd`]). The products are split by
//! columns between rayon's threads, each block one single-threaded product: the matrix
//! kernel's own threads are off, because the network's small products at run time are
//! slower on two threads than on one.
//!
//! At run time a prediction reads every weight once, 1.25 MB a stage of the landmark
//! model (8704 features × 36 outputs), more than a core's cache holds, so it waits on memory. The weights are kept as
//! half-precision numbers `h` times a scale per output (`w = s_c · h`, `s_c` the
//! output's largest |w| over 2¹⁴), which halves what a prediction reads: `ŷ_c = ȳ_c +
//! s_c · Σ_r (x_r − x̄_r) · h_rc`, summed in the order of `r`, with the same operations on
//! processors with and without AVX2 so both give the same numbers.

use half::f16;
use nalgebra::{DMatrix, DMatrixView, DMatrixViewMut};
use rayon::prelude::*;

/// Fitted weights: `ŷ = (x − x̄)ᵀ W + ȳ`, each weight `W_rc = scale[c] · h_rc` for a
/// half `h_rc`.
#[derive(Debug, Clone)]
pub struct Ridge {
    x_mean: Vec<f32>,
    y_mean: Vec<f32>,
    outputs: usize,
    /// Per output, the factor of its halves.
    scale: Vec<f32>,
    /// The weights over their output's scale, as half-precision bits, each row padded
    /// with zeros to [`Self::stride`] outputs (a multiple of 8: whole AVX registers).
    halves: Vec<u16>,
    stride: usize,
    /// The halves as `f32`, for processors without AVX2 (made on first asking).
    unpacked: std::sync::OnceLock<Vec<f32>>,
}

/// A scaled weight's largest magnitude: far from the halves' largest (65 504), and with
/// every weight above 2⁻¹⁰ of it a normal half.
const HALF_TOP: f32 = 16384.0;

impl Ridge {
    /// Fits `rows` feature rows (each `f` long, row-major in `x`) to `y` (`k` per row).
    pub fn fit(x: &[f32], y: &[f32], features: usize, outputs: usize, alpha: f64) -> Ridge {
        let n = y.len() / outputs.max(1);
        assert_eq!(
            x.len(),
            n * features,
            "feature rows do not match target rows"
        );
        let mean = |v: &[f32], dim: usize| -> Vec<f32> {
            let mut m = vec![0f64; dim];
            for row in v.chunks_exact(dim) {
                for (a, &b) in m.iter_mut().zip(row) {
                    *a += b as f64;
                }
            }
            m.iter().map(|&s| (s / n.max(1) as f64) as f32).collect()
        };
        let (x_mean, y_mean) = (mean(x, features), mean(y, outputs));
        let xc = DMatrix::<f32>::from_fn(n, features, |r, c| x[r * features + c] - x_mean[c]);
        let yc =
            DMatrix::<f64>::from_fn(n, outputs, |r, c| (y[r * outputs + c] - y_mean[c]) as f64);
        let trace: f64 = xc.iter().map(|&v| (v as f64) * (v as f64)).sum();
        let lambda = (alpha * trace / features.max(1) as f64).max(1e-9);
        let w: DMatrix<f64> = if n >= features {
            let mut a = tr_mul_par(&xc, &xc).map(|v| v as f64);
            for i in 0..features {
                a[(i, i)] += lambda;
            }
            let xty = xc.map(|v| v as f64).transpose() * &yc;
            solve_spd(a, xty).expect("XᵀX + λI is positive definite")
        } else {
            let xt = xc.transpose();
            let mut a = tr_mul_par(&xt, &xt).map(|v| v as f64);
            for i in 0..n {
                a[(i, i)] += lambda;
            }
            let alpha_m = solve_spd(a, yc).expect("XXᵀ + λI is positive definite");
            xc.map(|v| v as f64).transpose() * alpha_m
        };
        let mut weights = vec![0f32; features * outputs];
        for r in 0..features {
            for c in 0..outputs {
                weights[r * outputs + c] = w[(r, c)] as f32;
            }
        }
        Ridge::new(x_mean, y_mean, weights, outputs)
    }

    /// The regression `ŷ = (x − x̄)ᵀ W + ȳ` with `weights` (`f × k` row-major, `f` the
    /// length of `x_mean`, `k = outputs` the length of `y_mean`), each weight rounded to
    /// its output's scale times a half (see the module's documentation): rounding them
    /// again changes nothing.
    ///
    /// ```
    /// use facemirror::asm::Ridge;
    /// // ŷ = 2 + 0.5·(x₀ − 1) − 2·x₁, one output: its scale 2 / 2¹⁴, both weights halves
    /// // times it exactly.
    /// let r = Ridge::new(vec![1.0, 0.0], vec![2.0], vec![0.5, -2.0], 1);
    /// let mut y = [0f32];
    /// r.predict(&[3.0, 1.0], &mut y);
    /// assert_eq!(y[0], 2.0 + 0.5 * 2.0 - 2.0);
    /// // 0.3 is not: it becomes the nearest half times the scale, 2458 · 2⁻¹³.
    /// let r = Ridge::new(vec![0.0, 0.0], vec![0.0], vec![0.3, -2.0], 1);
    /// assert_eq!(r.weights()[0], 2458.0 / 8192.0);
    /// ```
    pub fn new(x_mean: Vec<f32>, y_mean: Vec<f32>, weights: Vec<f32>, outputs: usize) -> Ridge {
        let features = x_mean.len();
        assert!(
            y_mean.len() == outputs && weights.len() == features * outputs,
            "{features} features and {outputs} outputs take {} weights, not {}",
            features * outputs,
            weights.len()
        );
        let scale: Vec<f32> = (0..outputs)
            .map(|c| {
                let top = (0..features).fold(0f32, |m, r| m.max(weights[r * outputs + c].abs()));
                if top > 0.0 && top.is_finite() {
                    top / HALF_TOP
                } else {
                    1.0
                }
            })
            .collect();
        let stride = outputs.div_ceil(8) * 8;
        let mut halves = vec![0u16; features * stride];
        for r in 0..features {
            for c in 0..outputs {
                halves[r * stride + c] =
                    f16::from_f32(weights[r * outputs + c] / scale[c]).to_bits();
            }
        }
        Ridge {
            x_mean,
            y_mean,
            outputs,
            scale,
            halves,
            stride,
            unpacked: Default::default(),
        }
    }

    pub fn features(&self) -> usize {
        self.x_mean.len()
    }

    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// `x̄`, one per feature.
    pub fn x_mean(&self) -> &[f32] {
        &self.x_mean
    }

    /// `ȳ`, one per output.
    pub fn y_mean(&self) -> &[f32] {
        &self.y_mean
    }

    /// `W` as rounded, `f × k` row-major (made from the halves and their scales).
    pub fn weights(&self) -> Vec<f32> {
        let (features, k) = (self.features(), self.outputs);
        let mut w = Vec::with_capacity(features * k);
        for row in self.halves.chunks_exact(self.stride).take(features) {
            w.extend(
                row[..k]
                    .iter()
                    .zip(&self.scale)
                    .map(|(&h, &s)| s * f16::from_bits(h).to_f32()),
            );
        }
        w
    }

    /// `ŷ` for one feature row.
    pub fn predict(&self, x: &[f32], out: &mut [f32]) {
        self.predict_with(x, out, crate::cpu::has_avx2_f16c())
    }

    /// [`Self::predict`] with AVX2 (`simd`, where the processor has it and F16C) or
    /// without: the same numbers either way.
    fn predict_with(&self, x: &[f32], out: &mut [f32], simd: bool) {
        assert!(
            x.len() == self.features() && out.len() == self.outputs,
            "a prediction takes {} features to {} outputs",
            self.features(),
            self.outputs
        );
        let d: Vec<f32> = x.iter().zip(&self.x_mean).map(|(&v, &m)| v - m).collect();
        let mut acc = vec![0f32; self.stride];
        #[cfg(target_arch = "x86_64")]
        if simd && crate::cpu::has_avx2_f16c() {
            for at in (0..self.stride).step_by(8 * MAX_REGISTERS) {
                let registers = ((self.stride - at) / 8).min(MAX_REGISTERS);
                // SAFETY: the processor has AVX2 and F16C; every row holds `stride`
                // halves and `at + 8·registers ≤ stride`.
                unsafe { sum_rows_avx2(&self.halves, self.stride, at, registers, &d, &mut acc) };
            }
            return self.finish(&acc, out);
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = simd;
        let w = self.unpacked.get_or_init(|| {
            self.halves
                .iter()
                .map(|&h| f16::from_bits(h).to_f32())
                .collect()
        });
        for (r, &dr) in d.iter().enumerate() {
            for (a, &h) in acc.iter_mut().zip(&w[r * self.stride..][..self.stride]) {
                *a += dr * h;
            }
        }
        self.finish(&acc, out)
    }

    fn finish(&self, acc: &[f32], out: &mut [f32]) {
        for (c, o) in out.iter_mut().enumerate() {
            *o = self.y_mean[c] + self.scale[c] * acc[c];
        }
    }
}

/// Two regressions are equal when they predict alike: the same means, scales and halves
/// (the cache of unpacked halves, made on first use, does not count).
impl PartialEq for Ridge {
    fn eq(&self, other: &Ridge) -> bool {
        self.x_mean == other.x_mean
            && self.y_mean == other.y_mean
            && self.outputs == other.outputs
            && self.scale == other.scale
            && self.stride == other.stride
            && self.halves == other.halves
    }
}

/// Outputs summed at once by [`sum_rows_avx2`]: 8 AVX registers of 8.
const MAX_REGISTERS: usize = 8;

/// `acc[at..at + 8·registers] += Σ_r d_r · h_r`, `h_r` the halves of row `r` there, each
/// product rounded before its sum (no fused multiply-add: the same numbers as without AVX2).
///
/// # Safety
/// The processor must have AVX2 and F16C, every row `stride` halves long, and
/// `at + 8·registers ≤ stride ≤ acc.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,f16c")]
unsafe fn sum_rows_avx2(
    halves: &[u16],
    stride: usize,
    at: usize,
    registers: usize,
    d: &[f32],
    acc: &mut [f32],
) {
    match registers {
        1 => sum_rows::<1>(halves, stride, at, d, acc),
        2 => sum_rows::<2>(halves, stride, at, d, acc),
        3 => sum_rows::<3>(halves, stride, at, d, acc),
        4 => sum_rows::<4>(halves, stride, at, d, acc),
        5 => sum_rows::<5>(halves, stride, at, d, acc),
        6 => sum_rows::<6>(halves, stride, at, d, acc),
        7 => sum_rows::<7>(halves, stride, at, d, acc),
        _ => sum_rows::<8>(halves, stride, at, d, acc),
    }
}

/// [`sum_rows_avx2`] with its registers' count known, so that they stay registers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,f16c")]
unsafe fn sum_rows<const G: usize>(
    halves: &[u16],
    stride: usize,
    at: usize,
    d: &[f32],
    acc: &mut [f32],
) {
    use std::arch::x86_64::*;
    assert!(at + 8 * G <= stride && stride <= acc.len() && halves.len() >= d.len() * stride);
    let mut sums = [_mm256_setzero_ps(); G];
    for (r, &dr) in d.iter().enumerate() {
        let dv = _mm256_set1_ps(dr);
        let row = halves.as_ptr().add(r * stride + at);
        for (g, sum) in sums.iter_mut().enumerate() {
            let h = _mm_loadu_si128(row.add(8 * g) as *const __m128i);
            *sum = _mm256_add_ps(*sum, _mm256_mul_ps(dv, _mm256_cvtph_ps(h)));
        }
    }
    for (g, sum) in sums.iter().enumerate() {
        let lane = acc.as_mut_ptr().add(at + 8 * g);
        _mm256_storeu_ps(lane, _mm256_add_ps(_mm256_loadu_ps(lane), *sum));
    }
}

/// Columns per block of [`solve_spd`]'s factorisation.
const BLOCK: usize = 96;

/// Solves `A·X = B` for symmetric positive definite `A` (its lower triangle is read), or
/// `None` when `A` is not positive definite.
///
/// Right-looking blocked Cholesky `A = L·Lᵀ`: for each block of columns, factor the
/// diagonal block `A₁₁ = L₁₁L₁₁ᵀ` directly, solve `L₂₁ = A₂₁L₁₁⁻ᵀ`, and update the rest
/// `A₂₂ ← A₂₂ − L₂₁L₂₁ᵀ`. The update is a matrix product, `2n³/3` of the `n³/3` + `n³/3`
/// flops, which runs at the speed of the matrix-product kernel instead of a loop over
/// columns; then `L·Y = B` and `Lᵀ·X = Y` by substitution.
pub fn solve_spd(mut a: DMatrix<f64>, mut b: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    assert!(
        a.is_square() && b.nrows() == n,
        "A is n × n and B has n rows"
    );
    let mut k = 0;
    while k < n {
        let w = BLOCK.min(n - k);
        factor_in_place(a.view_mut((k, k), (w, w)))?;
        let rest = n - k - w;
        if rest > 0 {
            // The triangular solves read only the lower triangle, so `L` is used where it
            // lies, above it the untouched `A`.
            let l11 = a.view((k, k), (w, w));
            // L₂₁ᵀ = L₁₁⁻¹ A₂₁ᵀ.
            let mut l21t = a.view((k + w, k), (rest, w)).transpose();
            if !l11.solve_lower_triangular_mut(&mut l21t) {
                return None;
            }
            let l21 = l21t.transpose();
            a.view_mut((k + w, k), (rest, w)).copy_from(&l21);
            update_par(a.view_mut((k + w, k + w), (rest, rest)), &l21, &l21t);
        }
        k += w;
    }
    if !a.solve_lower_triangular_mut(&mut b) || !a.tr_solve_lower_triangular_mut(&mut b) {
        return None;
    }
    Some(b)
}

/// How many column blocks to split `n` columns into: one per rayon thread, one for a
/// narrow matrix (where threads cost more than they give).
fn block_count(n: usize) -> usize {
    rayon::current_num_threads().clamp(1, (n / 64).max(1))
}

/// `AᵀB`, its column blocks computed in parallel. Each element is one product's, in the
/// same order whatever the thread count, so training stays deterministic.
fn tr_mul_par(a: &DMatrix<f32>, b: &DMatrix<f32>) -> DMatrix<f32> {
    // `Aᵀ` itself, not `tr_mul`: nalgebra's `tr_mul` is a dot product per element,
    // while a product of two matrices runs on matrixmultiply's blocked kernel.
    let at = a.transpose();
    let (n, parts) = (b.ncols(), block_count(b.ncols()));
    let blocks: Vec<DMatrix<f32>> = (0..parts)
        .into_par_iter()
        .map(|i| {
            let (lo, hi) = (i * n / parts, (i + 1) * n / parts);
            &at * b.columns(lo, hi - lo)
        })
        .collect();
    let mut out = DMatrix::zeros(a.ncols(), b.ncols());
    let mut at = 0;
    for m in blocks {
        out.columns_mut(at, m.ncols()).copy_from(&m);
        at += m.ncols();
    }
    out
}

/// `C ← C − L·Lᵀ` (`lt` = `Lᵀ`), the factorisation's trailing update, by column blocks
/// of `C` in parallel.
fn update_par(c: DMatrixViewMut<'_, f64>, l: &DMatrix<f64>, lt: &DMatrix<f64>) {
    update_parts(c, l, lt.columns(0, lt.ncols()), block_count(lt.ncols()));
}

/// [`update_par`] on `parts` blocks of columns, halving until each thread has one.
fn update_parts(
    mut c: DMatrixViewMut<'_, f64>,
    l: &DMatrix<f64>,
    lt: DMatrixView<'_, f64>,
    parts: usize,
) {
    if parts <= 1 {
        c.gemm(-1.0, l, &lt, 1.0);
        return;
    }
    let h = c.ncols() * (parts / 2) / parts;
    let (left, right) = c.columns_range_pair_mut(..h, h..);
    let (lt_left, lt_right) = (lt.columns(0, h), lt.columns(h, lt.ncols() - h));
    rayon::join(
        || update_parts(left, l, lt_left, parts / 2),
        || update_parts(right, l, lt_right, parts - parts / 2),
    );
}

/// Unblocked Cholesky of a small block, `L` written over its lower triangle.
fn factor_in_place(mut a: DMatrixViewMut<'_, f64>) -> Option<()> {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for p in 0..j {
            d -= a[(j, p)] * a[(j, p)];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut v = a[(i, j)];
            for p in 0..j {
                v -= a[(i, p)] * a[(j, p)];
            }
            a[(i, j)] = v / d;
        }
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_blocked_solve_matches_an_unblocked_cholesky() {
        // Sizes below, at and across block edges.
        for n in [1, 5, BLOCK, BLOCK + 1, 2 * BLOCK + 37] {
            let mut s = 99u64 + n as u64;
            let mut rnd = move || {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
            };
            let m = DMatrix::<f64>::from_fn(n, n + 3, |_, _| rnd());
            let a = &m * m.transpose() + DMatrix::identity(n, n) * 0.01;
            let b = DMatrix::<f64>::from_fn(n, 3, |_, _| rnd());
            let want = a.clone().cholesky().unwrap().solve(&b);
            let got = solve_spd(a.clone(), b.clone()).unwrap();
            let err = (&got - &want).abs().max() / want.abs().max();
            assert!(err < 1e-9, "n = {n}: relative difference {err}");
            assert!(((&a * &got) - &b).abs().max() < 1e-8, "n = {n}: A·X ≠ B");
        }
    }

    #[test]
    fn a_matrix_that_is_not_positive_definite_is_refused() {
        let mut a = DMatrix::<f64>::identity(2 * BLOCK, 2 * BLOCK);
        a[(BLOCK + 3, BLOCK + 3)] = -1.0;
        assert!(solve_spd(a, DMatrix::zeros(2 * BLOCK, 1)).is_none());
        assert!(solve_spd(DMatrix::from_element(1, 1, f64::NAN), DMatrix::zeros(1, 1)).is_none());
    }

    fn data(n: usize, f: usize) -> (Vec<f32>, Vec<f32>) {
        // y₀ = 2x₀ − x₂ + 3, y₁ = x₁ + 0.5x₃.
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) - 0.5
        };
        let x: Vec<f32> = (0..n * f).map(|_| rnd()).collect();
        let y = x
            .chunks_exact(f)
            .flat_map(|r| [2.0 * r[0] - r[2] + 3.0, r[1] + 0.5 * r[3]])
            .collect();
        (x, y)
    }

    /// Weights rounded to halves: within a half's precision of what was fitted, the
    /// rounding done twice is done once, and the prediction is the same with and without
    /// AVX2, bit for bit, and within rounding of the sum in `f64`.
    #[test]
    fn half_weights_predict_alike_everywhere_and_near_the_fitted_map() {
        let mut seed = 7u64;
        let mut rnd = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f32 / (1u64 << 31) as f32) - 0.5
        };
        // 71 outputs: two passes of the AVX registers, the second part-filled.
        let (f, k) = (300, 71);
        let exact: Vec<f32> = (0..f * k)
            .map(|i| rnd() * 10f32.powi((i % 5) as i32 - 3))
            .collect();
        let x_mean: Vec<f32> = (0..f).map(|_| rnd()).collect();
        let y_mean: Vec<f32> = (0..k).map(|_| rnd()).collect();
        let r = Ridge::new(x_mean.clone(), y_mean.clone(), exact.clone(), k);
        let rounded = r.weights();
        for c in 0..k {
            let top = (0..f).fold(0f32, |m, i| m.max(exact[i * k + c].abs()));
            for i in 0..f {
                let (w, e) = (rounded[i * k + c], exact[i * k + c]);
                assert!((w - e).abs() <= top / 1024.0, "{w} for {e}");
            }
        }
        assert_eq!(Ridge::new(x_mean, y_mean, rounded.clone(), k), r);
        let x: Vec<f32> = (0..f).map(|_| rnd()).collect();
        let (mut a, mut b) = (vec![0f32; k], vec![0f32; k]);
        r.predict_with(&x, &mut a, true);
        r.predict_with(&x, &mut b, false);
        assert_eq!(a, b);
        for (c, &got) in a.iter().enumerate() {
            let want: f64 = r.y_mean()[c] as f64
                + (0..f)
                    .map(|i| (x[i] - r.x_mean()[i]) as f64 * rounded[i * k + c] as f64)
                    .sum::<f64>();
            assert!((got as f64 - want).abs() < 1e-4, "{got} {want}");
        }
    }

    #[test]
    fn recovers_a_linear_map_in_the_primal_form() {
        let (x, y) = data(200, 6);
        let r = Ridge::fit(&x, &y, 6, 2, 1e-6);
        let mut out = [0f32; 2];
        r.predict(&[0.1, 0.2, 0.3, 0.4, 0.0, 0.0], &mut out);
        assert!((out[0] - (0.2 - 0.3 + 3.0)).abs() < 1e-3, "{out:?}");
        assert!((out[1] - (0.2 + 0.2)).abs() < 1e-3, "{out:?}");
    }

    #[test]
    fn primal_and_dual_forms_agree() {
        let (x, y) = data(30, 6);
        let primal = Ridge::fit(&x, &y, 6, 2, 0.1);
        // The same problem with more features than rows goes through the dual form.
        let (xw, yw) = data(30, 40);
        let dual = Ridge::fit(&xw, &yw, 40, 2, 0.1);
        assert!(primal.weights().iter().all(|w| w.is_finite()));
        assert!(dual.weights().iter().all(|w| w.is_finite()));
        // Compare against the primal solution of the wide problem computed directly.
        let n = 30;
        let xm = DMatrix::<f64>::from_fn(n, 40, |r, c| (xw[r * 40 + c] - dual.x_mean[c]) as f64);
        let ym = DMatrix::<f64>::from_fn(n, 2, |r, c| (yw[r * 2 + c] - dual.y_mean[c]) as f64);
        let trace: f64 = xm.iter().map(|v| v * v).sum();
        let mut a = xm.transpose() * &xm;
        for i in 0..40 {
            a[(i, i)] += 0.1 * trace / 40.0;
        }
        let w = a.cholesky().unwrap().solve(&(xm.transpose() * ym));
        for c in 0..2 {
            // Within the rounding to halves of the output's scale.
            let top = (0..40).fold(0f64, |m, r| m.max(w[(r, c)].abs())) as f32;
            for r in 0..40 {
                let d = (w[(r, c)] as f32 - dual.weights()[r * 2 + c]).abs();
                assert!(d < 1e-4 + top / 2048.0, "{d}");
            }
        }
    }
}
