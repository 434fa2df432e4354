//! `facemirror eval-track`: the tracker measured over time — on real clips against a
//! reference tracker's points (dlib's), and on moving sequences made from annotated
//! photos against their true points.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::candide::{CandideModel, Params};
use crate::capture::{open_input, CaptureError};
use crate::data::{DataDirs, DataNotFound};
use crate::detect::to_gray;
use crate::fit::{CandideFitter, FitSettings};
use crate::track::sequence::{MovingSequence, CUT, STILL};
use crate::track::{
    measure_clip, measure_sequence, read_reference, ClipReport, FaceLandmarker, ReferenceError,
    SequenceReport, TrackResult, TrackedFrame, Tracker, TrackerSettings,
};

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
    /// Landmark model (default: assets/asm68.bin).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
}

/// Why `eval-track` failed.
#[derive(Debug, thiserror::Error)]
pub enum EvalTrackError {
    #[error(transparent)]
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Landmarker(#[from] crate::track::LandmarkerError),
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    #[error(transparent)]
    Data(#[from] DataNotFound),
    #[error(transparent)]
    Model(#[from] crate::candide::WfmError),
    #[error("{path}: cannot read the list of photos")]
    Manifest {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Pts(#[from] crate::asm::PtsError),
    #[error(transparent)]
    Photo(#[from] crate::imageio::ImageLoadError),
    #[error("{0}: no .jpg or .png beside the .pts")]
    NoPhoto(PathBuf),
}

/// The clip measures' view of a tracker result.
pub fn tracked_frame(model: &CandideModel, r: &TrackResult) -> TrackedFrame {
    let au = |name: &str| au_value(model, &r.params, name);
    TrackedFrame {
        points: r.success.then(|| r.points.clone()),
        jaw_drop: au("Jaw drop"),
        eyes_closed: au("Eyes closed"),
        brow_raise: 0.5 * (au("Outer brow raiser") + au("Inner brows raiser")),
    }
}

fn au_value(model: &CandideModel, p: &Params, name: &str) -> f64 {
    model
        .au_index(name)
        .and_then(|i| p.au.get(i))
        .copied()
        .unwrap_or(0.0) as f64
}

/// The tracker settings as the window and `track` run them, smoothing on or off.
pub fn settings(smooth: bool) -> TrackerSettings {
    TrackerSettings {
        smooth,
        ..TrackerSettings::default()
    }
}

/// Tracks a video and measures it against its reference; also the median track ms.
/// `on_frame` sees the tracker and each result as they come.
pub fn eval_clip(
    video: &Path,
    reference: &Path,
    landmarker: &FaceLandmarker,
    fitter: &CandideFitter,
    model: &CandideModel,
    settings: &TrackerSettings,
    mut on_frame: impl FnMut(&Tracker, &TrackResult),
) -> Result<(ClipReport, f64), EvalTrackError> {
    let reference = read_reference(reference)?;
    let mut source = open_input(video, 30.0)?;
    let mut t = Tracker::new(landmarker, fitter, model.neutral_params(), settings.clone());
    let mut ours = Vec::new();
    let mut ms = Vec::new();
    while let Some(frame) = source.next_frame() {
        let frame = frame?;
        let r = t.process(&to_gray(&frame.image), frame.index, frame.timestamp);
        ms.push(r.ms.total);
        on_frame(&t, &r);
        ours.push(tracked_frame(model, &r));
    }
    Ok((measure_clip(&ours, &reference), median(ms)))
}

/// Tracks a moving sequence and measures it against its truth; also the median track
/// ms.
pub fn eval_sequence(
    seq: &MovingSequence,
    landmarker: &FaceLandmarker,
    fitter: &CandideFitter,
    model: &CandideModel,
    settings: &TrackerSettings,
) -> (SequenceReport, f64) {
    let mut t = Tracker::new(landmarker, fitter, model.neutral_params(), settings.clone());
    let mut ours = Vec::new();
    let mut truth = Vec::new();
    let mut ms = Vec::new();
    for i in 0..seq.len() {
        let r = t.process(&seq.frame(i), i as u64, i as f64 / 30.0);
        ms.push(r.ms.total);
        ours.push(r.success.then_some(r.points));
        truth.push(seq.truth(i));
    }
    (measure_sequence(&ours, &truth, &STILL, CUT), median(ms))
}

/// An annotated photo and its 68 points.
pub type AnnotatedPhoto = (PathBuf, Vec<[f64; 2]>);

/// `n` photos of `faces68/val`, evenly spread over its manifest, with their points.
pub fn val_photos(data: &DataDirs, n: usize) -> Result<Vec<AnnotatedPhoto>, EvalTrackError> {
    let manifest = data.find(
        "faces68/val.manifest.txt",
        "the faces68 data set in ../shared/data",
    )?;
    let text =
        crate::fileio::read_text(&manifest, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
            EvalTrackError::Manifest {
                path: manifest.clone(),
                source,
            }
        })?;
    let names: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let dir = manifest.with_file_name("val");
    let mut out = Vec::new();
    for k in 0..n.min(names.len()) {
        let name = names[k * names.len() / n.max(1)].trim();
        let pts = dir.join(format!("{name}.pts"));
        let truth = crate::asm::read_pts(&pts)?;
        let img = ["jpg", "png"]
            .iter()
            .map(|e| dir.join(format!("{name}.{e}")))
            .find(|p| p.is_file())
            .ok_or_else(|| EvalTrackError::NoPhoto(dir.join(name)))?;
        out.push((img, truth));
    }
    Ok(out)
}

fn median(mut v: Vec<f64>) -> f64 {
    crate::summary::median(&mut v)
}

/// `facemirror eval-track`.
pub fn run(args: &EvalTrackArgs, data: &DataDirs) -> Result<(), EvalTrackError> {
    let model = CandideModel::load(&data.candide()?)?;
    let landmarker = FaceLandmarker::new(args.model.as_deref())?;
    let fitter = CandideFitter::new(&model, FitSettings::tracking(&model));
    let settings = settings(!args.no_smoothing);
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
        crate::say!("clip | {} | track ms", ClipReport::HEADER)?;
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
            crate::say!(
                "{}",
                json!({"clip": name, "frames": c.frames, "reference_frames": c.reference_frames,
                    "agreement": c.agreement, "mean_error": c.mean_error, "tracked": c.tracked,
                    "mouth_r": c.mouth_r, "eyes_r": c.eyes_r, "brows_r": c.brows_r,
                    "jitter": c.jitter, "reference_jitter": c.reference_jitter, "track_ms_median": ms})
            )?;
        } else {
            crate::say!("{name} | {} | {ms:.2}", c.row())?;
        }
    }
    let n = if args.no_sequences { 0 } else { args.sequences };
    if n == 0 {
        return Ok(());
    }
    if !args.json {
        crate::say!("sequence | {} | track ms", SequenceReport::HEADER)?;
    }
    for (k, (photo, truth)) in val_photos(data, n)?.into_iter().enumerate() {
        let gray = to_gray(&crate::imageio::load_rgb(&photo)?);
        let seq = MovingSequence::new(&gray, &truth, 100.0, k as u64);
        let (s, ms) = eval_sequence(&seq, &landmarker, &fitter, &model, &settings);
        let name = photo.file_stem().unwrap_or_default().to_string_lossy();
        if args.json {
            crate::say!(
                "{}",
                json!({"sequence": name, "tracked": s.tracked, "mean_error": s.mean_error,
                    "drift": s.drift, "still_jitter": s.still_jitter, "reacquire": s.reacquire, "off_face": s.off_face,
                    "track_ms_median": ms})
            )?;
        } else {
            crate::say!("{name} | {} | {ms:.2}", s.row())?;
        }
    }
    Ok(())
}
