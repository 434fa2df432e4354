//! .pts files, Procrustes alignment and the PCA shape model on the real 68-point data.

mod common;

use std::path::{Path, PathBuf};

use facemirror::asm::{
    align, format_pts, generalised_procrustes, normalise, parse_pts, read_pts, to_points,
    to_vector, ShapeModel, Similarity,
};
use proptest::prelude::*;

fn train_pts(limit: usize) -> Vec<PathBuf> {
    let dir = common::data()
        .find("faces68/train.manifest.txt", "")
        .unwrap()
        .parent()
        .unwrap()
        .join("train");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "pts"))
        .collect();
    files.sort();
    files.truncate(limit);
    files
}

#[test]
fn real_pts_files_read_as_68_zero_based_points_and_round_trip() {
    let files = train_pts(50);
    assert_eq!(files.len(), 50);
    for f in &files {
        let pts = read_pts(f).unwrap();
        assert_eq!(pts.len(), 68, "{}", f.display());
        let text = std::fs::read_to_string(f).unwrap();
        // The first data line is the first point, 1-based on disk.
        let first: Vec<f64> = text
            .lines()
            .nth(3)
            .unwrap()
            .split_whitespace()
            .map(|v| v.parse().unwrap())
            .collect();
        assert!(
            (pts[0][0] - (first[0] - 1.0)).abs() < 1e-9
                && (pts[0][1] - (first[1] - 1.0)).abs() < 1e-9
        );
        let back = parse_pts(&format_pts(&pts), Path::new("again.pts")).unwrap();
        for (a, b) in back.iter().zip(&pts) {
            assert!((a[0] - b[0]).abs() < 6e-4 && (a[1] - b[1]).abs() < 6e-4);
        }
    }
}

#[test]
fn bad_pts_files_name_file_and_line() {
    let cases = [
        (
            "version: 1\nn_points: 2\n{\n1 2\n}\n",
            5,
            "says 2, the file has 1",
        ),
        (
            "version: 1\nn_points: 1\n{\n1 x\n}\n",
            4,
            "not a pair of numbers",
        ),
        ("version: 1\nn_points: 1\n{\n1 2\n", 4, "ends before `}`"),
        ("version: 1\n{\n1 2\n}\n", 2, "`n_points:` is missing"),
        ("hello\n", 1, "expected `version:`"),
        (
            "version: 1\nn_points: 1\n{\n1 2\n}\n3 4\n",
            6,
            "unexpected `3 4`",
        ),
    ];
    for (text, line, needle) in cases {
        let e = parse_pts(text, Path::new("bad.pts"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&format!("bad.pts:{line}:")) && e.contains(needle),
            "{text:?}: {e}"
        );
    }
    assert!(read_pts(Path::new("/nonexistent.pts"))
        .unwrap_err()
        .to_string()
        .contains("/nonexistent.pts"));
}

proptest! {
    #[test]
    fn alignment_recovers_a_similarity(a in 0.3f64..3.0, angle in -3.0f64..3.0, tx in -50.0f64..50.0, ty in -50.0f64..50.0) {
        let shape = read_pts(&train_pts(1)[0]).unwrap();
        let t = Similarity { a: a * angle.cos(), b: a * angle.sin(), t: [tx, ty] };
        let moved = t.apply_all(&shape);
        let found = align(&shape, &moved);
        prop_assert!((found.a - t.a).abs() < 1e-9 && (found.b - t.b).abs() < 1e-9);
        prop_assert!((found.t[0] - tx).abs() < 1e-6 && (found.t[1] - ty).abs() < 1e-6);
        // Aligning an aligned shape again changes nothing (idempotence).
        let again = align(&found.apply_all(&shape), &moved);
        prop_assert!((again.a - 1.0).abs() < 1e-9 && again.b.abs() < 1e-9);
        let inv = found.inverse().apply(found.apply(shape[5]));
        prop_assert!((inv[0] - shape[5][0]).abs() < 1e-6 && (inv[1] - shape[5][1]).abs() < 1e-6);
    }
}

#[test]
fn procrustes_is_idempotent_and_pca_reconstruction_improves_with_modes() {
    let shapes: Vec<Vec<[f64; 2]>> = train_pts(400)
        .iter()
        .map(|f| read_pts(f).unwrap())
        .collect();
    let (mean, aligned) = generalised_procrustes(&shapes, 1e-10, 100);
    let norm: f64 = mean.iter().map(|p| p[0] * p[0] + p[1] * p[1]).sum();
    assert!((norm - 1.0).abs() < 1e-9, "the mean has unit norm");
    // Aligning the aligned set again moves nothing.
    let (mean2, aligned2) = generalised_procrustes(&aligned, 1e-10, 100);
    for (p, q) in mean.iter().zip(&mean2) {
        assert!((p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6);
    }
    for (a, b) in aligned.iter().zip(&aligned2) {
        for (p, q) in a.iter().zip(b) {
            assert!((p[0] - q[0]).abs() < 1e-6 && (p[1] - q[1]).abs() < 1e-6);
        }
    }
    let model = ShapeModel::fit(&aligned, 0.999, 136);
    assert!(
        model.variances.windows(2).all(|w| w[0] >= w[1]),
        "modes by decreasing variance"
    );
    let mut last = f64::INFINITY;
    for k in [1usize, 2, 4, 8, 16, 32] {
        let truncated = ShapeModel {
            mean: model.mean.clone(),
            modes: model.modes.columns(0, k.min(model.n_modes())).into_owned(),
            variances: model.variances[..k.min(model.n_modes())].to_vec(),
        };
        let err: f64 = aligned
            .iter()
            .map(|s| {
                let x = to_vector(s);
                (truncated.reconstruct(&truncated.project(&x)) - x).norm_squared()
            })
            .sum();
        assert!(
            err < last,
            "{k} modes: error {err} did not fall below {last}"
        );
        last = err;
    }
    // A shape far outside the model is pulled back by clamping at ±3σ.
    let mut b = model.project(&to_vector(&normalise(&aligned[0])));
    b[0] = 100.0;
    model.clamp(&mut b, 3.0);
    assert!((b[0] - 3.0 * model.variances[0].sqrt()).abs() < 1e-12);
    assert_eq!(to_points(&model.reconstruct(&b)).len(), 68);
}

/// The calibration's gate: the model's mean face with the lips together is neutral; the
/// same face with the mouth open, or with one eye shut, is not.
#[test]
fn a_neutral_face_is_told_from_an_open_mouth_and_a_closed_eye() {
    use facemirror::asm::{
        eye_corner_distance, looks_neutral, mouth_opening, AsmModel, IMAGE_RIGHT_EYE,
    };
    let model = AsmModel::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/asm68.bin")
            .as_path(),
    )
    .expect("the committed model");
    let mut face = model.reference.clone();
    let d = eye_corner_distance(&face);
    // Inner lips together.
    for (u, l) in [(61, 67), (62, 66), (63, 65)] {
        face[l] = face[u];
    }
    assert!(mouth_opening(&face) < 0.01);
    assert!(looks_neutral(&face), "the mean face, lips together");
    let mut open = face.clone();
    for l in [65, 66, 67] {
        open[l][1] += 0.25 * d;
    }
    assert!(
        mouth_opening(&open) > 0.2 && !looks_neutral(&open),
        "an open mouth"
    );
    let mut wink = face.clone();
    // The upper lid of one eye brought down onto the lower one.
    let e = IMAGE_RIGHT_EYE.start;
    wink[e + 1] = wink[e + 5];
    wink[e + 2] = wink[e + 4];
    assert!(!looks_neutral(&wink), "one eye closed");
}
