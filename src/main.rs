//! The `facemirror` program: the `Cli` command enum and its dispatch; each command's
//! arguments and glue are in `cli/`.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::error::ErrorKind;
use clap::parser::ValueSource;
use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use facemirror::data::DataDirs;

/// facemirror: mirror a face onto a textured 3-D CANDIDE-3 head.
///
/// Without a command it runs `live`, and takes `live`'s options (`facemirror --camera 1`).
#[derive(Parser)]
#[command(version, about, allow_negative_numbers = true)]
struct Cli {
    /// Folder holding the third-party data (candide3/, faces68/, photos/).
    #[arg(long, global = true, value_name = "DIR")]
    data: Option<PathBuf>,
    /// The live window's options, when no command is given.
    #[command(flatten)]
    live: cli::live::LiveArgs,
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
    /// Train the eye-openness model that lets one eye close alone (default: on faces68/train, into assets/eyes68.bin).
    TrainEyes(cli::train_eyes::TrainEyesArgs),
    /// Time one head frame (with and without MSAA) against an empty frame.
    #[command(allow_negative_numbers = true)]
    Bench(cli::bench::BenchArgs),
}

fn main() -> ExitCode {
    quiet_vulkan_layers();
    let cli = parse_cli();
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

/// Without a usable `XDG_RUNTIME_DIR` (a headless run, a service, a folder that is
/// gone) Mesa's device-select Vulkan layer asks libwayland for a display anyway, and
/// libwayland prints "error: XDG_RUNTIME_DIR is invalid" once per Vulkan instance: lines
/// that say nothing about the run. The layer only orders adapters, which wgpu does
/// itself. Set before any thread starts, so no other thread reads the environment
/// meanwhile.
fn quiet_vulkan_layers() {
    let runtime_dir = std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from);
    let usable = runtime_dir.is_some_and(|d| d.is_dir());
    if !usable && std::env::var_os("NODEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

/// The command line, with the live window's options refused before another command (clap
/// would take them and the command would never see them).
fn parse_cli() -> Cli {
    let mut cmd = Cli::command();
    let matches = cmd.get_matches_mut();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.format(&mut cmd).exit());
    if cli.command.is_some() {
        let given = matches.ids().find(|id| {
            id.as_str() != "data"
                && matches.value_source(id.as_str()) == Some(ValueSource::CommandLine)
        });
        if let Some(id) = given {
            let flag = cmd
                .get_arguments()
                .find(|a| a.get_id() == id)
                .and_then(|a| a.get_long())
                .unwrap_or(id.as_str())
                .to_string();
            cmd.error(
                ErrorKind::ArgumentConflict,
                format!(
                    "--{flag} is an option of the live window (`facemirror` with no command), not of `{}`; a command's options go after its name",
                    matches.subcommand_name().unwrap_or("the command")
                ),
            )
            .exit();
        }
    }
    cli
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let data = DataDirs::new(cli.data.as_deref());
    let command = cli.command.unwrap_or(Command::Live(cli.live));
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
        Command::TrainEyes(args) => cli::train_eyes::run(&args, &data)?,
    }
    Ok(())
}
