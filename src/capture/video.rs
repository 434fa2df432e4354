//! A video file as a frame source: `ffprobe` reads the stream's size and rate, and an
//! `ffmpeg` subprocess decodes it frame for frame as stored (no rate conversion) to raw
//! RGB24 on its standard output, one `width × height × 3`-byte frame after another, and
//! lists each frame's presentation time on its standard error (a `framecrc` line).
//!
//! Asked for a constant rate, ffmpeg would pad a clip whose first frame comes late with
//! copies of it and duplicate or drop the frames of a variable-rate clip, so the rows of
//! `track` would not be the video's frames.

use std::io::{BufRead, BufReader, ErrorKind, Read};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStderr, ChildStdout, Command, Stdio};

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
    times: FrameTimes,
    next: u64,
    done: bool,
}

/// The `framecrc` listing ffmpeg writes beside the frames: a `#tb 0: num/den` line, then
/// `0, dts, pts, duration, size, crc` per frame; any other line is ffmpeg's own message.
/// A thread reads it, so ffmpeg never waits on its error pipe while the frames are read,
/// and a frame whose line does not come (the two outputs disagree) is not waited for
/// without end.
struct FrameTimes {
    events: std::sync::mpsc::Receiver<TimeEvent>,
    /// The last message that was no time, for an error message.
    message: String,
    /// A line did not come in time: later frames are not waited for either.
    stalled: bool,
}

enum TimeEvent {
    /// A frame's presentation time in seconds (`None`: the stream has none).
    Frame(Option<f64>),
    Message(String),
}

/// How long a frame's time line may lag behind the frame.
const TIME_LINE_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

impl FrameTimes {
    fn start(stderr: ChildStderr) -> FrameTimes {
        // Bounded: the lines come with the frames, one per frame.
        let (tx, events) = std::sync::mpsc::sync_channel(1024);
        std::thread::spawn(move || {
            let mut time_base = None;
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let event = match parse_time_line(line.trim()) {
                    TimeLine::TimeBase(tb) => {
                        time_base = Some(tb);
                        continue;
                    }
                    TimeLine::Frame(pts) => {
                        TimeEvent::Frame(pts.zip(time_base).map(|(p, tb)| p as f64 * tb))
                    }
                    TimeLine::Other if line.starts_with('#') || line.trim().is_empty() => continue,
                    TimeLine::Other => TimeEvent::Message(line.trim().to_string()),
                };
                if tx.send(event).is_err() {
                    return;
                }
            }
        });
        FrameTimes {
            events,
            message: String::new(),
            stalled: false,
        }
    }

    /// The next frame's presentation time in seconds, `None` when ffmpeg gave none.
    fn next_pts(&mut self) -> Option<f64> {
        let wait = if self.stalled {
            std::time::Duration::ZERO
        } else {
            TIME_LINE_WAIT
        };
        loop {
            match self.events.recv_timeout(wait) {
                Ok(TimeEvent::Frame(t)) => return t,
                Ok(TimeEvent::Message(m)) => self.message = m,
                Err(_) => {
                    self.stalled = true;
                    return None;
                }
            }
        }
    }

    /// What ffmpeg said last, for a message about a failed decode (it has ended).
    fn rest_message(&mut self) -> String {
        while let Ok(e) = self.events.recv_timeout(TIME_LINE_WAIT) {
            if let TimeEvent::Message(m) = e {
                self.message = m;
            }
        }
        std::mem::take(&mut self.message)
    }
}

#[derive(Debug, PartialEq)]
enum TimeLine {
    TimeBase(f64),
    /// A frame's pts in time-base units (`None`: the stream has none).
    Frame(Option<i64>),
    Other,
}

fn parse_time_line(line: &str) -> TimeLine {
    if let Some(tb) = line.strip_prefix("#tb 0:") {
        let (n, d) = tb.trim().split_once('/').unwrap_or((tb.trim(), "1"));
        return match (n.parse::<f64>(), d.parse::<f64>()) {
            (Ok(n), Ok(d)) if n > 0.0 && d > 0.0 => TimeLine::TimeBase(n / d),
            _ => TimeLine::Other,
        };
    }
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    match fields.as_slice() {
        ["0", dts, pts, _, _, crc] if crc.starts_with("0x") && dts.parse::<i64>().is_ok() => {
            // No pts is written as the smallest i64.
            TimeLine::Frame(pts.parse::<i64>().ok().filter(|&p| p != i64::MIN))
        }
        _ => TimeLine::Other,
    }
}

/// A path as ffmpeg's `file:` protocol, so that a name with a colon
/// (`take-10:30.mp4`) is not read as a protocol.
pub fn ffmpeg_file(path: &Path) -> std::ffi::OsString {
    let mut arg = std::ffi::OsString::from("file:");
    arg.push(path.as_os_str());
    arg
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
            .arg(ffmpeg_file(path))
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
        // `-copyts` keeps the stored times (ffmpeg would start them at 0), passthrough
        // gives each stored frame once; the second output lists their times, flushed
        // per frame so that each frame's line is there when the frame is.
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-nostdin", "-copyts", "-i"])
            .arg(ffmpeg_file(path))
            .args(["-map", "0:v:0", "-fps_mode", "passthrough"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
            .args([
                "-map",
                "0:v:0",
                "-fps_mode",
                "passthrough",
                "-enc_time_base",
                "-1",
            ])
            .args(["-c:v", "wrapped_avframe", "-flush_packets", "1"])
            .args(["-f", "framecrc", "pipe:2"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Its own process group: a Ctrl-C in the terminal is ours to handle, and a
            // decoder that got it too would end the input early.
            .process_group(0)
            .spawn()
            .map_err(|e| match e.kind() {
                ErrorKind::NotFound => tool_missing(path, "ffmpeg"),
                _ => err(format!("cannot run ffmpeg: {e}")),
            })?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| err("ffmpeg gave no output pipe".into()))?;
        let stderr = child
            .stderr
            .take()
            .ok_or_else(|| err("ffmpeg gave no error pipe".into()))?;
        let times = FrameTimes::start(stderr);
        Ok(VideoFile {
            path: path.to_path_buf(),
            width,
            height,
            fps,
            frames,
            child,
            stdout,
            times,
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
            let said = self.times.rest_message();
            let status = self.child.wait().ok();
            if filled == 0 && self.next > 0 && status.is_some_and(|s| s.success()) {
                return None;
            }
            let why = if said.is_empty() {
                String::new()
            } else {
                format!(": {said}")
            };
            return Some(Err(CaptureError::Source {
                path: self.path.clone(),
                message: if self.next == 0 {
                    format!("ffmpeg decoded no frame (a corrupt or unsupported video){why}")
                } else {
                    format!("the video breaks off after frame {}{why}", self.next)
                },
            }));
        }
        let index = self.next;
        self.next += 1;
        let image = RgbImage::from_raw(self.width, self.height, buf)?;
        // A stream without times (a raw H.264 file) is timed by its nominal rate.
        let timestamp = self.times.next_pts().unwrap_or(index as f64 / self.fps);
        Some(Ok(Frame {
            index,
            timestamp,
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
    use super::{parse_probe, parse_time_line, TimeLine};

    #[test]
    fn framecrc_lines_give_the_time_base_and_each_frames_pts() {
        assert_eq!(
            parse_time_line("#tb 0: 1/12800"),
            TimeLine::TimeBase(1.0 / 12800.0)
        );
        assert_eq!(
            parse_time_line("0,      10880,      10880,      512,      472, 0x256614b6"),
            TimeLine::Frame(Some(10880))
        );
        assert_eq!(
            parse_time_line("0, -9223372036854775808, -9223372036854775808, 1, 472, 0x1"),
            TimeLine::Frame(None)
        );
        assert_eq!(parse_time_line("#software: Lavf59.27.100"), TimeLine::Other);
        assert_eq!(
            parse_time_line("[h264 @ 0x55] error while decoding MB 3 4, bytestream -5"),
            TimeLine::Other
        );
        assert_eq!(parse_time_line("#tb 0: 0/0"), TimeLine::Other);
    }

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
