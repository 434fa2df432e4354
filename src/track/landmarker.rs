//! Faces and their 68 landmarks in one image: the detector chain, then the ASM from each
//! box.

use std::path::PathBuf;
use std::time::Instant;

use image::{GrayImage, RgbImage};

use crate::asm::{default_model_paths, AsmFit, AsmModel, ImagePyramid, ModelFileError};
use crate::detect::{equalize_hist, to_gray, CascadeError, DetectorChain, Rect};

/// Why a landmarker could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LandmarkerError {
    #[error(transparent)]
    Model(#[from] ModelFileError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
    #[error("no landmark model found (looked for {0}); train one with `facemirror train-asm`")]
    NoModel(String),
}

/// One face found in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceLandmarks {
    pub face_box: Rect,
    /// Which cascade of the chain found the box.
    pub cascade: usize,
    pub fit: AsmFit,
}

/// Landmarks of every face in an image, and what they cost.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageLandmarks {
    pub faces: Vec<FaceLandmarks>,
    pub detect_ms: f64,
    pub landmarks_ms: f64,
}

/// The detector chain and the landmark model together.
pub struct FaceLandmarker {
    pub chain: DetectorChain,
    pub model: AsmModel,
}

/// Loads the model at `path`, or the first of [`default_model_paths`] that exists.
pub fn load_model(path: Option<&std::path::Path>) -> Result<AsmModel, LandmarkerError> {
    if let Some(p) = path {
        return Ok(AsmModel::load(p)?);
    }
    // A model named in the environment is as explicit as `--model`: a missing one is an
    // error, not a silent fallback to another model.
    if let Some(p) = std::env::var_os("FACEMIRROR_ASM") {
        return Ok(AsmModel::load(std::path::Path::new(&p))?);
    }
    let candidates = default_model_paths();
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Ok(AsmModel::load(p)?),
        None => Err(LandmarkerError::NoModel(
            candidates
                .iter()
                .map(|p: &PathBuf| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", "),
        )),
    }
}

impl FaceLandmarker {
    /// The model (from `model`, or found by [`load_model`]) with the cascade chain it
    /// was trained with.
    pub fn new(model: Option<&std::path::Path>) -> Result<FaceLandmarker, LandmarkerError> {
        let model = load_model(model)?;
        let names: Vec<&str> = model.cascades.iter().map(|c| c.name.as_str()).collect();
        let chain = DetectorChain::load(&names, Default::default())?;
        Ok(FaceLandmarker { chain, model })
    }

    /// Detects faces and places landmarks on each.
    pub fn run_rgb(&self, rgb: &RgbImage) -> ImageLandmarks {
        self.run_gray(&to_gray(rgb))
    }

    /// [`Self::run_rgb`] for a grayscale image.
    pub fn run_gray(&self, gray: &GrayImage) -> ImageLandmarks {
        let t = Instant::now();
        let found = self.chain.detect_first(&equalize_hist(gray));
        let detect_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let mut faces = Vec::new();
        if let Some(d) = found {
            let pyr = ImagePyramid::new(gray);
            for r in d.faces {
                let start = self.model.start_from_box(rect_f64(r), d.cascade);
                faces.push(FaceLandmarks {
                    face_box: r,
                    cascade: d.cascade,
                    fit: self.model.search(&pyr, &start, 0),
                });
            }
        }
        ImageLandmarks {
            faces,
            detect_ms,
            landmarks_ms: t.elapsed().as_secs_f64() * 1e3,
        }
    }
}

/// A box as `[x, y, w, h]` in `f64`.
pub fn rect_f64(r: Rect) -> [f64; 4] {
    [r.x as f64, r.y as f64, r.w as f64, r.h as f64]
}
