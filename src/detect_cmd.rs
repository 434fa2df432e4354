//! `facemirror detect`: face boxes for images and folders, one JSON object per image.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use crate::detect::{detect, prepare, Cascade, CascadeError, DetectParams, Rect};
use crate::imageio::{list_images, load_rgb};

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
    Stdout(#[from] crate::fileio::StdoutError),
    #[error(transparent)]
    Cascade(#[from] CascadeError),
    #[error("{path}: cannot read the folder")]
    ReadFolder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: the folder holds no JPEG or PNG images")]
    NoImages { path: PathBuf },
    #[error(transparent)]
    CreateFolder(#[from] crate::fileio::CreateFolderError),
    #[error(transparent)]
    Drawing(#[from] crate::fileio::DrawingError),
    #[error(transparent)]
    SomeFailed(#[from] crate::fileio::SomeFailed),
    #[error("cannot start {0} threads")]
    Threads(u32, #[source] rayon::ThreadPoolBuildError),
    #[error("--max-size {max} is below --min-size {min}: no face could be found")]
    Sizes { min: u32, max: u32 },
}

/// Expands folders into their image files, sorted; files are kept as given.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, DetectCmdError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let files = list_images(p).map_err(|source| DetectCmdError::ReadFolder {
                path: p.clone(),
                source,
            })?;
            if files.is_empty() {
                return Err(DetectCmdError::NoImages { path: p.clone() });
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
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
        crate::fileio::create_folder(d)?;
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
            Some(d) => draw_boxes(rgb, &faces, &d.join(names.get(f))),
            None => Ok(()),
        };
        (line.to_string(), drawn)
    });
    match failed? {
        0 => Ok(()),
        failed => Err(DetectCmdError::SomeFailed(crate::fileio::SomeFailed {
            failed,
            total: files.len(),
            what: "images",
        })),
    }
}

/// Runs `per_image` on every readable image of `files` and prints the line it returns;
/// an unreadable image, or a drawing `per_image` could not write, is reported on stderr
/// and counted. Returns the count; a failed write to standard output ends the loop.
pub fn for_each_image<E: std::error::Error + 'static>(
    files: &[PathBuf],
    mut per_image: impl FnMut(&Path, &image::RgbImage) -> (String, Result<(), E>),
) -> Result<usize, crate::fileio::StdoutError> {
    let mut failed = 0;
    for f in files {
        let rgb = match load_rgb(f) {
            Ok(i) => i,
            Err(e) => {
                eprintln!("facemirror: {}", crate::fileio::error_line(&e));
                failed += 1;
                continue;
            }
        };
        let (line, drawn) = per_image(f, &rgb);
        crate::fileio::print_line(&line)?;
        if let Err(e) = drawn {
            eprintln!("facemirror: {}", crate::fileio::error_line(&e));
            failed += 1;
        }
    }
    Ok(failed)
}

/// The file names drawings of `files` get: each one's stem as a PNG, and where two
/// stems meet (`a/x.jpg`, `b/x.jpg`) the folder names too (`a_x.png`, `b_x.png`), then a
/// number, so that no drawing overwrites another.
pub struct DrawnNames(std::collections::HashMap<PathBuf, String>);

impl DrawnNames {
    pub fn new(files: &[PathBuf]) -> DrawnNames {
        let stem = |f: &Path, parents: usize| {
            let mut parts: Vec<String> = f
                .parent()
                .into_iter()
                .flat_map(|p| p.components().rev().take(parents))
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .filter(|c| c != "/" && c != "." && c != "..")
                .collect();
            parts.reverse();
            parts.push(
                f.file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "image".into()),
            );
            parts.join("_")
        };
        let plain: Vec<String> = files.iter().map(|f| stem(f, 0)).collect();
        let mut taken = std::collections::HashSet::new();
        let mut names = std::collections::HashMap::new();
        for (i, f) in files.iter().enumerate() {
            // The fewest folder names that tell this file from the others of its stem.
            let rivals: Vec<&PathBuf> = (0..files.len())
                .filter(|&j| plain[j] == plain[i])
                .map(|j| &files[j])
                .collect();
            let base = (0..=8)
                .find(|&depth| {
                    let mine = stem(f, depth);
                    rivals.iter().filter(|g| stem(g, depth) == mine).count() == 1
                })
                .map_or_else(|| stem(f, 8), |depth| stem(f, depth));
            let mut name = format!("{base}.png");
            let mut k = 2;
            while !taken.insert(name.clone()) {
                name = format!("{base}-{k}.png");
                k += 1;
            }
            names.insert(f.clone(), name);
        }
        DrawnNames(names)
    }

    /// The drawing's file name for `f` (one of the files given to [`DrawnNames::new`]).
    pub fn get(&self, f: &Path) -> String {
        self.0.get(f).cloned().unwrap_or_else(|| "image.png".into())
    }
}

/// Writes `rgb` with each box outlined (3 px, green).
pub fn draw_boxes(rgb: &image::RgbImage, faces: &[Rect], out: &Path) -> Result<(), DetectCmdError> {
    let mut img = rgb.clone();
    let (w, h) = (img.width() as i32, img.height() as i32);
    let t = (w.max(h) / 250).max(2);
    for r in faces {
        for y in r.y - t..r.y + r.h + t {
            for x in r.x - t..r.x + r.w + t {
                let inside = x >= r.x + t && x < r.x + r.w - t && y >= r.y + t && y < r.y + r.h - t;
                let outside =
                    x < r.x - t || x >= r.x + r.w + t || y < r.y - t || y >= r.y + r.h + t;
                if !inside && !outside && x >= 0 && y >= 0 && x < w && y < h {
                    img.put_pixel(x as u32, y as u32, image::Rgb([40, 230, 60]));
                }
            }
        }
    }
    Ok(crate::fileio::save_drawing(&img.into(), out)?)
}
