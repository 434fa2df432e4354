//! CANDIDE-3's layout as the head and its texture share it: the feature vertices the
//! report's appendix A names (brows, eye openings, irises, lips) and a texture coordinate
//! for every vertex.

use glam::{Vec2, Vec3};

use super::CandideModel;

// Feature vertices of CANDIDE-3 (report, appendix A); "left" is the model's +x side.
pub(super) const LEFT_BROW: [usize; 3] = [15, 16, 17];
pub(super) const LEFT_BROW_LOWER: usize = 18;
pub(super) const RIGHT_BROW: [usize; 3] = [48, 49, 50];
pub(super) const RIGHT_BROW_LOWER: usize = 51;
pub(super) const LEFT_EYE_OPENING: [usize; 8] = [20, 97, 21, 105, 23, 107, 22, 99];
pub(super) const RIGHT_EYE_OPENING: [usize; 8] = [53, 98, 54, 106, 56, 108, 55, 100];
pub(super) const LEFT_IRIS_BOX: [usize; 4] = [67, 68, 71, 72];
pub(super) const RIGHT_IRIS_BOX: [usize; 4] = [69, 70, 73, 74];
pub(super) const OUTER_LIPS: [usize; 10] = [31, 79, 33, 7, 66, 80, 64, 86, 8, 85];
pub(super) const LIP_LINE: [usize; 7] = [31, 88, 81, 87, 82, 89, 64];

/// Texture coordinates for every vertex; untextured ones get the affine map from (x, y)
/// to (u, v) fitted to the textured ones, so nothing samples the texture's corner.
pub(super) fn complete_uvs(model: &CandideModel) -> Vec<Vec2> {
    let fit = affine_uv_map(model);
    (0..model.vertices.len())
        .map(|i| {
            if model.textured.get(i).copied().unwrap_or(false) {
                model.uvs[i]
            } else {
                let p = model.vertices[i];
                fit.map_or(Vec2::splat(0.5), |(cu, cv)| {
                    Vec2::new(
                        cu.dot(Vec3::new(p.x, p.y, 1.0)),
                        cv.dot(Vec3::new(p.x, p.y, 1.0)),
                    )
                })
            }
        })
        .collect()
}

fn affine_uv_map(model: &CandideModel) -> Option<(Vec3, Vec3)> {
    let mut ata = glam::Mat3::ZERO;
    let mut atu = Vec3::ZERO;
    let mut atv = Vec3::ZERO;
    let mut count = 0;
    for (i, p) in model.vertices.iter().enumerate() {
        if !model.textured.get(i).copied().unwrap_or(false) {
            continue;
        }
        let a = Vec3::new(p.x, p.y, 1.0);
        ata += glam::Mat3::from_cols(a * a.x, a * a.y, a * a.z);
        atu += a * model.uvs[i].x;
        atv += a * model.uvs[i].y;
        count += 1;
    }
    if count < 3 || ata.determinant().abs() < 1e-9 {
        return None;
    }
    let inv = ata.inverse();
    Some((inv * atu, inv * atv))
}
