//! Where the hair is: one smooth border between hair and skin around the whole head,
//! shared by the painted face texture and the shader that colours the skull shell.
//!
//! The border is a height over the angle `φ` around the vertical axis through the skull
//! centre (`φ = 0` straight ahead, `±π` behind), given at a few knots and joined by a
//! monotone cubic Hermite curve (Fritsch–Carlson slopes), so it is smooth (C¹) and never
//! overshoots a knot:
//!
//! ```text
//! s = (|φ| − φᵢ) / (φᵢ₊₁ − φᵢ),  Δ = φᵢ₊₁ − φᵢ                for φᵢ ≤ |φ| ≤ φᵢ₊₁
//! h(φ) = h₀₀(s) yᵢ + h₁₀(s) Δ mᵢ + h₀₁(s) yᵢ₊₁ + h₁₁(s) Δ mᵢ₊₁
//! h(φ) = y₃                                                beyond the last knot
//! hair(p) = smoothstep(−w, w, p.y − h(φ(p)))
//! ```
//!
//! with the Hermite basis `h₀₀ = 2s³ − 3s² + 1`, `h₁₀ = s³ − 2s² + s`, `h₀₁ = −2s³ + 3s²`,
//! `h₁₁ = s³ − s²`, slope 0 at both ends (the border is symmetric ahead and level behind)
//! and at a knot where the border turns, the harmonic mean of the two secants elsewhere.
//!
//! Because the shader evaluates `hair(p)` per pixel at the neutral surface point (not per
//! vertex), the border stays a clean curve at every angle and every smoothing level.
//!
//! ```
//! use facemirror::candide::Hairline;
//! use glam::Vec3;
//! let h = Hairline::default();
//! // Hair on the crown, skin on the cheek, hair over the back of the head.
//! assert!(h.coverage(Vec3::new(0.0, 1.1, -0.5)) > 0.99);
//! assert!(h.coverage(Vec3::new(0.4, 0.0, 0.1)) < 0.01);
//! assert!(h.coverage(Vec3::new(0.0, 0.2, -1.4)) > 0.99);
//! ```

use glam::Vec3;

use super::head::SKULL_CENTRE;
use super::CandideModel;

/// The hair/skin border of a head (model units and radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hairline {
    /// The point the angle is measured around (only its x and z matter).
    pub centre: Vec3,
    /// Knot angles `|φ|`, increasing from 0; past the last the height stays.
    pub angles: [f32; 4],
    /// The border's height at each knot: forehead, temple, above the ear, behind it.
    pub heights: [f32; 4],
    /// Half the width of the soft edge.
    pub softness: f32,
}

/// Knots that do not depend on the face: above the ear, and behind it, from where the
/// border runs level round the nape.
const SIDE_ANGLE: f32 = 1.62;
const SIDE_HEIGHT: f32 = 0.4;
const NAPE_ANGLE: f32 = 2.25;
const NAPE_HEIGHT: f32 = -0.32;
/// The painted hairline sits this far above the feature vertices that mark it.
const ABOVE_FEATURES: f32 = 0.03;
/// The forehead's hairline: middle and the two temples (CANDIDE-3 report, appendix A).
const HAIRLINE_MIDDLE: usize = 1;
const HAIRLINE_TEMPLES: [usize; 2] = [13, 46];

impl Default for Hairline {
    /// The border of the CANDIDE-3 model as the `.wfm` ships it.
    fn default() -> Self {
        Hairline {
            centre: SKULL_CENTRE,
            angles: [0.0, 0.78, SIDE_ANGLE, NAPE_ANGLE],
            heights: [0.83, 0.656, SIDE_HEIGHT, NAPE_HEIGHT],
            softness: 0.03,
        }
    }
}

impl Hairline {
    /// The border for `model`: the forehead's knots follow its hairline vertices, so an
    /// edited mesh moves the hairline with it.
    pub fn for_model(model: &CandideModel) -> Self {
        let mut h = Hairline::default();
        let vertex = |i: usize| model.vertices.get(i).copied();
        if let (Some(middle), Some(a), Some(b)) = (
            vertex(HAIRLINE_MIDDLE),
            vertex(HAIRLINE_TEMPLES[0]),
            vertex(HAIRLINE_TEMPLES[1]),
        ) {
            let temple_angle = (h.angle(a) + h.angle(b)) * 0.5;
            if temple_angle > 0.1 && temple_angle < SIDE_ANGLE - 0.1 {
                h.angles[1] = temple_angle;
                h.heights[0] = middle.y + ABOVE_FEATURES;
                h.heights[1] = (a.y + b.y) * 0.5 + ABOVE_FEATURES;
            }
        }
        h
    }

    /// `|φ|` of a point: 0 straight ahead of the centre, π behind it.
    pub fn angle(&self, p: Vec3) -> f32 {
        let d = p - self.centre;
        d.x.abs().atan2(d.z)
    }

    /// The border's height straight above or below `p`.
    pub fn height(&self, p: Vec3) -> f32 {
        let phi = self.angle(p);
        let (a, y) = (&self.angles, &self.heights);
        let m = self.slopes();
        match (0..3).find(|&i| phi <= a[i + 1]) {
            Some(i) => {
                let d = a[i + 1] - a[i];
                let s = ((phi - a[i]) / d).clamp(0.0, 1.0);
                let (s2, s3) = (s * s, s * s * s);
                (2.0 * s3 - 3.0 * s2 + 1.0) * y[i]
                    + (s3 - 2.0 * s2 + s) * d * m[i]
                    + (3.0 * s2 - 2.0 * s3) * y[i + 1]
                    + (s3 - s2) * d * m[i + 1]
            }
            None => y[3],
        }
    }

    /// The curve's slope at each knot (Fritsch–Carlson: monotone between knots).
    pub fn slopes(&self) -> [f32; 4] {
        let (a, y) = (&self.angles, &self.heights);
        let secant = |i: usize| (y[i + 1] - y[i]) / (a[i + 1] - a[i]).max(1e-6);
        let mut m = [0.0; 4];
        for (i, slope) in m.iter_mut().enumerate().take(3).skip(1) {
            let (l, r) = (secant(i - 1), secant(i));
            if l * r > 0.0 {
                *slope = 2.0 / (1.0 / l + 1.0 / r);
            }
        }
        m
    }

    /// How much hair covers the neutral surface point `p`, 0 to 1.
    pub fn coverage(&self, p: Vec3) -> f32 {
        smoothstep(-self.softness, self.softness, p.y - self.height(p))
    }

    /// The shader's uniforms: centre and softness, the knot angles, heights and slopes.
    pub fn uniforms(&self) -> [[f32; 4]; 4] {
        [
            self.centre.extend(self.softness).to_array(),
            self.angles,
            self.heights,
            self.slopes(),
        ]
    }

    /// A border that puts hair everywhere: for a head whose hair is given per vertex.
    pub fn everywhere() -> Self {
        Hairline {
            heights: [-1e6; 4],
            ..Hairline::default()
        }
    }
}

fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn the_border_is_continuous_around_the_head(phi in 0.0f32..std::f32::consts::TAU) {
            let h = Hairline::default();
            let at = |phi: f32| Vec3::new(phi.sin(), 0.0, phi.cos()) + h.centre;
            let step = 1e-3;
            // No jumps: a small turn moves the height a little.
            prop_assert!((h.height(at(phi)) - h.height(at(phi + step))).abs() < 0.01);
            // Left and right mirror each other.
            prop_assert!((h.height(at(phi)) - h.height(at(-phi))).abs() < 1e-5);
            // Never above the forehead's knot nor below the nape's.
            let y = h.height(at(phi));
            prop_assert!(y <= h.heights[0] + 1e-5 && y >= h.heights[3] - 1e-5);
        }
    }

    #[test]
    fn the_border_falls_from_forehead_to_nape() {
        let h = Hairline::default();
        let heights: Vec<f32> = (0..=18)
            .map(|k| {
                let phi = k as f32 / 18.0 * std::f32::consts::PI;
                h.height(h.centre + Vec3::new(phi.sin(), 0.0, phi.cos()))
            })
            .collect();
        assert!(
            heights.windows(2).all(|w| w[1] <= w[0] + 1e-6),
            "{heights:?}"
        );
        assert!((heights[0] - 0.83).abs() < 1e-5 && (heights[18] - NAPE_HEIGHT).abs() < 1e-5);
    }
}
