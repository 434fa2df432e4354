//! Each eye's closure measured from the person's resting eye to their shut one.

use crate::fit::{CandideFitter, History};

use super::lids::with_eyes_shut;

/// The largest resting eye closure calibration takes (either way): beyond it the
/// neutral frames were not neutral.
const MAX_EYE_REST: f32 = 0.3;

/// The least closure between a resting eye and a shut one that calibration takes.
const MIN_EYE_SPAN: f32 = 0.3;

/// The aspect ratio the eye model reads on a shut eye: on the faces68/val eyes annotated
/// shut (ratio below 0.04) it reads 0.037–0.173, median 0.066.
pub const SHUT_READING: f64 = 0.065;

/// The "Eyes closed" side of each eye (the person's left, right) that the fit gives one
/// person's resting eye and their shut eye, learnt from their neutral frames.
///
/// A shut eye's 68 points keep a gap (the annotators' and so the models'), and the fit
/// gives such lids about 0.6 of a closure, so the reported closure is
/// `(v − rest) / (shut − rest)`: the neutral eye reads 0 and an eye read as shut 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EyeClosure {
    pub rest: [f32; 2],
    pub shut: [f32; 2],
}

impl Default for EyeClosure {
    /// Before calibration: the fit's own closure.
    fn default() -> Self {
        EyeClosure {
            rest: [0.0; 2],
            shut: [1.0; 2],
        }
    }
}

impl EyeClosure {
    /// Learns both eyes' rest and shut closure from one person's neutral `frames` (68
    /// points each) with their shape `su` held, as tracking fits them: the median over the
    /// frames as they are, and with both eyes' lids placed at [`SHUT_READING`]. `None`
    /// where the model has no per-side eye closure or no frame fits.
    pub fn learn(fitter: &CandideFitter, frames: &[Vec<[f64; 2]>], su: &[f32]) -> Option<Self> {
        let (l, r) = fitter.eyes_closed_sides?;
        let sides = |points: &[[f64; 2]]| {
            fitter
                .fit_units(points, su, &[], History::NONE)
                .ok()
                .map(|f| [f.params.au[l], f.params.au[r]])
        };
        let rest: Vec<[f32; 2]> = frames.iter().filter_map(|f| sides(f)).collect();
        let shut: Vec<[f32; 2]> = frames
            .iter()
            .filter_map(|f| sides(&with_eyes_shut(f, SHUT_READING)))
            .collect();
        let median = |v: &[[f32; 2]], k: usize| {
            let mut s: Vec<f32> = v.iter().map(|p| p[k]).collect();
            s.sort_by(f32::total_cmp);
            s.get(s.len() / 2).copied()
        };
        let mut out = EyeClosure::default();
        for k in 0..2 {
            out.rest[k] = median(&rest, k)?.clamp(-MAX_EYE_REST, MAX_EYE_REST);
            out.shut[k] = median(&shut, k)?.clamp(out.rest[k] + MIN_EYE_SPAN, 1.0);
        }
        Some(out)
    }

    /// The fitted units `au` with each eye's closure side measured from rest to shut
    /// (at most 1).
    pub fn apply(&self, fitter: &CandideFitter, au: &mut [f32]) {
        let Some((l, r)) = fitter.eyes_closed_sides else {
            return;
        };
        for (k, i) in [l, r].into_iter().enumerate() {
            if let Some(v) = au.get_mut(i) {
                *v = self.measure(*v, k);
            }
        }
    }

    /// Eye `k`'s (0: the person's left) fitted closure side `v` measured from rest to shut.
    pub fn measure(&self, v: f32, k: usize) -> f32 {
        let (rest, shut) = (self.rest[k], self.shut[k]);
        ((v - rest) / (shut - rest).max(MIN_EYE_SPAN)).min(1.0)
    }
}
