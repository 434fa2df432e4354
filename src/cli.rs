//! Command-line argument types shared by the subcommands.

use std::path::PathBuf;

use clap::Args;

use crate::candide::{CandideModel, Params, ParamsError, UnitKind};
use crate::send::{
    BlendshapeSet, OscEncoder, OscFormat, OscSender, SendError, SendTarget, Senders, VMC_PORT,
};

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

/// Parses a frame rate: a finite number of frames per second in (0, 1000].
pub fn parse_fps(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: not a number of frames per second"))?;
    if !(v.is_finite() && v > 0.0 && v <= 1000.0) {
        return Err(format!(
            "`{s}`: the frame rate must be above 0 and at most 1000"
        ));
    }
    Ok(v)
}

/// Parses a duration in seconds: finite, from 0 to a year.
pub fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: not a number of seconds"))?;
    if !(v.is_finite() && (0.0..=3.2e7).contains(&v)) {
        return Err(format!(
            "`{s}`: seconds must be from 0 to 32000000 (a year)"
        ));
    }
    Ok(v)
}

/// Parses an angle in degrees, −360 to 360.
pub fn parse_degrees(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: not a number of degrees"))?;
    if !(v.is_finite() && (-360.0..=360.0).contains(&v)) {
        return Err(format!("`{s}`: degrees must be from -360 to 360"));
    }
    Ok(v)
}

/// Parses a multisample count: 1 (off) or 4.
pub fn parse_msaa(s: &str) -> Result<u32, String> {
    match s.trim() {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("`{s}`: MSAA must be 1 (off) or 4")),
    }
}

/// The most Loop subdivision steps `--smooth` takes.
pub const MAX_SMOOTH: u32 = 2;

pub fn parse_smooth(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(l) if l <= MAX_SMOOTH => Ok(l),
        _ => Err(format!(
            "`{s}`: the smoothing level must be 0 (CANDIDE-3's own triangles) to {MAX_SMOOTH}"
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
    pub fn resolve(&self, model: &CandideModel) -> Result<Params, ParamsError> {
        let mut p = match &self.params {
            Some(path) => Params::load_json(model, path)?,
            None => model.neutral_params(),
        };
        for a in &self.au {
            p.assign(model, UnitKind::Au, a)?;
        }
        for s in &self.su {
            p.assign(model, UnitKind::Su, s)?;
        }
        Ok(p)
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
    pub smooth: SmoothArgs,
}

/// How smooth the head is drawn or exported (`render`, `view`, `live`, the exports,
/// `track`'s renders).
#[derive(Debug, Clone, Copy, Args, Default)]
pub struct SmoothArgs {
    /// Smooth the head by this many steps of Loop subdivision (0: CANDIDE-3's own
    /// triangles) [default: 2; the live window on a CPU adapter lowers it while frames
    /// run over their time].
    #[arg(long, value_parser = parse_smooth, value_name = "0|1|2")]
    pub smooth: Option<u32>,
}

impl SmoothArgs {
    /// The levels asked for, or the default.
    pub fn levels(&self) -> u32 {
        self.smooth.unwrap_or(MAX_SMOOTH)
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

fn parse_target(s: &str) -> Result<SendTarget, String> {
    SendTarget::parse(s)
}

/// Sending the tracked face to other programs.
#[derive(Debug, Clone, Args, Default)]
pub struct SendArgs {
    /// Send the VMC protocol (VSeeFace, VNyan, Warudo, ...) to [HOST:]PORT.
    #[arg(long, value_name = "[HOST:]PORT", num_args = 0..=1,
          default_missing_value = "127.0.0.1:39539", value_parser = parse_target)]
    pub vmc: Option<SendTarget>,
    /// The blendshape names --vmc sends.
    #[arg(long, value_enum, default_value_t = BlendshapeArg::Both)]
    pub blendshapes: BlendshapeArg,
    /// Send OSC messages (see --osc-format) to [HOST:]PORT.
    #[arg(long, value_name = "[HOST:]PORT", num_args = 0..=1,
          default_missing_value = "127.0.0.1:8338", value_parser = parse_target)]
    pub osc: Option<SendTarget>,
    /// The messages --osc sends.
    #[arg(long, value_enum, default_value_t = OscFormatArg::Faceosc)]
    pub osc_format: OscFormatArg,
}

impl SendArgs {
    /// The VMC format these arguments ask for.
    pub fn vmc_format(&self) -> OscFormat {
        OscFormat::Vmc(match self.blendshapes {
            BlendshapeArg::Vrm => BlendshapeSet::Vrm,
            BlendshapeArg::Arkit => BlendshapeSet::Arkit,
            BlendshapeArg::Both => BlendshapeSet::Both,
        })
    }

    pub fn osc_format(&self) -> OscFormat {
        match self.osc_format {
            OscFormatArg::Faceosc => OscFormat::FaceOsc,
            OscFormatArg::Native => OscFormat::Native,
        }
    }

    /// Starts a sender for each target given.
    pub fn start(&self, model: &CandideModel) -> Result<Senders, SendError> {
        self.start_senders(model, false)
    }

    /// The window's senders: VMC always (to the default target and off unless `--vmc`
    /// is given, so the panel can switch it on), OSC where `--osc` is given.
    pub fn start_for_window(&self, model: &CandideModel) -> Result<Senders, SendError> {
        self.start_senders(model, true)
    }

    fn start_senders(&self, model: &CandideModel, vmc_always: bool) -> Result<Senders, SendError> {
        let default_vmc = SendTarget {
            host: "127.0.0.1".into(),
            port: VMC_PORT,
        };
        let vmc = match &self.vmc {
            Some(t) => Some((t.clone(), true)),
            None => vmc_always.then_some((default_vmc, false)),
        };
        let osc = self.osc.clone().map(|t| (t, true));
        let mut senders = Vec::new();
        for (target, format) in [(vmc, self.vmc_format()), (osc, self.osc_format())] {
            if let Some((t, enabled)) = target {
                let encoder = OscEncoder::new(format, model);
                senders.push(OscSender::start(format, encoder, t, enabled)?);
            }
        }
        Ok(Senders::new(senders))
    }
}
