//! Where each eye looks: the iris centre turned into a direction with the head's pose.
//!
//! Each eye is a ball of radius `r` whose centre lies a depth `d` behind the midpoint of
//! its corners, both in eye widths (`r` = [`EYEBALL_RADIUS`], `d` = [`EYEBALL_DEPTH`]).
//! With the fitted weak-perspective pose (`R`, scale `s`) an eye `W` model units wide shows
//! `W·|(R x̂)ₓᵧ|` pixels wide, which gives `W`; the ball's centre appears at the corners'
//! midpoint less `s·d·W·(R ẑ)ₓᵧ` and the iris at `s·r·W·(oₓ, −oᵧ)` from it, so the unit
//! vector `o = (oₓ, oᵧ, √(1 − oₓ² − oᵧ²))` is the eye's direction in the camera's frame
//! (x right, y up, z toward the camera, as the model's). `Rᵀ o` is the turn of the eye in
//! the head: its yaw `atan2(x, z)` (+ toward the person's left) and pitch `atan2(y, z)`
//! (+ up), less the person's resting gaze (`GazeRest`, learned by calibration).
//!
//! Outputs follow OpenFace: `direction` in its camera frame (x right, y down, z away from
//! the camera, so a look into the lens is about (0, 0, −1)); eye 0 is the eye of iBUG
//! points 36–41.

use glam::Vec3;

use super::iris::{find_iris, Iris};
use super::one_euro::{OneEuroFilter, OneEuroSettings};
use crate::candide::{rotation_matrix, Pose};
use image::GrayImage;

/// The eyeball's radius at the iris, in eye widths (corner to corner): about 11 mm of a
/// 30 mm eye.
pub const EYEBALL_RADIUS: f64 = 0.37;
/// How far the eyeball's centre lies behind the corners' midpoint, in eye widths.
pub const EYEBALL_DEPTH: f64 = 0.2;

/// The iBUG points of eye 0 and eye 1, in [`find_iris`]'s order.
pub const EYE_POINTS: [[usize; 6]; 2] = [[36, 37, 38, 39, 40, 41], [42, 43, 44, 45, 46, 47]];

/// The eye-in-head turn of a person looking straight ahead, per eye (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeRest {
    pub yaw: [f64; 2],
    pub pitch: [f64; 2],
}

impl Default for GazeRest {
    /// The iris sits a little above the corners' line: the resting pitch measured on
    /// faces looking into the lens.
    fn default() -> Self {
        GazeRest {
            yaw: [0.0; 2],
            pitch: [DEFAULT_REST_PITCH; 2],
        }
    }
}

/// The eye-in-head pitch of a look into the lens (see [`GazeRest`]'s default).
pub const DEFAULT_REST_PITCH: f64 = 0.08;

/// One eye's gaze.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EyeGaze {
    pub iris: Iris,
    /// Unit direction in OpenFace's camera frame (x right, y down, z away from the camera).
    pub direction: [f64; 3],
    /// The eye's turn in the head less the resting gaze, radians: + toward the person's
    /// left, + up.
    pub yaw: f64,
    pub pitch: f64,
}

/// Both eyes' gaze.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaze {
    /// Eye 0 (iBUG 36–41), eye 1 (42–47); `None` where no iris was found.
    pub eyes: [Option<EyeGaze>; 2],
}

impl Gaze {
    /// OpenFace's `gaze_angle_x, gaze_angle_y`: the mean direction's angles in radians
    /// (`atan2(x, −z)`, `atan2(y, −z)`), each eye weighted by its confidence (equal where
    /// both have none); `None` without an iris.
    pub fn angle(&self) -> Option<[f64; 2]> {
        let found: Vec<&EyeGaze> = self.eyes.iter().flatten().collect();
        if found.is_empty() {
            return None;
        }
        let total: f64 = found.iter().map(|e| e.iris.confidence).sum();
        let weight = |e: &EyeGaze| {
            if total > 1e-9 {
                e.iris.confidence / total
            } else {
                1.0 / found.len() as f64
            }
        };
        let mut d = [0.0; 3];
        for e in &found {
            for (k, v) in d.iter_mut().enumerate() {
                *v += weight(e) * e.direction[k];
            }
        }
        Some([d[0].atan2(-d[2]), d[1].atan2(-d[2])])
    }
}

/// Finds both irises between the eye points and turns them into gaze with the pose.
pub fn measure_gaze(gray: &GrayImage, points: &[[f64; 2]], pose: &Pose, rest: &GazeRest) -> Gaze {
    let mut eyes = [None, None];
    if points.len() < 48 {
        return Gaze { eyes };
    }
    for (e, idx) in EYE_POINTS.iter().enumerate() {
        let pts: [[f64; 2]; 6] = std::array::from_fn(|k| points[idx[k]]);
        if let Some(iris) = find_iris(gray, &pts) {
            eyes[e] = Some(eye_gaze(iris, &pts, pose, rest, e));
        }
    }
    Gaze { eyes }
}

/// The gaze of eye `e` whose iris is `iris`, its points `pts` (see [`find_iris`]).
pub fn eye_gaze(
    iris: Iris,
    pts: &[[f64; 2]; 6],
    pose: &Pose,
    rest: &GazeRest,
    e: usize,
) -> EyeGaze {
    let r = rotation_matrix(pose.rotation);
    let (ax, az) = (r * Vec3::X, r * Vec3::Z);
    let s = pose.scale as f64;
    let shown = (ax.x as f64).hypot(ax.y as f64).max(0.2);
    let width = iris.width / (s.max(1e-9) * shown);
    // The mean of all six points: steadier than the corners alone.
    let mid = pts
        .iter()
        .fold([0.0; 2], |m, p| [m[0] + p[0] / 6.0, m[1] + p[1] / 6.0]);
    let depth = s * EYEBALL_DEPTH * width;
    // Image y is down, the model's up.
    let ball = [mid[0] - depth * az.x as f64, mid[1] + depth * az.y as f64];
    let radius = s * EYEBALL_RADIUS * width;
    let mut o = [
        (iris.centre[0] - ball[0]) / radius,
        -(iris.centre[1] - ball[1]) / radius,
    ];
    let len = o[0].hypot(o[1]);
    if len > 0.99 {
        o = [o[0] * 0.99 / len, o[1] * 0.99 / len];
    }
    let oz = (1.0 - o[0] * o[0] - o[1] * o[1]).sqrt();
    let in_head = r.transpose() * Vec3::new(o[0] as f32, o[1] as f32, oz as f32);
    let yaw = (in_head.x as f64).atan2(in_head.z as f64) - rest.yaw[e];
    let pitch = (in_head.y as f64).atan2(in_head.z as f64) - rest.pitch[e];
    let d = r * head_direction(yaw, pitch);
    EyeGaze {
        iris,
        direction: [d.x as f64, -d.y as f64, -d.z as f64],
        yaw,
        pitch,
    }
}

/// The unit direction in the head's frame of an eye turned by `yaw` and `pitch`.
pub fn head_direction(yaw: f64, pitch: f64) -> Vec3 {
    let (x, y) = (yaw.tan(), pitch.tan());
    Vec3::new(x as f32, y as f32, 1.0).normalize()
}

/// The raw turn of the eye in the head (the rest not subtracted), for calibration.
pub fn raw_turn(g: &EyeGaze, rest: &GazeRest, e: usize) -> (f64, f64) {
    (g.yaw + rest.yaw[e], g.pitch + rest.pitch[e])
}

/// The largest eye turn the head shows (radians): aside, and up or down.
pub const MAX_YAW: f64 = 0.6;
pub const MAX_PITCH: f64 = 0.4;

/// Sets the gaze units (`candide::GAZE_UNITS`' indices in their order: the left eye's yaw
/// and pitch, the right eye's) from the eyes' turns. The person's left eye is eye 1 (iBUG
/// 42–47). An eye without an iris keeps its values.
pub fn set_gaze_units(au: &mut [f32], units: &[Option<usize>; 4], gaze: &Gaze) {
    for (k, eye) in [gaze.eyes[1], gaze.eyes[0]].iter().enumerate() {
        let Some(e) = eye else { continue };
        let turns = [
            e.yaw.clamp(-MAX_YAW, MAX_YAW),
            e.pitch.clamp(-MAX_PITCH, MAX_PITCH),
        ];
        for (j, t) in turns.iter().enumerate() {
            if let Some(v) = units[2 * k + j].and_then(|i| au.get_mut(i)) {
                *v = *t as f32;
            }
        }
    }
}

/// An eye whose iris confidence is below this takes its turn from the other eye, or
/// holds its last one: a closed lid hides where it looks.
pub const TRUSTED_IRIS: f64 = 0.5;

/// The gaze smoothing: a still eye's turn is held (2 Hz), a saccade (several radians a
/// second) followed within a frame or two.
pub fn gaze_smoothing() -> OneEuroSettings {
    OneEuroSettings {
        min_cutoff: 2.0,
        beta: 1.5,
        d_cutoff: 1.0,
    }
}

/// Smooths the eyes' turns over time, and fills an eye that cannot be seen from the other
/// one (eyes turn together) or, with both closed, from the last look.
#[derive(Debug, Clone)]
pub struct GazeSmoother {
    filter: OneEuroFilter,
    last: Option<[f64; 4]>,
}

impl Default for GazeSmoother {
    fn default() -> Self {
        GazeSmoother {
            filter: OneEuroFilter::new(gaze_smoothing()),
            last: None,
        }
    }
}

impl GazeSmoother {
    /// Forgets the past (a new face).
    pub fn reset(&mut self) {
        self.filter.reset();
        self.last = None;
    }

    /// Rewrites each found eye's turn and direction with the smoothed ones (`smooth`
    /// false: only the filling), `dt` seconds after the last frame.
    pub fn apply(&mut self, gaze: &mut Gaze, pose: &Pose, dt: f64, smooth: bool) {
        let seen = |e: &Option<EyeGaze>| e.filter(|e| e.iris.confidence >= TRUSTED_IRIS);
        let turn = |e: &EyeGaze| [e.yaw, e.pitch];
        let (a, b) = (seen(&gaze.eyes[0]), seen(&gaze.eyes[1]));
        let fallback = |k: usize| self.last.map(|l| [l[2 * k], l[2 * k + 1]]);
        let t0 = a
            .as_ref()
            .map(turn)
            .or(b.as_ref().map(turn))
            .or(fallback(0));
        let t1 = b
            .as_ref()
            .map(turn)
            .or(a.as_ref().map(turn))
            .or(fallback(1));
        let (Some(t0), Some(t1)) = (t0, t1) else {
            return;
        };
        let x = [t0[0], t0[1], t1[0], t1[1]];
        let y = if smooth {
            let out = self.filter.filter(&x, dt, &[1.0; 4]);
            [out[0], out[1], out[2], out[3]]
        } else {
            x
        };
        self.last = Some(y);
        let r = rotation_matrix(pose.rotation);
        for (k, eye) in gaze.eyes.iter_mut().enumerate() {
            if let Some(e) = eye {
                e.yaw = y[2 * k];
                e.pitch = y[2 * k + 1];
                let d = r * head_direction(e.yaw, e.pitch);
                e.direction = [d.x as f64, -d.y as f64, -d.z as f64];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eye 1 of a head at `pose` looking by `yaw`, `pitch` in the head: its six points and
    /// its iris as the weak-perspective camera shows them.
    fn seen(pose: &Pose, yaw: f64, pitch: f64) -> ([[f64; 2]; 6], [f64; 2]) {
        let r = rotation_matrix(pose.rotation);
        let s = pose.scale as f64;
        let project = |p: Vec3| {
            let q = r * p;
            [
                pose.translation.x as f64 + s * q.x as f64,
                pose.translation.y as f64 - s * q.y as f64,
            ]
        };
        let w = 0.3f32;
        let ball = Vec3::new(0.35, 0.2, 0.4);
        let front = ball + Vec3::Z * (EYEBALL_DEPTH as f32 * w);
        let at = |a: f32, b: f32| project(front + Vec3::new(a * w, b * w, 0.0));
        let pts = [
            at(-0.5, 0.0),
            at(-0.17, 0.15),
            at(0.17, 0.15),
            at(0.5, 0.0),
            at(0.17, -0.15),
            at(-0.17, -0.15),
        ];
        let iris = project(ball + head_direction(yaw, pitch) * (EYEBALL_RADIUS as f32 * w));
        (pts, iris)
    }

    #[test]
    fn the_eye_turn_is_recovered_whatever_the_head_pose() {
        let rest = GazeRest {
            yaw: [0.0; 2],
            pitch: [0.0; 2],
        };
        for &(rx, ry, rz) in &[(0.0, 0.0, 0.0), (0.15, -0.4, 0.1), (-0.2, 0.35, -0.2)] {
            let pose = Pose {
                rotation: Vec3::new(rx, ry, rz),
                translation: Vec3::new(200.0, 150.0, 0.0),
                scale: 120.0,
            };
            for &(yaw, pitch) in &[(0.0, 0.0), (0.3, -0.1), (-0.25, 0.2)] {
                let (pts, centre) = seen(&pose, yaw, pitch);
                let w = (pts[3][0] - pts[0][0]).hypot(pts[3][1] - pts[0][1]);
                let iris = Iris {
                    centre,
                    confidence: 1.0,
                    openness: 0.3,
                    width: w,
                };
                let g = eye_gaze(iris, &pts, &pose, &rest, 1);
                assert!(
                    (g.yaw - yaw).abs() < 1e-3 && (g.pitch - pitch).abs() < 1e-3,
                    "pose ({rx}, {ry}, {rz}), look ({yaw}, {pitch}): got ({:.4}, {:.4})",
                    g.yaw,
                    g.pitch
                );
                // OpenFace's frame: the direction is the head's turned look, y and z flipped.
                let d = rotation_matrix(pose.rotation) * head_direction(yaw, pitch);
                let want = [d.x as f64, -d.y as f64, -d.z as f64];
                for k in 0..3 {
                    assert!(
                        (g.direction[k] - want[k]).abs() < 1e-3,
                        "{:?} vs {want:?}",
                        g.direction
                    );
                }
            }
        }
    }

    #[test]
    fn a_look_into_the_lens_is_minus_z_and_a_look_to_the_image_right_is_plus_x() {
        let pose = Pose {
            translation: Vec3::new(200.0, 150.0, 0.0),
            scale: 120.0,
            ..Pose::default()
        };
        let rest = GazeRest {
            yaw: [0.0; 2],
            pitch: [0.0; 2],
        };
        let angle = |yaw: f64, pitch: f64| {
            let (pts, centre) = seen(&pose, yaw, pitch);
            let iris = Iris {
                centre,
                confidence: 1.0,
                openness: 0.3,
                width: 36.0,
            };
            let e = eye_gaze(iris, &pts, &pose, &rest, 1);
            Gaze {
                eyes: [None, Some(e)],
            }
            .angle()
            .unwrap()
        };
        let ahead = angle(0.0, 0.0);
        assert!(ahead[0].abs() < 1e-3 && ahead[1].abs() < 1e-3, "{ahead:?}");
        // The person's left is the image's right; looking up is image up, OpenFace's −y.
        let left = angle(0.3, 0.0);
        assert!((left[0] - 0.3).abs() < 1e-3, "{left:?}");
        let up = angle(0.0, 0.2);
        assert!((up[1] + 0.2).abs() < 1e-3, "{up:?}");
    }

    #[test]
    fn a_closed_eye_takes_the_open_eyes_turn_and_both_closed_hold_the_last() {
        let pose = Pose::default();
        let iris = |confidence| Iris {
            centre: [0.0; 2],
            confidence,
            openness: 0.3,
            width: 30.0,
        };
        let eye = |yaw, confidence| EyeGaze {
            iris: iris(confidence),
            direction: [0.0, 0.0, -1.0],
            yaw,
            pitch: 0.0,
        };
        let mut smoother = GazeSmoother::default();
        let mut g = Gaze {
            eyes: [Some(eye(0.2, 1.0)), Some(eye(0.25, 1.0))],
        };
        smoother.apply(&mut g, &pose, 1.0 / 30.0, false);
        assert_eq!(g.eyes[1].unwrap().yaw, 0.25);
        let mut wink = Gaze {
            eyes: [Some(eye(0.1, 1.0)), Some(eye(-0.6, 0.0))],
        };
        smoother.apply(&mut wink, &pose, 1.0 / 30.0, false);
        assert_eq!(
            wink.eyes[1].unwrap().yaw,
            0.1,
            "the closed eye follows the open one"
        );
        let mut closed = Gaze {
            eyes: [Some(eye(0.7, 0.1)), Some(eye(-0.6, 0.0))],
        };
        smoother.apply(&mut closed, &pose, 1.0 / 30.0, false);
        assert_eq!(
            closed.eyes[0].unwrap().yaw,
            0.1,
            "both closed: the last look held"
        );
        assert_eq!(closed.eyes[1].unwrap().yaw, 0.1);
    }
}
