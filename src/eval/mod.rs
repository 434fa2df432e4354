//! Measuring the tracker and the landmarks against references the product did not make:
//! accuracy on annotated photos, the tracker over time on real clips (against dlib's
//! points) and on moving sequences made from annotated photos. The runtime tracker
//! (`crate::track`) imports nothing from here.

mod landmarks;
mod measures;
pub mod sequence;
mod trial;

pub use landmarks::{
    aflw_held_out, annotated_images, by_yaw_bin, draw_landmarks, evaluate, evaluate_images,
    faces68_dir, load_training_faces, matching_face, matching_fit, yaw_bins, BinSummary,
    EvalSummary, FaceResult, LandmarkEvalError,
};
pub use measures::{
    brow_height, eye_closure, measure_clip, measure_sequence, mouth_opening, parse_reference,
    pearson, point_jitter, read_reference, ClipReport, ReferenceError, ReferenceFrame,
    SequenceReport, TrackedFrame,
};
pub use trial::{eval_clip, eval_sequence, tracked_frame, val_photos, AnnotatedPhoto, TrialError};
