//! The live pipeline's threads on an image folder standing in for a camera: results come
//! in frame order, a consumer that does not keep up makes the slots drop (and count)
//! stale values instead of queueing them, and stopping ends both threads at once.

mod common;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use facemirror::app::{Pipeline, SourceChoice, TrackerCommand, Waker};
use facemirror::track::{FaceLandmarker, TrackerSettings};

#[test]
fn the_pipeline_tracks_drops_stale_results_and_stops_promptly() {
    let dir = common::output_dir().join("pipeline_frames");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("faces68/val/helen_train_1385689774_1.jpg", "")
        .unwrap();
    for i in 0..4 {
        std::fs::copy(&photo, dir.join(format!("f{i}.jpg"))).unwrap();
    }
    let wakes = Arc::new(AtomicU64::new(0));
    let w = wakes.clone();
    let waker = Waker::new(move || {
        w.fetch_add(1, Ordering::Relaxed);
    });
    let model = common::model();
    let mut pipeline = Pipeline::start(
        SourceChoice::File {
            path: dir.clone(),
            fps: 100.0,
        },
        FaceLandmarker::new(None).unwrap(),
        model,
        TrackerSettings {
            calibrate_frames: 5,
            ..TrackerSettings::default()
        },
        waker.clone(),
        Arc::default(),
    );
    // Take results as they come until the calibration is done.
    let start = Instant::now();
    let mut frames = Vec::new();
    let mut calibrated = false;
    while start.elapsed() < Duration::from_secs(60) && (frames.len() < 12 || !calibrated) {
        waker.handled();
        if let Some(r) = pipeline.latest() {
            assert!(r.result.success, "frame {} tracked", r.result.frame);
            assert_eq!(r.mesh.len(), 113, "the projected CANDIDE-3 vertices");
            frames.push(r.result.frame);
            calibrated |= r.calibrated;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(frames.len() >= 12, "{} results in a minute", frames.len());
    assert!(calibrated, "the SUs were calibrated on the first frames");
    assert!(
        frames.windows(2).all(|w| w[0] < w[1]),
        "results in frame order: {frames:?}"
    );
    assert!(wakes.load(Ordering::Relaxed) >= 1);
    assert!(pipeline.send(TrackerCommand::Calibrate(3)));

    // Not taking for a while: the result slot keeps only the newest.
    let before = pipeline.dropped_results();
    std::thread::sleep(Duration::from_millis(600));
    let newest = pipeline.latest().expect("a result is waiting");
    assert!(pipeline.latest().is_none(), "the slot held one result");
    assert!(
        pipeline.dropped_results() > before,
        "stale results were dropped and counted"
    );
    assert!(newest.result.frame > *frames.last().unwrap());

    let t = Instant::now();
    pipeline.stop();
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "stopping took {:?}",
        t.elapsed()
    );
    assert!(pipeline.latest().is_none(), "nothing comes after stopping");
}
