//! Frame sources behind one trait: a webcam (nokhwa), a video file (decoded by Debian's
//! `ffmpeg` in a subprocess) and a folder of images (sorted by name).
//!
//! Frames are handed on as the camera sees them, not mirrored: mirroring is for display
//! only, so every tracker coordinate is in the input frame's own pixels.

mod camera;
mod folder;
mod video;

use std::path::{Path, PathBuf};

use image::RgbImage;

pub use camera::{list_cameras, CameraInfo, CameraRequest, Webcam};
pub use folder::ImageFolder;
pub use video::{ffmpeg_file, VideoFile};

/// Why frames could not be had.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("{path}: {message}")]
    Source { path: PathBuf, message: String },
    #[error("camera {index}: {message}")]
    Camera { index: u32, message: String },
    #[error(transparent)]
    Frame(#[from] crate::imageio::ImageLoadError),
}

/// One captured frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub index: u64,
    /// When the frame is shown, in seconds: a video's own presentation time (its first
    /// frame need not be at 0), a folder's index / rate, a camera's time since it opened.
    pub timestamp: f64,
    pub image: RgbImage,
    /// Where it came from (a file name for a folder, the device for a camera).
    pub name: String,
}

/// Something that yields frames in order.
pub trait FrameSource {
    /// The next frame, `None` at the end; an unreadable frame is an error for that frame.
    fn next_frame(&mut self) -> Option<Result<Frame, CaptureError>>;
    /// How many frames there are, if known.
    fn len_hint(&self) -> Option<usize>;
    /// The rate frames should be played at; `None` for a live source, which paces itself.
    fn fps(&self) -> Option<f64>;
    /// A short description for messages.
    fn describe(&self) -> String;
}

/// Opens a file input: a folder of images (played at `fps`) or a video file.
pub fn open_input(path: &Path, fps: f64) -> Result<Box<dyn FrameSource + Send>, CaptureError> {
    if path.is_dir() {
        Ok(Box::new(ImageFolder::open(path, fps)?))
    } else {
        // ffmpeg would wait forever on a FIFO and read a device without end.
        if path.exists() {
            crate::fileio::check_regular(path, u64::MAX).map_err(|e| CaptureError::Source {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        }
        Ok(Box::new(VideoFile::open(path)?))
    }
}
