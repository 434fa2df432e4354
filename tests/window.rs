//! The live window under Xvfb (X11) and under a headless Weston (Wayland): the app starts
//! on an image folder standing in for the camera, tracks it, draws the head and the
//! camera overlay, saves a screenshot of the window and closes cleanly (its threads
//! joined, exit status 0).

mod common;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::xvfb::{run_with_limit, runtime_dir, Xvfb};

/// The screenshot of a live window tracking the val photo: a lit, skin-coloured head on
/// the left, the camera image in the panel.
fn check_live_screenshot(shot: &Path) {
    let img = image::open(shot)
        .expect("the screenshot is a PNG")
        .to_rgb8();
    let (w, h) = img.dimensions();
    assert!(w >= 1000 && h >= 600, "window of {w}x{h}");
    // The head: the left part of the window is mostly background, with a lit,
    // skin-coloured head in the middle.
    let (bg, head_w) = ([36u8, 41, 48], (w as f32 * 0.55) as u32);
    let mut skin = 0;
    let mut not_bg = 0;
    for y in 0..h {
        for x in 0..head_w {
            let p = img.get_pixel(x, y).0;
            let d = (0..3)
                .map(|c| (p[c] as i32 - bg[c] as i32).abs())
                .max()
                .unwrap();
            if d > 30 {
                not_bg += 1;
            }
            if p[0] > 150 && p[0] > p[2] + 40 && p[1] > 90 {
                skin += 1;
            }
        }
    }
    let area = (head_w * h) as f64;
    eprintln!(
        "head area: {:.1} % drawn, {:.1} % skin",
        100.0 * not_bg as f64 / area,
        100.0 * skin as f64 / area
    );
    assert!(
        not_bg as f64 > 0.12 * area && skin as f64 > 0.08 * area,
        "head area: {:.1} % drawn, {:.1} % skin",
        100.0 * not_bg as f64 / area,
        100.0 * skin as f64 / area
    );
    // The panel shows the camera image: many distinct colours in its upper part.
    let mut colours = std::collections::HashSet::new();
    for y in 0..h / 2 {
        for x in (w as f32 * 0.7) as u32..w {
            let p = img.get_pixel(x, y).0;
            colours.insert([p[0] >> 3, p[1] >> 3, p[2] >> 3]);
        }
    }
    eprintln!("{} colours in the panel", colours.len());
    assert!(
        colours.len() > 500,
        "{} colours in the panel",
        colours.len()
    );
}

/// A folder of six copies of one val photo, standing in for the camera.
fn photo_frames(name: &str) -> std::path::PathBuf {
    let dir = common::output_dir().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("faces68/val/helen_train_1385689774_1.jpg", "")
        .unwrap();
    for i in 0..6 {
        std::fs::copy(&photo, dir.join(format!("frame{i:02}.jpg"))).unwrap();
    }
    dir
}

/// Runs the live window on the frame folder `dir` for 25 drawn results, saving `shot`,
/// with `display` choosing the display server; asserts a clean exit (`what` says which
/// run) and returns its standard output and error.
fn live_on_frames(
    dir: &Path,
    shot: &Path,
    what: &str,
    display: impl FnOnce(&mut Command),
) -> (String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    cmd.args(["live", "--input"])
        .arg(dir)
        .args(["--exit-after", "25", "--screenshot-on-exit"])
        .arg(shot);
    display(&mut cmd);
    let (code, stdout, stderr) = run_with_limit(cmd, Duration::from_secs(240));
    assert_eq!(
        code,
        Some(0),
        "facemirror live {what}\nstdout: {stdout}\nstderr: {stderr}"
    );
    (stdout, stderr)
}

/// The same window natively on Wayland: a headless Weston compositor (Debian `weston`),
/// no X server at all.
#[test]
fn the_live_window_runs_natively_under_wayland() {
    let weston = common::xvfb::Weston::start();
    let dir = photo_frames("wayland_frames");
    let shot = common::output_dir().join("window_wayland.png");
    let _ = std::fs::remove_file(&shot);
    let (_, stderr) = live_on_frames(&dir, &shot, "on Wayland", |cmd| {
        cmd.env_remove("DISPLAY")
            .env("WAYLAND_DISPLAY", &weston.socket)
            .env("XDG_RUNTIME_DIR", &weston.runtime_dir);
    });
    assert!(!stderr.contains("panicked"), "{stderr}");
    check_live_screenshot(&shot);
}

#[test]
fn the_live_window_shows_the_tracked_head_and_closes_cleanly() {
    let xvfb = Xvfb::start();
    let dir = photo_frames("window_frames");
    let shot = common::output_dir().join("window.png");
    let _ = std::fs::remove_file(&shot);
    let xdg = runtime_dir();
    let (stdout, stderr) = live_on_frames(&dir, &shot, "exits cleanly", |cmd| {
        cmd.env("DISPLAY", &xvfb.display)
            .env_remove("WAYLAND_DISPLAY")
            .env("XDG_RUNTIME_DIR", &xdg);
    });
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stdout.contains("saved"), "{stdout}");

    check_live_screenshot(&shot);

    // No camera: the window still opens, says so over the head, and keeps retrying.
    if !Path::new("/dev/video9").exists() {
        let shot = common::output_dir().join("window_no_camera.png");
        let _ = std::fs::remove_file(&shot);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
        cmd.args([
            "live",
            "--camera",
            "9",
            "--exit-after-seconds",
            "3",
            "--screenshot-on-exit",
        ])
        .arg(&shot)
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", &xdg);
        let (code, _, stderr) = run_with_limit(cmd, Duration::from_secs(120));
        assert_eq!(code, Some(0), "{stderr}");
        assert!(stderr.contains("/dev/video9 does not exist"), "{stderr}");
        assert_eq!(
            stderr.matches("retrying").count(),
            1,
            "the message is said once, not every retry: {stderr}"
        );
        let img = image::open(&shot).unwrap().to_rgb8();
        // The red message across the top of the head view.
        let red = (0..80)
            .flat_map(|y| (0..img.width() / 2).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = img.get_pixel(x, y).0;
                p[0] > 200 && p[1] < 170 && p[2] < 160
            })
            .count();
        assert!(red > 300, "{red} message pixels");
    }
}

/// `live --stats`: the run's numbers are written, the quality auto picks for a CPU
/// adapter is the low one, and the window draws only for new results (no frame loop).
#[test]
fn live_stats_report_the_run_and_the_window_draws_only_for_results() {
    let xvfb = Xvfb::start();
    let clip = common::data().find("video/talking_cap12.mp4", "").unwrap();
    let run = |quality: &str| -> serde_json::Value {
        let stats = common::output_dir().join(format!("window_stats_{quality}.json"));
        let _ = std::fs::remove_file(&stats);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
        cmd.args(["live", "--input"])
            .arg(&clip)
            .args(["--exit-after-seconds", "8", "--quality", quality, "--stats"])
            .arg(&stats)
            .env("DISPLAY", &xvfb.display)
            .env_remove("WAYLAND_DISPLAY")
            .env("XDG_RUNTIME_DIR", runtime_dir());
        let (code, stdout, stderr) = run_with_limit(cmd, Duration::from_secs(240));
        assert_eq!(code, Some(0), "stdout: {stdout}\nstderr: {stderr}");
        let text = std::fs::read_to_string(&stats).expect("--stats writes its file");
        serde_json::from_str(&text).expect("--stats writes JSON")
    };
    let auto = run("auto");
    let cpu = auto["adapter"]["type"] == "Cpu";
    eprintln!("{auto:#}");
    let produced = auto["results_from_tracker"].as_u64().unwrap();
    let presented = auto["frames_presented"].as_u64().unwrap();
    let drawn = auto["results_drawn"].as_u64().unwrap();
    assert!(produced > 20, "{produced} results in 8 s");
    assert!(drawn > 0 && drawn <= produced);
    // Frames come from results (and the odd status change), not from a redraw loop.
    assert!(
        presented <= produced + 20,
        "{presented} frames presented for {produced} results"
    );
    let lat = &auto["latency_ms"];
    let (p50, p95, max) = (
        lat["p50"].as_f64().unwrap(),
        lat["p95"].as_f64().unwrap(),
        lat["max"].as_f64().unwrap(),
    );
    assert!(0.0 < p50 && p50 <= p95 && p95 <= max.ceil() + 1.0, "{lat}");
    assert!(auto["render_fps"]["median"].as_f64().unwrap() > 0.0);
    let drawing = &auto["drawing"];
    if cpu {
        // A CPU adapter keeps the panel cached; MSAA only where the frames left room.
        assert_ne!(drawing["level"], "high", "{drawing}");
        let msaa = if drawing["level"] == "low" { 1 } else { 4 };
        assert_eq!(drawing["msaa"], msaa, "{drawing}");
        assert_eq!(drawing["panel_layer"], true, "{drawing}");
    }
    let high = run("high");
    assert_eq!(high["drawing"]["level"], "high");
    assert_eq!(high["drawing"]["msaa"], 4);
}

/// The viewer's window and `render` draw the same head the same way: one renderer, one
/// screenshot path (the window's frame drawn again off screen by the window's renderer).
#[test]
fn the_viewer_window_shows_what_render_draws() {
    let xvfb = Xvfb::start();
    let dir = common::output_dir();
    let shot = dir.join("viewer_window.png");
    let want = dir.join("viewer_render.png");
    let _ = std::fs::remove_file(&shot);
    let xdg = runtime_dir();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    cmd.args(["view", "--au", "Jaw drop=0.5", "--su", "Head height=0.2"])
        .args(["--exit-after", "5", "--screenshot-on-exit"])
        .arg(&shot)
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", &xdg);
    let (code, stdout, stderr) = run_with_limit(cmd, Duration::from_secs(120));
    assert_eq!(code, Some(0), "stdout: {stdout}\nstderr: {stderr}");
    assert!(stdout.contains("saved"), "{stdout}");
    let got = image::open(&shot).expect("the screenshot").to_rgba8();
    let (w, h) = got.dimensions();
    let out = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["render", "--au", "Jaw drop=0.5", "--su", "Head height=0.2"])
        .args(["--size", &format!("{w}x{h}"), "--out"])
        .arg(&want)
        .env("XDG_RUNTIME_DIR", &xdg)
        .output()
        .unwrap();
    common::assert_success(&out);
    let want = image::open(&want).unwrap().to_rgba8();
    let sum: u64 = got
        .pixels()
        .zip(want.pixels())
        .map(|(a, b)| (0..3).map(|c| a[c].abs_diff(b[c]) as u64).sum::<u64>())
        .sum();
    let mean = sum as f64 / (w as f64 * h as f64 * 3.0);
    eprintln!("viewer window vs render: {w}x{h}, mean difference {mean:.3} levels");
    assert!(
        mean < 1.0,
        "the viewer differs from render by {mean:.3} levels"
    );
    // And it is a head, not an empty frame.
    let bg = got.get_pixel(0, 0);
    let head = got.pixels().filter(|p| p.0[..3] != bg.0[..3]).count();
    assert!(head * 10 > (w * h) as usize, "only {head} pixels of head");
}

/// A signal quits the live window as its close button does: the screenshot on exit and
/// the stats are written, one line says so, and the status is 1.
#[test]
fn a_signal_quits_the_live_window_with_its_outputs_written() {
    let xvfb = Xvfb::start();
    let clip = common::data().find("video/talking_cap12.mp4", "").unwrap();
    let dir = common::TestDir::new("window-signal");
    let (stats, shot) = (dir.join("stats.json"), dir.join("shot.png"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["live", "--input"])
        .arg(&clip)
        .arg("--stats")
        .arg(&stats)
        .arg("--screenshot-on-exit")
        .arg(&shot)
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", runtime_dir())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Long enough for the window to be up and tracking.
    std::thread::sleep(Duration::from_secs(12));
    // SAFETY: kill(2) on the child this test started.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the window did not quit"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("stopped by a signal") && err.contains("stats.json"),
        "{err}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(json["results_from_tracker"].as_u64().unwrap() > 0, "{json}");
    check_live_screenshot(&shot);
}
