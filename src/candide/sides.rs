//! Per-side animation units: CANDIDE-3's symmetric AUs split into the person's left and
//! right halves, blended smoothly across the midline.
//!
//! A unit that moves vertex `v` by `d_v` gets a left unit moving it by `w(x_v)·d_v` and a
//! right unit moving it by `(1 − w(x_v))·d_v`, with `x_v` the vertex's model x (+x is the
//! person's left: the viewer's right when the face looks at the viewer) and
//!
//! ```text
//! w(x) = smoothstep(−m, m, x),   m = MIDLINE_BLEND
//! ```
//!
//! Since `w + (1 − w) = 1`, left and right at one value move every vertex exactly as the
//! symmetric unit does — on the mask, and on everything built from the mask's deltas
//! (the closed head, the subdivided head, the GPU blendshapes, glTF morph targets). The
//! symmetric units stay, for files that use them.
//!
//! ```
//! use facemirror::candide::{side_unit_name, CandideModel, Unit};
//! use glam::Vec3;
//! let model = CandideModel {
//!     vertices: vec![Vec3::new(-0.3, 0.0, 0.0), Vec3::ZERO, Vec3::new(0.3, 0.0, 0.0)],
//!     aus: vec![Unit {
//!         name: "Eyes closed".into(),
//!         deltas: (0..3).map(|v| (v, Vec3::Y)).collect(),
//!     }],
//!     default_au: vec![0.0],
//!     ..Default::default()
//! }
//! .with_side_units();
//! let left = &model.aus[model.au_index(&side_unit_name("Eyes closed", true)).unwrap()];
//! // The person's left (+x) moves fully, the midline half, the right not at all.
//! assert_eq!(left.deltas, vec![(1, Vec3::Y * 0.5), (2, Vec3::Y)]);
//! assert_eq!(model.default_au, vec![0.0; 3]);
//! ```

use glam::Vec3;

use super::{CandideModel, Unit};

/// The AUs split into sides: those whose two sides the 68 points tell apart (each eye's
/// lids, each brow, each lip corner).
pub const SIDED_AUS: [&str; 6] = [
    "Eyes closed",
    "Outer brow raiser",
    "Brow lowerer",
    "Lip corner depressor",
    "Lip stretcher",
    "Upper lip raiser",
];

/// Half-width of the midline blend, in model units (the face is about 2 wide; the inner
/// eye corners are 0.1 from the midline, the philtrum's edges less).
pub const MIDLINE_BLEND: f32 = 0.04;

/// `"<name> left"` or `"<name> right"`: the person's own side.
pub fn side_unit_name(name: &str, left: bool) -> String {
    format!("{name} {}", if left { "left" } else { "right" })
}

/// The symmetric name of a sided unit's name (`"Eyes closed left"` → `"Eyes closed"`).
pub fn unsided_name(name: &str) -> &str {
    name.strip_suffix(" left")
        .or_else(|| name.strip_suffix(" right"))
        .unwrap_or(name)
}

/// A symmetric AU and its two sides, as indices into the model's AUs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SidePair {
    pub symmetric: usize,
    pub left: usize,
    pub right: usize,
}

fn left_weight(x: f32) -> f32 {
    let t = ((x + MIDLINE_BLEND) / (2.0 * MIDLINE_BLEND)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl CandideModel {
    /// The model with a left and a right unit appended for each of [`SIDED_AUS`] it has
    /// and does not split already (their stored values 0). Vertices a side does not move
    /// are left out of its unit.
    pub fn with_side_units(mut self) -> Self {
        for name in SIDED_AUS {
            let Some(i) = self.au_index(name) else {
                continue;
            };
            for left in [true, false] {
                let side = side_unit_name(name, left);
                if self.au_index(&side).is_some() {
                    continue;
                }
                let deltas: Vec<(u32, Vec3)> = self.aus[i]
                    .deltas
                    .iter()
                    .filter_map(|&(v, d)| {
                        let x = self.vertices.get(v as usize)?.x;
                        let w = if left {
                            left_weight(x)
                        } else {
                            1.0 - left_weight(x)
                        };
                        (w > 0.0).then_some((v, d * w))
                    })
                    .collect();
                self.aus.push(Unit { name: side, deltas });
                self.default_au.push(0.0);
            }
        }
        self
    }

    /// Each symmetric AU the model also has as two sides.
    pub fn side_pairs(&self) -> Vec<SidePair> {
        self.aus
            .iter()
            .enumerate()
            .filter_map(|(symmetric, u)| {
                Some(SidePair {
                    symmetric,
                    left: self.au_index(&side_unit_name(&u.name, true))?,
                    right: self.au_index(&side_unit_name(&u.name, false))?,
                })
            })
            .collect()
    }

    /// How much of AU `name` the values `au` show on one side (`Some(true)`: the person's
    /// left), or over both (`None`: the mean of the sides): the symmetric unit's value plus
    /// the side's. 0 for a name the model lacks.
    pub fn au_amount(&self, au: &[f32], name: &str, side: Option<bool>) -> f32 {
        let value = |n: &str| {
            self.au_index(n)
                .and_then(|i| au.get(i))
                .copied()
                .unwrap_or(0.0)
        };
        let sided = |left: bool| value(&side_unit_name(name, left));
        value(name)
            + match side {
                Some(left) => sided(left),
                None => 0.5 * (sided(true) + sided(false)),
            }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the real model: each split unit's sides add up to it at every vertex, the
    /// person's left side moves only vertices at x > −m, and a lone side is lopsided.
    #[test]
    fn sides_add_up_to_the_symmetric_unit_on_candide3() {
        let data = crate::data::DataDirs::new(None);
        let path = data
            .find("candide3/candide3.wfm", "")
            .expect("../shared/data");
        let model = super::super::read_wfm(&path).unwrap().with_side_units();
        let pairs = model.side_pairs();
        assert_eq!(pairs.len(), SIDED_AUS.len());
        let dense = |u: usize| {
            let mut d = vec![Vec3::ZERO; model.vertices.len()];
            for &(v, delta) in &model.aus[u].deltas {
                d[v as usize] += delta;
            }
            d
        };
        for p in pairs {
            let (s, l, r) = (dense(p.symmetric), dense(p.left), dense(p.right));
            for v in 0..s.len() {
                assert!(
                    (l[v] + r[v] - s[v]).length() < 1e-6,
                    "{} vertex {v}",
                    model.aus[p.symmetric].name
                );
                let x = model.vertices[v].x;
                if x < -MIDLINE_BLEND {
                    assert_eq!(l[v], Vec3::ZERO);
                }
                if x > MIDLINE_BLEND {
                    assert_eq!(r[v], Vec3::ZERO);
                }
            }
            let moved = |d: &[Vec3], sign: f32| {
                (0..d.len())
                    .filter(|&v| model.vertices[v].x * sign > MIDLINE_BLEND && d[v] != Vec3::ZERO)
                    .count()
            };
            assert!(
                moved(&l, 1.0) > 0 && moved(&r, -1.0) > 0,
                "{}",
                model.aus[p.symmetric].name
            );
        }
    }
}
