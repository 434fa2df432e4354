//! `facemirror landmarks`, `eval` and `train-asm`: 68 points for images, their accuracy on
//! an annotated folder, and training the model.

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde_json::json;

use crate::asm::{
    nme, read_pts, AsmModel, AsmSettings, FaceBox, ModelFileError, PtsError, TrainSample,
    TreeSettings,
};
use crate::detect::{equalize_hist, to_gray, CascadeError, DetectorChain, Rect, DEFAULT_CHAIN};
use crate::detect_cmd::{expand_inputs, for_each_image, DetectCmdError, DrawnNames};
use crate::imageio::{load_rgb, ImageLoadError};
use crate::track::{
    outline, rect_f64, FaceLandmarker, FaceLandmarks, ImageLandmarks, LandmarkerError,
};

#[derive(Debug, Clone, clap::Args)]
pub struct LandmarksArgs {
    /// Images, or folders of images (JPEG, PNG).
    #[arg(required = true, value_name = "IMAGES")]
    pub inputs: Vec<PathBuf>,
    /// Landmark model (default: assets/asm68.bin).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Accepted for compatibility: the output is always JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Also write each image with its boxes and points drawn into this folder.
    #[arg(long, value_name = "DIR")]
    pub draw: Option<PathBuf>,
}

#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Folder of images with iBUG .pts files beside them (default: faces68/val).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Landmark model (default: assets/asm68.bin).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Print the results as one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write each image with its found (green) and true (red) points.
    #[arg(long, value_name = "DIR")]
    pub draw: Option<PathBuf>,
    /// Turn every photo (and its points) by this many degrees first, clockwise on screen.
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = crate::cli::parse_degrees)]
    pub rotate: f64,
}

#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Folder of training images with iBUG .pts files (default: faces68/train).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Where to write the model.
    #[arg(long, value_name = "FILE", default_value = "assets/asm68.bin")]
    pub out: PathBuf,
    /// Train on the first N faces only (sorted by name).
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
    /// Starting shapes per face.
    #[arg(long, default_value_t = AsmSettings::default().starts_per_face)]
    pub starts: usize,
    /// Ridge strength.
    #[arg(long, default_value_t = AsmSettings::default().ridge)]
    pub ridge: f64,
    /// Share of shape variance the PCA shape model keeps.
    #[arg(long, default_value_t = AsmSettings::default().variance_share)]
    pub variance_share: f64,
    /// Keep the ridge stages of this model and train only its regression trees.
    #[arg(long, value_name = "MODEL")]
    pub base: Option<PathBuf>,
    /// Regression-tree levels after the ridge stages (0, the default: none; they do not
    /// yet beat the ridge stages on faces68/val, see the README).
    #[arg(long, default_value_t = 0)]
    pub tree_levels: usize,
    /// Trees per level.
    #[arg(long, default_value_t = TreeSettings::default().trees)]
    pub trees: usize,
    /// Starting shapes per face for the trees.
    #[arg(long, default_value_t = TreeSettings::default().starts_per_face)]
    pub tree_starts: usize,
    /// Copies of each face the trees learn from (turned, scaled and relit at random).
    #[arg(long, default_value_t = TreeSettings::default().warps)]
    pub warps: usize,
    /// Ridge stages run before the trees.
    #[arg(long, default_value_t = TreeSettings::default().ridge_stages)]
    pub ridge_stages: usize,
    /// Share of each leaf's mean residual a tree applies.
    #[arg(long, default_value_t = TreeSettings::default().shrinkage)]
    pub shrinkage: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Why a landmark command failed.
#[derive(Debug, thiserror::Error)]
pub enum LandmarksCmdError {
    #[error(transparent)]
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Landmarker(#[from] LandmarkerError),
    #[error(transparent)]
    Model(#[from] ModelFileError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
    #[error(transparent)]
    Inputs(#[from] DetectCmdError),
    #[error(transparent)]
    Image(#[from] ImageLoadError),
    #[error(transparent)]
    Pts(#[from] PtsError),
    #[error(transparent)]
    CreateFolder(#[from] crate::fileio::CreateFolderError),
    #[error("{path}: no images with .pts files beside them")]
    NoAnnotated { path: PathBuf },
    #[error(transparent)]
    Data(#[from] crate::data::DataNotFound),
    #[error(transparent)]
    SomeFailed(#[from] crate::fileio::SomeFailed),
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

fn make_dir(d: &Option<PathBuf>) -> Result<(), LandmarksCmdError> {
    if let Some(d) = d {
        crate::fileio::create_folder(d)?;
    }
    Ok(())
}

/// `facemirror landmarks`.
pub fn run_landmarks(args: &LandmarksArgs) -> Result<(), LandmarksCmdError> {
    let lm = FaceLandmarker::new(args.model.as_deref())?;
    let files = expand_inputs(&args.inputs)?;
    make_dir(&args.draw)?;
    let names = DrawnNames::new(&files);
    let failed = for_each_image(&files, |f, rgb| {
        let res = lm.run_rgb(rgb);
        let faces: Vec<serde_json::Value> = res
            .faces
            .iter()
            .map(|f| {
                json!({
                    "box": f.face_box.to_array(),
                    "points": f.fit.points.iter().map(|p| [round3(p[0]), round3(p[1])]).collect::<Vec<_>>(),
                    "confidence": round3(f.fit.confidence),
                })
            })
            .collect();
        let line = json!({
            "image": f.display().to_string(),
            "width": rgb.width(),
            "height": rgb.height(),
            "faces": faces,
            "ms": round3(res.detect_ms + res.landmarks_ms),
        });
        let drawn = match &args.draw {
            Some(d) => draw(rgb, &res, None, &d.join(names.get(f))),
            None => Ok(()),
        };
        (line.to_string(), drawn)
    });
    match failed? {
        0 => Ok(()),
        failed => Err(LandmarksCmdError::SomeFailed(crate::fileio::SomeFailed {
            failed,
            total: files.len(),
            what: "images",
        })),
    }
}

/// Draws boxes (green outline), found points (green) and true points (red, if given).
fn draw(
    rgb: &image::RgbImage,
    res: &ImageLandmarks,
    truth: Option<&[[f64; 2]]>,
    out: &Path,
) -> Result<(), LandmarksCmdError> {
    let mut img = rgb.clone();
    let r = (img.width().max(img.height()) / 300).max(1) as i32;
    let mut dot = |p: [f64; 2], c: [u8; 3]| {
        let (cx, cy) = (p[0].round() as i32, p[1].round() as i32);
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                    img.put_pixel(x as u32, y as u32, image::Rgb(c));
                }
            }
        }
    };
    if let Some(t) = truth {
        for &p in t {
            dot(p, [235, 40, 40]);
        }
    }
    for f in &res.faces {
        for &p in &f.fit.points {
            dot(p, [40, 230, 60]);
        }
    }
    let boxes: Vec<Rect> = res.faces.iter().map(|f| f.face_box).collect();
    Ok(crate::detect_cmd::draw_boxes(&img, &boxes, out)?)
}

/// Images with a `.pts` file beside them, sorted.
fn annotated(dir: &Path) -> Result<Vec<PathBuf>, LandmarksCmdError> {
    let files = expand_inputs(&[dir.to_path_buf()])?;
    let out: Vec<PathBuf> = files
        .into_iter()
        .filter(|f| f.with_extension("pts").is_file())
        .collect();
    if out.is_empty() {
        return Err(LandmarksCmdError::NoAnnotated {
            path: dir.to_path_buf(),
        });
    }
    Ok(out)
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

fn median(mut v: Vec<f64>) -> f64 {
    crate::summary::median(&mut v)
}

impl EvalSummary {
    /// `errors[i]` is a face's NME, `None` for a face not detected (an error of ∞).
    pub fn new(errors: &[Option<f64>], ms: &[(f64, f64)]) -> EvalSummary {
        let n = errors.len().max(1) as f64;
        let e: Vec<f64> = errors.iter().map(|e| e.unwrap_or(f64::INFINITY)).collect();
        let found: Vec<f64> = e.iter().copied().filter(|v| v.is_finite()).collect();
        let fail = |t: f64| e.iter().filter(|&&v| v > t).count() as f64 / n;
        // AUC of the cumulative error curve on [0, 0.08], normalised to 1.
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
            median: median(e.clone()),
            fail_008: fail(0.08),
            fail_010: fail(0.10),
            auc_008: auc,
            detection_failures: errors.iter().filter(|e| e.is_none()).count(),
            median_ms: median(ms.iter().map(|m| m.0 + m.1).collect()),
            median_detect_ms: median(ms.iter().map(|m| m.0).collect()),
            median_landmarks_ms: median(ms.iter().map(|m| m.1).collect()),
        }
    }
}

/// Evaluates `lm` on every annotated image of `dir`, drawing into `draw` if given.
pub fn evaluate(
    lm: &FaceLandmarker,
    dir: &Path,
    draw_dir: Option<&Path>,
    rotate: f64,
) -> Result<EvalSummary, LandmarksCmdError> {
    let files = annotated(dir)?;
    let names = DrawnNames::new(&files);
    let mut errors = Vec::new();
    let mut ms = Vec::new();
    for f in &files {
        let mut truth = read_pts(&f.with_extension("pts"))?;
        let mut rgb = load_rgb(f)?;
        if rotate != 0.0 {
            let (turned, to_turned) = crate::imageio::rotate_rgb(&rgb, rotate);
            truth = truth.into_iter().map(&to_turned).collect();
            rgb = turned;
        }
        let res = lm.run_rgb(&rgb);
        let hit = matching_fit(&res.faces, &truth);
        errors.push(hit.map(|i| nme(&res.faces[i].fit.points, &truth)));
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
            draw(&rgb, &mine, Some(&truth), &d.join(names.get(f)))?;
        }
    }
    Ok(EvalSummary::new(&errors, &ms))
}

fn default_faces_dir(
    data: &crate::data::DataDirs,
    which: &str,
) -> Result<PathBuf, LandmarksCmdError> {
    let manifest = data.find(&format!("faces68/{which}.manifest.txt"), "")?;
    Ok(manifest.with_file_name(which))
}

/// `facemirror eval`.
pub fn run_eval(args: &EvalArgs, data: &crate::data::DataDirs) -> Result<(), LandmarksCmdError> {
    let lm = FaceLandmarker::new(args.model.as_deref())?;
    let dir = match &args.data {
        Some(d) => d.clone(),
        None => default_faces_dir(data, "val")?,
    };
    make_dir(&args.draw)?;
    let s = evaluate(&lm, &dir, args.draw.as_deref(), args.rotate)?;
    if args.json {
        crate::say!(
            "{}",
            json!({
                "data": dir.display().to_string(),
                "rotate_degrees": args.rotate,
                "faces": s.faces,
                "nme_mean": s.mean,
                "nme_median": s.median,
                "failure_rate_0.08": s.fail_008,
                "failure_rate_0.10": s.fail_010,
                "auc_0.08": s.auc_008,
                "detection_failures": s.detection_failures,
                "median_ms": s.median_ms,
                "median_detect_ms": s.median_detect_ms,
                "median_landmarks_ms": s.median_landmarks_ms,
            })
        )?;
    } else {
        crate::say!("{} ({} faces)", dir.display(), s.faces)?;
        if args.rotate != 0.0 {
            crate::say!("  every photo turned by {}°", args.rotate)?;
        }
        crate::say!("  NME = mean point error / outer-eye-corner distance (points 37, 46)")?;
        crate::say!("  mean NME (detected faces)   {:.4}", s.mean)?;
        crate::say!("  median NME                  {:.4}", s.median)?;
        crate::say!("  failures (NME > 0.08)       {:.1} %", s.fail_008 * 100.0)?;
        crate::say!("  failures (NME > 0.10)       {:.1} %", s.fail_010 * 100.0)?;
        crate::say!("  AUC @ 0.08                  {:.3}", s.auc_008)?;
        crate::say!(
            "  detection failures          {} ({:.1} %)",
            s.detection_failures,
            100.0 * s.detection_failures as f64 / s.faces.max(1) as f64
        )?;
        crate::say!(
            "  median ms per face          {:.2} (detect {:.2} + landmarks {:.2})",
            s.median_ms,
            s.median_detect_ms,
            s.median_landmarks_ms
        )?;
    }
    Ok(())
}

/// Loads annotated faces and finds each one's box with `chain`.
pub fn load_training_faces(
    files: &[PathBuf],
    chain: &DetectorChain,
    progress: impl Fn() + Sync,
) -> Result<Vec<TrainSample>, LandmarksCmdError> {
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

/// `facemirror train-asm`.
pub fn run_train(args: &TrainArgs, data: &crate::data::DataDirs) -> Result<(), LandmarksCmdError> {
    let dir = match &args.data {
        Some(d) => d.clone(),
        None => default_faces_dir(data, "train")?,
    };
    let mut files = annotated(&dir)?;
    if let Some(n) = args.limit {
        files.truncate(n.max(1));
    }
    let chain = DetectorChain::load(&DEFAULT_CHAIN, Default::default())?;
    let bar = |len: usize, what: &str| {
        let b = if args.quiet {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(len as u64)
        };
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg:>12} [{bar:40}] {pos}/{len} {elapsed}/{eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b.set_message(what.to_string());
        b
    };
    let load_bar = bar(files.len(), "detecting");
    let samples = load_training_faces(&files, &chain, || load_bar.inc(1))?;
    load_bar.finish();
    let mut model = match &args.base {
        Some(base) => AsmModel::load(base)?,
        None => {
            let settings = AsmSettings {
                starts_per_face: args.starts.max(1),
                ridge: args.ridge,
                variance_share: args.variance_share.clamp(0.5, 1.0),
                max_modes: 136,
                ..AsmSettings::default()
            };
            let train_bar = bar(1, "ridge stages");
            let model = AsmModel::train(&samples, &DEFAULT_CHAIN, settings, |done, total| {
                train_bar.set_length(total as u64);
                train_bar.set_position(done as u64);
            });
            train_bar.finish();
            model
        }
    };
    if args.tree_levels > 0 && args.trees > 0 {
        let trees = TreeSettings {
            levels: args.tree_levels,
            trees: args.trees,
            starts_per_face: args.tree_starts.max(1),
            shrinkage: args.shrinkage,
            ridge_stages: args.ridge_stages,
            warps: args.warps.max(1),
            ..TreeSettings::default()
        };
        let tree_bar = bar(1, "trees");
        model.train_refiner(&samples, trees, |done, total| {
            tree_bar.set_length(total as u64);
            tree_bar.set_position(done as u64);
        });
        tree_bar.finish();
    } else {
        model.refiner = None;
    }
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::fileio::create_folder(parent)?;
    }
    model.save(&args.out)?;
    eprintln!(
        "{}: {} faces ({} with a detector box), {} shape modes, {} stages",
        args.out.display(),
        model.trained_faces,
        model.trained_boxes,
        model.shape.n_modes(),
        model.stages.len()
    );
    Ok(())
}
