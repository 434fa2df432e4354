//! The per-frame pipeline: faces, landmarks, the fit, the tracker's state and smoothing.

mod eval;
mod landmark_eval;
mod landmarker;
mod one_euro;
pub mod sequence;
mod tracker;
mod trial;
mod wear;

pub use eval::{
    brow_height, eye_closure, eye_corner_distance, measure_clip, measure_sequence, mouth_opening,
    parse_reference, pearson, point_jitter, read_reference, ClipReport, ReferenceError,
    ReferenceFrame, SequenceReport, TrackedFrame,
};
pub use landmark_eval::{
    aflw_held_out, annotated_images, by_yaw_bin, draw_landmarks, evaluate, evaluate_images,
    faces68_dir, load_training_faces, matching_face, matching_fit, yaw_bins, BinSummary,
    EvalSummary, FaceResult, LandmarkEvalError,
};
pub use landmarker::{
    load_model, outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
    ACCEPT_CONFIDENCE, ROLLS, SETTLE_TURN_DEG,
};
pub use one_euro::{OneEuroFilter, OneEuroSettings};
pub use tracker::{
    bounding_box, shape_roll, StageTimes, TrackResult, TrackState, Tracker, TrackerSettings,
};
pub use trial::{
    eval_clip, eval_sequence, tracked_frame, trial_settings, val_photos, AnnotatedPhoto, TrialError,
};
pub use wear::{face_texture, fit_photo, texel_of};
