//! The iBUG 68-point layout and its geometry, the one place that names points by
//! index: which points form contours (for normals), which mirrors which (for training on
//! flipped images), the eyes, brows and lips, and what every stage measures of a shape
//! (the eye-corner distance that normalises errors, the roll, the bounding box).

/// Points in the iBUG layout.
pub const N_POINTS: usize = 68;

/// The jaw's points, `0..JAW_POINTS`, from the image's left to its right.
pub const JAW_POINTS: usize = 17;

/// Contours as (first, last, closed): jaw, brows, nose bridge, lower nose, eyes, lips.
pub const CONTOURS: [(usize, usize, bool); 9] = [
    (0, 16, false),
    (17, 21, false),
    (22, 26, false),
    (27, 30, false),
    (31, 35, false),
    (36, 41, true),
    (42, 47, true),
    (48, 59, true),
    (60, 67, true),
];

/// `MIRROR[i]` is the point that `i` becomes when the image is flipped left-right.
pub const MIRROR: [usize; N_POINTS] = [
    16, 15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0, // jaw
    26, 25, 24, 23, 22, 21, 20, 19, 18, 17, // brows
    27, 28, 29, 30, // nose bridge
    35, 34, 33, 32, 31, // lower nose
    45, 44, 43, 42, 47, 46, 39, 38, 37, 36, 41, 40, // eyes
    54, 53, 52, 51, 50, 49, 48, 59, 58, 57, 56, 55, // outer lip
    64, 63, 62, 61, 60, 67, 66, 65, // inner lip
];

/// Indices of the outer eye corners (iBUG points 37 and 46), the normaliser of the
/// landmark error.
pub const OUTER_EYE_CORNERS: (usize, usize) = (36, 45);

/// Index of the nose tip (iBUG point 31).
pub const NOSE_TIP: usize = 30;

/// The six points of the eye on the image's left (the person's right), outer corner
/// first, then clockwise in the image.
pub const IMAGE_LEFT_EYE: std::ops::Range<usize> = 36..42;
/// The six points of the eye on the image's right, inner corner first.
pub const IMAGE_RIGHT_EYE: std::ops::Range<usize> = 42..48;
/// Both brows, image left to right.
pub const BROWS: std::ops::Range<usize> = 17..27;
/// The middle points of the inner lips' upper and lower edges.
pub const INNER_LIP_MIDDLE: (usize, usize) = (62, 66);

/// The outer-eye-corner distance (at least 1e-9, so it can divide).
///
/// ```
/// use facemirror::asm::{eye_corner_distance, N_POINTS, OUTER_EYE_CORNERS};
/// let mut p = vec![[0.0, 0.0]; N_POINTS];
/// p[OUTER_EYE_CORNERS.1] = [3.0, 4.0];
/// assert_eq!(eye_corner_distance(&p), 5.0);
/// ```
pub fn eye_corner_distance(p: &[[f64; 2]]) -> f64 {
    let (l, r) = OUTER_EYE_CORNERS;
    (p[l][0] - p[r][0]).hypot(p[l][1] - p[r][1]).max(1e-9)
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The inner-lip gap over the eye-corner distance: about 0.02 closed, 0.1–0.4 open.
pub fn mouth_opening(p: &[[f64; 2]]) -> f64 {
    let (top, bottom) = INNER_LIP_MIDDLE;
    dist(p[top], p[bottom]) / eye_corner_distance(p)
}

/// An eye's aspect ratio `(|p₁ − p₅| + |p₂ − p₄|) / (2 |p₀ − p₃|)` over its six points
/// (`eye` is [`IMAGE_LEFT_EYE`] or [`IMAGE_RIGHT_EYE`]): about 0.25–0.3 open, under 0.15
/// closed.
pub fn eye_aspect_ratio(p: &[[f64; 2]], eye: std::ops::Range<usize>) -> f64 {
    let o = eye.start;
    (dist(p[o + 1], p[o + 5]) + dist(p[o + 2], p[o + 4])) / (2.0 * dist(p[o], p[o + 3]).max(1e-9))
}

/// Whether a face looks neutral enough to learn its shape from: mouth closed and both
/// eyes open. On dlib's points of the two webcam clips the mouth opening is at most 0.03
/// and the smaller eye ratio at least 0.22 in 90 % of the frames; talking opens the mouth
/// past 0.1, a blink closes an eye below 0.15.
pub fn looks_neutral(p: &[[f64; 2]]) -> bool {
    mouth_opening(p) < 0.08
        && eye_aspect_ratio(p, IMAGE_LEFT_EYE) > 0.17
        && eye_aspect_ratio(p, IMAGE_RIGHT_EYE) > 0.17
}

/// The roll of a shape: the angle of its outer-eye-corner line, radians (image axes).
pub fn shape_roll(p: &[[f64; 2]]) -> f64 {
    let (l, r) = (p[OUTER_EYE_CORNERS.0], p[OUTER_EYE_CORNERS.1]);
    (r[1] - l[1]).atan2(r[0] - l[0])
}

/// The bounding box of a shape, in whole pixels (at least 1 × 1).
pub fn bounding_box(points: &[[f64; 2]]) -> crate::detect::Rect {
    let (lo, hi) = bounds(points);
    crate::detect::Rect {
        x: lo[0].round() as i32,
        y: lo[1].round() as i32,
        w: (hi[0] - lo[0]).round().max(1.0) as i32,
        h: (hi[1] - lo[1]).round().max(1.0) as i32,
    }
}

/// Unit normals of a 68-point shape, perpendicular to each point's contour tangent.
pub fn normals(shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out = vec![[1.0, 0.0]; shape.len()];
    for &(a, b, closed) in &CONTOURS {
        if b >= shape.len() {
            continue;
        }
        let n = b - a + 1;
        for k in 0..n {
            let i = a + k;
            let prev = if k > 0 {
                i - 1
            } else if closed {
                b
            } else {
                i
            };
            let next = if k + 1 < n {
                i + 1
            } else if closed {
                a
            } else {
                i
            };
            let t = [
                shape[next][0] - shape[prev][0],
                shape[next][1] - shape[prev][1],
            ];
            let len = t[0].hypot(t[1]);
            if len > 1e-9 {
                out[i] = [-t[1] / len, t[0] / len];
            }
        }
    }
    out
}

/// Mirrors a shape for an image of width `width` flipped left-right, re-indexing points.
pub fn mirror_shape(shape: &[[f64; 2]], width: f64) -> Vec<[f64; 2]> {
    (0..shape.len())
        .map(|i| {
            let p = shape[MIRROR[i]];
            [width - 1.0 - p[0], p[1]]
        })
        .collect()
}

/// The corners `(min, max)` of a shape's bounding box.
pub fn bounds(shape: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    shape
        .iter()
        .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        })
}

/// Each point's distance from its true position over the outer-eye-corner distance.
pub fn point_errors(found: &[[f64; 2]], truth: &[[f64; 2]]) -> Vec<f64> {
    let iod = eye_corner_distance(truth);
    found
        .iter()
        .zip(truth)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]) / iod)
        .collect()
}

/// Normalised mean error: mean point distance over the outer-eye-corner distance.
pub fn nme(found: &[[f64; 2]], truth: &[[f64; 2]]) -> f64 {
    point_errors(found, truth).iter().sum::<f64>() / truth.len().max(1) as f64
}
