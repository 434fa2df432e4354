//! The outputs' rules (`src/outputs.rs`) as a user meets them: each output of `track`
//! against each hazard (a folder, a missing folder, a read-only folder, a device, a FIFO,
//! the input, another output, a name with a colon), refused before any work; a run
//! interrupted by a signal to its whole process group finishes every output; two runs on
//! one file; an encoder that stops reading; a video's own frames and times.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::TestDir;

fn facemirror() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn talking_clip() -> PathBuf {
    common::data()
        .find("video/talking_cap12.mp4", "")
        .expect("the talking clip in ../shared/data/video")
}

/// Runs ffmpeg (Debian's, as `.ci/run` installs it) and asserts it worked.
fn ffmpeg(args: &[&str]) {
    let out = Command::new("ffmpeg")
        .args(["-v", "error", "-nostdin", "-y"])
        .args(args)
        .output()
        .expect("ffmpeg runs");
    assert!(
        out.status.success(),
        "ffmpeg {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The first `frames` frames of the talking clip, re-encoded into `out`.
fn short_clip(out: &Path, frames: u32, extra: &[&str]) {
    let clip = talking_clip();
    let n = frames.to_string();
    let mut args = vec!["-i", clip.to_str().unwrap(), "-frames:v", &n];
    args.extend_from_slice(extra);
    args.extend_from_slice(&[
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        out.to_str().unwrap(),
    ]);
    ffmpeg(&args);
}

/// Presentation times of a video's frames as ffprobe lists them.
fn probe_times(video: &Path) -> Vec<f64> {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
        .args(["frame=pts_time", "-of", "csv=p=0"])
        .arg(video)
        .output()
        .expect("ffprobe runs");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.trim().trim_end_matches(',').parse().ok())
        .collect()
}

/// Frames ffprobe decodes from a video (0 when it is not a readable video).
fn probe_frame_count(video: &Path) -> usize {
    let out = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"])
        .arg(video)
        .output()
        .expect("ffprobe runs");
    String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or(0)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Every file under `dir`, by name, recursively.
fn files_under(dir: &Path) -> Vec<String> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            names.extend(files_under(&p));
        } else {
            names.push(p.display().to_string());
        }
    }
    names
}

fn no_partials(dir: &Path) {
    let left: Vec<String> = files_under(dir)
        .into_iter()
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "temporaries left: {left:?}");
}

fn mkfifo(path: &Path) {
    let made = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(made.success());
}

#[test]
fn each_output_refuses_each_hazard_before_any_work() {
    let dir = TestDir::new("hazards");
    let input = dir.join("in.mp4");
    std::fs::copy(talking_clip(), &input).unwrap();
    let before = std::fs::read(&input).unwrap();
    std::fs::create_dir(dir.join("a-folder")).unwrap();
    let fifo = dir.join("fifo");
    mkfifo(&fifo);
    let rows = dir.join("rows.csv");
    let (inp, rows_s) = (input.to_str().unwrap(), rows.to_str().unwrap());
    let at = |name: &str| dir.join(name).display().to_string();
    // (option, a value that is a hazard for it, what the error says)
    let folder = at("a-folder");
    let missing = |f: &str| at(&format!("no/such/{f}"));
    let fifo_s = fifo.display().to_string();
    let cases: Vec<(&str, String, &str)> = vec![
        ("--render-video", folder.clone(), "it is a folder"),
        ("--gltf", folder.clone(), "it is a folder"),
        ("--render-video", missing("v.mp4"), "does not exist"),
        ("--gltf", missing("a.glb"), "does not exist"),
        ("--render-video", "/proc/v.mp4".into(), "not writable"),
        ("--gltf", "/proc/a.glb".into(), "not writable"),
        ("--screenshots", "/proc/shots".into(), "not writable"),
        ("--render-video", "/dev/null".into(), "device or FIFO"),
        ("--render-video", fifo_s.clone(), "device or FIFO"),
        ("--gltf", fifo_s.clone(), "no program is reading"),
        ("--render-video", inp.to_string(), "it is the input"),
        (
            "--gltf",
            format!("{}/./in.mp4", dir.path().display()),
            "use .glb or .gltf",
        ),
        ("--render-video", rows_s.to_string(), "use .mp4"),
        ("--screenshots", inp.to_string(), "not a folder"),
        ("--screenshots", fifo_s.clone(), "not a folder"),
    ];
    for (option, value, says) in cases {
        let out = facemirror()
            .args([
                "track", "--input", inp, "--quiet", "--out", rows_s, option, &value,
            ])
            .output()
            .unwrap();
        let err = stderr(&out);
        assert!(!out.status.success(), "{option} {value}: exit 0");
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(lines.len(), 1, "{option} {value}: {err}");
        assert!(
            lines[0].contains(option) && lines[0].contains(&value) && lines[0].contains(says),
            "{option} {value}: `{}` should name the option, the path and say `{says}`",
            lines[0]
        );
        // Refused before the work: the good output of the same run was never begun.
        assert!(!rows.exists(), "{option} {value}: the rows were written");
        no_partials(dir.path());
    }
    // The same file twice, and an output that is the input, by other names.
    let (glb, video, video_again) = (at("x.glb"), at("v.mp4"), at("a-folder/../v.mp4"));
    let twice = [
        vec!["--out", &glb, "--gltf", &glb],
        vec!["--render-video", &video, "--out", &video_again],
        vec!["--out", inp],
    ];
    for args in twice {
        let out = facemirror()
            .args(["track", "--input", inp, "--quiet"])
            .args(&args)
            .output()
            .unwrap();
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?}: exit 0");
        assert!(
            err.contains("also the output of") || err.contains("it is the input"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(
        std::fs::read(&input).unwrap(),
        before,
        "the input is unchanged"
    );
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    no_partials(dir.path());
}

#[test]
fn devices_and_read_fifos_are_written_through() {
    let dir = TestDir::new("through");
    let clip = dir.join("short.mp4");
    short_clip(&clip, 6, &[]);
    let out = facemirror()
        .args(["track", "--input", clip.to_str().unwrap(), "--quiet"])
        .args(["--out", "/dev/null", "--gltf", "/dev/null"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata("/dev/null")
        .unwrap()
        .file_type()
        .is_char_device());
    // A FIFO with a reader gets every row, written in place.
    let fifo = dir.join("rows.fifo");
    mkfifo(&fifo);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
    };
    // The reader opens the FIFO first, as a program reading it would.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let out = facemirror()
        .args(["track", "--input", clip.to_str().unwrap(), "--quiet"])
        .args(["--out", fifo.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = reader.join().unwrap();
    assert_eq!(text.lines().count(), 1 + 6, "header and six rows");
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
    no_partials(dir.path());
}

#[test]
fn names_with_a_colon_are_files_not_protocols() {
    let dir = TestDir::new("colon");
    short_clip(&dir.join("take-10:30.mp4"), 8, &[]);
    let out = facemirror()
        .current_dir(dir.path())
        .args(["track", "--input", "take-10:30.mp4", "--quiet"])
        .args([
            "--out",
            "rows-10:30.csv",
            "--render-video",
            "head-10:30.mp4",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let rows = std::fs::read_to_string(dir.join("rows-10:30.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 8);
    assert_eq!(probe_frame_count(&dir.join("head-10:30.mp4")), 8);
    no_partials(dir.path());
}

/// (frame, timestamp) of each row of a `track` CSV.
fn row_times(csv: &str) -> Vec<(u64, f64)> {
    csv.lines()
        .skip(1)
        .map(|l| {
            let mut f = l.split(',');
            (
                f.next().unwrap().parse().unwrap(),
                f.next().unwrap().parse().unwrap(),
            )
        })
        .collect()
}

#[test]
fn rows_and_the_rendered_video_are_the_stored_frames_at_their_own_times() {
    let dir = TestDir::new("times");
    let clip = talking_clip();
    let clip = clip.to_str().unwrap();
    // A first frame at 0.85 s beside an audio track from 0 (ffmpeg at a constant rate
    // would pad 0–0.85 s with copies), and a clip whose frames come irregularly.
    let late = dir.join("late.mp4");
    ffmpeg(&[
        "-i",
        clip,
        "-f",
        "lavfi",
        "-i",
        "sine=d=2",
        "-frames:v",
        "30",
        "-vf",
        "setpts=PTS+0.85/TB",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        "-c:a",
        "aac",
        "-shortest",
        late.to_str().unwrap(),
    ]);
    let vfr = dir.join("vfr.mp4");
    ffmpeg(&[
        "-i",
        clip,
        "-frames:v",
        "30",
        "-vf",
        "setpts='(N/25+if(mod(N,4),0,0.013)+if(gt(N,15),0.4,0))/TB'",
        "-fps_mode",
        "vfr",
        "-c:v",
        "libx264",
        "-pix_fmt",
        "yuv420p",
        vfr.to_str().unwrap(),
    ]);
    for video in [&late, &vfr] {
        let truth = probe_times(video);
        assert_eq!(truth.len(), 30, "{}: the clip as made", video.display());
        let rendered = dir.join("rendered.mp4");
        let out = facemirror()
            .args(["track", "--input", video.to_str().unwrap(), "--quiet"])
            .arg("--render-video")
            .arg(&rendered)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
        // The rendered video shows each frame when the input does.
        let shown = probe_times(&rendered);
        assert_eq!(
            shown.len(),
            truth.len(),
            "{}: rendered frames",
            video.display()
        );
        for (i, (s, t)) in shown.iter().zip(&truth).enumerate() {
            assert!(
                (s - t).abs() < 1e-3,
                "{}: rendered frame {i} at {s}, input at {t}",
                video.display()
            );
        }
        let rows = row_times(&String::from_utf8_lossy(&out.stdout));
        assert_eq!(
            rows.len(),
            truth.len(),
            "{}: a row per stored frame",
            video.display()
        );
        for (i, ((frame, t), want)) in rows.iter().zip(&truth).enumerate() {
            assert_eq!(*frame, i as u64);
            assert!(
                (t - want).abs() < 1e-3,
                "{}: frame {i} at {t}, stored at {want}",
                video.display()
            );
        }
    }
    assert!(probe_times(&late)[0] > 0.8, "the late clip starts late");
}

/// Waits until a temporary of `name` in `dir` holds at least `bytes`.
fn wait_for_partial(dir: &Path, name: &str, bytes: u64) -> bool {
    for _ in 0..600 {
        let grown = std::fs::read_dir(dir).unwrap().flatten().any(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.starts_with(&format!(".{name}.")) && e.metadata().is_ok_and(|m| m.len() >= bytes)
        });
        if grown {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    false
}

#[test]
fn a_signal_to_the_whole_process_group_finishes_every_output() {
    for (signal, name) in [(libc::SIGINT, "int"), (libc::SIGHUP, "hup")] {
        let dir = TestDir::new(&format!("signal-{name}"));
        use std::os::unix::process::CommandExt;
        // Its own group, as a terminal's foreground job: the signal goes to every
        // process in it, ffmpeg too, as Ctrl-C (or closing the terminal) does.
        let child = facemirror()
            .args([
                "track",
                "--input",
                talking_clip().to_str().unwrap(),
                "--quiet",
            ])
            .arg("--out")
            .arg(dir.join("rows.csv"))
            .arg("--render-video")
            .arg(dir.join("head.mp4"))
            .arg("--gltf")
            .arg(dir.join("anim.glb"))
            .arg("--screenshots")
            .arg(dir.join("shots"))
            .process_group(0)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        assert!(
            wait_for_partial(dir.path(), "rows.csv", 30_000),
            "the run got going"
        );
        // SAFETY: kill(2) on the group of the child this test started.
        assert_eq!(unsafe { libc::kill(-(child.id() as i32), signal) }, 0);
        let out = child.wait_with_output().unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(err.contains("stopped by a signal"), "{name}: {err}");
        let csv = std::fs::read_to_string(dir.join("rows.csv")).unwrap();
        let fields = csv.lines().next().unwrap().split(',').count();
        assert!(
            csv.lines().all(|l| l.split(',').count() == fields),
            "whole rows"
        );
        let rows = csv.lines().count() - 1;
        assert!(rows > 10 && rows < 1337, "{name}: {rows} rows");
        assert_eq!(
            probe_frame_count(&dir.join("head.mp4")),
            rows,
            "{name}: the video has every row's frame"
        );
        let (doc, _, _) = gltf::import(dir.join("anim.glb")).expect("the glTF reads");
        let keys = doc
            .animations()
            .next()
            .unwrap()
            .samplers()
            .next()
            .unwrap()
            .input()
            .count();
        assert_eq!(keys, rows, "{name}: a key per row");
        assert!(std::fs::read_dir(dir.join("shots")).unwrap().count() >= 1);
        no_partials(dir.path());
    }
}

#[test]
fn two_runs_rendering_one_video_leave_one_whole_video() {
    let dir = TestDir::new("concurrent");
    let clip = dir.join("short.mp4");
    short_clip(&clip, 20, &[]);
    let video = dir.join("same.mp4");
    let runs: Vec<_> = (0..2)
        .map(|i| {
            facemirror()
                .args(["track", "--input", clip.to_str().unwrap(), "--quiet"])
                .arg("--out")
                .arg(dir.join(&format!("rows{i}.csv")))
                .arg("--render-video")
                .arg(&video)
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for r in runs {
        let out = r.wait_with_output().unwrap();
        assert!(out.status.success(), "{}", stderr(&out));
    }
    assert_eq!(probe_frame_count(&video), 20);
    no_partials(dir.path());
}

#[test]
fn an_encoder_that_stops_reading_ends_the_run_with_an_error() {
    let dir = TestDir::new("stuck-encoder");
    let frames = dir.join("frames");
    std::fs::create_dir(&frames).unwrap();
    let clip = talking_clip();
    ffmpeg(&[
        "-i",
        clip.to_str().unwrap(),
        "-frames:v",
        "3",
        frames.join("%03d.png").to_str().unwrap(),
    ]);
    // An "ffmpeg" that takes nothing and never ends.
    let bin = dir.join("bin");
    std::fs::create_dir(&bin).unwrap();
    let fake = bin.join("ffmpeg");
    std::fs::write(&fake, "#!/bin/sh\nexec sleep 600\n").unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let out = facemirror()
        .env("PATH", path)
        .args(["track", "--input", frames.to_str().unwrap(), "--quiet"])
        .arg("--out")
        .arg(dir.join("rows.csv"))
        .arg("--render-video")
        .arg(dir.join("head.mp4"))
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("head.mp4") && err.contains("took no frame"),
        "{err}"
    );
    assert!(!dir.join("head.mp4").exists());
    no_partials(dir.path());
}

#[test]
fn a_reader_of_the_rows_that_leaves_ends_the_run_with_the_other_outputs_whole() {
    use std::io::Read;
    let dir = TestDir::new("reader-gone");
    let video = dir.join("head.mp4");
    let mut child = facemirror()
        .args([
            "track",
            "--input",
            talking_clip().to_str().unwrap(),
            "--quiet",
        ])
        .arg("--render-video")
        .arg(&video)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 64];
    child.stdout.take().unwrap().read_exact(&mut first).unwrap();
    let out = child.wait_with_output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let frames: usize = err
        .split("went away after ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("says how many frames: {err}"));
    assert!(err.contains("head.mp4"), "{err}");
    assert_eq!(
        probe_frame_count(&video),
        frames,
        "the video has the frames said"
    );
    no_partials(dir.path());
}
