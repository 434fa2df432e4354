//! `facemirror detect`: face boxes for images and folders, one JSON object per image.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::json;

use facemirror::detect::{detect, prepare, Cascade, CascadeError, DetectParams, Rect};
use facemirror::draw::DrawnNames;
use facemirror::imageio::{expand_inputs, for_each_image, InputsError};

#[derive(Debug, Clone, clap::Args)]
pub struct DetectArgs {
    /// Images, or folders of images (JPEG, PNG).
    #[arg(required = true, value_name = "IMAGES")]
    pub inputs: Vec<PathBuf>,
    /// Cascade: alt, alt2, alt_tree, default, lbp, or a path to an OpenCV cascade XML.
    #[arg(long, default_value = "alt")]
    pub cascade: String,
    /// Ratio between pyramid levels.
    #[arg(long, default_value_t = 1.1, value_parser = parse_scale)]
    pub scale: f64,
    /// A face needs more than this many raw windows.
    #[arg(long, default_value_t = 3)]
    pub neighbors: u32,
    /// Smallest face, pixels.
    #[arg(long, default_value_t = 30)]
    pub min_size: u32,
    /// Largest face, pixels.
    #[arg(long)]
    pub max_size: Option<u32>,
    /// Worker threads over pyramid levels (1: single-threaded).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Accepted for compatibility: the output is always JSON lines.
    #[arg(long)]
    pub json: bool,
    /// Also write each image with its boxes drawn into this folder.
    #[arg(long, value_name = "DIR")]
    pub draw: Option<PathBuf>,
}

fn parse_scale(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 1.0 && v <= 4.0 => Ok(v),
        _ => Err(format!(
            "`{s}`: the scale factor must be a number above 1 (and at most 4)"
        )),
    }
}

/// Why `detect` could not run at all (per-image failures are reported and skipped).
#[derive(Debug, thiserror::Error)]
pub enum DetectCmdError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
    #[error(transparent)]
    Inputs(#[from] InputsError),
    #[error(transparent)]
    CreateFolder(#[from] facemirror::fileio::CreateFolderError),
    #[error(transparent)]
    SomeFailed(#[from] facemirror::fileio::SomeFailed),
    #[error("cannot start {0} threads")]
    Threads(u32, #[source] rayon::ThreadPoolBuildError),
    #[error("--max-size {max} is below --min-size {min}: no face could be found")]
    Sizes { min: u32, max: u32 },
    #[error(transparent)]
    Outputs(#[from] facemirror::outputs::OutputError),
}

pub fn run(args: &DetectArgs) -> Result<(), DetectCmdError> {
    if let Some(max) = args.max_size.filter(|&m| m < args.min_size) {
        return Err(DetectCmdError::Sizes {
            min: args.min_size,
            max,
        });
    }
    let cascade = Cascade::load(&args.cascade)?;
    let files = expand_inputs(&args.inputs)?;
    let params = DetectParams {
        scale_factor: args.scale,
        min_neighbors: args.neighbors,
        min_size: args.min_size,
        max_size: args.max_size,
        parallel: args.threads > 1,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads as usize)
        .build()
        .map_err(|e| DetectCmdError::Threads(args.threads, e))?;
    if let Some(d) = &args.draw {
        let mut plan = facemirror::outputs::OutputPlan::default();
        for i in &args.inputs {
            plan.input(i);
        }
        let _ = plan.folder("--draw", d).check()?;
        facemirror::fileio::create_folder(d)?;
    }
    let names = DrawnNames::new(&files);
    let failed = for_each_image(&files, |f, rgb| {
        let gray = prepare(rgb);
        let t = Instant::now();
        let faces = pool.install(|| detect(&cascade, &gray, &params));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let boxes: Vec<[i32; 4]> = faces.iter().map(Rect::to_array).collect();
        let line = json!({"image": f.display().to_string(), "width": rgb.width(), "height": rgb.height(), "faces": boxes, "ms": (ms * 1000.0).round() / 1000.0});
        let drawn = match &args.draw {
            Some(d) => {
                let mut img = rgb.clone();
                facemirror::draw::boxes(&mut img, &faces);
                facemirror::fileio::save_drawing(&img.into(), &d.join(names.get(f)))
            }
            None => Ok(()),
        };
        (line.to_string(), drawn)
    });
    match failed? {
        0 => Ok(()),
        failed => Err(DetectCmdError::SomeFailed(facemirror::fileio::SomeFailed {
            failed,
            total: files.len(),
            what: "images",
        })),
    }
}
