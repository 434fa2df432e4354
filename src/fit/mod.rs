//! Fitting CANDIDE-3 to 68 landmarks: the correspondence table, a bounded
//! Levenberg–Marquardt solver, the fitter with its priors, and SU calibration.

mod calibrate;
mod camera;
mod correspond;
mod fitter;
mod lm;
mod problem;

pub use camera::project_vertices;
pub use correspond::{FixedPoint, FIXED_POINTS, JAW_CONTOUR, JAW_WEIGHT};
pub use fitter::{
    au_prior_scale, default_driven_aus, CandideFitter, FitError, FitResult, FitSettings, History,
    DEFAULT_DRIVEN_AUS, POSE_LEN, UPPER_LIP_PRIOR_SCALE,
};
pub use lm::{solve, LmReport, LmSettings, Residuals};
