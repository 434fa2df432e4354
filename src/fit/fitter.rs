//! The CANDIDE-3 fitter: pose, AUs and SUs from 68 image points by Levenberg–Marquardt
//! with an analytic Jacobian.
//!
//! **Camera** (weak perspective, shared by the fitter, the overlay and `fit --draw`): a
//! model point `p` (CANDIDE units, y up) deformed by the units and turned by
//! `R = Rz·Ry·Rx` lands at image pixel `u = tx + s·(R p)ₓ`, `v = ty − s·(R p)ᵧ`. In the
//! params JSON, `pose.scale` is `s` (pixels per model unit) and `pose.translation` is
//! `[tx, ty, 0]` (0-based pixels, y down). A face far from the camera compared with its
//! depth (≈ 0.3 units) is what this model assumes; a webcam at arm's length is.
//!
//! **Energy**: `Σ wⱼ |q̂ⱼ(θ) − qⱼ|² / s₀²` over the fixed landmarks, plus the squared
//! normal distance of each jaw landmark to the projected outline, plus
//! `λ_n Σ aᵢ²` (AUs toward neutral), `λ_s Σ σᵢ²` (SUs toward the mean face) and, when a
//! previous frame is given, `λ_t Σ ((θᵢ − θ̃ᵢ)/ρᵢ)²` with `θ̃` the previous parameters
//! (or the prediction from the last two) and `ρᵢ` each parameter's natural scale.
//! Dividing by the face scale `s₀` makes every weight independent of the face's size.
//!
//! The deformation is linear in the units, so `∂q̂/∂aᵢ = s·P·R·Δᵢ`; the pose terms
//! differentiate `R` factor by factor.

use glam::Vec3;
use nalgebra::{DMatrix, DVector};

use super::correspond::{FIXED_POINTS, JAW_CONTOUR, JAW_WEIGHT};
use super::lm::{solve, LmReport, LmSettings, Residuals};
use crate::asm::align;
use crate::candide::{CandideModel, DeformBasis, Params, Pose};

/// Number of pose parameters: `rx, ry, rz, s, tx, ty`.
pub const POSE_LEN: usize = 6;

/// Why a fit could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("expected 68 landmarks, got {0}")]
    PointCount(usize),
    #[error("landmark {0} is not a finite number")]
    NotFinite(usize),
    #[error("the landmarks span {0:.2} pixels: too small a face to fit")]
    Degenerate(f64),
}

/// Settings of the fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitSettings {
    /// Indices of the AUs the fit drives (the others stay at 0).
    pub driven_aus: Vec<usize>,
    /// Weight of the pull of AUs toward 0.
    pub au_prior: f64,
    /// Weight of the pull of SUs toward 0.
    pub su_prior: f64,
    /// Weight of the pull toward the previous frame (or its prediction).
    pub temporal: f64,
    /// Predict from the last two frames (constant velocity) instead of holding the last.
    pub predict: bool,
    pub lm: LmSettings,
}

/// One frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    pub params: Params,
    /// The 68 model points in the image (jaw: where the outline meets each landmark).
    pub model_points: Vec<[f64; 2]>,
    /// Mean distance from landmark to model point, pixels.
    pub residual_px: f64,
    /// The same over the outer-eye-corner distance of the landmarks.
    pub residual: f64,
    pub report: LmReport,
}

/// A vertex blend's neutral position and its delta per unit (AUs then SUs).
#[derive(Debug, Clone)]
struct Site {
    base: Vec3,
    deltas: Vec<Vec3>,
}

/// The fitter for one model.
#[derive(Debug, Clone)]
pub struct CandideFitter {
    pub settings: FitSettings,
    pub n_au: usize,
    pub n_su: usize,
    au_bounds: Vec<(f64, f64)>,
    /// `FIXED_POINTS` in order, then the jaw contour vertices.
    sites: Vec<Site>,
    fixed_landmarks: Vec<usize>,
    fixed_weights: Vec<f64>,
}

/// The AU ranges: 0 … 1.2 for the jaw drop, −1 … 1 otherwise (a negative brow raiser is
/// a lowered brow; a negative "Eyes closed" a wide-open eye).
fn au_bound(name: &str) -> (f64, f64) {
    match name.to_ascii_lowercase().as_str() {
        "jaw drop" => (-0.1, 1.2),
        "eyes closed" => (-0.6, 1.2),
        _ => (-1.0, 1.0),
    }
}

/// The AUs driven by default: those that 68 points with 1 px of noise on a 200 px/unit
/// face tell apart within 0.05 (measured by `tests/fit.rs`). The nose wrinkler, the
/// jaw's side and depth pushes, the lip presser, the lid tightener and the upper lid
/// raiser move too few landmarks, or the same ones as a driven AU, to be told apart;
/// a raised upper lid shows as a negative "Eyes closed".
pub const DEFAULT_DRIVEN_AUS: [&str; 8] = [
    "Jaw drop",
    "Upper lip raiser",
    "Lip stretcher",
    "Lip corner depressor",
    "Outer brow raiser",
    "Inner brows raiser",
    "Brow lowerer",
    "Eyes closed",
];

/// Indices of [`DEFAULT_DRIVEN_AUS`] in `model`.
pub fn default_driven_aus(model: &CandideModel) -> Vec<usize> {
    DEFAULT_DRIVEN_AUS
        .iter()
        .filter_map(|n| model.au_index(n))
        .collect()
}

impl FitSettings {
    pub fn new(model: &CandideModel) -> Self {
        FitSettings {
            driven_aus: default_driven_aus(model),
            au_prior: 1e-5,
            su_prior: 3e-3,
            temporal: 0.0,
            predict: false,
            lm: LmSettings::default(),
        }
    }

    /// The settings of a video tracker: warm-started from the previous frame but with no
    /// pull toward it, so a frame's parameters are what its points say (the tracker
    /// smooths the points instead; a pull of 0.3 held the jaw drop still while the
    /// mouth opened and closed).
    pub fn tracking(model: &CandideModel) -> Self {
        FitSettings {
            temporal: 0.0,
            predict: false,
            ..FitSettings::new(model)
        }
    }
}

/// Which parameters one solve moves: pose always, some AUs, some SUs.
struct Problem<'a> {
    f: &'a CandideFitter,
    obs: &'a [[f64; 2]],
    /// Parameter vector layout: pose (6), the active AUs, the active SUs.
    aus: &'a [usize],
    sus: &'a [usize],
    /// Full AU and SU values for units not in the solve.
    fixed_au: &'a [f64],
    fixed_su: &'a [f64],
    inv_scale: f64,
    /// Temporal target and its weights (`√λ/ρ`), full layout; `None` for no prior.
    temporal: Option<(&'a DVector<f64>, &'a DVector<f64>)>,
    au_prior: f64,
    su_prior: f64,
}

fn rot(rx: f64, ry: f64, rz: f64) -> [[f64; 9]; 4] {
    let (sx, cx) = rx.sin_cos();
    let (sy, cy) = ry.sin_cos();
    let (sz, cz) = rz.sin_cos();
    let rxm = [1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx];
    let rym = [cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy];
    let rzm = [cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0];
    let drx = [0.0, 0.0, 0.0, 0.0, -sx, -cx, 0.0, cx, -sx];
    let dry = [-sy, 0.0, cy, 0.0, 0.0, 0.0, -cy, 0.0, -sy];
    let drz = [-sz, -cz, 0.0, cz, -sz, 0.0, 0.0, 0.0, 0.0];
    let mul = |a: &[f64; 9], b: &[f64; 9]| {
        let mut o = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                o[i * 3 + j] = (0..3).map(|k| a[i * 3 + k] * b[k * 3 + j]).sum();
            }
        }
        o
    };
    [
        mul(&rzm, &mul(&rym, &rxm)),
        mul(&rzm, &mul(&rym, &drx)),
        mul(&rzm, &mul(&dry, &rxm)),
        mul(&drz, &mul(&rym, &rxm)),
    ]
}

/// `[rx, ry, rz, s, tx, ty]` of a parameter set.
fn pose_theta(p: &Params) -> [f64; POSE_LEN] {
    let (r, t) = (p.pose.rotation, p.pose.translation);
    [
        r.x as f64,
        r.y as f64,
        r.z as f64,
        p.pose.scale as f64,
        t.x as f64,
        t.y as f64,
    ]
}

/// Image positions of pre-pose points under the pose in `theta[..6]`.
fn project(theta: &DVector<f64>, pts: &[[f64; 3]]) -> Vec<[f64; 2]> {
    let [rm, ..] = rot(theta[0], theta[1], theta[2]);
    pts.iter()
        .map(|&p| {
            let v = proj(&rm, p);
            [theta[4] + theta[3] * v[0], theta[5] + theta[3] * v[1]]
        })
        .collect()
}

/// The first two rows of `R·p` with the image's y flip: `(Rp)ₓ, −(Rp)ᵧ`.
#[inline]
fn proj(r: &[f64; 9], p: [f64; 3]) -> [f64; 2] {
    [
        r[0] * p[0] + r[1] * p[1] + r[2] * p[2],
        -(r[3] * p[0] + r[4] * p[1] + r[5] * p[2]),
    ]
}

impl Problem<'_> {
    fn n(&self) -> usize {
        POSE_LEN + self.aus.len() + self.sus.len()
    }

    /// Site positions (pre-pose) for `theta`, and the image projections.
    fn sites(&self, theta: &DVector<f64>) -> Vec<[f64; 3]> {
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
        let fixed = 2 * self.f.fixed_landmarks.len() + 17;
        let priors = self.aus.len() + self.sus.len();
        fixed + priors + if self.temporal.is_some() { self.n() } else { 0 }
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
        for lm in 0..17 {
            let o = self.obs[lm];
            let (seg, t, normal) = nearest_segment(&q[first..], o);
            let (a, b) = (first + seg, first + seg + 1);
            let m = [
                q[a][0] + t * (q[b][0] - q[a][0]),
                q[a][1] + t * (q[b][1] - q[a][1]),
            ];
            r[row] = w * (normal[0] * (m[0] - o[0]) + normal[1] * (m[1] - o[1]));
            if let Some(j) = jac.as_deref_mut() {
                site_jac(a, &mut buf);
                site_jac(b, &mut buf_b);
                for c in 0..n {
                    let d0 = (1.0 - t) * buf[c][0] + t * buf_b[c][0];
                    let d1 = (1.0 - t) * buf[c][1] + t * buf_b[c][1];
                    j[(row, c)] = w * (normal[0] * d0 + normal[1] * d1);
                }
            }
            row += 1;
        }
        // Pulls toward neutral.
        for k in 0..self.aus.len() + self.sus.len() {
            let lam = if k < self.aus.len() {
                self.au_prior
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
        if let Some((target, weights)) = self.temporal {
            for c in 0..n {
                r[row] = weights[c] * (theta[c] - target[c]);
                if let Some(j) = jac.as_deref_mut() {
                    j[(row, c)] = weights[c];
                }
                row += 1;
            }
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
struct JointSuProblem<'a> {
    fitter: &'a CandideFitter,
    frames: &'a [Vec<[f64; 2]>],
    params: &'a [Params],
    aus: &'a [usize],
    sus: &'a [usize],
}

impl JointSuProblem<'_> {
    fn frame_problem<'b>(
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
            temporal: None,
            au_prior: self.fitter.settings.au_prior,
            // Each frame carries its share of the SU prior.
            su_prior: self.fitter.settings.su_prior / self.frames.len() as f64,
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
fn nearest_segment(q: &[[f64; 2]], o: [f64; 2]) -> (usize, f64, [f64; 2]) {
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

fn check(points: &[[f64; 2]]) -> Result<f64, FitError> {
    if points.len() != 68 {
        return Err(FitError::PointCount(points.len()));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(FitError::NotFinite(i));
    }
    let (l, r) = crate::asm::OUTER_EYE_CORNERS;
    let iod = (points[l][0] - points[r][0]).hypot(points[l][1] - points[r][1]);
    let (lo, hi) = crate::asm::bounds(points);
    let span = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    if span < 8.0 || iod < 2.0 {
        return Err(FitError::Degenerate(span));
    }
    Ok(iod)
}

impl CandideFitter {
    pub fn new(model: &CandideModel, settings: FitSettings) -> CandideFitter {
        let basis = DeformBasis::from_model(model);
        let site = |blend: &[(u32, f32)]| {
            let mut base = Vec3::ZERO;
            let mut deltas = vec![Vec3::ZERO; basis.n_units()];
            for &(v, w) in blend {
                base += basis.base[v as usize] * w;
                for (u, d) in deltas.iter_mut().enumerate() {
                    *d += basis.delta(u, v as usize) * w;
                }
            }
            Site { base, deltas }
        };
        let mut sites: Vec<Site> = FIXED_POINTS.iter().map(|p| site(p.blend)).collect();
        sites.extend(JAW_CONTOUR.iter().map(|&v| site(&[(v, 1.0)])));
        CandideFitter {
            settings,
            n_au: basis.n_au,
            n_su: basis.n_su,
            au_bounds: model.aus.iter().map(|u| au_bound(&u.name)).collect(),
            sites,
            fixed_landmarks: FIXED_POINTS.iter().map(|p| p.landmark).collect(),
            fixed_weights: FIXED_POINTS.iter().map(|p| p.weight as f64).collect(),
        }
    }

    /// A starting pose from a similarity between the frontal model and the points.
    pub fn initial_pose(&self, points: &[[f64; 2]]) -> [f64; POSE_LEN] {
        let model: Vec<[f64; 2]> = self
            .fixed_landmarks
            .iter()
            .enumerate()
            .map(|(k, _)| [self.sites[k].base.x as f64, -self.sites[k].base.y as f64])
            .collect();
        let obs: Vec<[f64; 2]> = self.fixed_landmarks.iter().map(|&l| points[l]).collect();
        let t = align(&model, &obs);
        [0.0, 0.0, (-t.b).atan2(t.a), t.scale(), t.t[0], t.t[1]]
    }

    /// Fits pose and the driven AUs with the SUs held at `su`; `previous` (and the frame
    /// before it, for prediction) warm-starts the solve and feeds the temporal prior.
    pub fn fit(
        &self,
        points: &[[f64; 2]],
        su: &[f32],
        previous: Option<&Params>,
        before_previous: Option<&Params>,
    ) -> Result<FitResult, FitError> {
        self.fit_units(points, su, &[], previous, before_previous)
    }

    /// Fits pose, the driven AUs and the SUs `free_sus` (the others held at `su`).
    pub fn fit_units(
        &self,
        points: &[[f64; 2]],
        su: &[f32],
        free_sus: &[usize],
        previous: Option<&Params>,
        before_previous: Option<&Params>,
    ) -> Result<FitResult, FitError> {
        let iod = check(points)?;
        let aus = &self.settings.driven_aus;
        let n = POSE_LEN + aus.len() + free_sus.len();
        let fixed_au = vec![0.0; self.n_au];
        let mut fixed_su: Vec<f64> = (0..self.n_su)
            .map(|i| su.get(i).copied().unwrap_or(0.0) as f64)
            .collect();
        for &i in free_sus {
            fixed_su[i] = 0.0;
        }
        let mut theta = DVector::zeros(n);
        match previous {
            Some(p) => {
                let v = self.pack(p, aus, free_sus);
                theta.copy_from(&v);
            }
            None => {
                let pose = self.initial_pose(points);
                for (i, v) in pose.iter().enumerate() {
                    theta[i] = *v;
                }
                for (k, &i) in free_sus.iter().enumerate() {
                    theta[POSE_LEN + aus.len() + k] = su.get(i).copied().unwrap_or(0.0) as f64;
                }
            }
        }
        let s0 = theta[3].max(1e-3);
        let temporal = match previous {
            Some(p) if self.settings.temporal > 0.0 => {
                let last = self.pack(p, aus, free_sus);
                let target = match (self.settings.predict, before_previous) {
                    (true, Some(b)) => {
                        let older = self.pack(b, aus, free_sus);
                        &last * 2.0 - older
                    }
                    _ => last,
                };
                let w = self.settings.temporal.sqrt();
                let weights = DVector::from_fn(n, |i, _| {
                    w / match i {
                        0..=2 => 0.05,
                        3 => 0.02 * s0,
                        4 | 5 => 0.02 * s0,
                        _ => 0.05,
                    }
                });
                Some((target, weights))
            }
            _ => None,
        };
        let problem = Problem {
            f: self,
            obs: points,
            aus,
            sus: free_sus,
            fixed_au: &fixed_au,
            fixed_su: &fixed_su,
            inv_scale: 1.0 / s0,
            temporal: temporal.as_ref().map(|(t, w)| (t, w)),
            au_prior: self.settings.au_prior,
            su_prior: self.settings.su_prior,
        };
        let report = solve(&problem, &mut theta, &self.settings.lm);
        let mut params = Params {
            pose: Pose {
                rotation: Vec3::new(theta[0] as f32, theta[1] as f32, theta[2] as f32),
                translation: Vec3::new(theta[4] as f32, theta[5] as f32, 0.0),
                scale: theta[3] as f32,
            },
            au: vec![0.0; self.n_au],
            su: fixed_su.iter().map(|&v| v as f32).collect(),
        };
        for (k, &i) in aus.iter().enumerate() {
            params.au[i] = theta[POSE_LEN + k] as f32;
        }
        for (k, &i) in free_sus.iter().enumerate() {
            params.su[i] = theta[POSE_LEN + aus.len() + k] as f32;
        }
        let model_points = self.model_points(&problem, &theta, points);
        let residual_px = model_points
            .iter()
            .zip(points)
            .map(|(m, o)| (m[0] - o[0]).hypot(m[1] - o[1]))
            .sum::<f64>()
            / 68.0;
        Ok(FitResult {
            params,
            model_points,
            residual_px,
            residual: residual_px / iod,
            report,
        })
    }

    fn pack(&self, p: &Params, aus: &[usize], sus: &[usize]) -> DVector<f64> {
        let mut v = pose_theta(p).to_vec();
        v.extend(
            aus.iter()
                .map(|&i| p.au.get(i).copied().unwrap_or(0.0) as f64),
        );
        v.extend(
            sus.iter()
                .map(|&i| p.su.get(i).copied().unwrap_or(0.0) as f64),
        );
        DVector::from_vec(v)
    }

    fn model_points(
        &self,
        problem: &Problem,
        theta: &DVector<f64>,
        obs: &[[f64; 2]],
    ) -> Vec<[f64; 2]> {
        let q = project(theta, &problem.sites(theta));
        let mut out = vec![[0.0; 2]; 68];
        for (k, &lm) in self.fixed_landmarks.iter().enumerate() {
            out[lm] = q[k];
        }
        let first = self.fixed_landmarks.len();
        for (lm, o) in out.iter_mut().enumerate().take(17) {
            let (seg, t, _) = nearest_segment(&q[first..], obs[lm]);
            let (a, b) = (q[first + seg], q[first + seg + 1]);
            *o = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        }
        out
    }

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
            per_frame.push(self.fit(f, &su, None, None)?.params);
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
                *p = self.fit(f, &su, Some(&warm), None)?.params;
            }
        }
        Ok(su)
    }

    /// Projects the deformed model's vertices with the fitted pose (for drawing).
    pub fn project_vertices(basis: &DeformBasis, params: &Params) -> Vec<[f64; 2]> {
        let shape: Vec<[f64; 3]> = basis
            .shape(&Params {
                pose: Pose::default(),
                ..params.clone()
            })
            .iter()
            .map(|p| [p.x as f64, p.y as f64, p.z as f64])
            .collect();
        project(&DVector::from_vec(pose_theta(params).to_vec()), &shape)
    }

    /// The image points of the correspondences for given parameters (fixed landmarks
    /// only; jaw landmarks get the outline vertex nearest their index's share of it).
    /// Used to make synthetic tests.
    pub fn synthetic_points(&self, params: &Params) -> Vec<[f64; 2]> {
        let aus: Vec<usize> = (0..self.n_au).collect();
        let sus: Vec<usize> = (0..self.n_su).collect();
        let theta = self.pack(params, &aus, &sus);
        let zero_au = vec![0.0; self.n_au];
        let zero_su = vec![0.0; self.n_su];
        let problem = Problem {
            f: self,
            obs: &[],
            aus: &aus,
            sus: &sus,
            fixed_au: &zero_au,
            fixed_su: &zero_su,
            inv_scale: 1.0,
            temporal: None,
            au_prior: 0.0,
            su_prior: 0.0,
        };
        let q = project(&theta, &problem.sites(&theta));
        let mut out = vec![[0.0; 2]; 68];
        for (k, &lm) in self.fixed_landmarks.iter().enumerate() {
            out[lm] = q[k];
        }
        // Spread the 17 jaw landmarks evenly along the projected outline.
        let outline = &q[self.fixed_landmarks.len()..];
        let lens: Vec<f64> = outline
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .collect();
        let total: f64 = lens.iter().sum();
        for (lm, o) in out.iter_mut().enumerate().take(17) {
            let mut at = total * lm as f64 / 16.0;
            let mut seg = 0;
            while seg < lens.len() - 1 && at > lens[seg] {
                at -= lens[seg];
                seg += 1;
            }
            let t = (at / lens[seg].max(1e-12)).clamp(0.0, 1.0);
            let (a, b) = (outline[seg], outline[seg + 1]);
            *o = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        }
        out
    }
}
