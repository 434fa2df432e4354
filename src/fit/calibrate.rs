//! SU calibration: one person's shape estimated jointly over several neutral frames.

use nalgebra::DVector;

use super::fitter::check;
use super::lm::solve;
use super::problem::JointSuProblem;
use super::{CandideFitter, FitError, History};
use crate::candide::Params;

impl CandideFitter {
    /// Estimates the SUs `sus` jointly over several frames of one person's neutral face:
    /// alternately fits every frame's pose with the SUs held, then the SUs with every
    /// frame's pose held (one least-squares problem over all frames), four rounds. The
    /// AUs stay at 0 (the face is neutral; a free "Lip stretcher" would take the place of
    /// "Mouth width"). Returns the full SU vector.
    pub fn calibrate(&self, frames: &[Vec<[f64; 2]>], sus: &[usize]) -> Result<Vec<f32>, FitError> {
        for f in frames {
            check(f)?;
        }
        if !self.settings.driven_aus.is_empty() {
            let mut pose_only = self.clone();
            pose_only.settings.driven_aus.clear();
            return pose_only.calibrate(frames, sus);
        }
        let mut su = vec![0f32; self.n_su];
        if frames.is_empty() {
            return Ok(su);
        }
        let aus = &self.settings.driven_aus;
        let mut per_frame: Vec<Params> = Vec::with_capacity(frames.len());
        for f in frames {
            per_frame.push(self.fit(f, &su, History::NONE)?.params);
        }
        for _ in 0..4 {
            let joint = JointSuProblem {
                fitter: self,
                frames,
                params: &per_frame,
                aus,
                sus,
            };
            let mut theta = DVector::from_iterator(sus.len(), sus.iter().map(|&i| su[i] as f64));
            solve(&joint, &mut theta, &self.settings.lm);
            for (k, &i) in sus.iter().enumerate() {
                su[i] = theta[k] as f32;
            }
            for (p, f) in per_frame.iter_mut().zip(frames) {
                let warm = p.clone();
                *p = self.fit(f, &su, History::after(&warm))?.params;
            }
        }
        Ok(su)
    }
}
