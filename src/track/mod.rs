//! The per-frame pipeline: faces, landmarks, the fit, the tracker's state and smoothing.

mod eval;
mod landmarker;
mod one_euro;
pub mod sequence;
mod tracker;
mod wear;

pub use eval::{
    brow_height, eye_closure, eye_corner_distance, measure_clip, measure_sequence, mouth_opening,
    parse_reference, pearson, point_jitter, read_reference, ClipReport, ReferenceError,
    ReferenceFrame, SequenceReport, TrackedFrame,
};
pub use landmarker::{
    load_model, outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
    ACCEPT_CONFIDENCE, ROLLS,
};
pub use one_euro::{OneEuroFilter, OneEuroSettings};
pub use tracker::{
    bounding_box, shape_roll, StageTimes, TrackResult, TrackState, Tracker, TrackerSettings,
};
pub use wear::{face_texture, fit_photo, texel_of};
