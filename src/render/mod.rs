//! GPU rendering with wgpu: device setup (window or headless), the head renderer, the
//! orbit camera and offscreen capture to images.

mod camera;
mod gpu;
mod head;
mod offscreen;
mod pipelines;
mod surface;
mod targets;

pub use camera::OrbitCamera;
pub use gpu::{Gpu, RenderError};
#[cfg(feature = "gpu-deform-check")]
pub use head::GpuVertex;
pub use head::{HeadRenderer, Wireframe};
pub use offscreen::Offscreen;
pub use surface::WindowSurface;
pub use targets::{FrameTargets, COLOR_FORMAT, DEPTH_FORMAT};
mod snapshot;
pub use snapshot::{render_image, SnapshotOptions, Snapshotter, BACKGROUND};
