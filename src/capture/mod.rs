//! Frame sources behind one trait. So far: a folder of images (sorted by name), played
//! at a fixed frame rate.

use std::path::{Path, PathBuf};

use image::RgbImage;

use crate::imageio::{list_images, load_rgb};

/// Why frames could not be had.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    #[error("{path}: {message}")]
    Source { path: PathBuf, message: String },
}

/// One captured frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub index: u64,
    /// Seconds since the first frame.
    pub timestamp: f64,
    pub image: RgbImage,
    /// Where it came from (a file name for a folder).
    pub name: String,
}

/// Something that yields frames in order.
pub trait FrameSource {
    /// The next frame, `None` at the end; an unreadable frame is an error for that frame.
    fn next_frame(&mut self) -> Option<Result<Frame, CaptureError>>;
    /// How many frames there are, if known.
    fn len_hint(&self) -> Option<usize>;
    /// A short description for messages.
    fn describe(&self) -> String;
}

/// A folder of JPEG/PNG images, sorted by file name.
pub struct ImageFolder {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    fps: f64,
}

impl ImageFolder {
    pub fn open(dir: &Path, fps: f64) -> Result<ImageFolder, CaptureError> {
        let err = |message: String| CaptureError::Source {
            path: dir.to_path_buf(),
            message,
        };
        if !dir.exists() {
            return Err(err("no such file or folder".into()));
        }
        if !dir.is_dir() {
            return Err(err(
                "not a folder of images (video files are not supported yet)".into(),
            ));
        }
        let files = list_images(dir).map_err(|e| err(e.to_string()))?;
        if files.is_empty() {
            return Err(err("the folder holds no JPEG or PNG images".into()));
        }
        Ok(ImageFolder {
            dir: dir.to_path_buf(),
            files,
            next: 0,
            fps: fps.max(1e-3),
        })
    }
}

impl FrameSource for ImageFolder {
    fn next_frame(&mut self) -> Option<Result<Frame, CaptureError>> {
        let path = self.files.get(self.next)?.clone();
        let index = self.next as u64;
        self.next += 1;
        Some(
            load_rgb(&path)
                .map(|image| Frame {
                    index,
                    timestamp: index as f64 / self.fps,
                    image,
                    name: path.display().to_string(),
                })
                .map_err(|e| CaptureError::Source {
                    path: path.clone(),
                    message: e.message,
                }),
        )
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }

    fn describe(&self) -> String {
        format!("{} ({} images)", self.dir.display(), self.files.len())
    }
}
