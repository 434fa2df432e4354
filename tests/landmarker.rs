//! Finding faces in photos for the landmarks: a cascade's false boxes do not hide the face
//! from the next cascade, rolled faces are found in turned views (by any cascade of the
//! chain), a tilted face is searched again turned with it while an upright one is searched
//! once, a photo without a face gives no confident face, and over the val photos the
//! confidence of a face and the quality of a point rank bad fits below good ones.

mod common;

use std::path::PathBuf;

use rayon::prelude::*;

use facemirror::asm::shape_roll;
use facemirror::asm::{nme, point_errors, read_pts, ImagePyramid};
use facemirror::detect::{equalize_hist, to_gray};
use facemirror::eval::{matching_face, matching_fit};
use facemirror::imageio::{load_rgb, rotate_rgb};
use facemirror::track::{rect_f64, SETTLE_TURN_DEG};
use facemirror::track::{FaceLandmarker, ImageLandmarks, ACCEPT_CONFIDENCE};

fn val_dir() -> PathBuf {
    facemirror::eval::faces68_dir(&common::data(), "val").unwrap()
}

/// A val photo and its true points.
fn val_photo(name: &str) -> (image::RgbImage, Vec<[f64; 2]>) {
    let f = val_dir().join(name);
    (
        load_rgb(&f).unwrap(),
        read_pts(&f.with_extension("pts")).unwrap(),
    )
}

/// The premise of a turned-view test: no cascade of the chain finds the face upright in
/// `img` (whose true points are `truth`).
fn assert_no_cascade_finds_it_upright(
    lm: &FaceLandmarker,
    img: &image::RgbImage,
    truth: &[[f64; 2]],
) {
    let chain = lm.chain.detect_first(&equalize_hist(&to_gray(img)));
    assert!(
        chain
            .as_ref()
            .is_none_or(|d| matching_face(&d.faces, truth).is_none()),
        "{chain:?}"
    );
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
    let (rgb, truth) = val_photo("helen_train_1357085028_1.jpg");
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
    let (rgb, truth) = val_photo("lfpw_train_image_0039.jpg");
    let upright = lm.run_rgb(&rgb);
    let e0 = matched_error(&upright, &truth).expect("found upright");
    assert!(e0 < 0.08, "upright NME {e0:.4}");
    let (turned, to_turned) = rotate_rgb(&rgb, 30.0);
    let truth30: Vec<[f64; 2]> = truth.iter().map(|&p| to_turned(p)).collect();
    // The premise: no cascade finds the face at 30° upright.
    assert_no_cascade_finds_it_upright(&lm, &turned, &truth30);
    let found = lm.run_rgb(&turned);
    let e = matched_error(&found, &truth30).expect("found turned");
    assert!(
        e < 0.08 && e < 1.5 * e0 + 0.01,
        "NME {e:.4} (upright {e0:.4})"
    );
}

#[test]
fn a_rolled_face_only_a_later_cascade_finds_is_found_turned_by_it() {
    let lm = landmarker();
    let (rgb, truth) = val_photo("helen_train_1195037433_1.jpg");
    let (turned, to_turned) = rotate_rgb(&rgb, 30.0);
    let truth: Vec<[f64; 2]> = truth.into_iter().map(&to_turned).collect();
    // The premise: no cascade finds the face upright at 30°.
    assert_no_cascade_finds_it_upright(&lm, &turned, &truth);
    let found = lm.run_rgb(&turned);
    let i = matching_fit(&found.faces, &truth).expect("found in a turned view");
    let face = &found.faces[i];
    assert_ne!(face.cascade, 0, "found by a later cascade of the chain");
    let e = nme(&face.fit.points, &truth);
    assert!(e < 0.08, "NME {e:.4}");
}

/// The single search from the box a face was found in, as the photo pass runs it first.
fn single_search(
    lm: &FaceLandmarker,
    img: &image::RgbImage,
    found: &ImageLandmarks,
    i: usize,
) -> Vec<[f64; 2]> {
    let face = &found.faces[i];
    let pyr = ImagePyramid::new(&to_gray(img));
    let start = lm
        .model
        .start_from_box(rect_f64(face.face_box), face.cascade);
    lm.model.search(&pyr, &start, 0).points
}

#[test]
fn a_tilted_face_is_searched_again_turned_with_it_and_an_upright_one_once() {
    // The ridge stages alone: their descriptor grids turn with the box, so a face tilted
    // in an upright box needs the second, turned search.
    let asm = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/asm68.bin");
    let mut ridge = FaceLandmarker::new(Some(&asm)).unwrap();
    // The search's own points: the lids placed by the eyes' patches come after it.
    ridge.lids = None;
    let (rgb, truth) = val_photo("helen_train_1063957157_1.jpg");
    // Upright: the search turns the shape less than the threshold, and its result stands.
    let found = ridge.run_rgb(&rgb);
    let i = matching_fit(&found.faces, &truth).expect("found upright");
    let once = single_search(&ridge, &rgb, &found, i);
    assert!(shape_roll(&once).to_degrees().abs() <= SETTLE_TURN_DEG);
    assert_eq!(
        found.faces[i].fit.points, once,
        "an upright face is searched once"
    );
    // Tilted by 20°: the cascade still sees it upright, in a box that is not turned; the
    // ridge stages' search from it stops half way, and the second search, turned with the
    // face, lands. The network (the default) reads the tilted face in the upright crop.
    let (turned, to_turned) = rotate_rgb(&rgb, 20.0);
    let truth20: Vec<[f64; 2]> = truth.iter().map(|&p| to_turned(p)).collect();
    let found = ridge.run_rgb(&turned);
    let i = matching_fit(&found.faces, &truth20).expect("found tilted");
    let first = nme(&single_search(&ridge, &turned, &found, i), &truth20);
    let settled = nme(&found.faces[i].fit.points, &truth20);
    assert!(
        first > 0.1,
        "the premise: one search from the box misses ({first:.4})"
    );
    assert!(
        settled < 0.05,
        "searched again: NME {settled:.4} (once: {first:.4})"
    );
    let lm = landmarker();
    let found = lm.run_rgb(&turned);
    let i = matching_fit(&found.faces, &truth20).expect("found tilted");
    let e = nme(&found.faces[i].fit.points, &truth20);
    assert!(e < 0.05, "the default model on the tilted face: NME {e:.4}");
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

/// The share of (good, bad) pairs in which the good one scores higher (ties count half):
/// the area under the ROC curve of `score` telling the two apart.
fn ranked_above(good: &[f64], bad: &[f64]) -> f64 {
    let mut wins = 0.0;
    for g in good {
        for b in bad {
            wins += if g > b {
                1.0
            } else if g == b {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (good.len() * bad.len()).max(1) as f64
}

#[test]
fn confidence_ranks_bad_fits_below_good_ones_and_quality_bad_points_below_good_ones() {
    let files = facemirror::eval::annotated_images(&val_dir()).unwrap();
    let lm = landmarker();
    // Per found face: (confidence, NME, per point (quality, error / eye-corner distance)).
    type Found = (f64, f64, Vec<(f64, f64)>);
    let found: Vec<Found> = files
        .par_iter()
        .filter_map(|f| {
            let truth = read_pts(&f.with_extension("pts")).unwrap();
            let res = lm.run_rgb(&load_rgb(f).unwrap());
            let fit = &res.faces[matching_fit(&res.faces, &truth)?].fit;
            let points = fit
                .quality
                .iter()
                .copied()
                .zip(point_errors(&fit.points, &truth))
                .collect();
            Some((fit.confidence, nme(&fit.points, &truth), points))
        })
        .collect();
    assert!(
        found.len() >= 190,
        "{} of {} faces found",
        found.len(),
        files.len()
    );

    // Fits under 0.04 against fits over 0.055: enough of each (126 and 19 with the
    // committed models; the photo network leaves only 9 over 0.06) that one face does not
    // decide.
    let good: Vec<f64> = found.iter().filter(|f| f.1 < 0.04).map(|f| f.0).collect();
    let bad: Vec<f64> = found.iter().filter(|f| f.1 > 0.055).map(|f| f.0).collect();
    assert!(
        good.len() >= 80 && bad.len() >= 12,
        "{} good, {} bad",
        good.len(),
        bad.len()
    );
    // Measured 0.905 with the committed models (0.855 over 0.06 with the tracked network).
    let auc = ranked_above(&good, &bad);
    assert!(
        auc >= 0.8,
        "confidence ranks a good face above a bad one in {auc:.3} of pairs"
    );

    // Within each landmark of the fitted faces, the quarter of lowest quality is further
    // from the truth than the quarter of highest (measured 0.051 against 0.036).
    let (mut low, mut high) = (0.0, 0.0);
    for k in 0..68 {
        let mut at_k: Vec<(f64, f64)> = found
            .iter()
            .filter(|f| f.1 < 0.08)
            .map(|f| f.2[k])
            .collect();
        at_k.sort_by(|a, b| a.0.total_cmp(&b.0));
        let q = at_k.len() / 4;
        low += at_k[..q].iter().map(|p| p.1).sum::<f64>() / q as f64;
        high += at_k[at_k.len() - q..].iter().map(|p| p.1).sum::<f64>() / q as f64;
    }
    assert!(
        low > 1.2 * high,
        "point error of the lowest-quality quarter {:.4}, of the highest {:.4}",
        low / 68.0,
        high / 68.0
    );
}
