//! Landmark accuracy on annotated photos: the whole chain (detector, then landmarks) run
//! on each photo and its points compared with the annotation, and the annotated faces
//! `train-asm` learns from.
//!
//! A face's error is the NME, the mean point distance over the outer-eye-corner distance
//! (see [`crate::asm::nme`]); a face the chain does not find counts as an error of ∞, so
//! it is a failure at every threshold and lowers the AUC.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::asm::{bounds, nme, read_pts, FaceBox, PtsError, TrainSample};
use crate::detect::{equalize_hist, to_gray, DetectorChain, Rect};
use crate::draw::DrawnNames;
use crate::imageio::{expand_inputs, load_rgb, relight_rgb, ImageLoadError, InputsError, Light};
use crate::summary::median;
use crate::track::{outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks};

/// Why annotated photos could not be evaluated or loaded.
#[derive(Debug, thiserror::Error)]
pub enum LandmarkEvalError {
    #[error(transparent)]
    Inputs(#[from] InputsError),
    #[error(transparent)]
    Image(#[from] ImageLoadError),
    #[error(transparent)]
    Pts(#[from] PtsError),
    #[error("{path}: no images with .pts files beside them")]
    NoAnnotated { path: PathBuf },
    #[error(transparent)]
    Drawing(#[from] crate::fileio::DrawingError),
    #[error(transparent)]
    Data(#[from] crate::data::DataNotFound),
}

/// The images of `dir` with a `.pts` file beside them, sorted.
pub fn annotated_images(dir: &Path) -> Result<Vec<PathBuf>, LandmarkEvalError> {
    let files = expand_inputs(&[dir.to_path_buf()])?;
    let out: Vec<PathBuf> = files
        .into_iter()
        .filter(|f| f.with_extension("pts").is_file())
        .collect();
    if out.is_empty() {
        return Err(LandmarkEvalError::NoAnnotated {
            path: dir.to_path_buf(),
        });
    }
    Ok(out)
}

/// The folder of one part of the faces68 set (`train` or `val`), found by its manifest.
pub fn faces68_dir(
    data: &crate::data::DataDirs,
    which: &str,
) -> Result<PathBuf, LandmarkEvalError> {
    let manifest = data.find(&format!("faces68/{which}.manifest.txt"), "")?;
    Ok(manifest.with_file_name(which))
}

/// The found face whose points best match the true points: the bounding boxes of the two
/// overlap with IoU > 0.3. The points, not the detector's box, decide, since a box from a
/// small or turned detection can be far from the face's outline while its points are right.
pub fn matching_fit(faces: &[FaceLandmarks], truth: &[[f64; 2]]) -> Option<usize> {
    let outlines: Vec<Rect> = faces.iter().map(|f| outline(&f.fit.points)).collect();
    matching_face(&outlines, truth)
}

/// The face box that best matches the true points' bounding box (IoU > 0.3).
pub fn matching_face(faces: &[Rect], truth: &[[f64; 2]]) -> Option<usize> {
    let gt = outline(truth);
    faces
        .iter()
        .enumerate()
        .map(|(i, f)| (i, f.iou(&gt)))
        .filter(|&(_, iou)| iou > 0.3)
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Accuracy figures over a set of faces.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalSummary {
    pub faces: usize,
    pub mean: f64,
    pub median: f64,
    pub fail_008: f64,
    pub fail_010: f64,
    pub auc_008: f64,
    pub detection_failures: usize,
    pub median_ms: f64,
    pub median_detect_ms: f64,
    pub median_landmarks_ms: f64,
}

impl EvalSummary {
    /// `errors[i]` is a face's NME, `None` for a face not detected (an error of ∞);
    /// `ms[i]` the detect and landmark milliseconds of each face found.
    ///
    /// The AUC is the area under the cumulative error curve on [0, 0.08], over 0.08, so
    /// 1 means every face within 0 and 0 every face above 0.08.
    pub fn new(errors: &[Option<f64>], ms: &[(f64, f64)]) -> EvalSummary {
        let n = errors.len().max(1) as f64;
        let e: Vec<f64> = errors.iter().map(|e| e.unwrap_or(f64::INFINITY)).collect();
        let found: Vec<f64> = e.iter().copied().filter(|v| v.is_finite()).collect();
        let fail = |t: f64| e.iter().filter(|&&v| v > t).count() as f64 / n;
        let steps = 800;
        let auc = (0..steps)
            .map(|i| {
                let t = 0.08 * (i as f64 + 0.5) / steps as f64;
                e.iter().filter(|&&v| v <= t).count() as f64 / n
            })
            .sum::<f64>()
            / steps as f64;
        EvalSummary {
            faces: errors.len(),
            mean: found.iter().sum::<f64>() / found.len().max(1) as f64,
            median: median(&mut e.clone()),
            fail_008: fail(0.08),
            fail_010: fail(0.10),
            auc_008: auc,
            detection_failures: errors.iter().filter(|e| e.is_none()).count(),
            median_ms: median(&mut ms.iter().map(|m| m.0 + m.1).collect::<Vec<_>>()),
            median_detect_ms: median(&mut ms.iter().map(|m| m.0).collect::<Vec<_>>()),
            median_landmarks_ms: median(&mut ms.iter().map(|m| m.1).collect::<Vec<_>>()),
        }
    }
}

/// Draws the boxes and found points (green) and the true points (red, if given).
pub fn draw_landmarks(
    rgb: &image::RgbImage,
    res: &ImageLandmarks,
    truth: Option<&[[f64; 2]]>,
) -> image::RgbImage {
    let mut img = rgb.clone();
    if let Some(t) = truth {
        crate::draw::dots(&mut img, t, crate::draw::TRUTH_COLOUR);
    }
    for f in &res.faces {
        crate::draw::dots(&mut img, &f.fit.points, crate::draw::BOX_COLOUR);
    }
    let boxes: Vec<Rect> = res.faces.iter().map(|f| f.face_box).collect();
    crate::draw::boxes(&mut img, &boxes);
    img
}

/// One annotated face's result: its NME and its mean point error over the size `√(w·h)`
/// of its true points' bounding box (the measure of AFLW2000-3D), `None` when not found.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceResult {
    pub image: PathBuf,
    pub nme: Option<f64>,
    pub box_error: Option<f64>,
}

/// Evaluates `lm` on every annotated image of `dir`, each photo first turned by
/// `rotate` degrees (clockwise on screen) with its points; draws into `draw_dir` if given.
pub fn evaluate(
    lm: &FaceLandmarker,
    dir: &Path,
    draw_dir: Option<&Path>,
    rotate: f64,
) -> Result<EvalSummary, LandmarkEvalError> {
    Ok(evaluate_images(
        lm,
        &annotated_images(dir)?,
        draw_dir,
        rotate,
        Light::Unchanged,
    )?
    .0)
}

/// [`evaluate`] on the annotated images `files`, each also relit by `light` (after the
/// turn), with each face's result.
pub fn evaluate_images(
    lm: &FaceLandmarker,
    files: &[PathBuf],
    draw_dir: Option<&Path>,
    rotate: f64,
    light: Light,
) -> Result<(EvalSummary, Vec<FaceResult>), LandmarkEvalError> {
    let names = DrawnNames::new(files);
    let mut errors = Vec::new();
    let mut results = Vec::new();
    let mut ms = Vec::new();
    for f in files {
        let mut truth = read_pts(&f.with_extension("pts"))?;
        let mut rgb = load_rgb(f)?;
        if rotate != 0.0 {
            let (turned, to_turned) = crate::imageio::rotate_rgb(&rgb, rotate);
            truth = truth.into_iter().map(&to_turned).collect();
            rgb = turned;
        }
        if light != Light::Unchanged {
            rgb = relight_rgb(&rgb, light, results.len() as u64 + 1);
        }
        let res = lm.run_rgb(&rgb);
        let hit = matching_fit(&res.faces, &truth);
        let found = hit.map(|i| &res.faces[i].fit.points);
        errors.push(found.map(|p| nme(p, &truth)));
        let (lo, hi) = bounds(&truth);
        let size = ((hi[0] - lo[0]) * (hi[1] - lo[1])).max(1e-9).sqrt();
        results.push(FaceResult {
            image: f.clone(),
            nme: *errors.last().expect("just pushed"),
            box_error: found.map(|p| mean(&point_errors_px(p, &truth)) / size),
        });
        if hit.is_some() {
            ms.push((
                res.detect_ms,
                res.landmarks_ms / res.faces.len().max(1) as f64,
            ));
        }
        if let Some(d) = draw_dir {
            let mine = ImageLandmarks {
                faces: hit.map(|i| vec![res.faces[i].clone()]).unwrap_or_default(),
                ..res
            };
            let drawn = draw_landmarks(&rgb, &mine, Some(&truth));
            crate::fileio::save_drawing(&drawn.into(), &d.join(names.get(f)))?;
        }
    }
    Ok((EvalSummary::new(&errors, &ms), results))
}

fn point_errors_px(found: &[[f64; 2]], truth: &[[f64; 2]]) -> Vec<f64> {
    found
        .iter()
        .zip(truth)
        .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Whether an AFLW2000-3D face (`aflw_imageNNNNN`) is in the part the network holds
/// out of training (`tools/train_cnn.py`: file numbers whose hundreds are 3 mod 7, blocks
/// of neighbouring numbers, so that a series of shots of one person stays on one side).
pub fn aflw_held_out(stem: &str) -> bool {
    stem.strip_prefix("aflw_image")
        .and_then(|n| n.parse::<u32>().ok())
        .is_some_and(|n| (n / 100) % 7 == 3)
}

/// Each face's |yaw| bin (`0-30`, `30-60`, `60-90`) from an AFLW2000-3D `pose.tsv`
/// (`stem yaw pitch roll yaw_bin`), when `dir` has one.
pub fn yaw_bins(dir: &Path) -> Option<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("aflw2000.pose.tsv")).ok()?;
    Some(
        text.lines()
            .skip(1)
            .filter_map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                (f.len() >= 5).then(|| (f[0].to_string(), f[4].to_string()))
            })
            .collect(),
    )
}

/// Per |yaw| bin: faces, share found, mean and median of the error over `√(w·h)` of the
/// faces found.
#[derive(Debug, Clone, PartialEq)]
pub struct BinSummary {
    pub bin: String,
    pub faces: usize,
    pub found: f64,
    pub mean: f64,
    pub median: f64,
}

/// [`BinSummary`] of each bin of `bins` that holds faces of `results`, in bin order.
pub fn by_yaw_bin(
    results: &[FaceResult],
    bins: &std::collections::HashMap<String, String>,
) -> Vec<BinSummary> {
    let mut names: Vec<&String> = bins.values().collect();
    names.sort_by_key(|b| b.split('-').next().and_then(|v| v.parse::<u32>().ok()));
    names.dedup();
    names
        .into_iter()
        .filter_map(|bin| {
            let of: Vec<&FaceResult> = results
                .iter()
                .filter(|r| {
                    let stem = r.image.file_stem().and_then(|s| s.to_str()).unwrap_or("");
                    bins.get(stem) == Some(bin)
                })
                .collect();
            let mut e: Vec<f64> = of.iter().filter_map(|r| r.box_error).collect();
            (!of.is_empty()).then(|| BinSummary {
                bin: bin.clone(),
                faces: of.len(),
                found: e.len() as f64 / of.len() as f64,
                mean: mean(&e),
                median: median(&mut e),
            })
        })
        .collect()
}

/// Loads annotated faces and finds each one's box with `chain` (the box whose outline
/// matches the points; none where the chain misses the face).
pub fn load_training_faces(
    files: &[PathBuf],
    chain: &DetectorChain,
    progress: impl Fn() + Sync,
) -> Result<Vec<TrainSample>, LandmarkEvalError> {
    files
        .par_iter()
        .map(|f| {
            let points = read_pts(&f.with_extension("pts"))?;
            let gray = to_gray(&load_rgb(f)?);
            let found = chain.detect_first(&equalize_hist(&gray));
            let face_box = found.and_then(|d| {
                matching_face(&d.faces, &points).map(|i| FaceBox {
                    rect: rect_f64(d.faces[i]),
                    cascade: d.cascade,
                })
            });
            progress();
            Ok(TrainSample {
                gray,
                points,
                face_box,
            })
        })
        .collect()
}
