//! Moving test sequences made from an annotated photo: the face moved, turned, scaled and
//! lit over time inside a 640×480 frame, with sensor noise, its true points moved with it.
//!
//! The shape of a sequence (30 fps, 240 frames): frames 0–39 still; motion eases in over
//! 15 frames (no jump) to a smooth wander of ±100 px across, ±50 px up and down, a roll
//! of up to ±25°, a scale of ±20 % and a brightness of 0.7–1.15; at frame 160 a cut (the
//! face jumps about 120 px and to a roll of ±20°), still until frame 199, then motion
//! again. Each frame is a smooth textured background with the face region of the photo
//! blended over it (a feathered ellipse around the face), times the brightness, plus
//! Gaussian noise of σ = 3 grey levels.
//!
//! A frame pixel `q` shows the photo at `p = c + R(−θ)(q − t)/s` (centre `c` of the
//! face in the photo, roll `θ`, scale `s`, position `t`); a true point `p` lands at
//! `q = t + s R(θ)(p − c)`.

use crate::noise::Gaussian;
use image::{GrayImage, Luma};

use crate::asm::{centroid, FloatImage};

/// Frame size.
pub const WIDTH: u32 = 640;
pub const HEIGHT: u32 = 480;
/// Frames per sequence, and where the cut is.
pub const FRAMES: usize = 240;
pub const CUT: usize = 160;
/// The still stretches: before the motion, and after the cut.
pub const STILL: [std::ops::Range<usize>; 2] = [0..40, 160..200];

/// Where the face is in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    pub x: f64,
    pub y: f64,
    /// Roll, radians (positive turns clockwise on screen, y down).
    pub roll: f64,
    pub scale: f64,
    pub brightness: f64,
}

/// A sequence built from one photo.
pub struct MovingSequence {
    photo: FloatImage,
    truth: Vec<[f64; 2]>,
    centre: [f64; 2],
    /// Radii of the face region in the photo.
    radius: [f64; 2],
    placements: Vec<Placement>,
    seed: u64,
}

/// Time eased in: starts with zero speed and reaches full speed after 15 frames
/// (`τ²/30`, then `τ − 7.5`).
fn eased(tau: f64) -> f64 {
    if tau < 15.0 {
        tau * tau / 30.0
    } else {
        tau - 7.5
    }
}

/// The wander around `base` at `tau` frames after it starts: every component starts at
/// its base value with zero speed; `variant` changes the periods and directions.
fn wander(base: Placement, tau: f64, variant: u64) -> Placement {
    let e = eased(tau);
    let v = variant as f64;
    let sign = |k: u64| if (variant >> k) & 1 == 0 { 1.0 } else { -1.0 };
    let s = |period: f64| (std::f64::consts::TAU * e / period).sin();
    let light = s(61.0 + 7.0 * v);
    Placement {
        x: base.x + sign(0) * 100.0 * s(97.0 + 5.0 * v),
        y: base.y + sign(1) * 50.0 * s(71.0 + 3.0 * v),
        roll: (base.roll + sign(2) * 25f64.to_radians() * s(83.0 + 4.0 * v))
            .clamp(-25f64.to_radians(), 25f64.to_radians()),
        scale: (base.scale * (1.0 + sign(3) * 0.2 * s(113.0 - 6.0 * v))).clamp(0.8, 1.2),
        brightness: (base.brightness * (1.0 + if light > 0.0 { 0.15 } else { 0.3 } * light))
            .clamp(0.7, 1.15),
    }
}

/// The placement of every frame; `variant` changes the phases and the cut's direction.
pub fn placements(variant: u64) -> Vec<Placement> {
    let start = Placement {
        x: WIDTH as f64 / 2.0,
        y: HEIGHT as f64 / 2.0,
        roll: 0.0,
        scale: 1.0,
        brightness: 1.0,
    };
    let mut out: Vec<Placement> = (0..CUT)
        .map(|i| {
            if i < 40 {
                start
            } else {
                wander(start, (i - 40) as f64, variant)
            }
        })
        .collect();
    let before = out[CUT - 1];
    // Jump ~120 px toward the side with room, to a roll of ±20°.
    let dir = if before.x > WIDTH as f64 / 2.0 {
        -1.0
    } else {
        1.0
    };
    let sign = if variant.is_multiple_of(2) { 1.0 } else { -1.0 };
    let cut = Placement {
        x: before.x + dir * 110.0,
        y: before.y - (before.y - HEIGHT as f64 / 2.0).signum() * 50.0,
        roll: sign * 20f64.to_radians(),
        ..before
    };
    out.extend((CUT..FRAMES).map(|i| {
        if i < 200 {
            cut
        } else {
            wander(cut, (i - 200) as f64, variant + 1)
        }
    }));
    out
}

impl MovingSequence {
    /// A sequence from `gray` with its 68 true points, the face scaled so its outer eye
    /// corners are `eye_distance` pixels apart at scale 1.
    pub fn new(
        gray: &GrayImage,
        truth: &[[f64; 2]],
        eye_distance: f64,
        variant: u64,
    ) -> MovingSequence {
        MovingSequence::with_placements(gray, truth, eye_distance, variant, placements(variant))
    }

    /// A sequence of the given placements (one a frame) instead of the standard shape.
    pub fn with_placements(
        gray: &GrayImage,
        truth: &[[f64; 2]],
        eye_distance: f64,
        variant: u64,
        placements: Vec<Placement>,
    ) -> MovingSequence {
        let d = crate::asm::eye_corner_distance(truth);
        let k = eye_distance / d;
        // Resize first so the per-frame sampling never minifies much (no aliasing).
        let (w, h) = (
            ((gray.width() as f64 * k).round() as u32).max(1),
            ((gray.height() as f64 * k).round() as u32).max(1),
        );
        let small = image::imageops::resize(gray, w, h, image::imageops::FilterType::Triangle);
        let sx = w as f64 / gray.width() as f64;
        let sy = h as f64 / gray.height() as f64;
        let truth: Vec<[f64; 2]> = truth
            .iter()
            .map(|p| [(p[0] + 0.5) * sx - 0.5, (p[1] + 0.5) * sy - 0.5])
            .collect();
        let (lo, hi) = crate::asm::bounds(&truth);
        let centre = centroid(&truth);
        let radius = [(hi[0] - lo[0]) * 0.85, (hi[1] - lo[1]) * 0.95];
        MovingSequence {
            photo: FloatImage::from_gray(&small),
            truth,
            centre,
            radius,
            placements,
            seed: variant.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5EED,
        }
    }

    pub fn len(&self) -> usize {
        self.placements.len()
    }

    pub fn is_empty(&self) -> bool {
        self.placements.is_empty()
    }

    pub fn placement(&self, i: usize) -> Placement {
        self.placements[i]
    }

    /// The true points in frame `i`.
    pub fn truth(&self, i: usize) -> Vec<[f64; 2]> {
        let p = self.placements[i];
        let (sin, cos) = p.roll.sin_cos();
        self.truth
            .iter()
            .map(|q| {
                let (x, y) = (q[0] - self.centre[0], q[1] - self.centre[1]);
                [
                    p.x + p.scale * (cos * x - sin * y),
                    p.y + p.scale * (sin * x + cos * y),
                ]
            })
            .collect()
    }

    /// Frame `i` (deterministic: the same frame every time).
    pub fn frame(&self, i: usize) -> GrayImage {
        let p = self.placements[i];
        let (sin, cos) = p.roll.sin_cos();
        let mut noise = Gaussian::new(self.seed ^ (i as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
        let (pw, ph) = (self.photo.width as f64, self.photo.height as f64);
        GrayImage::from_fn(WIDTH, HEIGHT, |x, y| {
            let (fx, fy) = (x as f64, y as f64);
            let bg = 118.0
                + 28.0 * (fx / 41.0 + fy / 67.0).sin()
                + 18.0 * (fx / 23.0 - fy / 31.0).cos() * (fy / 90.0).sin()
                + 10.0 * ((fx + 2.0 * fy) / 13.0).sin();
            let (u, v) = ((fx - p.x) / p.scale, (fy - p.y) / p.scale);
            let (px, py) = (
                cos * u + sin * v + self.centre[0],
                -sin * u + cos * v + self.centre[1],
            );
            let (ex, ey) = (
                (px - self.centre[0]) / self.radius[0],
                (py - self.centre[1]) / self.radius[1],
            );
            let r = (ex * ex + ey * ey).sqrt();
            // Feathered edge between 0.85 and 1.0 of the ellipse, and inside the photo.
            let mut a = ((1.0 - r) / 0.15).clamp(0.0, 1.0);
            if px < 0.0 || py < 0.0 || px > pw - 1.0 || py > ph - 1.0 {
                a = 0.0;
            }
            let face = if a > 0.0 {
                self.photo.sample(px, py) as f64
            } else {
                0.0
            };
            let g = (a * face + (1.0 - a) * bg) * p.brightness + 3.0 * noise.normal();
            Luma([g.round().clamp(0.0, 255.0) as u8])
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_has_its_shape() {
        for v in 0..4 {
            let p = placements(v);
            assert_eq!(p.len(), FRAMES);
            // Still, then no jump while easing in.
            assert!(p[..40].windows(2).all(|w| w[0] == w[1]));
            for w in p[39..CUT].windows(2) {
                assert!((w[1].x - w[0].x).abs() < 8.0 && (w[1].y - w[0].y).abs() < 8.0);
            }
            let jump = (p[CUT].x - p[CUT - 1].x).hypot(p[CUT].y - p[CUT - 1].y);
            assert!((100.0..=130.0).contains(&jump), "cut jumps {jump:.0} px");
            assert!((p[CUT].roll.to_degrees().abs() - 20.0).abs() < 1e-9);
            assert!(p[CUT..200].windows(2).all(|w| w[0] == w[1]));
            let max_roll = p
                .iter()
                .map(|q| q.roll.to_degrees().abs())
                .fold(0.0, f64::max);
            assert!(
                (15.0..=25.0 + 1e-9).contains(&max_roll),
                "roll {max_roll:.1}°"
            );
            for q in &p {
                assert!((0.7..=1.15 + 1e-9).contains(&q.brightness));
                assert!((0.8 - 1e-9..=1.2 + 1e-9).contains(&q.scale));
            }
        }
    }

    #[test]
    fn noise_has_sigma_three() {
        let mut g = Gaussian::new(7);
        let v: Vec<f64> = (0..20000).map(|_| 3.0 * g.normal()).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt();
        assert!(
            m.abs() < 0.1 && (sd - 3.0).abs() < 0.1,
            "mean {m:.3} sd {sd:.3}"
        );
    }
}
