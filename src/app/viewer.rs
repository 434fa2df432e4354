//! The viewer window: the head under an orbit camera, driven by a demo that plays each
//! AU in turn or by a params file (reloaded when it changes).
//!
//! Controls: left drag orbits, right or middle drag (or shift + left drag) pans, the
//! wheel zooms, `R` resets the view, `W` cycles the wireframe, `S` saves a PNG
//! screenshot, `Space` pauses the demo, `Esc` or `Q` quits.

use std::path::PathBuf;
use std::time::{Duration, Instant, SystemTime};

use winit::event_loop::EventLoop;
use winit::keyboard::{Key, NamedKey};

use super::window::{
    run_window, save_screenshot, After, Pace, Presented, WindowApp, WindowSettings,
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
    let scene = args.look.load(data)?.subdivided(args.look.levels());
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
        renderer: None,
        last_check: Instant::now(),
        counting: args.exit_after.is_some(),
    };
    let settings = WindowSettings {
        title: "facemirror".into(),
        size: (900.0, 900.0),
        exit_after: args.exit_after,
        deadline: None,
        screenshot_on_exit: args.screenshot_on_exit.clone(),
    };
    run_window(event_loop, &mut app, settings).map(|_| ())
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
    save_screenshot(image.into(), &path)?;
    crate::say!("wrote {} ({})", path.display(), gpu.describe())?;
    Ok(())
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
    /// Made once the window is up.
    renderer: Option<HeadRenderer>,
    last_check: Instant,
    /// The run quits after N frames: they are drawn one after another.
    counting: bool,
}

/// How often a params file is looked at for changes.
const PARAMS_CHECK: Duration = Duration::from_millis(500);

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
        if self.last_check.elapsed() < PARAMS_CHECK {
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

    fn mode(&self) -> &'static str {
        match (self.demo, self.paused) {
            (true, true) => "demo (paused)",
            (true, false) => "demo",
            (false, _) => "params",
        }
    }
}

impl WindowApp for Viewer {
    type Frame = Params;
    type Error = ViewerError;

    fn samples(&self, _adapter: &wgpu::AdapterInfo) -> u32 {
        4
    }

    fn start(&mut self, screen: &WindowSurface) -> Result<(), ViewerError> {
        self.renderer = Some(HeadRenderer::for_surface(screen, &self.scene));
        Ok(())
    }

    fn camera(&mut self) -> &mut OrbitCamera {
        &mut self.camera
    }

    fn next_wireframe(&mut self) {
        self.wireframe = self.wireframe.next();
    }

    fn key(&mut self, key: &Key) {
        match key {
            Key::Named(NamedKey::Space) => {
                self.paused_at = self.demo_time();
                self.paused = !self.paused;
                if !self.paused {
                    self.started = Instant::now() - Duration::from_secs_f32(self.paused_at);
                }
            }
            Key::Character(c) if c.eq_ignore_ascii_case("d") => {
                self.demo = !self.demo || self.fixed.is_none();
            }
            _ => {}
        }
    }

    fn frame(&mut self, screen: &WindowSurface, fps: f32) -> Option<Params> {
        self.reload_params();
        let (params, label) = self.current_params();
        screen.window.set_title(&format!(
            "facemirror — {}: {label} — {fps:.0} fps — drag orbit, wheel zoom, R reset, W wireframe, S screenshot",
            self.mode()
        ));
        Some(params)
    }

    /// The head's deformation and draws, with `targets`' depth and MSAA.
    fn encode(
        &mut self,
        screen: &WindowSurface,
        params: &Params,
        targets: &FrameTargets,
        target: &wgpu::Texture,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(renderer) = &self.renderer else {
            return Vec::new();
        };
        let aspect = targets.width as f32 / targets.height.max(1) as f32;
        let view = target.create_view(&Default::default());
        let mut encoder = screen
            .gpu
            .device
            .create_command_encoder(&Default::default());
        renderer.update(&screen.gpu, &mut encoder, params, &self.camera, aspect);
        {
            let mut pass = targets.begin_pass(&mut encoder, &view, BACKGROUND);
            renderer.draw(&mut pass, self.wireframe);
        }
        vec![encoder.finish()]
    }

    fn presented(&mut self, _: &mut WindowSurface, _: &Params, _: Presented) -> After {
        After {
            counted: true,
            screenshot: false,
        }
    }

    fn pace(&mut self) -> Pace {
        // The demo animates: draw again after this frame (presentation paces it with
        // vsync). A run that quits after N frames draws them one after another. A still
        // view sleeps until input, or wakes to look at a params file twice a second.
        if (self.demo && !self.paused) || self.counting {
            return Pace {
                redraw: true,
                wake_at: None,
            };
        }
        match &self.params_file {
            Some(_) => Pace {
                redraw: self.last_check.elapsed() >= PARAMS_CHECK,
                wake_at: Some(self.last_check + PARAMS_CHECK),
            },
            None => Pace::default(),
        }
    }
}
