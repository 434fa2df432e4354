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
//! `λ_n Σ cᵢ aᵢ²` (AUs toward neutral, `cᵢ` from [`au_prior_scale`]) and `λ_s Σ σᵢ²` (SUs
//! toward the mean face). Dividing
//! by the face scale `s₀` makes every weight independent of the face's size. A previous
//! frame only warm-starts the solve: there is no pull toward it (a pull of 0.3 held the
//! jaw still while the mouth opened and closed; the tracker smooths the points instead).
//!
//! The deformation is linear in the units, so `∂q̂/∂aᵢ = s·P·R·Δᵢ`; the pose terms
//! differentiate `R` factor by factor.

use glam::Vec3;
use nalgebra::DVector;

use super::camera::{pose_theta, project};
use super::correspond::{FIXED_POINTS, JAW_CONTOUR};
use super::lm::{solve, LmReport, LmSettings};
use super::problem::{nearest_segment, Problem, Site};
use crate::asm::{align, JAW_POINTS, N_POINTS};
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

/// The frame before this one, for the warm start: none (a cold fit) or the last one.
#[derive(Debug, Clone, Copy, Default)]
pub struct History<'a> {
    pub previous: Option<&'a Params>,
}

impl<'a> History<'a> {
    /// A cold fit: no frame before.
    pub const NONE: History<'static> = History { previous: None };

    /// After one frame.
    pub fn after(previous: &'a Params) -> History<'a> {
        History {
            previous: Some(previous),
        }
    }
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
    /// Weight of the pull of each driven left unit toward its right unit: the sides move
    /// together unless the points disagree.
    pub side_prior: f64,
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

/// The fitter for one model.
#[derive(Debug, Clone)]
pub struct CandideFitter {
    pub settings: FitSettings,
    pub n_au: usize,
    pub n_su: usize,
    pub(super) au_bounds: Vec<(f64, f64)>,
    /// Each AU's share of [`FitSettings::au_prior`] (see [`au_prior_scale`]).
    pub(super) au_prior_scale: Vec<f64>,
    /// `FIXED_POINTS` in order, then the jaw contour vertices.
    pub(super) sites: Vec<Site>,
    pub(super) fixed_landmarks: Vec<usize>,
    pub(super) fixed_weights: Vec<f64>,
    /// Each split AU's (left, right) model indices.
    pub(super) side_pairs: Vec<(usize, usize)>,
    /// The gaze units (`candide::GAZE_UNITS`, in their order): never fitted (no landmark
    /// lies on an iris), held at 0 by the fit and set by the tracker from the gaze.
    pub gaze_units: [Option<usize>; 4],
    /// "Eyes closed"'s (left, right) sides, where the model has them.
    pub eyes_closed_sides: Option<(usize, usize)>,
}

/// How many times [`FitSettings::au_prior`] holds each AU at neutral: the Upper lip
/// raisers [`UPPER_LIP_PRIOR_SCALE`] times, every other AU once.
pub fn au_prior_scale(name: &str) -> f64 {
    match crate::candide::unsided_name(&name.to_ascii_lowercase()) {
        "upper lip raiser" => UPPER_LIP_PRIOR_SCALE,
        _ => 1.0,
    }
}

/// The Upper lip raisers' prior over the other AUs': an Upper lip raiser of 1 costs as
/// much as one landmark off by 0.1 model units. The 68 points hardly tell a raised upper
/// lip from a dropped jaw with the whole mouth lowered, and with the AUs' own prior
/// (1·10⁻⁵) the fit traded one for the other from frame to frame: on the talking clip the
/// Jaw drop's departures from the points' inner-lip gap followed the Upper lip raisers at
/// r −0.99, and the Jaw drop followed dlib's mouth opening at r 0.898 (0.919 with this
/// prior). A rendered raise of 1 was read as +0.09 before, +0.01 now.
pub const UPPER_LIP_PRIOR_SCALE: f64 = 1000.0;

/// The AU ranges: 0 … 1.2 for the jaw drop, −1 … 1 otherwise (a negative brow raiser is
/// a lowered brow; a negative "Eyes closed" a wide-open eye).
fn au_bound(name: &str) -> (f64, f64) {
    match crate::candide::unsided_name(&name.to_ascii_lowercase()) {
        "jaw drop" => (-0.1, 1.2),
        "eyes closed" => (-0.6, 1.2),
        _ => (-1.0, 1.0),
    }
}

/// The AUs driven by default: those that 68 points with 1 px of noise on a 200 px/unit
/// face tell apart within 0.05 (measured by `tests/fit.rs`). The nose wrinkler, the
/// jaw's side and depth pushes, the lip presser, the lid tightener and the upper lid
/// raiser move too few landmarks, or the same ones as a driven AU, to be told apart;
/// a raised upper lid shows as a negative "Eyes closed". Where the model has a unit's two
/// sides (`CandideModel::with_side_units`), the sides are driven in its place.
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

/// Indices of [`DEFAULT_DRIVEN_AUS`] in `model`, each split one as its left and right.
pub fn default_driven_aus(model: &CandideModel) -> Vec<usize> {
    let pairs = model.side_pairs();
    DEFAULT_DRIVEN_AUS
        .iter()
        .filter_map(|n| model.au_index(n))
        .flat_map(|i| match pairs.iter().find(|p| p.symmetric == i) {
            Some(p) => vec![p.left, p.right],
            None => vec![i],
        })
        .collect()
}

/// [`FitSettings::side_prior`]'s default: a difference of 1 between the sides costs as
/// much as one landmark off by 0.03 model units (the face is about 2 wide), about the
/// noise of points 1 px off on a 250 px/unit face. Stronger (0.01) held a raised brow to
/// both sides in renders; weaker lets point noise split a symmetric face.
pub const SIDE_PRIOR: f64 = 0.001;

impl FitSettings {
    pub fn new(model: &CandideModel) -> Self {
        FitSettings {
            driven_aus: default_driven_aus(model),
            au_prior: 1e-5,
            su_prior: 3e-3,
            side_prior: SIDE_PRIOR,
            lm: LmSettings::default(),
        }
    }
}

pub(super) fn check(points: &[[f64; 2]]) -> Result<f64, FitError> {
    if points.len() != N_POINTS {
        return Err(FitError::PointCount(points.len()));
    }
    if let Some(i) = points
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(FitError::NotFinite(i));
    }
    let iod = crate::asm::eye_corner_distance(points);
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
            au_prior_scale: model.aus.iter().map(|u| au_prior_scale(&u.name)).collect(),
            sites,
            fixed_landmarks: FIXED_POINTS.iter().map(|p| p.landmark).collect(),
            fixed_weights: FIXED_POINTS.iter().map(|p| p.weight as f64).collect(),
            side_pairs: model
                .side_pairs()
                .iter()
                .map(|p| (p.left, p.right))
                .collect(),
            gaze_units: model.gaze_units(),
            eyes_closed_sides: model
                .side_pairs()
                .iter()
                .find(|p| model.aus[p.symmetric].name == "Eyes closed")
                .map(|p| (p.left, p.right)),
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

    /// Fits pose and the driven AUs with the SUs held at `su`; the `history`'s last frame
    /// warm-starts the solve.
    pub fn fit(
        &self,
        points: &[[f64; 2]],
        su: &[f32],
        history: History,
    ) -> Result<FitResult, FitError> {
        self.fit_units(points, su, &[], history)
    }

    /// Fits pose, the driven AUs and the SUs `free_sus` (the others held at `su`; an
    /// empty `su` holds them at 0).
    pub fn fit_units(
        &self,
        points: &[[f64; 2]],
        su: &[f32],
        free_sus: &[usize],
        history: History,
    ) -> Result<FitResult, FitError> {
        let previous = history.previous;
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
        let problem = Problem {
            f: self,
            obs: points,
            aus,
            sus: free_sus,
            fixed_au: &fixed_au,
            fixed_su: &fixed_su,
            inv_scale: 1.0 / s0,
            au_prior: self.settings.au_prior,
            su_prior: self.settings.su_prior,
            side_prior: self.settings.side_prior,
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
            / N_POINTS as f64;
        Ok(FitResult {
            params,
            model_points,
            residual_px,
            residual: residual_px / iod,
            report,
        })
    }

    pub(super) fn pack(&self, p: &Params, aus: &[usize], sus: &[usize]) -> DVector<f64> {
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
        let mut out = vec![[0.0; 2]; N_POINTS];
        for (k, &lm) in self.fixed_landmarks.iter().enumerate() {
            out[lm] = q[k];
        }
        let first = self.fixed_landmarks.len();
        for (lm, o) in out.iter_mut().enumerate().take(JAW_POINTS) {
            let (seg, t, _) = nearest_segment(&q[first..], obs[lm]);
            let (a, b) = (q[first + seg], q[first + seg + 1]);
            *o = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        }
        out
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
            au_prior: 0.0,
            su_prior: 0.0,
            side_prior: 0.0,
        };
        let q = project(&theta, &problem.sites(&theta));
        let mut out = vec![[0.0; 2]; N_POINTS];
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
        for (lm, o) in out.iter_mut().enumerate().take(JAW_POINTS) {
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
