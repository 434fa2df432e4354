//! Irises where people look every way: the faces68/val photos, each tracked alone, against
//! MediaPipe Face Mesh's irises on the same photos (`assets/reference/
//! faces68_val.mediapipe.jsonl`, made by `tools/mediapipe_reference.py`). The clips of
//! `tests/gaze.rs` show one man looking into the lens; these 200 faces look aside, up and
//! down, so the irises must follow the eyes, not sit where a resting iris sits.

mod common;

use std::collections::HashMap;

use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, Tracker, TrackerSettings};

/// MediaPipe's faces on each photo, by file name.
fn mediapipe() -> HashMap<String, Vec<common::MediaPipeFace>> {
    common::mediapipe_reference("faces68_val.mediapipe.jsonl")
        .into_iter()
        .map(|(v, faces)| (v["image"].as_str().unwrap().to_string(), faces))
        .collect()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[test]
fn irises_on_photos_lie_where_mediapipe_finds_them_and_move_as_the_eyes_look() {
    let model = common::model();
    let lm = FaceLandmarker::new(None).unwrap();
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let reference = mediapipe();
    let dir = facemirror::eval::faces68_dir(&common::data(), "val").unwrap();
    let photos = facemirror::eval::annotated_images(&dir).unwrap();
    // Per photo with both irises found on the annotated face: each iris's distance to
    // MediaPipe's, and the mean iris offset from the eye's centre along the eyes' axis and
    // across it, ours and MediaPipe's, all over the true outer-corner distance.
    let (mut errors, mut ours, mut theirs) = (Vec::new(), [vec![], vec![]], [vec![], vec![]]);
    for photo in &photos {
        let truth = facemirror::asm::read_pts(&photo.with_extension("pts")).unwrap();
        let d = dist(truth[36], truth[45]);
        let name = photo.file_name().unwrap().to_string_lossy().to_string();
        let Some(mp) = reference[&name]
            .iter()
            .find(|f| dist(f.corners[0], truth[36]) + dist(f.corners[3], truth[45]) < 0.2 * d)
        else {
            continue;
        };
        let gray = to_gray(&facemirror::imageio::load_rgb(photo).unwrap());
        let mut t = Tracker::new(
            &lm,
            &fitter,
            model.neutral_params(),
            TrackerSettings::new(false, 0),
        );
        let result = t.process(&gray, 0, 0.0);
        let Some([Some(a), Some(b)]) = result.gaze.map(|g| g.eyes) else {
            continue;
        };
        let centres = [0, 1].map(|k| {
            let (p, q) = (truth[36 + 6 * k], truth[39 + 6 * k]);
            [(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]
        });
        let irises = [a.iris.centre, b.iris.centre];
        if (0..2).any(|k| dist(irises[k], centres[k]) > 0.35 * d) {
            continue; // the tracker took another face of the photo
        }
        let along = [
            (truth[45][0] - truth[36][0]) / d,
            (truth[45][1] - truth[36][1]) / d,
        ];
        let offset = |iris: &[[f64; 2]; 2]| {
            (0..2).fold([0.0; 2], |s, k| {
                let v = [iris[k][0] - centres[k][0], iris[k][1] - centres[k][1]];
                [
                    s[0] + (v[0] * along[0] + v[1] * along[1]) / (2.0 * d),
                    s[1] + (v[1] * along[0] - v[0] * along[1]) / (2.0 * d),
                ]
            })
        };
        errors.extend(irises.iter().zip(&mp.iris).map(|(a, b)| dist(*a, *b) / d));
        let (o, m) = (offset(&irises), offset(&mp.iris));
        for axis in 0..2 {
            ours[axis].push(o[axis]);
            theirs[axis].push(m[axis]);
        }
    }
    let n = ours[0].len();
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let (rx, ry) = (
        common::correlation(&ours[0], &theirs[0]),
        common::correlation(&ours[1], &theirs[1]),
    );
    eprintln!(
        "{n} photos: iris error median {median:.4}, offset r along {rx:.3} across {ry:.3}, \
         MediaPipe's offset spread {:.4} / {:.4}",
        common::standard_deviation(&theirs[0]),
        common::standard_deviation(&theirs[1])
    );
    // Measured: 189 of the 200 photos, median 0.0148, r 0.877 along and 0.694 across,
    // MediaPipe's spread 0.027 / 0.012; before the iris radius (`track::iris`) 0.0221 and
    // r 0.818 along, which fail here.
    assert!(n >= 180, "both irises found on {n} photos");
    assert!(
        common::standard_deviation(&theirs[0]) > 0.02,
        "the photos' eyes look aside: MediaPipe's offsets spread {:.4}",
        common::standard_deviation(&theirs[0])
    );
    assert!(median < 0.02, "iris error median {median:.4}");
    assert!(
        rx > 0.83,
        "our irises follow MediaPipe's along the eye: r {rx:.3}"
    );
    assert!(ry > 0.6, "and across it: r {ry:.3}");
}
