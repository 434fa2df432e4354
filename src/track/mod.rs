//! The per-frame pipeline: faces, landmarks, the fit, the tracker's state and smoothing.

mod landmarker;
mod one_euro;
mod tracker;
mod wear;

pub use landmarker::{
    load_model, outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
    ACCEPT_CONFIDENCE, ROLLS, SETTLE_TURN_DEG,
};
pub use one_euro::{OneEuroFilter, OneEuroSettings};
pub use tracker::{FoundFace, StageTimes, TrackResult, TrackState, Tracker, TrackerSettings};
pub use wear::{face_texture, fit_photo, texel_of};
