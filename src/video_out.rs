//! `track --render-video`: the head rendered for every frame (optionally beside the input
//! frame with its landmarks and mesh), piped as raw RGBA into an `ffmpeg` subprocess that
//! encodes H.264 (yuv420p) at the input's frame rate into a temporary file, renamed into
//! place when the encoder finishes cleanly.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

use image::{Rgba, RgbaImage};

use crate::render::{Gpu, OrbitCamera, RenderError, SnapshotOptions, Snapshotter};
use crate::scene::HeadScene;
use crate::track::TrackResult;

/// Why the video could not be made.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    #[error("--render-video needs ffmpeg on PATH (Debian package ffmpeg): {0}")]
    NoFfmpeg(#[source] std::io::Error),
    #[error("{path}: cannot write: {source}")]
    Output {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: ffmpeg failed: {message}")]
    Encoder { path: PathBuf, message: String },
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// The even size H.264 in yuv420p wants, at least 2.
fn even(v: u32) -> u32 {
    (v & !1).max(2)
}

/// Frames in, an `.mp4` out.
pub struct VideoWriter {
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    tmp: PathBuf,
    out: PathBuf,
    pub size: (u32, u32),
    pub frames: u64,
}

impl VideoWriter {
    /// Starts ffmpeg writing `size` frames at `fps` into a temporary file beside `out`.
    pub fn start(out: &Path, size: (u32, u32), fps: f64) -> Result<Self, VideoError> {
        let name = out
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "video".into());
        let tmp = out.with_file_name(format!(".{name}.partial"));
        // Fail now, with our own message, where the file cannot be made at all.
        std::fs::File::create(&tmp).map_err(|source| VideoError::Output {
            path: out.to_path_buf(),
            source,
        })?;
        let spawned = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-y", "-f", "rawvideo"])
            .args(["-pix_fmt", "rgba", "-video_size"])
            .arg(format!("{}x{}", size.0, size.1))
            .arg("-framerate")
            .arg(format!("{fps}"))
            .args([
                "-i", "pipe:0", "-c:v", "libx264", "-preset", "veryfast", "-crf", "18",
            ])
            .args([
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
                "-f",
                "mp4",
            ])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(VideoError::NoFfmpeg(e));
            }
        };
        let stdin = child.stdin.take();
        Ok(VideoWriter {
            child: Some(child),
            stdin,
            tmp,
            out: out.to_path_buf(),
            size,
            frames: 0,
        })
    }

    /// Hands one frame (of [`Self::size`]) to the encoder.
    pub fn push(&mut self, frame: &RgbaImage) -> Result<(), VideoError> {
        debug_assert_eq!(frame.dimensions(), self.size);
        let stdin = self.stdin.as_mut().expect("open until finish");
        if stdin.write_all(frame.as_raw()).is_err() {
            // The encoder went away: its own words say why.
            return Err(self.failure());
        }
        self.frames += 1;
        Ok(())
    }

    fn failure(&mut self) -> VideoError {
        self.stdin = None;
        let message = self
            .child
            .take()
            .and_then(|c| c.wait_with_output().ok())
            .map(|o| {
                String::from_utf8_lossy(&o.stderr)
                    .trim()
                    .replace('\n', "; ")
            })
            .unwrap_or_default();
        let _ = std::fs::remove_file(&self.tmp);
        VideoError::Encoder {
            path: self.out.clone(),
            message,
        }
    }

    /// Closes the stream, waits for the encoder and moves the file into place.
    pub fn finish(mut self) -> Result<u64, VideoError> {
        self.stdin = None;
        let Some(child) = self.child.take() else {
            return Err(self.failure());
        };
        let output = child
            .wait_with_output()
            .map_err(|source| VideoError::Output {
                path: self.out.clone(),
                source,
            })?;
        if !output.status.success() {
            self.child = None;
            let _ = std::fs::remove_file(&self.tmp);
            return Err(VideoError::Encoder {
                path: self.out.clone(),
                message: String::from_utf8_lossy(&output.stderr)
                    .trim()
                    .replace('\n', "; "),
            });
        }
        std::fs::rename(&self.tmp, &self.out).map_err(|source| VideoError::Output {
            path: self.out.clone(),
            source,
        })?;
        Ok(self.frames)
    }
}

impl Drop for VideoWriter {
    /// A writer dropped before [`VideoWriter::finish`] leaves nothing behind.
    fn drop(&mut self) {
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Makes each video frame: the head, and with `side_by_side` the input frame (scaled to
/// the head's height) with the landmarks and the projected mesh on its left.
pub struct FrameComposer {
    snapshotter: Snapshotter,
    basis: crate::candide::DeformBasis,
    triangles: Vec<[u32; 3]>,
    head_side: u32,
    /// The input frame's width once scaled to the head's height (0 without it).
    input_width: u32,
    gpu: Gpu,
}

impl FrameComposer {
    /// For frames of `input` size: the head is a square of the input's height (at least
    /// 480 pixels).
    pub fn new(
        scene: &HeadScene,
        input: (u32, u32),
        side_by_side: bool,
    ) -> Result<Self, VideoError> {
        let head_side = even(input.1.max(480));
        let input_width = if side_by_side {
            even((input.0 as f64 * head_side as f64 / input.1.max(1) as f64).round() as u32)
        } else {
            0
        };
        let gpu = Gpu::headless()?;
        let options = SnapshotOptions {
            width: head_side,
            height: head_side,
            ..Default::default()
        };
        let snapshotter = Snapshotter::new(&gpu, scene, options)?;
        Ok(FrameComposer {
            snapshotter,
            basis: crate::candide::DeformBasis::from_model(&scene.model),
            triangles: scene.model.faces.clone(),
            head_side,
            input_width,
            gpu,
        })
    }

    pub fn size(&self) -> (u32, u32) {
        (self.input_width + self.head_side, self.head_side)
    }

    /// One video frame for `frame` and its result.
    pub fn compose(
        &self,
        frame: &image::RgbImage,
        result: &TrackResult,
    ) -> Result<RgbaImage, VideoError> {
        let head = self
            .snapshotter
            .frame(&self.gpu, &result.params, &OrbitCamera::default())?;
        if self.input_width == 0 {
            return Ok(head);
        }
        let mut left = frame.clone();
        if !result.points.is_empty() {
            let mesh = crate::fit::project_vertices(&self.basis, &result.params);
            crate::draw::fit_overlay(&mut left, &self.triangles, &mesh, &[], &result.points);
        }
        let left = image::imageops::resize(
            &left,
            self.input_width,
            self.head_side,
            image::imageops::FilterType::Triangle,
        );
        let (w, h) = self.size();
        let mut out = RgbaImage::from_pixel(w, h, Rgba([0, 0, 0, 255]));
        for (x, y, p) in left.enumerate_pixels() {
            out.put_pixel(x, y, Rgba([p[0], p[1], p[2], 255]));
        }
        image::imageops::overlay(&mut out, &head, self.input_width as i64, 0);
        Ok(out)
    }
}
