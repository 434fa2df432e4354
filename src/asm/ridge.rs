//! Multi-output ridge regression, solved in whichever of the primal or dual form is
//! smaller.
//!
//! With centred features `X` (`n × f`) and targets `Y` (`n × k`) the weights minimise
//! `|XW − Y|² + λ|W|²`: `W = (XᵀX + λI)⁻¹XᵀY` (primal, an `f × f` system) or, equally,
//! `W = Xᵀ(XXᵀ + λI)⁻¹Y` (dual, `n × n`). `λ` is `alpha` times the mean diagonal of
//! `XᵀX`, so that `alpha` does not depend on the feature scale.

use nalgebra::DMatrix;

/// Fitted weights: `ŷ = (x − x̄)ᵀ W + ȳ`.
#[derive(Debug, Clone, PartialEq)]
pub struct Ridge {
    pub x_mean: Vec<f32>,
    pub y_mean: Vec<f32>,
    /// `f × k`, row-major (one row per feature).
    pub weights: Vec<f32>,
    pub outputs: usize,
}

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
            let mut a = (xc.transpose() * &xc).map(|v| v as f64);
            for i in 0..features {
                a[(i, i)] += lambda;
            }
            let xty = xc.map(|v| v as f64).transpose() * &yc;
            a.cholesky()
                .expect("XᵀX + λI is positive definite")
                .solve(&xty)
        } else {
            let mut a = (&xc * xc.transpose()).map(|v| v as f64);
            for i in 0..n {
                a[(i, i)] += lambda;
            }
            let alpha_m = a
                .cholesky()
                .expect("XXᵀ + λI is positive definite")
                .solve(&yc);
            xc.map(|v| v as f64).transpose() * alpha_m
        };
        let mut weights = vec![0f32; features * outputs];
        for r in 0..features {
            for c in 0..outputs {
                weights[r * outputs + c] = w[(r, c)] as f32;
            }
        }
        Ridge {
            x_mean,
            y_mean,
            weights,
            outputs,
        }
    }

    pub fn features(&self) -> usize {
        self.x_mean.len()
    }

    /// `ŷ` for one feature row.
    pub fn predict(&self, x: &[f32], out: &mut [f32]) {
        out.copy_from_slice(&self.y_mean);
        for (r, (&xi, &m)) in x.iter().zip(&self.x_mean).enumerate() {
            let d = xi - m;
            let row = &self.weights[r * self.outputs..(r + 1) * self.outputs];
            for (o, &w) in out.iter_mut().zip(row) {
                *o += d * w;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(primal.weights.iter().all(|w| w.is_finite()));
        assert!(dual.weights.iter().all(|w| w.is_finite()));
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
        for r in 0..40 {
            for c in 0..2 {
                assert!((w[(r, c)] as f32 - dual.weights[r * 2 + c]).abs() < 1e-4);
            }
        }
    }
}
