//! `facemirror landmarks`, `eval` and `train-asm`: 68 points for images, their accuracy on
//! an annotated folder, and training the model.

use std::path::PathBuf;

use serde_json::json;

use facemirror::asm::{AsmModel, AsmSettings, ModelFileError};
use facemirror::detect::{CascadeError, DetectorChain, DEFAULT_CHAIN};
use facemirror::draw::DrawnNames;
use facemirror::eval::{
    aflw_held_out, annotated_images, by_yaw_bin, draw_landmarks, evaluate_images, faces68_dir,
    load_training_faces, yaw_bins, LandmarkEvalError,
};
use facemirror::imageio::{expand_inputs, for_each_image, InputsError};
use facemirror::track::{FaceLandmarker, LandmarkerError};

#[derive(Debug, Clone, clap::Args)]
pub struct LandmarksArgs {
    /// Images, or folders of images (JPEG, PNG).
    #[arg(required = true, value_name = "IMAGES")]
    pub inputs: Vec<PathBuf>,
    /// Landmark model: a network file (in front of the default ASM) or an ASM file alone
    /// (default: assets/cnn68.bin in front of assets/asm68.bin, and
    /// assets/cnn68_photo.bin in its place on photos).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Search the landmarks on the image and on its mirror image and give the mean
    /// (exactly mirror-symmetric; the landmarks cost twice as much).
    #[arg(long)]
    pub symmetric: bool,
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
    /// Landmark model: a network file (in front of the default ASM) or an ASM file alone
    /// (default: assets/cnn68.bin in front of assets/asm68.bin, and
    /// assets/cnn68_photo.bin in its place on photos).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Search the landmarks on the image and on its mirror image and give the mean
    /// (exactly mirror-symmetric; the landmarks cost twice as much).
    #[arg(long)]
    pub symmetric: bool,
    /// Leave each eye's lids where the landmark model puts them (by default they are
    /// placed by the eye's openness read from that eye's own patch).
    #[arg(long)]
    pub no_lid_reading: bool,
    /// Print the results as one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write each image with its found (green) and true (red) points.
    #[arg(long, value_name = "DIR")]
    pub draw: Option<PathBuf>,
    /// Relight every photo first (after --rotate): `dim` (a quarter of the light, sensor
    /// noise) or `lamp` (light falling off from one side of the face to the other).
    #[arg(long, value_enum, default_value_t = LightArg::Unchanged)]
    pub light: LightArg,
    /// In an AFLW2000-3D folder, every face (by default only those the network was not
    /// trained on).
    #[arg(long)]
    pub all_faces: bool,
    /// Turn every photo (and its points) by this many degrees first, clockwise on screen.
    #[arg(long, value_name = "DEG", default_value_t = 0.0, value_parser = crate::cli::parse_degrees)]
    pub rotate: f64,
}

/// `--light`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum LightArg {
    Unchanged,
    Dim,
    Lamp,
}

impl From<LightArg> for facemirror::imageio::Light {
    fn from(l: LightArg) -> Self {
        match l {
            LightArg::Unchanged => Self::Unchanged,
            LightArg::Dim => Self::Dim,
            LightArg::Lamp => Self::Lamp,
        }
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct TrainArgs {
    /// Folder of training images with iBUG .pts files (default: faces68/train).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Where to write the model.
    #[arg(long, value_name = "FILE", default_value = "assets/asm68.bin")]
    pub out: PathBuf,
    /// Train on the first N faces only (sorted by name; at least 1).
    #[arg(long, value_name = "N", value_parser = crate::cli::parse_count)]
    pub limit: Option<usize>,
    /// Descriptor grid spacing of each stage, coarse to fine, reference-frame pixels
    /// (default: 2.5,2.0,1.5,1.2,1.0).
    #[arg(long, value_delimiter = ',', value_name = "STEPS", value_parser = crate::cli::parse_step)]
    pub steps: Vec<f64>,
    /// Starting shapes per face (at least 1).
    #[arg(long, default_value_t = AsmSettings::default().starts_per_face, value_parser = crate::cli::parse_count)]
    pub starts: usize,
    /// Ridge strength (above 0).
    #[arg(long, default_value_t = AsmSettings::default().ridge, value_parser = crate::cli::parse_ridge)]
    pub ridge: f64,
    /// Share of shape variance the PCA shape model keeps, in (0, 1].
    #[arg(long, default_value_t = AsmSettings::default().variance_share, value_parser = crate::cli::parse_share)]
    pub variance_share: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Why a landmark command failed.
#[derive(Debug, thiserror::Error)]
pub enum LandmarksCmdError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Landmarker(#[from] LandmarkerError),
    #[error(transparent)]
    Model(#[from] ModelFileError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
    #[error(transparent)]
    Inputs(#[from] InputsError),
    #[error(transparent)]
    Eval(#[from] LandmarkEvalError),
    #[error(transparent)]
    CreateFolder(#[from] facemirror::fileio::CreateFolderError),
    #[error(transparent)]
    SomeFailed(#[from] facemirror::fileio::SomeFailed),
    #[error(transparent)]
    Outputs(#[from] facemirror::outputs::OutputError),
    #[error(transparent)]
    Write(#[from] facemirror::fileio::WriteError),
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// Checks and makes the `--draw` folder, apart from the inputs.
fn make_dir(d: &Option<PathBuf>, inputs: &[PathBuf]) -> Result<(), LandmarksCmdError> {
    if let Some(d) = d {
        let mut plan = facemirror::outputs::OutputPlan::default();
        for i in inputs {
            plan.input(i);
        }
        let _ = plan.folder("--draw", d).check()?;
        facemirror::fileio::create_folder(d)?;
    }
    Ok(())
}

/// `facemirror landmarks`.
pub fn run_landmarks(args: &LandmarksArgs) -> Result<(), LandmarksCmdError> {
    let mut lm = FaceLandmarker::new(args.model.as_deref())?;
    lm.model.symmetric = args.symmetric;
    let files = expand_inputs(&args.inputs)?;
    make_dir(&args.draw, &args.inputs)?;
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
            Some(d) => facemirror::fileio::save_drawing(
                &draw_landmarks(rgb, &res, None).into(),
                &d.join(names.get(f)),
            ),
            None => Ok(()),
        };
        (line.to_string(), drawn)
    });
    match failed? {
        0 => Ok(()),
        failed => Err(LandmarksCmdError::SomeFailed(
            facemirror::fileio::SomeFailed {
                failed,
                total: files.len(),
                what: "images",
            },
        )),
    }
}

/// `facemirror eval`.
pub fn run_eval(
    args: &EvalArgs,
    data: &facemirror::data::DataDirs,
) -> Result<(), LandmarksCmdError> {
    let mut lm = FaceLandmarker::new(args.model.as_deref())?;
    lm.model.symmetric = args.symmetric;
    if args.no_lid_reading {
        lm.lids = None;
    }
    let dir = match &args.data {
        Some(d) => d.clone(),
        None => faces68_dir(data, "val")?,
    };
    make_dir(&args.draw, std::slice::from_ref(&dir))?;
    let bins = yaw_bins(&dir);
    let mut files = annotated_images(&dir)?;
    if bins.is_some() && !args.all_faces {
        // AFLW2000-3D: only the faces the network did not learn from.
        files.retain(|f| aflw_held_out(&f.file_stem().unwrap_or_default().to_string_lossy()));
    }
    let (s, results) = evaluate_images(
        &lm,
        &files,
        args.draw.as_deref(),
        args.rotate,
        args.light.into(),
    )?;
    let per_bin = bins.map(|b| by_yaw_bin(&results, &b)).unwrap_or_default();
    if args.json {
        facemirror::say!(
            "{}",
            json!({
                "data": dir.display().to_string(),
                "rotate_degrees": args.rotate,
                "light": format!("{:?}", args.light).to_lowercase(),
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
                "yaw_bins": per_bin.iter().map(|b| json!({
                    "yaw": b.bin,
                    "faces": b.faces,
                    "found": b.found,
                    "box_error_mean": b.mean,
                    "box_error_median": b.median,
                })).collect::<Vec<_>>(),
                "per_face": results.iter().map(|r| json!({
                    "image": r.image.display().to_string(),
                    "nme": r.nme,
                    "box_error": r.box_error,
                })).collect::<Vec<_>>(),
            })
        )?;
    } else {
        facemirror::say!("{} ({} faces)", dir.display(), s.faces)?;
        if !per_bin.is_empty() && !args.all_faces {
            facemirror::say!("  the AFLW2000-3D faces held out of the network's training")?;
        }
        if args.rotate != 0.0 {
            facemirror::say!("  every photo turned by {}°", args.rotate)?;
        }
        if !matches!(args.light, LightArg::Unchanged) {
            facemirror::say!("  every photo relit: {:?}", args.light)?;
        }
        facemirror::say!("  NME = mean point error / outer-eye-corner distance (points 37, 46)")?;
        facemirror::say!("  mean NME (detected faces)   {:.4}", s.mean)?;
        facemirror::say!("  median NME                  {:.4}", s.median)?;
        facemirror::say!("  failures (NME > 0.08)       {:.1} %", s.fail_008 * 100.0)?;
        facemirror::say!("  failures (NME > 0.10)       {:.1} %", s.fail_010 * 100.0)?;
        facemirror::say!("  AUC @ 0.08                  {:.3}", s.auc_008)?;
        facemirror::say!(
            "  detection failures          {} ({:.1} %)",
            s.detection_failures,
            100.0 * s.detection_failures as f64 / s.faces.max(1) as f64
        )?;
        facemirror::say!(
            "  median ms per face          {:.2} (detect {:.2} + landmarks {:.2})",
            s.median_ms,
            s.median_detect_ms,
            s.median_landmarks_ms
        )?;
        if !per_bin.is_empty() {
            facemirror::say!(
                "  by |yaw|: error = mean point error / √(w·h) of the true points' box"
            )?;
            for b in &per_bin {
                facemirror::say!(
                    "  {:>5}°  {:>4} faces  found {:5.1} %  mean {:.4}  median {:.4}",
                    b.bin,
                    b.faces,
                    100.0 * b.found,
                    b.mean,
                    b.median
                )?;
            }
        }
    }
    Ok(())
}

/// A trainer's `--out`, checked before minutes of training: its folder is made, then the
/// file must be writable (held until the model is written).
pub fn check_model_output(
    out: &std::path::Path,
) -> Result<facemirror::outputs::CheckedOutputs, LandmarksCmdError> {
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        facemirror::fileio::create_folder(parent)?;
    }
    Ok(facemirror::outputs::OutputPlan::default()
        .file(
            "--out",
            out,
            &[],
            facemirror::outputs::Special::WriteThrough,
        )
        .check()?)
}

/// `facemirror train-asm`.
pub fn run_train(
    args: &TrainArgs,
    data: &facemirror::data::DataDirs,
) -> Result<(), LandmarksCmdError> {
    let dir = match &args.data {
        Some(d) => d.clone(),
        None => faces68_dir(data, "train")?,
    };
    let _outputs = check_model_output(&args.out)?;
    let mut files = annotated_images(&dir)?;
    if let Some(n) = args.limit {
        files.truncate(n);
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
    let settings = AsmSettings {
        steps: if args.steps.is_empty() {
            AsmSettings::default().steps
        } else {
            args.steps.clone()
        },
        starts_per_face: args.starts,
        ridge: args.ridge,
        variance_share: args.variance_share,
        max_modes: 136,
        ..AsmSettings::default()
    };
    let train_bar = bar(1, "ridge stages");
    let model = AsmModel::train(&samples, &DEFAULT_CHAIN, settings, |done, total| {
        train_bar.set_length(total as u64);
        train_bar.set_position(done as u64);
    });
    train_bar.finish();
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
