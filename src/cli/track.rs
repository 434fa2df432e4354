//! `facemirror track`: the whole pipeline on a folder of frames, without a window —
//! an OpenFace-style CSV (or JSON lines) of per-frame parameters and landmarks, and
//! rendered head screenshots.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

use facemirror::capture::{open_input, CaptureError, FrameSource};
use facemirror::data::DataDirs;
use facemirror::detect::to_gray;
use facemirror::fit::{CandideFitter, FitSettings};
use facemirror::outputs::{OutputPlan, Special};
use facemirror::scene::HeadScene;
use facemirror::track::Tracker;

use super::track_out::{Finished, FrameDone, Outputs};

#[derive(Debug, Clone, clap::Args)]
pub struct TrackArgs {
    /// A video file (decoded by ffmpeg) or a folder of frames (JPEG/PNG, sorted by name).
    #[arg(long, value_name = "VIDEO|DIR")]
    pub input: PathBuf,
    /// Output file (default, or `-`: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// One JSON object per frame (with stage timings and the state) instead of CSV.
    #[arg(long)]
    pub json: bool,
    /// Write rendered head PNGs into this folder…
    #[arg(long, value_name = "DIR")]
    pub screenshots: Option<PathBuf>,
    /// …every N frames.
    #[arg(long, default_value_t = 30, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
    /// Estimate the SUs from the first N tracked neutral frames (mouth closed, eyes open)
    /// and hold them, as the window does, so the file shows what the window would (0:
    /// every frame fits its own SUs).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub calibrate: usize,
    /// Frame rate of a folder's frames (for timestamps and smoothing; a video has its own).
    #[arg(long, default_value_t = 30.0, value_parser = crate::cli::parse_fps)]
    pub fps: f64,
    /// No One-Euro smoothing of the landmarks (the parameters are fitted to them).
    #[arg(long)]
    pub no_smoothing: bool,
    /// Render the head for every frame into a video (H.264 by ffmpeg, at the input frames' times).
    #[arg(long, value_name = "FILE.mp4")]
    pub render_video: Option<PathBuf>,
    /// In --render-video, the input frame with its landmarks and mesh beside the head.
    #[arg(long, requires = "render_video")]
    pub side_by_side: bool,
    /// Write the performance as an animated glTF (.glb or .gltf): the head with the AUs as
    /// morph targets, their weights and the head's rotation keyed at every frame.
    #[arg(long, value_name = "FILE.glb")]
    pub gltf: Option<PathBuf>,
    #[command(flatten)]
    pub subdivision: crate::cli::SubdivisionArgs,
    #[command(flatten)]
    pub search: crate::cli::SearchArgs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Sending to other programs (`--vmc`, `--osc`): frames are then sent at the
    /// video's own pace.
    #[command(flatten)]
    pub send: crate::cli::SendArgs,
}

/// Why `track` failed.
#[derive(Debug, thiserror::Error)]
pub enum TrackCmdError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Capture(#[from] CaptureError),
    #[error(transparent)]
    Landmarker(#[from] facemirror::track::LandmarkerError),
    #[error(transparent)]
    Scene(#[from] facemirror::scene::SceneError),
    #[error(transparent)]
    Render(#[from] facemirror::render::RenderError),
    #[error(transparent)]
    Output(#[from] facemirror::fileio::WriteError),
    #[error(transparent)]
    CreateFolder(#[from] facemirror::fileio::CreateFolderError),
    #[error(transparent)]
    SomeFailed(#[from] facemirror::fileio::SomeFailed),
    #[error("{path}: the video ended after {got} of the {expected} frames its header announces ({lacking} missing; the rows for the frames read are written)")]
    ShortVideo {
        path: PathBuf,
        got: usize,
        expected: usize,
        lacking: usize,
    },
    #[error(transparent)]
    Send(#[from] facemirror::send::SendError),
    #[error(transparent)]
    Gltf(#[from] facemirror::candide::GltfError),
    #[error(transparent)]
    Video(#[from] facemirror::video_out::VideoError),
    #[error("{}: not written: no face was found in any frame of {}", .output.display(), .input.display())]
    NoFace { output: PathBuf, input: PathBuf },
    #[error("{}: nothing could be sent (said above); the rows are written", .0.destination())]
    NotSent(facemirror::send::SendProblem),
    #[error("stopped by a signal after {frames} frames; written for those frames: {written}")]
    Interrupted { frames: usize, written: String },
    #[error("the reader of standard output went away after {frames} frames; written for those frames: {written}")]
    ReaderGone { frames: usize, written: String },
    #[error(transparent)]
    Outputs(#[from] facemirror::outputs::OutputError),
    #[error("{0}")]
    Useless(&'static str),
    #[error("cannot handle signals: {0}")]
    Signals(#[source] std::io::Error),
}

/// `facemirror track`.
pub fn run(args: &TrackArgs, data: &DataDirs) -> Result<(), TrackCmdError> {
    // SIGINT, SIGTERM and SIGHUP (the terminal closed) end the loop between frames, and
    // every output is finished with the frames so far; taken from the start, so that a
    // signal while the models load ends the run the same way.
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM, SIGHUP] {
        signal_hook::flag::register(signal, stop.clone()).map_err(TrackCmdError::Signals)?;
    }
    let _outputs = check_outputs(args)?;
    let mut source = open_input(&args.input, args.fps)?;
    // Only a video announces its length; a folder holds what it holds.
    let announced = if args.input.is_dir() {
        None
    } else {
        source.len_hint()
    };
    let mut scene = HeadScene::load(data, None, None)?;
    if args.screenshots.is_some() || args.render_video.is_some() || args.gltf.is_some() {
        scene = scene.subdivided(args.subdivision.levels());
    }
    let model = &scene.model;
    let landmarker = args.search.landmarker()?;
    let fitter = CandideFitter::new(model, FitSettings::new(model));
    let settings = args.search.settings(!args.no_smoothing, args.calibrate);
    let mut tracker = Tracker::new(&landmarker, &fitter, model.neutral_params(), settings);
    let mut outputs = Outputs::open(args, &scene)?;
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(source.len_hint().unwrap_or(0) as u64)
    };
    let run = track_frames(
        &mut *source,
        &mut tracker,
        &scene,
        &mut outputs,
        &stop,
        &bar,
    )?;
    bar.finish_and_clear();
    let finished = outputs.finish(&scene, &tracker, run.tracked, &args.input, run.reader_gone);
    conclude(
        args,
        &run,
        finished,
        stop.load(Ordering::Relaxed),
        announced,
    )
}

/// What the loop over the frames saw.
struct FramesRun {
    total: usize,
    failed: usize,
    tracked: usize,
    /// The reader of the rows on standard output went away.
    reader_gone: bool,
}

/// Tracks every frame (until the end, a signal, or the rows' reader leaving) and hands
/// each to the outputs.
fn track_frames(
    source: &mut (dyn FrameSource + Send),
    tracker: &mut Tracker,
    scene: &HeadScene,
    outputs: &mut Outputs,
    stop: &AtomicBool,
    bar: &indicatif::ProgressBar,
) -> Result<FramesRun, TrackCmdError> {
    let mut run = FramesRun {
        total: 0,
        failed: 0,
        tracked: 0,
        reader_gone: false,
    };
    while let Some(frame) = source.next_frame() {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        run.total += 1;
        bar.inc(1);
        let frame = match frame {
            Ok(f) => f,
            Err(e) => {
                bar.suspend(|| eprintln!("facemirror: {}", facemirror::fileio::error_line(&e)));
                run.failed += 1;
                continue;
            }
        };
        let result = tracker.process(&to_gray(&frame.image), frame.index, frame.timestamp);
        run.tracked += result.success as usize;
        let done = FrameDone {
            frame: &frame,
            result: &result,
            calibrated: tracker.calibrated,
        };
        match outputs.frame(scene, &done, stop, bar) {
            Ok(()) => {}
            // The reader of standard output went away (`| head`): the other outputs
            // are finished with the frames it got.
            Err(e) if facemirror::fileio::is_closed_pipe(&e) => {
                run.reader_gone = true;
                run.total -= 1;
                break;
            }
            Err(e) => return Err(e),
        }
    }
    Ok(run)
}

/// The run's ending: what was written, and the first thing that went wrong.
fn conclude(
    args: &TrackArgs,
    run: &FramesRun,
    finished: Finished,
    stopped: bool,
    announced: Option<usize>,
) -> Result<(), TrackCmdError> {
    let Finished {
        written,
        first_error,
        send_stopped,
    } = finished;
    if stopped {
        if let Some(e) = first_error {
            eprintln!("facemirror: error: {}", facemirror::fileio::error_line(&e));
        }
        let what = match written.is_empty() {
            true => "the rows on standard output".to_string(),
            false => written.join(", "),
        };
        return Err(TrackCmdError::Interrupted {
            frames: run.total,
            written: what,
        });
    }
    if let Some(e) = first_error {
        return Err(e);
    }
    if run.reader_gone {
        // Quiet, as any command whose reader leaves, unless other outputs were cut short.
        return match written.is_empty() {
            true => Ok(()),
            false => Err(TrackCmdError::ReaderGone {
                frames: run.total,
                written: written.join(", "),
            }),
        };
    }
    if run.failed > 0 {
        return Err(TrackCmdError::SomeFailed(facemirror::fileio::SomeFailed {
            failed: run.failed,
            total: run.total,
            what: "frames",
        }));
    }
    if let Some(p) = send_stopped {
        return Err(TrackCmdError::NotSent(p));
    }
    if let Some(expected) = announced {
        let lacking = expected.saturating_sub(run.total);
        // Containers round their frame count; a frame or two short is not a cut.
        if lacking > 2 && lacking * 100 > expected {
            return Err(TrackCmdError::ShortVideo {
                path: args.input.clone(),
                got: run.total,
                expected,
                lacking,
            });
        }
    }
    Ok(())
}

/// Every output path of the run, checked before any work (see [`facemirror::outputs`]),
/// and the options that do nothing without another.
fn check_outputs(args: &TrackArgs) -> Result<facemirror::outputs::CheckedOutputs, TrackCmdError> {
    if args.send.vmc.is_none() && args.send.blendshapes.is_some() {
        return Err(TrackCmdError::Useless(
            "--blendshapes chooses what --vmc sends; add --vmc [HOST:]PORT or leave it out",
        ));
    }
    let mut plan = OutputPlan::default();
    plan.input(&args.input);
    if let Some(m) = &args.search.model {
        plan.input(m);
    }
    if let Some(p) = &args.out {
        plan.file_or_stdout("--out", p, &[]);
    }
    if let Some(p) = &args.render_video {
        plan.file(
            "--render-video",
            p,
            &["mp4"],
            Special::Refuse(
                "an .mp4 is finished by seeking back to its start: name a regular file",
            ),
        );
    }
    if let Some(p) = &args.gltf {
        plan.file("--gltf", p, &["glb", "gltf"], gltf_special(p));
    }
    if let Some(d) = &args.screenshots {
        plan.folder("--screenshots", d);
    }
    Ok(plan.check()?)
}

/// A `.glb` is one stream and can be written through a device; a `.gltf` is two files.
pub fn gltf_special(path: &std::path::Path) -> Special {
    if facemirror::outputs::has_extension(path, "gltf") {
        Special::Refuse("a .gltf is written with a .bin beside it: use .glb to write through it")
    } else {
        Special::WriteThrough
    }
}
