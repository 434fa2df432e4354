//! The interactive programs: the live mirror (capture, tracker and window threads joined
//! by latest-value slots, with an egui panel) and the demo viewer.
mod headless;
mod live;
mod orbit_input;
mod panel;
mod pipeline;
mod slot;
mod viewer;
pub use live::{run_live, LiveArgs, LiveError};
pub use panel::{PanelAction, PanelState};
pub use pipeline::{CaptureStatus, LiveResult, Pipeline, SourceChoice, TrackerCommand, Waker};
pub use slot::{Slot, Taken};
pub use viewer::{run_viewer, ViewArgs};
