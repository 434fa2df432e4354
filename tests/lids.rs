//! Each eye's openness read from its own patch (`assets/eyes68.bin`) on photos it never
//! saw: `faces68/val`'s eyes, against their annotated points.

mod common;

use facemirror::asm::read_pts;
use facemirror::detect::to_gray;
use facemirror::eval::annotated_images;
use facemirror::imageio::load_rgb;
use facemirror::track::{aspect_ratio, EyeOpenness};

#[test]
fn the_eye_model_reads_each_val_eyes_opening_from_its_patch() {
    let model = EyeOpenness::built_in().expect("assets/eyes68.bin is trained");
    let dir = facemirror::eval::faces68_dir(&common::data(), "val").unwrap();
    let (mut read, mut truth) = (Vec::new(), Vec::new());
    for f in annotated_images(&dir).unwrap() {
        let points = read_pts(&f.with_extension("pts")).unwrap();
        let gray = to_gray(&load_rgb(&f).unwrap());
        for (e, start) in [36usize, 42].into_iter().enumerate() {
            let eye: [[f64; 2]; 6] = std::array::from_fn(|k| points[start + k]);
            if let Some(v) = model.openness(&gray, &points, e) {
                read.push(v);
                truth.push(aspect_ratio(&eye));
            }
        }
    }
    let r = common::correlation(&read, &truth);
    eprintln!(
        "{} eyes: aspect ratio read r = {r:.3} against the annotation",
        read.len()
    );
    assert_eq!(read.len(), 400, "every eye read");
    // 0.838 when trained; the landmark model's own lids on these photos: 0.78.
    assert!(r > 0.8, "aspect ratio read r = {r:.3}");
}

/// Calibration learns one person's resting and shut eye from their neutral frames, and
/// then each eye's closure reads 0 at rest, 1 when that eye's lids are placed as the eye
/// model reads a shut eye (the other eye staying at 0), and in between half way.
#[test]
fn calibration_measures_each_eye_from_its_rest_to_shut() {
    use facemirror::fit::{CandideFitter, FitSettings, History};
    use facemirror::track::{with_eye_ratio, with_eyes_shut, EyeClosure, SHUT_READING};

    let model = common::model();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let dir = facemirror::eval::faces68_dir(&common::data(), "val").unwrap();
    let face = annotated_images(&dir).unwrap()[0].with_extension("pts");
    let truth = read_pts(&face).unwrap();
    // Twenty frames of the face as a tracker sees it still: its points and 0.3 px of noise.
    let mut rng = common::Rng::new(7);
    let frames: Vec<Vec<[f64; 2]>> = (0..20)
        .map(|_| {
            (truth.iter())
                .map(|p| {
                    [
                        p[0] + 0.3 * rng.near_gaussian() as f64,
                        p[1] + 0.3 * rng.near_gaussian() as f64,
                    ]
                })
                .collect()
        })
        .collect();
    let all: Vec<usize> = (0..model.sus.len()).collect();
    let su = fitter.calibrate(&frames, &all).unwrap();
    let e = EyeClosure::learn(&fitter, &frames, &su).expect("the eyes calibrate");
    let (l, r) = fitter.eyes_closed_sides.unwrap();
    let read = |points: &[[f64; 2]]| {
        let mut au = fitter
            .fit_units(points, &su, &[], History::NONE)
            .unwrap()
            .params
            .au;
        e.apply(&fitter, &mut au);
        [au[l], au[r]]
    };
    let rest = read(&truth);
    let shut = read(&with_eyes_shut(&truth, SHUT_READING));
    // The person's left eye is iBUG 42–47 (eye 1).
    let left_wink = read(&with_eye_ratio(&truth, 1, SHUT_READING));
    let half = {
        let open = aspect_ratio(&std::array::from_fn(|k| truth[42 + k]));
        read(&with_eye_ratio(&truth, 1, (open + SHUT_READING) / 2.0))
    };
    eprintln!(
        "{e:?}: rest {rest:.2?}, shut {shut:.2?}, left wink {left_wink:.2?}, half {half:.2?}"
    );
    assert!(
        e.shut[0] - e.rest[0] > 0.3 && e.shut[1] - e.rest[1] > 0.3,
        "{e:?}"
    );
    assert!(rest.iter().all(|v| v.abs() < 0.1), "at rest {rest:.2?}");
    assert!(shut.iter().all(|&v| v > 0.9), "shut {shut:.2?}");
    // The fit's symmetry prior lends the open eye a little (measured 0.87 / 0.15).
    assert!(
        left_wink[0] > 0.8 && left_wink[0] - left_wink[1] > 0.6,
        "a left wink {left_wink:.2?}"
    );
    assert!(half[0] > 0.25 && half[0] < 0.75, "half shut {half:.2?}");
}
