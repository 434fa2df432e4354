//! The live mirror: the camera (or a video or image folder standing in for one) is
//! tracked on its own thread and the head on screen does what the face does.
//!
//! The window draws the orbitable head in the space left of the panel and egui on top:
//! the panel shows the camera image with landmarks and the projected mesh, AU bars, SU
//! values, rates and latency, and the buttons. Controls over the head: left drag orbits,
//! right drag (or shift + left) pans, the wheel zooms; `R` resets the view, `W` cycles
//! the wireframe, `S` saves a screenshot of the window, `Esc`/`Q` quits.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::Key;
use winit::window::{Window, WindowId};

use super::orbit_input::OrbitInput;
use super::panel::{self, PanelAction, PanelState, SendView, WindowRates};
use super::panel_layer::{egui_pass, split_panel, PanelLayer};
use super::pipeline::{
    CaptureStatus, CountRate, LiveResult, Pipeline, RateMeter, SourceChoice, TrackerCommand, Waker,
};
use super::quality::{Quality, QualityChoice};
use super::stats::{FrameTimes, LiveStats};
use super::window::{
    offscreen_like, read_back, save_screenshot, screenshot_path, window_key, WindowError, WindowKey,
};
use crate::candide::{skin_tone, Params};
use crate::capture::{list_cameras, CameraRequest};
use crate::data::DataDirs;
use crate::render::{
    FrameTargets, HeadRenderer, OrbitCamera, RenderError, WindowSurface, Wireframe, BACKGROUND,
};
use crate::scene::{HeadScene, Look, SceneError};
use crate::send::{SendOptions, Senders};
use crate::track::{face_texture, FaceLandmarker, LandmarkerError, TrackerSettings};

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
    /// Landmark model (default: assets/asm68.bin).
    pub model: Option<PathBuf>,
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
    #[error("{path}: cannot write the stats: {source}")]
    Stats {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Opens the live window. Without a display it says so and shows what the tracker does
/// on a photo instead (see [`super::headless::fallback`]).
pub fn run_live(data: &DataDirs, args: &LiveOptions) -> Result<(), LiveError> {
    let scene = args.look.load(data)?;
    let landmarker = FaceLandmarker::new(args.model.as_deref())?;
    if let Some(path) = &args.input {
        // A file that cannot be read will not become readable: say so now rather than
        // open a window that waits for it (a camera, unplugged, is retried instead).
        crate::capture::open_input(path, args.fps)?;
    }
    let event_loop = match super::open_event_loop(|| EventLoop::<()>::with_user_event().build()) {
        Ok(l) => l,
        Err(why) => {
            let scene = scene.smoothed(args.look.levels());
            return super::headless::fallback(data, &scene, &landmarker, args, &why);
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
    let settings = TrackerSettings {
        calibrate_frames: args.calibrate,
        ..TrackerSettings::default()
    };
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
        smooth: args.look.smooth,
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
        window: None,
        error: None,
        mouse: OrbitInput::default(),
        head_rect: [0.0; 4],
        render_fps: RateMeter::new(),
        send_rates: senders.senders.iter().map(|_| CountRate::new()).collect(),
        senders,
        drawn_results: 0,
        stats: LiveStats::new(),
        adapter: None,
        worn: None,
        exit_after: args.exit_after,
        deadline: args
            .exit_after_seconds
            .map(|s| Instant::now() + Duration::from_secs_f64(s.clamp(0.0, 1e6))),
        screenshot_on_exit: args.screenshot_on_exit.clone(),
        message: None,
        repaint_at: None,
        screenshot_wanted: false,
    };
    event_loop.run_app(&mut app).map_err(WindowError::from)?;
    app.pipeline.stop();
    if let Some(path) = &args.stats {
        let json = app.stats_json();
        let text = serde_json::to_string_pretty(&json).unwrap_or_default() + "\n";
        if let Err(e) = crate::fileio::write_atomic(path, text.as_bytes()) {
            app.error.get_or_insert(LiveError::Stats {
                path: path.clone(),
                source: e,
            });
        }
    }
    match (app.error, app.pipeline.failure()) {
        (Some(e), _) => Err(e),
        (None, Some(why)) => Err(LiveError::Tracker(why)),
        (None, None) => Ok(()),
    }
}

struct WindowState {
    screen: WindowSurface,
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
    smooth: Option<u32>,
    edges: Vec<[u32; 2]>,
    pipeline: Pipeline,
    waker: Waker,
    ui: PanelState,
    latest: Option<LiveResult>,
    new_frame: bool,
    status: CaptureStatus,
    camera: OrbitCamera,
    window: Option<WindowState>,
    error: Option<LiveError>,
    mouse: OrbitInput,
    /// The head's viewport in physical pixels: x, y, width, height.
    head_rect: [f32; 4],
    render_fps: RateMeter,
    /// Where the tracked face is sent, and each sender's packet rate.
    senders: Arc<Senders>,
    send_rates: Vec<CountRate>,
    drawn_results: u64,
    /// The run's rates, latencies and stage times (`--stats`, the panel).
    stats: LiveStats,
    /// The adapter's name and type, once the window has one.
    adapter: Option<wgpu::AdapterInfo>,
    /// The face texture the head wears ("Wear my face"), kept for remade renderers.
    worn: Option<(image::RgbaImage, glam::Vec3)>,
    exit_after: Option<u64>,
    deadline: Option<Instant>,
    screenshot_on_exit: Option<PathBuf>,
    message: Option<(String, Instant)>,
    repaint_at: Option<Instant>,
    /// `S` or the button: save the next drawn frame.
    screenshot_wanted: bool,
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

impl Live {
    /// The parameters the head shows: the tracked ones, turned as a mirror image would be.
    fn display_params(&self) -> Params {
        let mut p = self.latest.as_ref().map_or_else(
            || self.scene.model.neutral_params(),
            |r| r.result.params.clone(),
        );
        if self.ui.mirror {
            p.pose.rotation.y = -p.pose.rotation.y;
            p.pose.rotation.z = -p.pose.rotation.z;
        }
        p
    }

    /// `--stats`: the run's numbers with the adapter, the drawing settings and the drops.
    fn stats_json(&self) -> serde_json::Value {
        let (produced, dropped) = (
            self.pipeline.produced_results(),
            self.pipeline.dropped_results(),
        );
        let adapter = self.adapter.as_ref().map(|a| {
            serde_json::json!({"name": a.name, "type": format!("{:?}", a.device_type), "driver": a.driver_info})
        });
        let drawing = self.window.as_ref().map(|st| {
            serde_json::json!({
                "quality": self.ui.quality.name(),
                "level": st.quality.level.name(),
                "smooth": st.quality.smooth,
                "reason": st.quality.reason,
                "panel_layer": st.panel.is_some(),
                "msaa": st.screen.samples,
                "present_mode": format!("{:?}", st.screen.config.present_mode),
                "size": [st.screen.config.width, st.screen.config.height],
            })
        });
        self.stats.to_json(serde_json::json!({
            "adapter": adapter,
            "drawing": drawing,
            "results_from_tracker": produced,
            "results_dropped_by_window": dropped,
            "results_dropped_share": if produced > 0 { dropped as f64 / produced as f64 } else { 0.0 },
            "frames_dropped_by_tracker": self.latest.as_ref().map_or(0, |r| r.dropped_frames),
        }))
    }

    fn say(&mut self, text: String) {
        // The window goes on when standard output fails; the exit status reports it.
        if let Err(e) = crate::say!("{text}") {
            self.error.get_or_insert(e.into());
        }
        self.message = Some((text, Instant::now()));
    }

    fn create_window(&mut self, event_loop: &ActiveEventLoop) -> Result<WindowState, LiveError> {
        let attrs = Window::default_attributes()
            .with_title("facemirror")
            .with_inner_size(winit::dpi::LogicalSize::new(1280.0, 760.0));
        let window = Arc::new(event_loop.create_window(attrs).map_err(WindowError::from)?);
        let (wanted, smooth) = (self.ui.quality, self.smooth);
        let screen = WindowSurface::new(window, |a| {
            QualityChoice::new(wanted, a, smooth).level.msaa()
        })?;
        let info = screen.gpu.adapter.get_info();
        let quality = QualityChoice::new(wanted, &info, smooth);
        self.adapter = Some(info);
        self.scene.head = self.coarse_head.subdivided(quality.smooth);
        let (gpu, format) = (&screen.gpu, screen.format());
        let renderer = HeadRenderer::new(
            gpu,
            &self.scene.head,
            &self.scene.texture,
            self.scene.skin,
            format,
            screen.samples,
        );
        let egui_ctx = egui::Context::default();
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &screen.window,
            Some(screen.window.scale_factor() as f32),
            None,
            Some(gpu.device.limits().max_texture_dimension_2d as usize),
        );
        let egui_renderer =
            egui_wgpu::Renderer::new(&gpu.device, format, egui_wgpu::RendererOptions::default());
        let panel = screen.copy_dst.then(|| {
            let size = (screen.config.width, screen.config.height);
            let mut layer = PanelLayer::new(&gpu.device, size, format, Default::default());
            layer.interval = quality.level.panel_interval();
            layer
        });
        Ok(WindowState {
            screen,
            renderer,
            egui_ctx,
            egui_state,
            egui_renderer,
            panel,
            panel_left: f32::MAX,
            quality,
            camera_texture: None,
        })
    }

    /// Runs the egui pass: the panel, the messages over the head; uploads textures.
    fn build_ui(&mut self) -> Option<(FrameJobs, Vec<PanelAction>)> {
        let st = self.window.as_mut()?;
        // Input over the panel repaints it at once; otherwise it waits for its interval.
        let raw = st.egui_state.take_egui_input(&st.screen.window);
        let left = st.panel_left;
        let forced = raw.events.iter().any(|e| match e {
            egui::Event::PointerMoved(p) | egui::Event::PointerButton { pos: p, .. } => p.x >= left,
            egui::Event::Key { .. } | egui::Event::Text(_) | egui::Event::MouseWheel { .. } => true,
            _ => false,
        });
        let panel_due = st.panel.as_ref().is_none_or(|l| l.due(forced));
        if self.new_frame && panel_due {
            if let Some(r) = &self.latest {
                let image = egui::ColorImage::from_rgb(
                    [r.frame.width() as usize, r.frame.height() as usize],
                    r.frame.as_raw(),
                );
                match &mut st.camera_texture {
                    // Same size: written into the texture in place (a whole-image
                    // set would make a new texture every time).
                    Some(t) if t.size() == image.size => {
                        t.set_partial([0, 0], image, egui::TextureOptions::LINEAR)
                    }
                    Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                    None => {
                        st.camera_texture = Some(st.egui_ctx.load_texture(
                            "camera",
                            image,
                            egui::TextureOptions::LINEAR,
                        ))
                    }
                }
            }
        }
        let rates = WindowRates {
            render_fps: self.render_fps.rate,
            // The stages add up to the whole way from capture to screen.
            latency_ms: self.stats.last.iter().sum(),
            dropped_results: self.pipeline.dropped_results(),
            stages_ms: self.stats.last,
        };
        let quality_text = format!("drawing {}", st.quality.describe());
        for p in self.senders.new_problems() {
            eprintln!("facemirror: {p}");
        }
        let sends: Vec<SendView> = self
            .senders
            .senders
            .iter()
            .zip(&mut self.send_rates)
            .map(|(s, rate)| {
                let stats = s.stats();
                SendView {
                    label: format!("{} to {}", s.format.name(), s.target),
                    rate: rate.update(stats.sent),
                    problem: stats.problem.map(|p| p.to_string()),
                }
            })
            .collect();
        let mut actions = Vec::new();
        let mut head = egui::Rect::NOTHING;
        let message = self
            .message
            .as_ref()
            .filter(|(_, at)| at.elapsed() < Duration::from_secs(4))
            .map(|(m, _)| m.clone());
        let (ui_state, model, edges, latest, status, texture) = (
            &mut self.ui,
            &self.scene.model,
            &self.edges,
            self.latest.as_ref(),
            &self.status,
            st.camera_texture.as_ref(),
        );
        let mut panel_left = f32::MAX;
        let out = st.egui_ctx.run_ui(raw, |ui| {
            panel_left = egui::Panel::right("panel")
                .default_size(400.0)
                .show(ui, |ui| {
                    let view = panel::PanelView {
                        model,
                        edges,
                        result: latest,
                        status,
                        texture,
                        rates,
                        sends: &sends,
                        quality_text: &quality_text,
                    };
                    actions = panel::show(ui, ui_state, &view);
                })
                .response
                .rect
                .min
                .x;
            head = ui.available_rect_before_wrap();
            let painter = ui.painter_at(head);
            if !status.running {
                painter.text(
                    head.center_top() + egui::vec2(0.0, 40.0),
                    egui::Align2::CENTER_TOP,
                    format!("No frames: {}", status.text),
                    egui::FontId::proportional(20.0),
                    egui::Color32::from_rgb(255, 130, 110),
                );
            } else if latest.is_some_and(|r| !r.result.success) {
                painter.text(
                    head.center_top() + egui::vec2(0.0, 40.0),
                    egui::Align2::CENTER_TOP,
                    "Looking for a face…",
                    egui::FontId::proportional(20.0),
                    egui::Color32::from_rgb(240, 200, 120),
                );
            }
            if let Some(m) = &message {
                painter.text(
                    head.center_bottom() - egui::vec2(0.0, 40.0),
                    egui::Align2::CENTER_BOTTOM,
                    m,
                    egui::FontId::proportional(16.0),
                    egui::Color32::WHITE,
                );
            }
            let hint = painter.layout_no_wrap(
                "drag: orbit · right drag: pan · wheel: zoom · R reset · W wireframe · S screenshot"
                    .into(),
                egui::FontId::proportional(13.0),
                egui::Color32::from_gray(190),
            );
            let at = head.left_bottom() + egui::vec2(8.0, -8.0 - hint.size().y);
            painter.rect_filled(
                egui::Rect::from_min_size(at, hint.size()).expand(4.0),
                4.0,
                egui::Color32::from_black_alpha(150),
            );
            painter.galley(at, hint, egui::Color32::from_gray(190));
        });
        st.egui_state
            .handle_platform_output(&st.screen.window, out.platform_output);
        let ppp = out.pixels_per_point;
        self.head_rect = [
            head.min.x * ppp,
            head.min.y * ppp,
            head.width() * ppp,
            head.height() * ppp,
        ];
        let repaint = out
            .viewport_output
            .get(&egui::ViewportId::ROOT)
            .map_or(Duration::MAX, |v| v.repaint_delay);
        self.repaint_at = (repaint < Duration::from_secs(1)).then(|| Instant::now() + repaint);
        let gpu = &st.screen.gpu;
        // Both renderers hold every texture: the fonts serve both.
        let renderers = std::iter::once(&mut st.egui_renderer)
            .chain(st.panel.as_mut().map(|l| &mut l.renderer));
        for r in renderers {
            for (id, deltas) in &out.textures_delta.set {
                for delta in deltas {
                    r.update_texture(&gpu.device, &gpu.queue, *id, delta);
                }
            }
            for id in &out.textures_delta.free {
                r.free_texture(id);
            }
        }
        st.panel_left = panel_left;
        let paint = st.egui_ctx.tessellate(out.shapes, ppp);
        let (panel, overlay) = match &st.panel {
            Some(_) => {
                let (panel, overlay) = split_panel(paint, panel_left);
                (panel_due.then_some(panel), overlay)
            }
            None => (None, paint),
        };
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [st.screen.config.width, st.screen.config.height],
            pixels_per_point: ppp,
        };
        let left = (panel_left * ppp).floor().max(0.0) as u32;
        let jobs = FrameJobs {
            panel,
            overlay,
            panel_px: [
                left,
                0,
                st.screen.config.width.saturating_sub(left),
                st.screen.config.height,
            ],
            screen,
        };
        Some((jobs, actions))
    }

    /// Records the frame into `target` (of the surface's size): the head, the panel
    /// (repainted into its layer when due, then copied) and egui's overlay. `targets` are
    /// the head's depth/MSAA targets for `target` (the window's own when `None`).
    fn encode(
        &self,
        st: &mut WindowState,
        jobs: &FrameJobs,
        targets: Option<&FrameTargets>,
        target: &wgpu::Texture,
    ) -> Vec<wgpu::CommandBuffer> {
        let WindowState {
            screen,
            renderer,
            egui_renderer,
            panel,
            ..
        } = st;
        let (gpu, targets) = (&screen.gpu, targets.unwrap_or(&screen.targets));
        let view = target.create_view(&Default::default());
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        let mut buffers = egui_renderer.update_buffers(
            &gpu.device,
            &gpu.queue,
            &mut encoder,
            &jobs.overlay,
            &jobs.screen,
        );
        let [x, y, w, h] = self.head_rect;
        let (tw, th) = (targets.width as f32, targets.height as f32);
        let (x, y) = (x.clamp(0.0, tw), y.clamp(0.0, th));
        let (w, h) = (w.min(tw - x), h.min(th - y));
        renderer.update(
            gpu,
            &mut encoder,
            &self.display_params(),
            &self.camera,
            w.max(1.0) / h.max(1.0),
            self.ui.wireframe == Wireframe::Only,
        );
        {
            let mut pass = targets.begin_pass(&mut encoder, &view, BACKGROUND);
            if w >= 1.0 && h >= 1.0 {
                pass.set_viewport(x, y, w, h, 0.0, 1.0);
                renderer.draw(&mut pass, self.ui.wireframe);
            }
        }
        if let Some(layer) = panel {
            if let Some(prims) = &jobs.panel {
                buffers.extend(layer.paint(gpu, &mut encoder, prims, &jobs.screen, BACKGROUND));
            }
            layer.copy_onto(&mut encoder, target, jobs.panel_px);
        }
        {
            let mut pass = egui_pass(&mut encoder, &view, wgpu::LoadOp::Load, "egui pass");
            egui_renderer.render(&mut pass, &jobs.overlay, &jobs.screen);
        }
        buffers.push(encoder.finish());
        buffers
    }

    fn redraw(&mut self) {
        let start = Instant::now();
        let Some((jobs, actions)) = self.build_ui() else {
            return;
        };
        let Some(mut st) = self.window.take() else {
            return;
        };
        if let Some(frame) = st.screen.next_frame() {
            let buffers = self.encode(&mut st, &jobs, None, &frame.texture);
            let sc = &st.screen;
            sc.gpu.queue.submit(buffers);
            let submitted = Instant::now();
            sc.present(frame);
            let mut moved = false;
            let shown = match (&self.latest, std::mem::take(&mut self.new_frame)) {
                (Some(r), true) => {
                    let interval = 1e3 / r.capture_fps.max(1.0);
                    let spent = start.elapsed().as_secs_f32() * 1e3;
                    moved = st.quality.observe(spent, interval);
                    self.drawn_results += 1;
                    let times = FrameTimes {
                        captured: r.captured,
                        tracked: r.tracked,
                        submitted,
                        presented: Instant::now(),
                    };
                    Some((times, r.track_fps))
                }
                _ => None,
            };
            self.stats.presented(shown);
            if moved {
                self.apply_quality(&mut st);
            }
        }
        self.render_fps.tick();
        self.window = Some(st);
        for a in actions {
            self.act(a);
        }
        if std::mem::take(&mut self.screenshot_wanted) {
            let path = screenshot_path();
            match self.screenshot(&jobs, &path) {
                Ok(()) => self.say(format!("saved {}", path.display())),
                Err(e) => self.say(e.to_string()),
            }
        }
    }

    /// Draws the current frame again off screen and saves it: a screenshot of the window.
    fn screenshot(&mut self, jobs: &FrameJobs, path: &Path) -> Result<(), LiveError> {
        let Some(mut st) = self.window.take() else {
            return Ok(());
        };
        let result = (|| {
            let off = offscreen_like(&st.screen)?;
            let buffers = self.encode(&mut st, jobs, Some(&off.targets), &off.texture);
            let image = read_back(&st.screen.gpu, &off, buffers)?;
            Ok(save_screenshot(image.into(), path)?)
        })();
        self.window = Some(st);
        result
    }

    fn act(&mut self, action: PanelAction) {
        match action {
            PanelAction::Calibrate => {
                let n = self.ui.calibrate_frames;
                if self.pipeline.send(TrackerCommand::Calibrate(n)) {
                    self.say(format!(
                        "Calibrating on the next {n} frames: look at the camera with a relaxed face"
                    ));
                }
            }
            PanelAction::Smoothing => {
                self.pipeline.send(TrackerCommand::Smoothing {
                    enabled: self.ui.smoothing,
                    settings: self.ui.smoothing_settings,
                });
            }
            PanelAction::WearFace => self.wear_face(),
            PanelAction::DefaultTexture => {
                if let Some(st) = &mut self.window {
                    st.renderer
                        .set_texture(&st.screen.gpu, &self.scene.texture, self.scene.skin);
                }
                self.worn = None;
                self.ui.wearing_face = false;
            }
            PanelAction::Source(s) => {
                self.ui.source = s.clone();
                self.pipeline.switch_source(s);
            }
            PanelAction::RefreshCameras => {
                self.ui.cameras = list_cameras();
                let n = self.ui.cameras.len();
                self.say(format!("{n} camera(s) found"));
            }
            PanelAction::ResetView => self.camera = OrbitCamera::default(),
            PanelAction::Quality => {
                if let (Some(mut st), Some(adapter)) = (self.window.take(), &self.adapter) {
                    st.quality = QualityChoice::new(self.ui.quality, adapter, self.smooth);
                    self.apply_quality(&mut st);
                    self.window = Some(st);
                }
            }
            PanelAction::Sending => {
                for (s, on) in self.senders.senders.iter().zip(&self.ui.send_enabled) {
                    s.set_enabled(*on);
                }
            }
            PanelAction::Screenshot => self.screenshot_wanted = true,
        }
    }

    /// Draws at the quality choice's level from now on: the head smoothed as it says, its
    /// targets and pipelines for its MSAA, the panel's repaint interval.
    fn apply_quality(&mut self, st: &mut WindowState) {
        let level = st.quality.level;
        let smooth = st.quality.smooth;
        let resmooth = self.scene.head.smooth_levels != smooth;
        if resmooth {
            self.scene.head = self.coarse_head.subdivided(smooth);
        }
        if st.screen.samples != level.msaa() || resmooth {
            st.screen.set_samples(level.msaa());
            st.renderer = HeadRenderer::new(
                &st.screen.gpu,
                &self.scene.head,
                &self.scene.texture,
                self.scene.skin,
                st.screen.format(),
                st.screen.samples,
            );
            if let Some((texture, skin)) = &self.worn {
                st.renderer.set_texture(&st.screen.gpu, texture, *skin);
            }
        }
        if let Some(layer) = &mut st.panel {
            layer.interval = level.panel_interval();
        }
        eprintln!("facemirror: drawing quality {}", st.quality.describe());
    }

    fn wear_face(&mut self) {
        let Some(r) = self.latest.as_ref().filter(|r| r.result.success) else {
            self.say("Wear my face: no face in the current frame".into());
            return;
        };
        let texture = face_texture(
            &self.scene.model,
            &r.frame,
            &r.result.params,
            &self.scene.texture,
        );
        let skin = skin_tone(&self.scene.model, &texture);
        if let Some(st) = &mut self.window {
            st.renderer.set_texture(&st.screen.gpu, &texture, skin);
        }
        self.worn = Some((texture, skin));
        self.ui.wearing_face = true;
        self.say("The head now wears your face".into());
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key) {
        match window_key(key) {
            Some(WindowKey::Quit) => event_loop.exit(),
            Some(WindowKey::ResetView) => self.camera = OrbitCamera::default(),
            Some(WindowKey::Wireframe) => self.ui.wireframe = self.ui.wireframe.next(),
            // Saved on the next redraw, from the frame as drawn.
            Some(WindowKey::Screenshot) => self.screenshot_wanted = true,
            None => {}
        }
    }

    fn request_redraw(&self) {
        if let Some(st) = &self.window {
            st.screen.window.request_redraw();
        }
    }

    fn quit(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(path) = self.screenshot_on_exit.take() {
            if let Some((jobs, _)) = self.build_ui() {
                match self.screenshot(&jobs, &path) {
                    Ok(()) => {
                        if let Err(e) = crate::say!("saved {}", path.display()) {
                            self.error.get_or_insert(e.into());
                        }
                    }
                    Err(e) => self.error = Some(e),
                }
            }
        }
        event_loop.exit();
    }
}

impl ApplicationHandler<()> for Live {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        match self.create_window(event_loop) {
            Ok(s) => self.window = Some(s),
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, _: ()) {
        self.waker.handled();
        if let Some(s) = self.pipeline.status() {
            if !s.running && s.text != self.status.text {
                eprintln!("facemirror: {}", s.text);
            }
            self.status = s;
        }
        if let Some(r) = self.pipeline.latest() {
            self.latest = Some(r);
            self.new_frame = true;
            self.status.running = true;
        }
        if self.exit_after.is_some_and(|n| self.drawn_results >= n) {
            self.quit(event_loop);
            return;
        }
        self.request_redraw();
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let consumed = match &mut self.window {
            Some(st) => {
                let r = st.egui_state.on_window_event(&st.screen.window, &event);
                // egui asks to repaint after every redraw too; honouring that would draw
                // without end. New results and input are what call for a frame.
                if r.repaint && !matches!(event, WindowEvent::RedrawRequested) {
                    st.screen.window.request_redraw();
                }
                r.consumed
            }
            None => false,
        };
        // The mouse moves the camera only over the head, not over the panel.
        let [x, y, w, h] = self.head_rect;
        let over_head = |(cx, cy): (f64, f64)| {
            let (cx, cy) = (cx as f32, cy as f32);
            !consumed && cx >= x && cy >= y && cx < x + w && cy < y + h
        };
        if self
            .mouse
            .handle(&event, &mut self.camera, h.max(1.0), over_head)
        {
            self.request_redraw();
        }
        match event {
            WindowEvent::CloseRequested => self.quit(event_loop),
            WindowEvent::Resized(size) => {
                if let Some(st) = &mut self.window {
                    st.screen.resize(size.width, size.height);
                    let size = (st.screen.config.width, st.screen.config.height);
                    if let Some(layer) = &mut st.panel {
                        layer.resize(&st.screen.gpu.device, size);
                    }
                }
                self.request_redraw();
            }
            WindowEvent::RedrawRequested => self.redraw(),
            WindowEvent::KeyboardInput { event, .. }
                if event.state == ElementState::Pressed && !consumed =>
            {
                self.key(event_loop, &event.logical_key);
                self.request_redraw();
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        // New results wake the loop through the proxy; egui may ask for a repaint later
        // (animations, tooltips). Otherwise sleep until input.
        let now = Instant::now();
        if self.deadline.is_some_and(|d| d <= now) {
            self.deadline = None;
            self.quit(event_loop);
            return;
        }
        if self.repaint_at.is_some_and(|t| t <= now) {
            self.repaint_at = None;
            self.request_redraw();
        }
        let wake = match (self.repaint_at, self.deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        event_loop.set_control_flow(match wake {
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        });
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        self.pipeline.stop();
    }
}
