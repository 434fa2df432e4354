//! A video file as a frame source: `ffprobe` reads the stream's size and rate, and an
//! `ffmpeg` subprocess decodes it to raw RGB24 on its standard output, one
//! `width × height × 3`-byte frame after another.

use std::io::{ErrorKind, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};

use image::RgbImage;

use super::{CaptureError, Frame, FrameSource};

/// A video decoded by `ffmpeg`.
pub struct VideoFile {
    path: PathBuf,
    width: u32,
    height: u32,
    fps: f64,
    frames: Option<usize>,
    child: Child,
    stdout: ChildStdout,
    next: u64,
    done: bool,
}

fn tool_missing(path: &Path, tool: &str) -> CaptureError {
    CaptureError::Source {
        path: path.to_path_buf(),
        message: format!(
            "cannot decode video: `{tool}` is not installed (Debian: apt install ffmpeg)"
        ),
    }
}

/// Parses `ffprobe -of default=noprint_wrappers=1` output of width, height, rate, frames.
fn parse_probe(text: &str) -> Option<(u32, u32, f64, Option<usize>)> {
    let mut width = None;
    let mut height = None;
    let mut fps = None;
    let mut frames = None;
    for line in text.lines() {
        let Some((key, value)) = line.trim().split_once('=') else {
            continue;
        };
        match key {
            "width" => width = value.parse().ok(),
            "height" => height = value.parse().ok(),
            "avg_frame_rate" | "r_frame_rate" if fps.is_none() => {
                let (n, d) = value.split_once('/').unwrap_or((value, "1"));
                let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
                if n > 0.0 && d > 0.0 {
                    fps = Some(n / d);
                }
            }
            "nb_frames" => frames = value.parse().ok(),
            _ => {}
        }
    }
    let (w, h): (u32, u32) = (width?, height?);
    (w > 0 && h > 0).then_some((w, h, fps.unwrap_or(30.0), frames))
}

impl VideoFile {
    pub fn open(path: &Path) -> Result<VideoFile, CaptureError> {
        let err = |message: String| CaptureError::Source {
            path: path.to_path_buf(),
            message,
        };
        if !path.exists() {
            return Err(err("no such file or folder".into()));
        }
        let probe = Command::new("ffprobe")
            .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
            .arg("stream=width,height,avg_frame_rate,r_frame_rate,nb_frames")
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .map_err(|e| match e.kind() {
                ErrorKind::NotFound => tool_missing(path, "ffprobe"),
                _ => err(format!("cannot run ffprobe: {e}")),
            })?;
        let stderr = String::from_utf8_lossy(&probe.stderr);
        let first_error = stderr.lines().next().unwrap_or("").trim().to_string();
        if !probe.status.success() {
            return Err(err(format!("not a readable video ({first_error})")));
        }
        let Some((width, height, fps, frames)) =
            parse_probe(&String::from_utf8_lossy(&probe.stdout))
        else {
            return Err(err("not a video: it holds no video stream".into()));
        };
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-i"])
            .arg(path)
            .args(["-map", "0:v:0", "-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| match e.kind() {
                ErrorKind::NotFound => tool_missing(path, "ffmpeg"),
                _ => err(format!("cannot run ffmpeg: {e}")),
            })?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| err("ffmpeg gave no output pipe".into()))?;
        Ok(VideoFile {
            path: path.to_path_buf(),
            width,
            height,
            fps,
            frames,
            child,
            stdout,
            next: 0,
            done: false,
        })
    }
}

impl FrameSource for VideoFile {
    fn next_frame(&mut self) -> Option<Result<Frame, CaptureError>> {
        if self.done {
            return None;
        }
        let mut buf = vec![0u8; self.width as usize * self.height as usize * 3];
        let mut filled = 0;
        while filled < buf.len() {
            match self.stdout.read(&mut buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    self.done = true;
                    return Some(Err(CaptureError::Source {
                        path: self.path.clone(),
                        message: format!("reading ffmpeg's output failed: {e}"),
                    }));
                }
            }
        }
        if filled < buf.len() {
            self.done = true;
            let status = self.child.wait().ok();
            if filled == 0 && self.next > 0 && status.is_some_and(|s| s.success()) {
                return None;
            }
            return Some(Err(CaptureError::Source {
                path: self.path.clone(),
                message: if self.next == 0 {
                    "ffmpeg decoded no frame (a corrupt or unsupported video)".into()
                } else {
                    format!("the video breaks off after frame {}", self.next)
                },
            }));
        }
        let index = self.next;
        self.next += 1;
        let image = RgbImage::from_raw(self.width, self.height, buf)?;
        Some(Ok(Frame {
            index,
            timestamp: index as f64 / self.fps,
            image,
            name: format!("{}#{index}", self.path.display()),
        }))
    }

    fn len_hint(&self) -> Option<usize> {
        self.frames
    }

    fn fps(&self) -> Option<f64> {
        Some(self.fps)
    }

    fn describe(&self) -> String {
        format!(
            "{} ({}x{}, {:.2} fps)",
            self.path.display(),
            self.width,
            self.height,
            self.fps
        )
    }
}

impl Drop for VideoFile {
    fn drop(&mut self) {
        // Stopping early: don't leave ffmpeg writing into a pipe nobody reads.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::parse_probe;

    #[test]
    fn probe_output_gives_size_rate_and_count() {
        let text = "width=640\nheight=480\nr_frame_rate=30000/1001\navg_frame_rate=30000/1001\nnb_frames=90\n";
        let (w, h, fps, n) = parse_probe(text).unwrap();
        assert_eq!((w, h, n), (640, 480, Some(90)));
        assert!((fps - 29.97).abs() < 0.01);
        assert_eq!(parse_probe("width=640\n"), None);
        assert_eq!(parse_probe("width=0\nheight=10\n"), None);
        let (_, _, fps, n) =
            parse_probe("width=2\nheight=2\nr_frame_rate=0/0\nnb_frames=N/A").unwrap();
        assert_eq!((fps, n), (30.0, None));
    }
}
