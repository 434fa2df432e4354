//! Criterion benchmarks of face detection on a 640×480 frame: a full scan per cascade,
//! and the tracker's region-of-interest re-detection around the previous frame's face.

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::data::DataDirs;
use facemirror::detect::{detect, detect_roi, prepare, Cascade, DetectParams, Rect};

fn frame() -> image::GrayImage {
    let path = DataDirs::new(None)
        .find("photos/codait_luciano.jpg", "the shared photos")
        .expect("photo");
    let rgb = facemirror::imageio::load_rgb(&path).expect("decodes");
    // A webcam-sized frame with the face at about the size a person at a desk shows.
    let mut canvas = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
    let face = image::imageops::resize(&rgb, 300, 300, image::imageops::FilterType::Triangle);
    image::imageops::overlay(&mut canvas, &face, 170, 90);
    prepare(&canvas)
}

fn benches(c: &mut Criterion) {
    let gray = frame();
    let p = DetectParams::default();
    let mut group = c.benchmark_group("detect 640x480");
    for name in ["alt", "alt2", "default", "lbp"] {
        let cascade = Cascade::load(name).expect("opencv-data cascades");
        group.bench_function(format!("full {name}"), |b| {
            b.iter(|| detect(&cascade, &gray, &p))
        });
    }
    let cascade = Cascade::load("alt").expect("alt");
    let faces = detect(&cascade, &gray, &p);
    let face = faces
        .iter()
        .copied()
        .max_by_key(Rect::area)
        .expect("a face in the frame");
    let prev = Rect {
        x: face.x + 6,
        y: face.y - 4,
        ..face
    };
    group.bench_function("roi alt", |b| {
        b.iter(|| detect_roi(&cascade, &gray, prev, 0.35, 1.3, &p))
    });
    group.finish();
}

criterion_group! {
    name = detect_benches;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(detect_benches);
