//! Each eye's openness read from that eye's own patch, and its lids placed to it: a
//! wink closes one eye.
//!
//! The landmark models see the whole face, and on the faces they learnt from the two eyes
//! are nearly always open or shut together, so they move both eyes' lids alike (a
//! rendered wink reads as both eyes a fifth closed). This model sees one eye at a time.
//! The eye is resampled into its own frame — [`ALONG`] × [`ACROSS`] samples, the
//! corner-to-corner axis horizontal, 24 samples from corner to corner, ±0.6 eye widths
//! along it and ±0.3 across — and standardised, `p = (I − μ) / (σ + 4)`; its features are
//! `p` and the magnitudes of its 3 × 3 Sobel gradients `½|∂p/∂u|`, `½|∂p/∂v|`. A ridge
//! regression from the features gives the eye aspect ratio
//!
//! ```text
//! EAR = (|p₁ − p₅| + |p₂ − p₄|) / (2 |p₀ − p₃|)
//! ```
//!
//! of the eye's six points. The person's left eye (iBUG 42–47) is read mirrored, so one
//! model serves both eyes and a mirrored face reads the same.
//!
//! Trained by `facemirror train-eyes` on `faces68/train` (each eye, its corners jittered
//! by 3 % of its width twice, and the patch's own mirror image).

use std::path::Path;

use image::GrayImage;

use crate::asm::Ridge;

/// Samples along the eye's axis (±0.6 eye widths, 24 per width).
pub const ALONG: usize = 29;
/// Samples across it (±0.3 eye widths).
pub const ACROSS: usize = 15;
/// Samples from one corner to the other.
const PER_WIDTH: f64 = 24.0;
/// Features of one eye: the patch and its two gradient magnitudes.
pub const FEATURES: usize = 3 * ALONG * ACROSS;

/// How much of each eye's aspect ratio is the patch's reading rather than the landmarks'
/// (tracking and photos): all of it. Mixed 0.3 / 0.7 with the landmarks', the tracked
/// units followed dlib's eyes as well (talking clip 0.74 / 0.74 per side against 0.73 /
/// 0.74) but a rendered wink closed its side less (+0.37 against +0.46).
pub const READ_LIDS: f64 = 1.0;

/// The file's first bytes.
const MAGIC: &[u8; 8] = b"FMEYES01";

/// Why an eye-openness file was refused.
#[derive(Debug, thiserror::Error)]
pub enum EyeModelError {
    #[error("{path}: not an eye-openness model ({why})")]
    Format { path: String, why: String },
}

/// Each eye's aspect ratio from its own patch.
#[derive(Debug, Clone, PartialEq)]
pub struct EyeOpenness {
    pub ridge: Ridge,
}

/// The built-in model.
const EMBEDDED: &[u8] = include_bytes!("../../assets/eyes68.bin");

impl EyeOpenness {
    /// Fits the model to `(features, aspect ratio)` examples (see [`eye_features`]),
    /// `alpha` the ridge's relative penalty (see [`Ridge::fit`]).
    pub fn train(examples: &[(Vec<f32>, f64)], alpha: f64) -> EyeOpenness {
        let x: Vec<f32> = examples.iter().flat_map(|e| e.0.iter().copied()).collect();
        let y: Vec<f32> = examples.iter().map(|e| e.1 as f32).collect();
        EyeOpenness {
            ridge: Ridge::fit(&x, &y, FEATURES, 1, alpha),
        }
    }

    /// The model built into the binary (`assets/eyes68.bin`); `None` in a build made
    /// before it was first trained (an empty file).
    pub fn built_in() -> Option<EyeOpenness> {
        (!EMBEDDED.is_empty()).then(|| {
            EyeOpenness::from_bytes(EMBEDDED, Path::new("(built in) assets/eyes68.bin"))
                .expect("the built-in eye model is valid")
        })
    }

    /// Parses the file: [`MAGIC`], the patch's size (`u32` along, across), then
    /// `f32`s: the mean aspect ratio, the features' means, the weights.
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<EyeOpenness, EyeModelError> {
        let refuse = |why: &str| EyeModelError::Format {
            path: path.display().to_string(),
            why: why.to_string(),
        };
        let body = bytes
            .strip_prefix(MAGIC)
            .ok_or_else(|| refuse("no FMEYES01 header"))?;
        let u32_at = |k: usize| {
            body.get(4 * k..4 * k + 4)
                .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        };
        let (along, across) = (u32_at(0), u32_at(1));
        if along != Some(ALONG) || across != Some(ACROSS) {
            return Err(refuse(&format!(
                "its patch is {along:?} × {across:?} samples, this build reads {ALONG} × {ACROSS}"
            )));
        }
        let values: Vec<f32> = body[8..]
            .chunks(4)
            .map(|c| match c {
                [a, b, c, d] => Ok(f32::from_le_bytes([*a, *b, *c, *d])),
                _ => Err(refuse("cut short inside a number")),
            })
            .collect::<Result<_, _>>()?;
        if values.len() != 1 + 2 * FEATURES {
            return Err(refuse(&format!(
                "{} numbers where {} belong",
                values.len(),
                1 + 2 * FEATURES
            )));
        }
        if !values.iter().all(|v| v.is_finite()) {
            return Err(refuse("a number that is not finite"));
        }
        Ok(EyeOpenness {
            ridge: Ridge::new(
                values[1..1 + FEATURES].to_vec(),
                vec![values[0]],
                values[1 + FEATURES..].to_vec(),
                1,
            ),
        })
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend((ALONG as u32).to_le_bytes());
        out.extend((ACROSS as u32).to_le_bytes());
        let numbers = std::iter::once(self.ridge.y_mean()[0])
            .chain(self.ridge.x_mean().iter().copied())
            .chain(self.ridge.weights());
        for v in numbers {
            out.extend(v.to_le_bytes());
        }
        out
    }

    /// The aspect ratio of eye `e` (0: iBUG 36–41, 1: 42–47) of the 68 `points`, read
    /// from the image; `None` where the eye has no width or its centre is off the image.
    pub fn openness(&self, gray: &GrayImage, points: &[[f64; 2]], e: usize) -> Option<f64> {
        self.read(gray, &eye_points(points, e)?, e)
    }

    /// The aspect ratio read for eye `e` whose six points are `eye`.
    fn read(&self, gray: &GrayImage, eye: &[[f64; 2]; 6], e: usize) -> Option<f64> {
        let f = eye_features(gray, eye, e == 1)?;
        let mut out = [0f32];
        self.ridge.predict(&f, &mut out);
        Some(out[0] as f64)
    }

    /// `points` with each eye's lids opened or closed (about the middle of each pair of
    /// lid points) to the aspect ratio `(1 − weight) · points' + weight · read`, so the
    /// eye read shut is shut whatever the landmarks said.
    pub fn place_lids(&self, gray: &GrayImage, points: &[[f64; 2]], weight: f64) -> Vec<[f64; 2]> {
        let mut out = points.to_vec();
        for e in 0..2 {
            let Some((eye, read)) =
                eye_points(points, e).and_then(|eye| Some((eye, self.read(gray, &eye, e)?)))
            else {
                continue;
            };
            let target = ((1.0 - weight) * aspect_ratio(&eye) + weight * read).max(0.0);
            set_eye_ratio(&mut out, e, target);
        }
        out
    }
}

/// `points` with both eyes' lids placed at the aspect ratio `ratio` (see
/// [`with_aspect_ratio`]).
pub fn with_eyes_shut(points: &[[f64; 2]], ratio: f64) -> Vec<[f64; 2]> {
    let mut out = points.to_vec();
    for e in 0..2 {
        set_eye_ratio(&mut out, e, ratio);
    }
    out
}

/// `points` with eye `e`'s lids (0: iBUG 36–41, 1: 42–47) placed at the aspect ratio
/// `ratio` (see [`with_aspect_ratio`]).
pub fn with_eye_ratio(points: &[[f64; 2]], e: usize, ratio: f64) -> Vec<[f64; 2]> {
    let mut out = points.to_vec();
    set_eye_ratio(&mut out, e, ratio);
    out
}

fn set_eye_ratio(points: &mut [[f64; 2]], e: usize, ratio: f64) {
    if let Some(eye) = eye_points(points, e) {
        points[EYE_START[e]..][..6].copy_from_slice(&with_aspect_ratio(&eye, ratio));
    }
}

/// An eye `width` px wide centred at `centre`, rolled by `roll`, lids `gap` widths apart
/// (the tests' eye, here and in `iris`).
#[cfg(test)]
pub(super) fn test_eye(centre: [f64; 2], width: f64, roll: f64, gap: f64) -> [[f64; 2]; 6] {
    let (c, s) = (roll.cos(), roll.sin());
    let at = |a: f64, b: f64| {
        [
            centre[0] + width * (a * c - b * s),
            centre[1] + width * (a * s + b * c),
        ]
    };
    [
        at(-0.5, 0.0),
        at(-0.17, -gap / 2.0),
        at(0.17, -gap / 2.0),
        at(0.5, 0.0),
        at(0.17, gap / 2.0),
        at(-0.17, gap / 2.0),
    ]
}

/// The first iBUG index of each eye's six points.
const EYE_START: [usize; 2] = [36, 42];

fn eye_points(points: &[[f64; 2]], e: usize) -> Option<[[f64; 2]; 6]> {
    let s = *EYE_START.get(e)?;
    (points.len() >= s + 6).then(|| std::array::from_fn(|k| points[s + k]))
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The eye aspect ratio of six eye points (0 where the corners meet).
pub fn aspect_ratio(eye: &[[f64; 2]; 6]) -> f64 {
    let width = dist(eye[0], eye[3]);
    if width < 1e-9 {
        return 0.0;
    }
    (dist(eye[1], eye[5]) + dist(eye[2], eye[4])) / (2.0 * width)
}

/// The eye with each lid pair (1, 5) and (2, 4) moved apart or together about its middle
/// so that the aspect ratio is `target`; a pair that has met opens across the eye's axis.
pub fn with_aspect_ratio(eye: &[[f64; 2]; 6], target: f64) -> [[f64; 2]; 6] {
    let width = dist(eye[0], eye[3]);
    let mut out = *eye;
    if width < 1e-9 {
        return out;
    }
    let u = [
        (eye[3][0] - eye[0][0]) / width,
        (eye[3][1] - eye[0][1]) / width,
    ];
    // Up in the image for an upright eye: the upper lid's side.
    let up = [u[1], -u[0]];
    let half = target * width / 2.0;
    for (top, bottom) in [(1, 5), (2, 4)] {
        let (a, b) = (eye[top], eye[bottom]);
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let gap = dist(a, b);
        let dir = if gap > 1e-6 {
            [(a[0] - b[0]) / gap, (a[1] - b[1]) / gap]
        } else {
            up
        };
        out[top] = [mid[0] + half * dir[0], mid[1] + half * dir[1]];
        out[bottom] = [mid[0] - half * dir[0], mid[1] - half * dir[1]];
    }
    out
}

/// One eye's features (see the module's summary), the patch mirrored along the eye's axis
/// if `mirror`; `None` where the eye has no width or its centre is off the image.
pub fn eye_features(gray: &GrayImage, eye: &[[f64; 2]; 6], mirror: bool) -> Option<Vec<f32>> {
    let (a, b) = (eye[0], eye[3]);
    let width = dist(a, b);
    let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
    if width.is_nan()
        || width <= 1.0
        || mid[0] < 0.0
        || mid[1] < 0.0
        || mid[0] > gray.width() as f64 - 1.0
        || mid[1] > gray.height() as f64 - 1.0
    {
        return None;
    }
    let u = [(b[0] - a[0]) / width, (b[1] - a[1]) / width];
    let n = [-u[1], u[0]];
    let step = width / PER_WIDTH;
    let (cx, cy) = ((ALONG / 2) as f64, (ACROSS / 2) as f64);
    let mut p = vec![0f32; ALONG * ACROSS];
    for j in 0..ACROSS {
        for i in 0..ALONG {
            let along = if mirror { cx - i as f64 } else { i as f64 - cx };
            let (s, t) = (along * step, (j as f64 - cy) * step);
            let q = [mid[0] + s * u[0] + t * n[0], mid[1] + s * u[1] + t * n[1]];
            p[j * ALONG + i] = super::iris::bilinear(gray, q);
        }
    }
    let count = p.len() as f32;
    let mean = p.iter().sum::<f32>() / count;
    let sd = (p.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / count).sqrt();
    for v in p.iter_mut() {
        *v = (*v - mean) / (sd + 4.0);
    }
    let at = |i: isize, j: isize| {
        let i = i.clamp(0, ALONG as isize - 1) as usize;
        let j = j.clamp(0, ACROSS as isize - 1) as usize;
        p[j * ALONG + i]
    };
    let mut f = Vec::with_capacity(FEATURES);
    f.extend_from_slice(&p);
    let (mut gu, mut gv) = (Vec::with_capacity(p.len()), Vec::with_capacity(p.len()));
    for j in 0..ACROSS as isize {
        for i in 0..ALONG as isize {
            let du = (at(i + 1, j - 1) + 2.0 * at(i + 1, j) + at(i + 1, j + 1))
                - (at(i - 1, j - 1) + 2.0 * at(i - 1, j) + at(i - 1, j + 1));
            let dv = (at(i - 1, j + 1) + 2.0 * at(i, j + 1) + at(i + 1, j + 1))
                - (at(i - 1, j - 1) + 2.0 * at(i, j - 1) + at(i + 1, j - 1));
            gu.push(0.5 * du.abs());
            gv.push(0.5 * dv.abs());
        }
    }
    f.extend(gu);
    f.extend(gv);
    Some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An eye `width` px wide at (60, 50) rolled by `roll`, lids `gap` widths apart.
    fn eye(width: f64, roll: f64, gap: f64) -> [[f64; 2]; 6] {
        test_eye([60.0, 50.0], width, roll, gap)
    }

    #[test]
    fn lids_are_placed_at_the_aspect_ratio_asked_with_the_corners_kept() {
        for &width in &[8.0, 30.0] {
            for &roll in &[-0.6, 0.0, 0.4] {
                for &gap in &[0.0, 0.05, 0.3] {
                    for &target in &[0.0, 0.12, 0.35] {
                        let e = eye(width, roll, gap);
                        let placed = with_aspect_ratio(&e, target);
                        assert!((aspect_ratio(&placed) - target).abs() < 1e-9);
                        assert_eq!((placed[0], placed[3]), (e[0], e[3]));
                        // The upper lid stays above the lower (image y down, turned
                        // with the eye).
                        let up = [roll.sin(), -roll.cos()];
                        let d = [placed[1][0] - placed[5][0], placed[1][1] - placed[5][1]];
                        assert!(d[0] * up[0] + d[1] * up[1] >= -1e-9, "{width} {roll} {gap}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_mirrored_eye_reads_as_the_other_eye() {
        // Eye 1 is read mirrored: in the mirror image of a photo, eye 0 is the photo's
        // eye 1 seen the other way round, and its features are the same.
        let img = GrayImage::from_fn(120, 100, |x, y| {
            image::Luma([((x * 7 + y * 13) % 251) as u8])
        });
        let flipped = image::imageops::flip_horizontal(&img);
        let e = eye(30.0, 0.2, 0.3);
        let w = img.width() as f64 - 1.0;
        let mirrored: [[f64; 2]; 6] = std::array::from_fn(|k| {
            // Point k of the mirrored eye is point 3 − k (corners swap, lids swap ends).
            let p = e[[3, 2, 1, 0, 5, 4][k]];
            [w - p[0], p[1]]
        });
        let a = eye_features(&img, &e, true).unwrap();
        let b = eye_features(&flipped, &mirrored, false).unwrap();
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(worst < 1e-3, "features differ by {worst}");
        // And they are not those of the eye read unmirrored.
        let c = eye_features(&img, &e, false).unwrap();
        assert!(a.iter().zip(&c).any(|(x, y)| (x - y).abs() > 0.1));
    }

    #[test]
    fn an_eye_off_the_image_or_without_width_is_not_read() {
        let img = GrayImage::new(50, 50);
        assert!(eye_features(&img, &[[10.0, 10.0]; 6], false).is_none());
        let far = eye(20.0, 0.0, 0.3).map(|p| [p[0] + 500.0, p[1]]);
        assert!(eye_features(&img, &far, false).is_none());
    }

    #[test]
    fn the_file_round_trips_and_a_damaged_one_is_refused() {
        let model = EyeOpenness::built_in().expect("assets/eyes68.bin is trained");
        let bytes = model.to_bytes();
        let path = Path::new("eyes.bin");
        assert_eq!(EyeOpenness::from_bytes(&bytes, path).unwrap(), model);
        // Every cut is refused, with the file named.
        for cut in [0, 4, 8, 12, 16, 17, bytes.len() / 2, bytes.len() - 1] {
            let err = EyeOpenness::from_bytes(&bytes[..cut], path).unwrap_err();
            assert!(err.to_string().starts_with("eyes.bin: "), "{err}");
        }
        let mut longer = bytes.clone();
        longer.extend(0f32.to_le_bytes());
        assert!(EyeOpenness::from_bytes(&longer, path).is_err());
        let mut header = bytes.clone();
        header[0] = b'X';
        assert!(EyeOpenness::from_bytes(&header, path).is_err());
        let mut size = bytes.clone();
        size[8] = 30;
        assert!(EyeOpenness::from_bytes(&size, path).is_err());
        let mut nan = bytes.clone();
        nan[20..24].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(EyeOpenness::from_bytes(&nan, path).is_err());
    }
}
