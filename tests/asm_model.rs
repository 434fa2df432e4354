//! The trained landmark model: training converges, the file round-trips and refuses
//! damage, and the committed model keeps its accuracy on faces68/val.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use facemirror::asm::{nme, AsmModel, AsmSettings, ModelFileError, Similarity};
use facemirror::detect::{DetectorChain, DEFAULT_CHAIN};
use facemirror::eval::{evaluate, load_training_faces};
use facemirror::track::FaceLandmarker;
use proptest::prelude::*;

fn faces(which: &str) -> Vec<PathBuf> {
    let dir = common::data()
        .find(&format!("faces68/{which}.manifest.txt"), "")
        .unwrap()
        .with_file_name(which);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    files.sort();
    files
}

/// A small model on the first 300 training faces, three stages; trained once per run.
fn small_model() -> &'static AsmModel {
    static MODEL: OnceLock<AsmModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        let chain = DetectorChain::standard().unwrap();
        let files = &faces("train")[..300];
        let samples = load_training_faces(files, &chain, || {}).unwrap();
        let settings = AsmSettings {
            steps: vec![2.5, 1.5, 1.0],
            starts_per_face: 3,
            ..AsmSettings::default()
        };
        AsmModel::train(&samples, &DEFAULT_CHAIN, settings, |_, _| {})
    })
}

#[test]
fn training_is_deterministic() {
    let chain = DetectorChain::standard().unwrap();
    let files = &faces("train")[200..230];
    let samples = load_training_faces(files, &chain, || {}).unwrap();
    let settings = AsmSettings {
        steps: vec![2.0],
        ..AsmSettings::default()
    };
    let a = AsmModel::train(&samples, &DEFAULT_CHAIN, settings.clone(), |_, _| {});
    let b = AsmModel::train(&samples, &DEFAULT_CHAIN, settings, |_, _| {});
    assert_eq!(a.to_bytes(), b.to_bytes());
}

#[test]
fn search_converges_on_held_aside_faces_from_a_perturbed_start() {
    let model = small_model();
    assert_eq!(model.stages.len(), 3);
    assert!(
        model.shape.n_modes() >= 5,
        "{} modes",
        model.shape.n_modes()
    );
    // Held-aside faces (the validation set), each started from its true shape moved by a
    // similarity: 4 % of the face width sideways and down, 6 % larger, turned 4°.
    let mut start_err = 0.0;
    let mut end_err = 0.0;
    let mut improved = 0;
    let val = &faces("val")[..40];
    for f in val {
        let truth = facemirror::asm::read_pts(&f.with_extension("pts")).unwrap();
        let gray = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(f).unwrap());
        let c = facemirror::asm::centroid(&truth);
        let width = truth[16][0] - truth[0][0];
        let (s, a) = (1.06, 4f64.to_radians());
        let t = Similarity {
            a: s * a.cos(),
            b: s * a.sin(),
            t: [0.0, 0.0],
        };
        let start: Vec<[f64; 2]> = truth
            .iter()
            .map(|p| {
                let q = t.apply([p[0] - c[0], p[1] - c[1]]);
                [q[0] + c[0] + 0.04 * width, q[1] + c[1] + 0.04 * width]
            })
            .collect();
        let pyr = facemirror::asm::ImagePyramid::new(&gray);
        let fit = model.search(&pyr, &start, 0);
        let (e0, e1) = (nme(&start, &truth), nme(&fit.points, &truth));
        start_err += e0;
        end_err += e1;
        improved += (e1 < e0) as usize;
    }
    let n = val.len() as f64;
    let (start_err, end_err) = (start_err / n, end_err / n);
    assert!(
        start_err > 0.08,
        "the start is a real perturbation: {start_err:.3}"
    );
    assert!(
        // Measured 0.068 from 0.107 with this small model.
        end_err < 0.075,
        "search from {start_err:.4} ended at {end_err:.4}"
    );
    assert!(improved as f64 >= 0.9 * n, "{improved} of {n} improved");
}

#[test]
fn confidence_is_low_for_a_shape_off_the_face() {
    let model = small_model();
    let f = &faces("val")[3];
    let truth = facemirror::asm::read_pts(&f.with_extension("pts")).unwrap();
    let gray = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(f).unwrap());
    let pyr = facemirror::asm::ImagePyramid::new(&gray);
    let on = model.search(&pyr, &truth, 1);
    let width = truth[16][0] - truth[0][0];
    let off: Vec<[f64; 2]> = truth
        .iter()
        .map(|p| [p[0] + width, p[1] + 0.3 * width])
        .collect();
    let away = model.search(&pyr, &off, 1);
    assert!(on.confidence > 0.6, "on the face: {}", on.confidence);
    assert!(away.confidence < 0.4, "off the face: {}", away.confidence);
    assert!(on.quality.iter().all(|q| (0.0..=1.0).contains(q)));
}

#[test]
fn the_model_file_round_trips() {
    let model = small_model();
    let dir = common::output_dir();
    let path = dir.join("small_asm.bin");
    model.save(&path).unwrap();
    let back = AsmModel::load(&path).unwrap();
    assert_eq!(&back, model);
}

fn refuse(bytes: &[u8]) -> ModelFileError {
    AsmModel::from_bytes(bytes, Path::new("test.bin")).expect_err("damaged file accepted")
}

#[test]
fn damaged_or_foreign_files_are_refused_with_a_reason() {
    let bytes = small_model().to_bytes();
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x10;
    assert!(matches!(refuse(&flipped), ModelFileError::Checksum { .. }));
    assert!(matches!(
        refuse(&bytes[..bytes.len() - 100]),
        ModelFileError::Checksum { .. }
    ));
    assert!(matches!(
        refuse(b"P6\n640 480\n255\n"),
        ModelFileError::Foreign { .. }
    ));
    assert!(matches!(refuse(&[]), ModelFileError::Foreign { .. }));
    let mut newer = bytes.clone();
    newer[8] = 99;
    let e = refuse(&newer);
    assert!(
        matches!(e, ModelFileError::Version { found: 99, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("test.bin"), "{e}");
    let missing = AsmModel::load(Path::new("/nonexistent/asm.bin")).unwrap_err();
    assert!(
        missing.to_string().contains("/nonexistent/asm.bin"),
        "{missing}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn mangled_headers_with_valid_checksums_never_panic(
        at in 12usize..400,
        value in any::<u8>(),
        cut in 0usize..2_000_000,
    ) {
        let bytes = small_model().to_bytes();
        let mut body = bytes[..bytes.len() - 8].to_vec();
        body[at] = value;
        let changed = AsmModel::from_bytes(&common::reseal(body.clone()), Path::new("m.bin"));
        if let Ok(m) = changed {
            // A change the format cannot see (a byte of a number) still gives a model.
            prop_assert_eq!(m.reference.len(), 68);
        }
        body.truncate(cut.min(body.len()));
        let r = AsmModel::from_bytes(&common::reseal(body), Path::new("m.bin"));
        if cut < bytes.len() - 8 {
            prop_assert!(r.is_err());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Any 8 bytes of a model overwritten with an absurd number (negative, huge, NaN) and
    /// resealed: the model is refused, or it loads and searches a real face to finite
    /// points, with no confidence when the search ran off.
    #[test]
    fn mangled_numbers_are_refused_or_search_safely(
        at in 0usize..4000,
        which in 0usize..6,
        far in 0usize..2_000_000,
    ) {
        let bytes = small_model().to_bytes();
        let mut body = bytes[..bytes.len() - 8].to_vec();
        let value = [-3.0f64, f64::NAN, 1e300, -1e-300, 0.0, f64::INFINITY][which];
        // Half the edits land in the header and settings, half anywhere.
        let pos = if far % 2 == 0 { 12 + at % 600 } else { far % (body.len() - 8) };
        body[pos..pos + 8].copy_from_slice(&value.to_le_bytes());
        if let Ok(m) = AsmModel::from_bytes(&common::reseal(body), Path::new("m.bin")) {
            let photo = faces("val")[3].clone();
            let gray = facemirror::detect::to_gray(&facemirror::imageio::load_rgb(&photo).unwrap());
            let (w, h) = (gray.width() as f64, gray.height() as f64);
            let fit = m.search_box(&gray, [w * 0.3, h * 0.3, w * 0.4, h * 0.4], 0);
            prop_assert!(fit.points.iter().flatten().all(|v| v.is_finite()), "{:?}", &fit.points[..3]);
            prop_assert!((0.0..=1.0).contains(&fit.confidence));
        }
    }
}

#[test]
fn a_model_naming_a_file_as_its_cascade_is_refused() {
    let mut m = small_model().clone();
    m.cascades[0].name = "/etc/passwd".into();
    let e = AsmModel::from_bytes(&m.to_bytes(), Path::new("m.bin")).unwrap_err();
    assert!(e.to_string().contains("never names a file"), "{e}");
    let mut m = small_model().clone();
    m.settings.shape_limit = -1.0;
    let e = AsmModel::from_bytes(&m.to_bytes(), Path::new("m.bin")).unwrap_err();
    assert!(e.to_string().contains("shape limit -1"), "{e}");
}

#[test]
fn the_committed_model_keeps_its_accuracy_on_val() {
    let lm = FaceLandmarker::new(None).expect("assets/asm68.bin and the networks are committed");
    // Measured with the photo network and the ridge stages blended: mean 0.0372, median
    // 0.0348, 2.5 % failures, AUC 0.522, 5 faces not found (the README's figures); the
    // bounds sit just above, and below the tracked network's on photos (next test).
    let s = val_within(
        &lm,
        ValBounds {
            mean: 0.039,
            median: 0.0353,
            fail: 0.03,
            auc: 0.518,
            not_found: 6,
        },
    );
    assert_eq!(s.faces, 200);
}

#[test]
fn the_tracked_network_on_photos_keeps_its_accuracy_on_val() {
    let net = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/cnn68.bin");
    let lm = FaceLandmarker::new(Some(&net)).unwrap();
    assert!(lm.model.photo_cnn.is_none());
    // Measured (the default on photos until stop 44): mean 0.0397, median 0.0356, 2.0 %
    // failures, AUC 0.514, 3 faces not found.
    val_within(
        &lm,
        ValBounds {
            mean: 0.041,
            median: 0.0365,
            fail: 0.03,
            auc: 0.505,
            not_found: 4,
        },
    );
}

/// The most a landmarker may score on faces68/val (the least, for the AUC).
struct ValBounds {
    mean: f64,
    median: f64,
    fail: f64,
    auc: f64,
    not_found: usize,
}

/// `lm`'s figures on faces68/val, asserted within `b`.
fn val_within(lm: &FaceLandmarker, b: ValBounds) -> facemirror::eval::EvalSummary {
    let dir = faces("val")[0].parent().unwrap().to_path_buf();
    let s = evaluate(lm, &dir, None, 0.0).unwrap();
    assert!(s.mean <= b.mean, "mean NME {:.4}", s.mean);
    assert!(s.median <= b.median, "median NME {:.4}", s.median);
    assert!(s.fail_008 <= b.fail, "failure rate {:.3}", s.fail_008);
    assert!(s.auc_008 >= b.auc, "AUC {:.3}", s.auc_008);
    assert!(
        s.detection_failures <= b.not_found,
        "{} faces not found",
        s.detection_failures
    );
    s
}

#[test]
fn the_ridge_stages_alone_stay_loadable_and_keep_their_accuracy() {
    let asm = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/asm68.bin");
    let lm = FaceLandmarker::new(Some(&asm)).unwrap();
    assert!(lm.model.cnn.is_none());
    let dir = faces("val")[0].parent().unwrap().to_path_buf();
    let s = evaluate(&lm, &dir, None, 0.0).unwrap();
    // Measured: mean 0.0464, median 0.0383, 4.5 % failures, AUC 0.475.
    assert!(s.median <= 0.039, "median NME {:.4}", s.median);
    assert!(s.auc_008 >= 0.47, "AUC {:.3}", s.auc_008);
}

/// A model file of an earlier build that carries regression-tree levels (the `u32` flag
/// before the checksum set) is refused by name, not misread; a flag of 0 loads.
#[test]
fn a_model_file_with_regression_tree_levels_is_refused() {
    let bytes = small_model().to_bytes();
    let mut body = bytes[..bytes.len() - 8].to_vec();
    let flag = body.len() - 4;
    assert_eq!(body[flag..], [0, 0, 0, 0], "the flag ends the body");
    assert!(AsmModel::from_bytes(&common::reseal(body.clone()), Path::new("m.bin")).is_ok());
    body[flag] = 1;
    let e = AsmModel::from_bytes(&common::reseal(body), Path::new("m.bin")).unwrap_err();
    assert!(e.to_string().contains("regression-tree levels"), "{e}");
}
