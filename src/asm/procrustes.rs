//! Similarity alignment of shapes and generalised Procrustes analysis.
//!
//! A shape is a list of 2-D points. Aligning `x` onto `y` finds the scale-rotation
//! `[a −b; b a]` and translation minimising `Σ |T(xᵢ) − yᵢ|²`; with both centred,
//! `a = Σ xᵢ·yᵢ / Σ|xᵢ|²` and `b = Σ xᵢ×yᵢ / Σ|xᵢ|²` (Cootes et al., appendix B).

use nalgebra::DVector;

/// The similarity transform `p ↦ [a −b; b a]·p + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub a: f64,
    pub b: f64,
    pub t: [f64; 2],
}

impl Similarity {
    pub const IDENTITY: Similarity = Similarity {
        a: 1.0,
        b: 0.0,
        t: [0.0, 0.0],
    };

    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [
            self.a * p[0] - self.b * p[1] + self.t[0],
            self.b * p[0] + self.a * p[1] + self.t[1],
        ]
    }

    pub fn apply_all(&self, shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
        shape.iter().map(|&p| self.apply(p)).collect()
    }

    /// The scale factor `√(a² + b²)`.
    pub fn scale(&self) -> f64 {
        self.a.hypot(self.b)
    }

    pub fn inverse(&self) -> Similarity {
        let d = self.a * self.a + self.b * self.b;
        let (a, b) = (self.a / d, -self.b / d);
        let t = [
            -(a * self.t[0] - b * self.t[1]),
            -(b * self.t[0] + a * self.t[1]),
        ];
        Similarity { a, b, t }
    }
}

/// `shape` moved by `d` (`2n` long, `[dx₀, dy₀, dx₁, …]`), a move written in the frame
/// that `t` maps to the image: each point becomes `t(t⁻¹(p) + dᵢ)`.
pub fn move_in_frame(t: &Similarity, shape: &[[f64; 2]], d: &DVector<f64>) -> Vec<[f64; 2]> {
    let inv = t.inverse();
    shape
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = inv.apply(*p);
            t.apply([q[0] + d[2 * i], q[1] + d[2 * i + 1]])
        })
        .collect()
}

/// The move from `shape` to `truth` in the frame that `t` maps to the image,
/// `t⁻¹(truthᵢ) − t⁻¹(shapeᵢ)`: what [`move_in_frame`] must add to reach the truth.
pub fn residual_in_frame(t: &Similarity, shape: &[[f64; 2]], truth: &[[f64; 2]]) -> DVector<f64> {
    let inv = t.inverse();
    DVector::from_iterator(
        2 * shape.len(),
        shape.iter().zip(truth).flat_map(|(p, q)| {
            let (p, q) = (inv.apply(*p), inv.apply(*q));
            [q[0] - p[0], q[1] - p[1]]
        }),
    )
}

pub fn centroid(shape: &[[f64; 2]]) -> [f64; 2] {
    let n = shape.len().max(1) as f64;
    let s = shape
        .iter()
        .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
    [s[0] / n, s[1] / n]
}

/// The similarity that best maps `from` onto `to` (least squares, same point count).
pub fn align(from: &[[f64; 2]], to: &[[f64; 2]]) -> Similarity {
    align_weighted(from, to, &vec![1.0; from.len()])
}

/// Weighted [`align`]: minimises `Σ wᵢ |T(xᵢ) − yᵢ|²`.
pub fn align_weighted(from: &[[f64; 2]], to: &[[f64; 2]], w: &[f64]) -> Similarity {
    let sw: f64 = w.iter().sum::<f64>().max(1e-12);
    let wc = |s: &[[f64; 2]]| {
        let c = s.iter().zip(w).fold([0.0, 0.0], |c, (p, &wi)| {
            [c[0] + wi * p[0], c[1] + wi * p[1]]
        });
        [c[0] / sw, c[1] / sw]
    };
    let (cf, ct) = (wc(from), wc(to));
    let (mut xx, mut xy, mut cross) = (0.0, 0.0, 0.0);
    for ((p, q), &wi) in from.iter().zip(to).zip(w) {
        let (x, y) = ([p[0] - cf[0], p[1] - cf[1]], [q[0] - ct[0], q[1] - ct[1]]);
        xx += wi * (x[0] * x[0] + x[1] * x[1]);
        xy += wi * (x[0] * y[0] + x[1] * y[1]);
        cross += wi * (x[0] * y[1] - x[1] * y[0]);
    }
    if xx <= f64::EPSILON {
        return Similarity {
            a: 1.0,
            b: 0.0,
            t: [ct[0] - cf[0], ct[1] - cf[1]],
        };
    }
    let (a, b) = (xy / xx, cross / xx);
    let t = [
        ct[0] - (a * cf[0] - b * cf[1]),
        ct[1] - (b * cf[0] + a * cf[1]),
    ];
    Similarity { a, b, t }
}

/// Centres a shape on the origin and scales it to unit norm `Σ|pᵢ|² = 1`.
pub fn normalise(shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let c = centroid(shape);
    let centred: Vec<[f64; 2]> = shape.iter().map(|p| [p[0] - c[0], p[1] - c[1]]).collect();
    let norm = centred
        .iter()
        .map(|p| p[0] * p[0] + p[1] * p[1])
        .sum::<f64>()
        .sqrt();
    if norm <= f64::EPSILON {
        return centred;
    }
    centred.iter().map(|p| [p[0] / norm, p[1] / norm]).collect()
}

/// Generalised Procrustes analysis: aligns every shape onto a common mean (centred, unit
/// norm, orientation of the first shape), re-estimating the mean until it moves less
/// than `tol`. Returns the mean and the aligned shapes.
pub fn generalised_procrustes(
    shapes: &[Vec<[f64; 2]>],
    tol: f64,
    max_iter: usize,
) -> (Vec<[f64; 2]>, Vec<Vec<[f64; 2]>>) {
    let Some(first) = shapes.first() else {
        return (Vec::new(), Vec::new());
    };
    let reference = normalise(first);
    let mut mean = reference.clone();
    let mut aligned: Vec<Vec<[f64; 2]>> = shapes.iter().map(|s| normalise(s)).collect();
    for _ in 0..max_iter {
        for (a, s) in aligned.iter_mut().zip(shapes) {
            *a = align(s, &mean).apply_all(s);
        }
        let n = aligned.len() as f64;
        let mut new_mean = vec![[0.0, 0.0]; mean.len()];
        for a in &aligned {
            for (m, p) in new_mean.iter_mut().zip(a) {
                m[0] += p[0] / n;
                m[1] += p[1] / n;
            }
        }
        // Fix the mean's gauge: centred, unit norm, oriented like the first shape.
        let new_mean = normalise(&new_mean);
        let new_mean = {
            let t = align(&new_mean, &reference);
            let r = Similarity {
                a: t.a / t.scale(),
                b: t.b / t.scale(),
                t: [0.0, 0.0],
            };
            r.apply_all(&new_mean)
        };
        let moved: f64 = new_mean
            .iter()
            .zip(&mean)
            .map(|(p, q)| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2))
            .sum::<f64>()
            .sqrt();
        mean = new_mean;
        if moved < tol {
            break;
        }
    }
    for (a, s) in aligned.iter_mut().zip(shapes) {
        *a = align(s, &mean).apply_all(s);
    }
    (mean, aligned)
}
