//! The tracker over time, end to end, against references it did not make: two real
//! webcam clips against the points dlib finds on every frame, and moving sequences made
//! from val photos against their true points. Each stillness measure has its
//! responsiveness twin: points steadier than dlib's and AUs that follow dlib's mouth,
//! eyes and brows; a still face that stays put and a moving, rolling, cut face that is
//! kept.

mod common;

use facemirror::candide::CandideModel;
use facemirror::detect::to_gray;
use facemirror::eval::sequence::{placements, MovingSequence, Placement};
use facemirror::eval::{eval_clip, eval_sequence, val_photos};
use facemirror::eval::{ClipReport, SequenceReport};
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, Tracker, TrackerSettings};
use image::GrayImage;

fn clip(model: &CandideModel, lm: &FaceLandmarker, name: &str) -> (ClipReport, f64) {
    clip_calibrated(model, lm, name, 0)
}

/// [`clip`] with the SUs calibrated on the first `calibrate` neutral frames and held (as
/// the window and `track` do by default); the fresh fits then hold them too.
fn clip_calibrated(
    model: &CandideModel,
    lm: &FaceLandmarker,
    name: &str,
    calibrate: usize,
) -> (ClipReport, f64) {
    let data = common::data();
    let video = data.find(&format!("video/{name}.mp4"), "").unwrap();
    let reference = data
        .find(&format!("video/reference/{name}.dlib.jsonl"), "")
        .unwrap();
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    // The tracked AUs against a fresh fit of the reported points (every 10th frame).
    let all: Vec<usize> = (0..model.sus.len()).collect();
    let free: &[usize] = if calibrate == 0 { &all } else { &[] };
    // With per-frame SUs the mouth's AUs trade against the mouth's SUs along a flat
    // valley (a warm and a cold start part by up to 0.13 on the lips' sides), so there
    // the jaw and the eyes are compared; with held SUs, every driven AU.
    let checked: Vec<usize> = if calibrate == 0 {
        ["Jaw drop", "Eyes closed left", "Eyes closed right"]
            .iter()
            .filter_map(|n| model.au_index(n))
            .collect()
    } else {
        fitter.settings.driven_aus.clone()
    };
    let mut worst = 0f64;
    let (c, _) = eval_clip(
        &video,
        &reference,
        lm,
        &fitter,
        model,
        &TrackerSettings::new(true, calibrate),
        |t, r| {
            if r.success && r.frame % 10 == 0 {
                let mut fresh = fitter
                    .fit_units(
                        &r.points,
                        &r.params.su,
                        free,
                        facemirror::fit::History::NONE,
                    )
                    .unwrap()
                    .params;
                // The eyes measured from the person's rest to shut, as the tracker does.
                t.eye_closure.apply(&fitter, &mut fresh.au);
                for &i in &checked {
                    worst = worst.max((fresh.au[i] - r.params.au[i]).abs() as f64);
                }
            }
        },
    )
    .unwrap();
    eprintln!(
        "{name}: {}\n{}, worst AU against a fresh fit {worst:.3}",
        ClipReport::HEADER,
        c.row()
    );
    (c, worst)
}

/// Photo `k` of the six evenly spread val photos: its name, gray image and true points.
fn val_photo(k: usize) -> (String, GrayImage, Vec<[f64; 2]>) {
    let (photo, truth) = val_photos(&common::data(), 6).unwrap().swap_remove(k);
    let gray = to_gray(&facemirror::imageio::load_rgb(&photo).unwrap());
    let name = photo.file_stem().unwrap().to_string_lossy().into_owned();
    (name, gray, truth)
}

#[test]
fn the_talking_clip_is_mirrored() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let (c, worst) = clip(&model, &lm, "talking_cap12");
    assert_eq!(c.frames, 1337);
    // The points agree with dlib's and are steadier than dlib's...
    assert!(c.agreement >= 0.97, "agreement {:.3}", c.agreement);
    assert!(
        c.jitter <= 0.8 * c.reference_jitter,
        "jitter {:.4} against dlib's {:.4}",
        c.jitter,
        c.reference_jitter
    );
    // ...and the head follows the face: mouth, eyes and brows over time.
    assert!(
        c.mouth_r >= 0.85,
        "jaw drop ~ mouth opening r = {:.2}",
        c.mouth_r
    );
    assert!(
        c.eyes_r >= 0.6,
        "eyes closed ~ eye closure r = {:.2}",
        c.eyes_r
    );
    assert!(
        c.brows_r >= 0.5,
        "brow raisers ~ brow height r = {:.2}",
        c.brows_r
    );
    assert!(
        worst < 0.1,
        "tracked AUs differ from a fresh fit by {worst:.3}"
    );
}

/// With the SUs held (the default of the window and `track`), the Jaw drop follows dlib's
/// mouth opening, the brow units dlib's brow height and each eye's units dlib's eye of
/// that side.
#[test]
fn the_talking_clip_with_held_sus_moves_brows_and_each_eye() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let (c, worst) = clip_calibrated(&model, &lm, "talking_cap12", 20);
    // The bound for the mouth: 0.919 with the Upper lip raisers held near neutral
    // (`facemirror::fit::UPPER_LIP_PRIOR_SCALE`), 0.898 without, when the fit traded a
    // dropped jaw for a lowered upper lip.
    assert!(
        c.mouth_r >= 0.9,
        "jaw drop ~ mouth opening r = {:.3}",
        c.mouth_r
    );
    assert!(
        c.brows_r >= 0.7,
        "brow raisers ~ brow height r = {:.2}",
        c.brows_r
    );
    // The bound: each eye's lids placed by its own patch's reading give 0.73 /
    // 0.74 (the landmark model's lids alone 0.69–0.70).
    for (side, r) in ["left", "right"].iter().zip(c.eye_sides_r) {
        assert!(
            r >= 0.7,
            "eyes closed {side} ~ dlib's {side} eye r = {r:.2}"
        );
    }
    assert!(
        worst < 0.1,
        "tracked AUs differ from a fresh fit by {worst:.3}"
    );
}

#[test]
fn the_moving_clip_is_kept() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let (c, _) = clip(&model, &lm, "moving_capture5");
    assert!(c.tracked >= 0.98, "tracked {:.3}", c.tracked);
    assert!(c.agreement >= 0.95, "agreement {:.3}", c.agreement);
    assert!(
        c.jitter <= 0.9 * c.reference_jitter,
        "jitter {:.4} against dlib's {:.4}",
        c.jitter,
        c.reference_jitter
    );
}

#[test]
fn moving_sequences_are_tracked_through_roll_scale_light_and_a_cut() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    // Three of the six evenly spread val photos (the others are for `eval-track`).
    for k in [1usize, 3, 5] {
        let (name, gray, truth) = val_photo(k);
        let seq = MovingSequence::new(&gray, &truth, 100.0, k as u64);
        let (s, _) = eval_sequence(&seq, &lm, &fitter, &model, &TrackerSettings::new(true, 0));
        eprintln!("{name}: {}\n{}", SequenceReport::HEADER, s.row());
        assert!(s.tracked >= 0.97, "{name}: tracked {:.3}", s.tracked);
        assert!(
            s.mean_error <= 0.045,
            "{name}: mean error {:.4}",
            s.mean_error
        );
        assert!(s.drift.abs() <= 0.003, "{name}: drift {:+.4}", s.drift);
        assert!(
            s.still_jitter <= 0.0044,
            "{name}: jitter {:.4}",
            s.still_jitter
        );
        assert!(
            s.reacquire <= 3,
            "{name}: re-acquired after {}",
            s.reacquire
        );
        assert!(s.off_face <= 0.01, "{name}: off the face {:.3}", s.off_face);
    }
}

#[test]
fn a_still_face_stays_where_a_fresh_search_puts_it() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let (_, gray, truth) = val_photo(3);
    let still = vec![placements(3)[0]; 120];
    let seq = MovingSequence::with_placements(&gray, &truth, 100.0, 3, still);
    let mut t = Tracker::new(
        &lm,
        &fitter,
        model.neutral_params(),
        TrackerSettings::new(true, 0),
    );
    let tracked: Vec<Vec<[f64; 2]>> = (0..seq.len())
        .map(|i| t.process(&seq.frame(i), i as u64, i as f64 / 30.0).points)
        .collect();
    // Fresh searches from a detection box on the same frames.
    let fresh: Vec<Vec<[f64; 2]>> = (0..seq.len())
        .step_by(10)
        .map(|i| lm.run_gray(&seq.frame(i)).faces[0].fit.points.clone())
        .collect();
    let error = |i: usize| facemirror::asm::nme(&tracked[i], &seq.truth(0));
    // Means over 50 frames: the smoothed points' error wanders by ±0.003 over a few
    // frames under the sensor noise; a walk away would show between the halves.
    let early = (10..60).map(error).sum::<f64>() / 50.0;
    let late = (70..120).map(error).sum::<f64>() / 50.0;
    let gap = (0..fresh.len())
        .map(|k| facemirror::asm::nme(&tracked[10 * k], &fresh[k]))
        .sum::<f64>()
        / fresh.len() as f64;
    eprintln!("still face: error {early:.4} over frames 10-59, {late:.4} over 70-119; {gap:.4} from a fresh search");
    assert!(
        (late - early).abs() < 0.002,
        "a still face walked: {early:.4} -> {late:.4}"
    );
    assert!(
        gap < 0.02,
        "tracked points are {gap:.4} from a fresh search"
    );
}

#[test]
fn a_check_that_finds_the_tracked_face_leaves_its_points_where_they_are() {
    // The same frame over and over, unsmoothed: the tracked points settle, and the
    // checks (every 10th frame, the detector around the face) must not move them.
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let (_, gray, _) = val_photo(3);
    let mut t = Tracker::new(
        &lm,
        &fitter,
        model.neutral_params(),
        TrackerSettings::new(false, 0),
    );
    let runs: Vec<_> = (0..45)
        .map(|i| t.process(&gray, i, i as f64 / 30.0))
        .collect();
    let checks: Vec<u64> = runs
        .iter()
        .filter(|r| r.ms.detect > 0.0)
        .map(|r| r.frame)
        .collect();
    assert!(checks.len() >= 4, "the detector ran on frames {checks:?}");
    let step = |i: usize| {
        runs[i]
            .points
            .iter()
            .zip(&runs[i - 1].points)
            .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
            .fold(0.0, f64::max)
    };
    // Settled by frame 10 (steps of 10⁻⁵ pixel, rounding; frame 8 with one search a
    // frame, before the last three searches were mixed); a search from a check's box
    // lands a hundredth of a pixel and more away.
    for i in 10..runs.len() {
        assert!(
            step(i) < 1e-3,
            "frame {i} moved {:.5} px (checks on frames {checks:?})",
            step(i)
        );
    }
}

#[test]
fn faces_rolled_up_to_35_degrees_are_acquired() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let (_, gray, truth) = val_photo(1);
    for deg in [-35.0f64, -20.0, 20.0, 35.0] {
        let p = Placement {
            roll: deg.to_radians(),
            ..placements(1)[0]
        };
        let seq = MovingSequence::with_placements(&gray, &truth, 100.0, 1, vec![p; 8]);
        let mut t = Tracker::new(
            &lm,
            &fitter,
            model.neutral_params(),
            TrackerSettings::new(true, 0),
        );
        let first = (0..seq.len()).find(|&i| {
            let r = t.process(&seq.frame(i), i as u64, i as f64 / 30.0);
            r.success && facemirror::asm::nme(&r.points, &seq.truth(i)) < 0.10
        });
        eprintln!("rolled {deg}°: acquired on frame {first:?}");
        assert!(first.is_some_and(|f| f <= 3), "rolled {deg}°: {first:?}");
    }
}
