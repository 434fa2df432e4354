//! The live window's egui panel: the camera image with landmarks and the projected mesh,
//! live AU bars and SU values, rates and latency, the source picker, smoothing settings,
//! and the Calibrate / Wear my face / Screenshot buttons.

use egui::{Color32, Pos2, Rect, Stroke, Vec2};

use super::pipeline::{CaptureStatus, LiveResult, SourceChoice};
use crate::candide::CandideModel;
use crate::capture::{CameraInfo, CameraRequest};
use crate::render::Wireframe;
use crate::track::OneEuroSettings;

use super::quality::Quality;

/// What the user set in the panel.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelState {
    pub mirror: bool,
    pub show_landmarks: bool,
    pub show_mesh: bool,
    pub wireframe: Wireframe,
    pub smoothing: bool,
    pub smoothing_settings: OneEuroSettings,
    pub calibrate_frames: usize,
    pub cameras: Vec<CameraInfo>,
    pub source: SourceChoice,
    pub wearing_face: bool,
    /// One switch per sender (VMC first), as the window's senders are listed.
    pub send_enabled: Vec<bool>,
    pub quality: Quality,
}

/// What the panel asks the app to do.
#[derive(Debug, Clone, PartialEq)]
pub enum PanelAction {
    Calibrate,
    WearFace,
    DefaultTexture,
    Screenshot,
    Source(SourceChoice),
    RefreshCameras,
    Smoothing,
    ResetView,
    /// A sender was switched on or off.
    Sending,
    /// The drawing quality was changed.
    Quality,
}

/// One sender as the panel shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct SendView {
    /// Format and target, e.g. `VMC to 127.0.0.1:39539`.
    pub label: String,
    /// Packets sent per second.
    pub rate: f32,
    pub problem: Option<String>,
}

/// What the panel shows and does not change.
pub struct PanelView<'a> {
    /// The drawing level in use and why, e.g. `low: CPU adapter (llvmpipe)…`.
    pub quality_text: &'a str,
    pub model: &'a CandideModel,
    pub edges: &'a [[u32; 2]],
    pub result: Option<&'a LiveResult>,
    pub status: &'a CaptureStatus,
    pub texture: Option<&'a egui::TextureHandle>,
    pub rates: WindowRates,
    pub sends: &'a [SendView],
}

/// Numbers the panel shows that the window measures.
#[derive(Debug, Clone, Copy, Default)]
pub struct WindowRates {
    pub render_fps: f32,
    pub latency_ms: f32,
    pub dropped_results: u64,
    /// The last drawn result's stages in ms: capture → tracked, → submitted, → shown.
    pub stages_ms: [f32; 3],
}

const LANDMARK: Color32 = Color32::from_rgb(80, 230, 120);
const MESH: Color32 = Color32::from_rgba_premultiplied(70, 150, 240, 170);
const IRIS: Color32 = Color32::from_rgb(250, 90, 200);

/// Maps frame pixels to a rectangle of the panel, mirrored or not.
struct FrameToRect {
    rect: Rect,
    size: (f32, f32),
    mirror: bool,
}

impl FrameToRect {
    fn map(&self, p: [f64; 2]) -> Pos2 {
        let u = (p[0] as f32 + 0.5) / self.size.0;
        let v = (p[1] as f32 + 0.5) / self.size.1;
        let u = if self.mirror { 1.0 - u } else { u };
        self.rect.min + Vec2::new(u * self.rect.width(), v * self.rect.height())
    }
}

fn camera_view(
    ui: &mut egui::Ui,
    state: &PanelState,
    edges: &[[u32; 2]],
    result: Option<&LiveResult>,
    texture: Option<&egui::TextureHandle>,
) {
    let width = ui.available_width();
    let (Some(r), Some(tex)) = (result, texture) else {
        let (rect, _) =
            ui.allocate_exact_size(Vec2::new(width, width * 0.75), egui::Sense::hover());
        ui.painter().rect_filled(rect, 4.0, Color32::from_gray(30));
        ui.painter().text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "no frames yet",
            egui::FontId::proportional(16.0),
            Color32::GRAY,
        );
        return;
    };
    let (fw, fh) = (r.frame.width() as f32, r.frame.height() as f32);
    let (rect, _) = ui.allocate_exact_size(
        Vec2::new(width, width * fh / fw.max(1.0)),
        egui::Sense::hover(),
    );
    let uv = if state.mirror {
        Rect::from_min_max(Pos2::new(1.0, 0.0), Pos2::new(0.0, 1.0))
    } else {
        Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0))
    };
    let painter = ui.painter_at(rect);
    painter.image(tex.id(), rect, uv, Color32::WHITE);
    let to = FrameToRect {
        rect,
        size: (fw, fh),
        mirror: state.mirror,
    };
    let colour = |c: Color32| {
        if r.result.success {
            c
        } else {
            c.gamma_multiply(0.35)
        }
    };
    if state.show_mesh && !r.mesh.is_empty() {
        let stroke = Stroke::new(1.0, colour(MESH));
        for e in edges {
            if let (Some(&a), Some(&b)) = (r.mesh.get(e[0] as usize), r.mesh.get(e[1] as usize)) {
                painter.line_segment([to.map(a), to.map(b)], stroke);
            }
        }
    }
    if state.show_landmarks {
        for &p in &r.result.points {
            painter.circle_filled(to.map(p), 2.0, colour(LANDMARK));
        }
        // Each iris found, a ring as bright as the eye is open (its confidence).
        for e in r.result.gaze.iter().flat_map(|g| g.eyes.iter().flatten()) {
            let c = colour(IRIS).gamma_multiply(0.3 + 0.7 * e.iris.confidence as f32);
            painter.circle_stroke(to.map(e.iris.centre), 3.5, Stroke::new(1.5, c));
        }
    }
}

fn unit_bar(ui: &mut egui::Ui, name: &str, value: f32) {
    ui.horizontal(|ui| {
        ui.add_sized([150.0, 16.0], egui::Label::new(name).truncate());
        // Units run about −1…1: the bar shows |value| and the sign in its text.
        let bar = egui::ProgressBar::new(value.abs().min(1.0))
            .desired_width(ui.available_width())
            .fill(if value >= 0.0 {
                Color32::from_rgb(70, 130, 200)
            } else {
                Color32::from_rgb(200, 120, 70)
            })
            .text(format!("{value:+.2}"));
        ui.add(bar);
    });
}

/// Draws the panel into `ui`; returns what the user asked for.
pub fn show(ui: &mut egui::Ui, state: &mut PanelState, view: &PanelView) -> Vec<PanelAction> {
    let PanelView {
        model,
        edges,
        result,
        status,
        texture,
        rates,
        sends,
        quality_text,
    } = *view;
    let mut actions = Vec::new();
    egui::ScrollArea::vertical().show(ui, |ui| {
        ui.heading("facemirror");
        let status_colour = if status.running {
            Color32::LIGHT_GREEN
        } else {
            Color32::from_rgb(255, 120, 100)
        };
        ui.colored_label(status_colour, &status.text);
        source_picker(ui, state, &mut actions);
        camera_view(ui, state, edges, result, texture);
        ui.horizontal(|ui| {
            ui.checkbox(&mut state.mirror, "Mirror");
            ui.checkbox(&mut state.show_landmarks, "Landmarks");
            ui.checkbox(&mut state.show_mesh, "Mesh");
        });
        if let Some(r) = result {
            let t = &r.result;
            egui::Grid::new("rates").num_columns(2).show(ui, |ui| {
                ui.label("state");
                ui.label(format!(
                    "{}{} · confidence {:.2}",
                    t.state.name(),
                    if t.success { "" } else { " (no face)" },
                    t.confidence
                ));
                ui.end_row();
                ui.label("rates");
                ui.label(format!(
                    "capture {:.0} · track {:.0} · render {:.0} fps",
                    r.capture_fps, r.track_fps, rates.render_fps
                ));
                ui.end_row();
                ui.label("latency");
                ui.label(format!("{:.0} ms from capture to screen", rates.latency_ms));
                ui.end_row();
                let [tracked, drawn, shown] = rates.stages_ms;
                ui.label("stages");
                ui.label(format!(
                    "tracked +{tracked:.0} · drawn +{drawn:.0} · shown +{shown:.0} ms"
                ));
                ui.end_row();
                ui.label("tracker ms");
                ui.label(format!(
                    "detect {:.1} · landmarks {:.1} · fit {:.2} · total {:.1}",
                    t.ms.detect, t.ms.landmarks, t.ms.fit, t.ms.total
                ));
                ui.end_row();
                ui.label("dropped");
                ui.label(format!(
                    "{} frames (tracker busy) · {} results (window busy)",
                    r.dropped_frames, rates.dropped_results
                ));
                ui.end_row();
            });
        }
        ui.separator();
        ui.horizontal_wrapped(|ui| {
            let calibrating = result.and_then(|r| r.calibration);
            let label = match calibrating {
                Some((done, n)) => format!("Calibrating… {done}/{n}"),
                None => "Calibrate neutral".to_string(),
            };
            if ui
                .add_enabled(calibrating.is_none(), egui::Button::new(label))
                .on_hover_text("Look at the camera with a relaxed face: fits your shape units")
                .clicked()
            {
                actions.push(PanelAction::Calibrate);
            }
            // Calibration takes only neutral frames: say why it is not counting.
            let waiting = result.is_some_and(|r| {
                r.calibration.is_some()
                    && r.result.success
                    && !crate::asm::looks_neutral(&r.result.points)
            });
            if waiting {
                ui.colored_label(
                    egui::Color32::from_rgb(230, 170, 60),
                    "waiting for a neutral face: mouth closed, eyes open",
                );
            }
            if ui
                .button("Wear my face")
                .on_hover_text("Project the current camera frame onto the head's texture")
                .clicked()
            {
                actions.push(PanelAction::WearFace);
            }
            if state.wearing_face && ui.button("Painted face").clicked() {
                actions.push(PanelAction::DefaultTexture);
            }
            if ui.button("Screenshot (S)").clicked() {
                actions.push(PanelAction::Screenshot);
            }
            if ui.button("Reset view (R)").clicked() {
                actions.push(PanelAction::ResetView);
            }
        });
        if let Some(r) = result {
            ui.label(if r.calibrated {
                "calibrated: shape (SUs), resting gaze and eye opening held"
            } else {
                "SUs not calibrated: fitted on every frame"
            });
        }
        ui.horizontal(|ui| {
            ui.label("quality");
            for q in [Quality::Auto, Quality::Low, Quality::High] {
                if ui
                    .selectable_value(&mut state.quality, q, q.name())
                    .changed()
                {
                    actions.push(PanelAction::Quality);
                }
            }
        })
        .response
        .on_hover_text(
            "low: MSAA off, panel 4×/s · medium: 4× MSAA, panel 10×/s · high: 4× MSAA, panel every frame",
        );
        ui.label(egui::RichText::new(quality_text).small());
        ui.horizontal(|ui| {
            ui.label("wireframe");
            for (w, name) in [
                (Wireframe::Off, "off"),
                (Wireframe::Overlay, "over"),
                (Wireframe::Only, "only"),
            ] {
                ui.selectable_value(&mut state.wireframe, w, name);
            }
        });
        egui::CollapsingHeader::new("Smoothing")
            .default_open(false)
            .show(ui, |ui| {
                let before = (state.smoothing, state.smoothing_settings);
                ui.checkbox(&mut state.smoothing, "One-Euro filter on the landmarks");
                let s = &mut state.smoothing_settings;
                ui.add(
                    egui::Slider::new(&mut s.min_cutoff, 0.05..=10.0)
                        .logarithmic(true)
                        .text("min cutoff (Hz)"),
                );
                ui.add(
                    egui::Slider::new(&mut s.beta, 0.0..=60.0).text("beta (per eye distance/s)"),
                );
                ui.add(
                    egui::Slider::new(&mut s.d_cutoff, 0.1..=10.0)
                        .logarithmic(true)
                        .text("derivative cutoff (Hz)"),
                );
                if before != (state.smoothing, state.smoothing_settings) {
                    actions.push(PanelAction::Smoothing);
                }
            });
        send_controls(ui, state, sends, &mut actions);
        ui.separator();
        ui.label("Action units");
        let params = result.map(|r| &r.result.params);
        for (i, u) in model.aus.iter().enumerate() {
            let v = params.and_then(|p| p.au.get(i)).copied().unwrap_or(0.0);
            unit_bar(ui, &u.name, v);
        }
        egui::CollapsingHeader::new("Shape units").show(ui, |ui| {
            for (i, u) in model.sus.iter().enumerate() {
                let v = params.and_then(|p| p.su.get(i)).copied().unwrap_or(0.0);
                unit_bar(ui, &u.name, v);
            }
        });
        if let Some(p) = params {
            let r = p.pose.rotation;
            ui.label(format!(
                "pose: pitch {:+.0}° yaw {:+.0}° roll {:+.0}° · scale {:.0} px/unit",
                r.x.to_degrees(),
                r.y.to_degrees(),
                r.z.to_degrees(),
                p.pose.scale
            ));
        }
    });
    actions
}

/// The switch, packet rate and problem of each sender.
fn send_controls(
    ui: &mut egui::Ui,
    state: &mut PanelState,
    sends: &[SendView],
    actions: &mut Vec<PanelAction>,
) {
    egui::CollapsingHeader::new("Send to other programs")
        .default_open(state.send_enabled.iter().any(|&on| on))
        .show(ui, |ui| {
            for (view, on) in sends.iter().zip(&mut state.send_enabled) {
                ui.horizontal(|ui| {
                    if ui.checkbox(on, &view.label).changed() {
                        actions.push(PanelAction::Sending);
                    }
                    if *on {
                        ui.label(format!("{:.0} packets/s", view.rate));
                    }
                });
                if let (true, Some(p)) = (*on, &view.problem) {
                    ui.colored_label(Color32::from_rgb(255, 170, 90), p);
                }
            }
        });
}

fn source_picker(ui: &mut egui::Ui, state: &mut PanelState, actions: &mut Vec<PanelAction>) {
    let current = match &state.source {
        SourceChoice::Camera(r) => state
            .cameras
            .iter()
            .find(|c| c.index == r.index)
            .map_or(format!("camera {}", r.index), |c| {
                format!("{} ({})", c.name, c.index)
            }),
        SourceChoice::File { path, .. } => path.display().to_string(),
    };
    ui.horizontal(|ui| {
        egui::ComboBox::from_label("source")
            .selected_text(current)
            .show_ui(ui, |ui| {
                for c in &state.cameras {
                    let choice = SourceChoice::Camera(CameraRequest {
                        index: c.index,
                        size: None,
                        fps: None,
                    });
                    let selected =
                        matches!(&state.source, SourceChoice::Camera(r) if r.index == c.index);
                    if ui
                        .selectable_label(selected, format!("{} ({})", c.name, c.index))
                        .clicked()
                        && !selected
                    {
                        actions.push(PanelAction::Source(choice));
                    }
                }
                if state.cameras.is_empty() {
                    ui.label("no cameras found");
                }
            });
        if ui
            .button("Refresh")
            .on_hover_text("Look for cameras again")
            .clicked()
        {
            actions.push(PanelAction::RefreshCameras);
        }
    });
}
