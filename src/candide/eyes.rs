//! The eyes' own motion: lids that cover the iris when they close, and irises that turn
//! with the gaze.
//!
//! CANDIDE-3 draws each iris as a quad of four vertices (the report's "iris" corners)
//! inside the eye opening. Its lid units ("Eyes closed", "Lid tightener") bring the upper
//! and lower lid together but leave that quad where it is, so a closed eye still shows
//! its iris through the lids. [`CandideModel::with_closing_lids`] moves the quad with the
//! lids: each of its corners goes to the line where the lids meet at full closure (the
//! lid units' own upper-lid centre plus its delta), so at 1 the opening — sclera and iris —
//! is a line, and the skin around it covers the eye.
//!
//! [`CandideModel::with_gaze_units`] adds four units that turn the irises: `"Eye yaw
//! left"` moves the left iris quad (+x, the person's left) toward the person's left by
//! `EYEBALL_RADIUS · W` per radian (`W` the eye's corner-to-corner width: an iris on a
//! ball of radius `r` turned by `θ` moves `r·sin θ ≈ r·θ`), `"Eye pitch left"` up by half
//! that (the upper lid follows a look up and hides the rest), and the same on the right.
//! Their values are the eye's turn in the head in radians, set from the measured gaze,
//! never fitted to the landmarks (no landmark lies on an iris).

use glam::Vec3;

use super::layout::{LEFT_EYE_OPENING, LEFT_IRIS_BOX, RIGHT_EYE_OPENING, RIGHT_IRIS_BOX};
use super::{CandideModel, Unit};

/// The units that bring the lids together.
pub const LID_UNITS: [&str; 2] = ["Eyes closed", "Lid tightener"];

/// The gaze units, in their order: the left eye's yaw and pitch, then the right eye's.
pub const GAZE_UNITS: [&str; 4] = [
    "Eye yaw left",
    "Eye pitch left",
    "Eye yaw right",
    "Eye pitch right",
];

/// The eyeball's radius at the iris in eye widths (as `track::EYEBALL_RADIUS`).
const IRIS_TRAVEL: f32 = 0.37;
/// A look up or down moves the iris this share of a look aside.
const PITCH_TRAVEL: f32 = 0.5;

impl CandideModel {
    /// The model with its lid units also moving each iris quad to where the lids meet
    /// (see the module docs); a unit already moving the quad is left as it is.
    pub fn with_closing_lids(mut self) -> Self {
        for name in LID_UNITS {
            let Some(i) = self.au_index(name) else {
                continue;
            };
            for (opening, iris) in [
                (LEFT_EYE_OPENING, LEFT_IRIS_BOX),
                (RIGHT_EYE_OPENING, RIGHT_IRIS_BOX),
            ] {
                let unit = &self.aus[i];
                if iris
                    .iter()
                    .any(|&v| unit.deltas.iter().any(|&(d, _)| d as usize == v))
                {
                    continue;
                }
                // The upper lid's centre (the opening's third vertex) and where it goes.
                let upper = opening[2];
                let Some(lid) = self.vertices.get(upper).copied() else {
                    continue;
                };
                let moved: Vec3 = unit
                    .deltas
                    .iter()
                    .filter(|&&(d, _)| d as usize == upper)
                    .map(|&(_, d)| d)
                    .sum();
                if moved == Vec3::ZERO {
                    continue;
                }
                let meet = lid.y + moved.y;
                let mut extra = Vec::new();
                for &v in &iris {
                    let Some(p) = self.vertices.get(v) else {
                        continue;
                    };
                    extra.push((v as u32, Vec3::new(0.0, meet - p.y, moved.z)));
                }
                self.aus[i].deltas.extend(extra);
            }
        }
        self
    }

    /// The model with the four [`GAZE_UNITS`] appended (values 0) where it has the iris
    /// quads and eye openings and lacks the units.
    pub fn with_gaze_units(mut self) -> Self {
        for (k, (opening, iris)) in [
            (LEFT_EYE_OPENING, LEFT_IRIS_BOX),
            (RIGHT_EYE_OPENING, RIGHT_IRIS_BOX),
        ]
        .into_iter()
        .enumerate()
        {
            let (Some(a), Some(b)) = (
                self.vertices.get(opening[0]).copied(),
                self.vertices.get(opening[4]).copied(),
            ) else {
                continue;
            };
            if iris.iter().any(|&v| v >= self.vertices.len()) {
                continue;
            }
            let width = (a - b).length();
            // Toward the person's left is +x for either eye.
            let yaw = Vec3::X * (IRIS_TRAVEL * width);
            let pitch = Vec3::Y * (IRIS_TRAVEL * PITCH_TRAVEL * width);
            for (name, delta) in [(GAZE_UNITS[2 * k], yaw), (GAZE_UNITS[2 * k + 1], pitch)] {
                if self.au_index(name).is_some() {
                    continue;
                }
                self.aus.push(Unit {
                    name: name.to_string(),
                    deltas: iris.iter().map(|&v| (v as u32, delta)).collect(),
                });
                self.default_au.push(0.0);
            }
        }
        self
    }

    /// The indices of the [`GAZE_UNITS`] in their order (`None` for one the model lacks).
    pub fn gaze_units(&self) -> [Option<usize>; 4] {
        GAZE_UNITS.map(|n| self.au_index(n))
    }
}

#[cfg(test)]
mod tests {
    use crate::candide::{read_wfm, DeformBasis, Params};
    use crate::data::DataDirs;

    use super::super::layout::{LEFT_EYE_OPENING, LEFT_IRIS_BOX, RIGHT_IRIS_BOX};
    use super::*;

    fn model() -> Option<CandideModel> {
        let path = DataDirs::new(None).find("candide3/candide3.wfm", "").ok()?;
        Some(read_wfm(&path).unwrap())
    }

    #[test]
    fn a_closed_eye_hides_its_iris_between_the_lids() {
        let Some(m) = model() else { return };
        let m = m.with_closing_lids();
        let basis = DeformBasis::from_model(&m);
        let mut p = m.neutral_params();
        p.au[m.au_index("Eyes closed").unwrap()] = 1.0;
        let v = basis.shape(&p);
        let upper = v[LEFT_EYE_OPENING[2]].y;
        let lower = v[LEFT_EYE_OPENING[6]].y;
        assert!(
            (upper - lower).abs() < 0.01,
            "the lids meet: {upper} vs {lower}"
        );
        for &i in &LEFT_IRIS_BOX {
            assert!(
                (v[i].y - upper).abs() < 0.01,
                "iris corner {i} at {} vs {upper}",
                v[i].y
            );
        }
        // Open, the quad is where the file puts it.
        let open = basis.shape(&m.neutral_params());
        assert!(open[LEFT_IRIS_BOX[0]].y - open[LEFT_IRIS_BOX[1]].y > 0.05);
    }

    #[test]
    fn a_gaze_unit_turns_its_own_iris_only_and_the_right_way() {
        let Some(m) = model() else { return };
        let m = m.with_gaze_units();
        let basis = DeformBasis::from_model(&m);
        let rest = basis.shape(&m.neutral_params());
        let turned = |name: &str, value: f32| {
            let mut p: Params = m.neutral_params();
            p.au[m.au_index(name).unwrap()] = value;
            basis.shape(&p)
        };
        let v = turned("Eye yaw left", 0.3);
        for &i in &LEFT_IRIS_BOX {
            assert!(
                v[i].x - rest[i].x > 0.02,
                "the left iris goes to the person's left"
            );
        }
        for &i in &RIGHT_IRIS_BOX {
            assert_eq!(v[i], rest[i], "the right iris stays");
        }
        let v = turned("Eye pitch right", -0.2);
        for &i in &RIGHT_IRIS_BOX {
            assert!(v[i].y < rest[i].y, "the right iris looks down");
        }
        assert_eq!(m.gaze_units().iter().flatten().count(), 4);
    }
}
