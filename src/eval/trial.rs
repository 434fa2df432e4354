//! The tracker on trial over time: a real clip tracked and measured against a reference
//! tracker's points, and a moving sequence made from an annotated photo measured against
//! its true points (the measures are in [`super::measures`]).

use std::path::{Path, PathBuf};

use super::measures::{
    measure_clip, measure_sequence, read_reference, ClipReport, ReferenceError, SequenceReport,
    TrackedFrame,
};
use super::sequence::{MovingSequence, CUT, STILL};
use crate::candide::CandideModel;
use crate::capture::{open_input, CaptureError};
use crate::data::{DataDirs, DataNotFound};
use crate::detect::to_gray;
use crate::fit::CandideFitter;
use crate::summary::median;
use crate::track::{FaceLandmarker, TrackResult, Tracker, TrackerSettings};

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Reference(#[from] ReferenceError),
    #[error(transparent)]
    Data(#[from] DataNotFound),
    #[error("{path}: cannot read the list of photos")]
    Manifest {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Pts(#[from] crate::asm::PtsError),
    #[error("{0}: no .jpg or .png beside the .pts")]
    NoPhoto(PathBuf),
}

/// The clip measures' view of a tracker result.
pub fn tracked_frame(model: &CandideModel, r: &TrackResult) -> TrackedFrame {
    let amount = |name: &str, side| model.au_amount(&r.params.au, name, side) as f64;
    let au = |name: &str| amount(name, None);
    let eyes = [true, false].map(|left| amount("Eyes closed", Some(left)));
    TrackedFrame {
        points: r.success.then(|| r.points.clone()),
        jaw_drop: au("Jaw drop"),
        eyes_closed: 0.5 * (eyes[0] + eyes[1]),
        brow_raise: 0.5 * (au("Outer brow raiser") + au("Inner brows raiser")),
        eyes_closed_sides: eyes,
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
) -> Result<(ClipReport, f64), TrialError> {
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
    Ok((measure_clip(&ours, &reference), median(&mut ms)))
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
    (
        measure_sequence(&ours, &truth, &STILL, CUT),
        median(&mut ms),
    )
}

/// An annotated photo and its 68 points.
pub type AnnotatedPhoto = (PathBuf, Vec<[f64; 2]>);

/// `n` photos of `faces68/val`, evenly spread over its manifest, with their points.
pub fn val_photos(data: &DataDirs, n: usize) -> Result<Vec<AnnotatedPhoto>, TrialError> {
    let manifest = data.find(
        "faces68/val.manifest.txt",
        "the faces68 data set in ../shared/data",
    )?;
    let text =
        crate::fileio::read_text(&manifest, crate::fileio::MAX_TEXT_BYTES).map_err(|source| {
            TrialError::Manifest {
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
            .ok_or_else(|| TrialError::NoPhoto(dir.join(name)))?;
        out.push((img, truth));
    }
    Ok(out)
}
