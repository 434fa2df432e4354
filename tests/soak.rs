//! The live window left running: resident memory stays flat after it has settled (the
//! live window under Xvfb on a real clip, tracker running, sampled once a second, the
//! smoothing fixed so that no quality change falls in the minute measured).

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::xvfb::{resident_kib, runtime_dir, Xvfb};

const SETTLE_S: u64 = 20;
const SAMPLE_S: u64 = 60;

#[test]
fn the_live_window_keeps_memory_flat_for_a_minute() {
    let xvfb = Xvfb::start();
    let video = common::data()
        .find("video/talking_cap12.mp4", "")
        .expect("the talking clip in ../shared/data/video");
    let log = common::output_dir().join("soak_live.log");
    let mut child = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["live", "--input"])
        .arg(&video)
        .args([
            "--exit-after-seconds",
            &(SETTLE_S + SAMPLE_S + 30).to_string(),
            // The smoothing fixed at the level `auto` starts from on a CPU: on this
            // machine the frames sit at the edge of the clip's 40 ms, and `auto` dropping
            // a step mid-soak rebuilds the head (a one-off step in resident memory that
            // is not growth).
            "--smooth",
            "1",
        ])
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", runtime_dir())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("facemirror starts");
    let start = Instant::now();
    let mut samples: Vec<(f64, u64)> = Vec::new();
    while start.elapsed() < Duration::from_secs(SETTLE_S + SAMPLE_S) {
        std::thread::sleep(Duration::from_secs(1));
        let Some(kib) = resident_kib(child.id()) else {
            break;
        };
        if child.try_wait().unwrap().is_some() {
            break;
        }
        samples.push((start.elapsed().as_secs_f64(), kib));
    }
    let _ = child.kill();
    let _ = child.wait();
    let stderr = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        samples.len() as u64 >= SETTLE_S + SAMPLE_S - 5,
        "the window ran for the whole soak ({} samples)\n{stderr}",
        samples.len()
    );
    let settled: Vec<u64> = samples
        .iter()
        .filter(|(t, _)| *t >= SETTLE_S as f64)
        .map(|s| s.1)
        .collect();
    let first = settled[..5].iter().copied().min().unwrap();
    let last = settled[settled.len() - 5..].iter().copied().max().unwrap();
    let growth_mb = (last as f64 - first as f64) / 1024.0;
    let curve: Vec<String> = samples
        .iter()
        .step_by(10)
        .map(|(t, k)| format!("{t:.0}s {:.1}MB", *k as f64 / 1024.0))
        .collect();
    eprintln!("resident: {} (growth {growth_mb:+.1} MB)", curve.join(", "));
    assert!(
        first > 50_000,
        "a window with its tracker holds more than 50 MB: {first} KiB"
    );
    assert!(
        growth_mb <= 10.0,
        "the live window grew by {growth_mb:.1} MB in {SAMPLE_S} s: {}",
        curve.join(", ")
    );
}
