//! The interactive programs: the demo viewer and the live mirror, with the threads and
//! hand-offs that join capture, tracking and the window.
mod slot;
mod viewer;
pub use slot::{Slot, Taken};
pub use viewer::{run_viewer, ViewArgs};
