//! The live window's egui pass: the side panel, the messages over the head, and the
//! primitives and textures it hands to the frame.

use std::time::{Duration, Instant};

use super::{FrameJobs, Live};
use crate::app::panel::{self, PanelAction, SendView, WindowRates};
use crate::app::panel_layer::split_panel;
use crate::render::WindowSurface;

impl Live {
    /// Runs the egui pass: the panel, the messages over the head; uploads textures.
    pub(super) fn build_ui(
        &mut self,
        screen: &WindowSurface,
        fps: f32,
    ) -> Option<(FrameJobs, Vec<PanelAction>)> {
        let st = self.gpu.as_mut()?;
        // Input over the panel repaints it at once; otherwise it waits for its interval.
        let raw = st.egui_state.take_egui_input(&screen.window);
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
            render_fps: fps,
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
            .handle_platform_output(&screen.window, out.platform_output);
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
        let gpu = &screen.gpu;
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
        let (width, height) = (screen.config.width, screen.config.height);
        let left = (panel_left * ppp).floor().max(0.0) as u32;
        let jobs = FrameJobs {
            panel,
            overlay,
            panel_px: [left, 0, width.saturating_sub(left), height],
            screen: egui_wgpu::ScreenDescriptor {
                size_in_pixels: [width, height],
                pixels_per_point: ppp,
            },
        };
        Some((jobs, actions))
    }
}
