//! Blendshape names that avatar programs know (VRM 0.x presets, Apple ARKit's 52) and how
//! each is driven from the CANDIDE-3 Action Units.
//!
//! A blendshape's value is `clamp(Σ gain · max(0, sign · au), 0, 1)` over the [`Drive`]s
//! of its row: each AU contributes only on one side of neutral, so the "lip corner
//! depressor" drives `mouthFrown*` when positive and `mouthSmile*` when negative. A row
//! with no drives is a name the tracker cannot measure (cheeks, tongue, ...): it is
//! sent as 0, never guessed.
//!
//! **Left and right** are the person's own, as in ARKit: CANDIDE's +x is the image's
//! right in an unmirrored frame, which is the person's left. A pair's sides come from the
//! split units (`Eyes closed left`, …: see `candide::SIDED_AUS`) plus the symmetric unit;
//! the units CANDIDE has only symmetric (the lid tightener, the lip presser, the nose
//! wrinkler) give both sides the same value.
//!
//! ```
//! use facemirror::send::{BlendshapeSet, BlendshapeTable};
//! let names = ["Jaw drop".to_string(), "Eyes closed".to_string()];
//! let table = BlendshapeTable::new(BlendshapeSet::Vrm, &names);
//! let values = table.values(&[0.4, 1.5]);
//! assert!(values.contains(&("A", 0.5)));   // 0.4 × gain 1.25
//! assert!(values.contains(&("Blink", 1.0))); // clamped
//! assert!(values.contains(&("E", 0.0)));   // not driven
//! ```

/// Which side of neutral an AU drives a blendshape from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The AU's positive values.
    Raise,
    /// The AU's negative values (as a positive amount).
    Lower,
}

/// One AU's contribution to a blendshape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// The AU's name in the `.wfm` file.
    pub au: &'static str,
    pub side: Side,
    pub gain: f32,
}

/// A named blendshape and the AUs that drive it (none: not driven, always 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blendshape {
    pub name: &'static str,
    pub drives: &'static [Drive],
}

const fn up(au: &'static str, gain: f32) -> Drive {
    Drive {
        au,
        side: Side::Raise,
        gain,
    }
}

const fn down(au: &'static str, gain: f32) -> Drive {
    Drive {
        au,
        side: Side::Lower,
        gain,
    }
}

const fn shape(name: &'static str, drives: &'static [Drive]) -> Blendshape {
    Blendshape { name, drives }
}

/// The jaw opens fully (1.0) at a CANDIDE jaw drop of 0.8: a wide-open mouth tracks at
/// 0.7–1.0, talking at 0.1–0.5.
const JAW: f32 = 1.25;
/// CANDIDE's eyes are fully closed at 1; a raised upper lid shows as down to −0.6.
const WIDE: f32 = 1.6;

const JAW_OPEN: &[Drive] = &[up("Jaw drop", JAW)];
const SQUINT: &[Drive] = &[up("Lid tightener", 1.0)];
const PUCKER: &[Drive] = &[down("Lip stretcher", 1.0)];
const PRESS: &[Drive] = &[up("Lip presser", 1.0)];
const BROW_INNER_UP: &[Drive] = &[up("Inner brows raiser", 1.0)];
const SNEER: &[Drive] = &[up("Nose wrinkler", 1.0)];
const NONE: &[Drive] = &[];

/// The drives of one side's blendshape from a split AU: the symmetric unit and the side's
/// own (a fit drives one or the other; a params file may set either), then any `extra`
/// drives.
macro_rules! sided {
    ($dir:ident, $name:literal, $gain:expr $(; $extra:expr)*) => {
        [
            &[$dir($name, $gain), $dir(concat!($name, " left"), $gain) $(, $extra)*],
            &[$dir($name, $gain), $dir(concat!($name, " right"), $gain) $(, $extra)*],
        ]
    };
}

/// Left and right (the person's own) of each one-sided blendshape.
const BLINK: [&[Drive]; 2] = sided!(up, "Eyes closed", 1.0);
const EYE_WIDE: [&[Drive]; 2] = sided!(down, "Eyes closed", WIDE; up("Upper lid raiser", 1.0));
const SMILE: [&[Drive]; 2] = sided!(down, "Lip corner depressor", 1.0);
const FROWN: [&[Drive]; 2] = sided!(up, "Lip corner depressor", 1.0);
const STRETCH: [&[Drive]; 2] = sided!(up, "Lip stretcher", 1.0);
const UPPER_UP: [&[Drive]; 2] = sided!(up, "Upper lip raiser", 1.0);
const BROW_DOWN: [&[Drive]; 2] = sided!(up, "Brow lowerer", 1.0; down("Inner brows raiser", 0.5));
const BROW_OUTER_UP: [&[Drive]; 2] = sided!(up, "Outer brow raiser", 1.0);

/// Both sides at once, as their mean, then any `extra` drives.
macro_rules! both {
    ($dir:ident, $name:literal, $gain:expr $(; $extra:expr)*) => {
        &[
            $dir($name, $gain),
            $dir(concat!($name, " left"), 0.5 * $gain),
            $dir(concat!($name, " right"), 0.5 * $gain)
            $(, $extra)*
        ]
    };
}
const BLINK_BOTH: &[Drive] = both!(up, "Eyes closed", 1.0);
const SMILE_BOTH: &[Drive] = both!(down, "Lip corner depressor", 1.0);
const FROWN_BOTH: &[Drive] = both!(up, "Lip corner depressor", 1.0);
const STRETCH_BOTH: &[Drive] = both!(up, "Lip stretcher", 1.0);
const BROW_DOWN_BOTH: &[Drive] = both!(up, "Brow lowerer", 1.0; down("Inner brows raiser", 0.5));
const L: usize = 0;
const R: usize = 1;

/// An eyeLook blendshape is full at a turn of half a radian (29°) aside or 0.4 rad (23°)
/// up or down: the gaze units are the eyes' turns in radians (`candide::GAZE_UNITS`).
const LOOK_ASIDE: f32 = 2.0;
const LOOK_UP: f32 = 2.5;
/// Each eye's look out (away from the nose), in, up and down. The person's left eye looks
/// out toward their left, CANDIDE's +x: a positive yaw; the right eye's out is negative.
const LOOK_OUT: [&[Drive]; 2] = [
    &[up("Eye yaw left", LOOK_ASIDE)],
    &[down("Eye yaw right", LOOK_ASIDE)],
];
const LOOK_IN: [&[Drive]; 2] = [
    &[down("Eye yaw left", LOOK_ASIDE)],
    &[up("Eye yaw right", LOOK_ASIDE)],
];
const LOOK_UP_: [&[Drive]; 2] = [
    &[up("Eye pitch left", LOOK_UP)],
    &[up("Eye pitch right", LOOK_UP)],
];
const LOOK_DOWN: [&[Drive]; 2] = [
    &[down("Eye pitch left", LOOK_UP)],
    &[down("Eye pitch right", LOOK_UP)],
];
/// Both eyes' look, as their mean (VRM's LookLeft is the avatar's left: the person's).
const LOOK_LEFT_BOTH: &[Drive] = &[
    up("Eye yaw left", 0.5 * LOOK_ASIDE),
    up("Eye yaw right", 0.5 * LOOK_ASIDE),
];
const LOOK_RIGHT_BOTH: &[Drive] = &[
    down("Eye yaw left", 0.5 * LOOK_ASIDE),
    down("Eye yaw right", 0.5 * LOOK_ASIDE),
];
const LOOK_UP_BOTH: &[Drive] = &[
    up("Eye pitch left", 0.5 * LOOK_UP),
    up("Eye pitch right", 0.5 * LOOK_UP),
];
const LOOK_DOWN_BOTH: &[Drive] = &[
    down("Eye pitch left", 0.5 * LOOK_UP),
    down("Eye pitch right", 0.5 * LOOK_UP),
];

/// The VRM 0.x blendshape presets. `E`, `O` and `Fun` are not driven: no AU tells those
/// mouth shapes (or that mood) apart from `A`, `U` and `Joy`.
pub const VRM: [Blendshape; 16] = [
    shape("A", JAW_OPEN),
    shape("I", STRETCH_BOTH),
    shape("U", PUCKER),
    shape("E", NONE),
    shape("O", NONE),
    shape("Blink", BLINK_BOTH),
    shape("Blink_L", BLINK[L]),
    shape("Blink_R", BLINK[R]),
    shape("Joy", SMILE_BOTH),
    shape("Angry", BROW_DOWN_BOTH),
    shape("Sorrow", FROWN_BOTH),
    shape("Fun", NONE),
    shape("LookUp", LOOK_UP_BOTH),
    shape("LookDown", LOOK_DOWN_BOTH),
    shape("LookLeft", LOOK_LEFT_BOTH),
    shape("LookRight", LOOK_RIGHT_BOTH),
];

/// Apple ARKit's 52 blendshapes ("perfect sync"), in ARKit's order.
pub const ARKIT: [Blendshape; 52] = [
    shape("eyeBlinkLeft", BLINK[L]),
    shape("eyeLookDownLeft", LOOK_DOWN[L]),
    shape("eyeLookInLeft", LOOK_IN[L]),
    shape("eyeLookOutLeft", LOOK_OUT[L]),
    shape("eyeLookUpLeft", LOOK_UP_[L]),
    shape("eyeSquintLeft", SQUINT),
    shape("eyeWideLeft", EYE_WIDE[L]),
    shape("eyeBlinkRight", BLINK[R]),
    shape("eyeLookDownRight", LOOK_DOWN[R]),
    shape("eyeLookInRight", LOOK_IN[R]),
    shape("eyeLookOutRight", LOOK_OUT[R]),
    shape("eyeLookUpRight", LOOK_UP_[R]),
    shape("eyeSquintRight", SQUINT),
    shape("eyeWideRight", EYE_WIDE[R]),
    shape("jawForward", &[up("Jaw z-push", 1.0)]),
    // CANDIDE's +x is the person's left (see the module docs).
    shape("jawLeft", &[up("Jaw x-push", 1.0)]),
    shape("jawRight", &[down("Jaw x-push", 1.0)]),
    shape("jawOpen", JAW_OPEN),
    shape("mouthClose", NONE),
    shape("mouthFunnel", NONE),
    shape("mouthPucker", PUCKER),
    shape("mouthLeft", NONE),
    shape("mouthRight", NONE),
    shape("mouthSmileLeft", SMILE[L]),
    shape("mouthSmileRight", SMILE[R]),
    shape("mouthFrownLeft", FROWN[L]),
    shape("mouthFrownRight", FROWN[R]),
    shape("mouthDimpleLeft", NONE),
    shape("mouthDimpleRight", NONE),
    shape("mouthStretchLeft", STRETCH[L]),
    shape("mouthStretchRight", STRETCH[R]),
    shape("mouthRollLower", NONE),
    shape("mouthRollUpper", NONE),
    shape("mouthShrugLower", NONE),
    shape("mouthShrugUpper", NONE),
    shape("mouthPressLeft", PRESS),
    shape("mouthPressRight", PRESS),
    shape("mouthLowerDownLeft", NONE),
    shape("mouthLowerDownRight", NONE),
    shape("mouthUpperUpLeft", UPPER_UP[L]),
    shape("mouthUpperUpRight", UPPER_UP[R]),
    shape("browDownLeft", BROW_DOWN[L]),
    shape("browDownRight", BROW_DOWN[R]),
    shape("browInnerUp", BROW_INNER_UP),
    shape("browOuterUpLeft", BROW_OUTER_UP[L]),
    shape("browOuterUpRight", BROW_OUTER_UP[R]),
    shape("cheekPuff", NONE),
    shape("cheekSquintLeft", NONE),
    shape("cheekSquintRight", NONE),
    shape("noseSneerLeft", SNEER),
    shape("noseSneerRight", SNEER),
    shape("tongueOut", NONE),
];

/// Which names are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BlendshapeSet {
    Vrm,
    Arkit,
    #[default]
    Both,
}

impl BlendshapeSet {
    /// The rows of this set, VRM's first.
    pub fn rows(self) -> impl Iterator<Item = &'static Blendshape> {
        let vrm: &[Blendshape] = match self {
            BlendshapeSet::Vrm | BlendshapeSet::Both => &VRM,
            BlendshapeSet::Arkit => &[],
        };
        let arkit: &[Blendshape] = match self {
            BlendshapeSet::Arkit | BlendshapeSet::Both => &ARKIT,
            BlendshapeSet::Vrm => &[],
        };
        vrm.iter().chain(arkit)
    }
}

/// A [`Drive`] with its AU found in the model: (AU index, side, gain).
type ResolvedDrive = (usize, Side, f32);

/// A blendshape set resolved against one model's AU names.
#[derive(Debug, Clone)]
pub struct BlendshapeTable {
    /// Each name with its drives; AUs the model lacks are left out.
    rows: Vec<(&'static str, Vec<ResolvedDrive>)>,
    /// The gaze units' indices (`candide::GAZE_UNITS`' order), for the eye bones.
    gaze_units: [Option<usize>; 4],
}

impl BlendshapeTable {
    /// Resolves `set` against the model's AU names (in `.wfm` order).
    pub fn new(set: BlendshapeSet, au_names: &[String]) -> Self {
        let rows = set
            .rows()
            .map(|b| {
                let drives = b
                    .drives
                    .iter()
                    .filter_map(|d| {
                        let i = au_names.iter().position(|n| n == d.au)?;
                        Some((i, d.side, d.gain))
                    })
                    .collect();
                (b.name, drives)
            })
            .collect();
        let gaze_units = crate::candide::GAZE_UNITS.map(|g| au_names.iter().position(|n| n == g));
        BlendshapeTable { rows, gaze_units }
    }

    /// The eyes' turns in the head, `[left, right]` (the person's) × `[yaw, pitch]` in
    /// radians, from the gaze units (0 where the model lacks one).
    pub fn eye_turns(&self, au: &[f32]) -> [[f32; 2]; 2] {
        let v = |k: usize| {
            self.gaze_units[k]
                .and_then(|i| au.get(i))
                .copied()
                .unwrap_or(0.0)
        };
        [[v(0), v(1)], [v(2), v(3)]]
    }

    /// Every name of the set with its value in [0, 1] for these AU weights.
    pub fn values(&self, au: &[f32]) -> Vec<(&'static str, f32)> {
        self.rows
            .iter()
            .map(|(name, drives)| {
                // A fold from +0 (the `Sum` of no terms is −0, which would be sent).
                let sum = drives
                    .iter()
                    .map(|&(i, side, gain)| {
                        let a = au.get(i).copied().unwrap_or(0.0);
                        let a = if a.is_finite() { a } else { 0.0 };
                        gain * match side {
                            Side::Raise => a.max(0.0),
                            Side::Lower => (-a).max(0.0),
                        }
                    })
                    .fold(0.0f32, |a, b| a + b);
                (*name, sum.clamp(0.0, 1.0))
            })
            .collect()
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candide_names() -> Vec<String> {
        [
            "Nose wrinkler",
            "Jaw z-push",
            "Jaw x-push",
            "Jaw drop",
            "Upper lip raiser",
            "Lip stretcher",
            "Lip corner depressor",
            "Lip presser",
            "Outer brow raiser",
            "Inner brows raiser",
            "Brow lowerer",
            "Eyes closed",
            "Lid tightener",
            "Upper lid raiser",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain(
            crate::candide::SIDED_AUS
                .iter()
                .flat_map(|n| [true, false].map(|left| crate::candide::side_unit_name(n, left))),
        )
        .chain(crate::candide::GAZE_UNITS.iter().map(|s| s.to_string()))
        .collect()
    }

    /// Both eyes turned to the person's left and down: the left eye looks out, the right
    /// in, both down; VRM's LookLeft and LookDown; the eye bones' turns read back.
    #[test]
    fn a_look_aside_drives_each_eyes_own_out_and_in() {
        let names = candide_names();
        let t = BlendshapeTable::new(BlendshapeSet::Both, &names);
        let at = |n: &str| names.iter().position(|m| m == n).unwrap();
        let mut au = vec![0.0; names.len()];
        au[at("Eye yaw left")] = 0.25;
        au[at("Eye yaw right")] = 0.25;
        au[at("Eye pitch left")] = -0.2;
        au[at("Eye pitch right")] = -0.2;
        let v = t.values(&au);
        let get = |n: &str| v.iter().find(|(k, _)| *k == n).unwrap().1;
        assert_eq!((get("eyeLookOutLeft"), get("eyeLookInLeft")), (0.5, 0.0));
        assert_eq!((get("eyeLookInRight"), get("eyeLookOutRight")), (0.5, 0.0));
        assert_eq!((get("eyeLookDownLeft"), get("eyeLookUpRight")), (0.5, 0.0));
        assert_eq!((get("LookLeft"), get("LookRight")), (0.5, 0.0));
        assert_eq!((get("LookDown"), get("LookUp")), (0.5, 0.0));
        assert_eq!(t.eye_turns(&au), [[0.25, -0.2], [0.25, -0.2]]);
    }

    /// A left wink (the person's left) closes `eyeBlinkLeft` and `Blink_L` only, and
    /// VRM's `Blink` by half; a right smile lifts `mouthSmileRight` only; one brow up
    /// lifts only its own `browOuterUp*`.
    #[test]
    fn a_split_unit_drives_its_own_side_only() {
        let names = candide_names();
        let t = BlendshapeTable::new(BlendshapeSet::Both, &names);
        let at = |n: &str| names.iter().position(|m| m == n).unwrap();
        let mut au = vec![0.0; names.len()];
        au[at("Eyes closed left")] = 1.0;
        au[at("Lip corner depressor right")] = -0.6;
        au[at("Outer brow raiser left")] = 0.5;
        let v = t.values(&au);
        let get = |n: &str| v.iter().find(|(k, _)| *k == n).unwrap().1;
        assert_eq!((get("eyeBlinkLeft"), get("eyeBlinkRight")), (1.0, 0.0));
        assert_eq!(
            (get("Blink_L"), get("Blink_R"), get("Blink")),
            (1.0, 0.0, 0.5)
        );
        assert!((get("mouthSmileRight") - 0.6).abs() < 1e-6);
        assert_eq!(get("mouthSmileLeft"), 0.0);
        assert!((get("browOuterUpLeft") - 0.5).abs() < 1e-6);
        assert_eq!(get("browOuterUpRight"), 0.0);
    }

    #[test]
    fn names_are_unique_and_the_sets_have_their_sizes() {
        for set in [
            BlendshapeSet::Vrm,
            BlendshapeSet::Arkit,
            BlendshapeSet::Both,
        ] {
            let names: Vec<_> = set.rows().map(|b| b.name).collect();
            let mut unique = names.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), names.len(), "{set:?}");
        }
        assert_eq!(BlendshapeSet::Both.rows().count(), 68);
    }

    #[test]
    fn every_drive_names_a_candide_au() {
        let names = candide_names();
        for b in BlendshapeSet::Both.rows() {
            for d in b.drives {
                assert!(names.iter().any(|n| n == d.au), "{}: {}", b.name, d.au);
            }
        }
    }

    #[test]
    fn each_side_of_an_au_drives_only_its_own_shapes() {
        let names = candide_names();
        let t = BlendshapeTable::new(BlendshapeSet::Arkit, &names);
        let mut au = vec![0.0; names.len()];
        au[6] = -0.6; // lip corners up: a smile
        let v = t.values(&au);
        let get = |n: &str| v.iter().find(|(k, _)| *k == n).unwrap().1;
        assert!((get("mouthSmileLeft") - 0.6).abs() < 1e-6);
        assert_eq!(get("mouthFrownLeft"), 0.0);
        au[6] = 0.3;
        au[2] = 0.5; // the jaw pushed to +x: the person's left
        let v = t.values(&au);
        let get = |n: &str| v.iter().find(|(k, _)| *k == n).unwrap().1;
        assert_eq!(get("mouthSmileRight"), 0.0);
        assert!((get("mouthFrownRight") - 0.3).abs() < 1e-6);
        assert!((get("jawLeft") - 0.5).abs() < 1e-6);
        assert_eq!(get("jawRight"), 0.0);
    }

    #[test]
    fn neutral_sends_zeros_and_values_stay_in_range() {
        let names = candide_names();
        let t = BlendshapeTable::new(BlendshapeSet::Both, &names);
        assert!(t
            .values(&vec![0.0; names.len()])
            .iter()
            .all(|(_, v)| *v == 0.0));
        for x in [-5.0, -1.0, 0.3, 1.0, 7.0, f32::NAN, f32::INFINITY] {
            for (n, v) in t.values(&vec![x; names.len()]) {
                assert!((0.0..=1.0).contains(&v), "{n} = {v} at {x}");
            }
        }
    }
}
