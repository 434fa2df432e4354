//! The interactive viewer.
mod viewer;
pub use viewer::{run_viewer, ViewArgs};
