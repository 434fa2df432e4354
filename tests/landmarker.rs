//! Finding faces in photos for the landmarks: a cascade's false boxes do not hide the face
//! from the next cascade, rolled faces are found in turned views, and a photo without a
//! face gives no confident face.

mod common;

use std::path::PathBuf;

use facemirror::asm::{nme, read_pts};
use facemirror::detect::{equalize_hist, to_gray};
use facemirror::imageio::{load_rgb, rotate_rgb};
use facemirror::track::{matching_face, matching_fit};
use facemirror::track::{FaceLandmarker, ImageLandmarks, ACCEPT_CONFIDENCE};

fn val(name: &str) -> PathBuf {
    common::data()
        .find("faces68/val.manifest.txt", "")
        .unwrap()
        .with_file_name("val")
        .join(name)
}

fn landmarker() -> FaceLandmarker {
    FaceLandmarker::new(None).expect("assets/asm68.bin is committed")
}

/// The error of the found face that matches the truth, if one does.
fn matched_error(found: &ImageLandmarks, truth: &[[f64; 2]]) -> Option<f64> {
    matching_fit(&found.faces, truth).map(|i| nme(&found.faces[i].fit.points, truth))
}

#[test]
fn false_boxes_of_one_cascade_do_not_hide_the_face_from_the_next() {
    let lm = landmarker();
    let f = val("helen_train_1357085028_1.jpg");
    let rgb = load_rgb(&f).unwrap();
    let truth = read_pts(&f.with_extension("pts")).unwrap();
    // The premise: the first cascade that finds anything finds only a small box on the face.
    let first = lm
        .chain
        .detect_first(&equalize_hist(&to_gray(&rgb)))
        .unwrap();
    assert!(matching_face(&first.faces, &truth).is_none(), "{first:?}");
    let found = lm.run_rgb(&rgb);
    let e = matched_error(&found, &truth).expect("the face is found");
    assert!(e < 0.08, "NME {e:.4}");
    assert!(found
        .faces
        .iter()
        .all(|f| f.fit.confidence >= ACCEPT_CONFIDENCE));
}

#[test]
fn a_rolled_face_is_found_in_a_turned_view_and_an_upright_one_still_upright() {
    let lm = landmarker();
    let f = val("lfpw_train_image_0039.jpg");
    let rgb = load_rgb(&f).unwrap();
    let truth = read_pts(&f.with_extension("pts")).unwrap();
    let upright = lm.run_rgb(&rgb);
    let e0 = matched_error(&upright, &truth).expect("found upright");
    assert!(e0 < 0.08, "upright NME {e0:.4}");
    let (turned, to_turned) = rotate_rgb(&rgb, 30.0);
    let truth30: Vec<[f64; 2]> = truth.iter().map(|&p| to_turned(p)).collect();
    // The premise: no cascade finds the face at 30° upright.
    let chain = lm.chain.detect_first(&equalize_hist(&to_gray(&turned)));
    assert!(
        chain
            .as_ref()
            .is_none_or(|d| matching_face(&d.faces, &truth30).is_none()),
        "{chain:?}"
    );
    let found = lm.run_rgb(&turned);
    let e = matched_error(&found, &truth30).expect("found turned");
    assert!(
        e < 0.08 && e < 1.5 * e0 + 0.01,
        "NME {e:.4} (upright {e0:.4})"
    );
}

#[test]
fn a_photo_without_a_face_gives_no_confident_face() {
    let lm = landmarker();
    // Texture with edges everywhere (the cascades' false alarms live on such), no face.
    let mut rng = common::Rng::new(5);
    let img = image::RgbImage::from_fn(360, 300, |x, y| {
        let v = ((x / 9 + y / 13) % 2) as u8 * 120 + (rng.next_u64() % 90) as u8;
        image::Rgb([v, v, v])
    });
    let found = lm.run_rgb(&img);
    assert!(
        found
            .faces
            .iter()
            .all(|f| f.fit.confidence < ACCEPT_CONFIDENCE),
        "{:?}",
        found
            .faces
            .iter()
            .map(|f| (f.face_box, f.fit.confidence))
            .collect::<Vec<_>>()
    );
    assert!(found.faces.len() <= 1, "at most the best weak fit is given");
}
