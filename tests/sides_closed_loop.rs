//! The per-side units end to end: the smooth head wearing a real face is rendered on the
//! real adapter with one side of a unit moved, the render goes through the photo pipeline
//! (detector, landmark model, fit with free SUs): the landmarks of the side the unit's
//! name says (the person's right shows on the image's left) rise more, the fit moves that
//! side, and the same unit on both sides moves both alike.

mod common;

use facemirror::asm::MIRROR;
use facemirror::candide::{side_unit_name, Params, UnitKind, MAX_SUBDIVISION};
use facemirror::fit::{CandideFitter, FitSettings, History};
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;
use facemirror::track::{face_texture, fit_photo, FaceLandmarker};

#[test]
fn a_one_sided_expression_on_the_rendered_head_is_fitted_on_its_side() {
    let data = common::data();
    let mut scene = HeadScene::load(&data, None, None)
        .expect("the head loads")
        .subdivided(MAX_SUBDIVISION);
    let photo = data.find("faces68/val/afw_1602308_1.jpg", "").unwrap();
    let rgb = facemirror::imageio::load_rgb(&photo).unwrap();
    let lm = FaceLandmarker::new(None).unwrap();
    let (_, worn) = fit_photo(&lm, &scene.model, &rgb)
        .unwrap()
        .expect("a face to wear");
    scene.texture = face_texture(&scene.model, &rgb, &worn, &scene.texture);
    let gpu = Gpu::headless().expect("a Vulkan adapter");
    let options = SnapshotOptions {
        width: 640,
        height: 640,
        ..Default::default()
    };
    let snap = Snapshotter::new(&gpu, &scene, options).unwrap();
    let model = &scene.model;
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    let all_sus: Vec<usize> = (0..model.sus.len()).collect();
    let dir = common::output_dir();
    // The fitted amount of `unit` on the person's left and right side for a render, and
    // the landmarks found on it.
    let fitted = |set: &[(&str, f32)], unit: &str, name: &str| -> ([f32; 2], Vec<[f64; 2]>) {
        let mut p: Params = model.neutral_params();
        for &(n, v) in set {
            p.set(model, UnitKind::Au, n, v).unwrap();
        }
        let frame = snap.frame(&gpu, &p, &OrbitCamera::default()).unwrap();
        frame.save(dir.join(format!("{name}.png"))).unwrap();
        let rgb = image::DynamicImage::ImageRgba8(frame).to_rgb8();
        let found = lm.run_rgb(&rgb);
        let face = found
            .faces
            .first()
            .unwrap_or_else(|| panic!("{name}: no face"));
        let au = fitter
            .fit_units(&face.fit.points, &p.su, &all_sus, History::NONE)
            .unwrap()
            .params
            .au;
        let sides = [true, false].map(|left| model.au_amount(&au, unit, Some(left)));
        (sides, face.fit.points.clone())
    };
    // The landmarks each unit moves up on the person's right side, which an unmirrored
    // render shows on the image's left (the right brow, the right lip corner); their
    // mirror images are the person's left side.
    let brow: Vec<usize> = (17..22).collect();
    for (unit, v, left, right_points) in [
        ("Outer brow raiser", 0.8, false, brow),
        ("Lip corner depressor", -0.8, true, vec![48]),
    ] {
        let (base, base_points) = fitted(&[], unit, "neutral");
        let change = |got: [f32; 2]| [got[0] - base[0], got[1] - base[1]];
        // How far the points rise (image y falls) from the neutral render, in pixels.
        let rise = |points: &[[f64; 2]], idx: &mut dyn Iterator<Item = usize>| {
            let idx: Vec<usize> = idx.collect();
            idx.iter()
                .map(|&i| base_points[i][1] - points[i][1])
                .sum::<f64>()
                / idx.len() as f64
        };
        let side = side_unit_name(unit, left);
        let (one, points) = fitted(&[(&side, v)], unit, &side);
        let one = change(one);
        // The render moved the side its name says: the landmarks of that side rose more.
        let right_rise = rise(&points, &mut right_points.iter().copied());
        let left_rise = rise(&points, &mut right_points.iter().map(|&i| MIRROR[i]));
        let (near, far) = if left {
            (left_rise, right_rise)
        } else {
            (right_rise, left_rise)
        };
        eprintln!("{side}: its landmarks rose {near:+.2} px, the other side's {far:+.2} px");
        assert!(
            near - far > 2.0,
            "{side}: the person's {} side's landmarks rose {near:+.2} px, the other's {far:+.2} px",
            if left { "left" } else { "right" }
        );
        let (moved, still) = if left {
            (one[0], one[1])
        } else {
            (one[1], one[0])
        };
        assert!(
            moved * v.signum() > 0.12 && (moved - still) * v.signum() > 0.1,
            "{side} = {v}: the fit moved that side by {moved:+.3}, the other by {still:+.3}"
        );
        let both = change(fitted(&[(unit, v)], unit, unit).0);
        assert!(
            both[0] * v.signum() > 0.1
                && both[1] * v.signum() > 0.1
                && (both[0] - both[1]).abs() < 0.5 * (both[0] + both[1]).abs(),
            "{unit} = {v} on both sides: fitted {:+.3} left, {:+.3} right",
            both[0],
            both[1]
        );
        eprintln!(
            "{side}: {moved:+.3} / {still:+.3}; both: {:+.3} / {:+.3}",
            both[0], both[1]
        );
    }
}
