//! Criterion benchmarks of the landmark search with the committed model, on one core: the
//! network from a detector box (two passes), from the previous frame's similarity (the
//! tracker's call: one pass), one network pass on its crop, the ridge stages alone (the
//! model before the network) and the image pyramid all need.

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::asm::{read_pts, ImagePyramid};
use facemirror::data::DataDirs;
use facemirror::detect::to_gray;
use facemirror::track::{rect_f64, FaceLandmarker};

fn benches(c: &mut Criterion) {
    let lm = FaceLandmarker::new(None).expect("assets/asm68.bin and cnn68.bin");
    let path = DataDirs::new(None)
        .find("faces68/val.manifest.txt", "")
        .expect("faces68")
        .with_file_name("val");
    let mut files: Vec<_> = std::fs::read_dir(&path)
        .expect("val folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "jpg"))
        .collect();
    files.sort();
    let rgb = facemirror::imageio::load_rgb(&files[0]).expect("decodes");
    let gray = to_gray(&rgb);
    let truth = read_pts(&files[0].with_extension("pts")).expect("pts");
    let found = lm.run_gray(&gray);
    let face = found.faces.first().expect("a face in the first val image");
    let start = lm
        .model
        .start_from_box(rect_f64(face.face_box), face.cascade);
    let pyr = ImagePyramid::new(&gray);
    let tracked_start = lm.model.start_from_shape(&truth);
    let mut group = c.benchmark_group(format!(
        "landmarks {}x{} face {}px",
        gray.width(),
        gray.height(),
        face.face_box.w
    ));
    group.bench_function("pyramid", |b| b.iter(|| ImagePyramid::new(&gray)));
    group.bench_function("search from box", |b| {
        b.iter(|| lm.model.search(&pyr, &start, 0))
    });
    group.bench_function(
        "search from the previous shape's similarity (tracking)",
        |b| b.iter(|| lm.model.track_search(&pyr, &tracked_start, 0)),
    );
    let cnn = lm.model.cnn.as_ref().expect("the committed network");
    let crop = cnn.crop_at(&pyr, &cnn.placing(&truth));
    group.bench_function("network pass alone", |b| {
        b.iter(|| cnn.forward(crop.clone()))
    });
    let mut ridge = lm.model.clone();
    ridge.cnn = None;
    group.bench_function("ridge stages alone from box", |b| {
        b.iter(|| ridge.search(&pyr, &start, 0))
    });
    group.finish();
}

criterion_group! {
    name = landmark_benches;
    config = Criterion::default().sample_size(30);
    targets = benches
}
criterion_main!(landmark_benches);
