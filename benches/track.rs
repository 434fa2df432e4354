//! Criterion benchmarks of one tracker frame at 640×480 on one core (capture and render
//! excluded): the track state (landmarks from the last shape + fit) and the acquire state
//! (full-frame detection + landmarks from the box + cold fit).

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::candide::CandideModel;
use facemirror::data::DataDirs;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, Tracker, TrackerSettings};

fn benches(c: &mut Criterion) {
    let data = DataDirs::new(None);
    let path = data.find("photos/codait_luciano.jpg", "").expect("photo");
    let rgb = facemirror::imageio::load_rgb(&path).expect("decodes");
    let mut canvas = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 90, 90]));
    let face = image::imageops::resize(&rgb, 300, 300, image::imageops::FilterType::Triangle);
    image::imageops::overlay(&mut canvas, &face, 170, 90);
    let gray = to_gray(&canvas);
    let model = CandideModel::load(&data.candide().expect("candide")).expect("model");
    let lm = FaceLandmarker::new(None).expect("assets/asm68.bin");
    let fitter = CandideFitter::new(
        &model,
        FitSettings {
            temporal: 0.3,
            ..FitSettings::new(&model)
        },
    );
    let mut tracker = Tracker::new(
        &lm,
        &fitter,
        model.neutral_params(),
        TrackerSettings::default(),
    );
    let first = tracker.process(&gray, 0, 0.0);
    assert!(first.success, "the face is acquired");
    let mut i = 1;
    let mut group = c.benchmark_group("track 640x480");
    group.bench_function("track frame", |b| {
        b.iter(|| {
            i += 1;
            tracker.process(&gray, i, i as f64 / 30.0)
        })
    });
    let r = tracker.process(&gray, i + 1, 0.0);
    eprintln!(
        "track frame split ms: {:?} (state {})",
        r.ms,
        r.state.name()
    );
    group.bench_function("acquire frame", |b| {
        b.iter(|| {
            let mut t = Tracker::new(
                &lm,
                &fitter,
                model.neutral_params(),
                TrackerSettings::default(),
            );
            t.process(&gray, 0, 0.0)
        })
    });
    group.finish();
}

criterion_group! {
    name = track_benches;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(track_benches);
