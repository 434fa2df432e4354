//! The `facemirror` program: the `Cli` command enum and its dispatch; each command's
//! arguments and glue are in `cli/`.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use facemirror::data::DataDirs;

/// facemirror: mirror a face onto a textured 3-D CANDIDE-3 head.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// Folder holding the third-party data (candide3/, faces68/, photos/).
    #[arg(long, global = true, value_name = "DIR")]
    data: Option<PathBuf>,
    #[command(subcommand)]
    command: Option<Command>,
}

// Every subcommand lets "-1" reach its value parser, which then names the valid range
// (clap would otherwise call it an unexpected argument).
#[derive(Subcommand)]
enum Command {
    /// The live mirror: webcam → tracker → 3-D head, in a window (the default).
    #[command(allow_negative_numbers = true)]
    Live(cli::live::LiveArgs),
    /// List the cameras.
    #[command(allow_negative_numbers = true)]
    Cameras,
    /// Open the demo viewer: the head plays each AU in turn, or shows a params file.
    #[command(allow_negative_numbers = true)]
    View(cli::view::ViewArgs),
    /// Render the head to a PNG without any window or display server.
    #[command(allow_negative_numbers = true)]
    Render(cli::render::RenderArgs),
    /// Write the deformed head as an OBJ with texture coordinates, normals and a .mtl.
    #[command(allow_negative_numbers = true)]
    ExportObj(cli::render::ExportArgs),
    /// Write the head as glTF 2.0 (.glb): SUs in the base, the AUs as named morph targets,
    /// the texture embedded.
    #[command(allow_negative_numbers = true)]
    ExportGltf(cli::render::ExportGltfArgs),
    /// Detect faces with an OpenCV cascade; one JSON object per image.
    #[command(allow_negative_numbers = true)]
    Detect(cli::detect::DetectArgs),
    /// Find faces and place 68 landmarks on each; one JSON object per image.
    #[command(allow_negative_numbers = true)]
    Landmarks(cli::landmarks::LandmarksArgs),
    /// Landmark accuracy on annotated images (default: faces68/val).
    #[command(allow_negative_numbers = true)]
    Eval(cli::landmarks::EvalArgs),
    /// Fit CANDIDE-3 (pose, AUs, SUs) to the faces of a `landmarks` JSON-lines file.
    #[command(allow_negative_numbers = true)]
    Fit(cli::fit::FitArgs),
    /// Track a face through a video or a folder of frames: per-frame parameters as CSV or JSON.
    #[command(allow_negative_numbers = true)]
    Track(cli::track::TrackArgs),
    /// Measure the tracker over time: real clips against dlib's points, moving sequences against the truth.
    #[command(allow_negative_numbers = true)]
    EvalTrack(cli::eval_track::EvalTrackArgs),
    /// Train the landmark model (default: on faces68/train, into assets/asm68.bin).
    #[command(allow_negative_numbers = true)]
    TrainAsm(cli::landmarks::TrainArgs),
    /// Time one head frame (with and without MSAA) against an empty frame.
    #[command(allow_negative_numbers = true)]
    Bench(cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of our output went away (`| head -1`): nothing more to say.
        Err(e) if facemirror::fileio::is_closed_pipe(&*e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!(
                "facemirror: error: {}",
                facemirror::fileio::error_line(e.as_ref())
            );
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let data = DataDirs::new(cli.data.as_deref());
    let command = match cli.command {
        Some(c) => c,
        None => match Cli::try_parse_from(["facemirror", "live"]) {
            Ok(Cli {
                command: Some(c), ..
            }) => c,
            _ => anyhow::bail!("cannot build the default command"),
        },
    };
    match command {
        Command::Live(args) => facemirror::app::run_live(&data, &args.options())?,
        Command::Cameras => cli::live::list_cameras()?,
        Command::View(args) => facemirror::app::run_viewer(&data, &args.options())?,
        Command::Render(args) => cli::render::render(&data, &args)?,
        Command::ExportObj(args) => cli::render::export_obj_cmd(&data, &args)?,
        Command::ExportGltf(args) => cli::render::export_gltf(&data, &args)?,
        Command::Bench(args) => cli::bench::run(&data, &args)?,
        Command::Detect(args) => cli::detect::run(&args)?,
        Command::Landmarks(args) => cli::landmarks::run_landmarks(&args)?,
        Command::Eval(args) => cli::landmarks::run_eval(&args, &data)?,
        Command::Fit(args) => cli::fit::run(&args, &data)?,
        Command::Track(args) => cli::track::run(&args, &data)?,
        Command::EvalTrack(args) => cli::eval_track::run(&args, &data)?,
        Command::TrainAsm(args) => cli::landmarks::run_train(&args, &data)?,
    }
    Ok(())
}
