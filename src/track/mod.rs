//! The per-frame pipeline: faces, landmarks, and (later) the fit and the tracker state.

mod landmarker;

pub use landmarker::{
    load_model, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
};
