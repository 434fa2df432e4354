//! The tracker end to end on a moving sequence made from a real val photo: the photo is
//! moved, turned and scaled over time inside a 640×480 frame with sensor noise, its true
//! points transformed the same way.

mod common;

use facemirror::asm::nme;
use facemirror::candide::CandideModel;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, TrackResult, Tracker, TrackerSettings};
use image::{GrayImage, Luma};

/// Frames 0–19 still, 20–49 moving (60 px right, 12° roll, 10 % larger), 50–69 still,
/// 70–89 moving back.
fn motion(i: usize) -> (f64, f64, f64) {
    let t = match i {
        0..=19 => 0.0,
        20..=49 => (i - 20) as f64 / 30.0,
        50..=69 => 1.0,
        _ => 1.0 - (i - 70) as f64 / 20.0,
    };
    (60.0 * t, 12f64.to_radians() * t, 1.0 + 0.1 * t)
}

fn sequence(noise: f32) -> Vec<(GrayImage, Vec<[f64; 2]>)> {
    let photo = common::data()
        .find("faces68/val.manifest.txt", "")
        .unwrap()
        .with_file_name("val")
        .join("helen_train_1385689774_1.jpg");
    let gray = to_gray(&facemirror::imageio::load_rgb(&photo).unwrap());
    let truth = facemirror::asm::read_pts(&photo.with_extension("pts")).unwrap();
    let src = facemirror::asm::FloatImage::from_gray(&gray);
    let c = facemirror::asm::centroid(&truth);
    let mut rng = common::Rng::new(3);
    (0..90)
        .map(|i| {
            let (dx, a, s) = motion(i);
            // Frame point q = R(a)·s·(p − c) + (260 + dx, 240).
            let (sin, cos) = a.sin_cos();
            let fwd = |p: [f64; 2]| {
                let (x, y) = (p[0] - c[0], p[1] - c[1]);
                [
                    s * (cos * x - sin * y) + 260.0 + dx,
                    s * (sin * x + cos * y) + 240.0,
                ]
            };
            let img = GrayImage::from_fn(640, 480, |x, y| {
                let (u, v) = (x as f64 - 260.0 - dx, y as f64 - 240.0);
                let (px, py) = (
                    (cos * u + sin * v) / s + c[0],
                    (-sin * u + cos * v) / s + c[1],
                );
                let inside =
                    px >= 0.0 && py >= 0.0 && px < gray.width() as f64 && py < gray.height() as f64;
                let g = if inside { src.sample(px, py) } else { 110.0 };
                let noise = rng.range(-noise, noise);
                Luma([(g + noise).clamp(0.0, 255.0) as u8])
            });
            (img, truth.iter().map(|&p| fwd(p)).collect())
        })
        .collect()
}

fn run(
    model: &CandideModel,
    lm: &FaceLandmarker,
    seq: &[(GrayImage, Vec<[f64; 2]>)],
    smooth: bool,
) -> Vec<TrackResult> {
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    let settings = TrackerSettings {
        smooth,
        ..TrackerSettings::default()
    };
    let mut t = Tracker::new(lm, &fitter, model.neutral_params(), settings);
    seq.iter()
        .enumerate()
        .map(|(i, (img, _))| t.process(img, i as u64, i as f64 / 30.0))
        .collect()
}

#[test]
fn a_moving_face_is_tracked_and_the_smoothed_output_does_not_trail() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let seq = sequence(6.0);
    let smoothed = run(&model, &lm, &seq, true);
    let raw = run(&model, &lm, &seq, false);
    let tracked = smoothed.iter().filter(|r| r.success).count();
    assert!(tracked >= 86, "{tracked} of 90 frames tracked");
    let errors: Vec<f64> = smoothed
        .iter()
        .zip(&seq)
        .filter(|(r, _)| r.success)
        .map(|(r, (_, truth))| nme(&r.points, truth))
        .collect();
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let worst = errors.iter().cloned().fold(0.0, f64::max);
    eprintln!("{tracked}/90 tracked, NME mean {mean:.4}, worst {worst:.4}");
    assert!(
        mean < 0.06 && worst < 0.10,
        "landmark NME mean {mean:.4}, worst {worst:.4}"
    );
    // No trailing: while moving, the smoothed translation stays near the raw one.
    let lag: Vec<f64> = (20..50)
        .map(|i| {
            let (a, b) = (&smoothed[i].params.pose, &raw[i].params.pose);
            ((a.translation.x - b.translation.x) as f64).abs()
        })
        .collect();
    let lag = lag.iter().sum::<f64>() / lag.len() as f64;
    eprintln!("smoothed translation trails the raw one by {lag:.2} px");
    // Measured 1.17 px with β = 12 (1.97 with β = 4); the face moves 2 px a frame.
    assert!(
        lag < 1.6,
        "smoothed translation trails the raw one by {lag:.2} px"
    );
    // The tracker acquires once, then tracks.
    assert_eq!(smoothed[0].state.name(), "acquire");
    assert!(
        smoothed[1..]
            .iter()
            .filter(|r| r.state.name() == "track")
            .count()
            >= 85
    );
}

/// Jitter on the still stretches (frames 5–19 and 55–69): the mean distance of each
/// frame's value from the midpoint of its neighbours (a second difference, blind to a
/// slow drift), for the rotation in degrees (sum of the three angles) and the AUs (sum).
fn still_jitter(results: &[TrackResult]) -> (f64, f64) {
    let frames: Vec<usize> = (6..19).chain(56..69).collect();
    let (mut rot, mut au) = (0.0, 0.0);
    for &i in &frames {
        let (a, b, c) = (
            &results[i - 1].params,
            &results[i].params,
            &results[i + 1].params,
        );
        let r = b.pose.rotation - 0.5 * (a.pose.rotation + c.pose.rotation);
        rot += (r.abs().element_sum() as f64).to_degrees();
        au += (0..b.au.len())
            .map(|k| (b.au[k] - 0.5 * (a.au[k] + c.au[k])).abs() as f64)
            .sum::<f64>();
    }
    let n = frames.len() as f64;
    (rot / n, au / n)
}

/// Sensor noise of the jitter test's sequence (± grey levels, uniform).
const NOISY: f32 = 20.0;

#[test]
fn smoothing_cuts_jitter_on_a_still_face() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let seq = sequence(NOISY);
    let smoothed = run(&model, &lm, &seq, true);
    let raw = run(&model, &lm, &seq, false);
    let (rot_s, au_s) = still_jitter(&smoothed);
    let (rot_r, au_r) = still_jitter(&raw);
    eprintln!("still-face jitter per frame: rotation {rot_r:.3}° → {rot_s:.3}°, AUs {au_r:.4} → {au_s:.4}");
    assert!(
        rot_s < 0.5 * rot_r,
        "rotation jitter {rot_r:.3}° → {rot_s:.3}°"
    );
    assert!(au_s < 0.5 * au_r, "AU jitter {au_r:.4} → {au_s:.4}");
}
