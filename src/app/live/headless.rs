//! What `facemirror` does without a display: it says why there is no window, then shows
//! the tracker's work on one image (a photo from the data folder, or the first frame of
//! `--input`): the fitted mesh drawn over the image and the head rendered with the
//! fitted expression, as two PNGs.

use std::path::{Path, PathBuf};

use super::{LiveError, LiveOptions};
use crate::capture::{list_cameras, open_input};
use crate::data::DataDirs;
use crate::render::{render_image, Gpu, OrbitCamera, SnapshotOptions};
use crate::scene::HeadScene;
use crate::track::FaceLandmarker;

const PHOTO: &str = "photos/nasa_eileen_collins.jpg";

pub fn fallback(
    data: &DataDirs,
    scene: &HeadScene,
    landmarker: &FaceLandmarker,
    args: &LiveOptions,
    why: &str,
) -> Result<(), LiveError> {
    let cameras = list_cameras();
    let camera_note = if cameras.is_empty() {
        "no camera is plugged in either".to_string()
    } else {
        format!(
            "{} camera(s) found, but nothing to show them on",
            cameras.len()
        )
    };
    let (name, frame) = match &args.input {
        Some(p) => {
            let mut src = open_input(p, args.fps)?;
            let f = src
                .next_frame()
                .ok_or_else(|| LiveError::NoFrames(p.clone()))??;
            (f.name, f.image)
        }
        None => {
            let p = data.find(PHOTO, "pass --data DIR or --input VIDEO|DIR")?;
            let img = crate::imageio::load_rgb(&p).map_err(crate::capture::CaptureError::from)?;
            (p.display().to_string(), img)
        }
    };
    eprintln!(
        "facemirror: {why}, so no live window; \
         {camera_note}. Showing the tracker on {name} instead."
    );
    let model = &scene.model;
    let (face, params) = crate::track::fit_photo(landmarker, model, &frame)
        .map_err(|source| LiveError::Fit {
            name: name.clone(),
            source,
        })?
        .ok_or_else(|| LiveError::NoFace(name.clone()))?;
    let p = &params;

    let mut drawn = frame.clone();
    let basis = crate::candide::DeformBasis::from_model(model);
    let verts = crate::fit::project_vertices(&basis, p);
    crate::draw::fit_overlay(&mut drawn, &model.faces, &verts, &[], &face.fit.points);
    let overlay = PathBuf::from("facemirror-fit.png");
    save(drawn.into(), &overlay)?;

    let gpu = Gpu::headless()?;
    let camera = OrbitCamera {
        yaw_deg: 20.0,
        pitch_deg: 5.0,
        ..Default::default()
    };
    let head = render_image(&gpu, scene, p, &camera, SnapshotOptions::default())?;
    let head_path = PathBuf::from("facemirror-head.png");
    save(head.into(), &head_path)?;

    let r = p.pose.rotation;
    let mut units: Vec<(&str, f32)> = model
        .aus
        .iter()
        .zip(&p.au)
        .map(|(u, &v)| (u.name.as_str(), v))
        .filter(|(_, v)| v.abs() >= 0.05)
        .collect();
    units.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
    let units: Vec<String> = units.iter().map(|(n, v)| format!("{n} {v:+.2}")).collect();
    crate::say!(
        "face at {:?} (confidence {:.2}): pitch {:+.0}°, yaw {:+.0}°, roll {:+.0}°; {}",
        face.face_box.to_array(),
        face.fit.confidence,
        r.x.to_degrees(),
        r.y.to_degrees(),
        r.z.to_degrees(),
        if units.is_empty() {
            "a neutral expression".to_string()
        } else {
            units.join(", ")
        }
    )?;
    crate::say!(
        "wrote {} (landmarks and mesh) and {} (the head, {})",
        overlay.display(),
        head_path.display(),
        gpu.describe()
    )?;
    crate::say!(
        "For the live mirror run facemirror on a desktop with a webcam; for files: \
         facemirror track --input VIDEO|DIR --out params.csv"
    )?;
    Ok(())
}

fn save(img: image::DynamicImage, path: &Path) -> Result<(), LiveError> {
    Ok(crate::app::window::save_screenshot(img, path)?)
}
