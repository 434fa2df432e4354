//! The least-squares problems the fitter solves: one frame (pose, AUs, SUs; landmark
//! residuals, the jaw's distance to the projected outline, the priors)
//! and the joint SU problem over several frames of a calibration.

use glam::Vec3;
use nalgebra::{DMatrix, DVector};

use super::camera::{proj, project, rot};
use super::lm::Residuals;
use super::{CandideFitter, JAW_WEIGHT, POSE_LEN};
use crate::asm::JAW_POINTS;
use crate::candide::Params;

/// A vertex blend's neutral position and its delta per unit (AUs then SUs).
#[derive(Debug, Clone)]
pub(super) struct Site {
    pub(super) base: Vec3,
    pub(super) deltas: Vec<Vec3>,
}

/// Which parameters one solve moves: pose always, some AUs, some SUs.
pub(super) struct Problem<'a> {
    pub(super) f: &'a CandideFitter,
    pub(super) obs: &'a [[f64; 2]],
    /// Parameter vector layout: pose (6), the active AUs, the active SUs.
    pub(super) aus: &'a [usize],
    pub(super) sus: &'a [usize],
    /// Full AU and SU values for units not in the solve.
    pub(super) fixed_au: &'a [f64],
    pub(super) fixed_su: &'a [f64],
    pub(super) inv_scale: f64,
    pub(super) au_prior: f64,
    pub(super) su_prior: f64,
    pub(super) side_prior: f64,
}

impl Problem<'_> {
    pub(super) fn n(&self) -> usize {
        POSE_LEN + self.aus.len() + self.sus.len()
    }

    /// The split AUs whose two sides are both in the solve, as their positions in `aus`.
    fn active_side_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let at = |u: usize| self.aus.iter().position(|&a| a == u);
        self.f
            .side_pairs
            .iter()
            .filter_map(move |&(l, r)| Some((at(l)?, at(r)?)))
    }

    /// Site positions (pre-pose) for `theta`, and the image projections.
    pub(super) fn sites(&self, theta: &DVector<f64>) -> Vec<[f64; 3]> {
        let f = self.f;
        let mut au = self.fixed_au.to_vec();
        let mut su = self.fixed_su.to_vec();
        for (k, &i) in self.aus.iter().enumerate() {
            au[i] = theta[POSE_LEN + k];
        }
        for (k, &i) in self.sus.iter().enumerate() {
            su[i] = theta[POSE_LEN + self.aus.len() + k];
        }
        f.sites
            .iter()
            .map(|s| {
                let mut p = s.base;
                for (i, &w) in au.iter().enumerate() {
                    if w != 0.0 {
                        p += s.deltas[i] * w as f32;
                    }
                }
                for (i, &w) in su.iter().enumerate() {
                    if w != 0.0 {
                        p += s.deltas[f.n_au + i] * w as f32;
                    }
                }
                [p.x as f64, p.y as f64, p.z as f64]
            })
            .collect()
    }
}

impl Residuals for Problem<'_> {
    fn residual_count(&self) -> usize {
        let fixed = 2 * self.f.fixed_landmarks.len() + JAW_POINTS;
        let priors = self.aus.len() + self.sus.len() + self.active_side_pairs().count();
        fixed + priors
    }

    fn evaluate(&self, theta: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) {
        let f = self.f;
        let n = self.n();
        let [rm, drx, dry, drz] = rot(theta[0], theta[1], theta[2]);
        let s = theta[3];
        let pts = self.sites(theta);
        let q = project(theta, &pts);
        // Jacobian rows of a site's projection: 2 × n.
        let site_jac = |i: usize, out: &mut [[f64; 2]]| {
            let p = pts[i];
            let a = proj(&drx, p);
            let b = proj(&dry, p);
            let c = proj(&drz, p);
            let v = proj(&rm, p);
            out[0] = [s * a[0], s * a[1]];
            out[1] = [s * b[0], s * b[1]];
            out[2] = [s * c[0], s * c[1]];
            out[3] = v;
            out[4] = [1.0, 0.0];
            out[5] = [0.0, 1.0];
            let units = self
                .aus
                .iter()
                .copied()
                .chain(self.sus.iter().map(|&i| f.n_au + i));
            for (k, u) in units.enumerate() {
                let d = f.sites[i].deltas[u];
                let dv = proj(&rm, [d.x as f64, d.y as f64, d.z as f64]);
                out[POSE_LEN + k] = [s * dv[0], s * dv[1]];
            }
        };
        let mut jac = jac;
        if let Some(j) = jac.as_deref_mut() {
            j.fill(0.0);
        }
        let mut row = 0;
        let mut buf = vec![[0.0f64; 2]; n];
        for (k, &lm) in f.fixed_landmarks.iter().enumerate() {
            let w = f.fixed_weights[k].sqrt() * self.inv_scale;
            r[row] = w * (q[k][0] - self.obs[lm][0]);
            r[row + 1] = w * (q[k][1] - self.obs[lm][1]);
            if let Some(j) = jac.as_deref_mut() {
                site_jac(k, &mut buf);
                for (c, d) in buf.iter().enumerate() {
                    j[(row, c)] = w * d[0];
                    j[(row + 1, c)] = w * d[1];
                }
            }
            row += 2;
        }
        // Jaw landmarks: normal distance to the nearest outline segment.
        let first = f.fixed_landmarks.len();
        let w = (JAW_WEIGHT as f64).sqrt() * self.inv_scale;
        let mut buf_b = vec![[0.0f64; 2]; n];
        for lm in 0..JAW_POINTS {
            let o = self.obs[lm];
            let (seg, t, normal) = nearest_segment(&q[first..], o);
            let (a, b) = (first + seg, first + seg + 1);
            let m = [
                q[a][0] + t * (q[b][0] - q[a][0]),
                q[a][1] + t * (q[b][1] - q[a][1]),
            ];
            r[row] = w * (normal[0] * (m[0] - o[0]) + normal[1] * (m[1] - o[1]));
            if let Some(j) = jac.as_deref_mut() {
                // r = n·(m − o) = n·(a − o), since n ⟂ b − a. With d = b − a, L = |d|,
                // d̂ = d/L and n = perp(d̂): ∂n = (perp(∂d) − n (d̂·∂d))/L, so
                // ∂r = n·∂a + ∂n·(a − o). While o projects inside the segment this equals
                // n·((1 − t)∂a + t∂b) (m − o lies along n, and ∂n ⟂ n); where t is
                // clamped at an end it does not, and the normal's turn counts.
                site_jac(a, &mut buf);
                site_jac(b, &mut buf_b);
                let d = [q[b][0] - q[a][0], q[b][1] - q[a][1]];
                let len = d[0].hypot(d[1]).max(1e-12);
                let dh = [d[0] / len, d[1] / len];
                let ao = [q[a][0] - o[0], q[a][1] - o[1]];
                for c in 0..n {
                    let da = buf[c];
                    let dd = [buf_b[c][0] - da[0], buf_b[c][1] - da[1]];
                    let along = dh[0] * dd[0] + dh[1] * dd[1];
                    let dn = [
                        (-dd[1] - normal[0] * along) / len,
                        (dd[0] - normal[1] * along) / len,
                    ];
                    j[(row, c)] =
                        w * (normal[0] * da[0] + normal[1] * da[1] + dn[0] * ao[0] + dn[1] * ao[1]);
                }
            }
            row += 1;
        }
        // Pulls toward neutral.
        for k in 0..self.aus.len() + self.sus.len() {
            let lam = if k < self.aus.len() {
                self.au_prior * self.f.au_prior_scale[self.aus[k]]
            } else {
                self.su_prior
            };
            let w = lam.sqrt();
            r[row] = w * theta[POSE_LEN + k];
            if let Some(j) = jac.as_deref_mut() {
                j[(row, POSE_LEN + k)] = w;
            }
            row += 1;
        }
        // Pulls of each side toward the other.
        let w = self.side_prior.sqrt();
        for (l, rt) in self.active_side_pairs() {
            r[row] = w * (theta[POSE_LEN + l] - theta[POSE_LEN + rt]);
            if let Some(j) = jac.as_deref_mut() {
                j[(row, POSE_LEN + l)] = w;
                j[(row, POSE_LEN + rt)] = -w;
            }
            row += 1;
        }
        debug_assert_eq!(row, r.len());
    }

    fn clamp(&self, theta: &mut DVector<f64>) {
        theta[0] = theta[0].clamp(-1.3, 1.3);
        theta[1] = theta[1].clamp(-1.3, 1.3);
        theta[2] = theta[2].clamp(-std::f64::consts::PI, std::f64::consts::PI);
        theta[3] = theta[3].max(1e-3);
        for (k, &i) in self.aus.iter().enumerate() {
            let (lo, hi) = self.f.au_bounds[i];
            theta[POSE_LEN + k] = theta[POSE_LEN + k].clamp(lo, hi);
        }
        for k in 0..self.sus.len() {
            let i = POSE_LEN + self.aus.len() + k;
            theta[i] = theta[i].clamp(-1.0, 1.0);
        }
    }
}

/// The SUs alone, over several frames whose pose and AUs are held.
pub(super) struct JointSuProblem<'a> {
    pub(super) fitter: &'a CandideFitter,
    pub(super) frames: &'a [Vec<[f64; 2]>],
    pub(super) params: &'a [Params],
    pub(super) aus: &'a [usize],
    pub(super) sus: &'a [usize],
}

impl JointSuProblem<'_> {
    pub(super) fn frame_problem<'b>(
        &'b self,
        k: usize,
        zero_au: &'b [f64],
        zero_su: &'b [f64],
    ) -> Problem<'b> {
        Problem {
            f: self.fitter,
            obs: &self.frames[k],
            aus: self.aus,
            sus: self.sus,
            fixed_au: zero_au,
            fixed_su: zero_su,
            inv_scale: 1.0 / (self.params[k].pose.scale as f64).max(1e-3),
            au_prior: self.fitter.settings.au_prior,
            // Each frame carries its share of the SU prior.
            su_prior: self.fitter.settings.su_prior / self.frames.len() as f64,
            side_prior: self.fitter.settings.side_prior,
        }
    }
}

impl Residuals for JointSuProblem<'_> {
    fn residual_count(&self) -> usize {
        let zero_au = vec![0.0; self.fitter.n_au];
        let zero_su = vec![0.0; self.fitter.n_su];
        self.frame_problem(0, &zero_au, &zero_su).residual_count() * self.frames.len()
    }

    fn evaluate(&self, theta: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) {
        let zero_au = vec![0.0; self.fitter.n_au];
        let zero_su = vec![0.0; self.fitter.n_su];
        let mut jac = jac;
        let mut row = 0;
        let first_su = POSE_LEN + self.aus.len();
        for k in 0..self.frames.len() {
            let prob = self.frame_problem(k, &zero_au, &zero_su);
            let mut full = self.fitter.pack(&self.params[k], self.aus, self.sus);
            for (i, v) in theta.iter().enumerate() {
                full[first_su + i] = *v;
            }
            let m = prob.residual_count();
            let mut rk = DVector::zeros(m);
            match jac.as_deref_mut() {
                Some(j) => {
                    let mut jk = DMatrix::zeros(m, full.len());
                    prob.evaluate(&full, &mut rk, Some(&mut jk));
                    j.view_mut((row, 0), (m, theta.len()))
                        .copy_from(&jk.view((0, first_su), (m, theta.len())));
                }
                None => prob.evaluate(&full, &mut rk, None),
            }
            r.rows_mut(row, m).copy_from(&rk);
            row += m;
        }
    }

    fn clamp(&self, theta: &mut DVector<f64>) {
        for v in theta.iter_mut() {
            *v = v.clamp(-1.0, 1.0);
        }
    }
}

/// The outline segment nearest to `o`: its index, the position `t ∈ [0, 1]` along it and
/// its unit normal.
pub(super) fn nearest_segment(q: &[[f64; 2]], o: [f64; 2]) -> (usize, f64, [f64; 2]) {
    let mut best = (f64::INFINITY, 0, 0.0, [0.0, 1.0]);
    for i in 0..q.len() - 1 {
        let (a, b) = (q[i], q[i + 1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let len2 = (d[0] * d[0] + d[1] * d[1]).max(1e-12);
        let t = (((o[0] - a[0]) * d[0] + (o[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0);
        let m = [a[0] + t * d[0], a[1] + t * d[1]];
        let dist = (m[0] - o[0]).hypot(m[1] - o[1]);
        if dist < best.0 {
            let len = len2.sqrt();
            best = (dist, i, t, [-d[1] / len, d[0] / len]);
        }
    }
    (best.1, best.2, best.3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candide::CandideModel;
    use crate::fit::FitSettings;

    /// The analytic Jacobian against central differences of the residuals, column by
    /// column; the largest difference relative to the column's largest value. The step
    /// is 10⁻³ of each value: the sites are summed in `f32`, whose rounding (10⁻⁷)
    /// would swamp a smaller step's difference.
    fn worst_column_error(p: &impl Residuals, theta: &DVector<f64>) -> (usize, f64) {
        let m = p.residual_count();
        let mut r = DVector::zeros(m);
        let mut jac = DMatrix::zeros(m, theta.len());
        p.evaluate(theta, &mut r, Some(&mut jac));
        let mut worst = (0, 0.0);
        for c in 0..theta.len() {
            let h = 1e-3 * (1.0 + theta[c].abs());
            let (mut hi, mut lo) = (theta.clone(), theta.clone());
            hi[c] += h;
            lo[c] -= h;
            let (mut rh, mut rl) = (DVector::zeros(m), DVector::zeros(m));
            p.evaluate(&hi, &mut rh, None);
            p.evaluate(&lo, &mut rl, None);
            let numeric = (rh - rl) / (2.0 * h);
            let analytic = jac.column(c);
            let err = (&numeric - analytic).amax() / analytic.amax().max(1e-9);
            if err > worst.1 {
                worst = (c, err);
            }
        }
        worst
    }

    /// A fitter, a pose with every angle turned, AUs and SUs off zero, and observations
    /// near the projection: jaw points beside the outline, some beyond its ends (where
    /// the nearest segment's end, not its inside, is nearest).
    fn setup() -> (CandideFitter, Vec<[f64; 2]>, DVector<f64>, Vec<usize>) {
        let dirs = crate::data::DataDirs::new(None);
        let model = CandideModel::load(&dirs.candide().expect("the CANDIDE-3 model"))
            .expect("CANDIDE-3 loads");
        let f = CandideFitter::new(&model, FitSettings::new(&model));
        let sus = vec![0, 2, 5];
        let n = POSE_LEN + f.settings.driven_aus.len() + sus.len();
        let mut theta = DVector::from_fn(n, |i, _| 0.13 + 0.07 * ((i * 7) % 5) as f64);
        theta[0] = 0.21;
        theta[1] = -0.34;
        theta[2] = 0.12;
        theta[3] = 140.0;
        theta[4] = 320.0;
        theta[5] = 240.0;
        let zero_au = vec![0.0; f.n_au];
        let zero_su = vec![0.0; f.n_su];
        let q = {
            let p = problem(&f, &[], &sus, &zero_au, &zero_su);
            project(&theta, &p.sites(&theta))
        };
        let mut obs = vec![[300.0, 250.0]; 68];
        for (k, &lm) in f.fixed_landmarks.iter().enumerate() {
            obs[lm] = [
                q[k][0] + 3.0 * (k as f64).sin(),
                q[k][1] - 2.0 * (k as f64).cos(),
            ];
        }
        let first = f.fixed_landmarks.len();
        let jaw = &q[first..];
        for (lm, o) in obs.iter_mut().take(JAW_POINTS).enumerate() {
            let i = lm * (jaw.len() - 1) / (JAW_POINTS - 1);
            let off = if lm % 4 == 0 { 25.0 } else { 4.0 };
            *o = [jaw[i][0] + off, jaw[i][1] + 0.5 * off];
        }
        (f, obs, theta, sus)
    }

    fn problem<'a>(
        f: &'a CandideFitter,
        obs: &'a [[f64; 2]],
        sus: &'a [usize],
        fixed_au: &'a [f64],
        fixed_su: &'a [f64],
    ) -> Problem<'a> {
        Problem {
            f,
            obs,
            aus: &f.settings.driven_aus,
            sus,
            fixed_au,
            fixed_su,
            inv_scale: 1.0 / 140.0,
            au_prior: 0.3,
            su_prior: 0.2,
            side_prior: 0.4,
        }
    }

    #[test]
    fn the_frame_jacobian_matches_finite_differences() {
        let (f, obs, theta, sus) = setup();
        let (zero_au, zero_su) = (vec![0.0; f.n_au], vec![0.0; f.n_su]);
        let p = problem(&f, &obs, &sus, &zero_au, &zero_su);
        // Some jaw points must lie beyond their segment's end for the test to see the
        // normal's turn.
        let first = f.fixed_landmarks.len();
        let q = project(&theta, &p.sites(&theta));
        let clamped = (0..JAW_POINTS)
            .filter(|&lm| {
                let t = nearest_segment(&q[first..], obs[lm]).1;
                t == 0.0 || t == 1.0
            })
            .count();
        assert!(clamped > 0, "no jaw point lies beyond a segment's end");
        let (c, err) = worst_column_error(&p, &theta);
        assert!(err < 1e-3, "column {c} of the Jacobian is off by {err:.2e}");
    }

    #[test]
    fn the_joint_su_jacobian_matches_finite_differences() {
        let (f, obs, theta, sus) = setup();
        let mut params = Vec::new();
        let mut frames = Vec::new();
        for k in 0..3 {
            let mut p = crate::candide::Params {
                pose: Default::default(),
                au: vec![0.05; f.n_au],
                su: vec![0.0; f.n_su],
            };
            p.pose.rotation = glam::Vec3::new(0.1 * k as f32, -0.2, 0.05);
            p.pose.scale = 140.0;
            p.pose.translation = glam::Vec3::new(320.0, 240.0, 0.0);
            params.push(p);
            frames.push(
                obs.iter()
                    .map(|o| [o[0] + k as f64, o[1]])
                    .collect::<Vec<_>>(),
            );
        }
        let joint = JointSuProblem {
            fitter: &f,
            frames: &frames,
            params: &params,
            aus: &f.settings.driven_aus,
            sus: &sus,
        };
        let su = theta.rows(theta.len() - sus.len(), sus.len()).into_owned();
        let (c, err) = worst_column_error(&joint, &su);
        assert!(
            err < 1e-3,
            "SU column {c} of the Jacobian is off by {err:.2e}"
        );
    }
}
