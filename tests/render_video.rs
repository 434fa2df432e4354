//! `track --render-video`: what ffprobe says of the file, its first frame against a
//! headless `render` of the same parameters, and the failures (no ffmpeg, an unwritable
//! output, a video without a face) that leave nothing behind.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// 30 frames of the talking clip (400×300) as PNGs.
fn frames() -> PathBuf {
    common::talking_frames("render_video_frames")
}

fn track(args: &[&str], path: Option<&str>) -> std::process::Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    cmd.args(["track", "--quiet"])
        .args(args)
        .env("XDG_RUNTIME_DIR", common::xvfb::runtime_dir());
    if let Some(p) = path {
        cmd.env("PATH", p);
    }
    cmd.output().unwrap()
}

fn leftovers(dir: &Path, stem: &str) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.contains(stem))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn the_video_has_every_frame_at_the_input_rate_and_shows_the_tracked_head() {
    let dir = common::output_dir();
    let video = dir.join("render_video.mp4");
    let rows = dir.join("render_video.jsonl");
    let out = track(
        &[
            "--input",
            s(&frames()),
            "--json",
            "--out",
            s(&rows),
            "--render-video",
            s(&video),
            "--side-by-side",
        ],
        None,
    );
    common::assert_success(&out);
    let probe = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v", "-count_frames"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,r_frame_rate,nb_read_frames,pix_fmt",
        ])
        .args(["-of", "json"])
        .arg(&video)
        .output()
        .unwrap();
    let info: serde_json::Value = serde_json::from_slice(&probe.stdout).unwrap();
    let st = &info["streams"][0];
    println!("{st}");
    assert_eq!(st["codec_name"], "h264");
    assert_eq!(st["pix_fmt"], "yuv420p");
    assert_eq!(st["r_frame_rate"], "30/1", "the folder's --fps");
    assert_eq!(st["nb_read_frames"], "30");
    // The head is a square of the input's height (at least 480), the input beside it.
    assert_eq!(
        (st["width"].as_u64(), st["height"].as_u64()),
        (Some(640 + 480), Some(480))
    );

    // The first frame's head is `render --params` of the first frame's parameters.
    let first = dir.join("render_video_first.png");
    let status = Command::new("ffmpeg")
        .args(["-loglevel", "error", "-y", "-i"])
        .arg(&video)
        .args(["-frames:v", "1"])
        .arg(&first)
        .status()
        .unwrap();
    assert!(status.success());
    let reference = dir.join("render_video_reference.png");
    let out = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args([
            "render",
            "--size",
            "480x480",
            "--params",
            s(&rows),
            "--out",
            s(&reference),
        ])
        .output()
        .unwrap();
    common::assert_success(&out);
    let got = image::open(&first).unwrap().to_rgb8();
    let want = image::open(&reference).unwrap().to_rgb8();
    let mut sum = 0u64;
    for y in 0..480 {
        for x in 0..480 {
            let (a, b) = (got.get_pixel(640 + x, y).0, want.get_pixel(x, y).0);
            sum += (0..3)
                .map(|c| (a[c] as i64 - b[c] as i64).unsigned_abs())
                .sum::<u64>();
        }
    }
    let mean = sum as f64 / (480.0 * 480.0 * 3.0);
    println!("mean difference from render --params: {mean:.2} levels");
    assert!(
        mean < 3.0,
        "the first frame's head differs by {mean:.2} levels on average"
    );
    // The left part is the input frame, not the head's background.
    let p = got.get_pixel(20, 240).0;
    assert!(
        p[0] > 100 && p[1] > 100,
        "the input frame on the left: {p:?}"
    );
}

#[test]
fn failures_are_one_clear_line_and_leave_no_file() {
    let dir = common::output_dir();
    let video = dir.join("render_video_nothing.mp4");
    let rows = dir.join("render_video_bad_rows.csv");
    // No ffmpeg on PATH (the input is a folder of PNGs, which needs none).
    let out = track(
        &[
            "--input",
            s(&frames()),
            "--out",
            s(&rows),
            "--render-video",
            s(&video),
        ],
        Some("/nonexistent"),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("ffmpeg on PATH"), "{err}");
    assert!(leftovers(&dir, "render_video_nothing").is_empty());
    // An output that cannot be written.
    let out = track(
        &[
            "--input",
            s(&frames()),
            "--out",
            s(&rows),
            "--render-video",
            "/nonexistent/v.mp4",
        ],
        None,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("/nonexistent/v.mp4"), "{err}");
    // A clip with no face in it: nothing to show, nothing written.
    let empty = dir.join("render_video_empty");
    std::fs::create_dir_all(&empty).unwrap();
    let grey = image::RgbImage::from_pixel(320, 240, image::Rgb([90, 90, 90]));
    for i in 0..5 {
        grey.save(empty.join(format!("g{i}.png"))).unwrap();
    }
    let out = track(
        &[
            "--input",
            s(&empty),
            "--out",
            s(&rows),
            "--render-video",
            s(&video),
        ],
        None,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no face was found"), "{err}");
    assert!(
        err.contains(s(&video)),
        "the line names the output not written: {err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(leftovers(&dir, "render_video_nothing").is_empty());
}
