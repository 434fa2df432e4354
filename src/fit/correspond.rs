//! Which CANDIDE-3 vertices each iBUG-68 landmark corresponds to.
//!
//! A landmark inside the face is a fixed blend of one to three vertices (iBUG puts points
//! where CANDIDE has none, e.g. between the lid centre and a corner), read from the
//! vertex descriptions of Ahlberg's report (appendix A/B) and checked against the
//! geometry: the eye-opening vertices are the ones "Eyes closed" moves, the lower inner
//! lip the ones "Jaw drop" moves. Jaw-line landmarks (0–16) have no vertex of their own:
//! they lie somewhere on the face's outline, so they are matched to the projected
//! polyline [`JAW_CONTOUR`] by their distance along its normal, with the nearest segment
//! re-chosen at every iteration.
//!
//! Image left is the person's right: iBUG 36 (the image-left eye's outer corner) is
//! vertex 53, "outer corner of right eye". CANDIDE's x grows to the image right.

/// A landmark as a blend of vertices `Σ wᵢ·vᵢ` (weights sum to 1) and its weight in
/// the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedPoint {
    pub landmark: usize,
    pub blend: &'static [(u32, f32)],
    pub weight: f32,
}

/// The face outline from the person's right temple round the chin to the left temple.
pub const JAW_CONTOUR: [u32; 9] = [62, 61, 63, 65, 10, 32, 30, 28, 29];

/// Landmarks 0–16 lie on [`JAW_CONTOUR`]; their weight in the fit.
pub const JAW_WEIGHT: f32 = 0.5;

const fn p(landmark: usize, blend: &'static [(u32, f32)], weight: f32) -> FixedPoint {
    FixedPoint {
        landmark,
        blend,
        weight,
    }
}

/// Landmarks 17–67.
pub const FIXED_POINTS: [FixedPoint; 51] = [
    // Brows: outer corner, uppermost point and inner corner are vertices; between them,
    // midpoints.
    p(17, &[(48, 1.0)], 1.0),
    p(18, &[(48, 0.5), (49, 0.5)], 1.0),
    p(19, &[(49, 1.0)], 1.0),
    p(20, &[(49, 0.5), (50, 0.5)], 1.0),
    p(21, &[(50, 1.0)], 1.0),
    p(22, &[(17, 1.0)], 1.0),
    p(23, &[(17, 0.5), (16, 0.5)], 1.0),
    p(24, &[(16, 1.0)], 1.0),
    p(25, &[(16, 0.5), (15, 0.5)], 1.0),
    p(26, &[(15, 1.0)], 1.0),
    // Nose bridge from eye-corner height (between the brows' midpoint 3 and the nose
    // bone's lower edge 94) down to the tip 5.
    p(27, &[(3, 0.38), (94, 0.62)], 1.0),
    p(28, &[(94, 0.85), (5, 0.15)], 1.0),
    p(29, &[(94, 0.43), (5, 0.57)], 1.0),
    p(30, &[(5, 1.0)], 1.0),
    // Nose base: wings (between the nose's bottom edge and the nostril border), the
    // bottom middle 6 between them.
    p(31, &[(112, 0.5), (59, 0.5)], 1.0),
    p(32, &[(112, 0.5), (6, 0.5)], 1.0),
    p(33, &[(6, 1.0)], 1.0),
    p(34, &[(111, 0.5), (6, 0.5)], 1.0),
    p(35, &[(111, 0.5), (26, 0.5)], 1.0),
    // Image-left eye (the person's right): corners, lid margins between centre and corner.
    p(36, &[(53, 1.0)], 1.0),
    p(37, &[(98, 0.5), (54, 0.5)], 1.0),
    p(38, &[(54, 0.5), (106, 0.5)], 1.0),
    p(39, &[(56, 1.0)], 1.0),
    p(40, &[(108, 0.5), (55, 0.5)], 1.0),
    p(41, &[(55, 0.5), (100, 0.5)], 1.0),
    // Image-right eye (the person's left).
    p(42, &[(23, 1.0)], 1.0),
    p(43, &[(105, 0.5), (21, 0.5)], 1.0),
    p(44, &[(21, 0.5), (97, 0.5)], 1.0),
    p(45, &[(20, 1.0)], 1.0),
    p(46, &[(99, 0.5), (22, 0.5)], 1.0),
    p(47, &[(22, 0.5), (107, 0.5)], 1.0),
    // Outer lips, from the image-left corner over the top and back under the bottom;
    // the blends place iBUG's points where the mean training face has them.
    p(48, &[(64, 1.0)], 1.0),
    p(49, &[(80, 0.63), (64, 0.37)], 1.0),
    p(50, &[(66, 0.8), (80, 0.2)], 1.0),
    p(51, &[(7, 1.0)], 1.0),
    p(52, &[(33, 0.8), (79, 0.2)], 1.0),
    p(53, &[(79, 0.6), (31, 0.4)], 1.0),
    p(54, &[(31, 1.0)], 1.0),
    p(55, &[(31, 0.3), (85, 0.7)], 1.0),
    p(56, &[(85, 0.5), (8, 0.5)], 1.0),
    p(57, &[(8, 1.0)], 1.0),
    p(58, &[(86, 0.5), (8, 0.5)], 1.0),
    p(59, &[(86, 0.7), (64, 0.3)], 1.0),
    // Inner lips: corners (drawn a little toward the outer corners), upper 82 87 81,
    // lower 83 40 84 (the ones "Jaw drop" moves).
    p(60, &[(89, 0.67), (64, 0.33)], 1.0),
    p(61, &[(82, 0.6), (87, 0.4)], 1.0),
    p(62, &[(87, 1.0)], 1.0),
    p(63, &[(81, 0.6), (87, 0.4)], 1.0),
    p(64, &[(88, 0.67), (31, 0.33)], 1.0),
    p(65, &[(83, 0.65), (40, 0.35)], 1.0),
    p(66, &[(40, 1.0)], 1.0),
    p(67, &[(84, 0.65), (40, 0.35)], 1.0),
];
