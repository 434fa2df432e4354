//! Tracking measured over time: agreement with a reference tracker's points (dlib's),
//! the correlation of the tracked AUs with what the points show, and point jitter.
//!
//! Every measure is normalised by the outer-eye-corner distance `d = |p₃₆ − p₄₅|`
//! (0-based iBUG indices), so it does not depend on the face's size:
//!
//! - **mouth opening**: `|p₆₂ − p₆₆| / d`, the gap between the inner lips' midpoints;
//! - **eye closure**: `−½ (EARₗ + EARᵣ)`, with the eye aspect ratio
//!   `EAR = (|p₁ − p₅| + |p₂ − p₄|) / (2 |p₀ − p₃|)` over each eye's six points;
//! - **brow height**: the mean height of the ten brow points above the twelve eye points,
//!   along the face's up axis (perpendicular to the eye-corner line), over `d`;
//! - **jitter**: the mean second difference `|pₜ₋₁ − 2pₜ + pₜ₊₁| / d` over points and
//!   frames (blind to steady motion, large for frame-to-frame noise).
//!
//! ```
//! use facemirror::eval::pearson;
//! let r = pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.5]);
//! assert!(r > 0.99);
//! ```

use std::path::{Path, PathBuf};

pub use crate::asm::mouth_opening;
use crate::asm::{
    eye_aspect_ratio, eye_corner_distance, nme, BROWS, IMAGE_LEFT_EYE, IMAGE_RIGHT_EYE,
    OUTER_EYE_CORNERS,
};

/// Why a reference file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: no frame with a face, nothing to measure against")]
    NoFaces { path: PathBuf },
}

/// One reference frame's face points, `None` where the reference found no face.
pub type ReferenceFrame = Option<Vec<[f64; 2]>>;

/// Reads a JSON-lines file of `{"frame": i, "faces": [{"box": …, "points": [[x, y] × 68]}]}`
/// (the format of `video/reference/*.dlib.jsonl`), the first face of each frame, indexed
/// by frame number.
pub fn read_reference(path: &Path) -> Result<Vec<ReferenceFrame>, ReferenceError> {
    let text = crate::fileio::read_text(path, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
        ReferenceError::Io {
            path: path.to_path_buf(),
            source,
        }
    })?;
    let frames = parse_reference(&text).map_err(|(line, message)| ReferenceError::Line {
        path: path.to_path_buf(),
        line,
        message,
    })?;
    // An empty reference would give measures of nothing (NaN jitter, 0 % agreement).
    if frames.iter().all(Option::is_none) {
        return Err(ReferenceError::NoFaces {
            path: path.to_path_buf(),
        });
    }
    Ok(frames)
}

/// [`read_reference`] on text; errors are `(1-based line, message)`.
pub fn parse_reference(text: &str) -> Result<Vec<ReferenceFrame>, (usize, String)> {
    let mut out: Vec<ReferenceFrame> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let err = |m: &str| (i + 1, m.to_string());
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| (i + 1, format!("not JSON: {e}")))?;
        let frame = v["frame"]
            .as_u64()
            .ok_or_else(|| err("no whole-number \"frame\""))? as usize;
        if frame > 10_000_000 {
            return Err(err("frame number out of range"));
        }
        let faces = v["faces"]
            .as_array()
            .ok_or_else(|| err("no \"faces\" list"))?;
        let points = match faces.first() {
            None => None,
            Some(f) => {
                let pts = f["points"]
                    .as_array()
                    .ok_or_else(|| err("a face without \"points\""))?;
                if pts.len() != 68 {
                    return Err(err(&format!("{} points, expected 68", pts.len())));
                }
                let mut p = Vec::with_capacity(68);
                for q in pts {
                    match (q[0].as_f64(), q[1].as_f64()) {
                        (Some(x), Some(y)) if x.is_finite() && y.is_finite() => p.push([x, y]),
                        _ => return Err(err("a point is not [x, y]")),
                    }
                }
                Some(p)
            }
        };
        if out.len() <= frame {
            out.resize(frame + 1, None);
        }
        out[frame] = points;
    }
    Ok(out)
}

/// Minus the mean eye aspect ratio of both eyes.
pub fn eye_closure(p: &[[f64; 2]]) -> f64 {
    -0.5 * (eye_aspect_ratio(p, IMAGE_LEFT_EYE) + eye_aspect_ratio(p, IMAGE_RIGHT_EYE))
}

/// Each eye's closure, the person's left eye (iBUG 42–47, the image's right) first.
pub fn eye_closure_sides(p: &[[f64; 2]]) -> [f64; 2] {
    [
        -eye_aspect_ratio(p, IMAGE_RIGHT_EYE),
        -eye_aspect_ratio(p, IMAGE_LEFT_EYE),
    ]
}

/// Mean height of the brows above the eyes, along the face's up axis, over the
/// eye-corner distance.
pub fn brow_height(p: &[[f64; 2]]) -> f64 {
    let d = eye_corner_distance(p);
    let (l, r) = (p[OUTER_EYE_CORNERS.0], p[OUTER_EYE_CORNERS.1]);
    let ax = [(r[0] - l[0]) / d, (r[1] - l[1]) / d];
    // Up in the image (y down) is the eye axis turned a quarter turn counter-clockwise.
    let up = [ax[1], -ax[0]];
    let mean = |r: std::ops::Range<usize>| {
        let n = r.len() as f64;
        let s = r.fold([0.0, 0.0], |s, i| [s[0] + p[i][0], s[1] + p[i][1]]);
        [s[0] / n, s[1] / n]
    };
    let (b, e) = (mean(BROWS), mean(IMAGE_LEFT_EYE.start..IMAGE_RIGHT_EYE.end));
    ((b[0] - e[0]) * up[0] + (b[1] - e[1]) * up[1]) / d
}

/// Pearson's correlation; 0 when either series is constant or shorter than 3.
pub fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 3 {
        return 0.0;
    }
    let (ma, mb) = (
        a[..n].iter().sum::<f64>() / n as f64,
        b[..n].iter().sum::<f64>() / n as f64,
    );
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (x, y) = (a[i] - ma, b[i] - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa <= 1e-300 || sbb <= 1e-300 {
        return 0.0;
    }
    sab / (saa * sbb).sqrt()
}

/// Mean second difference of the points over the eye-corner distance, over every run of
/// three consecutive frames that all have points.
pub fn point_jitter(frames: &[ReferenceFrame]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for w in frames.windows(3) {
        if let [Some(a), Some(b), Some(c)] = w {
            let d = eye_corner_distance(b);
            for i in 0..68 {
                let x = a[i][0] - 2.0 * b[i][0] + c[i][0];
                let y = a[i][1] - 2.0 * b[i][1] + c[i][1];
                sum += x.hypot(y) / d;
            }
            n += 68;
        }
    }
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

/// One tracked frame as the clip measures see it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedFrame {
    /// The points, `None` where the tracker reported no face.
    pub points: Option<Vec<[f64; 2]>>,
    /// Jaw drop, eyes closed, and the mean of the outer and inner brow raisers.
    pub jaw_drop: f64,
    pub eyes_closed: f64,
    pub brow_raise: f64,
    /// Eyes closed on the person's left and right.
    pub eyes_closed_sides: [f64; 2],
}

/// A tracked clip measured against a reference tracker's points.
#[derive(Debug, Clone, PartialEq)]
pub struct ClipReport {
    pub frames: usize,
    /// Frames where the reference found a face.
    pub reference_frames: usize,
    /// Share of those where our points are within 0.10 of the eye-corner distance of the
    /// reference's (frames we did not track count against us).
    pub agreement: f64,
    /// Mean error against the reference on the agreeing frames.
    pub mean_error: f64,
    /// Share of all frames the tracker reported a face on.
    pub tracked: f64,
    /// Correlation over time of our jaw drop with the reference's mouth opening, of eyes
    /// closed with its eye closure, of the brow raisers with its brow height (frames
    /// where both have a face).
    pub mouth_r: f64,
    pub eyes_r: f64,
    pub brows_r: f64,
    /// Each side's eye closure with the reference's eye of that side (left, right), and
    /// the difference of the sides (left − right) with the reference's: a wink.
    pub eye_sides_r: [f64; 2],
    pub wink_r: f64,
    /// Point jitter, ours and the reference's, over the frames both have.
    pub jitter: f64,
    pub reference_jitter: f64,
}

impl ClipReport {
    /// The columns of [`Self::row`].
    pub const HEADER: &'static str = "frames | dlib agreement | mean error | tracked | jaw~mouth r | eyes r | eyes left / right r | wink r | brows r | jitter / dlib's";

    /// One table row of the report.
    pub fn row(&self) -> String {
        format!(
            "{} | {:.1} % | {:.4} | {:.1} % | {:.2} | {:.2} | {:.2} / {:.2} | {:.2} | {:.2} | {:.4} / {:.4} = {:.2}",
            self.frames,
            100.0 * self.agreement,
            self.mean_error,
            100.0 * self.tracked,
            self.mouth_r,
            self.eyes_r,
            self.eye_sides_r[0],
            self.eye_sides_r[1],
            self.wink_r,
            self.brows_r,
            self.jitter,
            self.reference_jitter,
            self.jitter / self.reference_jitter
        )
    }
}

impl SequenceReport {
    /// The columns of [`Self::row`].
    pub const HEADER: &'static str =
        "tracked | mean error | drift | still jitter | re-acquired after | off the face";

    /// One table row of the report.
    pub fn row(&self) -> String {
        format!(
            "{:.1} % | {:.4} | {:+.4} | {:.4} | {} frames | {:.1} %",
            100.0 * self.tracked,
            self.mean_error,
            self.drift,
            self.still_jitter,
            self.reacquire,
            100.0 * self.off_face
        )
    }
}

/// Measures `ours` (one per frame, in order) against `reference`.
pub fn measure_clip(ours: &[TrackedFrame], reference: &[ReferenceFrame]) -> ClipReport {
    let n = ours.len().min(reference.len());
    let mut agree = 0usize;
    let mut err_sum = 0.0;
    let mut refs = 0usize;
    let (mut jaw, mut mouth, mut eyes, mut closure, mut brows, mut height) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    // Per side: ours then the reference's, for the left, the right and their difference.
    let mut sides: [[Vec<f64>; 2]; 3] = Default::default();
    let mut both_ours: Vec<ReferenceFrame> = Vec::with_capacity(n);
    let mut both_ref: Vec<ReferenceFrame> = Vec::with_capacity(n);
    for i in 0..n {
        let r = &reference[i];
        let o = &ours[i];
        if r.is_some() {
            refs += 1;
        }
        match (r, &o.points) {
            (Some(r), Some(p)) => {
                let e = nme(p, r);
                if e < 0.10 {
                    agree += 1;
                    err_sum += e;
                }
                jaw.push(o.jaw_drop);
                mouth.push(mouth_opening(r));
                eyes.push(o.eyes_closed);
                closure.push(eye_closure(r));
                brows.push(o.brow_raise);
                height.push(brow_height(r));
                let (o2, r2) = (o.eyes_closed_sides, eye_closure_sides(r));
                for (k, (a, b)) in [
                    (o2[0], r2[0]),
                    (o2[1], r2[1]),
                    (o2[0] - o2[1], r2[0] - r2[1]),
                ]
                .into_iter()
                .enumerate()
                {
                    sides[k][0].push(a);
                    sides[k][1].push(b);
                }
                both_ours.push(Some(p.clone()));
                both_ref.push(Some(r.clone()));
            }
            _ => {
                both_ours.push(None);
                both_ref.push(None);
            }
        }
    }
    ClipReport {
        frames: n,
        reference_frames: refs,
        agreement: agree as f64 / refs.max(1) as f64,
        mean_error: err_sum / agree.max(1) as f64,
        tracked: ours[..n].iter().filter(|o| o.points.is_some()).count() as f64 / n.max(1) as f64,
        mouth_r: pearson(&jaw, &mouth),
        eyes_r: pearson(&eyes, &closure),
        brows_r: pearson(&brows, &height),
        eye_sides_r: [
            pearson(&sides[0][0], &sides[0][1]),
            pearson(&sides[1][0], &sides[1][1]),
        ],
        wink_r: pearson(&sides[2][0], &sides[2][1]),
        jitter: point_jitter(&both_ours),
        reference_jitter: point_jitter(&both_ref),
    }
}

/// A tracked moving sequence measured against its true points.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceReport {
    /// Share of frames tracked: a face reported and its error below 0.10.
    pub tracked: f64,
    /// Mean error of the tracked frames.
    pub mean_error: f64,
    /// Mean error of frames 30–39 minus that of frames 0–9 (a still face).
    pub drift: f64,
    /// Per-axis standard deviation of the points over the still stretches (after the
    /// cut: from the frame the face is found again), over the eye-corner distance.
    pub still_jitter: f64,
    /// Frames after the cut until the face is tracked again (0: on the cut's frame).
    pub reacquire: usize,
    /// Share of frames that report a face whose points are off it (error ≥ 0.10).
    pub off_face: f64,
}

/// Measures `ours` (the points of each frame, `None` when no face was reported) against
/// `truth`, with the still stretches `still` and the cut at frame `cut`.
pub fn measure_sequence(
    ours: &[Option<Vec<[f64; 2]>>],
    truth: &[Vec<[f64; 2]>],
    still: &[std::ops::Range<usize>],
    cut: usize,
) -> SequenceReport {
    let err: Vec<Option<f64>> = ours
        .iter()
        .zip(truth)
        .map(|(o, t)| o.as_ref().map(|p| nme(p, t)).filter(|&e| e < 0.10))
        .collect();
    let good: Vec<f64> = err.iter().flatten().copied().collect();
    let window_mean = |r: std::ops::Range<usize>| {
        let v: Vec<f64> = r
            .map(|i| err.get(i).copied().flatten().unwrap_or(0.10))
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let reacquire = (cut..err.len())
        .find(|&i| err[i].is_some())
        .map_or(err.len().saturating_sub(cut), |i| i - cut);
    let mut jitters = Vec::new();
    for r in still {
        let from = if r.start >= cut {
            cut + reacquire
        } else {
            r.start
        };
        let frames: Vec<&Vec<[f64; 2]>> = (from..r.end.min(ours.len()))
            .filter_map(|i| ours[i].as_ref())
            .collect();
        if frames.len() < 3 {
            continue;
        }
        let n = frames.len() as f64;
        let mut sd = 0.0;
        for i in 0..68 {
            for c in 0..2 {
                let m = frames.iter().map(|p| p[i][c]).sum::<f64>() / n;
                sd += (frames.iter().map(|p| (p[i][c] - m).powi(2)).sum::<f64>() / n).sqrt();
            }
        }
        jitters.push(sd / 136.0 / eye_corner_distance(&truth[r.start]));
    }
    let off = ours
        .iter()
        .zip(truth)
        .filter(|(o, t)| o.as_ref().is_some_and(|p| nme(p, t) >= 0.10))
        .count();
    SequenceReport {
        off_face: off as f64 / ours.len().max(1) as f64,
        tracked: good.len() as f64 / ours.len().max(1) as f64,
        mean_error: good.iter().sum::<f64>() / good.len().max(1) as f64,
        drift: window_mean(30..40) - window_mean(0..10),
        still_jitter: jitters.iter().sum::<f64>() / jitters.len().max(1) as f64,
        reacquire,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face() -> Vec<[f64; 2]> {
        // A rough frontal layout: eyes at y = 0, corners 100 apart; brows 30 above.
        let mut p = vec![[0.0, 0.0]; 68];
        for (k, i) in (17..27).enumerate() {
            p[i] = [-50.0 + 11.0 * k as f64, -30.0];
        }
        let eye = |p: &mut Vec<[f64; 2]>, o: usize, x0: f64, open: f64| {
            p[o] = [x0, 0.0];
            p[o + 1] = [x0 + 10.0, -open];
            p[o + 2] = [x0 + 20.0, -open];
            p[o + 3] = [x0 + 30.0, 0.0];
            p[o + 4] = [x0 + 20.0, open];
            p[o + 5] = [x0 + 10.0, open];
        };
        eye(&mut p, IMAGE_LEFT_EYE.start, -50.0, 5.0);
        eye(&mut p, 42, 20.0, 5.0);
        p[62] = [0.0, 80.0];
        p[66] = [0.0, 90.0];
        p
    }

    #[test]
    fn measures_on_a_known_face() {
        let p = face();
        assert!((eye_corner_distance(&p) - 100.0).abs() < 1e-9);
        assert!((mouth_opening(&p) - 0.1).abs() < 1e-9);
        assert!((eye_closure(&p) + 10.0 / 30.0).abs() < 1e-9);
        assert!((brow_height(&p) - 30.0 / 100.0).abs() < 1e-9);
    }

    #[test]
    fn measures_ignore_size_and_roll() {
        let p = face();
        let (s, c) = 0.4f64.sin_cos();
        let q: Vec<[f64; 2]> = p
            .iter()
            .map(|v| {
                [
                    2.5 * (c * v[0] - s * v[1]) + 7.0,
                    2.5 * (s * v[0] + c * v[1]) - 3.0,
                ]
            })
            .collect();
        for f in [mouth_opening, eye_closure, brow_height] {
            assert!((f(&p) - f(&q)).abs() < 1e-9);
        }
    }

    #[test]
    fn jitter_is_zero_for_steady_motion_and_not_for_noise() {
        let p = face();
        let steady: Vec<ReferenceFrame> = (0..6)
            .map(|t| Some(p.iter().map(|v| [v[0] + 2.0 * t as f64, v[1]]).collect()))
            .collect();
        assert!(point_jitter(&steady) < 1e-12);
        let noisy: Vec<ReferenceFrame> = (0..6)
            .map(|t| Some(p.iter().map(|v| [v[0] + (t % 2) as f64, v[1]]).collect()))
            .collect();
        assert!((point_jitter(&noisy) - 0.02).abs() < 1e-9);
    }

    #[test]
    fn reference_lines_parse_and_bad_ones_are_named() {
        let pts: Vec<String> = (0..68).map(|i| format!("[{i},{i}]")).collect();
        let text = format!(
            "{{\"frame\":0,\"faces\":[{{\"box\":[0,0,1,1],\"points\":[{}]}}]}}\n{{\"frame\":2,\"faces\":[]}}\n",
            pts.join(",")
        );
        let r = parse_reference(&text).unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].as_ref().unwrap()[5], [5.0, 5.0]);
        assert!(r[1].is_none() && r[2].is_none());
        assert_eq!(parse_reference("{\"frame\":0}").unwrap_err().0, 1);
        let short = "\n{\"frame\":1,\"faces\":[{\"points\":[[1,2]]}]}";
        let e = parse_reference(short).unwrap_err();
        assert_eq!(e.0, 2);
        assert!(e.1.contains("1 points"));
    }

    #[test]
    fn pearson_signs() {
        assert!((pearson(&[1.0, 2.0, 3.0, 4.0], &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert_eq!(pearson(&[1.0, 1.0, 1.0], &[1.0, 2.0, 3.0]), 0.0);
    }
}
