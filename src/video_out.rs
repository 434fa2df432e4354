//! `track --render-video`: the head rendered for every frame (optionally beside the input
//! frame with its landmarks and mesh), piped as raw RGBA frames, each at its input
//! frame's own time (a [`crate::matroska`] stream), into an `ffmpeg` subprocess that
//! encodes H.264 (yuv420p) into a temporary file, renamed into place when the encoder
//! finishes cleanly. A late first frame or a variable rate is kept as it was.

use std::io::{Read, Write};
use std::os::unix::io::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::Duration;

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
    /// What the encoder says on its standard error (the last few kilobytes).
    said: Option<std::thread::JoinHandle<String>>,
    tmp: PathBuf,
    out: PathBuf,
    pub size: (u32, u32),
    pub frames: u64,
    times: crate::matroska::RisingTimes,
}

/// How long the encoder may take a frame (or close the file) before it is given up on:
/// an encoder that stops reading would otherwise hold the run for ever.
const ENCODER_PATIENCE: Duration = Duration::from_secs(10);

impl VideoWriter {
    /// Starts ffmpeg writing frames of `size` into a temporary file beside `out`.
    pub fn start(out: &Path, size: (u32, u32)) -> Result<Self, VideoError> {
        let output_err = |source| VideoError::Output {
            path: out.to_path_buf(),
            source,
        };
        let out = crate::fileio::resolve_link(out);
        let tmp = crate::fileio::temporary_beside(&out).map_err(output_err)?;
        // Fail now, with our own message, where the file cannot be made at all.
        std::fs::File::create_new(&tmp).map_err(output_err)?;
        let spawned = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
            // The frames' own times, kept (-copyts) and not resampled to a rate.
            .args([
                "-copyts",
                "-f",
                "matroska",
                "-i",
                "pipe:0",
                "-fps_mode",
                "passthrough",
            ])
            .args(["-c:v", "libx264", "-preset", "veryfast", "-crf", "18"])
            .args([
                "-pix_fmt",
                "yuv420p",
                "-movflags",
                "+faststart",
                "-f",
                "mp4",
            ])
            .arg(crate::capture::ffmpeg_file(&tmp))
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            // Its own process group: a Ctrl-C in the terminal reaches only us, and we
            // close the video properly instead of losing it with a killed encoder.
            .process_group(0)
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                return Err(VideoError::NoFfmpeg(e));
            }
        };
        let mut stdin = child.stdin.take();
        let mut header_sent = Ok(());
        if let Some(s) = &mut stdin {
            set_nonblocking(s);
            header_sent = write_patiently(
                s,
                &crate::matroska::header(size.0, size.1),
                ENCODER_PATIENCE,
            );
        }
        let said = child.stderr.take().map(|mut e| {
            std::thread::spawn(move || {
                let mut text = Vec::new();
                let mut buf = [0u8; 4096];
                while let Ok(n) = e.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    text.extend_from_slice(&buf[..n]);
                    // Bounded: the end of what it says is what explains a failure.
                    if text.len() > 16 << 10 {
                        text.drain(..text.len() - (8 << 10));
                    }
                }
                String::from_utf8_lossy(&text).trim().replace('\n', "; ")
            })
        });
        let mut writer = VideoWriter {
            child: Some(child),
            stdin,
            said,
            tmp,
            out,
            size,
            frames: 0,
            times: Default::default(),
        };
        match header_sent {
            Ok(()) => Ok(writer),
            Err(e) => Err(writer.failure(e)),
        }
    }

    /// Hands one frame (of [`Self::size`]), shown at `time` seconds, to the encoder.
    pub fn push(&mut self, frame: &RgbaImage, time: f64) -> Result<(), VideoError> {
        debug_assert_eq!(frame.dimensions(), self.size);
        let time_us = self.times.next(time);
        let stdin = self.stdin.as_mut().expect("open until finish");
        let head = crate::matroska::frame_head(time_us, frame.as_raw().len());
        let sent = write_patiently(stdin, &head, ENCODER_PATIENCE)
            .and_then(|_| write_patiently(stdin, frame.as_raw(), ENCODER_PATIENCE));
        if let Err(e) = sent {
            return Err(self.failure(e));
        }
        self.frames += 1;
        Ok(())
    }

    /// What the encoder said on its standard error, once it has closed it.
    fn said(&mut self) -> String {
        self.said
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }

    /// The encoder failed or stopped: it is ended, its temporary removed, and its own
    /// words (or what went wrong with it) say why.
    fn failure(&mut self, e: std::io::Error) -> VideoError {
        self.stdin = None;
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let _ = std::fs::remove_file(&self.tmp);
        let said = self.said();
        let message = match e.kind() {
            std::io::ErrorKind::TimedOut => e.to_string(),
            _ if !said.is_empty() => said,
            _ => e.to_string(),
        };
        VideoError::Encoder {
            path: self.out.clone(),
            message,
        }
    }

    /// Closes the stream, waits for the encoder and moves the file into place.
    pub fn finish(mut self) -> Result<u64, VideoError> {
        self.stdin = None;
        let Some(mut child) = self.child.take() else {
            return Err(self.failure(std::io::Error::other("the encoder is gone")));
        };
        let status = wait_patiently(&mut child, ENCODER_PATIENCE * 3);
        let status = match status {
            Ok(s) => s,
            Err(e) => {
                self.child = Some(child);
                return Err(self.failure(e));
            }
        };
        let said = self.said();
        if !status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(VideoError::Encoder {
                path: self.out.clone(),
                message: if said.is_empty() {
                    format!("it ended with {status}")
                } else {
                    said
                },
            });
        }
        if let Err(source) = crate::fileio::replace_regular(&self.tmp, &self.out) {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(VideoError::Output {
                path: self.out.clone(),
                source,
            });
        }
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

fn set_nonblocking(stdin: &ChildStdin) {
    let fd = stdin.as_raw_fd();
    // SAFETY: fcntl on the pipe this writer owns, adding one flag to those it has.
    unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK);
        }
    }
}

/// Writes all of `bytes` to a non-blocking pipe, waiting for room at most `patience` at
/// a time: a reader that takes nothing for that long is an error, not a hang.
fn write_patiently(
    pipe: &mut ChildStdin,
    mut bytes: &[u8],
    patience: Duration,
) -> std::io::Result<()> {
    use std::io::ErrorKind;
    while !bytes.is_empty() {
        match pipe.write(bytes) {
            Ok(0) => return Err(ErrorKind::WriteZero.into()),
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                let mut fd = libc::pollfd {
                    fd: pipe.as_raw_fd(),
                    events: libc::POLLOUT,
                    revents: 0,
                };
                // SAFETY: one pollfd, alive for the call.
                let ready = unsafe { libc::poll(&mut fd, 1, patience.as_millis() as i32) };
                if ready == 0 {
                    return Err(std::io::Error::new(
                        ErrorKind::TimedOut,
                        format!(
                            "it took no frame for {} s (stopped or stuck); the video is not written",
                            patience.as_secs()
                        ),
                    ));
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// Waits for the child to exit, at most `patience`.
fn wait_patiently(
    child: &mut Child,
    patience: Duration,
) -> std::io::Result<std::process::ExitStatus> {
    let until = std::time::Instant::now() + patience;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(status);
        }
        if std::time::Instant::now() > until {
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!(
                    "it did not finish the file within {} s of its last frame",
                    patience.as_secs()
                ),
            ));
        }
        // The encoder flushes its last frames: a few tens of milliseconds.
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The largest video made: 4096 × 2160, what H.264 decoders everywhere play (level 5.1)
/// and within every adapter's image and read-back limits.
pub const MAX_VIDEO_SIZE: (u32, u32) = (4096, 2160);

/// The head's square side and the scaled input's width (0 without `side_by_side`) for
/// input frames of `input` size: the input's height, at least 480, made smaller where
/// the frame would pass [`MAX_VIDEO_SIZE`].
///
/// ```
/// use facemirror::video_out::video_layout;
/// assert_eq!(video_layout((640, 480), true), (480, 640));
/// assert_eq!(video_layout((400, 300), false), (480, 0));
/// assert_eq!(video_layout((1200, 9000), false), (2160, 0));
/// let (head, input) = video_layout((8000, 1000), true);
/// assert!(head + input <= 4096 && head % 2 == 0 && input % 2 == 0);
/// ```
pub fn video_layout(input: (u32, u32), side_by_side: bool) -> (u32, u32) {
    let aspect = input.0.max(1) as f64 / input.1.max(1) as f64;
    let mut side = input.1.max(480).min(MAX_VIDEO_SIZE.1) as f64;
    if side_by_side && side * (1.0 + aspect) > MAX_VIDEO_SIZE.0 as f64 {
        side = MAX_VIDEO_SIZE.0 as f64 / (1.0 + aspect);
    }
    let head_side = even(side.floor() as u32);
    let input_width = if side_by_side {
        even((aspect * head_side as f64).floor() as u32)
    } else {
        0
    };
    (head_side, input_width)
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
        let (head_side, input_width) = video_layout(input, side_by_side);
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
