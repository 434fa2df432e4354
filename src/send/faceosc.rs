//! FaceOSC's messages (Kyle McDonald's FaceOSC, read by Processing, Max, Pd and
//! openFrameworks templates) and facemirror's own OSC form.
//!
//! **FaceOSC's units.** FaceOSC measures its gestures in FaceTracker's object space,
//! whose face spans about ±20 units across (its `/pose/scale` "multiplied by ~20–23
//! gives pixel units"). Here a gesture is the distance of two of the 68 points in the
//! image divided by [`faceosc_scale`] (a roll changes no distance); CANDIDE's face
//! is 1.22 units across, so one object unit is 0.61 / 20 CANDIDE units. Yaw foreshortens
//! the widths, as it does in FaceOSC's image.
//!
//! The point pairs are FaceOSC's, moved from its 66-point order to the 68-point one
//! (the inner-lip points after 59 shift by one or two). FaceOSC's "left" is the image's
//! left — the person's right in an unmirrored frame — and so is ours here.
//!
//! `/raw` carries all 68 points as `x0 y0 x1 y1 …` (136 floats, image pixels); FaceOSC's
//! carries 66.

use rosc::{OscMessage, OscPacket, OscType};

use super::FaceFrame;

/// CANDIDE units per FaceTracker object unit.
pub const CANDIDE_PER_OBJECT_UNIT: f32 = 0.61 / 20.0;

/// FaceOSC's `/pose/scale`: pixels per object unit.
pub fn faceosc_scale(frame: &FaceFrame) -> f32 {
    frame.params.pose.scale * CANDIDE_PER_OBJECT_UNIT
}

/// FaceOSC's gestures, with the 68-point pairs they measure.
pub const GESTURES: [(&str, usize, usize); 8] = [
    ("/gesture/mouth/width", 48, 54),
    ("/gesture/mouth/height", 62, 66),
    ("/gesture/eyebrow/left", 38, 20),
    ("/gesture/eyebrow/right", 43, 23),
    ("/gesture/eye/left", 38, 41),
    ("/gesture/eye/right", 43, 46),
    ("/gesture/jaw", 33, 8),
    ("/gesture/nostrils", 31, 35),
];

fn message(addr: &str, args: Vec<OscType>) -> OscPacket {
    OscPacket::Message(OscMessage {
        addr: addr.to_string(),
        args,
    })
}

fn floats(v: impl IntoIterator<Item = f32>) -> Vec<OscType> {
    v.into_iter().map(OscType::Float).collect()
}

/// The distance of points `a` and `b` in object units.
fn gesture(frame: &FaceFrame, a: usize, b: usize) -> f32 {
    let scale = faceosc_scale(frame);
    match (frame.points.get(a), frame.points.get(b)) {
        (Some(p), Some(q)) if scale > 0.0 => {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            d as f32 / scale
        }
        _ => 0.0,
    }
}

/// FaceOSC's messages for one frame: `/found 0` alone while no face is tracked.
pub fn faceosc_messages(frame: &FaceFrame) -> Vec<OscPacket> {
    let found = frame.tracked && frame.points.len() == crate::asm::N_POINTS;
    let mut out = vec![message("/found", vec![OscType::Int(found as i32)])];
    if !found {
        return out;
    }
    let pose = &frame.params.pose;
    out.push(message(
        "/pose/position",
        floats([pose.translation.x, pose.translation.y]),
    ));
    out.push(message("/pose/scale", floats([faceosc_scale(frame)])));
    out.push(message(
        "/pose/orientation",
        floats([pose.rotation.x, pose.rotation.y, pose.rotation.z]),
    ));
    for (addr, a, b) in &GESTURES {
        out.push(message(addr, floats([gesture(frame, *a, *b)])));
    }
    out.push(message(
        "/raw",
        floats(frame.points.iter().flat_map(|p| [p[0] as f32, p[1] as f32])),
    ));
    out
}

/// An OSC address part from a unit's name: `Jaw drop` → `jaw_drop`, `Jaw z-push` →
/// `jaw_z-push`.
pub fn address_part(name: &str) -> String {
    name.chars()
        .map(|c| match c {
            ' ' | '#' | '*' | ',' | '/' | '?' | '[' | ']' | '{' | '}' => '_',
            c => c.to_ascii_lowercase(),
        })
        .collect()
}

/// facemirror's own messages: `/facemirror/found i`, `/facemirror/time f`,
/// `/facemirror/pose rx ry rz scale tx ty`, one `/facemirror/au/<name> f` per AU and
/// one `/facemirror/su/<name> f` per SU, named as [`address_part`] makes them, and on a
/// frame where an iris was found `/facemirror/gaze x0 y0 z0 x1 y1 z1 angle_x angle_y`
/// (OpenFace's gaze vectors of eye 0 and eye 1 and its gaze angles; an eye without an
/// iris takes the other's vector).
pub fn native_messages(
    frame: &FaceFrame,
    au_addresses: &[String],
    su_addresses: &[String],
) -> Vec<OscPacket> {
    let pose = &frame.params.pose;
    let mut out = vec![
        message(
            "/facemirror/found",
            vec![OscType::Int(frame.tracked as i32)],
        ),
        message("/facemirror/time", floats([frame.timestamp as f32])),
        message(
            "/facemirror/pose",
            floats([
                pose.rotation.x,
                pose.rotation.y,
                pose.rotation.z,
                pose.scale,
                pose.translation.x,
                pose.translation.y,
            ]),
        ),
    ];
    for (addr, v) in au_addresses.iter().zip(&frame.params.au) {
        out.push(message(addr, floats([*v])));
    }
    for (addr, v) in su_addresses.iter().zip(&frame.params.su) {
        out.push(message(addr, floats([*v])));
    }
    if let Some(g) = &frame.gaze {
        if let Some(angle) = g.angle() {
            let d = |k: usize| {
                g.eyes[k]
                    .or(g.eyes[1 - k])
                    .map_or([0.0; 3], |e| e.direction)
            };
            let (a, b) = (d(0), d(1));
            out.push(message(
                "/facemirror/gaze",
                floats([a[0], a[1], a[2], b[0], b[1], b[2], angle[0], angle[1]].map(|v| v as f32)),
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_names_make_valid_address_parts() {
        assert_eq!(address_part("Jaw drop"), "jaw_drop");
        assert_eq!(address_part("Jaw z-push"), "jaw_z-push");
        assert_eq!(address_part("a/b?c"), "a_b_c");
    }
}
