//! `track`'s outputs, each a small type fed every frame and finished once: the rows (CSV
//! or JSON lines), the head screenshots, the rendered video, the animated glTF and the
//! senders, bundled in [`Outputs`]. A run that ends early (a signal, an error) finishes or drops each of them,
//! and a dropped one leaves nothing behind.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::json;

use facemirror::asm::N_POINTS;
use facemirror::candide::{CandideModel, Params};
use facemirror::capture::Frame;
use facemirror::fileio::{OutputFile, StdoutError, WriteError};
use facemirror::render::{Gpu, OrbitCamera, SnapshotOptions, Snapshotter};
use facemirror::scene::HeadScene;
use facemirror::track::{EyeGaze, Gaze, TrackResult, Tracker};
use facemirror::video_out::{FrameComposer, VideoWriter};

use super::track::{TrackArgs, TrackCmdError};

/// Every output of one run, fed each frame and finished together.
pub struct Outputs {
    rows: Rows,
    shots: Option<Screenshots>,
    video: Option<RenderVideo>,
    performance: Option<Performance>,
    senders: facemirror::send::Senders,
    pacer: facemirror::send::FramePacer,
}

/// What finishing the outputs gave: the files written, the first failure, and a sender
/// that could send nothing.
pub struct Finished {
    pub written: Vec<String>,
    pub first_error: Option<TrackCmdError>,
    pub send_stopped: Option<facemirror::send::SendProblem>,
}

impl Outputs {
    /// Opens what `args` asks for (the rows' header is written at once).
    pub fn open(args: &TrackArgs, scene: &HeadScene) -> Result<Self, TrackCmdError> {
        let model = &scene.model;
        Ok(Outputs {
            rows: Rows::open(args.out.as_deref(), args.json, model)?,
            shots: match &args.screenshots {
                Some(d) => Some(Screenshots::new(scene, d, args.every)?),
                None => None,
            },
            video: args
                .render_video
                .as_ref()
                .map(|p| RenderVideo::new(p, args.side_by_side)),
            performance: args.gltf.as_ref().map(|p| Performance::new(p, model)),
            senders: args.send.options().start(model)?,
            pacer: Default::default(),
        })
    }

    /// Hands one tracked frame to every output; senders wait until the frame is due (a
    /// little at a time, so that a signal in `stop` still ends the run at once).
    pub fn frame(
        &mut self,
        scene: &HeadScene,
        done: &FrameDone,
        stop: &std::sync::atomic::AtomicBool,
        bar: &indicatif::ProgressBar,
    ) -> Result<(), TrackCmdError> {
        self.rows.frame(&scene.model, done)?;
        if let Some(p) = &mut self.performance {
            p.frame(done);
        }
        if !self.senders.is_empty() {
            loop {
                let wait = self.pacer.wait_for(done.frame.timestamp);
                if wait.is_zero() || stop.load(std::sync::atomic::Ordering::Relaxed) {
                    break;
                }
                std::thread::sleep(wait.min(std::time::Duration::from_millis(50)));
            }
            let size = done.frame.image.dimensions();
            self.senders.offer(&facemirror::send::FaceFrame::new(
                done.result,
                done.calibrated,
                size,
            ));
            for p in self.senders.new_problems() {
                bar.suspend(|| eprintln!("facemirror: {p}"));
            }
        }
        if let Some(v) = &mut self.video {
            v.frame(scene, done)?;
        }
        if let Some(s) = &mut self.shots {
            s.frame(done)?;
        }
        Ok(())
    }

    /// Finishes every output, even after another failed.
    pub fn finish(
        self,
        scene: &HeadScene,
        tracker: &Tracker,
        tracked: usize,
        input: &Path,
        reader_gone: bool,
    ) -> Finished {
        let mut written: Vec<String> = Vec::new();
        let mut first_error: Option<TrackCmdError> = None;
        let mut note = |r: Result<Option<PathBuf>, TrackCmdError>| match r {
            Ok(Some(p)) => written.push(p.display().to_string()),
            Ok(None) => {}
            Err(e) => {
                first_error.get_or_insert(e);
            }
        };
        match self.rows.finish() {
            Err(e) if reader_gone && facemirror::fileio::is_closed_pipe(&e) => {}
            r => note(r),
        }
        if let Some(v) = self.video {
            note(v.finish(tracked, input).map(Some));
        }
        if let Some(p) = self.performance {
            note(p.finish(scene, tracker, input).map(Some));
        }
        if let Some(s) = self.shots {
            written.push(s.finish());
        }
        let send_stopped = self
            .senders
            .finish()
            .into_iter()
            .filter_map(|s| s.problem)
            .find(|p| p.stopped());
        Finished {
            written,
            first_error,
            send_stopped,
        }
    }
}

/// What every output is told of a frame.
pub struct FrameDone<'a> {
    pub frame: &'a Frame,
    pub result: &'a TrackResult,
    pub calibrated: bool,
}

fn column_name(prefix: &str, name: &str) -> String {
    format!("{prefix}_{}", name.replace(' ', "_"))
}

/// The gaze columns, in OpenFace's names and order (then the irises, and their
/// confidences, which OpenFace does not have).
const GAZE_COLUMNS: [&str; 14] = [
    "gaze_0_x",
    "gaze_0_y",
    "gaze_0_z",
    "gaze_1_x",
    "gaze_1_y",
    "gaze_1_z",
    "gaze_angle_x",
    "gaze_angle_y",
    "iris_x_0",
    "iris_y_0",
    "iris_x_1",
    "iris_y_1",
    "iris_confidence_0",
    "iris_confidence_1",
];

/// The CSV header: frame, timestamp, success, confidence, gaze and irises, pose, AUs,
/// SUs, x_i, y_i.
pub fn csv_header(model: &CandideModel) -> String {
    let mut cols: Vec<String> = ["frame", "timestamp", "success", "confidence"]
        .iter()
        .chain(&GAZE_COLUMNS)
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
    v.extend(gaze_cells(r.gaze.as_ref()));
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

/// The [`GAZE_COLUMNS`] of a frame; empty where no iris was found.
fn gaze_cells(gaze: Option<&Gaze>) -> Vec<String> {
    let eyes = gaze.map_or([None, None], |g| g.eyes);
    let mut v = Vec::with_capacity(GAZE_COLUMNS.len());
    for e in &eyes {
        for k in 0..3 {
            v.push(e.map_or(String::new(), |e| format!("{:.4}", e.direction[k])));
        }
    }
    let angle = gaze.and_then(Gaze::angle);
    for k in 0..2 {
        v.push(angle.map_or(String::new(), |a| format!("{:.4}", a[k])));
    }
    for e in &eyes {
        for k in 0..2 {
            v.push(e.map_or(String::new(), |e| format!("{:.2}", e.iris.centre[k])));
        }
    }
    for e in &eyes {
        v.push(e.map_or(String::new(), |e| format!("{:.3}", e.iris.confidence)));
    }
    v
}

/// The gaze of a JSON line: OpenFace's vectors and angles, the irises and their
/// confidences (`null` where not found).
fn gaze_json(gaze: Option<&Gaze>) -> serde_json::Value {
    let eyes = gaze.map_or([None, None], |g| g.eyes);
    let eye = |e: &Option<EyeGaze>| {
        e.map_or(serde_json::Value::Null, |e| {
            json!({
                "direction": e.direction,
                "iris": e.iris.centre,
                "confidence": e.iris.confidence,
                "yaw": e.yaw,
                "pitch": e.pitch,
            })
        })
    };
    json!({
        "eyes": [eye(&eyes[0]), eye(&eyes[1])],
        "angle": gaze.and_then(Gaze::angle),
    })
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
    o.insert("gaze".into(), gaze_json(r.gaze.as_ref()));
    o.insert(
        "ms".into(),
        json!({"detect": r.ms.detect, "landmarks": r.ms.landmarks, "fit": r.ms.fit, "gaze": r.ms.gaze, "total": r.ms.total}),
    );
    v
}

/// Where the rows go: a file (renamed into place when finished, or a device written
/// through), or standard output (a closed pipe ends the run quietly).
enum RowSink {
    File(OutputFile),
    Stdout(std::io::BufWriter<std::io::Stdout>),
}

/// The CSV or JSON rows.
pub struct Rows {
    sink: RowSink,
    path: PathBuf,
    json: bool,
}

impl Rows {
    /// Opens `path` (`-` or none: standard output) and writes the CSV header.
    pub fn open(
        path: Option<&Path>,
        json: bool,
        model: &CandideModel,
    ) -> Result<Self, TrackCmdError> {
        let path = path.unwrap_or(Path::new("-")).to_path_buf();
        let err = |source| WriteError {
            path: path.clone(),
            source,
        };
        let sink = if path.as_os_str() == "-" {
            RowSink::Stdout(std::io::BufWriter::new(std::io::stdout()))
        } else {
            RowSink::File(OutputFile::create(&path).map_err(err)?)
        };
        let mut rows = Rows { sink, path, json };
        if !json {
            rows.line(&csv_header(model))?;
        }
        Ok(rows)
    }

    fn line(&mut self, line: &str) -> Result<(), TrackCmdError> {
        let file_err = |source| {
            TrackCmdError::from(WriteError {
                path: self.path.clone(),
                source,
            })
        };
        match &mut self.sink {
            RowSink::File(f) => writeln!(f, "{line}").map_err(file_err),
            RowSink::Stdout(s) => writeln!(s, "{line}").map_err(|e| StdoutError(e).into()),
        }
    }

    pub fn frame(&mut self, model: &CandideModel, done: &FrameDone) -> Result<(), TrackCmdError> {
        let line = if self.json {
            json_row(model, done.result).to_string()
        } else {
            csv_row(done.result)
        };
        self.line(&line)
    }

    /// Flushes the rows and moves a file into place; returns what was written, for the
    /// closing line.
    pub fn finish(self) -> Result<Option<PathBuf>, TrackCmdError> {
        let path = self.path;
        let file_err = |source| {
            TrackCmdError::from(WriteError {
                path: path.clone(),
                source,
            })
        };
        match self.sink {
            RowSink::File(f) => f.commit().map_err(file_err)?,
            RowSink::Stdout(mut s) => s.flush().map_err(StdoutError)?,
        }
        Ok((path.as_os_str() != "-").then_some(path))
    }
}

/// A rendered head PNG every `every` frames, into a folder.
pub struct Screenshots {
    gpu: Gpu,
    snapshotter: Snapshotter,
    dir: PathBuf,
    every: u64,
    written: usize,
}

impl Screenshots {
    pub fn new(scene: &HeadScene, dir: &Path, every: u64) -> Result<Self, TrackCmdError> {
        facemirror::fileio::create_folder(dir)?;
        let gpu = Gpu::headless()?;
        let options = SnapshotOptions {
            width: 480,
            height: 480,
            ..Default::default()
        };
        let snapshotter = Snapshotter::new(&gpu, scene, options)?;
        Ok(Screenshots {
            gpu,
            snapshotter,
            dir: dir.to_path_buf(),
            every,
            written: 0,
        })
    }

    pub fn frame(&mut self, done: &FrameDone) -> Result<(), TrackCmdError> {
        if !done.frame.index.is_multiple_of(self.every) {
            return Ok(());
        }
        let img =
            self.snapshotter
                .frame(&self.gpu, &done.result.params, &OrbitCamera::default())?;
        let path = self.dir.join(format!("head_{:06}.png", done.frame.index));
        facemirror::fileio::save_image(&img.into(), &path)
            .map_err(|source| WriteError { path, source })?;
        self.written += 1;
        Ok(())
    }

    pub fn finish(self) -> String {
        format!("{} screenshots in {}", self.written, self.dir.display())
    }
}

/// `--render-video`: started at the first frame, when its size is known; each frame at
/// its input frame's time.
pub struct RenderVideo {
    path: PathBuf,
    side_by_side: bool,
    open: Option<(FrameComposer, VideoWriter)>,
}

impl RenderVideo {
    pub fn new(path: &Path, side_by_side: bool) -> Self {
        RenderVideo {
            path: path.to_path_buf(),
            side_by_side,
            open: None,
        }
    }

    pub fn frame(&mut self, scene: &HeadScene, done: &FrameDone) -> Result<(), TrackCmdError> {
        if self.open.is_none() {
            let composer =
                FrameComposer::new(scene, done.frame.image.dimensions(), self.side_by_side)?;
            let writer = VideoWriter::start(&self.path, composer.size())?;
            self.open = Some((composer, writer));
        }
        if let Some((composer, writer)) = &mut self.open {
            writer.push(
                &composer.compose(&done.frame.image, done.result)?,
                done.frame.timestamp,
            )?;
        }
        Ok(())
    }

    /// Closes the encoder and moves the video into place (not without a tracked frame:
    /// a dropped writer leaves nothing).
    pub fn finish(self, tracked: usize, input: &Path) -> Result<PathBuf, TrackCmdError> {
        match self.open {
            Some((_, writer)) if tracked > 0 => {
                writer.finish()?;
                Ok(self.path)
            }
            _ => Err(TrackCmdError::NoFace {
                output: self.path,
                input: input.to_path_buf(),
            }),
        }
    }
}

/// The keyframes of `track --gltf`: every frame's AUs and rotation at the frame's own
/// time, a lost frame holding the last tracked pose, and the SUs' mean over the tracked
/// frames for the base.
pub struct Performance {
    path: PathBuf,
    keys: facemirror::candide::Performance,
    last: Params,
    su_sum: Vec<f64>,
    tracked: usize,
}

impl Performance {
    pub fn new(path: &Path, model: &CandideModel) -> Self {
        let last = model.neutral_params();
        Performance {
            path: path.to_path_buf(),
            keys: Default::default(),
            su_sum: vec![0.0; last.su.len()],
            last,
            tracked: 0,
        }
    }

    pub fn frame(&mut self, done: &FrameDone) {
        let r = done.result;
        if r.success {
            self.last = r.params.clone();
            self.tracked += 1;
            for (s, v) in self.su_sum.iter_mut().zip(&r.params.su) {
                *s += *v as f64;
            }
        }
        self.keys.push(r.timestamp, &self.last);
    }

    pub fn finish(
        self,
        scene: &HeadScene,
        tracker: &Tracker,
        input: &Path,
    ) -> Result<PathBuf, TrackCmdError> {
        if self.tracked == 0 {
            return Err(TrackCmdError::NoFace {
                output: self.path,
                input: input.to_path_buf(),
            });
        }
        let mut base = scene.model.neutral_params();
        if tracker.calibrated {
            base.su = tracker.su.clone();
        } else {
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
        facemirror::candide::write_gltf(&self.path, &head)?;
        Ok(self.path)
    }
}
