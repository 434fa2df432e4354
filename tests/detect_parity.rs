//! Our detector against OpenCV's `detectMultiScale` on real photos: the boxes in
//! `tests/data/opencv_faces.json` were made by `tools/opencv_reference.py` with Debian's
//! OpenCV (scale 1.1, minNeighbors 3, minSize 30, equalised input).

mod common;

use facemirror::detect::{detect, prepare, Cascade, DetectParams, Rect};
use serde_json::Value;

struct Parity {
    reference: usize,
    matched: usize,
    ours: usize,
    extra: usize,
    decode_mismatch: usize,
    identical: usize,
}

fn parity(name: &str) -> Parity {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/opencv_faces.json"
    ))
    .unwrap();
    let refs: Value = serde_json::from_str(&text).unwrap();
    let cascade = Cascade::load(name).expect("Debian's opencv-data cascades");
    let data = common::data();
    let params = DetectParams::default();
    let mut p = Parity {
        reference: 0,
        matched: 0,
        ours: 0,
        extra: 0,
        decode_mismatch: 0,
        identical: 0,
    };
    for (rel, entry) in refs["images"].as_object().unwrap() {
        let path = data.find(rel, "the shared data").unwrap();
        let rgb = facemirror::imageio::load_rgb(&path).unwrap();
        let gray = facemirror::detect::to_gray(&rgb);
        let sum: u64 = gray.as_raw().iter().map(|&v| v as u64).sum();
        if sum != entry["gray_sum"].as_u64().unwrap() {
            p.decode_mismatch += 1;
        }
        let theirs: Vec<Rect> = entry["faces"][name]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| {
                let v: Vec<i32> = b
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_i64().unwrap() as i32)
                    .collect();
                Rect {
                    x: v[0],
                    y: v[1],
                    w: v[2],
                    h: v[3],
                }
            })
            .collect();
        let ours = detect(&cascade, &prepare(&rgb), &params);
        let matched = theirs
            .iter()
            .filter(|t| ours.iter().any(|o| o.iou(t) >= 0.9))
            .count();
        let extra = ours
            .iter()
            .filter(|o| !theirs.iter().any(|t| o.iou(t) >= 0.9))
            .count();
        if matched != theirs.len() || extra > 0 {
            eprintln!("{name} {rel}: OpenCV {theirs:?} ours {ours:?}");
        }
        p.identical += theirs.iter().filter(|t| ours.contains(t)).count();
        p.reference += theirs.len();
        p.matched += matched;
        p.ours += ours.len();
        p.extra += extra;
    }
    eprintln!(
        "{name}: {} of {} OpenCV boxes matched at IoU >= 0.9 ({} identical), {} extra of {} ours; {} images decode differently",
        p.matched, p.reference, p.identical, p.extra, p.ours, p.decode_mismatch
    );
    p
}

fn assert_parity(name: &str) {
    let p = parity(name);
    assert!(p.reference > 150, "{name}: the reference has too few boxes");
    assert_eq!(
        p.decode_mismatch, 0,
        "{name}: JPEG decoding or grayscale differs from OpenCV's"
    );
    // What the README says: every box of ours is one of OpenCV's, to the pixel, and
    // none is missing or extra.
    assert_eq!(
        p.identical, p.reference,
        "{name}: {} of {} OpenCV boxes found identically ({} at IoU >= 0.9)",
        p.identical, p.reference, p.matched
    );
    assert_eq!(
        (p.extra, p.ours),
        (0, p.reference),
        "{name}: {} boxes OpenCV does not have",
        p.extra
    );
}

#[test]
fn parity_alt() {
    assert_parity("alt");
}

#[test]
fn parity_alt2() {
    assert_parity("alt2");
}

#[test]
fn parity_default() {
    assert_parity("default");
}

#[test]
fn parity_lbp() {
    assert_parity("lbp");
}
