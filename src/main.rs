use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};

use facemirror::candide::{export_obj, Pose};
use facemirror::cli::{parse_size, LookArgs, ParamArgs};
use facemirror::data::DataDirs;
use facemirror::render::{render_image, Gpu, OrbitCamera, SnapshotOptions, Wireframe};
use facemirror::scene::HeadScene;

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
    Live(facemirror::app::LiveArgs),
    /// List the cameras.
    #[command(allow_negative_numbers = true)]
    Cameras,
    /// Open the demo viewer: the head plays each AU in turn, or shows a params file.
    #[command(allow_negative_numbers = true)]
    View(facemirror::app::ViewArgs),
    /// Render the head to a PNG without any window or display server.
    #[command(allow_negative_numbers = true)]
    Render(RenderArgs),
    /// Write the deformed head as an OBJ with texture coordinates, normals and a .mtl.
    #[command(allow_negative_numbers = true)]
    ExportObj(ExportArgs),
    /// Write the head as glTF 2.0 (.glb): SUs in the base, the AUs as named morph targets,
    /// the texture embedded.
    #[command(allow_negative_numbers = true)]
    ExportGltf(ExportGltfArgs),
    /// Detect faces with an OpenCV cascade; one JSON object per image.
    #[command(allow_negative_numbers = true)]
    Detect(facemirror::detect_cmd::DetectArgs),
    /// Find faces and place 68 landmarks on each; one JSON object per image.
    #[command(allow_negative_numbers = true)]
    Landmarks(facemirror::landmarks_cmd::LandmarksArgs),
    /// Landmark accuracy on annotated images (default: faces68/val).
    #[command(allow_negative_numbers = true)]
    Eval(facemirror::landmarks_cmd::EvalArgs),
    /// Fit CANDIDE-3 (pose, AUs, SUs) to the faces of a `landmarks` JSON-lines file.
    #[command(allow_negative_numbers = true)]
    Fit(facemirror::fit_cmd::FitArgs),
    /// Track a face through a video or a folder of frames: per-frame parameters as CSV or JSON.
    #[command(allow_negative_numbers = true)]
    Track(facemirror::track_cmd::TrackArgs),
    /// Measure the tracker over time: real clips against dlib's points, moving sequences against the truth.
    #[command(allow_negative_numbers = true)]
    EvalTrack(facemirror::eval_track_cmd::EvalTrackArgs),
    /// Train the landmark model (default: on faces68/train, into assets/asm68.bin).
    #[command(allow_negative_numbers = true)]
    TrainAsm(facemirror::landmarks_cmd::TrainArgs),
    /// Time one head frame (with and without MSAA) against an empty frame.
    #[command(allow_negative_numbers = true)]
    Bench(facemirror::bench::BenchArgs),
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Output PNG.
    #[arg(long, value_name = "FILE.png")]
    out: PathBuf,
    /// Image size.
    #[arg(long, default_value = "800x800", value_parser = parse_size, value_name = "WxH")]
    size: (u32, u32),
    /// Camera yaw around the head, degrees (positive: toward the face's left).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    yaw: f32,
    /// Camera pitch, degrees (positive: from above).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pitch: f32,
    /// Camera distance from the head, in model units.
    #[arg(long)]
    distance: Option<f32>,
    #[command(flatten)]
    params: ParamArgs,
    #[command(flatten)]
    look: LookArgs,
    /// Draw the CANDIDE triangles over the shading.
    #[arg(long)]
    wireframe: bool,
    /// Draw the CANDIDE triangles alone.
    #[arg(long, conflicts_with = "wireframe")]
    wireframe_only: bool,
    /// Multisampling: 1 (off) or 4.
    #[arg(long, default_value_t = 4, value_parser = facemirror::cli::parse_msaa)]
    msaa: u32,
}

#[derive(clap::Args)]
struct ExportGltfArgs {
    /// Output: binary glTF (.glb), or .gltf with a .bin beside it.
    #[arg(long, value_name = "FILE.glb")]
    out: PathBuf,
    /// SUs shape the base; AUs are the morph targets' starting weights.
    #[command(flatten)]
    params: ParamArgs,
    /// Neutral mesh OBJ with the model's vertex order.
    #[arg(long, value_name = "FILE.obj")]
    mesh: Option<PathBuf>,
    /// Face texture image in the CANDIDE-3 UV layout (default: painted by facemirror).
    #[arg(long, value_name = "IMAGE", conflicts_with = "wear")]
    texture: Option<PathBuf>,
    /// Wear the face in this photo: its texture projected from the photo and, unless
    /// --params/--su say otherwise, the shape fitted to it.
    #[arg(long, value_name = "PHOTO")]
    wear: Option<PathBuf>,
    #[command(flatten)]
    smooth: facemirror::cli::SmoothArgs,
}

#[derive(clap::Args)]
struct ExportArgs {
    /// Output OBJ (the .mtl is written beside it).
    #[arg(long, value_name = "FILE.obj")]
    out: PathBuf,
    #[command(flatten)]
    smooth: facemirror::cli::SmoothArgs,

    #[command(flatten)]
    params: ParamArgs,
    /// Neutral mesh OBJ with the model's vertex order.
    #[arg(long, value_name = "FILE.obj")]
    mesh: Option<PathBuf>,
    /// Texture file name to put in the .mtl (written as given).
    #[arg(long, value_name = "IMAGE")]
    texture: Option<String>,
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

fn run(cli: Cli) -> Result<()> {
    let data = DataDirs::new(cli.data.as_deref());
    let command = match cli.command {
        Some(c) => c,
        None => match Cli::try_parse_from(["facemirror", "live"]) {
            Ok(Cli {
                command: Some(c), ..
            }) => c,
            _ => bail!("cannot build the default command"),
        },
    };
    match command {
        Command::Live(args) => facemirror::app::run_live(&data, &args)?,
        Command::Cameras => {
            let cameras = facemirror::capture::list_cameras();
            if cameras.is_empty() {
                bail!("no cameras found (no /dev/video* device)");
            }
            for c in cameras {
                facemirror::say!("{}\t{}\t{}", c.index, c.name, c.description)?;
            }
        }
        Command::View(args) => facemirror::app::run_viewer(&data, &args)?,
        Command::Render(args) => render(&data, &args)?,
        Command::ExportObj(args) => {
            let scene =
                HeadScene::load(&data, args.mesh.as_deref(), None)?.smoothed(args.smooth.levels());
            let params = args.params.resolve(&scene.model)?;
            export_obj(
                &scene.head,
                &params,
                &Pose::default(),
                &args.out,
                args.texture.as_deref(),
            )?;
            facemirror::say!(
                "wrote {} ({} vertices, {} triangles)",
                args.out.display(),
                scene.head.n_vertices(),
                scene.head.triangles.len()
            )?;
        }
        Command::ExportGltf(args) => {
            let mut scene = HeadScene::load(&data, args.mesh.as_deref(), args.texture.as_deref())?
                .smoothed(args.smooth.levels());
            let mut params = args.params.resolve(&scene.model)?;
            if let Some(photo) = &args.wear {
                let img = facemirror::imageio::load_rgb(photo)?;
                let landmarker = facemirror::track::FaceLandmarker::new(None)?;
                let Some((_, fit)) = facemirror::track::fit_photo(&landmarker, &scene.model, &img)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", photo.display()))?
                else {
                    bail!("{}: no face found to wear", photo.display());
                };
                scene.texture =
                    facemirror::track::face_texture(&scene.model, &img, &fit, &scene.texture);
                scene.skin = facemirror::candide::skin_tone(&scene.model, &scene.texture);
                if args.params.params.is_none() && args.params.su.is_empty() {
                    params.su = fit.su;
                }
            }
            let head = facemirror::candide::GltfHead {
                model: &scene.model,
                head: &scene.head,
                params: &params,
                texture: &scene.texture,
                skin: scene.skin,
                hair: facemirror::candide::HAIR_COLOUR,
                animation: None,
            };
            facemirror::candide::write_gltf(&args.out, &head)?;
            facemirror::say!(
                "wrote {} ({} vertices, {} triangles, {} morph targets)",
                args.out.display(),
                scene.head.n_vertices(),
                scene.head.triangles.len(),
                scene.model.aus.len()
            )?;
        }
        Command::Bench(args) => facemirror::bench::run(&data, &args)?,
        Command::Detect(args) => facemirror::detect_cmd::run(&args)?,
        Command::Landmarks(args) => facemirror::landmarks_cmd::run_landmarks(&args)?,
        Command::Eval(args) => facemirror::landmarks_cmd::run_eval(&args, &data)?,
        Command::Fit(args) => facemirror::fit_cmd::run(&args, &data)?,
        Command::Track(args) => facemirror::track_cmd::run(&args, &data)?,
        Command::EvalTrack(args) => facemirror::eval_track_cmd::run(&args, &data)?,
        Command::TrainAsm(args) => facemirror::landmarks_cmd::run_train(&args, &data)?,
    }
    Ok(())
}

fn render(data: &DataDirs, args: &RenderArgs) -> Result<()> {
    if let Some(d) = args.distance {
        if !(d.is_finite() && (OrbitCamera::MIN_DISTANCE..=OrbitCamera::MAX_DISTANCE).contains(&d))
        {
            bail!(
                "--distance {d}: must be between {} and {}",
                OrbitCamera::MIN_DISTANCE,
                OrbitCamera::MAX_DISTANCE
            );
        }
    }
    if !args.yaw.is_finite() || !args.pitch.is_finite() || args.pitch.abs() > 89.0 {
        bail!("--yaw must be finite and --pitch within ±89 degrees");
    }
    let scene = HeadScene::load(
        data,
        args.look.mesh.as_deref(),
        args.look.texture.as_deref(),
    )?
    .smoothed(args.look.smooth.levels());
    let params = args.params.resolve(&scene.model)?;
    let mut camera = OrbitCamera {
        yaw_deg: args.yaw,
        pitch_deg: args.pitch,
        ..Default::default()
    };
    if let Some(d) = args.distance {
        camera.distance = d;
    }
    let wireframe = match (args.wireframe, args.wireframe_only) {
        (_, true) => Wireframe::Only,
        (true, _) => Wireframe::Overlay,
        _ => Wireframe::Off,
    };
    let gpu = Gpu::headless()?;
    let options = SnapshotOptions {
        width: args.size.0,
        height: args.size.1,
        msaa: args.msaa,
        wireframe,
        ..Default::default()
    };
    let image = render_image(&gpu, &scene, &params, &camera, options)?;
    facemirror::fileio::save_image(&image.into(), &args.out)
        .with_context(|| format!("{}: cannot write the image", args.out.display()))?;
    facemirror::say!(
        "wrote {} ({}x{}, {})",
        args.out.display(),
        args.size.0,
        args.size.1,
        gpu.describe()
    )?;
    Ok(())
}
