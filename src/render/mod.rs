//! GPU rendering with wgpu: device setup (window or headless), the head renderer, the
//! orbit camera and offscreen capture to images.

mod camera;
mod gpu;
mod head;
mod offscreen;
mod surface;

pub use camera::OrbitCamera;
pub use gpu::{Gpu, RenderError};
pub use head::{FrameTargets, GpuVertex, HeadRenderer, Wireframe, COLOR_FORMAT, DEPTH_FORMAT};
pub use offscreen::Offscreen;
pub use surface::WindowSurface;
mod snapshot;
pub use snapshot::{render_image, SnapshotOptions, Snapshotter, BACKGROUND};
