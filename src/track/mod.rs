//! The per-frame pipeline: faces, landmarks, the fit, gaze, the tracker's state and
//! smoothing.

mod eye_closure;
mod gaze;
mod iris;
mod landmarker;
mod lids;
mod one_euro;
mod tracker;
mod wear;

pub use eye_closure::{EyeClosure, SHUT_READING};
pub use gaze::{
    eye_gaze, gaze_smoothing, head_direction, measure_gaze, raw_turn, EyeGaze, Gaze, GazeRest,
    GazeSmoother, DEFAULT_REST_PITCH, EYEBALL_DEPTH, EYEBALL_RADIUS, EYE_POINTS, TRUSTED_IRIS,
};
pub use iris::{find_iris, Iris, SAMPLES_ACROSS};
pub use landmarker::{
    load_model, outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
    ACCEPT_CONFIDENCE, ROLLS, SETTLE_TURN_DEG,
};
pub use lids::{
    aspect_ratio, eye_features, with_aspect_ratio, with_eye_ratio, with_eyes_shut, EyeModelError,
    EyeOpenness,
};
pub use one_euro::{OneEuroFilter, OneEuroSettings};
pub use tracker::{FoundFace, StageTimes, TrackResult, TrackState, Tracker, TrackerSettings};
pub use wear::{face_texture, fit_photo, texel_of};
