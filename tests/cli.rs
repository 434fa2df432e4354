//! The command line on bad input: one clear line on stderr and a non-zero exit status.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn facemirror(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .expect("run facemirror")
}

/// The error lines of stderr (lavapipe may add its own warnings).
fn error_lines(out: &Output) -> Vec<String> {
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter(|l| l.starts_with("facemirror: error") || l.starts_with("error:"))
        .map(String::from)
        .collect()
}

fn assert_fails_with(args: &[&str], needle: &str) {
    let out = facemirror(args);
    assert!(!out.status.success(), "{args:?} succeeded");
    let lines = error_lines(&out);
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: expected one error line, got {lines:?}"
    );
    assert!(
        lines[0].contains(needle),
        "{args:?}: `{}` does not mention `{needle}`",
        lines[0]
    );
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("panicked"),
        "{args:?} panicked"
    );
}

fn tmp(name: &str) -> String {
    common::output_dir().join(name).display().to_string()
}

#[test]
fn missing_data_file_names_it_and_where_it_looked() {
    assert_fails_with(
        &[
            "--data",
            "/nonexistent-data",
            "render",
            "--out",
            &tmp("x.png"),
        ],
        "candide3/candide3.wfm not found (looked in: /nonexistent-data)",
    );
}

#[test]
fn unknown_au_name_lists_the_known_ones() {
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--au", "Jaw dorp=0.5"],
        "unknown AU `Jaw dorp`",
    );
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--au", "Jaw drop"],
        "expected NAME=VALUE",
    );
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--su", "Head height=abc"],
        "expected NAME=VALUE",
    );
}

#[test]
fn unreadable_texture_names_the_file() {
    let bad = tmp("not-an-image.png");
    std::fs::write(&bad, b"this is not a PNG").unwrap();
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--texture", &bad],
        "not-an-image.png: cannot read the texture",
    );
    assert_fails_with(
        &[
            "render",
            "--out",
            &tmp("x.png"),
            "--texture",
            "/nonexistent.png",
        ],
        "/nonexistent.png",
    );
}

#[test]
fn mismatched_obj_is_refused() {
    let obj = tmp("triangle.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--mesh", &obj],
        "does not match the CANDIDE-3 vertex order",
    );
    assert_fails_with(
        &[
            "export-obj",
            "--out",
            &tmp("y.obj"),
            "--mesh",
            "/nonexistent.obj",
        ],
        "/nonexistent.obj",
    );
}

#[test]
fn nonsense_sizes_and_views_are_refused() {
    for size in ["0x0", "800x0", "axb", "800"] {
        let out = facemirror(&["render", "--out", &tmp("x.png"), "--size", size]);
        assert_eq!(out.status.code(), Some(2), "--size {size}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(size),
            "--size {size}"
        );
    }
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--distance", "0.1"],
        "--distance",
    );
    let out = facemirror(&["render", "--out", &tmp("x.png"), "--msaa", "3"]);
    assert_eq!(out.status.code(), Some(2));
    // Descriptor steps of train-asm: refused before any face is read (the steps taken are
    // in `train_asm_trains_the_stages_its_steps_name`).
    for steps in ["2.5,0", "2,-1", "2,x", "100"] {
        let out = facemirror(&["train-asm", "--out", &tmp("m.bin"), "--steps", steps]);
        assert_eq!(out.status.code(), Some(2), "--steps {steps}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains("--steps"),
            "--steps {steps}"
        );
    }
    // Training numbers that make no sense are refused with the valid range, before any
    // face is read (`--limit 0` once trained on one face, a share of 2 was clamped).
    for (flag, value, range) in [
        ("--limit", "0", "at least 1"),
        ("--starts", "0", "at least 1"),
        ("--variance-share", "2", "at most 1"),
        ("--variance-share", "0", "above 0"),
        ("--ridge", "-1", "above 0"),
    ] {
        let out = facemirror(&["train-asm", "--out", &tmp("m.bin"), flag, value]);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            stderr.contains(flag) && stderr.contains(range),
            "{flag} {value}: {stderr}"
        );
    }
}

#[test]
fn eval_track_refuses_a_reference_without_faces() {
    // An empty reference gave a table of NaN and exit 0.
    let empty = tmp("empty-reference.jsonl");
    std::fs::write(&empty, "").unwrap();
    let clip = common::data().find("video/talking_cap12.mp4", "").unwrap();
    assert_fails_with(
        &[
            "eval-track",
            "--input",
            clip.to_str().unwrap(),
            "--reference",
            &empty,
            "--no-sequences",
        ],
        "empty-reference.jsonl: no frame with a face",
    );
}

#[test]
fn bad_params_file_names_file_and_line() {
    let p = tmp("bad-params.json");
    std::fs::write(&p, "{\n  \"au\": {\"Jaw drop\": 0.5,\n}").unwrap();
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--params", &p],
        "bad-params.json:3: not valid JSON",
    );
    std::fs::write(&p, "{\"au\": {\"Smile\": 0.5}}").unwrap();
    assert_fails_with(
        &["render", "--out", &tmp("x.png"), "--params", &p],
        "unknown AU `Smile`",
    );
}

#[test]
fn unwritable_output_is_an_error() {
    assert_fails_with(
        &[
            "render",
            "--size",
            "32x32",
            "--out",
            "/nonexistent-dir/x.png",
        ],
        "/nonexistent-dir/x.png",
    );
}

#[test]
fn render_writes_the_png_it_names() {
    let out_path = tmp("cli-render.png");
    let _ = std::fs::remove_file(&out_path);
    let out = facemirror(&[
        "render",
        "--out",
        &out_path,
        "--size",
        "64x48",
        "--au",
        "Jaw drop=0.5",
        "--yaw",
        "-30",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(Path::new(&out_path)).unwrap();
    assert_eq!((img.width(), img.height()), (64, 48));
}

#[test]
fn without_a_display_the_default_command_tracks_a_photo_and_says_why() {
    let dir = common::output_dir().join("no-display");
    std::fs::create_dir_all(&dir).unwrap();
    for f in ["facemirror-head.png", "facemirror-fit.png"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    // The default command is `live`, with `live`'s options.
    let out = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["--camera", "1"])
        .current_dir(&dir)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("no display"), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("pitch") && stdout.contains("yaw"),
        "{stdout}"
    );
    let head = image::open(dir.join("facemirror-head.png")).unwrap();
    assert_eq!(head.width(), 800);
    let photo = common::data()
        .find("photos/nasa_eileen_collins.jpg", "")
        .unwrap();
    let fit = image::open(dir.join("facemirror-fit.png")).unwrap();
    assert_eq!(
        (fit.width(), fit.height()),
        image::image_dimensions(photo).unwrap()
    );
}

#[test]
fn the_live_options_go_before_no_command_but_the_default_one() {
    // Given without a command they are `live`'s; before another command they are an
    // error, not silently dropped.
    let out = facemirror(&["--camera", "1", "detect", "x.jpg"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--camera"), "{stderr}");
    let out = facemirror(&["--camera", "one"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'one' for '--camera"));
}

#[test]
fn detect_prints_one_object_per_image_and_reports_bad_ones() {
    let dir = common::output_dir().join("detect-in");
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    std::fs::copy(&photo, dir.join("a.jpg")).unwrap();
    std::fs::write(dir.join("b.jpg"), b"\xff\xd8\xff not really a jpeg").unwrap();
    let out = facemirror(&["detect", dir.to_str().unwrap(), "--cascade", "alt"]);
    assert!(
        !out.status.success(),
        "a bad image must make the exit status fail"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(
        lines.len(),
        1,
        "the good image is still processed: {stdout}"
    );
    assert_eq!(lines[0]["width"], 400);
    assert_eq!(lines[0]["faces"].as_array().unwrap().len(), 1);
    assert!(lines[0]["ms"].as_f64().unwrap() > 0.0);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("b.jpg: cannot read the image"), "{stderr}");
    assert!(
        stderr.contains("1 of 2 images could not be processed"),
        "{stderr}"
    );
}

#[test]
fn detect_refuses_bad_cascades_and_arguments() {
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    let photo = photo.to_str().unwrap();
    assert_fails_with(
        &["detect", photo, "--cascade", "/nonexistent.xml"],
        "/nonexistent.xml: cannot read the cascade",
    );
    let bad = tmp("bad-cascade.xml");
    std::fs::write(
        &bad,
        "<opencv_storage><cascade><stageType>BOOST</stageType>",
    )
    .unwrap();
    assert_fails_with(&["detect", photo, "--cascade", &bad], "not well-formed XML");
    let out = facemirror(&["detect", photo, "--scale", "1.0"]);
    assert_eq!(out.status.code(), Some(2));
    let empty = common::output_dir().join("empty-dir");
    std::fs::create_dir_all(&empty).unwrap();
    assert_fails_with(
        &["detect", empty.to_str().unwrap()],
        "holds no JPEG or PNG images",
    );
}

#[test]
fn landmarks_prints_68_points_per_face_and_draws_them() {
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    let draw = common::output_dir().join("landmarks-drawn");
    let out = facemirror(&[
        "landmarks",
        photo.to_str().unwrap(),
        "--json",
        "--draw",
        draw.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap();
    let faces = v["faces"].as_array().unwrap();
    assert_eq!(faces.len(), 1, "{v}");
    let pts = faces[0]["points"].as_array().unwrap();
    assert_eq!(pts.len(), 68);
    // The points lie inside the face box, give or take the jaw and brows.
    let b: Vec<f64> = faces[0]["box"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for p in pts {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!(
            x > b[0] - 0.3 * b[2] && x < b[0] + 1.3 * b[2],
            "{x} outside {b:?}"
        );
        assert!(
            y > b[1] - 0.3 * b[3] && y < b[1] + 1.4 * b[3],
            "{y} outside {b:?}"
        );
    }
    let c = faces[0]["confidence"].as_f64().unwrap();
    assert!(c > 0.5 && c <= 1.0, "confidence {c}");
    assert!(v["ms"].as_f64().unwrap() > 0.0);
    let drawn = image::open(draw.join("codait_luciano.png")).unwrap();
    assert_eq!(drawn.width(), 400);
}

#[test]
fn landmark_commands_refuse_bad_models_and_inputs() {
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    let photo = photo.to_str().unwrap();
    assert_fails_with(
        &["landmarks", photo, "--model", "/nonexistent/asm.bin"],
        "/nonexistent/asm.bin: cannot read the landmark model",
    );
    let foreign = tmp("foreign-model.bin");
    std::fs::write(&foreign, b"GIF89a not a model").unwrap();
    assert_fails_with(
        &["landmarks", photo, "--model", &foreign],
        "not a facemirror landmark model",
    );
    let mut bytes =
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/asm68.bin")).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 1;
    let corrupt = tmp("corrupt-model.bin");
    std::fs::write(&corrupt, &bytes).unwrap();
    assert_fails_with(&["eval", "--model", &corrupt], "checksum mismatch");
    let empty = common::output_dir().join("empty-annotated");
    std::fs::create_dir_all(&empty).unwrap();
    assert_fails_with(
        &["eval", "--data", empty.to_str().unwrap()],
        "holds no JPEG or PNG images",
    );
    let out = facemirror(&["landmarks", "/nonexistent/face.jpg"]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("/nonexistent/face.jpg: cannot read the image"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn fit_writes_params_for_each_face_and_names_bad_lines() {
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    let lm = facemirror(&["landmarks", photo.to_str().unwrap()]);
    assert!(lm.status.success());
    let input = tmp("fit-in.jsonl");
    std::fs::write(&input, &lm.stdout).unwrap();
    let out = tmp("fit-out.jsonl");
    let draw = common::output_dir().join("fit-drawn");
    let run = facemirror(&[
        "fit",
        "--landmarks",
        &input,
        "--out",
        &out,
        "--draw",
        draw.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(v["model_points"].as_array().unwrap().len(), 68);
    assert!(v["au"]["Jaw drop"].is_number() && v["su"]["Head height"].is_number());
    assert!(v["residual"].as_f64().unwrap() < 0.08, "{}", v["residual"]);
    assert!(v["iterations"].as_u64().unwrap() >= 1);
    // The output is a params file `render` reads.
    let png = tmp("fit-render.png");
    let r = facemirror(&["render", "--params", &out, "--out", &png, "--size", "64x64"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(draw.join("codait_luciano.png").exists());

    let bad = tmp("fit-bad.jsonl");
    std::fs::write(
        &bad,
        format!(
            "{}\n{{not json\n",
            String::from_utf8_lossy(&lm.stdout).trim()
        ),
    )
    .unwrap();
    assert_fails_with(
        &["fit", "--landmarks", &bad, "--out", &tmp("x.jsonl")],
        "fit-bad.jsonl:2: not JSON",
    );
    let tiny = tmp("fit-tiny.jsonl");
    let pts: Vec<[f64; 2]> = (0..68)
        .map(|i| [10.0 + (i % 3) as f64 * 0.1, 10.0])
        .collect();
    std::fs::write(
        &tiny,
        serde_json::json!({"image": "x.jpg", "faces": [{"box": [0, 0, 1, 1], "points": pts}]})
            .to_string(),
    )
    .unwrap();
    let t = facemirror(&["fit", "--landmarks", &tiny, "--out", &tmp("y.jsonl")]);
    assert!(!t.status.success());
    let stderr = String::from_utf8_lossy(&t.stderr);
    assert!(stderr.contains("too small a face"), "{stderr}");
    assert_fails_with(
        &[
            "fit",
            "--landmarks",
            "/nonexistent.jsonl",
            "--out",
            &tmp("z.jsonl"),
        ],
        "/nonexistent.jsonl: cannot read",
    );
}

#[test]
fn track_writes_one_csv_row_per_frame_and_refuses_bad_sources() {
    let dir = common::output_dir().join("track-in");
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("photos/codait_luciano.jpg", "")
        .unwrap();
    for i in 0..3 {
        std::fs::copy(&photo, dir.join(format!("f{i}.jpg"))).unwrap();
    }
    let csv = tmp("track.csv");
    let shots = common::output_dir().join("track-shots");
    let out = facemirror(&[
        "track",
        "--input",
        dir.to_str().unwrap(),
        "--out",
        &csv,
        "--quiet",
        "--screenshots",
        shots.to_str().unwrap(),
        "--every",
        "2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "header + 3 frames");
    let header: Vec<&str> = lines[0].split(',').collect();
    assert_eq!(
        &header[..4],
        &["frame", "timestamp", "success", "confidence"]
    );
    assert!(header.contains(&"au_Jaw_drop") && header.contains(&"x_67") && header.contains(&"y_0"));
    for l in &lines[1..] {
        let cells: Vec<&str> = l.split(',').collect();
        assert_eq!(cells.len(), header.len());
        assert_eq!(cells[2], "1", "the face is tracked: {l}");
    }
    assert!(shots.join("head_000000.png").exists() && shots.join("head_000002.png").exists());
    let json = facemirror(&[
        "track",
        "--input",
        dir.to_str().unwrap(),
        "--json",
        "--quiet",
    ]);
    let first: serde_json::Value = serde_json::from_str(
        String::from_utf8_lossy(&json.stdout)
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert_eq!(first["state"], "acquire");
    assert!(first["ms"]["total"].as_f64().unwrap() > 0.0);

    assert_fails_with(
        &["track", "--input", "/nonexistent/frames"],
        "/nonexistent/frames: no such file or folder",
    );
    let empty = common::output_dir().join("track-empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_fails_with(
        &["track", "--input", empty.to_str().unwrap()],
        "holds no JPEG or PNG images",
    );
}

/// Encodes PNG frames into a lossless video with Debian's ffmpeg.
fn encode_video(frames: &Path, out: &Path) {
    let status = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-framerate", "25", "-i"])
        .arg(frames.join("f%03d.png"))
        .args(["-c:v", "ffv1"])
        .arg(out)
        .status()
        .expect("ffmpeg runs (Debian package ffmpeg; .ci/run installs it)");
    assert!(status.success());
}

#[test]
fn track_reads_a_video_as_it_reads_its_frames() {
    let dir = common::output_dir().join("video-frames");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let photo = common::data()
        .find("faces68/val/helen_train_1385689774_1.jpg", "")
        .unwrap();
    let img = image::open(&photo).unwrap().to_rgb8();
    // Eight frames, the face moving 3 px a frame inside a 640x480 frame.
    for i in 0..8u32 {
        let mut frame = image::RgbImage::from_pixel(640, 480, image::Rgb([100, 110, 120]));
        image::imageops::overlay(&mut frame, &img, 60 + 3 * i as i64, 10);
        frame.save(dir.join(format!("f{i:03}.png"))).unwrap();
    }
    let video = common::output_dir().join("moving.mkv");
    encode_video(&dir, &video);
    let from_video = facemirror(&[
        "track",
        "--input",
        video.to_str().unwrap(),
        "--json",
        "--quiet",
    ]);
    assert!(
        from_video.status.success(),
        "{}",
        String::from_utf8_lossy(&from_video.stderr)
    );
    let from_frames = facemirror(&[
        "track",
        "--input",
        dir.to_str().unwrap(),
        "--json",
        "--fps",
        "25",
        "--quiet",
    ]);
    let rows = |o: &Output| -> Vec<serde_json::Value> {
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let (v, f) = (rows(&from_video), rows(&from_frames));
    assert_eq!(v.len(), 8, "one row per video frame");
    assert_eq!(f.len(), 8);
    for (a, b) in v.iter().zip(&f) {
        assert_eq!(a["success"], true);
        assert!((a["timestamp"].as_f64().unwrap() - b["timestamp"].as_f64().unwrap()).abs() < 1e-6);
        // A lossless codec: the same pixels, the same landmarks.
        let (pa, pb) = (
            a["points"].as_array().unwrap(),
            b["points"].as_array().unwrap(),
        );
        for (p, q) in pa.iter().zip(pb) {
            let d = (p[0].as_f64().unwrap() - q[0].as_f64().unwrap()).abs()
                + (p[1].as_f64().unwrap() - q[1].as_f64().unwrap()).abs();
            assert!(d < 1e-6, "video and frames disagree: {p} vs {q}");
        }
    }
    // The face moves right: so do the tracked points.
    let x = |r: &serde_json::Value| r["points"][30][0].as_f64().unwrap();
    assert!(
        x(&v[7]) - x(&v[0]) > 12.0,
        "nose tip {} → {}",
        x(&v[0]),
        x(&v[7])
    );

    let not_video = common::output_dir().join("not-a-video.mp4");
    std::fs::write(&not_video, "this is text, not a video").unwrap();
    assert_fails_with(
        &["track", "--input", not_video.to_str().unwrap()],
        "not a readable video",
    );
}

#[test]
fn a_camera_that_does_not_exist_is_named() {
    if Path::new("/dev/video9").exists() {
        return;
    }
    let out = facemirror(&["cameras"]);
    if !Path::new("/dev/video0").exists() {
        assert!(!out.status.success());
        assert_eq!(error_lines(&out).len(), 1, "{:?}", error_lines(&out));
        assert!(error_lines(&out)[0].contains("no cameras found"));
    }
    // Without a display the live command falls back to the photo; with a missing
    // camera and an --input that does not exist it fails naming the input.
    let out = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["live", "--camera", "9", "--input", "/nonexistent/clip.mp4"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let lines = error_lines(&out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(
        lines[0].contains("/nonexistent/clip.mp4: no such file"),
        "{lines:?}"
    );
}

/// A scratch folder of this test binary's own.
fn scratch(name: &str) -> std::path::PathBuf {
    let d = common::output_dir().join("hostile").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn devices_and_fifos_are_refused_where_files_are_expected() {
    let d = scratch("fifo");
    let fifo = d.join("in.xml");
    let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
    assert!(made.success());
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let photo = photo.to_str().unwrap();
    let f = fifo.to_str().unwrap();
    // Each would block forever on the FIFO or read /dev/zero without end.
    assert_fails_with(&["detect", "--cascade", f, photo], "not a regular file");
    assert_fails_with(
        &["detect", "--cascade", "/dev/zero", photo],
        "not a regular file",
    );
    let out = facemirror(&["detect", f]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("in.xml: cannot read the image: it is not a regular file"),
        "{err}"
    );
    assert_fails_with(
        &["render", "--mesh", "/dev/zero", "--out", "x.png"],
        "not a regular file",
    );
    assert_fails_with(&["track", "--input", f, "--quiet"], "not a regular file");
    assert_fails_with(
        &["landmarks", "--model", "/dev/zero", photo],
        "not a regular file",
    );
}

#[test]
fn a_jpeg_claiming_a_huge_size_is_refused_from_its_header() {
    let d = scratch("huge");
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let mut bytes = std::fs::read(photo).unwrap();
    // The SOF marker's height and width fields: 65500 × 65500 (12.9 GB decoded).
    let sof = bytes
        .windows(2)
        .position(|w| w[0] == 0xFF && (w[1] == 0xC0 || w[1] == 0xC2))
        .unwrap();
    bytes[sof + 5..sof + 9].copy_from_slice(&[0xFF, 0xDC, 0xFF, 0xDC]);
    bytes.truncate(sof + 400);
    let p = d.join("huge.jpg");
    std::fs::write(&p, bytes).unwrap();
    let out = facemirror(&["detect", p.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("65500x65500, more than the"), "{err}");
}

#[test]
fn failed_writes_are_errors_and_a_closed_pipe_is_quiet() {
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let out = to_full_disk(&["detect", photo.to_str().unwrap()]);
    assert!(!out.status.success(), "a full stdout is an error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot write to standard output"), "{err}");
    assert_eq!(
        err.matches("No space left").count(),
        1,
        "the cause said once: {err}"
    );
    // A reader that goes away after the first line: status 0, nothing on stderr.
    let out = reader_leaves(&["detect", photo.parent().unwrap().to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // An output file that cannot be written leaves nothing behind.
    let d = scratch("nowrite");
    let o = d.join("x");
    assert_fails_with(
        &["render", "--size", "32x32", "--out", o.to_str().unwrap()],
        ".png, .jpg or .jpeg",
    );
    // A device is written through (never renamed over), where the format is one stream.
    assert_fails_with(
        &["export-gltf", "--out", "/dev/full"],
        "No space left on device",
    );
    assert_fails_with(
        &["export-obj", "--out", "/dev/full"],
        "an .obj is written with a .mtl beside it",
    );
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0, "no file left");
}

/// Runs facemirror with standard output on `/dev/full`.
fn to_full_disk(args: &[&str]) -> Output {
    let full = std::fs::File::options()
        .write(true)
        .open("/dev/full")
        .unwrap();
    Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(args)
        .stdout(full)
        .output()
        .unwrap()
}

/// Runs facemirror with a reader that takes one byte of its output and goes away.
fn reader_leaves(args: &[&str]) -> Output {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 1];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn every_command_that_writes_fails_on_a_full_disk_and_ends_quietly_on_a_closed_pipe() {
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let photo = photo.to_str().unwrap();
    let d = scratch("full");
    let landmarks = d.join("faces.jsonl");
    let out = facemirror(&["landmarks", photo]);
    common::assert_success(&out);
    std::fs::write(&landmarks, &out.stdout).unwrap();
    let frames = common::talking_frames("full_disk");
    let frames = frames.to_str().unwrap();
    // A file name with an extension that is the full device.
    let full_png = d.join("head.png");
    std::os::unix::fs::symlink("/dev/full", &full_png).unwrap();
    let full_png = full_png.to_str().unwrap();
    let stdout_cases: [&[&str]; 3] = [
        &["detect", photo],
        &["landmarks", photo],
        &["track", "--input", frames, "--quiet"],
    ];
    for args in stdout_cases {
        let out = to_full_disk(args);
        let err = error_lines(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err:?}");
        assert_eq!(err.len(), 1, "{args:?}: one line: {err:?}");
        assert!(
            err[0].contains("standard output") && err[0].contains("No space left"),
            "{args:?}: {err:?}"
        );
    }
    let file_cases: [(&[&str], &str); 4] = [
        (
            &[
                "fit",
                "--landmarks",
                landmarks.to_str().unwrap(),
                "--out",
                "/dev/full",
            ],
            "/dev/full",
        ),
        (
            &["track", "--input", frames, "--quiet", "--out", "/dev/full"],
            "/dev/full",
        ),
        (&["render", "--size", "32x32", "--out", full_png], full_png),
        (&["export-obj", "--out", "/dev/full"], "/dev/full"),
    ];
    for (args, file) in file_cases {
        let out = facemirror(args);
        let err = error_lines(&out);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err:?}");
        assert_eq!(err.len(), 1, "{args:?}: one line: {err:?}");
        assert!(err[0].contains(file), "{args:?} names {file}: {err:?}");
    }
    // `| head -1`: the reader takes the first line and leaves; that is no error.
    let pipe_cases: [&[&str]; 3] = [
        &["detect", photo, photo, photo],
        &["landmarks", photo, photo],
        &["track", "--input", frames, "--quiet"],
    ];
    for args in pipe_cases {
        let out = reader_leaves(args);
        assert!(out.status.success(), "{args:?}: {:?}", out.status);
        assert!(
            out.stderr.is_empty(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn drawings_of_images_with_the_same_name_do_not_overwrite_each_other() {
    let d = scratch("draw");
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    for sub in ["a", "b"] {
        std::fs::create_dir_all(d.join(sub)).unwrap();
        std::fs::copy(&photo, d.join(sub).join("x.jpg")).unwrap();
    }
    let out_dir = d.join("drawn");
    let out = facemirror(&[
        "detect",
        "--draw",
        out_dir.to_str().unwrap(),
        d.join("a/x.jpg").to_str().unwrap(),
        d.join("b/x.jpg").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["a_x.png", "b_x.png"]);
}

#[test]
fn a_video_cut_short_is_tracked_to_its_end_and_said_to_lack_frames() {
    let d = scratch("short");
    let clip = common::data()
        .find("video/moving_capture5.mp4", "")
        .unwrap();
    let whole = d.join("whole.mp4");
    let ok = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-i"])
        .arg(&clip)
        .args([
            "-frames:v",
            "60",
            "-c:v",
            "mpeg4",
            "-q:v",
            "5",
            "-movflags",
            "+faststart",
        ])
        .arg(&whole)
        .status()
        .unwrap();
    assert!(ok.success());
    let bytes = std::fs::read(&whole).unwrap();
    let cut = d.join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let csv = d.join("cut.csv");
    let out = facemirror(&[
        "track",
        "--input",
        cut.to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("of the 60 frames its header announces"),
        "{err}"
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert!((10..55).contains(&rows), "{rows} rows of the frames read");
    // The whole clip: every frame, exit 0.
    let out = facemirror(&["track", "--input", whole.to_str().unwrap(), "--quiet"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 61);
}

#[test]
fn arguments_out_of_range_name_their_range() {
    assert_fails_with(&["track", "--input", "x", "--fps", "0"], "above 0");
    assert_fails_with(&["track", "--input", "x", "--fps", "NaN"], "above 0");
    assert_fails_with(&["live", "--exit-after-seconds", "NaN"], "seconds must be");
    assert_fails_with(
        &["render", "--out", "a.png", "--size", "9000x100"],
        "at most 8192",
    );
    assert_fails_with(
        &["detect", "--min-size", "50", "--max-size", "20", "x.jpg"],
        "below --min-size",
    );
    assert_fails_with(&["track", "--input", "x", "--every", "-1"], "'-1'");
}

#[test]
fn train_asm_trains_the_stages_its_steps_name() {
    let out_path = tmp("steps.bin");
    let out = facemirror(&[
        "train-asm",
        "--limit",
        "8",
        "--starts",
        "2",
        "--steps",
        "2.0,1.0",
        "--quiet",
        "--out",
        &out_path,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let model = facemirror::asm::AsmModel::load(Path::new(&out_path)).unwrap();
    assert_eq!(model.settings.steps, vec![2.0, 1.0]);
    assert_eq!(model.stages.len(), 2);
    assert_eq!(model.stages[0].step, 2.0);
}

#[test]
fn an_installed_binary_finds_its_landmark_models_built_in() {
    // A copy far from any assets/ folder, run from where it lies, as `cargo install`
    // leaves it.
    let dir = std::env::temp_dir().join(format!("fm-installed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let exe = dir.join("facemirror");
    std::fs::copy(env!("CARGO_BIN_EXE_facemirror"), &exe).unwrap();
    let photo = common::data().find("photos/codait_bryan.jpg", "").unwrap();
    let photo = std::fs::canonicalize(photo).unwrap();
    let out = Command::new(&exe)
        .current_dir(&dir)
        .env_remove("FACEMIRROR_ASM")
        .env_remove("FACEMIRROR_CNN")
        .arg("landmarks")
        .arg(&photo)
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(line["faces"][0]["points"].as_array().unwrap().len(), 68);
}

#[test]
fn a_headless_run_prints_no_library_chatter_about_xdg_runtime_dir() {
    let d = scratch("xdg");
    for runtime_dir in [None, Some("/nonexistent/xdg")] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
        cmd.args(["render", "--size", "64x64", "--out"])
            .arg(d.join("head.png"))
            .env_remove("WAYLAND_DISPLAY");
        match runtime_dir {
            Some(r) => cmd.env("XDG_RUNTIME_DIR", r),
            None => cmd.env_remove("XDG_RUNTIME_DIR"),
        };
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{runtime_dir:?}: {err}");
        assert!(!err.contains("XDG_RUNTIME_DIR"), "{runtime_dir:?}: {err}");
    }
}
