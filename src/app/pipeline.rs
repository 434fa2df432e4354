//! The live pipeline's threads: capture → tracker → window, joined by latest-value slots.
//!
//! The capture thread opens the source (retrying a missing camera every two seconds),
//! paces file sources at their frame rate and puts each frame into the frame slot; the
//! tracker thread takes the newest frame, tracks it and puts the result into the result
//! slot. A stage that falls behind finds only the newest value waiting: older ones are
//! dropped and counted. Commands to the tracker go through a small bounded channel and
//! are dropped, not queued, when it is full. Stopping closes the slots, which wakes every
//! waiting thread at once, and joins them.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use image::RgbImage;

use crate::candide::{CandideModel, DeformBasis};
use crate::capture::{open_input, CameraRequest, FrameSource, Webcam};
use crate::detect::to_gray;
use crate::fit::{CandideFitter, FitSettings};
use crate::send::{FaceFrame, Senders};
use crate::slot::{Slot, Taken};
use crate::track::{FaceLandmarker, OneEuroSettings, TrackResult, Tracker, TrackerSettings};

/// Where the live app's frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceChoice {
    Camera(CameraRequest),
    /// A video or a folder of images, played at its rate and looped.
    File {
        path: PathBuf,
        fps: f64,
    },
}

/// How the capture thread stands, for the window to show.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureStatus {
    pub text: String,
    /// Frames are coming.
    pub running: bool,
}

/// What the tracker thread can be told.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackerCommand {
    /// Calibrate the SUs on the next N tracked frames.
    Calibrate(usize),
    Smoothing {
        enabled: bool,
        settings: OneEuroSettings,
    },
}

/// One tracked frame with what the window needs to draw it.
#[derive(Debug, Clone)]
pub struct LiveResult {
    pub result: TrackResult,
    /// The frame the result belongs to (not mirrored).
    pub frame: Arc<RgbImage>,
    /// The model's vertices projected into the frame with the result's parameters.
    pub mesh: Vec<[f64; 2]>,
    /// When the frame was captured (for the latency).
    pub captured: Instant,
    /// When the tracker was done with it.
    pub tracked: Instant,
    pub capture_fps: f32,
    pub track_fps: f32,
    /// Frames captured that the tracker never saw (it was busy).
    pub dropped_frames: u64,
    pub calibration: Option<(usize, usize)>,
    pub calibrated: bool,
}

struct Captured {
    frame: crate::capture::Frame,
    at: Instant,
    fps: f32,
}

/// A rate over the last second or so of events.
pub(crate) struct RateMeter {
    since: Instant,
    count: u32,
    pub(crate) rate: f32,
}

impl RateMeter {
    pub(crate) fn new() -> Self {
        RateMeter {
            since: Instant::now(),
            count: 0,
            rate: 0.0,
        }
    }

    /// Counts one event; the rate of the last full second.
    pub(crate) fn tick(&mut self) -> f32 {
        self.count += 1;
        let elapsed = self.since.elapsed().as_secs_f32();
        if elapsed >= 1.0 {
            self.rate = self.count as f32 / elapsed;
            self.count = 0;
            self.since = Instant::now();
        }
        self.rate
    }
}

/// A rate from a running count (packets sent so far), over the last second or so.
pub(crate) struct CountRate {
    since: Instant,
    count: u64,
    pub(crate) rate: f32,
}

impl CountRate {
    pub(crate) fn new() -> Self {
        CountRate {
            since: Instant::now(),
            count: 0,
            rate: 0.0,
        }
    }

    /// Takes the count now; the rate of the last full second.
    pub(crate) fn update(&mut self, count: u64) -> f32 {
        let elapsed = self.since.elapsed().as_secs_f32();
        if elapsed >= 1.0 {
            self.rate = count.saturating_sub(self.count) as f32 / elapsed;
            self.count = count;
            self.since = Instant::now();
        }
        self.rate
    }
}

/// Tells the window that something new is waiting. At most one wake-up is in flight,
/// so a window that stalls is not sent a growing queue of them.
#[derive(Clone)]
pub struct Waker {
    pending: Arc<AtomicBool>,
    wake: Arc<dyn Fn() + Send + Sync>,
}

impl Waker {
    pub fn new(wake: impl Fn() + Send + Sync + 'static) -> Self {
        Waker {
            pending: Arc::new(AtomicBool::new(false)),
            wake: Arc::new(wake),
        }
    }

    fn wake(&self) {
        if !self.pending.swap(true, Ordering::AcqRel) {
            (self.wake)();
        }
    }

    /// The window calls this when it handles a wake-up.
    pub fn handled(&self) {
        self.pending.store(false, Ordering::Release);
    }
}

/// The running capture and tracker threads.
pub struct Pipeline {
    frames: Arc<Slot<Captured>>,
    results: Arc<Slot<LiveResult>>,
    status: Arc<Slot<CaptureStatus>>,
    capture_stop: Arc<Slot<()>>,
    /// Closed by the capture thread when it ends.
    capture_done: Arc<Slot<()>>,
    capture: Option<JoinHandle<()>>,
    tracker: Option<JoinHandle<()>>,
    commands: SyncSender<TrackerCommand>,
    waker: Waker,
    started: Instant,
    /// Why tracking stopped, when a thread panicked or could not start.
    failure: Arc<std::sync::Mutex<Option<String>>>,
}

/// Says why tracking stopped: on stderr, over the head (the status slot) and, for the
/// exit status, in `failure`.
fn report_failure(
    status: &Slot<CaptureStatus>,
    failure: &std::sync::Mutex<Option<String>>,
    text: String,
) {
    eprintln!("facemirror: {text}");
    status.put(CaptureStatus {
        text: text.clone(),
        running: false,
    });
    if let Ok(mut f) = failure.lock() {
        *f = Some(text);
    }
}

/// The text of a panic's payload.
fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

const RETRY: Duration = Duration::from_secs(2);

impl Pipeline {
    /// Starts both threads; the tracker offers every result to `senders`.
    pub fn start(
        source: SourceChoice,
        landmarker: FaceLandmarker,
        model: CandideModel,
        settings: TrackerSettings,
        waker: Waker,
        senders: Arc<Senders>,
    ) -> Pipeline {
        let frames = Arc::new(Slot::new());
        let results = Arc::new(Slot::new());
        let (commands, receiver) = sync_channel(8);
        let failure = Arc::new(std::sync::Mutex::new(None));
        let status = Arc::new(Slot::new());
        let tracker = {
            let (frames, results, waker) = (frames.clone(), results.clone(), waker.clone());
            let (thread_failure, thread_status) = (failure.clone(), status.clone());
            let spawned = std::thread::Builder::new()
                .name("tracker".into())
                .spawn(move || {
                    let run = std::panic::AssertUnwindSafe(|| {
                        let ends = TrackerEnds {
                            frames: &frames,
                            results: &results,
                            commands: &receiver,
                            waker: &waker,
                            senders: &senders,
                        };
                        tracker_loop(&landmarker, &model, settings, &ends)
                    });
                    // A failing tracker is seen: on stderr, over the head, and in the exit
                    // status (see `Pipeline::failure`), never a window stuck on "no frames".
                    if let Err(payload) = std::panic::catch_unwind(run) {
                        let text = format!("tracking stopped: {}", panic_text(&*payload));
                        report_failure(&thread_status, &thread_failure, text);
                        waker.wake();
                    }
                });
            match spawned {
                Ok(t) => Some(t),
                Err(e) => {
                    let text = format!("tracking stopped: cannot start the tracker thread: {e}");
                    report_failure(&status, &failure, text);
                    None
                }
            }
        };
        let mut p = Pipeline {
            frames,
            results,
            status,
            failure,
            capture_stop: Arc::new(Slot::new()),
            capture_done: Arc::new(Slot::new()),
            capture: None,
            tracker,
            commands,
            waker,
            started: Instant::now(),
        };
        p.switch_source(source);
        p
    }

    /// Stops the capture thread. A camera read that hangs (a driver that never returns a
    /// frame) cannot be interrupted: after a grace period the thread is left to end on
    /// its own rather than hang the window.
    fn stop_capture(&mut self) {
        self.capture_stop.close();
        if let Some(t) = self.capture.take() {
            if self.capture_done.sleep_while_open(Duration::from_secs(2)) {
                eprintln!("facemirror: the capture thread does not stop (a camera read hangs); leaving it");
            } else {
                let _ = t.join();
            }
        }
    }

    /// Stops the capture thread and starts one on `source`.
    pub fn switch_source(&mut self, source: SourceChoice) {
        self.stop_capture();
        let stop = Arc::new(Slot::new());
        self.capture_stop = stop.clone();
        let done = Arc::new(Slot::new());
        self.capture_done = done.clone();
        let (frames, status, waker) =
            (self.frames.clone(), self.status.clone(), self.waker.clone());
        let started = self.started;
        let spawned = std::thread::Builder::new()
            .name("capture".into())
            .spawn(move || {
                capture_loop(source, started, &frames, &status, &stop, &waker);
                done.close();
            });
        self.capture = match spawned {
            Ok(t) => Some(t),
            Err(e) => {
                let text = format!("no camera images: cannot start the capture thread: {e}");
                report_failure(&self.status, &self.failure, text);
                None
            }
        };
    }

    /// Why tracking stopped, if a thread failed.
    pub fn failure(&self) -> Option<String> {
        self.failure.lock().ok().and_then(|f| f.clone())
    }

    /// The newest result, if one came since the last call.
    pub fn latest(&self) -> Option<LiveResult> {
        self.results.take()
    }

    /// The newest capture status, if it changed since the last call.
    pub fn status(&self) -> Option<CaptureStatus> {
        self.status.take()
    }

    /// Results the window never drew (it was busy).
    /// Results the tracker has handed to the window so far.
    pub fn produced_results(&self) -> u64 {
        self.results.put_count()
    }

    pub fn dropped_results(&self) -> u64 {
        self.results.dropped()
    }

    /// Sends a command; `false` if the tracker is too busy to take it now.
    pub fn send(&self, command: TrackerCommand) -> bool {
        self.commands.try_send(command).is_ok()
    }

    /// Stops and joins both threads.
    pub fn stop(&mut self) {
        self.capture_stop.close();
        self.frames.close();
        self.results.close();
        for t in [self.capture.take(), self.tracker.take()]
            .into_iter()
            .flatten()
        {
            let _ = t.join();
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        self.stop();
    }
}

fn open_source(source: &SourceChoice) -> Result<Box<dyn FrameSource>, String> {
    match source {
        SourceChoice::Camera(r) => Webcam::open(*r)
            .map(|w| Box::new(w) as Box<dyn FrameSource>)
            .map_err(|e| e.to_string()),
        SourceChoice::File { path, fps } => open_input(path, *fps)
            .map(|s| s as Box<dyn FrameSource>)
            .map_err(|e| e.to_string()),
    }
}

fn capture_loop(
    source: SourceChoice,
    started: Instant,
    frames: &Slot<Captured>,
    status: &Slot<CaptureStatus>,
    stop: &Slot<()>,
    waker: &Waker,
) {
    let say = |text: String, running: bool| {
        status.put(CaptureStatus { text, running });
        waker.wake();
    };
    let mut index = 0u64;
    let mut meter = RateMeter::new();
    while !stop.is_closed() {
        let mut src = match open_source(&source) {
            Ok(s) => s,
            Err(e) => {
                say(format!("{e} — retrying every {} s", RETRY.as_secs()), false);
                if !stop.sleep_while_open(RETRY) {
                    return;
                }
                continue;
            }
        };
        say(src.describe(), true);
        // A file is played at its frames' own times (a camera paces itself): the
        // moment the first was shown and its time.
        let paced = src.fps().is_some();
        let mut clock: Option<(Instant, f64)> = None;
        loop {
            if stop.is_closed() {
                return;
            }
            match src.next_frame() {
                // A file played to its end starts again: in the window it stands in
                // for a camera.
                None => break,
                Some(Err(e)) => {
                    let live = src.fps().is_none();
                    say(
                        if live {
                            format!("{e} — retrying every {} s", RETRY.as_secs())
                        } else {
                            format!("{e} (skipped)")
                        },
                        !live,
                    );
                    if live {
                        if !stop.sleep_while_open(RETRY) {
                            return;
                        }
                        break;
                    }
                }
                Some(Ok(mut frame)) => {
                    if paced {
                        let (t0, ts0) = *clock.get_or_insert((Instant::now(), frame.timestamp));
                        let due = t0 + Duration::from_secs_f64((frame.timestamp - ts0).max(0.0));
                        let now = Instant::now();
                        if due > now {
                            if !stop.sleep_while_open(due - now) {
                                return;
                            }
                        } else if now - due > Duration::from_millis(250) {
                            // Fell behind (a stall): go on from here rather than rush.
                            clock = Some((now, frame.timestamp));
                        }
                    }
                    let at = Instant::now();
                    frame.index = index;
                    frame.timestamp = at.duration_since(started).as_secs_f64();
                    index += 1;
                    let fps = meter.tick();
                    if !frames.put(Captured { frame, at, fps }) {
                        return;
                    }
                }
            }
        }
    }
}

/// What the tracker thread takes from and hands to.
struct TrackerEnds<'a> {
    frames: &'a Slot<Captured>,
    results: &'a Slot<LiveResult>,
    commands: &'a Receiver<TrackerCommand>,
    waker: &'a Waker,
    senders: &'a Senders,
}

fn tracker_loop(
    landmarker: &FaceLandmarker,
    model: &CandideModel,
    settings: TrackerSettings,
    ends: &TrackerEnds,
) {
    let TrackerEnds {
        frames,
        results,
        commands,
        waker,
        senders,
    } = *ends;
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    let basis = DeformBasis::from_model(model);
    let mut tracker = Tracker::new(landmarker, &fitter, model.neutral_params(), settings);
    let mut meter = RateMeter::new();
    loop {
        loop {
            match commands.try_recv() {
                Ok(TrackerCommand::Calibrate(n)) => tracker.calibrate_next(n),
                Ok(TrackerCommand::Smoothing { enabled, settings }) => {
                    tracker.settings.smooth = enabled;
                    tracker.set_smoothing(settings);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return,
            }
        }
        let captured = match frames.wait_take(Duration::from_millis(100)) {
            Taken::Value(c) => c,
            Taken::TimedOut => continue,
            Taken::Closed => return,
        };
        let gray = to_gray(&captured.frame.image);
        let result = tracker.process(&gray, captured.frame.index, captured.frame.timestamp);
        if !senders.is_empty() {
            let size = captured.frame.image.dimensions();
            senders.offer(&FaceFrame::new(&result, tracker.calibrated, size));
        }
        let mesh = if result.points.is_empty() {
            Vec::new()
        } else {
            crate::fit::project_vertices(&basis, &result.params)
        };
        let live = LiveResult {
            result,
            frame: Arc::new(captured.frame.image),
            mesh,
            captured: captured.at,
            tracked: Instant::now(),
            capture_fps: captured.fps,
            track_fps: meter.tick(),
            dropped_frames: frames.dropped(),
            calibration: tracker.calibration_progress(),
            calibrated: tracker.calibrated,
        };
        if !results.put(live) {
            return;
        }
        waker.wake();
    }
}
