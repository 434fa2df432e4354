//! "Wear my face": the camera frame projected onto the CANDIDE-3 UV layout, so that the
//! head wears the tracked person's own face as its texture.
//!
//! Each mask triangle that faces the camera is rasterised in texture space; a texel
//! with barycentric coordinates `(w0, w1, w2)` takes the frame's colour (bilinear) at
//! `w0·p0 + w1·p1 + w2·p2`, where `pᵢ` are the triangle's vertices projected with the
//! fitted parameters. Triangles turned away (or seen edge-on) keep the base texture.

use glam::Vec2;
use image::{RgbImage, Rgba, RgbaImage};

use crate::candide::{rasterize_mask, uv_to_texel, CandideModel, DeformBasis, Params};
use crate::fit::{CandideFitter, History};

/// A triangle whose projection covers less than this share of its frontal area is
/// seen too obliquely to give a useful texture.
const MIN_FORESHORTENING: f64 = 0.2;

/// The frame's colour at a sub-pixel point, bilinear; `None` outside the frame.
fn sample(frame: &RgbImage, x: f64, y: f64) -> Option<Rgba<u8>> {
    let (w, h) = frame.dimensions();
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let mut out = [0u8, 0, 0, 255];
    for (c, o) in out.iter_mut().take(3).enumerate() {
        let p = |x, y| frame.get_pixel(x, y)[c] as f64;
        let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
        let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
        *o = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
    }
    Some(Rgba(out))
}

fn signed_area(p: [[f64; 2]; 3]) -> f64 {
    0.5 * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]))
}

/// The face texture of `frame` for the face fitted with `params`, over `base` (which
/// gives the size and the texels no visible triangle covers).
pub fn face_texture(
    model: &CandideModel,
    frame: &RgbImage,
    params: &Params,
    base: &RgbaImage,
) -> RgbaImage {
    let basis = DeformBasis::from_model(model);
    let projected = crate::fit::project_vertices(&basis, params);
    let scale = params.pose.scale as f64;
    let mut img = base.clone();
    // Frontal image of the neutral model at the same scale: its winding is "facing".
    let frontal = |i: u32| {
        let v = model.vertices[i as usize];
        [v.x as f64 * scale, -v.y as f64 * scale]
    };
    let visible: Vec<bool> = model
        .faces
        .iter()
        .map(|f| {
            let seen = signed_area(f.map(|i| projected[i as usize]));
            let front = signed_area(f.map(frontal));
            front.abs() > 1e-9 && seen / front > MIN_FORESHORTENING
        })
        .collect();
    rasterize_mask(model, &mut img, 1.5, |face, w| {
        if !visible[face] {
            return None;
        }
        let p = model.faces[face].map(|i| projected[i as usize]);
        let x = w[0] as f64 * p[0][0] + w[1] as f64 * p[1][0] + w[2] as f64 * p[2][0];
        let y = w[0] as f64 * p[0][1] + w[1] as f64 * p[1][1] + w[2] as f64 * p[2][1];
        sample(frame, x, y)
    });
    img
}

/// Where a model vertex lands in a texture of `size` (texel coordinates).
pub fn texel_of(model: &CandideModel, vertex: usize, size: (u32, u32)) -> Vec2 {
    uv_to_texel(model.uvs[vertex], Vec2::new(size.0 as f32, size.1 as f32))
}

/// The first face the landmarker finds in `photo`, fitted with every SU free (one photo
/// is the whole calibration): the face (box, 68 points, confidence) and its parameters,
/// or `None` without a face.
pub fn fit_photo(
    landmarker: &crate::track::FaceLandmarker,
    model: &CandideModel,
    photo: &RgbImage,
) -> Result<Option<(crate::track::FaceLandmarks, Params)>, crate::fit::FitError> {
    let found = landmarker.run_rgb(photo);
    let Some(face) = found.faces.first() else {
        return Ok(None);
    };
    let fitter = CandideFitter::new(model, crate::fit::FitSettings::new(model));
    let all: Vec<usize> = (0..model.sus.len()).collect();
    let fit = fitter.fit_units(
        &face.fit.points,
        &model.neutral_params().su,
        &all,
        History::NONE,
    )?;
    Ok(Some((face.clone(), fit.params)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_sampling_interpolates_and_refuses_outside() {
        let frame = RgbImage::from_fn(2, 2, |x, y| {
            image::Rgb([(x * 100) as u8, (y * 200) as u8, 7])
        });
        assert_eq!(sample(&frame, 0.5, 0.5), Some(Rgba([50, 100, 7, 255])));
        assert_eq!(sample(&frame, 1.0, 1.0), Some(Rgba([100, 200, 7, 255])));
        assert_eq!(sample(&frame, -0.1, 0.0), None);
        assert_eq!(sample(&frame, 0.0, f64::NAN), None);
    }
}
