//! `facemirror train-eyes`: the eye-openness model that lets one eye close alone
//! (`assets/eyes68.bin`, see `facemirror::track::EyeOpenness`).

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use facemirror::asm::read_pts;
use facemirror::detect::to_gray;
use facemirror::eval::{annotated_images, faces68_dir, pearson, LandmarkEvalError};
use facemirror::imageio::load_rgb;
use facemirror::noise::Gaussian;
use facemirror::track::{aspect_ratio, eye_features, EyeOpenness};

use super::landmarks::{check_model_output, LandmarksCmdError};

#[derive(clap::Args, Debug)]
pub struct TrainEyesArgs {
    /// Folder of training images with iBUG .pts files (default: faces68/train).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Folder the model is checked on (default: faces68/val).
    #[arg(long, value_name = "DIR")]
    pub val: Option<PathBuf>,
    /// Where to write the model.
    #[arg(long, value_name = "FILE", default_value = "assets/eyes68.bin")]
    pub out: PathBuf,
    /// Ridge strength, relative to the features' scale (above 0).
    #[arg(long, default_value_t = 1.0, value_parser = crate::cli::parse_ridge)]
    pub alpha: f64,
}

/// Each training eye is read this many times, its corners moved as a tracker's points
/// would move them.
const JITTERED_COPIES: u64 = 2;
/// The corners' jitter, in eye widths (σ).
const CORNER_JITTER: f64 = 0.03;

/// One photo's eyes as examples: `(features, true aspect ratio)`; with `seed`, each eye
/// [`JITTERED_COPIES`] times with jittered corners and also its mirror image, else once
/// as the tracker reads it.
fn examples(path: &Path, seed: Option<u64>) -> Result<Vec<(Vec<f32>, f64)>, LandmarkEvalError> {
    let points = read_pts(&path.with_extension("pts"))?;
    let gray = to_gray(&load_rgb(path)?);
    let mut out = Vec::new();
    for (e, start) in [36usize, 42].into_iter().enumerate() {
        let eye: [[f64; 2]; 6] = std::array::from_fn(|k| points[start + k]);
        let truth = aspect_ratio(&eye);
        let Some(seed) = seed else {
            out.extend(eye_features(&gray, &eye, e == 1).map(|f| (f, truth)));
            continue;
        };
        let width = (eye[0][0] - eye[3][0]).hypot(eye[0][1] - eye[3][1]);
        let mut noise = Gaussian::new(seed * 2 + e as u64);
        for _ in 0..JITTERED_COPIES {
            let mut moved = eye;
            for k in [0, 3] {
                for v in moved[k].iter_mut() {
                    *v += CORNER_JITTER * width * noise.normal();
                }
            }
            // The eye as read, and its mirror image: an eye as open or shut.
            for mirror in [e == 1, e != 1] {
                out.extend(eye_features(&gray, &moved, mirror).map(|f| (f, truth)));
            }
        }
    }
    Ok(out)
}

fn all_examples(
    files: &[PathBuf],
    jitter: bool,
) -> Result<Vec<(Vec<f32>, f64)>, LandmarkEvalError> {
    let per_file: Vec<Vec<(Vec<f32>, f64)>> = files
        .par_iter()
        .enumerate()
        .map(|(i, f)| examples(f, jitter.then_some(i as u64 + 1)))
        .collect::<Result<_, _>>()?;
    Ok(per_file.into_iter().flatten().collect())
}

/// `facemirror train-eyes`.
pub fn run(
    args: &TrainEyesArgs,
    data: &facemirror::data::DataDirs,
) -> Result<(), LandmarksCmdError> {
    let train_dir = match &args.data {
        Some(d) => d.clone(),
        None => faces68_dir(data, "train")?,
    };
    let val_dir = match &args.val {
        Some(d) => d.clone(),
        None => faces68_dir(data, "val")?,
    };
    let _outputs = check_model_output(&args.out)?;
    let train = all_examples(&annotated_images(&train_dir)?, true)?;
    let model = EyeOpenness::train(&train, args.alpha);
    let val = all_examples(&annotated_images(&val_dir)?, false)?;
    let (mut read, mut truth) = (Vec::new(), Vec::new());
    for (f, t) in &val {
        let mut out = [0f32];
        model.ridge.predict(f, &mut out);
        read.push(out[0] as f64);
        truth.push(*t);
    }
    let rmse = (read
        .iter()
        .zip(&truth)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        / read.len().max(1) as f64)
        .sqrt();
    facemirror::fileio::write_atomic(&args.out, &model.to_bytes()).map_err(|source| {
        facemirror::fileio::WriteError {
            path: args.out.clone(),
            source,
        }
    })?;
    eprintln!(
        "{}: {} training eyes read; on {} eyes of {}: aspect ratio r {:.3}, error {:.4}",
        args.out.display(),
        train.len(),
        val.len(),
        val_dir.display(),
        pearson(&read, &truth),
        rmse
    );
    Ok(())
}
