//! The CANDIDE-3 fitter: synthetic recovery, real faces, degenerate input.

mod common;

use facemirror::candide::{CandideModel, Params, Pose};
use facemirror::fit::{CandideFitter, FitError, FitSettings};
use glam::Vec3;

/// Face scale, pixels per model unit: a close face in a 1080p frame (outer eye corners 330–420 px
/// apart).
const SCALE: (f32, f32) = (350.0, 450.0);

fn fitter(model: &CandideModel) -> CandideFitter {
    CandideFitter::new(model, FitSettings::new(model))
}

/// A random pose within yaw/pitch ±30°, roll ±20°, a face of [`SCALE`] in a 1920×1080
/// frame, and random driven AUs within their usual range; the Upper lip raisers, which the
/// fit holds near neutral ([`facemirror::fit::UPPER_LIP_PRIOR_SCALE`]), at 0 (their own
/// test is `an_open_mouth_is_read_as_a_dropped_jaw_and_a_raised_lip_still_shows`).
fn random_params(model: &CandideModel, f: &CandideFitter, rng: &mut common::Rng) -> Params {
    let mut p = model.neutral_params();
    p.pose = Pose {
        rotation: Vec3::new(
            rng.range(-30.0, 30.0).to_radians(),
            rng.range(-30.0, 30.0).to_radians(),
            rng.range(-20.0, 20.0).to_radians(),
        ),
        translation: Vec3::new(rng.range(800.0, 1120.0), rng.range(440.0, 640.0), 0.0),
        scale: rng.range(SCALE.0, SCALE.1),
    };
    for &i in &f.settings.driven_aus {
        let name = model.aus[i].name.to_ascii_lowercase();
        p.au[i] = if name == "jaw drop" {
            rng.range(0.0, 0.8)
        } else if name.starts_with("upper lip raiser") {
            // Drawn all the same, so that the other units' draws stay as they were.
            rng.range(-0.5, 0.5) * 0.0
        } else {
            rng.range(-0.5, 0.5)
        };
    }
    // A split unit's sides: one value, the sides up to 0.2 apart.
    for pair in model.side_pairs() {
        let (l, r) = (pair.left, pair.right);
        if f.settings.driven_aus.contains(&l) && f.settings.driven_aus.contains(&r) {
            let d = rng.range(-0.1, 0.1);
            let m = p.au[l];
            p.au[l] = m + d;
            p.au[r] = m - d;
        }
    }
    p
}

/// How far one side of a split unit may miss: each side has half the points (an eye's
/// four lid points, not eight), so its noise is larger than the unit's. With the sides
/// free, the units' own bound is 0.06 (0.05 when every unit was symmetric).
const SIDE_TOLERANCE: f32 = 0.13;

#[test]
fn synthetic_pose_and_aus_are_recovered_from_noisy_points() {
    let model = common::model();
    let f = fitter(&model);
    let mut rng = common::Rng::new(7);
    let trials = 200;
    let mut good = 0;
    let mut worst = Vec::new();
    for _ in 0..trials {
        let truth = random_params(&model, &f, &mut rng);
        let pts = noisy_points(&f, &truth, &mut rng);
        let fit = f
            .fit(&pts, &truth.su, facemirror::fit::History::NONE)
            .unwrap();
        let rot_err = (fit.params.pose.rotation - truth.pose.rotation)
            .abs()
            .max_element()
            .to_degrees();
        // Each unit, a split one by the mean of its sides; and each side alone.
        let err = |i: usize| (fit.params.au[i] - truth.au[i]).abs();
        let pairs = model.side_pairs();
        let sided = |i: usize| pairs.iter().any(|p| p.left == i || p.right == i);
        let au_err = f
            .settings
            .driven_aus
            .iter()
            .filter(|&&i| !sided(i))
            .map(|&i| err(i))
            .chain(pairs.iter().map(|p| {
                (0.5 * (fit.params.au[p.left] + fit.params.au[p.right])
                    - 0.5 * (truth.au[p.left] + truth.au[p.right]))
                    .abs()
            }))
            .fold(0.0f32, f32::max);
        let side_err = pairs
            .iter()
            .flat_map(|p| [err(p.left), err(p.right)])
            .fold(0.0f32, f32::max);
        if rot_err < 2.0 && au_err < 0.06 && side_err < SIDE_TOLERANCE {
            good += 1;
        } else {
            worst.push((rot_err, au_err, side_err));
        }
    }
    assert!(
        good as f64 >= 0.95 * trials as f64,
        "{good} of {trials} recovered; misses (rotation °, AU, side): {worst:?}"
    );
}

/// The points of `truth` with Gaussian noise, σ = 1 px (Box–Muller).
fn noisy_points(f: &CandideFitter, truth: &Params, rng: &mut common::Rng) -> Vec<[f64; 2]> {
    let mut pts = f.synthetic_points(truth);
    for p in pts.iter_mut() {
        let (u1, u2) = (rng.range(1e-6, 1.0) as f64, rng.range(0.0, 1.0) as f64);
        let r = (-2.0 * u1.ln()).sqrt();
        p[0] += r * (std::f64::consts::TAU * u2).cos();
        p[1] += r * (std::f64::consts::TAU * u2).sin();
    }
    pts
}

/// Fits [`noisy_points`] of `truth` from neutral.
fn fit_noisy(f: &CandideFitter, truth: &Params, rng: &mut common::Rng) -> Params {
    let pts = noisy_points(f, truth, rng);
    f.fit(&pts, &truth.su, facemirror::fit::History::NONE)
        .unwrap()
        .params
}

#[test]
fn an_open_mouth_is_read_as_a_dropped_jaw_and_a_raised_lip_still_shows() {
    let model = common::model();
    let f = fitter(&model);
    let at = |n: &str| model.au_index(n).unwrap();
    let (jaw, lips) = (
        at("Jaw drop"),
        [at("Upper lip raiser left"), at("Upper lip raiser right")],
    );
    let mut rng = common::Rng::new(11);
    let mut posed = |set: &[(usize, f32)]| {
        let mut p = random_params(&model, &f, &mut rng);
        p.au.iter_mut().for_each(|a| *a = 0.0);
        for &(i, v) in set {
            p.au[i] = v;
        }
        fit_noisy(&f, &p, &mut rng)
    };
    for trial in 0..20 {
        // A dropped jaw: all of it in the Jaw drop, none in the upper lip.
        let open = 0.1 + 0.03 * trial as f32;
        let fit = posed(&[(jaw, open)]);
        let lip = lips.map(|i| fit.au[i]);
        assert!(
            (fit.au[jaw] - open).abs() < 0.05 && lip.iter().all(|v| v.abs() < 0.05),
            "a Jaw drop of {open:.2} read as {:.3}, the upper lip {lip:.3?}",
            fit.au[jaw]
        );
        // A raised upper lip, the jaw shut: the lip rises, held back to about half by its
        // prior (measured 0.22–0.33 of 0.6), and the jaw takes a little of it (up to
        // 0.055).
        let fit = posed(&[(lips[0], 0.6), (lips[1], 0.6)]);
        let lip = lips.map(|i| fit.au[i]);
        assert!(
            lip.iter().all(|&v| v > 0.2) && fit.au[jaw].abs() < 0.1,
            "an Upper lip raiser of 0.6 read as {lip:.3?}, the Jaw drop {:.3}",
            fit.au[jaw]
        );
    }
}

#[test]
fn degenerate_points_are_refused() {
    let model = common::model();
    let f = fitter(&model);
    let su = vec![0.0; model.sus.len()];
    assert!(matches!(
        f.fit(&[[1.0, 2.0]; 10], &su, facemirror::fit::History::NONE),
        Err(FitError::PointCount(10))
    ));
    let mut nan = vec![[100.0, 100.0]; 68];
    nan[5][1] = f64::NAN;
    assert!(matches!(
        f.fit(&nan, &su, facemirror::fit::History::NONE),
        Err(FitError::NotFinite(5))
    ));
    assert!(matches!(
        f.fit(&vec![[50.0, 50.0]; 68], &su, facemirror::fit::History::NONE),
        Err(FitError::Degenerate(_))
    ));
}

fn val_faces() -> Vec<(std::path::PathBuf, Vec<[f64; 2]>)> {
    let dir = common::data()
        .find("faces68/val.manifest.txt", "")
        .unwrap()
        .with_file_name("val");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "pts"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let pts = facemirror::asm::read_pts(&p).unwrap();
            (p, pts)
        })
        .collect()
}

#[test]
fn the_neutral_model_fits_the_mean_face_everywhere() {
    // The Procrustes mean of the val shapes, 200 px between the outer eye corners.
    let shapes: Vec<Vec<[f64; 2]>> = val_faces().into_iter().map(|f| f.1).collect();
    let (mean, _) = facemirror::asm::generalised_procrustes(&shapes, 1e-9, 50);
    let iod = (mean[36][0] - mean[45][0]).hypot(mean[36][1] - mean[45][1]);
    let mean: Vec<[f64; 2]> = mean
        .iter()
        .map(|p| [320.0 + p[0] * 200.0 / iod, 240.0 + p[1] * 200.0 / iod])
        .collect();
    let model = common::model();
    let mut settings = FitSettings::new(&model);
    settings.driven_aus.clear();
    let f = CandideFitter::new(&model, settings);
    // Neutral: no AUs; the SUs adapt the model to the mean person.
    let sus: Vec<usize> = (0..model.sus.len()).collect();
    let fit = f
        .fit_units(&mean, &[], &sus, facemirror::fit::History::NONE)
        .unwrap();
    let worst = fit
        .model_points
        .iter()
        .zip(&mean)
        .map(|(m, p)| (m[0] - p[0]).hypot(m[1] - p[1]) / 200.0)
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    // Measured: mean 0.015, worst point (63, inner upper lip) 0.039 of the eye-corner
    // distance.
    assert!(fit.residual < 0.02, "mean residual {:.4}", fit.residual);
    assert!(
        worst.1 < 0.05,
        "landmark {} is off by {:.3}",
        worst.0,
        worst.1
    );
    assert!(
        fit.params.pose.rotation.abs().max_element() < 0.1,
        "{:?}",
        fit.params.pose
    );
}

#[test]
fn real_val_faces_fit_with_a_small_reprojection_error() {
    let model = common::model();
    let f = fitter(&model);
    let all_sus: Vec<usize> = (0..model.sus.len()).collect();
    let faces = val_faces();
    let mut total = 0.0;
    for (_, pts) in &faces {
        let fit = f
            .fit_units(pts, &[], &all_sus, facemirror::fit::History::NONE)
            .unwrap();
        assert!(fit
            .params
            .au
            .iter()
            .chain(&fit.params.su)
            .all(|v| v.is_finite()));
        total += fit.residual;
    }
    let mean = total / faces.len() as f64;
    // Measured 0.0216 on the 200 val faces' true points.
    assert!(mean < 0.025, "mean reprojection error {mean:.4}");
}

#[test]
fn calibration_recovers_the_shape_units_of_one_person() {
    let model = common::model();
    let f = fitter(&model);
    let mut rng = common::Rng::new(11);
    let mut person = model.neutral_params();
    for name in [
        "Head height",
        "Eyes width",
        "Mouth width",
        "Eyes vertical position",
    ] {
        let i = model.su_index(name).unwrap();
        person.su[i] = rng.range(-0.3, 0.3);
    }
    let frames: Vec<Vec<[f64; 2]>> = (0..8)
        .map(|_| {
            let mut p = random_params(&model, &f, &mut rng);
            p.au.iter_mut().for_each(|a| *a = 0.0);
            p.su = person.su.clone();
            let mut pts = f.synthetic_points(&p);
            for q in pts.iter_mut() {
                q[0] += rng.range(-1.0, 1.0) as f64;
                q[1] += rng.range(-1.0, 1.0) as f64;
            }
            pts
        })
        .collect();
    let sus: Vec<usize> = (0..model.sus.len()).collect();
    let su = f.calibrate(&frames, &sus).unwrap();
    for name in [
        "Head height",
        "Eyes width",
        "Mouth width",
        "Eyes vertical position",
    ] {
        let i = model.su_index(name).unwrap();
        assert!(
            (su[i] - person.su[i]).abs() < 0.05,
            "{name}: {} vs {}",
            su[i],
            person.su[i]
        );
    }
}

/// A frontal-ish face (yaw 12°, pitch −8°, roll 5°) of 400 px/unit with `set` applied,
/// fitted from its points with 1 px of noise: the fitted AUs.
fn fit_with(model: &CandideModel, f: &CandideFitter, set: &[(&str, f32)], seed: u64) -> Vec<f32> {
    let mut truth = model.neutral_params();
    truth.pose = Pose {
        rotation: Vec3::new(12f32.to_radians(), -8f32.to_radians(), 5f32.to_radians()),
        translation: Vec3::new(960.0, 540.0, 0.0),
        scale: 400.0,
    };
    for &(name, v) in set {
        truth.au[model.au_index(name).unwrap()] = v;
    }
    let mut rng = common::Rng::new(seed);
    let pts: Vec<[f64; 2]> = f
        .synthetic_points(&truth)
        .iter()
        .map(|p| {
            let mut n = || rng.near_gaussian() as f64;
            [p[0] + n(), p[1] + n()]
        })
        .collect();
    f.fit(&pts, &truth.su, facemirror::fit::History::NONE)
        .unwrap()
        .params
        .au
}

/// One side moves alone (a wink of either eye, a one-sided smile, one brow up): the fit
/// gives it to that side; the same on both sides through the symmetric unit gives equal
/// sides. Sides are the person's own.
#[test]
fn one_sided_expressions_reach_their_own_side_and_symmetric_ones_both() {
    use facemirror::candide::side_unit_name;
    let model = common::model();
    let f = fitter(&model);
    let amount = |au: &[f32], name: &str, left: bool| model.au_amount(au, name, Some(left));
    for (name, v) in [
        ("Eyes closed", 0.9),
        ("Lip corner depressor", -0.6),
        ("Outer brow raiser", 0.6),
        ("Brow lowerer", 0.6),
    ] {
        for left in [true, false] {
            let side = side_unit_name(name, left);
            let au = fit_with(&model, &f, &[(&side, v)], 3);
            let (this, other) = (amount(&au, name, left), amount(&au, name, !left));
            assert!(
                (this - v).abs() < 0.2 * v.abs() && other.abs() < 0.2 * v.abs(),
                "{side} = {v}: fitted {this:.3} there, {other:.3} on the other side"
            );
        }
        for seed in 1..4 {
            let au = fit_with(&model, &f, &[(name, v)], seed);
            let (l, r) = (amount(&au, name, true), amount(&au, name, false));
            assert!(
                (l - r).abs() < 0.1 && (0.5 * (l + r) - v).abs() < 0.1,
                "{name} = {v} on both sides: fitted {l:.3} left, {r:.3} right"
            );
        }
    }
}
