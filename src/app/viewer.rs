//! The viewer window: the head under an orbit camera, driven by a demo that plays each
//! AU in turn or by a params file (reloaded when it changes).
//!
//! Controls: left drag orbits, right or middle drag (or shift + left drag) pans, the
//! wheel zooms, `R` resets the view, `W` cycles the wireframe, `S` saves a PNG
//! screenshot, `Space` pauses the demo, `Esc` or `Q` quits.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use super::orbit_input::OrbitInput;
use super::pipeline::RateMeter;
use super::window::{
    offscreen_like, read_back, save_screenshot, screenshot_path, window_key, WindowError, WindowKey,
};
use crate::candide::{CandideModel, ParamSpec, Params, ParamsError};
use crate::data::DataDirs;
use crate::render::{
    render_image, FrameTargets, Gpu, HeadRenderer, OrbitCamera, RenderError, SnapshotOptions,
    WindowSurface, Wireframe, BACKGROUND,
};
use crate::scene::{HeadScene, Look, SceneError};

/// Options of the viewer (`facemirror view`'s arguments).
#[derive(Debug, Clone, Default)]
pub struct ViewOptions {
    /// The parameters shown; a file among them is read again when it changes.
    pub params: ParamSpec,
    pub look: Look,
    /// Play the AU demo even when parameters are given.
    pub demo: bool,
    /// Quit after drawing N frames.
    pub exit_after: Option<u64>,
    /// Save a screenshot of the window here when quitting.
    pub screenshot_on_exit: Option<PathBuf>,
}

/// Why the viewer could not run.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error(transparent)]
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Window(#[from] super::window::WindowError),
}

/// Seconds each AU takes in the demo (up and back down).
const DEMO_PERIOD: f32 = 1.6;

/// Opens the viewer. Without a display it says so, renders one headless image of the
/// demo instead (`facemirror-head.png`) and returns.
pub fn run_viewer(data: &DataDirs, args: &ViewOptions) -> Result<(), ViewerError> {
    let scene = args.look.load(data)?.smoothed(args.look.levels());
    let fixed = if args.params.is_empty() {
        None
    } else {
        Some(args.params.resolve(&scene.model)?)
    };
    let event_loop = match super::open_event_loop(EventLoop::new) {
        Ok(l) => l,
        Err(why) => return headless_fallback(&scene, fixed, &why),
    };
    let demo = args.demo || fixed.is_none();
    let mut app = Viewer {
        scene,
        params_file: args.params.file.clone(),
        param_spec: args.params.clone(),
        params_mtime: None,
        fixed,
        demo,
        paused: false,
        started: Instant::now(),
        paused_at: 0.0,
        camera: OrbitCamera::default(),
        wireframe: Wireframe::Off,
        state: None,
        error: None,
        mouse: OrbitInput::default(),
        fps: RateMeter::new(),
        drawn: 0,
        exit_after: args.exit_after,
        screenshot_on_exit: args.screenshot_on_exit.clone(),
        last_check: Instant::now(),
    };
    event_loop.run_app(&mut app).map_err(WindowError::from)?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

fn headless_fallback(
    scene: &HeadScene,
    fixed: Option<Params>,
    why: &str,
) -> Result<(), ViewerError> {
    eprintln!(
        "facemirror: {why}, so no viewer window; \
         rendering one headless image instead (see `facemirror render --help` for more)"
    );
    let mut params = fixed.unwrap_or_else(|| scene.model.neutral_params());
    if params == scene.model.neutral_params() {
        // Show what the head can do: a smile-ish open mouth and raised brows.
        for (name, v) in [
            ("Jaw drop", 0.35),
            ("Outer brow raiser", 0.6),
            ("Lip stretcher", 0.4),
        ] {
            let _ = params.set(&scene.model, crate::candide::UnitKind::Au, name, v);
        }
    }
    let gpu = Gpu::headless()?;
    let camera = OrbitCamera {
        yaw_deg: 25.0,
        pitch_deg: 5.0,
        ..Default::default()
    };
    let image = render_image(&gpu, scene, &params, &camera, SnapshotOptions::default())?;
    let path = PathBuf::from("facemirror-head.png");
    save_png(&image, &path)?;
    crate::say!("wrote {} ({})", path.display(), gpu.describe())?;
    Ok(())
}

fn save_png(image: &image::RgbaImage, path: &Path) -> Result<(), ViewerError> {
    Ok(save_screenshot(image.clone().into(), path)?)
}

struct WindowState {
    screen: WindowSurface,
    renderer: HeadRenderer,
}

struct Viewer {
    scene: HeadScene,
    params_file: Option<PathBuf>,
    param_spec: ParamSpec,
    params_mtime: Option<SystemTime>,
    fixed: Option<Params>,
    demo: bool,
    paused: bool,
    started: Instant,
    paused_at: f32,
    camera: OrbitCamera,
    wireframe: Wireframe,
    state: Option<WindowState>,
    error: Option<ViewerError>,
    mouse: OrbitInput,
    fps: RateMeter,
    drawn: u64,
    exit_after: Option<u64>,
    screenshot_on_exit: Option<PathBuf>,
    last_check: Instant,
}

impl Viewer {
    fn demo_time(&self) -> f32 {
        if self.paused {
            self.paused_at
        } else {
            self.started.elapsed().as_secs_f32()
        }
    }

    /// The demo's parameters at time `t`: AU `k` rises and falls during period `k`.
    fn demo_params(model: &CandideModel, t: f32) -> (Params, String) {
        let mut p = model.neutral_params();
        let n = model.aus.len().max(1);
        let k = (t / DEMO_PERIOD) as usize % n;
        let phase = (t / DEMO_PERIOD).fract();
        let w = (phase * std::f32::consts::PI).sin();
        if let Some(a) = p.au.get_mut(k) {
            *a = w;
        }
        // A slow head turn so that the lighting and the closed head show.
        p.pose.rotation.y = 0.35 * (t * 0.4).sin();
        p.pose.rotation.x = 0.1 * (t * 0.3).sin();
        let name = model.aus.get(k).map_or(String::new(), |u| u.name.clone());
        (p, name)
    }

    fn current_params(&self) -> (Params, String) {
        match (&self.fixed, self.demo) {
            (Some(p), false) => (
                p.clone(),
                self.params_file
                    .as_ref()
                    .map_or("parameters".into(), |f| f.display().to_string()),
            ),
            _ => Self::demo_params(&self.scene.model, self.demo_time()),
        }
    }

    /// Reloads the params file when it changed (checked twice a second).
    fn reload_params(&mut self) {
        let Some(path) = &self.params_file else {
            return;
        };
        if self.last_check.elapsed() < Duration::from_millis(500) {
            return;
        }
        self.last_check = Instant::now();
        let mtime = std::fs::metadata(path).and_then(|m| m.modified()).ok();
        if mtime == self.params_mtime {
            return;
        }
        let first = self.params_mtime.is_none();
        self.params_mtime = mtime;
        if first {
            return;
        }
        match self.param_spec.resolve(&self.scene.model) {
            Ok(p) => self.fixed = Some(p),
            Err(e) => eprintln!("facemirror: keeping the previous parameters: {e}"),
        }
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, e: ViewerError) {
        self.error = Some(e);
        event_loop.exit();
    }

    fn create_window(&mut self, event_loop: &ActiveEventLoop) -> Result<WindowState, ViewerError> {
        let attrs = Window::default_attributes()
            .with_title("facemirror")
            .with_inner_size(winit::dpi::LogicalSize::new(900.0, 900.0));
        let window = Arc::new(event_loop.create_window(attrs).map_err(WindowError::from)?);
        let screen = WindowSurface::new(window, |_| 4)?;
        let renderer = HeadRenderer::new(
            &screen.gpu,
            &self.scene.head,
            &self.scene.texture,
            self.scene.skin,
            screen.format(),
            screen.samples,
        );
        Ok(WindowState { screen, renderer })
    }

    /// Records this frame of the head (deformation and draws) into `target` with
    /// `targets`' depth and MSAA.
    fn encode(
        &self,
        st: &WindowState,
        params: &Params,
        targets: &FrameTargets,
        target: &wgpu::TextureView,
    ) -> wgpu::CommandBuffer {
        let sc = &st.screen;
        let aspect = sc.config.width as f32 / sc.config.height as f32;
        let mut encoder = sc.gpu.device.create_command_encoder(&Default::default());
        st.renderer.update(
            &sc.gpu,
            &mut encoder,
            params,
            &self.camera,
            aspect,
            self.wireframe == Wireframe::Only,
        );
        {
            let mut pass = targets.begin_pass(&mut encoder, target, BACKGROUND);
            st.renderer.draw(&mut pass, self.wireframe);
        }
        encoder.finish()
    }

    fn redraw(&mut self) -> Result<(), ViewerError> {
        self.reload_params();
        let (params, label) = self.current_params();
        let Some(st) = &self.state else {
            return Ok(());
        };
        let Some(frame) = st.screen.next_frame() else {
            return Ok(());
        };
        let view = frame.texture.create_view(&Default::default());
        let buffer = self.encode(st, &params, &st.screen.targets, &view);
        st.screen.gpu.queue.submit([buffer]);
        st.screen.present(frame);

        let fps = self.fps.tick();
        let mode = if self.demo {
            if self.paused {
                "demo (paused)"
            } else {
                "demo"
            }
        } else {
            "params"
        };
        st.screen
            .window
            .set_title(&format!("facemirror — {mode}: {label} — {fps:.0} fps — drag orbit, wheel zoom, R reset, W wireframe, S screenshot"));
        Ok(())
    }

    /// Draws the frame again off screen with the window's renderer and saves it.
    fn screenshot(&self, path: &Path) -> Result<(), ViewerError> {
        let Some(st) = &self.state else { return Ok(()) };
        let (params, _) = self.current_params();
        let off = offscreen_like(&st.screen)?;
        let buffer = self.encode(st, &params, &off.targets, &off.view);
        let image = read_back(&st.screen.gpu, &off, vec![buffer])?;
        save_png(&image, path)?;
        crate::say!("saved {}", path.display())?;
        Ok(())
    }

    /// Quits, saving `--screenshot-on-exit` first.
    fn quit(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(path) = self.screenshot_on_exit.take() {
            if let Err(e) = self.screenshot(&path) {
                self.error = Some(e);
            }
        }
        event_loop.exit();
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key) {
        match (window_key(key), key) {
            (Some(WindowKey::Quit), _) => self.quit(event_loop),
            (Some(WindowKey::ResetView), _) => self.camera = OrbitCamera::default(),
            (Some(WindowKey::Wireframe), _) => self.wireframe = self.wireframe.next(),
            (Some(WindowKey::Screenshot), _) => {
                if let Err(e) = self.screenshot(&screenshot_path()) {
                    eprintln!("facemirror: {}", crate::fileio::error_line(&e));
                }
            }
            (None, Key::Named(NamedKey::Space)) => {
                self.paused_at = self.demo_time();
                self.paused = !self.paused;
                if !self.paused {
                    self.started = Instant::now() - Duration::from_secs_f32(self.paused_at);
                }
            }
            (None, Key::Character(c)) if c.eq_ignore_ascii_case("d") => {
                self.demo = !self.demo || self.fixed.is_none();
            }
            _ => {}
        }
    }
}

impl ApplicationHandler for Viewer {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.state.is_some() {
            return;
        }
        match self.create_window(event_loop) {
            Ok(s) => self.state = Some(s),
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let height = self
            .state
            .as_ref()
            .map_or(1.0, |s| s.screen.config.height as f32);
        let mut changed = self
            .mouse
            .handle(&event, &mut self.camera, height, |_| true);
        match event {
            WindowEvent::CloseRequested => self.quit(event_loop),
            WindowEvent::Resized(size) => {
                if let Some(st) = &mut self.state {
                    st.screen.resize(size.width, size.height);
                }
                changed = true;
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw() {
                    self.fail(event_loop, e);
                } else if self.state.is_some() {
                    self.drawn += 1;
                    if self.exit_after.is_some_and(|n| self.drawn >= n) {
                        self.quit(event_loop);
                    }
                }
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                self.key(event_loop, &event.logical_key);
                changed = true;
            }
            _ => {}
        }
        if changed {
            if let Some(st) = &self.state {
                st.screen.window.request_redraw();
            }
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        // The demo animates: draw again after this frame (presentation paces it with
        // vsync). A still view sleeps until input, or polls a params file twice a second.
        // A run that quits after N frames draws them one after another.
        let animating = (self.demo && !self.paused) || self.exit_after.is_some();
        if animating {
            event_loop.set_control_flow(ControlFlow::Wait);
            if let Some(st) = &self.state {
                st.screen.window.request_redraw();
            }
        } else if self.params_file.is_some() {
            event_loop.set_control_flow(ControlFlow::WaitUntil(
                Instant::now() + Duration::from_millis(500),
            ));
            if let Some(st) = &self.state {
                st.screen.window.request_redraw();
            }
        } else {
            event_loop.set_control_flow(ControlFlow::Wait);
        }
    }
}
