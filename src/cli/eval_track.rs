//! `facemirror eval-track`: the tracker measured over time — on real clips against a
//! reference tracker's points (dlib's), and on moving sequences made from annotated
//! photos against their true points.

use std::path::PathBuf;

use serde_json::json;

use facemirror::candide::CandideModel;
use facemirror::data::{DataDirs, DataNotFound};
use facemirror::detect::to_gray;
use facemirror::eval::sequence::MovingSequence;
use facemirror::eval::{
    eval_clip, eval_sequence, val_photos, ClipReport, SequenceReport, TrialError,
};
use facemirror::fit::{CandideFitter, FitSettings};

#[derive(Debug, Clone, clap::Args)]
pub struct EvalTrackArgs {
    /// A video to track, measured against `--reference` (default: the clips in
    /// `video/` of the data folder, against `video/reference/`).
    #[arg(long, value_name = "VIDEO", requires = "reference")]
    pub input: Option<PathBuf>,
    /// The reference points of `--input`, JSON lines as in `video/reference/`.
    #[arg(long, value_name = "FILE.jsonl")]
    pub reference: Option<PathBuf>,
    /// Moving sequences made from this many `faces68/val` photos (0: none).
    #[arg(long, default_value_t = 6)]
    pub sequences: usize,
    /// Clips only, no sequences.
    #[arg(long)]
    pub no_sequences: bool,
    /// One JSON object per clip or sequence instead of a table.
    #[arg(long)]
    pub json: bool,
    /// No One-Euro smoothing of the landmarks (the parameters are fitted to them).
    #[arg(long)]
    pub no_smoothing: bool,
    /// Calibrate the SUs on the first N tracked neutral frames of each clip and hold them,
    /// as the window and `track` do (0: every frame fits its own SUs).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub calibrate: usize,
    #[command(flatten)]
    pub search: crate::cli::SearchArgs,
}

/// Why `eval-track` failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalTrackError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Trial(#[from] TrialError),
    #[error(transparent)]
    Landmarker(#[from] facemirror::track::LandmarkerError),
    #[error(transparent)]
    Data(#[from] DataNotFound),
    #[error(transparent)]
    Model(#[from] facemirror::candide::WfmError),
    #[error(transparent)]
    Photo(#[from] facemirror::imageio::ImageLoadError),
}

/// `facemirror eval-track`.
pub fn run(args: &EvalTrackArgs, data: &DataDirs) -> Result<(), EvalTrackError> {
    let model = CandideModel::load(&data.candide()?)?;
    let landmarker = args.search.landmarker()?;
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let settings = args.search.settings(!args.no_smoothing, args.calibrate);
    let clips: Vec<(PathBuf, PathBuf)> = match (&args.input, &args.reference) {
        (Some(v), Some(r)) => vec![(v.clone(), r.clone())],
        _ => ["talking_cap12", "moving_capture5"]
            .iter()
            .map(|c| {
                Ok((
                    data.find(
                        &format!("video/{c}.mp4"),
                        "the clips in ../shared/data/video",
                    )?,
                    data.find(
                        &format!("video/reference/{c}.dlib.jsonl"),
                        "the clips in ../shared/data/video",
                    )?,
                ))
            })
            .collect::<Result<_, DataNotFound>>()?,
    };
    if !args.json {
        facemirror::say!("clip | {} | track ms", ClipReport::HEADER)?;
    }
    for (video, reference) in &clips {
        let (c, ms) = eval_clip(
            video,
            reference,
            &landmarker,
            &fitter,
            &model,
            &settings,
            |_, _| {},
        )?;
        let name = video.file_stem().unwrap_or_default().to_string_lossy();
        if args.json {
            facemirror::say!(
                "{}",
                json!({"clip": name, "frames": c.frames, "reference_frames": c.reference_frames,
                    "agreement": c.agreement, "mean_error": c.mean_error, "tracked": c.tracked,
                    "mouth_r": c.mouth_r, "eyes_r": c.eyes_r, "brows_r": c.brows_r,
                    "jitter": c.jitter, "reference_jitter": c.reference_jitter, "track_ms_median": ms})
            )?;
        } else {
            facemirror::say!("{name} | {} | {ms:.2}", c.row())?;
        }
    }
    let n = if args.no_sequences { 0 } else { args.sequences };
    if n == 0 {
        return Ok(());
    }
    if !args.json {
        facemirror::say!("sequence | {} | track ms", SequenceReport::HEADER)?;
    }
    for (k, (photo, truth)) in val_photos(data, n)?.into_iter().enumerate() {
        let gray = to_gray(&facemirror::imageio::load_rgb(&photo)?);
        let seq = MovingSequence::new(&gray, &truth, 100.0, k as u64);
        let (s, ms) = eval_sequence(&seq, &landmarker, &fitter, &model, &settings);
        let name = photo.file_stem().unwrap_or_default().to_string_lossy();
        if args.json {
            facemirror::say!(
                "{}",
                json!({"sequence": name, "tracked": s.tracked, "mean_error": s.mean_error,
                    "drift": s.drift, "still_jitter": s.still_jitter, "reacquire": s.reacquire, "off_face": s.off_face,
                    "track_ms_median": ms})
            )?;
        } else {
            facemirror::say!("{name} | {} | {ms:.2}", s.row())?;
        }
    }
    Ok(())
}
