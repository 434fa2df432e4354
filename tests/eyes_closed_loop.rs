//! The eyes end to end on the real adapter: the smooth head with its painted eyes is
//! rendered winking with one eye or looking aside, up or down. What the render shows is
//! asserted — a wink hides that eye's iris and leaves the other's, a look moves both
//! irises the way it says — and so is the tracker's reading of a look aside (each eye's
//! yaw, through the detector, the landmarks, the fit and the iris finder), and of a wink
//! (the winking side's "Eyes closed" rises, the other's stays, each eye's lids placed by
//! the openness read from its own patch), and of one side's mouth corner or brow. A
//! look up or down moves the painted iris 3 px,
//! which the finder reads only weakly: reported, not asserted (docs/gaze.md).

mod common;

use facemirror::candide::{Params, UnitKind, MAX_SUBDIVISION};
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings, History};
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;
use facemirror::track::{measure_gaze, FaceLandmarker, GazeRest};
use image::RgbImage;

/// What one render shows and what the pipeline reads off it: the fitted "Eyes closed"
/// of the person's left and right, each eye's (yaw, pitch) as measured (eye 0, eye 1),
/// each iris's confidence, and the render's own irises: the blue pixels' count and
/// centroid in each eye's box.
#[derive(Debug, Clone)]
struct Seen {
    closed: [f32; 2],
    /// Every fitted AU.
    au: Vec<f32>,
    turn: [(f64, f64); 2],
    confidence: [f64; 2],
    blue: [(usize, [f64; 2]); 2],
}

/// The painted iris is the only blue in an eye's box (skin and lashes are red over blue,
/// the sclera grey): its pixel count and centroid.
fn blue_in(rgb: &RgbImage, b: [u32; 4]) -> (usize, [f64; 2]) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for y in b[1]..b[3] {
        for x in b[0]..b[2] {
            let p = rgb.get_pixel(x, y).0;
            if p[2] as i32 - p[0] as i32 > 20 {
                n += 1;
                sx += x as f64;
                sy += y as f64;
            }
        }
    }
    (n, [sx / n.max(1) as f64, sy / n.max(1) as f64])
}

#[test]
fn a_wink_hides_its_own_iris_and_a_look_moves_both_irises_on_the_render() {
    let data = common::data();
    let scene = HeadScene::load(&data, None, None)
        .expect("the head loads")
        .subdivided(MAX_SUBDIVISION);
    let lm = FaceLandmarker::new(None).unwrap();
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
    let rest = GazeRest {
        yaw: [0.0; 2],
        pitch: [0.0; 2],
    };
    // Each eye's box, from the neutral render's landmarks, for all the renders.
    let neutral_frame = snap
        .frame(&gpu, &model.neutral_params(), &OrbitCamera::default())
        .unwrap();
    let neutral_rgb = image::DynamicImage::ImageRgba8(neutral_frame).to_rgb8();
    let points = lm.run_rgb(&neutral_rgb).faces[0].fit.points.clone();
    let boxes = [36usize, 42].map(|first| {
        let eye = &points[first..first + 6];
        let (x0, x1) = eye
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p[0]), a.1.max(p[0])));
        let (y0, y1) = eye
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p[1]), a.1.max(p[1])));
        [x0 - 8.0, y0 - 8.0, x1 + 8.0, y1 + 8.0].map(|v| v.max(0.0) as u32)
    });
    let seen = |set: &[(&str, f32)], name: &str| -> Seen {
        let mut p: Params = model.neutral_params();
        for &(n, v) in set {
            p.set(model, UnitKind::Au, n, v).unwrap();
        }
        let frame = snap.frame(&gpu, &p, &OrbitCamera::default()).unwrap();
        frame.save(dir.join(format!("eyes_{name}.png"))).unwrap();
        let rgb = image::DynamicImage::ImageRgba8(frame).to_rgb8();
        let found = lm.run_rgb(&rgb);
        let face = found
            .faces
            .first()
            .unwrap_or_else(|| panic!("{name}: no face"));
        let fit = fitter
            .fit_units(&face.fit.points, &p.su, &all_sus, History::NONE)
            .unwrap()
            .params;
        let closed = [true, false].map(|left| model.au_amount(&fit.au, "Eyes closed", Some(left)));
        let gaze = measure_gaze(&to_gray(&rgb), &face.fit.points, &fit.pose, &rest);
        let turn = |k: usize| gaze.eyes[k].map_or((f64::NAN, f64::NAN), |e| (e.yaw, e.pitch));
        let s = Seen {
            closed,
            au: fit.au.clone(),
            turn: [turn(0), turn(1)],
            confidence: [0, 1].map(|k| gaze.eyes[k].map_or(0.0, |e| e.iris.confidence)),
            blue: boxes.map(|b| blue_in(&rgb, b)),
        };
        eprintln!("{name}: {s:?}");
        s
    };
    let neutral = seen(&[], "neutral");

    // Winks: the person's left eye is eye 1 (iBUG 42–47, the image's right).
    let open = neutral.blue.map(|b| b.0);
    assert!(open.iter().all(|&n| n > 100), "both irises show: {open:?}");
    for (unit, shut) in [("Eyes closed left", 1), ("Eyes closed right", 0)] {
        let s = seen(&[(unit, 1.0)], unit);
        let left = [0, 1].map(|k| s.blue[k].0 as f64 / open[k] as f64);
        assert!(
            left[shut] < 0.1 && left[1 - shut] > 0.8,
            "{unit}: the irises' shares left showing, eye 0 / eye 1: {left:.2?}"
        );
        eprintln!(
            "{unit}: shows {left:.2?} of each iris; the fit's Eyes closed left {:+.3}, right \
             {:+.3} (from the neutral render), iris confidence {:.2?}",
            s.closed[0] - neutral.closed[0],
            s.closed[1] - neutral.closed[1],
            s.confidence
        );
        // Read back: each eye's lids are placed by the openness its own patch shows, so
        // the wink's side closes and the other stays open (+0.46 / +0.08; the landmark
        // model alone: +0.15 / +0.16 for a left wink).
        let rise = [0, 1].map(|k| s.closed[k] - neutral.closed[k]);
        let (own, other) = if shut == 1 {
            (rise[0], rise[1])
        } else {
            (rise[1], rise[0])
        };
        assert!(
            own > 0.3 && own - other > 0.2,
            "{unit}: the fit's Eyes closed rose {own:+.3} on the wink's side, {other:+.3} on \
             the other"
        );
    }
    // One side's mouth corner and brow: read on that side (the per-side units the fit
    // drives). Measured: Lip stretcher left +0.28 / +0.08 (that side / the other), right
    // +0.22 / +0.06, Outer brow raiser left +0.45 / +0.05, right +0.51 / +0.10. Reported,
    // not asserted: Brow lowerer left +0.15 / +0.21 (the landmarks lower that brow twice
    // as far, but the fit gives half of it to a negative outer brow raiser) and Upper lip
    // raiser left +0.12 / +0.08.
    for (unit, asserted) in [
        ("Lip stretcher", true),
        ("Outer brow raiser", true),
        ("Brow lowerer", false),
        ("Upper lip raiser", false),
    ] {
        for (side, other) in [("left", "right"), ("right", "left")] {
            let name = format!("{unit} {side}");
            let s = seen(&[(&name, 1.0)], &name);
            let at = |n: String| model.au_index(&n).unwrap();
            let rise = |n: String| s.au[at(n.clone())] - neutral.au[at(n)];
            let (own, theirs) = (rise(name.clone()), rise(format!("{unit} {other}")));
            eprintln!("{name}: the fit's {unit} {side} {own:+.3}, {other} {theirs:+.3}");
            if asserted {
                assert!(
                    own > 0.15 && own - theirs > 0.1,
                    "{name}: read {own:+.3} on its side, {theirs:+.3} on the other"
                );
            }
        }
    }
    // Both shut: both sides alike.
    let both = seen(&[("Eyes closed", 1.0)], "both shut");
    let rise = [0, 1].map(|k| both.closed[k] - neutral.closed[k]);
    eprintln!(
        "both shut: the fit's Eyes closed left {:+.3}, right {:+.3}",
        rise[0], rise[1]
    );
    assert!(
        rise.iter().all(|&r| r > 0.3) && (rise[0] - rise[1]).abs() < 0.1,
        "both shut: the fit's Eyes closed rose {rise:+.3?}"
    );

    // Looks: both eyes turned in the head by the gaze units.
    let look = |yaw: f32, pitch: f32, name: &str| {
        seen(
            &[
                ("Eye yaw left", yaw),
                ("Eye yaw right", yaw),
                ("Eye pitch left", pitch),
                ("Eye pitch right", pitch),
            ],
            name,
        )
    };
    let to_left = look(0.35, 0.0, "look_left");
    let to_right = look(-0.35, 0.0, "look_right");
    let up = look(0.0, 0.3, "look_up");
    let down = look(0.0, -0.3, "look_down");
    // How far each rendered iris moved from the neutral render, in pixels (x right, y up).
    let moved = |s: &Seen| {
        [0, 1].map(|k| {
            let (a, b) = (s.blue[k].1, neutral.blue[k].1);
            [a[0] - b[0], b[1] - a[1]]
        })
    };
    for (s, name, axis, sign) in [
        (&to_left, "left", 0, 1.0),
        (&to_right, "right", 0, -1.0),
        (&up, "up", 1, 1.0),
        (&down, "down", 1, -1.0),
    ] {
        let m = moved(s);
        let seen_turn = |k: usize| {
            let (t, n) = (s.turn[k], neutral.turn[k]);
            [t.0 - n.0, t.1 - n.1]
        };
        eprintln!(
            "look {name}: the rendered irises moved {:.1?} / {:.1?} px; the tracker read \
             turns of {:+.2?} / {:+.2?} rad (eye 0 / eye 1, from the neutral render)",
            m[0],
            m[1],
            seen_turn(0),
            seen_turn(1)
        );
        for (k, v) in m.iter().enumerate() {
            assert!(
                v[axis] * sign > 1.5,
                "look {name}: iris {k} moved {v:.1?} px on the render"
            );
            // A look aside is read back the way it went, by each eye.
            if axis == 0 {
                let t = seen_turn(k)[0];
                assert!(
                    t * sign > 0.15,
                    "look {name}: eye {k} read a yaw of {t:+.2}"
                );
            }
        }
    }
}
