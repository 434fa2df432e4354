//! What the live window and the viewer share: the keys both answer, their errors, the
//! names of their screenshots, and the one way both take one (the frame drawn again off
//! screen by the window's own renderer, then read back).

use std::path::PathBuf;
use std::time::SystemTime;

use image::RgbaImage;
use winit::keyboard::{Key, NamedKey};

use crate::render::{Gpu, Offscreen, RenderError, WindowSurface};

/// Why a window could not be had or saved.
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    #[error("the window system failed")]
    EventLoop(#[from] winit::error::EventLoopError),
    #[error("the window system failed")]
    Window(#[from] winit::error::OsError),
    #[error("{path}: cannot write the screenshot")]
    Screenshot {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Saves a screenshot (PNG or JPEG by the extension), naming the file if that fails.
pub(crate) fn save_screenshot(
    image: image::DynamicImage,
    path: &std::path::Path,
) -> Result<(), WindowError> {
    crate::fileio::save_image(&image, path).map_err(|source| WindowError::Screenshot {
        path: path.to_path_buf(),
        source,
    })
}

/// A key both windows give the same meaning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum WindowKey {
    /// `Esc` or `Q`.
    Quit,
    /// `R`: the orbit camera back to its start.
    ResetView,
    /// `W`: off → overlay → only.
    Wireframe,
    /// `S`: save a PNG of the window.
    Screenshot,
}

/// The shared meaning of `key`, if it has one (letters in either case).
pub(crate) fn window_key(key: &Key) -> Option<WindowKey> {
    match key {
        Key::Named(NamedKey::Escape) => Some(WindowKey::Quit),
        Key::Character(c) => match c.to_lowercase().as_str() {
            "q" => Some(WindowKey::Quit),
            "r" => Some(WindowKey::ResetView),
            "w" => Some(WindowKey::Wireframe),
            "s" => Some(WindowKey::Screenshot),
            _ => None,
        },
        _ => None,
    }
}

/// `facemirror-<milliseconds since 1970>.png` in the working folder.
pub(crate) fn screenshot_path() -> PathBuf {
    let stamp = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    PathBuf::from(format!("facemirror-{stamp}.png"))
}

/// An off-screen target like the window's surface (size, samples, format), to draw the
/// frame again into with the window's own renderer and pipelines.
pub(crate) fn offscreen_like(screen: &WindowSurface) -> Result<Offscreen, RenderError> {
    Offscreen::with_format(
        &screen.gpu,
        screen.config.width,
        screen.config.height,
        screen.samples,
        screen.config.format,
    )
}

/// Submits the frame's command `buffers` drawn into `off`, then reads the image back.
pub(crate) fn read_back(
    gpu: &Gpu,
    off: &Offscreen,
    mut buffers: Vec<wgpu::CommandBuffer>,
) -> Result<RgbaImage, RenderError> {
    let mut encoder = gpu.device.create_command_encoder(&Default::default());
    off.copy_out(&mut encoder);
    buffers.push(encoder.finish());
    gpu.queue.submit(buffers);
    off.read_image(gpu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_windows_read_the_same_keys() {
        let ch = |c: &str| Key::Character(c.into());
        assert_eq!(
            window_key(&Key::Named(NamedKey::Escape)),
            Some(WindowKey::Quit)
        );
        assert_eq!(window_key(&ch("Q")), Some(WindowKey::Quit));
        assert_eq!(window_key(&ch("r")), Some(WindowKey::ResetView));
        assert_eq!(window_key(&ch("W")), Some(WindowKey::Wireframe));
        assert_eq!(window_key(&ch("s")), Some(WindowKey::Screenshot));
        assert_eq!(window_key(&ch("d")), None);
        assert!(screenshot_path()
            .to_string_lossy()
            .starts_with("facemirror-"));
    }
}
