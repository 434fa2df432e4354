//! The live mirror: the camera (or a video or image folder standing in for one) is
//! tracked on its own thread and the head on screen does what the face does.
//!
//! The window draws the orbitable head in the space left of the panel and egui on top:
//! the panel shows the camera image with landmarks and the projected mesh, AU bars, SU
//! values, rates and latency, and the buttons. Controls over the head: left drag orbits,
//! right drag (or shift + left) pans, the wheel zooms; `R` resets the view, `W` cycles
//! the wireframe, `S` saves a screenshot of the window, `Esc`/`Q` quits.

mod headless;
mod mirror;
mod ui;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use winit::event_loop::EventLoop;

use super::panel::{PanelAction, PanelState};
use super::panel_layer::PanelLayer;
use super::pipeline::{CaptureStatus, CountRate, LiveResult, Pipeline, SourceChoice, Waker};
use super::quality::{Quality, QualityChoice};
use super::stats::LiveStats;
use super::window::{run_window, WindowSettings};
use crate::capture::{list_cameras, CameraRequest};
use crate::data::DataDirs;
use crate::render::{HeadRenderer, OrbitCamera, RenderError, Wireframe};
use crate::scene::{HeadScene, Look, SceneError};
use crate::send::{SendOptions, Senders};
use crate::track::{FaceLandmarker, LandmarkerError, TrackerSettings};

/// Options of the live window (`facemirror live`'s arguments).
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// Camera index (/dev/videoN).
    pub camera: u32,
    /// Camera resolution wished for (the closest it offers).
    pub resolution: Option<(u32, u32)>,
    /// Camera frame rate wished for.
    pub camera_fps: Option<u32>,
    /// A video file or a folder of images standing in for the camera (played in a loop).
    pub input: Option<PathBuf>,
    /// Frame rate of an image folder given as `input`.
    pub fps: f64,
    /// Landmark model: a network file (in front of the default ASM) or an ASM file alone
    /// (default: assets/cnn68.bin in front of assets/asm68.bin, and
    /// assets/cnn68_photo.bin in its place on photos).
    pub model: Option<PathBuf>,
    /// Landmarks searched on the frame and its mirror image, averaged
    /// ([`crate::asm::AsmModel::symmetric`]).
    pub symmetric: bool,
    /// Calibrate the SUs on the first N tracked frames (0: only with the button).
    pub calibrate: usize,
    /// Show the camera image and the head mirrored, as a mirror does.
    pub mirror: bool,
    pub look: Look,
    /// Quit after drawing N tracked frames.
    pub exit_after: Option<u64>,
    /// Quit after this many seconds.
    pub exit_after_seconds: Option<f64>,
    /// Save a screenshot of the window here when quitting.
    pub screenshot_on_exit: Option<PathBuf>,
    pub quality: Quality,
    /// Write the run's rates, latencies and drops as JSON here on quitting.
    pub stats: Option<PathBuf>,
    pub send: SendOptions,
}

/// Why the live window could not run.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(transparent)]
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Input(#[from] crate::capture::CaptureError),
    #[error(transparent)]
    Landmarker(#[from] LandmarkerError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Window(#[from] super::window::WindowError),
    #[error(transparent)]
    Data(#[from] crate::data::DataNotFound),
    #[error("{0}: no frames")]
    NoFrames(PathBuf),
    #[error("{name}: cannot fit the face")]
    Fit {
        name: String,
        #[source]
        source: crate::fit::FitError,
    },
    #[error("{0}: no face found")]
    NoFace(String),
    #[error("{0}")]
    Tracker(String),
    #[error(transparent)]
    Send(#[from] crate::send::SendError),
    #[error(transparent)]
    Outputs(#[from] crate::outputs::OutputError),
    #[error("stopped by a signal; written: {written}")]
    Interrupted { written: String },
    #[error("{path}: cannot write the stats: {source}")]
    Stats {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Opens the live window. Without a display it says so and shows what the tracker does
/// on a photo instead (see [`headless::fallback`]).
pub fn run_live(data: &DataDirs, args: &LiveOptions) -> Result<(), LiveError> {
    // Checked now: the run's stats and screenshot are written when it ends.
    let mut plan = crate::outputs::OutputPlan::default();
    for input in [
        &args.input,
        &args.model,
        &args.look.texture,
        &args.look.mesh,
    ]
    .into_iter()
    .flatten()
    {
        plan.input(input);
    }
    if let Some(p) = &args.stats {
        plan.file("--stats", p, &[], crate::outputs::Special::WriteThrough);
    }
    if let Some(p) = &args.screenshot_on_exit {
        plan.file(
            "--screenshot-on-exit",
            p,
            &["png", "jpg", "jpeg"],
            crate::outputs::Special::WriteThrough,
        );
    }
    let _outputs = plan.check()?;
    let scene = args.look.load(data)?;
    let mut landmarker = FaceLandmarker::new(args.model.as_deref())?;
    landmarker.model.symmetric = args.symmetric;
    if let Some(path) = &args.input {
        // A file that cannot be read will not become readable: say so now rather than
        // open a window that waits for it (a camera, unplugged, is retried instead).
        crate::capture::open_input(path, args.fps)?;
    }
    let event_loop = match super::open_event_loop(|| EventLoop::<()>::with_user_event().build()) {
        Ok(l) => l,
        Err(why) => {
            let scene = scene.subdivided(args.look.levels());
            return headless::fallback(data, &scene, &landmarker, args, &why);
        }
    };
    let source = match &args.input {
        Some(path) => SourceChoice::File {
            path: path.clone(),
            fps: args.fps,
        },
        None => SourceChoice::Camera(CameraRequest {
            index: args.camera,
            size: args.resolution,
            fps: args.camera_fps,
        }),
    };
    let proxy = Mutex::new(event_loop.create_proxy());
    let waker = Waker::new(move || {
        if let Ok(p) = proxy.lock() {
            let _ = p.send_event(());
        }
    });
    let settings = TrackerSettings::new(true, args.calibrate);
    let senders = Arc::new(args.send.start_for_window(&scene.model)?);
    let pipeline = Pipeline::start(
        source.clone(),
        landmarker,
        scene.model.clone(),
        settings.clone(),
        waker.clone(),
        senders.clone(),
    );
    let ui = PanelState {
        mirror: args.mirror,
        show_landmarks: true,
        show_mesh: true,
        wireframe: Wireframe::Off,
        smoothing: settings.smooth,
        smoothing_settings: settings.smoothing,
        calibrate_frames: args.calibrate.max(10),
        cameras: list_cameras(),
        source,
        wearing_face: false,
        send_enabled: senders.senders.iter().map(|s| s.is_enabled()).collect(),
        quality: args.quality,
    };
    // The camera view draws the fitted model's own triangles.
    let edges = scene.model.edges();
    let mut app = Live {
        coarse_head: scene.head.clone(),
        subdivision: args.look.subdivision,
        scene,
        edges,
        pipeline,
        waker,
        ui,
        latest: None,
        new_frame: false,
        status: CaptureStatus {
            text: "starting…".into(),
            running: false,
        },
        camera: OrbitCamera::default(),
        gpu: None,
        screen_facts: None,
        error: None,
        head_rect: [0.0; 4],
        send_rates: senders.senders.iter().map(|_| CountRate::new()).collect(),
        senders,
        stats: LiveStats::new(),
        adapter: None,
        worn: None,
        message: None,
        repaint_at: None,
        screenshot_wanted: false,
        actions: Vec::new(),
    };
    let settings = WindowSettings {
        title: "facemirror".into(),
        size: (1280.0, 760.0),
        exit_after: args.exit_after,
        deadline: args
            .exit_after_seconds
            .map(|s| Instant::now() + Duration::from_secs_f64(s.clamp(0.0, 1e6))),
        screenshot_on_exit: args.screenshot_on_exit.clone(),
    };
    let ran = run_window(event_loop, &mut app, settings);
    app.pipeline.stop();
    let mut written = Vec::new();
    if let Some(path) = &args.stats {
        let json = app.stats_json();
        let text = serde_json::to_string_pretty(&json).unwrap_or_default() + "\n";
        match crate::fileio::write_atomic(path, text.as_bytes()) {
            Ok(()) => written.push(path.display().to_string()),
            Err(e) => {
                app.error.get_or_insert(LiveError::Stats {
                    path: path.clone(),
                    source: e,
                });
            }
        }
    }
    let ended = ran?;
    if let Some(path) = &ended.screenshot {
        written.push(path.display().to_string());
    }
    match (app.error, app.pipeline.failure(), ended.by_signal) {
        (Some(e), _, _) => Err(e),
        (None, Some(why), _) => Err(LiveError::Tracker(why)),
        (None, None, true) => Err(LiveError::Interrupted {
            written: if written.is_empty() {
                "nothing was asked for".into()
            } else {
                written.join(", ")
            },
        }),
        (None, None, false) => Ok(()),
    }
}

/// What draws into the window, made once it is up.
struct WindowState {
    renderer: HeadRenderer,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    /// Draws what egui puts over the head, every frame.
    egui_renderer: egui_wgpu::Renderer,
    /// The side panel's cached layer (none where the swap chain cannot be copied into:
    /// the panel is then drawn every frame with the rest).
    panel: Option<PanelLayer>,
    /// The panel's left edge in points, from the last egui pass.
    panel_left: f32,
    quality: QualityChoice,
    camera_texture: Option<egui::TextureHandle>,
}

struct Live {
    /// The head as drawn, smoothed as the quality choice says.
    scene: HeadScene,
    /// CANDIDE-3's own head, smoothed again when the choice changes.
    coarse_head: crate::candide::HeadMesh,
    /// `--smooth`, when the user fixed it.
    subdivision: Option<u32>,
    edges: Vec<[u32; 2]>,
    pipeline: Pipeline,
    waker: Waker,
    ui: PanelState,
    latest: Option<LiveResult>,
    new_frame: bool,
    status: CaptureStatus,
    camera: OrbitCamera,
    gpu: Option<WindowState>,
    /// The surface's drawing settings as of the last frame, for `--stats`.
    screen_facts: Option<ScreenFacts>,
    /// A failed print to standard output (the window goes on; the exit status says it).
    error: Option<LiveError>,
    /// The head's viewport in physical pixels: x, y, width, height.
    head_rect: [f32; 4],
    /// Where the tracked face is sent, and each sender's packet rate.
    senders: Arc<Senders>,
    send_rates: Vec<CountRate>,
    /// The run's rates, latencies and stage times (`--stats`, the panel).
    stats: LiveStats,
    /// The adapter's name and type, once the window has one.
    adapter: Option<wgpu::AdapterInfo>,
    /// The face texture the head wears ("Wear my face"), kept for remade renderers.
    worn: Option<(image::RgbaImage, glam::Vec3)>,
    message: Option<(String, Instant)>,
    repaint_at: Option<Instant>,
    /// The panel's button: save the next drawn frame.
    screenshot_wanted: bool,
    /// What the panel asked for in the frame being drawn, done once it is shown.
    actions: Vec<PanelAction>,
}

/// The surface's drawing settings.
struct ScreenFacts {
    samples: u32,
    present_mode: wgpu::PresentMode,
    size: [u32; 2],
}

/// What one frame of the window draws, ready to encode (for the screen or a screenshot).
struct FrameJobs {
    /// The panel's primitives when it is repainted this frame.
    panel: Option<Vec<egui::ClippedPrimitive>>,
    /// What egui draws over the head (everything, where there is no panel layer).
    overlay: Vec<egui::ClippedPrimitive>,
    /// The panel's rectangle in physical pixels.
    panel_px: [u32; 4],
    screen: egui_wgpu::ScreenDescriptor,
}
