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
/// frame, and random driven AUs within their usual range.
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
        } else {
            rng.range(-0.5, 0.5)
        };
    }
    p
}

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
        let mut pts = f.synthetic_points(&truth);
        for p in pts.iter_mut() {
            // Box–Muller, σ = 1 px.
            let (u1, u2) = (rng.range(1e-6, 1.0) as f64, rng.range(0.0, 1.0) as f64);
            let r = (-2.0 * u1.ln()).sqrt();
            p[0] += r * (std::f64::consts::TAU * u2).cos();
            p[1] += r * (std::f64::consts::TAU * u2).sin();
        }
        let fit = f.fit(&pts, &truth.su, None, None).unwrap();
        let rot_err = (fit.params.pose.rotation - truth.pose.rotation)
            .abs()
            .max_element()
            .to_degrees();
        let au_err = f
            .settings
            .driven_aus
            .iter()
            .map(|&i| (fit.params.au[i] - truth.au[i]).abs())
            .fold(0.0f32, f32::max);
        if rot_err < 2.0 && au_err < 0.05 {
            good += 1;
        } else {
            worst.push((rot_err, au_err));
        }
    }
    assert!(
        good as f64 >= 0.95 * trials as f64,
        "{good} of {trials} recovered; misses (rotation °, AU): {worst:?}"
    );
}

#[test]
fn degenerate_points_are_refused() {
    let model = common::model();
    let f = fitter(&model);
    let su = vec![0.0; model.sus.len()];
    assert!(matches!(
        f.fit(&[[1.0, 2.0]; 10], &su, None, None),
        Err(FitError::PointCount(10))
    ));
    let mut nan = vec![[100.0, 100.0]; 68];
    nan[5][1] = f64::NAN;
    assert!(matches!(
        f.fit(&nan, &su, None, None),
        Err(FitError::NotFinite(5))
    ));
    assert!(matches!(
        f.fit(&vec![[50.0, 50.0]; 68], &su, None, None),
        Err(FitError::Degenerate(_))
    ));
}

#[test]
#[ignore]
fn debug_per_au_errors() {
    let model = common::model();
    let f = fitter(&model);
    let mut rng = common::Rng::new(7);
    let mut err = vec![0.0f32; model.aus.len()];
    let mut all: Vec<Vec<f32>> = vec![Vec::new(); model.aus.len()];
    let mut its = 0;
    for _ in 0..100 {
        let truth = random_params(&model, &f, &mut rng);
        let mut pts = f.synthetic_points(&truth);
        if std::env::var("NOISE").is_ok() {
            for p in pts.iter_mut() {
                let (u1, u2) = (rng.range(1e-6, 1.0) as f64, rng.range(0.0, 1.0) as f64);
                let r = (-2.0 * u1.ln()).sqrt();
                p[0] += r * (std::f64::consts::TAU * u2).cos();
                p[1] += r * (std::f64::consts::TAU * u2).sin();
            }
        }
        let fit = f.fit(&pts, &truth.su, None, None).unwrap();
        its += fit.report.iterations;
        for i in 0..model.aus.len() {
            err[i] = err[i].max((fit.params.au[i] - truth.au[i]).abs());
            all[i].push((fit.params.au[i] - truth.au[i]).abs());
        }
    }
    for (i, u) in model.aus.iter().enumerate() {
        all[i].sort_by(f32::total_cmp);
        println!("{:24} max {:.3} p95 {:.3}", u.name, err[i], all[i][94]);
    }
    println!("iterations {}", its as f64 / 100.0);
}
