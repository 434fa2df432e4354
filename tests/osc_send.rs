//! What `--vmc` and `--osc` send, as a receiver nobody here wrote sees it: liblo's
//! `oscdump` (Debian `liblo-tools`) listening on loopback ports while `track` runs over a
//! real webcam clip.

mod common;

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One message as oscdump prints it: `SSSSSSSS.FFFFFFFF /address types args…`.
#[derive(Debug, Clone)]
struct Dumped {
    /// The time oscdump stamps it with (a bundle's messages share one).
    time: f64,
    addr: String,
    types: String,
    args: Vec<String>,
}

impl Dumped {
    fn parse(line: &str) -> Option<Dumped> {
        let mut parts = line.split_whitespace();
        let (sec, frac) = parts.next()?.split_once('.')?;
        let time = u32::from_str_radix(sec, 16).ok()? as f64
            + u32::from_str_radix(frac, 16).ok()? as f64 / 4294967296.0;
        let addr = parts.next()?.to_string();
        let types = parts.next().unwrap_or("").to_string();
        let args = parts.map(|a| a.trim_matches('"').to_string()).collect();
        Some(Dumped {
            time,
            addr,
            types,
            args,
        })
    }

    fn float(&self, i: usize) -> f64 {
        self.args[i].parse().unwrap()
    }
}

/// A running `oscdump -L PORT` and the lines it has printed.
struct OscDump {
    port: u16,
    child: Child,
    lines: Arc<Mutex<Vec<String>>>,
    reader: Option<JoinHandle<()>>,
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

impl OscDump {
    fn start() -> OscDump {
        let port = free_udp_port();
        let mut child = Command::new("oscdump")
            .args(["-L", &port.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("oscdump runs (Debian package liblo-tools; .ci/run installs it)");
        let lines = Arc::new(Mutex::new(Vec::new()));
        let out = child.stdout.take().unwrap();
        let l = lines.clone();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                l.lock().unwrap().push(line);
            }
        });
        let dump = OscDump {
            port,
            child,
            lines,
            reader: Some(reader),
        };
        // Ready once it prints a probe sent to it.
        let probe = rosc::encoder::encode(&rosc::OscPacket::Message(rosc::OscMessage {
            addr: "/probe".into(),
            args: vec![],
        }))
        .unwrap();
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let start = Instant::now();
        while dump.lines.lock().unwrap().is_empty() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "oscdump never answered"
            );
            let _ = socket.send_to(&probe, ("127.0.0.1", port));
            std::thread::sleep(Duration::from_millis(100));
        }
        dump
    }

    /// Stops oscdump: the messages it printed after the probes, and its stderr.
    fn finish(mut self) -> (Vec<Dumped>, String) {
        std::thread::sleep(Duration::from_millis(300));
        let _ = self.child.kill();
        let mut stderr = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = std::io::Read::read_to_string(&mut e, &mut stderr);
        }
        let _ = self.child.wait();
        if let Some(r) = self.reader.take() {
            r.join().unwrap();
        }
        let lines = self.lines.lock().unwrap();
        let dumped = lines
            .iter()
            .map(|l| Dumped::parse(l).unwrap_or_else(|| panic!("oscdump line: {l}")))
            .filter(|d| d.addr != "/probe")
            .collect();
        (dumped, stderr)
    }
}

/// Messages grouped by oscdump's time stamp: one group per bundle.
fn bundles(messages: Vec<Dumped>) -> Vec<Vec<Dumped>> {
    let mut out: Vec<Vec<Dumped>> = Vec::new();
    for m in messages {
        match out.last_mut() {
            Some(b) if b[0].time == m.time => b.push(m),
            _ => out.push(vec![m]),
        }
    }
    out
}

/// The rows of a `track` CSV as column → values.
fn read_csv(path: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let mut cols: HashMap<String, Vec<f64>> = header.iter().map(|h| (h.clone(), vec![])).collect();
    for line in lines {
        for (h, v) in header.iter().zip(line.split(',')) {
            cols.get_mut(h).unwrap().push(v.parse().unwrap_or(f64::NAN));
        }
    }
    cols
}

fn track(args: &[&str], input: &Path, out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_facemirror"))
        .args(["track", "--quiet", "--input"])
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

/// The VMC bundle's messages: address and type tags, in order.
fn vmc_layout(blendshapes: usize) -> Vec<(&'static str, &'static str)> {
    let mut v = vec![
        ("/VMC/Ext/OK", "iiii"),
        ("/VMC/Ext/T", "f"),
        ("/VMC/Ext/Root/Pos", "sfffffff"),
        ("/VMC/Ext/Bone/Pos", "sfffffff"),
        ("/VMC/Ext/Bone/Pos", "sfffffff"),
        ("/VMC/Ext/Bone/Pos", "sfffffff"),
        ("/VMC/Ext/Bone/Pos", "sfffffff"),
    ];
    v.extend(std::iter::repeat_n(
        ("/VMC/Ext/Blend/Val", "sf"),
        blendshapes,
    ));
    v.push(("/VMC/Ext/Blend/Apply", ""));
    v
}

/// A bundle's messages as (address, type tags), in order.
fn addresses_and_types(b: &[Dumped]) -> Vec<(&str, &str)> {
    b.iter()
        .map(|m| (m.addr.as_str(), m.types.as_str()))
        .collect()
}

fn quat(m: &Dumped) -> glam::Quat {
    glam::Quat::from_xyzw(
        m.float(4) as f32,
        m.float(5) as f32,
        m.float(6) as f32,
        m.float(7) as f32,
    )
}

#[test]
fn vmc_and_faceosc_from_a_tracked_clip_reach_a_real_receiver() {
    let clip = common::data().find("video/talking_cap12.mp4", "").unwrap();
    let (vmc, faceosc) = (OscDump::start(), OscDump::start());
    let csv = common::output_dir().join("osc_send_track.csv");
    let vmc_target = format!("127.0.0.1:{}", vmc.port);
    let osc_target = format!("127.0.0.1:{}", faceosc.port);
    let out = track(&["--vmc", &vmc_target, "--osc", &osc_target], &clip, &csv);
    assert!(
        out.status.success(),
        "track --vmc --osc: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (vmc_msgs, vmc_err) = vmc.finish();
    let (osc_msgs, osc_err) = faceosc.finish();
    assert!(vmc_err.trim().is_empty(), "oscdump (VMC) says: {vmc_err}");
    assert!(
        osc_err.trim().is_empty(),
        "oscdump (FaceOSC) says: {osc_err}"
    );
    let rows = read_csv(&csv);
    let n = rows["frame"].len();

    // Every frame's bundle, each exactly VMC's messages with VMC's types.
    let vmc_bundles = bundles(vmc_msgs);
    assert!(
        vmc_bundles.len() * 100 >= n * 99 && vmc_bundles.len() <= n,
        "{} bundles for {n} frames",
        vmc_bundles.len()
    );
    let layout = vmc_layout(68);
    for b in &vmc_bundles {
        let got = addresses_and_types(b);
        assert_eq!(got, layout, "a VMC bundle as oscdump read it");
        assert_eq!(b[2].args[0], "root");
        assert_eq!(
            (b[3].args[0].as_str(), b[4].args[0].as_str()),
            ("Neck", "Head")
        );
        assert_eq!(
            (b[5].args[0].as_str(), b[6].args[0].as_str()),
            ("LeftEye", "RightEye")
        );
    }

    // Match bundles to rows by their time, then compare with what was tracked.
    let row_of = |t: f64| {
        rows["timestamp"]
            .iter()
            .position(|r| (r - t).abs() < 2e-3)
            .unwrap_or_else(|| panic!("no row at t = {t}"))
    };
    let blend = |b: &[Dumped], name: &str| {
        b.iter()
            .find(|m| m.addr == "/VMC/Ext/Blend/Val" && m.args[0] == name)
            .map(|m| m.float(1))
            .unwrap()
    };
    let (mut jaw, mut jaw_open, mut a, mut yaw, mut avatar_yaw) =
        (vec![], vec![], vec![], vec![], vec![]);
    let (mut eye_yaw, mut avatar_eye_yaw, mut look_gap) = (vec![], vec![], 0f64);
    for b in &vmc_bundles {
        let i = row_of(b[1].float(0));
        if rows["success"][i] != 1.0 {
            continue;
        }
        jaw.push(rows["au_Jaw_drop"][i]);
        jaw_open.push(blend(b, "jawOpen"));
        a.push(blend(b, "A"));
        let (neck, head) = (quat(&b[3]), quat(&b[4]));
        assert!((head.length() - 1.0).abs() < 1e-3, "head quaternion {head}");
        assert!((neck.length() - 1.0).abs() < 1e-3, "neck quaternion {neck}");
        let forward = neck * head * glam::Vec3::Z;
        yaw.push(rows["pose_ry"][i]);
        avatar_yaw.push(forward.x.atan2(forward.z) as f64);
        // The left eye's turn in the head (the CSV's gaze unit) turns the LeftEye bone,
        // and its look out is the positive part of that turn.
        let left = rows["au_Eye_yaw_left"][i];
        let eye = quat(&b[5]) * glam::Vec3::Z;
        eye_yaw.push(left);
        avatar_eye_yaw.push(eye.x.atan2(eye.z) as f64);
        let out = (2.0 * left.max(0.0)).min(1.0);
        look_gap = look_gap.max((blend(b, "eyeLookOutLeft") - out).abs());
    }
    let r_eye = common::correlation(&eye_yaw, &avatar_eye_yaw);
    println!("r(left eye yaw, LeftEye bone yaw) = {r_eye:.3}, eyeLookOutLeft off by {look_gap:.4}");
    assert!(
        r_eye <= -0.99,
        "the avatar's eye turns as the person's: r = {r_eye:.3}"
    );
    assert!(
        look_gap < 2e-3,
        "eyeLookOutLeft is the left eye's turn out: {look_gap}"
    );
    assert!(
        jaw.len() * 10 >= n * 9,
        "{} tracked bundles of {n}",
        jaw.len()
    );
    let (r_jaw, r_a) = (
        common::correlation(&jaw, &jaw_open),
        common::correlation(&jaw, &a),
    );
    println!("r(jaw drop, jawOpen) = {r_jaw:.3}, r(jaw drop, A) = {r_a:.3}");
    assert!(
        r_jaw >= 0.95 && r_a >= 0.95,
        "jawOpen {r_jaw:.3}, A {r_a:.3}"
    );
    // Turning to one's own left (yaw > 0: toward the image's right) turns the avatar to
    // its left: toward Unity's −x.
    let r_yaw = common::correlation(&yaw, &avatar_yaw);
    println!("r(yaw, avatar yaw) = {r_yaw:.3}");
    assert!(
        r_yaw <= -0.95,
        "the avatar turns against CANDIDE's yaw: r = {r_yaw:.3}"
    );

    // Sent at the frames' own times: no bundle arrives well before its frame's time
    // (counted from the earliest of the first ten), and the whole run keeps about the
    // clip's own rate. A host that slows down makes bundles late, never early (a run
    // beside other busy tests received 18.9 bundles/s of a 25 fps clip), and oscdump's
    // stamps are its receipt times, late by however long it waited for the processor; so
    // earliness is allowed a quarter of a second (frames sent as fast as they are tracked
    // arrive tens of seconds early by the end) and the rate is bounded loosely below.
    let ts = &rows["timestamp"];
    let clip_fps = (n - 1) as f64 / (ts[n - 1] - ts[0]);
    let times: Vec<f64> = vmc_bundles.iter().map(|b| b[0].time).collect();
    let offsets: Vec<f64> = (vmc_bundles.iter().zip(&times))
        .map(|(b, t)| t - b[1].float(0))
        .collect();
    let start = offsets[..10].iter().cloned().fold(f64::INFINITY, f64::min);
    let earliest = offsets
        .iter()
        .map(|o| o - start)
        .fold(f64::INFINITY, f64::min);
    let sent_fps = (times.len() - 1) as f64 / (times[times.len() - 1] - times[0]);
    println!(
        "clip {clip_fps:.2} fps, received {sent_fps:.2} bundles/s, the earliest {:.1} ms \
         before its frame's time",
        -1000.0 * earliest
    );
    assert!(
        earliest > -0.25,
        "a bundle left {:.1} ms before its frame's time",
        -1000.0 * earliest
    );
    assert!(
        sent_fps <= 1.05 * clip_fps && sent_fps >= 0.6 * clip_fps,
        "received {sent_fps:.2}/s for a {clip_fps:.2} fps clip"
    );

    // FaceOSC: /found first; a found frame carries the pose, 8 gestures and 136 raw floats.
    let osc_bundles = bundles(osc_msgs);
    assert!(
        osc_bundles.len() * 100 >= n * 99,
        "{} FaceOSC bundles",
        osc_bundles.len()
    );
    let mut found = 0;
    for b in &osc_bundles {
        assert_eq!((b[0].addr.as_str(), b[0].types.as_str()), ("/found", "i"));
        if b[0].args[0] == "0" {
            assert_eq!(b.len(), 1);
            continue;
        }
        found += 1;
        let got = addresses_and_types(b);
        let raw = "f".repeat(136);
        let expected = vec![
            ("/found", "i"),
            ("/pose/position", "ff"),
            ("/pose/scale", "f"),
            ("/pose/orientation", "fff"),
            ("/gesture/mouth/width", "f"),
            ("/gesture/mouth/height", "f"),
            ("/gesture/eyebrow/left", "f"),
            ("/gesture/eyebrow/right", "f"),
            ("/gesture/eye/left", "f"),
            ("/gesture/eye/right", "f"),
            ("/gesture/jaw", "f"),
            ("/gesture/nostrils", "f"),
            ("/raw", raw.as_str()),
        ];
        assert_eq!(got, expected);
        assert_eq!(b[12].args.len(), 136);
        // FaceOSC's units: a face of ±20 object units, a mouth about 10–18 wide.
        let width = b[4].float(0);
        assert!((8.0..20.0).contains(&width), "mouth width {width}");
    }
    assert!(found * 10 >= n * 9, "{found} found of {n}");
}

/// A short folder of the talking clip's frames.
fn frames() -> PathBuf {
    common::talking_frames("osc_send_frames")
}

#[test]
fn bad_targets_are_one_clear_line_and_tracking_goes_on() {
    let dir = frames();
    let nobody = format!("127.0.0.1:{}", free_udp_port());
    for (target, says, fails) in [
        ("nohost:1", "cannot resolve the host", true),
        (nobody.as_str(), "nothing listens there", false),
    ] {
        let csv = common::output_dir().join("osc_send_bad.csv");
        let _ = std::fs::remove_file(&csv);
        let out = track(&["--vmc", target], &dir, &csv);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(!out.status.success(), fails, "--vmc {target}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        let line = stderr
            .lines()
            .find(|l| l.contains(says))
            .unwrap_or_else(|| panic!("--vmc {target}: no line saying `{says}`: {stderr}"));
        assert!(line.contains(target), "the line names the target: {line}");
        // All 30 rows are written whatever became of the sending.
        let rows = std::fs::read_to_string(&csv).unwrap();
        assert_eq!(rows.lines().count(), 31, "--vmc {target}");
    }
    // A target that is no [HOST:]PORT is a usage error before anything runs.
    for (target, says) in [
        ("127.0.0.1:port", "not a port number"),
        ("127.0.0.1:0", "port 0 is no destination"),
        ("[::1]", "a port is needed after the address"),
        ("::1", "in brackets, then the port"),
    ] {
        let out = track(&["--vmc", target], &dir, Path::new("/nonexistent/x.csv"));
        assert_eq!(out.status.code(), Some(2), "--vmc {target}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "--vmc {target}: {err}");
    }
}

#[test]
fn when_the_face_is_lost_vmc_says_so_and_the_blendshapes_ease_to_neutral() {
    let dir = common::output_dir().join("osc_send_lost");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let faces = frames();
    let mut size = (0, 0);
    for i in 1..=12 {
        let name = format!("f{i:02}.png");
        let img = image::open(faces.join(&name)).unwrap().to_rgb8();
        size = img.dimensions();
        img.save(dir.join(format!("a{i:02}.png"))).unwrap();
    }
    // Then the person leaves: an empty grey room.
    let empty = image::RgbImage::from_pixel(size.0, size.1, image::Rgb([90, 90, 90]));
    for i in 0..25 {
        empty.save(dir.join(format!("b{i:02}.png"))).unwrap();
    }
    let dump = OscDump::start();
    let csv = common::output_dir().join("osc_send_lost.csv");
    let target = format!("127.0.0.1:{}", dump.port);
    let out = track(&["--vmc", &target, "--blendshapes", "arkit"], &dir, &csv);
    common::assert_success(&out);
    let (msgs, _) = dump.finish();
    let all = bundles(msgs);
    assert_eq!(all.len(), 37, "one bundle per frame");
    let layout = vmc_layout(52);
    let total = |b: &[Dumped]| -> f64 {
        b.iter()
            .filter(|m| m.addr == "/VMC/Ext/Blend/Val")
            .map(|m| m.float(1))
            .sum()
    };
    let tracking = |b: &[Dumped]| b[0].args[3].as_str() == "1";
    for b in &all {
        let got = addresses_and_types(b);
        assert_eq!(got, layout);
    }
    assert!(
        all[..12].iter().all(|b| tracking(b)),
        "the face is tracked at first"
    );
    let moving = total(&all[11]);
    assert!(
        moving > 0.3,
        "a tracked face moves some blendshapes: {moving}"
    );
    // The empty frames: the state says lost (after the tracker's own check), and the
    // values fall toward neutral, frame after frame.
    let lost: Vec<&Vec<Dumped>> = all[12..].iter().filter(|b| !tracking(b)).collect();
    assert!(
        lost.len() >= 20,
        "{} of 25 empty frames say lost",
        lost.len()
    );
    let totals: Vec<f64> = lost.iter().map(|b| total(b)).collect();
    assert!(totals.windows(2).all(|w| w[1] <= w[0] + 1e-6), "{totals:?}");
    assert!(
        *totals.last().unwrap() < 0.1 * moving,
        "eased to neutral: {totals:?} from {moving}"
    );
    // The head is held where it was (as the head on screen is), not snapped to the front.
    let head = |b: &[Dumped]| quat(&b[4]);
    assert!(head(lost[lost.len() - 1]).angle_between(head(&all[11])) < 0.05);
}

#[test]
fn the_live_window_sends_vmc_from_its_tracker() {
    use common::xvfb::{run_with_limit, runtime_dir, Xvfb};
    let xvfb = Xvfb::start();
    let dump = OscDump::start();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_facemirror"));
    cmd.args(["live", "--input"])
        .arg(frames())
        .args(["--exit-after-seconds", "8", "--vmc"])
        .arg(format!("127.0.0.1:{}", dump.port))
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", runtime_dir());
    let (code, stdout, stderr) = run_with_limit(cmd, Duration::from_secs(240));
    assert_eq!(
        code,
        Some(0),
        "live --vmc\nstdout: {stdout}\nstderr: {stderr}"
    );
    let (msgs, _) = dump.finish();
    let all = bundles(msgs);
    // The tracker runs at the folder's 30 fps for most of the 8 s (the window takes a
    // moment to open): a steady stream, every bundle whole, the face tracked.
    assert!(all.len() >= 60, "{} bundles in 8 s", all.len());
    let layout = vmc_layout(68);
    for b in &all {
        let got = addresses_and_types(b);
        assert_eq!(got, layout);
    }
    let tracked = all.iter().filter(|b| b[0].args[3] == "1").count();
    assert!(
        tracked * 10 >= all.len() * 9,
        "{tracked} of {} tracked",
        all.len()
    );
}

#[test]
fn the_native_form_names_every_unit() {
    let dump = OscDump::start();
    let csv = common::output_dir().join("osc_send_native.csv");
    let target = format!("127.0.0.1:{}", dump.port);
    let out = track(
        &["--osc", &target, "--osc-format", "native"],
        &frames(),
        &csv,
    );
    common::assert_success(&out);
    let (msgs, _) = dump.finish();
    let all = bundles(msgs);
    assert_eq!(all.len(), 30);
    let model = common::model();
    let rows = read_csv(&csv);
    for (k, b) in all.iter().enumerate() {
        // A tracked frame with an iris ends in its gaze.
        let gaze = !rows["gaze_angle_x"][k].is_nan();
        assert_eq!(
            b.len(),
            3 + model.aus.len() + model.sus.len() + gaze as usize
        );
        if gaze {
            let g = &b[b.len() - 1];
            assert_eq!(
                (g.addr.as_str(), g.types.as_str()),
                ("/facemirror/gaze", "ffffffff")
            );
            for (j, col) in [
                "gaze_0_x",
                "gaze_0_z",
                "gaze_1_y",
                "gaze_angle_x",
                "gaze_angle_y",
            ]
            .iter()
            .enumerate()
            {
                let at = [0, 2, 4, 6, 7][j];
                assert!((g.float(at) - rows[*col][k]).abs() < 1e-3, "{col}");
            }
        }
        assert_eq!(
            (b[0].addr.as_str(), b[0].types.as_str()),
            ("/facemirror/found", "i")
        );
        assert_eq!(
            (b[1].addr.as_str(), b[1].types.as_str()),
            ("/facemirror/time", "f")
        );
        assert_eq!(
            (b[2].addr.as_str(), b[2].types.as_str()),
            ("/facemirror/pose", "ffffff")
        );
        assert_eq!(b[3].addr, "/facemirror/au/nose_wrinkler");
        assert_eq!(b[6].addr, "/facemirror/au/jaw_drop");
        assert_eq!(b[3 + model.aus.len()].addr, "/facemirror/su/head_height");
        // The values are the CSV's (to its four decimals).
        assert!((b[6].float(0) - rows["au_Jaw_drop"][k]).abs() < 1e-3);
        assert!((b[2].float(1) - rows["pose_ry"][k]).abs() < 1e-4);
    }
}
