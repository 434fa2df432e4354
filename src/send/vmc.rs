//! The VMC protocol's performer messages (one OSC bundle per frame) and the change from
//! CANDIDE's axes to Unity's.
//!
//! **Axes.** CANDIDE is right-handed: x to the image's right, y up, z out of the screen
//! toward the camera, and the face looks along +z. In an unmirrored camera frame the
//! image's right is the person's *left*. A VMC receiver is Unity: left-handed, x right,
//! y up, z forward, and an avatar at rest faces +z, so the avatar's right is +x. The
//! person's motion reaches the avatar as their own (turn your head to your left and the
//! avatar turns to *its* left) when x is negated:
//!
//! `p_unity = (−x, y, z)`, and for a rotation `q = (x, y, z, w)`, `q_unity = (x, −y, −z, w)`
//!
//! (the reflection `M = diag(−1, 1, 1)` takes `R` to `M R M`: the axis is reflected and,
//! the handedness flipping, the angle changes sign). Mirroring for display is the
//! receiver's business, as it is for facemirror's own window.
//!
//! ```
//! use facemirror::send::unity_rotation;
//! use glam::Vec3;
//! // Yaw +0.3 turns the face toward the image's right (the person's left) ...
//! let q = unity_rotation(Vec3::new(0.0, 0.3, 0.0));
//! // ... and the avatar turns to its left: a negative turn about Unity's +y.
//! assert!(q.y < 0.0 && (q.length() - 1.0).abs() < 1e-6);
//! ```

use glam::{Quat, Vec3};
use rosc::{OscMessage, OscPacket, OscType};

use super::{BlendshapeTable, FaceFrame};
use crate::candide::rotation_matrix;

/// Metres per CANDIDE unit (its face is about 2 units from crown to chin, a real one
/// about 20 cm).
pub const METRES_PER_UNIT: f32 = 0.1;

/// The share of the head's rotation given to the neck bone.
pub const NECK_SHARE: f32 = 0.3;

/// Local offsets of the neck (from the upper chest) and the head (from the neck) in a
/// typical VRM humanoid, sent as the bones' positions: receivers apply the rotations.
const NECK_OFFSET: Vec3 = Vec3::new(0.0, 0.1, 0.0);
const HEAD_OFFSET: Vec3 = Vec3::new(0.0, 0.08, 0.0);
/// The eyes' local offsets from the head (the avatar's left is Unity's −x).
const LEFT_EYE_OFFSET: Vec3 = Vec3::new(-0.03, 0.06, 0.05);
const RIGHT_EYE_OFFSET: Vec3 = Vec3::new(0.03, 0.06, 0.05);

/// An eye bone's local rotation in Unity's frame for an eye turned `yaw` (+ toward the
/// person's left) and `pitch` (+ up) in the head: the CANDIDE rotation that takes the
/// head's forward (+z) there (`ry = yaw`, `rx = −pitch`: rx < 0 lifts +z), changed to
/// Unity's axes as the head's is.
pub fn eye_rotation(yaw: f32, pitch: f32) -> Quat {
    unity_rotation(Vec3::new(-pitch, yaw, 0.0))
}

/// The head's rotation in Unity's frame (see the module docs).
pub fn unity_rotation(rotation: Vec3) -> Quat {
    let q = Quat::from_mat3(&rotation_matrix(rotation)).normalize();
    Quat::from_xyzw(q.x, -q.y, -q.z, q.w)
}

/// Where the head is, in metres from the image's centre, in Unity's frame. A weak
/// perspective camera sees no depth, so z is 0.
pub fn unity_position(frame: &FaceFrame) -> Vec3 {
    let pose = &frame.params.pose;
    let (w, h) = frame.image_size;
    if pose.scale <= 0.0 || !pose.scale.is_finite() {
        return Vec3::ZERO;
    }
    let x = (pose.translation.x - 0.5 * (w as f32 - 1.0)) / pose.scale;
    let y = -(pose.translation.y - 0.5 * (h as f32 - 1.0)) / pose.scale;
    Vec3::new(-x, y, 0.0) * METRES_PER_UNIT
}

/// The neck's and the head's local rotations: the neck takes [`NECK_SHARE`] of the turn
/// and the head the rest, so that `neck · head` is the whole rotation.
pub fn neck_and_head(q: Quat) -> (Quat, Quat) {
    let neck = Quat::IDENTITY.slerp(q, NECK_SHARE).normalize();
    let head = (neck.inverse() * q).normalize();
    (neck, head)
}

fn message(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.to_string(),
        args,
    })
}

fn transform(name: &str, p: Vec3, q: Quat) -> Vec<OscType> {
    vec![
        OscType::String(name.to_string()),
        OscType::Float(p.x),
        OscType::Float(p.y),
        OscType::Float(p.z),
        OscType::Float(q.x),
        OscType::Float(q.y),
        OscType::Float(q.z),
        OscType::Float(q.w),
    ]
}

/// The frame's messages, in the order a VMC performer sends them: state, time, root,
/// bones (neck, head, the eyes turned by the gaze), blendshape values, apply.
pub fn messages(frame: &FaceFrame, table: &BlendshapeTable) -> Vec<OscPacket> {
    // `/VMC/Ext/OK loaded calibration_state calibration_mode tracking_status`; the
    // calibration state 3 is "calibrated", 0 "uncalibrated".
    let calibration = if frame.calibrated { 3 } else { 0 };
    let mut out = vec![
        message(
            "/VMC/Ext/OK",
            vec![
                OscType::Int(1),
                OscType::Int(calibration),
                OscType::Int(0),
                OscType::Int(frame.tracked as i32),
            ],
        ),
        message("/VMC/Ext/T", vec![OscType::Float(frame.timestamp as f32)]),
        message(
            "/VMC/Ext/Root/Pos",
            transform("root", unity_position(frame), Quat::IDENTITY),
        ),
    ];
    let (neck, head) = neck_and_head(unity_rotation(frame.params.pose.rotation));
    out.push(message(
        "/VMC/Ext/Bone/Pos",
        transform("Neck", NECK_OFFSET, neck),
    ));
    out.push(message(
        "/VMC/Ext/Bone/Pos",
        transform("Head", HEAD_OFFSET, head),
    ));
    let [left, right] = table.eye_turns(&frame.params.au);
    out.push(message(
        "/VMC/Ext/Bone/Pos",
        transform("LeftEye", LEFT_EYE_OFFSET, eye_rotation(left[0], left[1])),
    ));
    out.push(message(
        "/VMC/Ext/Bone/Pos",
        transform(
            "RightEye",
            RIGHT_EYE_OFFSET,
            eye_rotation(right[0], right[1]),
        ),
    ));
    for (name, value) in table.values(&frame.params.au) {
        out.push(message(
            "/VMC/Ext/Blend/Val",
            vec![OscType::String(name.to_string()), OscType::Float(value)],
        ));
    }
    out.push(message("/VMC/Ext/Blend/Apply", Vec::new()));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reflection_keeps_rotations_rotations_and_composes() {
        let a = Vec3::new(0.2, -0.4, 0.1);
        let b = Vec3::new(-0.3, 0.25, -0.2);
        let (qa, qb) = (unity_rotation(a), unity_rotation(b));
        // M (Ra Rb) M = (M Ra M)(M Rb M): the change of frame respects composition.
        let m = glam::Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0));
        let whole = m * rotation_matrix(a) * rotation_matrix(b) * m;
        let q = Quat::from_mat3(&whole);
        assert!((qa * qb).dot(q).abs() > 1.0 - 1e-5);
    }

    #[test]
    fn pitch_and_roll_map_as_the_avatar_sees_them() {
        // Chin up in CANDIDE (rx < 0 turns +z toward +y) is chin up for the avatar: a
        // rotation about Unity's x that takes its forward (+z) upward.
        let q = unity_rotation(Vec3::new(-0.3, 0.0, 0.0));
        assert!((q * Vec3::Z).y > 0.2);
        // Roll toward the image's right (rz < 0 takes +y toward +x) is the person's head
        // leaning to their left: the avatar's up leans to its left (−x).
        let q = unity_rotation(Vec3::new(0.0, 0.0, -0.3));
        assert!((q * Vec3::Y).x < -0.2);
    }

    #[test]
    fn an_eye_looking_to_the_persons_left_and_up_turns_the_avatars_eye_to_its_left_and_up() {
        // The avatar faces +z with its left at −x (see the module docs).
        let q = eye_rotation(0.4, 0.0);
        assert!((q * Vec3::Z).x < -0.3, "{:?}", q * Vec3::Z);
        let q = eye_rotation(0.0, 0.3);
        assert!((q * Vec3::Z).y > 0.2, "{:?}", q * Vec3::Z);
        assert_eq!(eye_rotation(0.0, 0.0), Quat::IDENTITY);
    }

    #[test]
    fn neck_and_head_compose_to_the_whole_turn() {
        let q = unity_rotation(Vec3::new(0.1, 0.5, -0.2));
        let (neck, head) = neck_and_head(q);
        assert!((neck * head).dot(q).abs() > 1.0 - 1e-6);
        assert!(neck.angle_between(Quat::IDENTITY) < q.angle_between(Quat::IDENTITY) * 0.5);
    }
}
