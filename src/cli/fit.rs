//! `facemirror fit`: CANDIDE-3 parameters for the faces of a `landmarks` JSON-lines file.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use serde_json::{json, Value};

use facemirror::candide::{CandideModel, DeformBasis, WfmError};
use facemirror::data::{DataDirs, DataNotFound};
use facemirror::fit::{CandideFitter, FitResult, FitSettings, History};
use facemirror::imageio::load_rgb;

#[derive(Debug, Clone, clap::Args)]
pub struct FitArgs {
    /// JSON lines as `facemirror landmarks` writes them.
    #[arg(long, value_name = "FILE.jsonl")]
    pub landmarks: PathBuf,
    /// Image size, for inputs that do not say it (recorded in the output).
    #[arg(long, value_name = "WxH", value_parser = super::parse_size)]
    pub image_size: Option<(u32, u32)>,
    /// Output JSON lines: one params object per face.
    #[arg(long, value_name = "FILE.jsonl")]
    pub out: PathBuf,
    /// Estimate the SUs once from the first N faces (one person, neutral), then hold
    /// them; 0 fits the SUs of every face on its own.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub calibrate: usize,
    /// Draw the projected mesh over each image into this folder.
    #[arg(long, value_name = "DIR")]
    pub draw: Option<PathBuf>,
}

/// Why `fit` failed.
#[derive(Debug, thiserror::Error)]
pub enum FitCmdError {
    #[error(transparent)]
    Stdout(#[from] facemirror::fileio::StdoutError),
    #[error(transparent)]
    Data(#[from] DataNotFound),
    #[error(transparent)]
    Wfm(#[from] WfmError),
    #[error("{path}: cannot read")]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Write(#[from] facemirror::fileio::WriteError),
    #[error(transparent)]
    CreateFolder(#[from] facemirror::fileio::CreateFolderError),
    #[error(transparent)]
    Drawing(#[from] facemirror::fileio::DrawingError),
    #[error(transparent)]
    Image(#[from] facemirror::imageio::ImageLoadError),
    #[error("{path}:{line}: {message}")]
    Line {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error(transparent)]
    SomeFailed(#[from] facemirror::fileio::SomeFailed),
    #[error(transparent)]
    Outputs(#[from] facemirror::outputs::OutputError),
}

/// One face read from a landmarks file.
#[derive(Debug, Clone)]
pub struct InputFace {
    pub image: String,
    pub size: Option<(u32, u32)>,
    pub face_box: Value,
    pub points: Vec<[f64; 2]>,
    pub line: usize,
}

/// Reads every face of a landmarks JSON-lines file.
pub fn read_landmarks(path: &Path) -> Result<Vec<InputFace>, FitCmdError> {
    let file = facemirror::fileio::check_regular(path, facemirror::fileio::MAX_TEXT_BYTES)
        .and_then(|_| std::fs::File::open(path))
        .map_err(|source| FitCmdError::Read {
            path: path.to_path_buf(),
            source,
        })?;
    let mut out = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let bad = |message: String| FitCmdError::Line {
            path: path.to_path_buf(),
            line: i + 1,
            message,
        };
        let line = line.map_err(|e| bad(e.to_string()))?;
        if line.trim().is_empty() {
            continue;
        }
        let v: Value = serde_json::from_str(&line).map_err(|e| bad(format!("not JSON: {e}")))?;
        let image = v["image"].as_str().unwrap_or("").to_string();
        let size = match (v["width"].as_u64(), v["height"].as_u64()) {
            (Some(w), Some(h)) => Some((w as u32, h as u32)),
            _ => None,
        };
        let faces = v["faces"]
            .as_array()
            .ok_or_else(|| bad("no `faces` array".into()))?;
        for f in faces {
            let pts = f["points"]
                .as_array()
                .ok_or_else(|| bad("a face without `points`".into()))?;
            let points = pts
                .iter()
                .map(|p| match (p[0].as_f64(), p[1].as_f64()) {
                    (Some(x), Some(y)) => Ok([x, y]),
                    _ => Err(bad(format!("a point is not [x, y]: {p}"))),
                })
                .collect::<Result<Vec<_>, _>>()?;
            out.push(InputFace {
                image: image.clone(),
                size,
                face_box: f["box"].clone(),
                points,
                line: i + 1,
            });
        }
    }
    Ok(out)
}

fn round(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// The output object of one face.
pub fn result_json(
    model: &CandideModel,
    face: &InputFace,
    fit: &FitResult,
    size: Option<(u32, u32)>,
) -> Value {
    let mut v = fit.params.to_json(model);
    let o = v.as_object_mut().expect("params JSON is an object");
    o.insert("image".into(), json!(face.image));
    if let Some((w, h)) = size {
        o.insert("width".into(), json!(w));
        o.insert("height".into(), json!(h));
    }
    o.insert("box".into(), face.face_box.clone());
    o.insert(
        "model_points".into(),
        json!(fit
            .model_points
            .iter()
            .map(|p| [round(p[0]), round(p[1])])
            .collect::<Vec<_>>()),
    );
    o.insert("residual".into(), json!(fit.residual));
    o.insert("residual_px".into(), json!(fit.residual_px));
    o.insert("iterations".into(), json!(fit.report.iterations));
    v
}

/// `facemirror fit`.
pub fn run(args: &FitArgs, data: &DataDirs) -> Result<(), FitCmdError> {
    let mut plan = facemirror::outputs::OutputPlan::default();
    plan.input(&args.landmarks).file(
        "--out",
        &args.out,
        &[],
        facemirror::outputs::Special::WriteThrough,
    );
    if let Some(d) = &args.draw {
        plan.folder("--draw", d);
    }
    let _outputs = plan.check()?;
    let model = CandideModel::load(&data.candide()?)?;
    let fitter = CandideFitter::new(&model, FitSettings::new(&model));
    let faces = read_landmarks(&args.landmarks)?;
    let all_sus: Vec<usize> = (0..model.sus.len()).collect();
    let out_err = |source: std::io::Error| facemirror::fileio::WriteError {
        path: args.out.clone(),
        source,
    };
    let mut out = facemirror::fileio::OutputFile::create(&args.out).map_err(out_err)?;
    if let Some(d) = &args.draw {
        facemirror::fileio::create_folder(d)?;
    }
    let calibrated = if args.calibrate > 0 {
        let frames: Vec<Vec<[f64; 2]>> = faces
            .iter()
            .take(args.calibrate)
            .map(|f| f.points.clone())
            .collect();
        Some(
            fitter
                .calibrate(&frames, &all_sus)
                .map_err(|e| FitCmdError::Line {
                    path: args.landmarks.clone(),
                    line: faces.first().map_or(1, |f| f.line),
                    message: format!("calibration failed: {e}"),
                })?,
        )
    } else {
        None
    };
    let basis = DeformBasis::from_model(&model);
    let mut failed = 0;
    for face in &faces {
        let result = match &calibrated {
            Some(su) => fitter.fit(&face.points, su, History::NONE),
            None => fitter.fit_units(&face.points, &[], &all_sus, History::NONE),
        };
        let fit = match result {
            Ok(f) => f,
            Err(e) => {
                eprintln!(
                    "facemirror: {}:{}: {}: {e}",
                    args.landmarks.display(),
                    face.line,
                    face.image
                );
                failed += 1;
                continue;
            }
        };
        let size = face.size.or(args.image_size);
        writeln!(out, "{}", result_json(&model, face, &fit, size)).map_err(out_err)?;
        if let Some(d) = &args.draw {
            if let Err(e) = draw_mesh(&model, &basis, &fit, face, d) {
                eprintln!("facemirror: {}", facemirror::fileio::error_line(&e));
                failed += 1;
            }
        }
    }
    out.commit().map_err(out_err)?;
    if failed > 0 {
        return Err(FitCmdError::SomeFailed(facemirror::fileio::SomeFailed {
            failed,
            total: faces.len(),
            what: "faces",
        }));
    }
    Ok(())
}

/// Draws the projected mesh (thin green), the model points (blue) and the landmarks (red).
fn draw_mesh(
    model: &CandideModel,
    basis: &DeformBasis,
    fit: &FitResult,
    face: &InputFace,
    dir: &Path,
) -> Result<(), FitCmdError> {
    let path = PathBuf::from(&face.image);
    let mut img = load_rgb(&path)?;
    let verts = facemirror::fit::project_vertices(basis, &fit.params);
    facemirror::draw::fit_overlay(
        &mut img,
        &model.faces,
        &verts,
        &fit.model_points,
        &face.points,
    );
    let stem = path
        .file_stem()
        .map_or("face".into(), |s| s.to_string_lossy().into_owned());
    let out = dir.join(format!("{stem}.png"));
    Ok(facemirror::fileio::save_drawing(&img.into(), &out)?)
}
