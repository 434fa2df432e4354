//! Mouse control of the orbit camera, shared by the windows: left drag orbits, right or
//! middle drag (or shift + left drag) pans, the wheel zooms.

use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::keyboard::ModifiersState;

use crate::render::OrbitCamera;

/// The mouse state the camera control needs between events.
#[derive(Debug, Default)]
pub struct OrbitInput {
    drag: Option<MouseButton>,
    /// Cursor position in physical pixels.
    pub cursor: (f64, f64),
    modifiers: ModifiersState,
}

impl OrbitInput {
    /// Applies `event` to `camera` (`height`: the view's height in pixels, for panning).
    /// A press or wheel turn counts only where `accepts(cursor)` says so (not over a
    /// panel, say). Returns whether the camera moved.
    pub fn handle(
        &mut self,
        event: &WindowEvent,
        camera: &mut OrbitCamera,
        height: f32,
        accepts: impl Fn((f64, f64)) -> bool,
    ) -> bool {
        match event {
            WindowEvent::ModifiersChanged(m) => {
                self.modifiers = m.state();
                false
            }
            WindowEvent::MouseInput { state, button, .. } => {
                self.drag =
                    (*state == ElementState::Pressed && accepts(self.cursor)).then_some(*button);
                false
            }
            WindowEvent::CursorMoved { position, .. } => {
                let (dx, dy) = (
                    (position.x - self.cursor.0) as f32,
                    (position.y - self.cursor.1) as f32,
                );
                self.cursor = (position.x, position.y);
                match self.drag {
                    Some(MouseButton::Left) if self.modifiers.shift_key() => {
                        camera.pan(dx, dy, height)
                    }
                    Some(MouseButton::Left) => camera.drag(dx, dy),
                    Some(MouseButton::Right | MouseButton::Middle) => camera.pan(dx, dy, height),
                    _ => return false,
                }
                true
            }
            WindowEvent::MouseWheel { delta, .. } if accepts(self.cursor) => {
                camera.zoom(match delta {
                    MouseScrollDelta::LineDelta(_, y) => *y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                });
                true
            }
            _ => false,
        }
    }
}
