//! `facemirror track`: the whole pipeline on a folder of frames, without a window —
//! an OpenFace-style CSV (or JSON lines) of per-frame parameters and landmarks, and
//! rendered head screenshots.

use std::io::Write;
use std::path::PathBuf;

use serde_json::json;

use facemirror::asm::N_POINTS;
use facemirror::candide::{CandideModel, Params};
use facemirror::capture::{open_input, CaptureError};
use facemirror::data::DataDirs;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;
use facemirror::track::{FaceLandmarker, TrackResult, Tracker, TrackerSettings};
use facemirror::video_out::{FrameComposer, VideoWriter};

#[derive(Debug, Clone, clap::Args)]
pub struct TrackArgs {
    /// A video file (decoded by ffmpeg) or a folder of frames (JPEG/PNG, sorted by name).
    #[arg(long, value_name = "VIDEO|DIR")]
    pub input: PathBuf,
    /// Output file (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// One JSON object per frame (with stage timings and the state) instead of CSV.
    #[arg(long)]
    pub json: bool,
    /// Write rendered head PNGs into this folder…
    #[arg(long, value_name = "DIR")]
    pub screenshots: Option<PathBuf>,
    /// …every N frames.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
    /// Estimate the SUs from the first N tracked frames (a neutral face), then hold them
    /// (0: every frame fits its own SUs).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub calibrate: usize,
    /// Frame rate of a folder's frames (for timestamps and smoothing; a video has its own).
    #[arg(long, default_value_t = 30.0, value_parser = crate::cli::parse_fps)]
    pub fps: f64,
    /// No One-Euro smoothing of the landmarks (the parameters are fitted to them).
    #[arg(long)]
    pub no_smoothing: bool,
    /// Render the head for every frame into a video (H.264 by ffmpeg, the input's rate).
    #[arg(long, value_name = "FILE.mp4")]
    pub render_video: Option<PathBuf>,
    /// In --render-video, the input frame with its landmarks and mesh beside the head.
    #[arg(long, requires = "render_video")]
    pub side_by_side: bool,
    /// Write the performance as an animated glTF (.glb or .gltf): the head with the AUs as
    /// morph targets, their weights and the head's rotation keyed at every frame.
    #[arg(long, value_name = "FILE.glb")]
    pub gltf: Option<PathBuf>,
    #[command(flatten)]
    pub smooth: crate::cli::SmoothArgs,
    /// Landmark model: a network file (in front of the default ASM) or an ASM file alone
    /// (default: assets/cnn68.bin in front of assets/asm68.bin).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Sending to other programs (`--vmc`, `--osc`): frames are then sent at the
    /// video's own pace.
    #[command(flatten)]
    pub send: crate::cli::SendArgs,
}

/// Why `track` failed.
#[derive(Debug, thiserror::Error)]
pub enum TrackCmdError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Landmarker(#[from] facemirror::track::LandmarkerError),
    #[error(transparent)]
    Scene(#[from] facemirror::scene::SceneError),
    #[error(transparent)]
    Render(#[from] facemirror::render::RenderError),
    #[error(transparent)]
    Output(#[from] facemirror::fileio::WriteError),
    #[error(transparent)]
    CreateFolder(#[from] facemirror::fileio::CreateFolderError),
    #[error(transparent)]
    SomeFailed(#[from] facemirror::fileio::SomeFailed),
    #[error("{path}: the video ended after {got} of the {expected} frames its header announces ({lacking} missing; the rows for the frames read are written)")]
    ShortVideo {
        path: PathBuf,
        got: usize,
        expected: usize,
        lacking: usize,
    },
    #[error(transparent)]
    Send(#[from] facemirror::send::SendError),
    #[error(transparent)]
    Gltf(#[from] facemirror::candide::GltfError),
    #[error(transparent)]
    Video(#[from] facemirror::video_out::VideoError),
    #[error("{path}: no face was found in any frame; {what} not written")]
    NoFace { path: PathBuf, what: String },
    #[error("{}: nothing could be sent (said above); the rows are written", .0.destination())]
    NotSent(facemirror::send::SendProblem),
    #[error("stopped by a signal after {frames} frames; the rows of those frames are written")]
    Interrupted { frames: usize },
}

fn column_name(prefix: &str, name: &str) -> String {
    format!("{prefix}_{}", name.replace(' ', "_"))
}

/// The CSV header: frame, timestamp, success, confidence, pose, AUs, SUs, x_i, y_i.
pub fn csv_header(model: &CandideModel) -> String {
    let mut cols: Vec<String> = ["frame", "timestamp", "success", "confidence"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for p in ["rx", "ry", "rz", "scale", "tx", "ty"] {
        cols.push(format!("pose_{p}"));
    }
    cols.extend(model.aus.iter().map(|u| column_name("au", &u.name)));
    cols.extend(model.sus.iter().map(|u| column_name("su", &u.name)));
    cols.extend((0..N_POINTS).map(|i| format!("x_{i}")));
    cols.extend((0..N_POINTS).map(|i| format!("y_{i}")));
    cols.join(",")
}

fn pose_values(p: &Params) -> [f32; 6] {
    [
        p.pose.rotation.x,
        p.pose.rotation.y,
        p.pose.rotation.z,
        p.pose.scale,
        p.pose.translation.x,
        p.pose.translation.y,
    ]
}

/// One CSV row.
pub fn csv_row(r: &TrackResult) -> String {
    let mut v: Vec<String> = vec![
        r.frame.to_string(),
        format!("{:.4}", r.timestamp),
        (r.success as u8).to_string(),
        format!("{:.3}", r.confidence),
    ];
    v.extend(pose_values(&r.params).iter().map(|x| format!("{x:.5}")));
    v.extend(
        r.params
            .au
            .iter()
            .chain(&r.params.su)
            .map(|x| format!("{x:.4}")),
    );
    for c in 0..2 {
        for i in 0..N_POINTS {
            v.push(
                r.points
                    .get(i)
                    .map_or(String::new(), |p| format!("{:.2}", p[c])),
            );
        }
    }
    v.join(",")
}

/// One JSON line.
pub fn json_row(model: &CandideModel, r: &TrackResult) -> serde_json::Value {
    let mut v = r.params.to_json(model);
    let o = v.as_object_mut().expect("an object");
    o.insert("frame".into(), json!(r.frame));
    o.insert("timestamp".into(), json!(r.timestamp));
    o.insert("success".into(), json!(r.success));
    o.insert("confidence".into(), json!(r.confidence));
    o.insert("state".into(), json!(r.state.name()));
    o.insert("points".into(), json!(r.points));
    o.insert(
        "ms".into(),
        json!({"detect": r.ms.detect, "landmarks": r.ms.landmarks, "fit": r.ms.fit, "total": r.ms.total}),
    );
    v
}

/// `facemirror track`.
pub fn run(args: &TrackArgs, data: &DataDirs) -> Result<(), TrackCmdError> {
    let mut source = open_input(&args.input, args.fps)?;
    // Only a video announces its length; a folder holds what it holds.
    let announced = if args.input.is_dir() {
        None
    } else {
        source.len_hint()
    };
    let mut scene = HeadScene::load(data, None, None)?;
    if args.screenshots.is_some() || args.render_video.is_some() || args.gltf.is_some() {
        scene = scene.smoothed(args.smooth.levels());
    }
    let model = &scene.model;
    let landmarker = FaceLandmarker::new(args.model.as_deref())?;
    let fitter = CandideFitter::new(model, FitSettings::tracking(model));
    let settings = TrackerSettings {
        smooth: !args.no_smoothing,
        calibrate_frames: args.calibrate,
        ..TrackerSettings::default()
    };
    let mut tracker = Tracker::new(&landmarker, &fitter, model.neutral_params(), settings);
    let out_path = args.out.clone().unwrap_or_else(|| PathBuf::from("-"));
    let out_err = |source: std::io::Error| {
        TrackCmdError::from(facemirror::fileio::WriteError {
            path: out_path.clone(),
            source,
        })
    };
    let mut out = match &args.out {
        Some(p) => RowSink::File(facemirror::fileio::AtomicFile::create(p).map_err(out_err)?),
        None => RowSink::Stdout(std::io::BufWriter::new(std::io::stdout())),
    };
    // SIGINT and SIGTERM end the loop between frames, so the file gets whole rows.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone()).map_err(out_err)?;
    }
    // Built once: the head is drawn many times.
    let shooter = match &args.screenshots {
        Some(d) => {
            facemirror::fileio::create_folder(d)?;
            let gpu = Gpu::headless()?;
            let options = SnapshotOptions {
                width: 480,
                height: 480,
                ..Default::default()
            };
            let snapshotter = Snapshotter::new(&gpu, &scene, options)?;
            Some((gpu, snapshotter))
        }
        None => None,
    };
    let video_fps = source.fps().unwrap_or(args.fps);
    let mut video: Option<(FrameComposer, VideoWriter)> = None;
    let mut tracked_frames = 0usize;
    if !args.json {
        out.row(&csv_header(model), &out_err)?;
    }
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(source.len_hint().unwrap_or(0) as u64)
    };
    let senders = args.send.options().start(model)?;
    let mut performance = args.gltf.as_ref().map(|_| PerformanceRecorder::new(model));
    let mut pacer = facemirror::send::FramePacer::default();
    let (mut failed, mut total) = (0, 0);
    while let Some(frame) = source.next_frame() {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        total += 1;
        bar.inc(1);
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                bar.suspend(|| eprintln!("facemirror: {}", facemirror::fileio::error_line(&e)));
                failed += 1;
                continue;
            }
        };
        let result = tracker.process(&to_gray(&frame.image), frame.index, frame.timestamp);
        let line = if args.json {
            json_row(model, &result).to_string()
        } else {
            csv_row(&result)
        };
        out.row(&line, &out_err)?;
        if let Some(p) = &mut performance {
            p.add(&result);
        }
        if !senders.is_empty() {
            // A receiver is to see the video's rate: wait until the frame is due, a
            // little at a time so that a signal still ends the run at once.
            loop {
                let wait = pacer.wait_for(frame.timestamp);
                if wait.is_zero() || stop.load(std::sync::atomic::Ordering::Relaxed) {
                    break;
                }
                std::thread::sleep(wait.min(std::time::Duration::from_millis(50)));
            }
            let size = frame.image.dimensions();
            senders.offer(&facemirror::send::FaceFrame::new(
                &result,
                tracker.calibrated,
                size,
            ));
            for p in senders.new_problems() {
                bar.suspend(|| eprintln!("facemirror: {p}"));
            }
        }
        tracked_frames += result.success as usize;
        if let Some(out) = &args.render_video {
            if video.is_none() {
                let composer =
                    FrameComposer::new(&scene, frame.image.dimensions(), args.side_by_side)?;
                let writer = VideoWriter::start(out, composer.size(), video_fps)?;
                video = Some((composer, writer));
            }
            if let Some((composer, writer)) = &mut video {
                writer.push(&composer.compose(&frame.image, &result)?)?;
            }
        }
        if let (Some((gpu, snapshotter)), Some(dir)) = (&shooter, &args.screenshots) {
            if frame.index.is_multiple_of(args.every) {
                let img = snapshotter.frame(gpu, &result.params, &OrbitCamera::default())?;
                let path = dir.join(format!("head_{:06}.png", frame.index));
                facemirror::fileio::save_image(&img.into(), &path).map_err(|source| {
                    facemirror::fileio::WriteError {
                        path: path.clone(),
                        source,
                    }
                })?;
            }
        }
    }
    bar.finish_and_clear();
    out.finish(&out_err)?;
    let no_face = |what: &str| TrackCmdError::NoFace {
        path: args.input.clone(),
        what: what.to_string(),
    };
    if let Some((_, writer)) = video {
        if tracked_frames == 0 {
            // Dropping the writer removes its partial file.
            return Err(no_face("the video is"));
        }
        writer.finish()?;
    }
    if let (Some(path), Some(p)) = (&args.gltf, performance) {
        if tracked_frames == 0 {
            return Err(no_face("the glTF is"));
        }
        p.write(path, &scene, &tracker)?;
    }
    let stopped = senders
        .finish()
        .into_iter()
        .filter_map(|s| s.problem)
        .find(|p| p.stopped());
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        return Err(TrackCmdError::Interrupted { frames: total });
    }
    if failed > 0 {
        return Err(TrackCmdError::SomeFailed(facemirror::fileio::SomeFailed {
            failed,
            total,
            what: "frames",
        }));
    }
    if let Some(p) = stopped {
        return Err(TrackCmdError::NotSent(p));
    }
    if let Some(expected) = announced {
        let lacking = expected.saturating_sub(total);
        // Containers round their frame count; a frame or two short is not a cut.
        if lacking > 2 && lacking * 100 > expected {
            return Err(TrackCmdError::ShortVideo {
                path: args.input.clone(),
                got: total,
                expected,
                lacking,
            });
        }
    }
    Ok(())
}

/// Where the rows go: a file written whole (renamed into place at the end) or standard
/// output, whose failures are [`facemirror::fileio::StdoutError`]s (a closed pipe ends quietly).
enum RowSink {
    File(facemirror::fileio::AtomicFile),
    Stdout(std::io::BufWriter<std::io::Stdout>),
}

impl RowSink {
    fn row(
        &mut self,
        line: &str,
        file_err: &dyn Fn(std::io::Error) -> TrackCmdError,
    ) -> Result<(), TrackCmdError> {
        match self {
            RowSink::File(f) => writeln!(f, "{line}").map_err(file_err),
            RowSink::Stdout(s) => {
                writeln!(s, "{line}").map_err(|e| facemirror::fileio::StdoutError(e).into())
            }
        }
    }

    fn finish(
        self,
        file_err: &dyn Fn(std::io::Error) -> TrackCmdError,
    ) -> Result<(), TrackCmdError> {
        match self {
            RowSink::File(f) => f.commit().map_err(file_err),
            RowSink::Stdout(mut s) => s
                .flush()
                .map_err(|e| facemirror::fileio::StdoutError(e).into()),
        }
    }
}

/// The keyframes of `track --gltf`: every frame's AUs and rotation, a lost frame holding
/// the last tracked pose, and the SUs' mean over the tracked frames for the base.
struct PerformanceRecorder {
    keys: facemirror::candide::Performance,
    last: Params,
    su_sum: Vec<f64>,
    tracked: usize,
}

impl PerformanceRecorder {
    fn new(model: &CandideModel) -> Self {
        let last = model.neutral_params();
        PerformanceRecorder {
            keys: Default::default(),
            su_sum: vec![0.0; last.su.len()],
            last,
            tracked: 0,
        }
    }

    fn add(&mut self, r: &TrackResult) {
        if r.success {
            self.last = r.params.clone();
            self.tracked += 1;
            for (s, v) in self.su_sum.iter_mut().zip(&r.params.su) {
                *s += *v as f64;
            }
        }
        self.keys.push(r.timestamp, &self.last);
    }

    fn write(
        self,
        path: &std::path::Path,
        scene: &HeadScene,
        tracker: &Tracker,
    ) -> Result<(), facemirror::candide::GltfError> {
        let mut base = scene.model.neutral_params();
        if tracker.calibrated {
            base.su = tracker.su.clone();
        } else if self.tracked > 0 {
            let n = self.tracked as f64;
            base.su = self.su_sum.iter().map(|s| (s / n) as f32).collect();
        }
        let head = facemirror::candide::GltfHead {
            model: &scene.model,
            head: &scene.head,
            params: &base,
            texture: &scene.texture,
            skin: scene.skin,
            hair: facemirror::candide::HAIR_COLOUR,
            animation: Some(&self.keys),
        };
        facemirror::candide::write_gltf(path, &head)
    }
}
