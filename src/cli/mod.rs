//! The command line: one module per command (its arguments, and the glue that runs the
//! library for it), and here the argument groups and value parsers they share. Nothing
//! here is part of the library: arguments become its plain option types
//! ([`facemirror::scene::Look`], [`facemirror::send::SendOptions`], ...).

pub mod bench;
pub mod detect;
pub mod eval_track;
pub mod fit;
pub mod landmarks;
pub mod live;
pub mod render;
pub mod track;
pub mod track_out;
pub mod train_eyes;
pub mod view;

use std::path::PathBuf;

use clap::Args;

use facemirror::candide::{ParamSpec, MAX_SUBDIVISION};
use facemirror::scene::Look;
use facemirror::send::{BlendshapeSet, OscFormat, SendOptions, SendTarget};

/// Parses `WIDTHxHEIGHT`, both at least 1.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 800x800"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: width is not a whole number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: height is not a whole number"))?;
    if w == 0 || h == 0 {
        return Err(format!("`{s}`: width and height must be at least 1"));
    }
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(format!(
            "`{s}`: width and height must be at most {MAX_IMAGE_SIDE} (the largest texture \
             every Vulkan adapter can draw into)"
        ));
    }
    Ok((w, h))
}

/// The largest side of a rendered image: wgpu's default `max_texture_dimension_2d`, which
/// every adapter offers.
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// Parses a finite number that `within` accepts; `what` names the number in the error of
/// text that is not one, `range` says what is accepted.
fn parse_number(
    s: &str,
    what: &str,
    within: impl Fn(f64) -> bool,
    range: &str,
) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("`{s}`: not {what}"))?;
    if !(v.is_finite() && within(v)) {
        return Err(format!("`{s}`: {range}"));
    }
    Ok(v)
}

/// Parses a frame rate: a finite number of frames per second in (0, 1000].
pub fn parse_fps(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a number of frames per second",
        |v| v > 0.0 && v <= 1000.0,
        "the frame rate must be above 0 and at most 1000",
    )
}

/// Parses a duration in seconds: finite, from 0 to a year.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a number of seconds",
        |v| (0.0..=3.2e7).contains(&v),
        "seconds must be from 0 to 32000000 (a year)",
    )
}

/// Parses an angle in degrees, −360 to 360.
pub fn parse_degrees(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a number of degrees",
        |v| (-360.0..=360.0).contains(&v),
        "degrees must be from -360 to 360",
    )
}

/// Parses a descriptor step of the landmark model: reference-frame pixels in (0, 64].
pub fn parse_step(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a step in pixels",
        |v| v > 0.0 && v <= 64.0,
        "a step must be above 0 and at most 64 pixels",
    )
}

/// Parses a share in (0, 1].
pub fn parse_share(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a number",
        |v| v > 0.0 && v <= 1.0,
        "a share must be above 0 and at most 1",
    )
}

/// Parses a ridge strength: above 0 and at most 10⁶.
pub fn parse_ridge(s: &str) -> Result<f64, String> {
    parse_number(
        s,
        "a number",
        |v| v > 0.0 && v <= 1e6,
        "the ridge strength must be above 0 and at most 1000000",
    )
}

/// Parses a count of at least one.
pub fn parse_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err(format!("`{s}`: must be at least 1")),
        Err(_) => Err(format!("`{s}`: not a whole number")),
    }
}

/// Parses a multisample count: 1 (off) or 4.
pub fn parse_msaa(s: &str) -> Result<u32, String> {
    match s.trim() {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("`{s}`: MSAA must be 1 (off) or 4")),
    }
}

pub fn parse_subdivision(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(l) if l <= MAX_SUBDIVISION => Ok(l),
        _ => Err(format!(
            "`{s}`: the smoothing level must be 0 (CANDIDE-3's own triangles) to {MAX_SUBDIVISION}"
        )),
    }
}

/// Model parameters from the command line: a params file, then single units over it.
#[derive(Debug, Clone, Args, Default)]
pub struct ParamArgs {
    /// Parameters file in the params JSON format (the first object of a JSON-lines file).
    #[arg(long, value_name = "FILE.json")]
    pub params: Option<PathBuf>,
    /// Set an animation unit, e.g. --au "Jaw drop=0.7" (repeatable).
    #[arg(long = "au", value_name = "NAME=VALUE")]
    pub au: Vec<String>,
    /// Set a shape unit, e.g. --su "Head height=0.3" (repeatable).
    #[arg(long = "su", value_name = "NAME=VALUE")]
    pub su: Vec<String>,
}

impl ParamArgs {
    pub fn spec(&self) -> ParamSpec {
        ParamSpec {
            file: self.params.clone(),
            au: self.au.clone(),
            su: self.su.clone(),
        }
    }
}

/// The head's look: mesh and texture replacements.
#[derive(Debug, Clone, Args, Default)]
pub struct LookArgs {
    /// Face texture image in the CANDIDE-3 UV layout (default: painted by facemirror).
    #[arg(long, value_name = "IMAGE")]
    pub texture: Option<PathBuf>,
    /// Neutral mesh OBJ with the model's vertex order (e.g. edited from export-obj).
    #[arg(long, value_name = "FILE.obj")]
    pub mesh: Option<PathBuf>,
    #[command(flatten)]
    pub subdivision: SubdivisionArgs,
}

/// How `track` and `eval-track` place the landmarks: the model, and how it searches.
#[derive(Debug, Clone, Args)]
pub struct SearchArgs {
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
    /// Search every tracked frame on the frame itself only: by default every other
    /// frame is searched on its mirror image and each frame's points are the mix of the
    /// last three searches, so that both sides of a face are read alike.
    #[arg(long)]
    pub no_mirror_alternation: bool,
    /// Leave each eye's lids where the landmark model puts them: by default they are
    /// placed by the eye's openness read from that eye's own patch, so one eye can close
    /// alone.
    #[arg(long)]
    pub no_lid_reading: bool,
}

impl SearchArgs {
    /// The detector chain and landmark model, searching as asked.
    pub fn landmarker(
        &self,
    ) -> Result<facemirror::track::FaceLandmarker, facemirror::track::LandmarkerError> {
        let mut landmarker = facemirror::track::FaceLandmarker::new(self.model.as_deref())?;
        landmarker.model.symmetric = self.symmetric;
        if self.no_lid_reading {
            landmarker.lids = None;
        }
        Ok(landmarker)
    }

    /// The tracker's settings for a run that smooths the points or not and calibrates on
    /// `calibrate` frames.
    pub fn settings(&self, smooth: bool, calibrate: usize) -> facemirror::track::TrackerSettings {
        facemirror::track::TrackerSettings {
            alternate_mirror: !self.no_mirror_alternation,
            ..facemirror::track::TrackerSettings::new(smooth, calibrate)
        }
    }
}

/// How smooth the head is drawn or exported (`render`, `view`, `live`, the exports,
/// `track`'s renders).
#[derive(Debug, Clone, Copy, Args, Default)]
pub struct SubdivisionArgs {
    /// Smooth the head by this many steps of Loop subdivision (0: CANDIDE-3's own
    /// triangles) [default: 2; the live window on a CPU adapter lowers it while frames
    /// run over their time].
    #[arg(long = "smooth", value_parser = parse_subdivision, value_name = "0|1|2")]
    pub levels: Option<u32>,
}

impl LookArgs {
    pub fn look(&self) -> Look {
        Look {
            texture: self.texture.clone(),
            mesh: self.mesh.clone(),
            subdivision: self.subdivision.levels,
        }
    }
}

impl SubdivisionArgs {
    /// The levels asked for, or the default.
    pub fn levels(&self) -> u32 {
        self.levels.unwrap_or(MAX_SUBDIVISION)
    }
}

/// Which blendshape names `--vmc` sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum BlendshapeArg {
    /// The VRM 0.x presets (A, I, U, E, O, Blink, Joy, ...).
    Vrm,
    /// Apple ARKit's 52 names ("perfect sync": jawOpen, eyeBlinkLeft, ...).
    Arkit,
    /// Both sets.
    #[default]
    Both,
}

/// The messages `--osc` sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OscFormatArg {
    /// FaceOSC's /found, /pose/*, /gesture/* and /raw.
    #[default]
    Faceosc,
    /// facemirror's own /facemirror/au/*, /facemirror/su/* and /facemirror/pose.
    Native,
}

/// Sending the tracked face to other programs.
#[derive(Debug, Clone, Args, Default)]
pub struct SendArgs {
    /// Send the VMC protocol (VSeeFace, VNyan, Warudo, ...) to [HOST:]PORT.
    #[arg(long, value_name = "[HOST:]PORT", num_args = 0..=1,
          default_missing_value = "127.0.0.1:39539", value_parser = SendTarget::parse)]
    pub vmc: Option<SendTarget>,
    /// The blendshape names --vmc sends [default: both].
    #[arg(long, value_enum)]
    pub blendshapes: Option<BlendshapeArg>,
    /// Send OSC messages (see --osc-format) to [HOST:]PORT.
    #[arg(long, value_name = "[HOST:]PORT", num_args = 0..=1,
          default_missing_value = "127.0.0.1:8338", value_parser = SendTarget::parse)]
    pub osc: Option<SendTarget>,
    /// The messages --osc sends.
    #[arg(long, value_enum, default_value_t = OscFormatArg::Faceosc, requires = "osc")]
    pub osc_format: OscFormatArg,
}

impl SendArgs {
    /// The senders these arguments ask for.
    pub fn options(&self) -> SendOptions {
        SendOptions {
            vmc: self.vmc.clone(),
            vmc_format: OscFormat::Vmc(match self.blendshapes.unwrap_or_default() {
                BlendshapeArg::Vrm => BlendshapeSet::Vrm,
                BlendshapeArg::Arkit => BlendshapeSet::Arkit,
                BlendshapeArg::Both => BlendshapeSet::Both,
            }),
            osc: self.osc.clone(),
            osc_format: match self.osc_format {
                OscFormatArg::Faceosc => OscFormat::FaceOsc,
                OscFormatArg::Native => OscFormat::Native,
            },
        }
    }
}
