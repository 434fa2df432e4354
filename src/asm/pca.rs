//! The point distribution model: `x ≈ x̄ + P·b`, with `P` the leading eigenvectors of the
//! aligned training shapes' covariance and `b` the shape parameters, `|bᵢ| ≤ k·√λᵢ` for
//! plausible shapes.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A PCA shape model over `n` points (vectors `[x₀, y₀, x₁, y₁, …]`).
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeModel {
    pub mean: DVector<f64>,
    /// Columns are the modes, by decreasing variance.
    pub modes: DMatrix<f64>,
    /// Variance `λᵢ` of each kept mode.
    pub variances: Vec<f64>,
}

pub fn to_vector(shape: &[[f64; 2]]) -> DVector<f64> {
    DVector::from_iterator(shape.len() * 2, shape.iter().flat_map(|p| [p[0], p[1]]))
}

pub fn to_points(v: &DVector<f64>) -> Vec<[f64; 2]> {
    v.as_slice().chunks_exact(2).map(|c| [c[0], c[1]]).collect()
}

impl ShapeModel {
    /// Fits the model to aligned shapes, keeping the fewest modes that explain `share`
    /// (0..=1) of the total variance, and at most `max_modes`.
    pub fn fit(aligned: &[Vec<[f64; 2]>], share: f64, max_modes: usize) -> ShapeModel {
        let n = aligned.first().map_or(0, |s| s.len() * 2);
        let m = aligned.len().max(1) as f64;
        let mut mean = DVector::zeros(n);
        for s in aligned {
            mean += to_vector(s);
        }
        mean /= m;
        let mut cov = DMatrix::zeros(n, n);
        for s in aligned {
            let d = to_vector(s) - &mean;
            cov.ger(1.0 / m, &d, &d, 1.0);
        }
        let eig = SymmetricEigen::new(cov);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let total: f64 = eig.eigenvalues.iter().map(|v| v.max(0.0)).sum();
        let mut kept = Vec::new();
        let mut acc = 0.0;
        for &i in &order {
            if kept.len() >= max_modes || (total > 0.0 && acc >= share * total) {
                break;
            }
            let v = eig.eigenvalues[i].max(0.0);
            if v <= 0.0 {
                break;
            }
            acc += v;
            kept.push(i);
        }
        let modes = DMatrix::from_fn(n, kept.len(), |r, c| eig.eigenvectors[(r, kept[c])]);
        let variances = kept.iter().map(|&i| eig.eigenvalues[i]).collect();
        ShapeModel {
            mean,
            modes,
            variances,
        }
    }

    pub fn n_modes(&self) -> usize {
        self.variances.len()
    }

    /// The parameters `b = Pᵀ(x − x̄)` of a shape in the model's frame.
    pub fn project(&self, x: &DVector<f64>) -> DVector<f64> {
        self.modes.transpose() * (x - &self.mean)
    }

    /// `x̄ + P·b`.
    pub fn reconstruct(&self, b: &DVector<f64>) -> DVector<f64> {
        &self.mean + &self.modes * b
    }

    /// Limits each parameter to `±k·√λᵢ`.
    pub fn clamp(&self, b: &mut DVector<f64>, k: f64) {
        for (bi, v) in b.iter_mut().zip(&self.variances) {
            let lim = k * v.sqrt();
            *bi = bi.clamp(-lim, lim);
        }
    }
}
