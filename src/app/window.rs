//! The one window runner behind the live window and the viewer, and the trait each of
//! them implements, as wgpu's examples have one framework and a trait per example.
//!
//! The runner ([`run_window`]) owns what every window does the same way: the window and
//! its surface, orbiting the camera with the mouse, the keys both answer (`Esc`/`Q`
//! quit, `R` reset the view, `W` cycle the wireframe, `S` screenshot), the frame rate,
//! screenshots (the frame drawn again off screen by the application's own renderer,
//! then read back), quitting after N frames, at a deadline or on SIGINT, SIGTERM or
//! SIGHUP (as the close button does: the screenshot on quitting is saved; a second
//! signal ends the program at once), and the screenshot on quitting. A [`WindowApp`]
//! says what one frame is and draws it.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Instant, SystemTime};

use image::RgbaImage;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use super::orbit_input::OrbitInput;
use super::pipeline::RateMeter;
use crate::fileio::StdoutError;
use crate::render::{FrameTargets, Gpu, Offscreen, OrbitCamera, RenderError, WindowSurface};

/// Why a window could not be had or saved.
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    #[error("the window system failed")]
    EventLoop(#[from] winit::error::EventLoopError),
    #[error("the window system failed")]
    Window(#[from] winit::error::OsError),
    #[error("cannot handle signals")]
    Signals(#[source] std::io::Error),
    #[error("{path}: cannot write the screenshot")]
    Screenshot {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Saves a screenshot (PNG or JPEG by the extension), naming the file if that fails.
pub(crate) fn save_screenshot(
    image: image::DynamicImage,
    path: &std::path::Path,
) -> Result<(), WindowError> {
    crate::fileio::save_image(&image, path).map_err(|source| WindowError::Screenshot {
        path: path.to_path_buf(),
        source,
    })
}

/// How an application took an input event.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Handled {
    /// The event was the application's (a click on its panel): the camera and the keys
    /// do not see it.
    pub consumed: bool,
    /// The application wants a frame for it.
    pub repaint: bool,
}

/// When an application wants its next frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Pace {
    /// Draw one now.
    pub redraw: bool,
    /// Wake the loop then, to ask again (no input comes meanwhile).
    pub wake_at: Option<Instant>,
}

/// When a frame was drawn, for an application's timings.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Presented {
    /// The frame was begun (before [`WindowApp::frame`]).
    pub started: Instant,
    /// Its command buffers were submitted.
    pub submitted: Instant,
    /// Whether it reached the screen (no surface texture could be had otherwise).
    pub shown: bool,
}

/// What the runner does after a frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct After {
    /// The frame counts toward quitting after N frames.
    pub counted: bool,
    /// Save a screenshot of it.
    pub screenshot: bool,
}

/// One window program for [`run_window`].
pub(crate) trait WindowApp {
    /// What one frame draws, made once and encoded for the screen and, for a screenshot,
    /// again off screen.
    type Frame;
    type Error: std::error::Error
        + From<WindowError>
        + From<RenderError>
        + From<StdoutError>
        + 'static;

    /// MSAA samples for the adapter the window got.
    fn samples(&self, adapter: &wgpu::AdapterInfo) -> u32;
    /// The window is up: build what draws into it.
    fn start(&mut self, screen: &WindowSurface) -> Result<(), Self::Error>;
    /// The camera the mouse and `R` move.
    fn camera(&mut self) -> &mut OrbitCamera;
    /// `W`.
    fn next_wireframe(&mut self);
    /// Where dragging orbits, in physical pixels: x, y, width, height.
    fn orbit_area(&self, screen: &WindowSurface) -> [f32; 4] {
        [
            0.0,
            0.0,
            screen.config.width as f32,
            screen.config.height as f32,
        ]
    }
    /// Sees every window event first (egui takes its own here).
    fn event(&mut self, _screen: &WindowSurface, _event: &WindowEvent) -> Handled {
        Handled::default()
    }
    /// A pressed key the runner has no meaning for.
    fn key(&mut self, _key: &Key) {}
    /// The surface changed size.
    fn resized(&mut self, _screen: &WindowSurface) {}
    /// The event loop was woken from another thread; true: draw a frame.
    fn woken(&mut self) -> bool {
        false
    }
    /// The next frame, or none to draw; `fps` is the window's rate over the last second.
    fn frame(&mut self, screen: &WindowSurface, fps: f32) -> Option<Self::Frame>;
    /// Records `frame` into `target`, a texture of the surface's size whose depth and
    /// MSAA targets are `targets`.
    fn encode(
        &mut self,
        screen: &WindowSurface,
        frame: &Self::Frame,
        targets: &FrameTargets,
        target: &wgpu::Texture,
    ) -> Vec<wgpu::CommandBuffer>;
    /// After `frame` was drawn; the surface may be changed here (MSAA).
    fn presented(
        &mut self,
        screen: &mut WindowSurface,
        frame: &Self::Frame,
        at: Presented,
    ) -> After;
    /// Asked each time the loop would sleep.
    fn pace(&mut self) -> Pace {
        Pace::default()
    }
    /// A line for the user from the runner ("saved …"), already printed; a window may
    /// also show it.
    fn show(&mut self, _text: &str) {}
}

/// The window's title and size, and when to quit without being asked.
#[derive(Debug, Clone, Default)]
pub(crate) struct WindowSettings {
    pub title: String,
    /// Logical pixels.
    pub size: (f64, f64),
    /// Quit after this many counted frames.
    pub exit_after: Option<u64>,
    /// Quit at this moment.
    pub deadline: Option<Instant>,
    /// Save a screenshot here when quitting.
    pub screenshot_on_exit: Option<PathBuf>,
}

/// How a window ended without an error.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Ended {
    /// By SIGINT, SIGTERM or SIGHUP (else closed, a quit key, the frame count or the
    /// deadline).
    pub by_signal: bool,
    /// The screenshot on quitting, where it was saved.
    pub screenshot: Option<PathBuf>,
}

/// Opens the window on `event_loop` and runs `app` in it until it quits; the first
/// error that ended it, if any.
pub(crate) fn run_window<A: WindowApp>(
    event_loop: EventLoop<()>,
    app: &mut A,
    settings: WindowSettings,
) -> Result<Ended, A::Error> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let signalled = Arc::new(AtomicBool::new(false));
    let signals_err = |e| A::Error::from(WindowError::Signals(e));
    for s in [SIGINT, SIGTERM, SIGHUP] {
        // The second signal, with the first not yet answered, ends the program.
        signal_hook::flag::register_conditional_shutdown(s, 1, signalled.clone())
            .map_err(signals_err)?;
    }
    let mut signals =
        signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]).map_err(signals_err)?;
    let handle = signals.handle();
    let proxy = event_loop.create_proxy();
    let flag = signalled.clone();
    // Wakes the event loop, which may be waiting for events with no frame to come.
    let watcher = std::thread::spawn(move || {
        if signals.forever().next().is_some() {
            flag.store(true, Ordering::SeqCst);
            let _ = proxy.send_event(());
        }
    });
    let mut runner = Runner {
        app,
        settings,
        screen: None,
        mouse: OrbitInput::default(),
        fps: RateMeter::new(),
        counted: 0,
        screenshot_wanted: false,
        error: None,
        signalled,
        saved: None,
    };
    let ran = event_loop.run_app(&mut runner);
    handle.close();
    let _ = watcher.join();
    ran.map_err(|e| A::Error::from(WindowError::from(e)))?;
    match runner.error {
        Some(e) => Err(e),
        None => Ok(Ended {
            by_signal: runner.signalled.load(Ordering::SeqCst),
            screenshot: runner.saved,
        }),
    }
}

struct Runner<'a, A: WindowApp> {
    app: &'a mut A,
    settings: WindowSettings,
    screen: Option<WindowSurface>,
    mouse: OrbitInput,
    fps: RateMeter,
    counted: u64,
    screenshot_wanted: bool,
    error: Option<A::Error>,
    signalled: Arc<AtomicBool>,
    /// The screenshot on quitting, once saved.
    saved: Option<PathBuf>,
}

impl<A: WindowApp> Runner<'_, A> {
    fn fail(&mut self, event_loop: &ActiveEventLoop, e: A::Error) {
        self.error.get_or_insert(e);
        event_loop.exit();
    }

    fn request_redraw(&self) {
        if let Some(s) = &self.screen {
            s.window.request_redraw();
        }
    }

    fn open(&mut self, event_loop: &ActiveEventLoop) -> Result<WindowSurface, A::Error> {
        let (w, h) = self.settings.size;
        let attrs = Window::default_attributes()
            .with_title(self.settings.title.clone())
            .with_inner_size(winit::dpi::LogicalSize::new(w, h));
        let window = Arc::new(event_loop.create_window(attrs).map_err(WindowError::from)?);
        let app = &*self.app;
        let screen = WindowSurface::new(window, |a| app.samples(a))?;
        self.app.start(&screen)?;
        Ok(screen)
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let Some(screen) = &mut self.screen else {
            return;
        };
        let started = Instant::now();
        let Some(frame) = self.app.frame(screen, self.fps.rate) else {
            return;
        };
        let out = screen.next_frame();
        if let Some(out) = &out {
            let buffers = self
                .app
                .encode(screen, &frame, &screen.targets, &out.texture);
            screen.gpu.queue.submit(buffers);
        }
        let at = Presented {
            started,
            submitted: Instant::now(),
            shown: out.is_some(),
        };
        if let Some(out) = out {
            screen.present(out);
            self.fps.tick();
        }
        let after = self.app.presented(screen, &frame, at);
        if after.screenshot || std::mem::take(&mut self.screenshot_wanted) {
            let path = screenshot_path();
            match self.screenshot(&frame, &path) {
                Ok(()) => self.tell(format!("saved {}", path.display())),
                Err(e) => {
                    let line = crate::fileio::error_line(&e);
                    eprintln!("facemirror: {line}");
                    self.app.show(&line);
                }
            }
        }
        if after.counted {
            self.counted += 1;
            if self.settings.exit_after.is_some_and(|n| self.counted >= n) {
                self.quit(event_loop);
            }
        }
    }

    /// Prints `text` and lets the application show it; a failed print is the run's error.
    fn tell(&mut self, text: String) {
        if let Err(e) = crate::say!("{text}") {
            self.error.get_or_insert(e.into());
        }
        self.app.show(&text);
    }

    /// Draws `frame` again off screen with the application's renderer and saves it.
    fn screenshot(&mut self, frame: &A::Frame, path: &Path) -> Result<(), A::Error> {
        let Some(screen) = &self.screen else {
            return Ok(());
        };
        let off = offscreen_like(screen)?;
        let buffers = self.app.encode(screen, frame, &off.targets, &off.texture);
        let image = read_back(&screen.gpu, &off, buffers)?;
        Ok(save_screenshot(image.into(), path)?)
    }

    /// Quits, saving the screenshot asked for on quitting first.
    fn quit(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(path) = self.settings.screenshot_on_exit.take() {
            let frame = match &self.screen {
                Some(screen) => self.app.frame(screen, self.fps.rate),
                None => None,
            };
            if let Some(frame) = frame {
                match self.screenshot(&frame, &path) {
                    Ok(()) => {
                        self.tell(format!("saved {}", path.display()));
                        self.saved = Some(path);
                    }
                    Err(e) => {
                        self.error.get_or_insert(e);
                    }
                }
            }
        }
        event_loop.exit();
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key) {
        match window_key(key) {
            Some(WindowKey::Quit) => self.quit(event_loop),
            Some(WindowKey::ResetView) => *self.app.camera() = OrbitCamera::default(),
            Some(WindowKey::Wireframe) => self.app.next_wireframe(),
            // Saved after the next frame, from that frame as drawn.
            Some(WindowKey::Screenshot) => self.screenshot_wanted = true,
            None => self.app.key(key),
        }
    }
}

impl<A: WindowApp> ApplicationHandler<()> for Runner<'_, A> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.screen.is_some() {
            return;
        }
        match self.open(event_loop) {
            Ok(s) => self.screen = Some(s),
            Err(e) => self.fail(event_loop, e),
        }
    }

    fn user_event(&mut self, _event_loop: &ActiveEventLoop, _: ()) {
        if self.app.woken() {
            self.request_redraw();
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(screen) = &self.screen else {
            if matches!(event, WindowEvent::CloseRequested) {
                event_loop.exit();
            }
            return;
        };
        let handled = self.app.event(screen, &event);
        // egui asks to repaint after every redraw too; honouring that would draw without
        // end. New results and input are what call for a frame.
        if handled.repaint && !matches!(event, WindowEvent::RedrawRequested) {
            screen.window.request_redraw();
        }
        let [x, y, w, h] = self.app.orbit_area(screen);
        let over = |(cx, cy): (f64, f64)| {
            let (cx, cy) = (cx as f32, cy as f32);
            !handled.consumed && cx >= x && cy >= y && cx < x + w && cy < y + h
        };
        if self
            .mouse
            .handle(&event, self.app.camera(), h.max(1.0), over)
        {
            self.request_redraw();
        }
        match event {
            WindowEvent::CloseRequested => self.quit(event_loop),
            WindowEvent::Resized(size) => {
                if let Some(screen) = &mut self.screen {
                    screen.resize(size.width, size.height);
                    self.app.resized(screen);
                }
                self.request_redraw();
            }
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            WindowEvent::KeyboardInput { event, .. }
                if event.state == ElementState::Pressed && !handled.consumed =>
            {
                self.key(event_loop, &event.logical_key);
                self.request_redraw();
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let now = Instant::now();
        if self.signalled.load(Ordering::SeqCst) {
            self.quit(event_loop);
            return;
        }
        if self.settings.deadline.is_some_and(|d| d <= now) {
            self.settings.deadline = None;
            self.quit(event_loop);
            return;
        }
        let pace = self.app.pace();
        if pace.redraw {
            self.request_redraw();
        }
        let wake = match (pace.wake_at, self.settings.deadline) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        event_loop.set_control_flow(match wake {
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        });
    }
}

/// A key both windows give the same meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum WindowKey {
    /// `Esc` or `Q`.
    Quit,
    /// `R`: the orbit camera back to its start.
    ResetView,
    /// `W`: off → overlay → only.
    Wireframe,
    /// `S`: save a PNG of the window.
    Screenshot,
}

/// The shared meaning of `key`, if it has one (letters in either case).
pub(crate) fn window_key(key: &Key) -> Option<WindowKey> {
    match key {
        Key::Named(NamedKey::Escape) => Some(WindowKey::Quit),
        Key::Character(c) => match c.to_lowercase().as_str() {
            "q" => Some(WindowKey::Quit),
            "r" => Some(WindowKey::ResetView),
            "w" => Some(WindowKey::Wireframe),
            "s" => Some(WindowKey::Screenshot),
            _ => None,
        },
        _ => None,
    }
}

/// `facemirror-<milliseconds since 1970>.png` in the working folder.
pub(crate) fn screenshot_path() -> PathBuf {
    let stamp = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    PathBuf::from(format!("facemirror-{stamp}.png"))
}

/// An off-screen target like the window's surface (size, samples, format), to draw the
/// frame again into with the window's own renderer and pipelines.
pub(crate) fn offscreen_like(screen: &WindowSurface) -> Result<Offscreen, RenderError> {
    Offscreen::with_format(
        &screen.gpu,
        screen.config.width,
        screen.config.height,
        screen.samples,
        screen.config.format,
    )
}

/// Submits the frame's command `buffers` drawn into `off`, then reads the image back.
pub(crate) fn read_back(
    gpu: &Gpu,
    off: &Offscreen,
    mut buffers: Vec<wgpu::CommandBuffer>,
) -> Result<RgbaImage, RenderError> {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    off.copy_out(&mut encoder);
    buffers.push(encoder.finish());
    gpu.queue.submit(buffers);
    off.read_image(gpu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_windows_read_the_same_keys() {
        let ch = |c: &str| Key::Character(c.into());
        assert_eq!(
            window_key(&Key::Named(NamedKey::Escape)),
            Some(WindowKey::Quit)
        );
        assert_eq!(window_key(&ch("Q")), Some(WindowKey::Quit));
        assert_eq!(window_key(&ch("r")), Some(WindowKey::ResetView));
        assert_eq!(window_key(&ch("W")), Some(WindowKey::Wireframe));
        assert_eq!(window_key(&ch("s")), Some(WindowKey::Screenshot));
        assert_eq!(window_key(&ch("d")), None);
        assert!(screenshot_path()
            .to_string_lossy()
            .starts_with("facemirror-"));
    }
}
