//! Criterion benchmarks of one tracker frame at 640×480 on one core (capture and render
//! excluded): the track state (a fresh search from the last shape's similarity + fit),
//! the same with an upright re-detection around the face, and the acquire state (one
//! whole-frame scan, upright or turned, + a search from the box refined once + cold fit),
//! the track state handing each result to a VMC sender, and the gaze alone (both irises
//! found and turned into directions).

use criterion::{criterion_group, criterion_main, Criterion};
use facemirror::candide::CandideModel;
use facemirror::data::DataDirs;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::track::{FaceLandmarker, StageTimes, Tracker, TrackerSettings};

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
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let tracker = |calibrate_frames| {
        Tracker::new(
            &lm,
            &fitter,
            model.neutral_params(),
            TrackerSettings {
                calibrate_frames,
                ..TrackerSettings::default()
            },
        )
    };
    let mut calibrated = tracker(10);
    for i in 0..12 {
        assert!(calibrated.process(&gray, i, i as f64 / 30.0).success);
    }
    assert!(calibrated.calibrated, "calibrated on the first 10 frames");
    // A tracker that re-detects around the face on every frame (as on a frame whose
    // confidence fell): the worst case of the track state.
    let mut redetecting = Tracker::new(
        &lm,
        &fitter,
        model.neutral_params(),
        TrackerSettings {
            redetect_below: 1.1,
            ..TrackerSettings::default()
        },
    );
    assert!(redetecting.process(&gray, 0, 0.0).success);
    let mut uncalibrated = tracker(0);
    assert!(
        uncalibrated.process(&gray, 0, 0.0).success,
        "the face is acquired"
    );
    let mut i = 12;
    let mut group = c.benchmark_group("track 640x480");
    group.bench_function("track frame", |b| {
        b.iter(|| {
            i += 1;
            calibrated.process(&gray, i, i as f64 / 30.0)
        })
    });
    // The same frame handed to a VMC sender (ARKit and VRM names) aimed at a loopback
    // socket: what `--vmc` costs the tracker's thread is the hand-off, the sender's own
    // thread encodes and sends.
    let receiver = std::net::UdpSocket::bind("127.0.0.1:0").expect("a loopback port");
    let target = facemirror::send::SendTarget {
        host: "127.0.0.1".into(),
        port: receiver.local_addr().expect("bound").port(),
    };
    let vmc = facemirror::send::OscFormat::Vmc(facemirror::send::BlendshapeSet::Both);
    let encoder = facemirror::send::OscEncoder::new(vmc, &model);
    let senders = facemirror::send::Senders::new(vec![facemirror::send::OscSender::start(
        vmc, encoder, target, true,
    )
    .expect("sender thread")]);
    group.bench_function("track frame, sending VMC", |b| {
        b.iter(|| {
            i += 1;
            let r = calibrated.process(&gray, i, i as f64 / 30.0);
            senders.offer(&facemirror::send::FaceFrame::new(&r, true, (640, 480)));
            r
        })
    });
    let last = calibrated.process(&gray, i, i as f64 / 30.0);
    let frame = facemirror::send::FaceFrame::new(&last, true, (640, 480));
    group.bench_function("VMC hand-off alone (the tracker thread's share)", |b| {
        b.iter(|| senders.offer(&frame))
    });
    let encoder = facemirror::send::OscEncoder::new(vmc, &model);
    let mut buf = Vec::new();
    group.bench_function("VMC bundle encoding (the sender thread's share)", |b| {
        b.iter(|| {
            buf.clear();
            rosc::encoder::encode_into(&encoder.bundle(&frame), &mut buf).expect("encodes")
        })
    });
    // The gaze's own share of a tracked frame: both irises between the frame's points,
    // their directions with its pose.
    let rest = facemirror::track::GazeRest::default();
    assert!(last
        .gaze
        .is_some_and(|g| g.eyes.iter().all(Option::is_some)));
    group.bench_function("gaze alone (both irises and directions)", |b| {
        b.iter(|| facemirror::track::measure_gaze(&gray, &last.points, &last.params.pose, &rest))
    });
    group.bench_function("track frame, SUs free (before calibration)", |b| {
        b.iter(|| {
            i += 1;
            uncalibrated.process(&gray, i, i as f64 / 30.0)
        })
    });
    group.bench_function("track frame with ROI re-detection", |b| {
        b.iter(|| {
            i += 1;
            redetecting.process(&gray, i, i as f64 / 30.0)
        })
    });
    group.bench_function("acquire frame", |b| {
        b.iter(|| tracker(0).process(&gray, 0, 0.0))
    });
    // The same face rolled 25°, found by the turned scans (four rolls on a copy reduced
    // to 320×240), which every second frame of an acquiring or lost tracker runs.
    let rolled = facemirror::detect::UprightView::whole(&gray, -25f64.to_radians()).image;
    let empty = image::GrayImage::from_pixel(640, 480, image::Luma([90]));
    // A tracker whose next scan is the turned one (its first, upright, frame saw nothing).
    let turned = || {
        let mut t = tracker(0);
        assert!(!t.process(&empty, 0, 0.0).success);
        t
    };
    assert!(
        turned().process(&rolled, 1, 1.0 / 30.0).success,
        "the turned scans find the rolled face"
    );
    group.bench_function("acquire frame, turned scans (rolled face)", |b| {
        b.iter_batched(
            turned,
            |mut t| t.process(&rolled, 1, 1.0 / 30.0),
            criterion::BatchSize::SmallInput,
        )
    });
    group.bench_function("lost frame (no face, one scan)", |b| {
        let mut lost = tracker(0);
        let mut k = 0;
        b.iter(|| {
            k += 1;
            lost.process(&empty, k, k as f64 / 30.0)
        })
    });
    // The stage split: medians over 100 frames of each kind.
    let split = |name: &str, mut frame: Box<dyn FnMut(u64) -> StageTimes + '_>| {
        let mut rows: Vec<StageTimes> = (0..100).map(&mut frame).collect();
        let median = |f: fn(&StageTimes) -> f64, rows: &mut Vec<StageTimes>| {
            rows.sort_by(|a, b| f(a).total_cmp(&f(b)));
            f(&rows[rows.len() / 2])
        };
        eprintln!(
            "{name}: median ms detect {:.3}, landmarks {:.3}, fit {:.3}, gaze {:.3}, total {:.3}",
            median(|t| t.detect, &mut rows),
            median(|t| t.landmarks, &mut rows),
            median(|t| t.fit, &mut rows),
            median(|t| t.gaze, &mut rows),
            median(|t| t.total, &mut rows)
        );
    };
    split(
        "track frame",
        Box::new(|k| calibrated.process(&gray, i + k, (i + k) as f64 / 30.0).ms),
    );
    split(
        "track frame with ROI re-detection",
        Box::new(|k| redetecting.process(&gray, i + k, (i + k) as f64 / 30.0).ms),
    );
    split(
        "acquire frame",
        Box::new(|_| tracker(0).process(&gray, 0, 0.0).ms),
    );
    split(
        "acquire frame, turned scans",
        Box::new(|_| turned().process(&rolled, 1, 1.0 / 30.0).ms),
    );
    group.finish();
    let sent = senders.finish();
    eprintln!("VMC bundles sent during the bench: {}", sent[0].sent);
}

criterion_group! {
    name = track_benches;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(track_benches);
