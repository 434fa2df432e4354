//! The interactive programs: the live mirror (capture, tracker and window threads joined
//! by latest-value slots, with an egui panel) and the demo viewer.
mod live;
mod orbit_input;
mod panel;
mod panel_layer;
mod pipeline;
mod quality;
mod stats;
mod viewer;
mod window;
pub use live::{run_live, LiveError, LiveOptions};
pub use panel::{PanelAction, PanelState};
pub use pipeline::{CaptureStatus, LiveResult, Pipeline, SourceChoice, TrackerCommand, Waker};
pub use quality::{Level, Quality, QualityChoice};
pub use stats::{FrameTimes, Histogram, LiveStats};
pub use viewer::{run_viewer, ViewOptions, ViewerError};

/// An event loop on the display, or why there is none: no display named, or one named
/// that does not answer (said as such, not as "not set").
fn open_event_loop<T: 'static>(
    build: impl FnOnce() -> Result<winit::event_loop::EventLoop<T>, winit::error::EventLoopError>,
) -> Result<winit::event_loop::EventLoop<T>, String> {
    let display = std::env::var("DISPLAY").ok().filter(|d| !d.is_empty());
    let wayland = std::env::var("WAYLAND_DISPLAY")
        .ok()
        .filter(|d| !d.is_empty());
    if display.is_none() && wayland.is_none() {
        return Err("no display (neither DISPLAY nor WAYLAND_DISPLAY is set)".into());
    }
    build().map_err(|e| {
        let named = match (display, wayland) {
            (Some(d), _) => format!("DISPLAY={d}"),
            (None, Some(w)) => format!("WAYLAND_DISPLAY={w}"),
            (None, None) => unreachable!("checked above"),
        };
        format!("{named} is set, but no display server answers there ({e})")
    })
}
