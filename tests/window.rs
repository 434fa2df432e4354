//! The live window under Xvfb: the app starts on an image folder standing in for the
//! camera, tracks it, draws the head and the camera overlay, saves a screenshot of the
//! window and closes cleanly (its threads joined, exit status 0).

mod common;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::xvfb::{run_with_limit, runtime_dir, Xvfb};

#[test]
fn the_live_window_shows_the_tracked_head_and_closes_cleanly() {
    let xvfb = Xvfb::start();
    let dir = common::output_dir().join("window_frames");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("faces68/val/helen_train_1385689774_1.jpg", "")
        .unwrap();
    for i in 0..6 {
        std::fs::copy(&photo, dir.join(format!("frame{i:02}.jpg"))).unwrap();
    }
    let shot = common::output_dir().join("window.png");
    let _ = std::fs::remove_file(&shot);
    let xdg = runtime_dir();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    cmd.args(["live", "--input"])
        .arg(&dir)
        .args(["--exit-after", "25", "--screenshot-on-exit"])
        .arg(&shot)
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", &xdg);
    let (code, stdout, stderr) = run_with_limit(cmd, Duration::from_secs(240));
    assert_eq!(
        code,
        Some(0),
        "facemirror live exits cleanly\nstdout: {stdout}\nstderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stdout.contains("saved"), "{stdout}");

    let img = image::open(&shot)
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
