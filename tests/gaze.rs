//! Gaze on the real talking clip against a reference we did not write (MediaPipe Face
//! Mesh's iris points, `assets/reference/`, made by `tools/mediapipe_reference.py`), and
//! its mirrored twin: the flipped clip swaps the eyes and turns each the other way.

mod common;

use facemirror::capture::open_input;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{EyeGaze, FaceLandmarker, TrackResult, Tracker, TrackerSettings};

/// Frames of the talking clip tracked here (the first 25 s; enough for both measures).
const FRAMES: u64 = 600;

/// The clip's results, and the first frame after the calibration (the SUs and the resting
/// gaze learnt) ended.
type Tracked = (Vec<TrackResult>, usize);

/// The clip and its mirror image tracked by default over the first [`FRAMES`] frames:
/// once, for every test of this file that reads them.
fn by_default() -> &'static [Tracked; 2] {
    static BOTH: std::sync::OnceLock<[Tracked; 2]> = std::sync::OnceLock::new();
    BOTH.get_or_init(|| track_both(Search::Alternating, FRAMES))
}

/// The clip and its mirror image tracked side by side as `search` says.
fn track_both(search: Search, frames: u64) -> [Tracked; 2] {
    std::thread::scope(|s| {
        let a = s.spawn(|| track_with(false, search, frames));
        let b = s.spawn(|| track_with(true, search, frames));
        [a.join().unwrap(), b.join().unwrap()]
    })
}

/// Each eye of the plain clip with its twin in the mirrored one (eye `k` with the
/// mirror's eye `1 − k`), from frame `from` on, where both were found.
fn mirrored_eye_pairs(
    plain: &[TrackResult],
    mirrored: &[TrackResult],
    from: usize,
) -> Vec<(EyeGaze, EyeGaze)> {
    let mut pairs = Vec::new();
    for (p, m) in plain.iter().zip(mirrored).skip(from) {
        if let (Some(gp), Some(gm)) = (&p.gaze, &m.gaze) {
            for k in 0..2 {
                if let (Some(a), Some(b)) = (gp.eyes[k], gm.eyes[1 - k]) {
                    pairs.push((a, b));
                }
            }
        }
    }
    pairs
}

/// How the tracker searches the landmarks on each frame.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Search {
    /// On the frame and on its mirror image, in turn (the default).
    Alternating,
    /// On both, every frame (`--symmetric`).
    BothWays,
}

/// [`track`] over the first `frames` frames, the landmarks searched as `search` says.
fn track_with(flip: bool, search: Search, frames: u64) -> Tracked {
    let model = common::model();
    let mut lm = FaceLandmarker::new(None).unwrap();
    lm.model.symmetric = search == Search::BothWays;
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let video = common::data().find("video/talking_cap12.mp4", "").unwrap();
    let mut source = open_input(&video, 30.0).unwrap();
    let mut t = Tracker::new(
        &lm,
        &fitter,
        model.neutral_params(),
        TrackerSettings::new(true, 20),
    );
    let mut out = Vec::new();
    let mut calibrated = None;
    while let Some(frame) = source.next_frame() {
        let frame = frame.unwrap();
        if frame.index >= frames {
            break;
        }
        let mut image = frame.image;
        if flip {
            image::imageops::flip_horizontal_in_place(&mut image);
        }
        out.push(t.process(&to_gray(&image), frame.index, frame.timestamp));
        if t.calibration_progress().is_none() && calibrated.is_none() {
            calibrated = Some(out.len());
        }
    }
    let calibrated = calibrated.expect("the calibration ends");
    assert!(
        t.calibrated && calibrated < out.len() / 2,
        "calibrated at {calibrated}"
    );
    (out, calibrated)
}

/// MediaPipe's face on each frame of the talking clip.
fn mediapipe() -> Vec<Option<common::MediaPipeFace>> {
    common::mediapipe_reference("talking_cap12.mediapipe.jsonl")
        .into_iter()
        .map(|(_, faces)| faces.first().copied())
        .collect()
}

/// The mean pitch of both eyes on each frame with both.
fn pitch_of(results: &[TrackResult]) -> Vec<f64> {
    results
        .iter()
        .filter_map(|r| match r.gaze?.eyes {
            [Some(a), Some(b)] => Some((a.pitch + b.pitch) / 2.0),
            _ => None,
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn irises_lie_where_mediapipe_finds_them_the_eyes_turn_as_its_irises_do_and_rest_where_calibrated()
{
    let (ours, calibrated) = &by_default()[0];
    let calibrated = *calibrated;
    let reference = mediapipe();
    let (mut errors, mut yaw, mut offset, mut confident, mut found) =
        (vec![], vec![], vec![], 0, 0);
    for r in &ours[calibrated..] {
        let (Some(gaze), Some(Some(face))) = (&r.gaze, reference.get(r.frame as usize)) else {
            continue;
        };
        let (iris, corners) = (face.iris, face.corners);
        let eye_distance = (corners[3][0] - corners[0][0]).hypot(corners[3][1] - corners[0][1]);
        for (k, e) in gaze.eyes.iter().enumerate() {
            let Some(e) = e else { continue };
            found += 1;
            confident += (e.iris.confidence > 0.5) as usize;
            let c = e.iris.centre;
            errors.push((c[0] - iris[k][0]).hypot(c[1] - iris[k][1]) / eye_distance);
        }
        if let [Some(a), Some(b)] = gaze.eyes {
            yaw.push((a.yaw + b.yaw) / 2.0);
            // MediaPipe's iris offset from its own eye corners' midpoints, image-right +.
            let mid = |i: usize, j: usize| (corners[i][0] + corners[j][0]) / 2.0;
            offset.push(((iris[0][0] - mid(0, 1)) + (iris[1][0] - mid(2, 3))) / 2.0 / eye_distance);
        }
    }
    let error = median(errors);
    let r = common::correlation(&yaw, &offset);
    // Calibration took the person's look at the lens as straight ahead, and their
    // resting eyes as open: after it, the median turn is about 0 and both eyes' closure
    // reads alike (before it, the right eye read 0.04 more closed than the left).
    let model = common::model();
    let at = |n: &str| model.au_index(n).unwrap();
    let after = &ours[calibrated..];
    let unit = |n: &str| {
        median(
            after
                .iter()
                .filter(|r| r.success)
                .map(|r| r.params.au[at(n)] as f64)
                .collect(),
        )
    };
    let (rest_yaw, rest_pitch) = (median(yaw.clone()), median(pitch_of(after)));
    let (left, right) = (unit("Eyes closed left"), unit("Eyes closed right"));
    eprintln!(
        "after calibration: median yaw {rest_yaw:+.3}, pitch {rest_pitch:+.3} rad; Eyes closed \
         left {left:+.3}, right {right:+.3}"
    );
    assert!(
        rest_yaw.abs() < 0.05 && rest_pitch.abs() < 0.05,
        "the rest is straight ahead"
    );
    assert!(
        (left - right).abs() < 0.03 && left.abs() < 0.1,
        "resting eyes read alike and open"
    );
    eprintln!(
        "irises on {} frames: median error {error:.4} of the eye-corner distance, {confident} of \
         {found} eyes confident; eye yaw against MediaPipe's iris offset r = {r:.3}",
        yaw.len()
    );
    assert!(
        yaw.len() as u64 > FRAMES * 9 / 10,
        "both irises on most frames"
    );
    assert!(confident * 10 > found * 9, "open eyes are confident");
    // The bound is 0.05; we measure 0.012.
    assert!(error < 0.03, "median iris error {error:.4}");
    // The person barely looks aside here (MediaPipe's offset moves by 0.005 of the
    // eye-corner distance, a third of a pixel), so the correlation is noise-bound.
    assert!(
        r > 0.7,
        "eye yaw follows MediaPipe's iris offset: r = {r:.3}"
    );
}

#[test]
fn the_mirrored_clip_swaps_the_eyes_and_turns_them_the_other_way() {
    let [(plain, a), (mirrored, b)] = by_default();
    let width = 400.0;
    let (mut iris_gap, mut yaw, mut yaw_mirrored, mut pitch, mut pitch_mirrored) =
        (vec![], vec![], vec![], vec![], vec![]);
    // Once both runs have learnt their resting gaze (each its own: the step at
    // calibration is not a mirror image of the other's).
    for (a, b) in mirrored_eye_pairs(plain, mirrored, *a.max(b)) {
        iris_gap.push((a.iris.centre[0] - (width - 1.0 - b.iris.centre[0])).abs());
        yaw.push(a.yaw);
        yaw_mirrored.push(-b.yaw);
        pitch.push(a.pitch);
        pitch_mirrored.push(b.pitch);
    }
    let gap = median(iris_gap);
    let (ry, rp) = (
        common::correlation(&yaw, &yaw_mirrored),
        common::correlation(&pitch, &pitch_mirrored),
    );
    eprintln!(
        "{} eyes: mirrored iris {gap:.2} px from the plain one's mirror image; yaw r {ry:.3} \
         (against the mirrored eye's negated yaw), pitch r {rp:.3}",
        yaw.len()
    );
    assert!(yaw.len() > plain.len(), "eyes found in both clips");
    assert!(
        gap < 0.5,
        "the iris is found at its mirror image: {gap:.2} px"
    );
    // Searched on the frame alone (before the mirror alternation): gap 0.09 px, yaw r
    // 0.91, pitch 0.89, the landmarks' eye points not mirror images of each other.
    assert!(ry > 0.95, "yaw swaps sign with the eyes: r = {ry:.3}");
    assert!(rp > 0.95, "pitch stays: r = {rp:.3}");
}

/// Asserts that the mirrored clip's per-side units are the plain clip's other side's, and
/// each eye's yaw the other eye's negated, from frame `from` on: r ≥ `bound` for each.
fn assert_every_side_swaps(
    plain: &[TrackResult],
    mirrored: &[TrackResult],
    from: usize,
    bound: f64,
) {
    let model = common::model();
    for unit in facemirror::candide::SIDED_AUS {
        for (mine, other) in [("left", "right"), ("right", "left")] {
            let (i, j) = (
                model.au_index(&format!("{unit} {mine}")).unwrap(),
                model.au_index(&format!("{unit} {other}")).unwrap(),
            );
            let x: Vec<f64> = plain[from..]
                .iter()
                .map(|r| r.params.au[i] as f64)
                .collect();
            let y: Vec<f64> = mirrored[from..]
                .iter()
                .map(|r| r.params.au[j] as f64)
                .collect();
            let r = common::correlation(&x, &y);
            eprintln!("{unit} {mine} against the mirror's {other}: r = {r:.3}");
            assert!(
                r >= bound,
                "{unit} {mine} against the mirror's {other}: r = {r:.3}"
            );
        }
    }
    let (yaw, yaw_mirrored): (Vec<f64>, Vec<f64>) = mirrored_eye_pairs(plain, mirrored, from)
        .iter()
        .map(|(e, f)| (e.yaw, -f.yaw))
        .unzip();
    let r = common::correlation(&yaw, &yaw_mirrored);
    eprintln!(
        "{} eyes: yaw against the mirrored eye's negated yaw r = {r:.3}",
        yaw.len()
    );
    assert!(yaw.len() > plain.len() - from, "eyes found in both clips");
    assert!(r >= bound, "yaw swaps with the eyes: r = {r:.3}");
}

#[test]
fn tracked_as_by_default_the_mirrored_clip_swaps_every_side() {
    // Every other frame searched on its mirror image, the last three searches mixed: the
    // issue's bound, 0.95, for every per-side unit and the yaw. Searched on the frame
    // alone, this fails: the brow lowerer's left side r = 0.73 (0.53 re-encoded).
    let [(plain, a), (mirrored, b)] = by_default();
    assert_every_side_swaps(plain, mirrored, *a.max(b), 0.95);
}

#[test]
fn searched_both_ways_the_mirrored_clip_swaps_every_side_exactly() {
    // The landmarks searched on the frame and its mirror image every frame: the mirrored
    // clip's results are the mirror image of the plain one's (r 1.000; what is left is
    // the frames the detector's scans found apart).
    const SHORT: u64 = 400;
    let [(plain, a), (mirrored, b)] = track_both(Search::BothWays, SHORT);
    assert_every_side_swaps(&plain, &mirrored, a.max(b), 0.99);
}

/// A reference we did not write for each eye on its own: as the clip's eyes blink, each
/// side's Eyes closed unit falls and rises as MediaPipe sees that eye open and shut
/// (dlib's eyes, in `eval-track`, give 0.74 / 0.75 over the whole clip).
#[test]
fn each_eye_closes_as_mediapipe_sees_that_eye_close() {
    let (ours, calibrated) = &by_default()[0];
    let reference = mediapipe();
    let model = common::model();
    let [left, right] =
        ["Eyes closed left", "Eyes closed right"].map(|n| model.au_index(n).unwrap());
    // Per side: ours (closure) and MediaPipe's openness of the same eye.
    let mut sides: [[Vec<f64>; 2]; 2] = Default::default();
    for r in ours[*calibrated..].iter().filter(|r| r.success) {
        let Some(Some(face)) = reference.get(r.frame as usize) else {
            continue;
        };
        // The person's right eye is MediaPipe's eye 0.
        for (k, unit) in [(0, right), (1, left)] {
            sides[k][0].push(r.params.au[unit] as f64);
            sides[k][1].push(face.openness(k));
        }
    }
    let r: Vec<f64> = sides
        .iter()
        .map(|[ours, theirs]| -common::correlation(ours, theirs))
        .collect();
    eprintln!(
        "{} frames: Eyes closed right ~ MediaPipe's eye 0 r {:.3}, left ~ eye 1 r {:.3}",
        sides[0][0].len(),
        r[0],
        r[1]
    );
    // Measured 0.868 / 0.833 (the whole clip, `track`: 0.884 / 0.829); the issue asks 0.7.
    assert!(sides[0][0].len() > 500, "{} frames", sides[0][0].len());
    assert!(r[0] > 0.75 && r[1] > 0.75, "each eye: r {r:.3?}");
}
