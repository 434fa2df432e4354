//! `facemirror render`, `export-obj` and `export-gltf`: the head drawn to a PNG without
//! a window, or written as a mesh another program opens.

use std::path::PathBuf;

use facemirror::candide::{export_obj, GltfHead, ObjError, ParamsError, Pose};
use facemirror::data::DataDirs;
use facemirror::fileio::{StdoutError, WriteError};
use facemirror::render::{render_image, Gpu, OrbitCamera, RenderError, SnapshotOptions, Wireframe};
use facemirror::scene::{HeadScene, SceneError};

use super::{parse_msaa, parse_size, LookArgs, ParamArgs, SubdivisionArgs};

#[derive(Debug, Clone, clap::Args)]
pub struct RenderArgs {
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
    #[arg(long, default_value_t = 4, value_parser = parse_msaa)]
    msaa: u32,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ExportGltfArgs {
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
    subdivision: SubdivisionArgs,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Output OBJ (the .mtl is written beside it).
    #[arg(long, value_name = "FILE.obj")]
    out: PathBuf,
    #[command(flatten)]
    subdivision: SubdivisionArgs,
    #[command(flatten)]
    params: ParamArgs,
    /// Neutral mesh OBJ with the model's vertex order.
    #[arg(long, value_name = "FILE.obj")]
    mesh: Option<PathBuf>,
    /// Texture file name to put in the .mtl (written as given).
    #[arg(long, value_name = "IMAGE")]
    texture: Option<String>,
}

/// Why the head could not be drawn or exported.
#[derive(Debug, thiserror::Error)]
pub enum RenderCmdError {
    #[error(transparent)]
    Stdout(#[from] StdoutError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error(transparent)]
    Obj(#[from] ObjError),
    #[error(transparent)]
    Gltf(#[from] facemirror::candide::GltfError),
    #[error(transparent)]
    Photo(#[from] facemirror::imageio::ImageLoadError),
    #[error(transparent)]
    Landmarker(#[from] facemirror::track::LandmarkerError),
    #[error("{path}: cannot fit the face")]
    Fit {
        path: PathBuf,
        #[source]
        source: facemirror::fit::FitError,
    },
    #[error("{0}: no face found to wear")]
    NoFace(PathBuf),
    #[error("--distance {0}: must be between {min} and {max}", min = OrbitCamera::MIN_DISTANCE, max = OrbitCamera::MAX_DISTANCE)]
    Distance(f32),
    #[error("--yaw must be finite and --pitch within ±89 degrees")]
    Angles,
    #[error(transparent)]
    Outputs(#[from] facemirror::outputs::OutputError),
}

/// Checks `out` as the one output of an export or render, apart from its inputs.
fn check_output(
    option_out: &std::path::Path,
    extensions: &'static [&'static str],
    special: facemirror::outputs::Special,
    inputs: &[Option<&std::path::Path>],
) -> Result<facemirror::outputs::CheckedOutputs, RenderCmdError> {
    let mut plan = facemirror::outputs::OutputPlan::default();
    for p in inputs.iter().flatten() {
        plan.input(p);
    }
    plan.file("--out", option_out, extensions, special);
    Ok(plan.check()?)
}

/// `facemirror render`.
pub fn render(data: &DataDirs, args: &RenderArgs) -> Result<(), RenderCmdError> {
    if let Some(d) = args.distance {
        if !(d.is_finite() && (OrbitCamera::MIN_DISTANCE..=OrbitCamera::MAX_DISTANCE).contains(&d))
        {
            return Err(RenderCmdError::Distance(d));
        }
    }
    if !args.yaw.is_finite() || !args.pitch.is_finite() || args.pitch.abs() > 89.0 {
        return Err(RenderCmdError::Angles);
    }
    let _outputs = check_output(
        &args.out,
        &["png", "jpg", "jpeg"],
        facemirror::outputs::Special::WriteThrough,
        &[
            args.params.params.as_deref(),
            args.look.texture.as_deref(),
            args.look.mesh.as_deref(),
        ],
    )?;
    let look = args.look.look();
    let scene = look.load(data)?.subdivided(look.levels());
    let params = args.params.spec().resolve(&scene.model)?;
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
    facemirror::fileio::save_image(&image.into(), &args.out).map_err(|source| WriteError {
        path: args.out.clone(),
        source,
    })?;
    facemirror::say!(
        "wrote {} ({}x{}, {})",
        args.out.display(),
        args.size.0,
        args.size.1,
        gpu.describe()
    )?;
    Ok(())
}

/// `facemirror export-obj`.
pub fn export_obj_cmd(data: &DataDirs, args: &ExportArgs) -> Result<(), RenderCmdError> {
    let _outputs = check_output(
        &args.out,
        &["obj"],
        facemirror::outputs::Special::Refuse(
            "an .obj is written with a .mtl beside it: name a regular file",
        ),
        &[args.params.params.as_deref(), args.mesh.as_deref()],
    )?;
    let scene =
        HeadScene::load(data, args.mesh.as_deref(), None)?.subdivided(args.subdivision.levels());
    let params = args.params.spec().resolve(&scene.model)?;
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
    Ok(())
}

/// `facemirror export-gltf`.
pub fn export_gltf(data: &DataDirs, args: &ExportGltfArgs) -> Result<(), RenderCmdError> {
    let _outputs = check_output(
        &args.out,
        &["glb", "gltf"],
        super::track::gltf_special(&args.out),
        &[
            args.params.params.as_deref(),
            args.texture.as_deref(),
            args.mesh.as_deref(),
            args.wear.as_deref(),
        ],
    )?;
    let mut scene = HeadScene::load(data, args.mesh.as_deref(), args.texture.as_deref())?
        .subdivided(args.subdivision.levels());
    let mut params = args.params.spec().resolve(&scene.model)?;
    if let Some(photo) = &args.wear {
        let img = facemirror::imageio::load_rgb(photo)?;
        let landmarker = facemirror::track::FaceLandmarker::new(None)?;
        let Some((_, fit)) = facemirror::track::fit_photo(&landmarker, &scene.model, &img)
            .map_err(|source| RenderCmdError::Fit {
                path: photo.clone(),
                source,
            })?
        else {
            return Err(RenderCmdError::NoFace(photo.clone()));
        };
        scene.texture = facemirror::track::face_texture(&scene.model, &img, &fit, &scene.texture);
        scene.skin = facemirror::candide::skin_tone(&scene.model, &scene.texture);
        if args.params.params.is_none() && args.params.su.is_empty() {
            params.su = fit.su;
        }
    }
    let head = GltfHead {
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
    Ok(())
}
