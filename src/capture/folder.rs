//! A folder of images as a frame source, sorted by name and played at a fixed rate.

use std::path::{Path, PathBuf};

use super::{CaptureError, Frame, FrameSource};
use crate::imageio::{list_images, load_rgb};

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
            return Err(err("not a folder of images".into()));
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
                .map_err(CaptureError::Frame),
        )
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }

    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }

    fn describe(&self) -> String {
        format!("{} ({} images)", self.dir.display(), self.files.len())
    }
}
