//! Drawing the head many times keeps memory flat (alone in its test binary, so the
//! process's resident memory is this test's): lavapipe once leaked ~240 KB per draw of
//! the deforming shader, 1.7 GB after five minutes of the live window.

mod common;

use facemirror::candide::UnitKind;
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;

use common::xvfb::resident_kib;

#[test]
fn drawing_the_moving_head_many_times_keeps_memory_flat() {
    let gpu = Gpu::headless().expect("a Vulkan adapter (lavapipe)");
    let scene = HeadScene::load(&common::data(), None, None).expect("the head loads");
    let options = SnapshotOptions {
        width: 160,
        height: 160,
        ..Default::default()
    };
    let shots = Snapshotter::new(&gpu, &scene, options).unwrap();
    let camera = OrbitCamera::default();
    let m = &scene.model;
    // The jaw opens and closes as in a live session, so the deformation has units to
    // blend on every frame.
    let params_at = |i: usize| {
        let mut p = m.neutral_params();
        let t = (i as f32 * 0.05).sin() * 0.5 + 0.5;
        p.set(m, UnitKind::Au, "Jaw drop", t).unwrap();
        p.set(m, UnitKind::Au, "Lip stretcher", 1.0 - t).unwrap();
        p
    };
    let pid = std::process::id();
    let frame = |i: usize| shots.draw(&gpu, &params_at(i), &camera).unwrap();
    for i in 0..200 {
        frame(i);
    }
    let before = resident_kib(pid).expect("our own VmRSS");
    for i in 200..1700 {
        frame(i);
    }
    let after = resident_kib(pid).expect("our own VmRSS");
    let growth_mb = (after as f64 - before as f64) / 1024.0;
    eprintln!("resident {before} KiB -> {after} KiB over 1500 frames ({growth_mb:+.1} MB)");
    assert!(before > 10_000, "a plausible reading: {before} KiB");
    assert!(
        growth_mb < 8.0,
        "1500 frames grew resident memory by {growth_mb:.1} MB"
    );

    // The frames drawn are the moving head: an open and a closed jaw differ.
    let open = shots.frame(&gpu, &params_at(31), &camera).unwrap();
    let closed = shots.frame(&gpu, &params_at(94), &camera).unwrap();
    let changed = open
        .pixels()
        .zip(closed.pixels())
        .filter(|(a, b)| a.0 != b.0)
        .count();
    assert!(
        changed > 200,
        "{changed} pixels differ between jaw open and closed"
    );
}
