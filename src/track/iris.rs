//! Iris centres by gradient agreement (Timm & Barth 2011) inside the eye's six points.
//!
//! The iris is a dark disc on the bright sclera: along its edge the image gradient `gᵢ`
//! points away from its centre. For a candidate centre `c` and the strong gradients at
//! `xᵢ` (`gᵢ` and `dᵢ = (xᵢ − c)/|xᵢ − c|` of unit length) the agreement is
//!
//! ```text
//! S(c) = w(c) · (1/N) Σᵢ ρ(|xᵢ − c|) · max(0, dᵢ · gᵢ)²
//! w(c) = (I*max − I*(c)) / (I*max − I*min),     ρ(r) = exp(−(r − R)² / 2σ²)
//! ```
//!
//! (`I*` the twice-blurred intensity, its range taken over the centres sought: a centre is
//! dark; `R` [`IRIS_RADIUS`] and `σ` [`RADIUS_SPREAD`]: an edge counts where an iris's
//! edge would lie, so the lash line and a made-up lid, which agree with centres at every
//! distance, weigh less), and the iris centre is
//! `argmax S` over the eye's opening, refined to a fraction of a sample by a parabola
//! through the peak and its neighbours. The eye is first resampled into its own frame —
//! the corner-to-corner axis horizontal, [`SAMPLES_ACROSS`] samples from corner to corner
//! — so a small eye and a large one cost the same and a rolled head needs no special case.
//!
//! ```
//! use facemirror::track::find_iris;
//! use image::{GrayImage, Luma};
//! // A bright eye 40 px wide with a dark iris of radius 6 px centred at (58, 50).
//! let img = GrayImage::from_fn(100, 100, |x, y| {
//!     let (dx, dy) = (x as f64 - 58.0, y as f64 - 50.0);
//!     Luma([if dx * dx + dy * dy < 36.0 { 40 } else { 220 }])
//! });
//! let eye = [[30.0, 50.0], [43.0, 44.0], [57.0, 44.0], [70.0, 50.0], [57.0, 56.0], [43.0, 56.0]];
//! let iris = find_iris(&img, &eye).unwrap();
//! assert!((iris.centre[0] - 58.0).abs() < 1.0 && (iris.centre[1] - 50.0).abs() < 1.0);
//! assert!(iris.confidence > 0.9);
//! ```

use image::GrayImage;

/// Samples from one eye corner to the other in the eye's resampled patch.
pub const SAMPLES_ACROSS: usize = 24;

/// Half the patch's length along the eye's axis and across it, in eye widths.
const HALF_ALONG: f64 = 0.6;
const HALF_ACROSS: f64 = 0.4;

/// How far past the lids gradients are read, as a scale of the opening about its centre.
const GROW: f64 = 1.15;
/// Where centres are sought, as a scale of the opening about its centre along the eye
/// and across it: a look aside takes the iris's centre near a corner, but the lids never
/// leave it on the lash line.
const SHRINK: [f64; 2] = [0.85, 0.6];

/// An iris's radius and the spread about it at which its edge is looked for, in eye
/// widths (corner to corner): an iris 11.7 mm across in an eye about 27 mm wide. Measured
/// against MediaPipe's irises on the faces68/val photos (docs/gaze.md): without the
/// radius the median error was 0.022 of the eye-corner distance, with it 0.015.
const IRIS_RADIUS: f64 = 0.22;
const RADIUS_SPREAD: f64 = 0.083;

/// The eye aspect ratio (mean lid gap / corner distance) below which an eye is closed
/// (no confidence) and above which it is open (full confidence), and the same for the
/// eye's width in frame pixels: a smaller eye has too few pixels for an iris.
const CLOSED_RATIO: f64 = 0.12;
const OPEN_RATIO: f64 = 0.2;
const TOO_SMALL_PX: f64 = 5.0;
const BIG_ENOUGH_PX: f64 = 10.0;

/// One eye's iris, in frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iris {
    pub centre: [f64; 2],
    /// 0 (closed, or too few pixels to tell) to 1.
    pub confidence: f64,
    /// The eye aspect ratio: mean lid gap / corner-to-corner distance.
    pub openness: f64,
    /// Corner-to-corner distance in pixels.
    pub width: f64,
}

/// The iris of one eye given its six iBUG points in their order (36–41 or 42–47: the
/// image-left corner, two upper-lid points, the image-right corner, two lower-lid
/// points); `None` where the eye has no width or lies outside the image.
pub fn find_iris(gray: &GrayImage, eye: &[[f64; 2]; 6]) -> Option<Iris> {
    let (a, b) = (eye[0], eye[3]);
    let width = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    if width.is_nan() || width <= 1.0 {
        return None;
    }
    let u = [(b[0] - a[0]) / width, (b[1] - a[1]) / width];
    let n = [-u[1], u[0]];
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    let step = width / SAMPLES_ACROSS as f64;
    let nx = (HALF_ALONG * SAMPLES_ACROSS as f64).ceil() as usize;
    let ny = (HALF_ACROSS * SAMPLES_ACROSS as f64).ceil() as usize;
    let (cols, rows) = (2 * nx + 1, 2 * ny + 1);
    let to_frame = |i: f64, j: f64| {
        let (s, t) = ((i - nx as f64) * step, (j - ny as f64) * step);
        [mid[0] + s * u[0] + t * n[0], mid[1] + s * u[1] + t * n[1]]
    };
    let centre_frame = to_frame(nx as f64, ny as f64);
    if !inside_image(gray, centre_frame) {
        return None;
    }
    let mut patch = vec![0f32; cols * rows];
    for j in 0..rows {
        for i in 0..cols {
            patch[j * cols + i] = bilinear(gray, to_frame(i as f64, j as f64));
        }
    }
    let blurred = blur(&patch, cols, rows);
    let dark = blur(&blurred, cols, rows);
    let to_patch = |q: [f64; 2]| {
        let d = [q[0] - mid[0], q[1] - mid[1]];
        [
            (d[0] * u[0] + d[1] * u[1]) / step + nx as f64,
            (d[0] * n[0] + d[1] * n[1]) / step + ny as f64,
        ]
    };
    let opening: Vec<[f64; 2]> = eye.iter().map(|&q| to_patch(q)).collect();
    let centroid = opening
        .iter()
        .fold([0.0; 2], |s, q| [s[0] + q[0] / 6.0, s[1] + q[1] / 6.0]);
    let scaled = |k: [f64; 2]| -> Vec<[f64; 2]> {
        opening
            .iter()
            .map(|q| {
                [
                    centroid[0] + k[0] * (q[0] - centroid[0]),
                    centroid[1] + k[1] * (q[1] - centroid[1]),
                ]
            })
            .collect()
    };
    // Gradients are read a little past the lids: the iris edge meets them.
    let grown = scaled([GROW; 2]);
    // Centres are sought a little inside the lids: the lash line is dark and has strong
    // gradients of its own.
    let inner = scaled(SHRINK);
    let mut grads = Vec::new();
    for j in 1..rows - 1 {
        for i in 1..cols - 1 {
            if !inside(&grown, [i as f64, j as f64]) {
                continue;
            }
            let at = |i: usize, j: usize| blurred[j * cols + i];
            let gx = (at(i + 1, j) - at(i - 1, j)) * 0.5;
            let gy = (at(i, j + 1) - at(i, j - 1)) * 0.5;
            grads.push((i as f32, j as f32, gx, gy, (gx * gx + gy * gy).sqrt()));
        }
    }
    if grads.is_empty() {
        return None;
    }
    let count = grads.len() as f32;
    let mean = grads.iter().map(|g| g.4).sum::<f32>() / count;
    let var = grads.iter().map(|g| (g.4 - mean).powi(2)).sum::<f32>() / count;
    let threshold = mean + 0.3 * var.sqrt();
    let strong: Vec<(f32, f32, f32, f32)> = grads
        .iter()
        .filter(|g| g.4 > threshold && g.4 > 1e-3)
        .map(|g| (g.0, g.1, g.2 / g.4, g.3 / g.4))
        .collect();
    if strong.is_empty() {
        return None;
    }
    let sought: Vec<usize> = (0..rows * cols)
        .filter(|&k| inside(&inner, [(k % cols) as f64, (k / cols) as f64]))
        .collect();
    let (lo, hi) = sought.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &k| {
        (lo.min(dark[k]), hi.max(dark[k]))
    });
    let radius = (IRIS_RADIUS * SAMPLES_ACROSS as f64) as f32;
    let spread2 = 2.0 * ((RADIUS_SPREAD * SAMPLES_ACROSS as f64) as f32).powi(2);
    let mut score = vec![f32::NEG_INFINITY; cols * rows];
    let mut best = (f32::NEG_INFINITY, 0usize, 0usize);
    for &k in &sought {
        let (ci, cj) = ((k % cols) as f32, (k / cols) as f32);
        let mut sum = 0.0f32;
        for &(x, y, gx, gy) in &strong {
            let (dx, dy) = (x - ci, y - cj);
            let len = (dx * dx + dy * dy).sqrt();
            if len > 0.0 {
                let dot = (dx * gx + dy * gy) / len;
                if dot > 0.0 {
                    sum += (-(len - radius).powi(2) / spread2).exp() * dot * dot;
                }
            }
        }
        let s = (hi - dark[k]) / (hi - lo).max(1.0) * sum / strong.len() as f32;
        score[k] = s;
        if s > best.0 {
            best = (s, k % cols, k / cols);
        }
    }
    if !best.0.is_finite() {
        return None;
    }
    let (_, bi, bj) = best;
    let peak = |l: f32, c: f32, r: f32| {
        let den = l - 2.0 * c + r;
        if l.is_finite() && r.is_finite() && den < 0.0 {
            (0.5 * (l - r) / den).clamp(-0.5, 0.5) as f64
        } else {
            0.0
        }
    };
    let at = |i: usize, j: usize| score[j * cols + i];
    let di = if bi > 0 && bi + 1 < cols {
        peak(at(bi - 1, bj), at(bi, bj), at(bi + 1, bj))
    } else {
        0.0
    };
    let dj = if bj > 0 && bj + 1 < rows {
        peak(at(bi, bj - 1), at(bi, bj), at(bi, bj + 1))
    } else {
        0.0
    };
    let centre = to_frame(bi as f64 + di, bj as f64 + dj);
    let gap = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
    let openness = (gap(eye[1], eye[5]) + gap(eye[2], eye[4])) / (2.0 * width);
    let confidence = smoothstep(CLOSED_RATIO, OPEN_RATIO, openness)
        * smoothstep(TOO_SMALL_PX, BIG_ENOUGH_PX, width);
    Some(Iris {
        centre,
        confidence,
        openness,
        width,
    })
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn inside_image(gray: &GrayImage, p: [f64; 2]) -> bool {
    p[0] >= 0.0
        && p[1] >= 0.0
        && p[0] <= gray.width() as f64 - 1.0
        && p[1] <= gray.height() as f64 - 1.0
}

/// The intensity at `p` (0-based pixel centres), bilinear, clamped at the border.
pub(super) fn bilinear(gray: &GrayImage, p: [f64; 2]) -> f32 {
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    let x = p[0].clamp(0.0, w as f64 - 1.0);
    let y = p[1].clamp(0.0, h as f64 - 1.0);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let raw = gray.as_raw();
    let px = |x: usize, y: usize| raw[y * w + x] as f32;
    let top = px(x0, y0) * (1.0 - fx) + px(x1, y0) * fx;
    let bottom = px(x0, y1) * (1.0 - fx) + px(x1, y1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// The `[1 2 1] / 4` blur along both axes, the border repeated.
fn blur(src: &[f32], cols: usize, rows: usize) -> Vec<f32> {
    let mut across = vec![0f32; src.len()];
    for j in 0..rows {
        for i in 0..cols {
            let l = src[j * cols + i.saturating_sub(1)];
            let r = src[j * cols + (i + 1).min(cols - 1)];
            across[j * cols + i] = 0.25 * l + 0.5 * src[j * cols + i] + 0.25 * r;
        }
    }
    let mut out = vec![0f32; src.len()];
    for j in 0..rows {
        for i in 0..cols {
            let t = across[j.saturating_sub(1) * cols + i];
            let b = across[(j + 1).min(rows - 1) * cols + i];
            out[j * cols + i] = 0.25 * t + 0.5 * across[j * cols + i] + 0.25 * b;
        }
    }
    out
}

/// Whether `p` lies inside the polygon (even-odd rule).
fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Luma;

    /// An eye `width` px wide at `(cx, cy)`, rolled by `roll`, lids `gap` eye widths
    /// apart, with a dark iris of radius 0.22·width at `iris` (in eye widths along and
    /// across the eye from its centre); the image and its six points.
    fn eye(width: f64, roll: f64, gap: f64, iris: [f64; 2]) -> (GrayImage, [[f64; 2]; 6]) {
        let (cx, cy) = (100.0, 90.0);
        let (c, s) = (roll.cos(), roll.sin());
        let at = |a: f64, b: f64| [cx + width * (a * c - b * s), cy + width * (a * s + b * c)];
        let pts = super::super::lids::test_eye([cx, cy], width, roll, gap);
        let centre = at(iris[0], iris[1]);
        let radius = 0.22 * width;
        let img = GrayImage::from_fn(200, 180, |x, y| {
            let (dx, dy) = (x as f64 - centre[0], y as f64 - centre[1]);
            // Skin around the eye, sclera in it, the iris darkest; the lids cover all.
            let (a, b) = (
                ((x as f64 - cx) * c + (y as f64 - cy) * s) / width,
                (-(x as f64 - cx) * s + (y as f64 - cy) * c) / width,
            );
            let open = b.abs() < gap / 2.0 * (1.0 - (2.0 * a).powi(2)).max(0.0).sqrt();
            let v = if !open {
                150.0
            } else if dx * dx + dy * dy < radius * radius {
                50.0
            } else {
                225.0
            };
            Luma([v as u8])
        });
        (img, pts)
    }

    #[test]
    fn the_iris_is_found_wherever_it_looks_at_any_size_and_roll() {
        let mut worst = 0f64;
        for &width in &[14.0, 24.0, 60.0] {
            for &roll in &[-0.5, 0.0, 0.3] {
                for &along in &[-0.2, 0.0, 0.15] {
                    for &across in &[-0.04, 0.03] {
                        let (img, pts) = eye(width, roll, 0.34, [along, across]);
                        let found = find_iris(&img, &pts).unwrap();
                        let (c, s) = (f64::cos(roll), f64::sin(roll));
                        let truth = [
                            100.0 + width * (along * c - across * s),
                            90.0 + width * (along * s + across * c),
                        ];
                        let err =
                            (found.centre[0] - truth[0]).hypot(found.centre[1] - truth[1]) / width;
                        worst = worst.max(err);
                        assert!(
                            err < 0.06,
                            "width {width}, roll {roll}, at ({along}, {across}): off by {err:.3} \
                             eye widths"
                        );
                        assert!(found.confidence > 0.9, "{found:?}");
                    }
                }
            }
        }
        eprintln!("worst iris error {worst:.3} eye widths");
    }

    #[test]
    fn a_closed_or_tiny_eye_has_no_confidence_and_an_open_one_full() {
        let (img, pts) = eye(30.0, 0.0, 0.05, [0.0, 0.0]);
        let closed = find_iris(&img, &pts).map_or(0.0, |i| i.confidence);
        assert!(closed < 0.01, "closed: {closed}");
        let (img, pts) = eye(30.0, 0.0, 0.15, [0.0, 0.0]);
        let half = find_iris(&img, &pts).unwrap().confidence;
        assert!(half > 0.2 && half < 0.9, "half closed: {half}");
        let (img, pts) = eye(4.0, 0.0, 0.34, [0.0, 0.0]);
        let tiny = find_iris(&img, &pts).map_or(0.0, |i| i.confidence);
        assert!(tiny < 0.01, "4 px wide: {tiny}");
        let (img, pts) = eye(30.0, 0.0, 0.34, [0.0, 0.0]);
        assert!(find_iris(&img, &pts).unwrap().confidence > 0.99);
    }

    #[test]
    fn an_eye_off_the_image_or_without_width_gives_nothing() {
        let (img, mut pts) = eye(30.0, 0.0, 0.34, [0.0, 0.0]);
        let at = pts[0];
        assert!(find_iris(&img, &[at; 6]).is_none());
        for p in pts.iter_mut() {
            p[0] += 500.0;
        }
        assert!(find_iris(&img, &pts).is_none());
    }
}
