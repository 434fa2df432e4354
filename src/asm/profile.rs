//! Gray-level profiles along the contour normal, and their Mahalanobis models.
//!
//! At a landmark `p` with unit normal `n` the profile samples the image at
//! `p + t·n`, `t = −k−1 … k+1` pixels (bilinear), takes central differences
//! `dₜ = g(t+1) − g(t−1)` for `t = −k … k`, and normalises them by `Σ|dₜ|`, which makes
//! it independent of contrast. A landmark's model is the training profiles' mean `d̄`
//! and regularised covariance `S`; a candidate is scored by `(d − d̄)ᵀ S⁻¹ (d − d̄)`.

use nalgebra::{DMatrix, DVector};

/// A grayscale image as `f32`, for sub-pixel sampling.
#[derive(Debug, Clone)]
pub struct FloatImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl FloatImage {
    pub fn from_gray(img: &image::GrayImage) -> Self {
        FloatImage {
            width: img.width() as usize,
            height: img.height() as usize,
            data: img.as_raw().iter().map(|&v| v as f32).collect(),
        }
    }

    /// Bilinear sample at `(x, y)` (pixel centres at integers), clamped to the border.
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let xf = x.clamp(0.0, (self.width - 1) as f64);
        let yf = y.clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (xf.floor() as usize, yf.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (fx, fy) = ((xf - x0 as f64) as f32, (yf - y0 as f64) as f32);
        let at = |x: usize, y: usize| self.data[y * self.width + x];
        let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
        let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
        top + (bottom - top) * fy
    }
}

/// Number of values of a profile with half-length `k` and half-width `j`.
pub fn profile_len(k: usize, j: usize) -> usize {
    (2 * k + 1) * (2 * j + 1)
}

/// The normalised derivative profile centred at `p`: `2k + 1` samples along the normal
/// `n`, on `2j + 1` parallel lines one pixel apart along the tangent (`j = 0`: the
/// classic 1-D profile; `j > 0`: a 2-D profile).
pub fn profile(img: &FloatImage, p: [f64; 2], n: [f64; 2], k: usize, j: usize, out: &mut [f32]) {
    let (k, j) = (k as isize, j as isize);
    let tangent = [-n[1], n[0]];
    let mut total = 0.0f32;
    let mut i = 0;
    for s in -j..=j {
        let base = [p[0] + s as f64 * tangent[0], p[1] + s as f64 * tangent[1]];
        let g = |t: isize| img.sample(base[0] + t as f64 * n[0], base[1] + t as f64 * n[1]);
        for t in -k..=k {
            let d = g(t + 1) - g(t - 1);
            out[i] = d;
            total += d.abs();
            i += 1;
        }
    }
    let inv = 1.0 / (total + 1e-3);
    for v in out.iter_mut() {
        *v *= inv;
    }
}

/// Mean and inverse covariance of one landmark's profiles at one level.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileModel {
    pub mean: Vec<f32>,
    /// Row-major `len × len`.
    pub inv_cov: Vec<f32>,
}

impl ProfileModel {
    /// Fits a model to training profiles (rows). The covariance is regularised by adding
    /// `ridge` times its mean diagonal, so that it inverts with few samples.
    pub fn fit(samples: &[Vec<f32>], ridge: f64) -> ProfileModel {
        let len = samples.first().map_or(0, |s| s.len());
        let m = samples.len().max(1) as f64;
        let mut mean = DVector::<f64>::zeros(len);
        for s in samples {
            for (a, &v) in mean.iter_mut().zip(s) {
                *a += v as f64 / m;
            }
        }
        let mut cov = DMatrix::<f64>::zeros(len, len);
        for s in samples {
            let d = DVector::from_iterator(len, s.iter().map(|&v| v as f64)) - &mean;
            cov.ger(1.0 / m, &d, &d, 1.0);
        }
        let diag = (0..len).map(|i| cov[(i, i)]).sum::<f64>() / len.max(1) as f64;
        for i in 0..len {
            cov[(i, i)] += ridge * diag + 1e-9;
        }
        let inv = cov
            .try_inverse()
            .unwrap_or_else(|| DMatrix::identity(len, len));
        ProfileModel {
            mean: mean.iter().map(|&v| v as f32).collect(),
            inv_cov: inv.iter().map(|&v| v as f32).collect(),
        }
    }

    /// Mahalanobis distance of a profile to the model.
    #[inline]
    pub fn distance(&self, p: &[f32]) -> f32 {
        let n = self.mean.len();
        let mut d = [0f32; 256];
        for i in 0..n.min(256) {
            d[i] = p[i] - self.mean[i];
        }
        let mut s = 0.0;
        for i in 0..n {
            let row = &self.inv_cov[i * n..(i + 1) * n];
            let mut r = 0.0;
            for j in 0..n {
                r += row[j] * d[j];
            }
            s += d[i] * r;
        }
        s
    }
}
