//! The tracker's smoothing and fit against landmarks with known motion: a still face is
//! held still, a change is followed within two frames, and the tracked parameters are a
//! fresh fit of the points the tracker reports.

mod common;

use facemirror::asm::bounding_box;
use facemirror::asm::AsmFit;
use facemirror::candide::{CandideModel, Params};
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, FoundFace, TrackResult, Tracker, TrackerSettings};

/// A face 250 px/unit in a 640×480 frame, with the given jaw drop.
fn face(model: &CandideModel, jaw: f32) -> Params {
    let mut p = model.neutral_params();
    p.pose.scale = 250.0;
    p.pose.translation = glam::Vec3::new(320.0, 240.0, 0.0);
    p.au[model.au_index("Jaw drop").unwrap()] = jaw;
    p
}

/// Feeds the landmarks of `params(i)` with Gaussian-ish noise of `noise` px to a tracker.
fn run(
    model: &CandideModel,
    smooth: bool,
    noise: f32,
    frames: usize,
    params: impl Fn(usize) -> Params,
) -> Vec<TrackResult> {
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    let settings = TrackerSettings {
        smooth,
        ..TrackerSettings::default()
    };
    let mut t = Tracker::new(&lm, &fitter, model.neutral_params(), settings);
    let mut rng = common::Rng::new(11);
    (0..frames)
        .map(|i| {
            let points: Vec<[f64; 2]> = fitter
                .synthetic_points(&params(i))
                .iter()
                .map(|p| {
                    // Near-Gaussian, σ = noise.
                    let mut n = || rng.near_gaussian() as f64;
                    [p[0] + noise as f64 * n(), p[1] + noise as f64 * n()]
                })
                .collect();
            let fit = AsmFit {
                quality: vec![1.0; points.len()],
                confidence: 1.0,
                stages: 5,
                points: points.clone(),
            };
            t.process_landmarks(
                Some(FoundFace {
                    face_box: bounding_box(&points),
                    fit,
                }),
                i as u64,
                i as f64 / 30.0,
            )
        })
        .collect()
}

#[test]
fn a_jaw_drop_step_reaches_the_head_within_two_frames() {
    let model = common::model();
    let jaw = model.au_index("Jaw drop").unwrap();
    for smooth in [true, false] {
        let r = run(&model, smooth, 0.3, 30, |i| {
            face(&model, if i < 15 { 0.0 } else { 0.8 })
        });
        let before = r[10..15]
            .iter()
            .map(|r| r.params.au[jaw])
            .fold(0.0, f32::max);
        assert!(before < 0.1, "jaw drop {before:.3} before the step");
        let frames = (15..30)
            .find(|&i| r[i].params.au[jaw] >= 0.9 * 0.8)
            .map(|i| i - 15);
        let seen: Vec<String> = r[14..20]
            .iter()
            .map(|r| format!("{:.2}", r.params.au[jaw]))
            .collect();
        eprintln!(
            "smoothing {smooth}: jaw drop around the step {seen:?}, 90 % after {frames:?} frames"
        );
        assert!(
            frames.is_some_and(|f| f <= 2),
            "smoothing {smooth}: jaw drop {seen:?} does not reach 0.72 within 2 frames"
        );
    }
}

#[test]
fn a_still_face_with_noisy_points_is_held_still() {
    let model = common::model();
    let jaw = model.au_index("Jaw drop").unwrap();
    let smooth = run(&model, true, 1.0, 60, |_| face(&model, 0.3));
    let raw = run(&model, false, 1.0, 60, |_| face(&model, 0.3));
    let series = |r: &[TrackResult], f: &dyn Fn(&TrackResult) -> f64| {
        r[10..].iter().map(f).collect::<Vec<f64>>()
    };
    let jaw_of = |r: &TrackResult| r.params.au[jaw] as f64;
    let yaw_of = |r: &TrackResult| r.params.pose.rotation.y.to_degrees() as f64;
    let point_of = |r: &TrackResult| r.points[30][0];
    for (name, f) in [
        ("jaw drop", &jaw_of as &dyn Fn(&TrackResult) -> f64),
        ("yaw (degrees)", &yaw_of),
        ("nose tip x (px)", &point_of),
    ] {
        let (s, r) = (
            common::standard_deviation(&series(&smooth, f)),
            common::standard_deviation(&series(&raw, f)),
        );
        eprintln!("still face, σ of {name}: {r:.4} raw, {s:.4} smoothed");
        assert!(s < 0.6 * r, "{name}: σ {r:.4} raw, {s:.4} smoothed");
    }
    // Held still where the face is: the smoothed jaw drop stays near the true one.
    let m = series(&smooth, &jaw_of).iter().sum::<f64>() / 50.0;
    assert!((m - 0.3).abs() < 0.08, "mean jaw drop {m:.3} for 0.3");
}

#[test]
fn tracked_parameters_are_a_fresh_fit_of_the_reported_points() {
    let model = common::model();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let jaw = model.au_index("Jaw drop").unwrap();
    // The eyes' driven units are their sides (the symmetric one stays 0).
    let eyes = ["Eyes closed left", "Eyes closed right"].map(|n| model.au_index(n).unwrap());
    // The jaw opens and closes, the head turns a little.
    let r = run(&model, true, 0.5, 60, |i| {
        let mut p = face(&model, (0.5 - 0.5 * (i as f32 / 6.0).cos()) * 0.9);
        p.pose.rotation.y = 0.2 * (i as f32 / 9.0).sin();
        p
    });
    let all: Vec<usize> = (0..model.sus.len()).collect();
    let mut worst = 0f32;
    for t in &r[5..] {
        let fresh = fitter
            .fit_units(
                &t.points,
                &model.neutral_params().su,
                &all,
                facemirror::fit::History::NONE,
            )
            .unwrap();
        for au in [jaw, eyes[0], eyes[1]] {
            worst = worst.max((fresh.params.au[au] - t.params.au[au]).abs());
        }
    }
    eprintln!("tracked against a fresh fit of the same points: worst AU difference {worst:.4}");
    assert!(worst < 0.03, "worst AU difference {worst:.4}");
    // And the jaw follows the motion (not a constant).
    let range = r[5..].iter().map(|t| t.params.au[jaw]).fold(0.0, f32::max)
        - r[5..].iter().map(|t| t.params.au[jaw]).fold(1.0, f32::min);
    assert!(
        range > 0.7,
        "the tracked jaw drop moves over {range:.2} for 0.9"
    );
}
