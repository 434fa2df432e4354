//! The per-frame pipeline: faces, landmarks, the fit, the tracker's state and smoothing.

mod landmarker;
mod one_euro;
mod tracker;
mod wear;

pub use landmarker::{
    load_model, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
};
pub use one_euro::{OneEuroFilter, OneEuroSettings};
pub use tracker::{bounding_box, StageTimes, TrackResult, TrackState, Tracker, TrackerSettings};
pub use wear::{face_texture, texel_of};
