//! Faces and their 68 landmarks in one image: the detector chain, then the ASM from each
//! box.

use std::path::{Path, PathBuf};
use std::time::Instant;

use image::{GrayImage, RgbImage};

use super::lids::{EyeOpenness, READ_LIDS};
use crate::asm::shape_roll;
use crate::asm::{
    bounds, default_cnn_paths, default_model_paths, default_photo_cnn_paths, AsmFit, AsmModel,
    ImagePyramid, LandmarkCnn, ModelFileError,
};
use crate::detect::{
    detect, equalize_hist, to_gray, Cascade, CascadeError, DetectParams, DetectorChain, Rect,
    UprightView,
};

/// Why a landmarker could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LandmarkerError {
    #[error(transparent)]
    Model(#[from] ModelFileError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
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
    /// Tried last in photos where the chain finds no face: OpenCV's LBP cascade, which
    /// finds some faces the Haar cascades miss (its boxes start from the first cascade's
    /// map; the search's confidence decides whether they are faces).
    pub fallback: Option<Cascade>,
    /// Each eye's openness read from its own patch, which places its lids (see
    /// [`EyeOpenness::place_lids`]): one eye can close alone. `None`: the landmark
    /// model's lids as they are.
    pub lids: Option<EyeOpenness>,
}

/// Loads the landmark model: with `path`, the model in that file — an ASM file alone (the
/// ridge stages place the points, as before the network), or a network file in front of
/// the default ASM; with `$FACEMIRROR_ASM`, that ASM alone; otherwise the first of
/// [`default_model_paths`] that exists with the first of [`default_cnn_paths`] in front,
/// and the first of [`default_photo_cnn_paths`] as the photos' network
/// ([`AsmModel::photo_cnn`]), and where none exists the copies built into the program (so
/// an installed binary works from any folder). A network named by `path` runs on photos
/// and in tracking alike.
/// With a network, the points are the mean of the network's and the ridge stages' from
/// the network's similarity ([`AsmModel::blend_ridge`]).
pub fn load_model(path: Option<&std::path::Path>) -> Result<AsmModel, LandmarkerError> {
    if let Some(p) = path {
        if !LandmarkCnn::is_network_file(p) {
            return Ok(AsmModel::load(p)?);
        }
        let mut model = default_asm()?;
        model.cnn = Some(LandmarkCnn::load(p)?);
        model.blend_ridge = true;
        return Ok(model);
    }
    // A model named in the environment is as explicit as `--model`: a missing one is an
    // error, not a silent fallback to another model.
    if let Some(p) = std::env::var_os("FACEMIRROR_ASM") {
        return Ok(AsmModel::load(std::path::Path::new(&p))?);
    }
    let mut model = default_asm()?;
    model.cnn = Some(first_existing(
        &default_cnn_paths(),
        LandmarkCnn::load,
        || LandmarkCnn::from_bytes(EMBEDDED_CNN, Path::new("(built in) assets/cnn68.bin")),
    )?);
    model.photo_cnn = Some(first_existing(
        &default_photo_cnn_paths(),
        LandmarkCnn::load,
        || {
            LandmarkCnn::from_bytes(
                EMBEDDED_PHOTO_CNN,
                Path::new("(built in) assets/cnn68_photo.bin"),
            )
        },
    )?);
    model.blend_ridge = true;
    Ok(model)
}

/// The committed models, built into the program for when no file is found.
const EMBEDDED_ASM: &[u8] = include_bytes!("../../assets/asm68.bin");
const EMBEDDED_CNN: &[u8] = include_bytes!("../../assets/cnn68.bin");
const EMBEDDED_PHOTO_CNN: &[u8] = include_bytes!("../../assets/cnn68_photo.bin");

fn default_asm() -> Result<AsmModel, LandmarkerError> {
    first_existing(&default_model_paths(), AsmModel::load, || {
        AsmModel::from_bytes(EMBEDDED_ASM, Path::new("(built in) assets/asm68.bin"))
    })
}

/// Loads the first of `candidates` that is a file, else the built-in copy.
fn first_existing<T>(
    candidates: &[PathBuf],
    load: impl Fn(&Path) -> Result<T, ModelFileError>,
    built_in: impl Fn() -> Result<T, ModelFileError>,
) -> Result<T, LandmarkerError> {
    match candidates.iter().find(|p| p.is_file()) {
        Some(p) => Ok(load(p)?),
        None => Ok(built_in()?),
    }
}

impl FaceLandmarker {
    /// The model (from `model`, or found by [`load_model`]) with the cascade chain it
    /// was trained with.
    pub fn new(model: Option<&std::path::Path>) -> Result<FaceLandmarker, LandmarkerError> {
        let model = load_model(model)?;
        let names: Vec<&str> = model.cascades.iter().map(|c| c.name.as_str()).collect();
        let chain = DetectorChain::load(&names, Default::default())?;
        let fallback = Some(Cascade::load("lbp")?);
        Ok(FaceLandmarker {
            chain,
            model,
            fallback,
            lids: EyeOpenness::built_in(),
        })
    }

    /// `points` with each eye's lids placed by [`Self::lids`] (unchanged without it).
    pub fn place_lids(&self, gray: &GrayImage, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
        match &self.lids {
            Some(l) => l.place_lids(gray, points, READ_LIDS),
            None => points.to_vec(),
        }
    }

    /// Detects faces and places landmarks on each.
    pub fn run_rgb(&self, rgb: &RgbImage) -> ImageLandmarks {
        self.run_gray(&to_gray(rgb))
    }

    /// [`Self::run_rgb`] for a grayscale image.
    ///
    /// The cascades of the chain are tried in turn, and a box counts as a face only when
    /// the landmark search from it is confident ([`ACCEPT_CONFIDENCE`]): a cascade that
    /// finds only false boxes (a 57-pixel box on an eye of a 230-pixel face) no longer hides
    /// the face from the next one. When no cascade finds a face, the image is searched
    /// turned by each of [`ROLLS`] (the cascades see faces within about ±12° of upright)
    /// with each cascade, then with the first cascade at its most lenient grouping. Each
    /// box's search is [`Self::search_turned`]. When all of it finds only
    /// weak fits, the most confident is given (with its confidence) rather than nothing.
    pub fn run_gray(&self, gray: &GrayImage) -> ImageLandmarks {
        let mut times = [0.0f64; 2];
        let mut timed = |which: usize, t: Instant| times[which] += t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let eq = equalize_hist(gray);
        let pyr = ImagePyramid::new(gray);
        timed(0, t);
        let mut faces: Vec<FaceLandmarks> = Vec::new();
        let mut weak: Option<FaceLandmarks> = None;
        let mut consider = |f: FaceLandmarks, faces: &mut Vec<FaceLandmarks>| {
            let at = outline(&f.fit.points);
            let repeat = faces.iter().any(|g| outline(&g.fit.points).iou(&at) > 0.3);
            if f.fit.confidence >= ACCEPT_CONFIDENCE && !repeat {
                faces.push(f);
            } else if !repeat
                && weak
                    .as_ref()
                    .is_none_or(|w| f.fit.confidence > w.fit.confidence)
            {
                weak = Some(f);
            }
        };
        let first = &self.chain.cascades[0].1;
        let lenient = DetectParams {
            min_neighbors: 1,
            ..self.chain.params
        };
        // Upright with each cascade; turned views; the first cascade, lenient.
        let mut passes: Vec<(usize, &Cascade, DetectParams, f64)> = self
            .chain
            .cascades
            .iter()
            .enumerate()
            .map(|(i, (_, c))| (i, c, self.chain.params, 0.0))
            .collect();
        // Turned views with the first cascade, then with the others: a face found upright
        // only by a later cascade is found by it when turned, too.
        for (i, (_, c)) in self.chain.cascades.iter().enumerate() {
            passes.extend(ROLLS.iter().map(|&r| (i, c, self.chain.params, r)));
        }
        passes.push((0, first, lenient, 0.0));
        if let Some(c) = &self.fallback {
            passes.push((0, c, self.chain.params, 0.0));
        }
        for (cascade, c, params, roll) in passes {
            let t = Instant::now();
            let view = (roll != 0.0).then(|| UprightView::whole(&eq, roll.to_radians()));
            let boxes = detect(c, view.as_ref().map_or(&eq, |v| &v.image), &params);
            timed(0, t);
            let t = Instant::now();
            for r in boxes {
                let (start, face_box) = self.start_from_box(view.as_ref(), r, cascade);
                let fit = self.search_turned(&pyr, &start, roll);
                consider(
                    FaceLandmarks {
                        face_box,
                        cascade,
                        fit,
                    },
                    &mut faces,
                );
            }
            timed(1, t);
            if !faces.is_empty() {
                break;
            }
        }
        if faces.is_empty() {
            faces.extend(weak);
        }
        let t = Instant::now();
        for f in faces.iter_mut() {
            f.fit.points = self.place_lids(gray, &f.fit.points);
        }
        timed(1, t);
        ImageLandmarks {
            faces,
            detect_ms: times[0],
            landmarks_ms: times[1],
        }
    }

    /// Where a search starts from detector box `r` found by cascade `cascade` (in the
    /// pixels of `view` when it was found in a turned view), and that box in image
    /// pixels: the one path from a box to a start, for photos and for the tracker.
    pub fn start_from_box(
        &self,
        view: Option<&UprightView>,
        r: Rect,
        cascade: usize,
    ) -> (Vec<[f64; 2]>, Rect) {
        let start = self.model.start_from_box(rect_f64(r), cascade);
        match view {
            Some(v) => (
                start.iter().map(|&p| v.to_image(p)).collect(),
                v.box_to_image(r),
            ),
            None => (start, r),
        }
    }

    /// The search from `start`, a box's start in a view turned by `roll_deg`. Where the
    /// search turns the shape by more than [`SETTLE_TURN_DEG`] from that roll (a tilted
    /// face in a box the detector saw more upright), the stages' descriptor grids were
    /// turned wrongly for most of the way: it is run again from where it ended, and the
    /// more confident of the two is kept.
    fn search_turned(&self, pyr: &ImagePyramid, start: &[[f64; 2]], roll_deg: f64) -> AsmFit {
        let fit = self.model.photo_search(pyr, start, 0);
        let turned = shape_roll(&fit.points).to_degrees() - roll_deg;
        if turned.abs() <= SETTLE_TURN_DEG {
            return fit;
        }
        let again = self
            .model
            .photo_search(pyr, &self.model.start_from_shape(&fit.points), 0);
        if again.confidence > fit.confidence {
            again
        } else {
            fit
        }
    }
}

/// How far, in degrees, a search from a box may turn the shape before it is searched
/// again from where it ended (see [`FaceLandmarker::search_turned`]): on faces68/val,
/// 8° lowers the failures (NME > 0.08) from 7.5 % to 6 % and keeps the median search
/// under 3 ms; 4° helps a little more and costs a second search on most faces.
pub const SETTLE_TURN_DEG: f64 = 8.0;

/// A face whose landmark confidence is at least this is taken as found (on faces68/val the
/// fits from false boxes stay below 0.64, and 95 % of the good fits are above 0.7).
pub const ACCEPT_CONFIDENCE: f64 = 0.5;

/// Rolls, degrees, at which an image where no upright face was found is searched again.
pub const ROLLS: [f64; 4] = [18.0, -18.0, 34.0, -34.0];

/// The bounding box of a shape's points, in whole pixels.
pub fn outline(points: &[[f64; 2]]) -> Rect {
    let (lo, hi) = bounds(points);
    Rect {
        x: lo[0] as i32,
        y: lo[1] as i32,
        w: (hi[0] - lo[0]) as i32,
        h: (hi[1] - lo[1]) as i32,
    }
}

/// A box as `[x, y, w, h]` in `f64`.
pub fn rect_f64(r: Rect) -> [f64; 4] {
    [r.x as f64, r.y as f64, r.w as f64, r.h as f64]
}
