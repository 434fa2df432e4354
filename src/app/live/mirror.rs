//! The live mirror as a window application: what it draws, how it answers the panel,
//! and the quality it draws at.

use std::time::Instant;

use winit::event::WindowEvent;

use super::{FrameJobs, Live, LiveError, ScreenFacts, WindowState};
use crate::app::panel::PanelAction;
use crate::app::panel_layer::{egui_pass, PanelLayer};
use crate::app::pipeline::TrackerCommand;
use crate::app::quality::QualityChoice;
use crate::app::stats::FrameTimes;
use crate::app::window::{After, Handled, Pace, Presented, WindowApp};
use crate::candide::{skin_tone, Params};
use crate::capture::list_cameras;
use crate::render::{FrameTargets, HeadRenderer, OrbitCamera, WindowSurface, BACKGROUND};
use crate::track::face_texture;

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
    pub(super) fn stats_json(&self) -> serde_json::Value {
        let (produced, dropped) = (
            self.pipeline.produced_results(),
            self.pipeline.dropped_results(),
        );
        let adapter = self.adapter.as_ref().map(|a| {
            serde_json::json!({"name": a.name, "type": format!("{:?}", a.device_type), "driver": a.driver_info})
        });
        let drawing = self
            .gpu
            .as_ref()
            .zip(self.screen_facts.as_ref())
            .map(|(st, sc)| {
                serde_json::json!({
                    "quality": self.ui.quality.name(),
                    "level": st.quality.level.name(),
                    "smooth": st.quality.subdivision,
                    "reason": st.quality.reason,
                    "panel_layer": st.panel.is_some(),
                    "msaa": sc.samples,
                    "present_mode": format!("{:?}", sc.present_mode),
                    "size": sc.size,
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

    /// Builds what draws into the window: the head's renderer, egui and its panel layer.
    fn window_state(&mut self, screen: &WindowSurface) -> WindowState {
        let info = screen.gpu.adapter.get_info();
        let wanted = self.ui.quality;
        let subdivision = self.subdivision;
        let quality = QualityChoice::new(wanted, &info, subdivision);
        self.adapter = Some(info);
        self.scene.head = self.coarse_head.subdivided(quality.subdivision);
        let (gpu, format) = (&screen.gpu, screen.format());
        let renderer = HeadRenderer::for_surface(screen, &self.scene);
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
        WindowState {
            renderer,
            egui_ctx,
            egui_state,
            egui_renderer,
            panel,
            panel_left: f32::MAX,
            quality,
            camera_texture: None,
        }
    }

    fn act(&mut self, screen: &mut WindowSurface, action: PanelAction) {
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
            PanelAction::WearFace => self.wear_face(screen),
            PanelAction::DefaultTexture => {
                if let Some(st) = &mut self.gpu {
                    st.renderer
                        .set_texture(&screen.gpu, &self.scene.texture, self.scene.skin);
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
                if let (Some(st), Some(adapter)) = (&mut self.gpu, &self.adapter) {
                    st.quality = QualityChoice::new(self.ui.quality, adapter, self.subdivision);
                    self.apply_quality(screen);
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
    fn apply_quality(&mut self, screen: &mut WindowSurface) {
        let Some(st) = &mut self.gpu else {
            return;
        };
        let level = st.quality.level;
        let subdivision = st.quality.subdivision;
        let resmooth = self.scene.head.smooth_levels != subdivision;
        if resmooth {
            self.scene.head = self.coarse_head.subdivided(subdivision);
        }
        if screen.samples != level.msaa() || resmooth {
            screen.set_samples(level.msaa());
            st.renderer = HeadRenderer::for_surface(screen, &self.scene);
            if let Some((texture, skin)) = &self.worn {
                st.renderer.set_texture(&screen.gpu, texture, *skin);
            }
        }
        if let Some(layer) = &mut st.panel {
            layer.interval = level.panel_interval();
        }
        eprintln!("facemirror: drawing quality {}", st.quality.describe());
    }

    fn wear_face(&mut self, screen: &WindowSurface) {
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
        if let Some(st) = &mut self.gpu {
            st.renderer.set_texture(&screen.gpu, &texture, skin);
        }
        self.worn = Some((texture, skin));
        self.ui.wearing_face = true;
        self.say("The head now wears your face".into());
    }
}

impl WindowApp for Live {
    type Frame = FrameJobs;
    type Error = LiveError;

    fn samples(&self, adapter: &wgpu::AdapterInfo) -> u32 {
        QualityChoice::new(self.ui.quality, adapter, self.subdivision)
            .level
            .msaa()
    }

    fn start(&mut self, screen: &WindowSurface) -> Result<(), LiveError> {
        self.gpu = Some(self.window_state(screen));
        Ok(())
    }

    fn camera(&mut self) -> &mut OrbitCamera {
        &mut self.camera
    }

    fn next_wireframe(&mut self) {
        self.ui.wireframe = self.ui.wireframe.next();
    }

    /// Over the head only, not over the panel.
    fn orbit_area(&self, _screen: &WindowSurface) -> [f32; 4] {
        self.head_rect
    }

    fn event(&mut self, screen: &WindowSurface, event: &WindowEvent) -> Handled {
        match &mut self.gpu {
            Some(st) => {
                let r = st.egui_state.on_window_event(&screen.window, event);
                Handled {
                    consumed: r.consumed,
                    repaint: r.repaint,
                }
            }
            None => Handled::default(),
        }
    }

    fn resized(&mut self, screen: &WindowSurface) {
        let size = (screen.config.width, screen.config.height);
        if let Some(layer) = self.gpu.as_mut().and_then(|st| st.panel.as_mut()) {
            layer.resize(&screen.gpu.device, size);
        }
    }

    fn woken(&mut self) -> bool {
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
        true
    }

    fn frame(&mut self, screen: &WindowSurface, fps: f32) -> Option<FrameJobs> {
        let (jobs, actions) = self.build_ui(screen, fps)?;
        self.actions = actions;
        Some(jobs)
    }

    /// The head, the panel (repainted into its layer when due, then copied) and egui's
    /// overlay.
    fn encode(
        &mut self,
        screen: &WindowSurface,
        jobs: &FrameJobs,
        targets: &FrameTargets,
        target: &wgpu::Texture,
    ) -> Vec<wgpu::CommandBuffer> {
        let params = self.display_params();
        let Some(WindowState {
            renderer,
            egui_renderer,
            panel,
            ..
        }) = &mut self.gpu
        else {
            return Vec::new();
        };
        let gpu = &screen.gpu;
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
            &params,
            &self.camera,
            w.max(1.0) / h.max(1.0),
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

    fn presented(&mut self, screen: &mut WindowSurface, _: &FrameJobs, at: Presented) -> After {
        let mut counted = false;
        if at.shown {
            let mut moved = false;
            let shown = match (&self.latest, std::mem::take(&mut self.new_frame)) {
                (Some(r), true) => {
                    let interval = 1e3 / r.capture_fps.max(1.0);
                    let spent = at.started.elapsed().as_secs_f32() * 1e3;
                    if let Some(st) = &mut self.gpu {
                        moved = st.quality.observe(spent, interval);
                    }
                    counted = true;
                    let times = FrameTimes {
                        captured: r.captured,
                        tracked: r.tracked,
                        submitted: at.submitted,
                        presented: Instant::now(),
                    };
                    Some((times, r.track_fps))
                }
                _ => None,
            };
            self.stats.presented(shown);
            if moved {
                self.apply_quality(screen);
            }
        }
        self.screen_facts = Some(ScreenFacts {
            samples: screen.samples,
            present_mode: screen.config.present_mode,
            size: [screen.config.width, screen.config.height],
        });
        for a in std::mem::take(&mut self.actions) {
            self.act(screen, a);
        }
        After {
            counted,
            screenshot: std::mem::take(&mut self.screenshot_wanted),
        }
    }

    fn pace(&mut self) -> Pace {
        // New results wake the loop through the proxy; egui may ask for a repaint later
        // (animations, tooltips). Otherwise sleep until input.
        let due = self.repaint_at.is_some_and(|t| t <= Instant::now());
        if due {
            self.repaint_at = None;
        }
        Pace {
            redraw: due,
            wake_at: self.repaint_at,
        }
    }

    fn show(&mut self, text: &str) {
        self.message = Some((text.to_string(), Instant::now()));
    }
}
