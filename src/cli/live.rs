//! `facemirror live`: the live mirror's arguments, turned into [`LiveOptions`].

use std::path::PathBuf;

use facemirror::app::{LiveOptions, Quality};

use super::{parse_fps, parse_seconds, parse_size, LookArgs, SendArgs};

/// Options of the live window.
#[derive(Debug, Clone, clap::Args)]
pub struct LiveArgs {
    /// Camera index (/dev/videoN); `facemirror cameras` lists them.
    #[arg(long, default_value_t = 0)]
    pub camera: u32,
    /// Camera resolution wished for (the closest it offers).
    #[arg(long, value_parser = parse_size, value_name = "WxH")]
    pub resolution: Option<(u32, u32)>,
    /// Camera frame rate wished for.
    #[arg(long)]
    pub camera_fps: Option<u32>,
    /// Use a video file or a folder of images as the camera (played in a loop).
    #[arg(long, value_name = "VIDEO|DIR")]
    pub input: Option<PathBuf>,
    /// Frame rate of an image folder given as --input.
    #[arg(long, default_value_t = 30.0, value_parser = parse_fps)]
    pub fps: f64,
    /// Landmark model: a network file (in front of the default ASM) or an ASM file alone
    /// (default: assets/cnn68.bin in front of assets/asm68.bin, and
    /// assets/cnn68_photo.bin in its place on photos).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Search the landmarks on the frame and on its mirror image and give the mean, so a
    /// mirrored face gives exactly the mirrored result (left and right units swap
    /// exactly); the landmarks cost twice as much.
    #[arg(long)]
    pub symmetric: bool,
    /// Calibrate the SUs on the first N tracked frames (0: only with the button).
    #[arg(long, default_value_t = 20)]
    pub calibrate: usize,
    /// Show the camera image and the head unmirrored.
    #[arg(long)]
    pub no_mirror: bool,
    #[command(flatten)]
    pub look: LookArgs,
    /// Quit after drawing N tracked frames (for tests and demos).
    #[arg(long, value_name = "N")]
    pub exit_after: Option<u64>,
    /// Quit after this many seconds (for tests and demos).
    #[arg(long, value_name = "SECONDS", value_parser = parse_seconds)]
    pub exit_after_seconds: Option<f64>,
    /// Save a screenshot of the window to FILE when quitting.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot_on_exit: Option<PathBuf>,
    /// Drawing quality: auto picks it for the adapter (low on a CPU adapter, raised while
    /// the frames leave room; high on a GPU).
    #[arg(long, value_enum, default_value_t = QualityArg::Auto)]
    pub quality: QualityArg,
    /// Write the run's rates, latencies and drops as JSON to FILE on quitting.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
    /// Sending to other programs (`--vmc`, `--osc`); the panel switches VMC on and off.
    #[command(flatten)]
    pub send: SendArgs,
}

/// `--quality`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum QualityArg {
    /// Low on a CPU adapter, raised while the frame budget allows; high on a GPU.
    Auto,
    /// MSAA off, the panel repainted 4×/s.
    Low,
    /// 4× MSAA, the panel repainted every frame.
    High,
}

impl LiveArgs {
    pub fn options(&self) -> LiveOptions {
        LiveOptions {
            camera: self.camera,
            resolution: self.resolution,
            camera_fps: self.camera_fps,
            input: self.input.clone(),
            fps: self.fps,
            model: self.model.clone(),
            symmetric: self.symmetric,
            calibrate: self.calibrate,
            mirror: !self.no_mirror,
            look: self.look.look(),
            exit_after: self.exit_after,
            exit_after_seconds: self.exit_after_seconds,
            screenshot_on_exit: self.screenshot_on_exit.clone(),
            quality: match self.quality {
                QualityArg::Auto => Quality::Auto,
                QualityArg::Low => Quality::Low,
                QualityArg::High => Quality::High,
            },
            stats: self.stats.clone(),
            send: self.send.options(),
        }
    }
}

/// No camera to list.
#[derive(Debug, thiserror::Error)]
pub enum CamerasError {
    #[error("no cameras found (no /dev/video* device)")]
    None,
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
}

/// `facemirror cameras`: index, name and description of each camera, one per line.
pub fn list_cameras() -> Result<(), CamerasError> {
    let cameras = facemirror::capture::list_cameras();
    if cameras.is_empty() {
        return Err(CamerasError::None);
    }
    for c in cameras {
        facemirror::say!("{}\t{}\t{}", c.index, c.name, c.description)?;
    }
    Ok(())
}
