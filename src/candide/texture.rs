//! The default face texture, painted by our own code in the CANDIDE-3 UV layout.
//!
//! Every mask triangle is rasterised in texture space; each texel's barycentric
//! coordinates give the neutral 3-D point it shows, and the colour is a function of that
//! point: skin everywhere, with brows, eyes (sclera, iris, pupil, lid line), lips,
//! nostrils and a little blush placed by the model's own feature vertices (report,
//! appendix A). Because colour follows the geometry, the painting fits any `.wfm` or OBJ
//! layout with the same vertex meaning.

use glam::{Vec2, Vec3};
use image::{Rgba, RgbaImage};

use super::layout::{
    LEFT_BROW, LEFT_BROW_LOWER, LEFT_EYE_OPENING, LEFT_IRIS_BOX, LIP_LINE, OUTER_LIPS, RIGHT_BROW,
    RIGHT_BROW_LOWER, RIGHT_EYE_OPENING, RIGHT_IRIS_BOX,
};
use super::{CandideModel, Hairline};

const NOSTRILS: [[usize; 2]; 2] = [[111, 26], [112, 59]];
const CHEEKS: [usize; 2] = [90, 91];
/// Vertices whose texels show plain skin, for [`skin_tone`].
const SKIN_SAMPLES: [usize; 6] = [2, 27, 60, 13, 46, 9];

const SKIN: Vec3 = Vec3::new(0.86, 0.67, 0.56);
const BROW: Vec3 = Vec3::new(0.28, 0.19, 0.13);
const SCLERA: Vec3 = Vec3::new(0.93, 0.92, 0.89);
const IRIS: Vec3 = Vec3::new(0.33, 0.45, 0.52);
const PUPIL: Vec3 = Vec3::new(0.04, 0.04, 0.05);
const LIPS: Vec3 = Vec3::new(0.74, 0.40, 0.40);
const HAIR: Vec3 = Vec3::new(0.2, 0.13, 0.08);
const LASH: Vec3 = Vec3::new(0.15, 0.10, 0.08);

fn xy(model: &CandideModel, i: usize) -> Vec2 {
    model.vertices.get(i).map_or(Vec2::ZERO, |v| v.truncate())
}

fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

fn distance_to_polyline(p: Vec2, pts: &[Vec2]) -> f32 {
    pts.windows(2)
        .map(|w| distance_to_segment(p, w[0], w[1]))
        .fold(f32::INFINITY, f32::min)
}

/// Signed distance to a closed polygon: negative inside (even-odd rule).
fn signed_distance_to_polygon(p: Vec2, pts: &[Vec2]) -> f32 {
    let mut inside = false;
    let mut d = f32::INFINITY;
    for i in 0..pts.len() {
        let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
        d = d.min(distance_to_segment(p, a, b));
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    if inside {
        -d
    } else {
        d
    }
}

/// 1 well inside, 0 well outside, a soft edge of width `w` around 0.
fn coverage(signed: f32, w: f32) -> f32 {
    (0.5 - signed / w).clamp(0.0, 1.0)
}

struct Features {
    brows: Vec<(Vec<Vec2>, f32)>,
    eyes: Vec<(Vec<Vec2>, Vec2, f32)>,
    lips: Vec<Vec2>,
    lip_line: Vec<Vec2>,
    nostrils: Vec<Vec2>,
    cheeks: Vec<Vec2>,
    hairline: Hairline,
}

impl Features {
    fn new(m: &CandideModel) -> Self {
        let pts = |ids: &[usize]| ids.iter().map(|&i| xy(m, i)).collect::<Vec<_>>();
        let brow = |ids: [usize; 3], lower: usize| {
            // The brow's centre line runs between its upper contour and the lower point.
            let mut line = pts(&ids);
            let drop = (xy(m, ids[1]) - xy(m, lower)) * 0.5;
            line[1] -= drop;
            line[0] -= drop * 0.4;
            line[2] -= drop * 0.6;
            (line, drop.length().max(0.01))
        };
        let eye = |opening: [usize; 8], iris: [usize; 4]| {
            let b = pts(&iris);
            let centre = b.iter().copied().sum::<Vec2>() / 4.0;
            let radius = (b[0].x - b[2].x).abs().max((b[0].y - b[1].y).abs()) * 0.62;
            (pts(&opening), centre, radius)
        };
        Features {
            brows: vec![
                brow(LEFT_BROW, LEFT_BROW_LOWER),
                brow(RIGHT_BROW, RIGHT_BROW_LOWER),
            ],
            eyes: vec![
                eye(LEFT_EYE_OPENING, LEFT_IRIS_BOX),
                eye(RIGHT_EYE_OPENING, RIGHT_IRIS_BOX),
            ],
            lips: pts(&OUTER_LIPS),
            lip_line: pts(&LIP_LINE),
            nostrils: NOSTRILS
                .iter()
                .map(|&[a, b]| (xy(m, a) + xy(m, b)) * 0.5)
                .collect(),
            cheeks: pts(&CHEEKS),
            hairline: Hairline::for_model(m),
        }
    }

    /// The albedo (sRGB, 0..1) of the face at neutral model point `p`.
    fn colour(&self, p: Vec3) -> Vec3 {
        let q = p.truncate();
        let mut c = SKIN;
        // Forehead slightly lighter, cheeks slightly redder.
        c *= 1.0 + 0.04 * (q.y - 0.3).clamp(0.0, 0.6);
        // Hair above the hairline, the same border the shell's shader draws.
        let hair = self.hairline.coverage(p);
        c = c.lerp(HAIR, hair);
        for &ch in &self.cheeks {
            let w = (1.0 - q.distance(ch + Vec2::new(0.0, 0.2)) / 0.18).clamp(0.0, 1.0);
            c = c.lerp(Vec3::new(0.88, 0.58, 0.52), 0.35 * w * w);
        }
        for &n in &self.nostrils {
            let w = (1.0 - q.distance(n) / 0.035).clamp(0.0, 1.0);
            c = c.lerp(Vec3::new(0.35, 0.2, 0.17), 0.8 * w * w);
        }
        for (line, half) in &self.brows {
            let d = distance_to_polyline(q, line);
            // Thicker toward the nose, thinner toward the temple.
            let taper = 0.55
                + 0.45
                    * ((q.x.abs() - line[0].x.abs()).abs()
                        / (line[2].x - line[0].x).abs().max(1e-3))
                    .clamp(0.0, 1.0);
            let w = coverage(d - half * 0.75 * taper, 0.012);
            c = c.lerp(BROW, 0.92 * w);
        }
        let lip = coverage(signed_distance_to_polygon(q, &self.lips), 0.012);
        c = c.lerp(LIPS, lip);
        let line = coverage(distance_to_polyline(q, &self.lip_line) - 0.004, 0.008);
        c = c.lerp(Vec3::new(0.35, 0.15, 0.15), 0.8 * line * lip.max(0.3));
        for (opening, centre, radius) in &self.eyes {
            let sd = signed_distance_to_polygon(q, opening);
            let inside = coverage(sd, 0.006);
            if inside > 0.0 {
                let r = q.distance(*centre);
                let mut e = SCLERA;
                e = e.lerp(
                    IRIS * (0.8 + 0.4 * (r / radius)),
                    coverage(r - radius, 0.006),
                );
                e = e.lerp(PUPIL, coverage(r - radius * 0.42, 0.005));
                // Shadow of the upper lid across the eyeball.
                let top = opening.iter().map(|p| p.y).fold(f32::MIN, f32::max);
                e *= 1.0 - 0.25 * coverage(top - q.y - 0.02, 0.02);
                c = c.lerp(e, inside);
            }
            // Lash line along the opening's edge, darker on the upper lid.
            let upper = q.y > centre.y;
            let lash = coverage(sd.abs() - if upper { 0.006 } else { 0.003 }, 0.006);
            c = c.lerp(LASH, lash * if upper { 0.9 } else { 0.45 });
        }
        c
    }
}

/// Paints the default face texture, `size`×`size` texels, in `model`'s UV layout.
pub fn paint_default_texture(model: &CandideModel, size: u32) -> RgbaImage {
    let features = Features::new(model);
    let mut img = RgbaImage::from_pixel(size, size, to_rgba(SKIN));
    let shade = |face: usize, w: [f32; 3]| {
        let p = model.faces[face].map(|i| model.vertices[i as usize]);
        Some(to_rgba(
            features.colour(p[0] * w[0] + p[1] * w[1] + p[2] * w[2]),
        ))
    };
    // The triangles with a vertex the .wfm leaves untextured (the rim over the temples
    // and jaw) are drawn with the texture coordinates the head completes for them: paint
    // those first, so the face's own triangles win where they overlap in the layout.
    let uvs = super::layout::complete_uvs(model);
    let textured = |i: u32| model.textured.get(i as usize).copied().unwrap_or(false);
    let completed = model
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| !f.iter().all(|&i| textured(i)))
        .map(|(face, f)| (face, f.map(|i| uvs[i as usize])));
    rasterize_triangles(&mut img, completed, PAINT_MARGIN, shade);
    // The colour is a function of the 3-D point, so it extends past the mask's border:
    // wide enough that the mip levels the shell's edge samples hold no plain fill.
    rasterize_mask(model, &mut img, PAINT_MARGIN, shade);
    img
}

/// Texture coordinates to texel coordinates in a texture of `size` (texel centres at
/// whole numbers).
pub fn uv_to_texel(uv: Vec2, size: Vec2) -> Vec2 {
    uv * size - Vec2::splat(0.5)
}

/// Rasterises every textured mask triangle of `model` into `img` in texture space
/// (texel centre `uv · size − ½`): `shade(face, [w0, w1, w2])` gets the barycentric
/// coordinates of each texel and gives its colour, or `None` to leave it. `margin`
/// texels (at least one and a half) are shaded outside each triangle, with its
/// barycentric coordinates extrapolated, where no triangle covers them, so that
/// filtering never reaches unshaded texels.
pub fn rasterize_mask(
    model: &CandideModel,
    img: &mut RgbaImage,
    margin: f32,
    shade: impl FnMut(usize, [f32; 3]) -> Option<Rgba<u8>>,
) {
    let textured = |i: u32| model.textured.get(i as usize).copied().unwrap_or(false);
    let faces = model
        .faces
        .iter()
        .enumerate()
        .filter(|(_, f)| f.iter().all(|&i| textured(i)))
        .map(|(face, f)| (face, f.map(|i| model.uvs[i as usize])));
    rasterize_triangles(img, faces, margin, shade);
}

/// Rasterises triangles given in texture coordinates, as [`rasterize_mask`] does.
fn rasterize_triangles(
    img: &mut RgbaImage,
    triangles: impl Iterator<Item = (usize, [Vec2; 3])>,
    margin: f32,
    mut shade: impl FnMut(usize, [f32; 3]) -> Option<Rgba<u8>>,
) {
    let (width, height) = img.dimensions();
    let mut covered = vec![false; (width * height) as usize];
    let size = Vec2::new(width as f32, height as f32);
    for (face, uv) in triangles {
        let uv = uv.map(|t| uv_to_texel(t, size));
        let area = (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]);
        if area.abs() < 1e-9 {
            continue;
        }
        let reach = margin.max(1.5);
        let lo = uv[0].min(uv[1]).min(uv[2]).floor() - Vec2::splat(reach.ceil());
        let hi = uv[0].max(uv[1]).max(uv[2]).ceil() + Vec2::splat(reach.ceil());
        let margin = reach / area.abs().sqrt();
        for y in lo.y.max(0.0) as u32..=(hi.y.min(size.y - 1.0)) as u32 {
            for x in lo.x.max(0.0) as u32..=(hi.x.min(size.x - 1.0)) as u32 {
                let q = Vec2::new(x as f32, y as f32);
                let w1 = (q - uv[0]).perp_dot(uv[2] - uv[0]) / area;
                let w2 = (uv[1] - uv[0]).perp_dot(q - uv[0]) / area;
                let w0 = 1.0 - w1 - w2;
                let idx = (y * width + x) as usize;
                let inside = w0.min(w1).min(w2) >= 0.0;
                if w0.min(w1).min(w2) < -margin || (covered[idx] && !inside) {
                    continue;
                }
                if let Some(c) = shade(face, [w0, w1, w2]) {
                    img.put_pixel(x, y, c);
                    covered[idx] |= inside;
                }
            }
        }
    }
}

/// Texels painted past the mask's border by [`paint_default_texture`].
const PAINT_MARGIN: f32 = 16.0;

fn to_rgba(c: Vec3) -> Rgba<u8> {
    let c = (c.clamp(Vec3::ZERO, Vec3::ONE) * 255.0).round();
    Rgba([c.x as u8, c.y as u8, c.z as u8, 255])
}

/// The average skin colour (linear RGB) of `texture` at skin-only vertices of `model`:
/// the shell and neck are tinted with it so that they match any face texture.
pub fn skin_tone(model: &CandideModel, texture: &RgbaImage) -> Vec3 {
    let (w, h) = texture.dimensions();
    let mut sum = Vec3::ZERO;
    let mut n = 0.0;
    for &i in &SKIN_SAMPLES {
        let Some(uv) = model.uvs.get(i) else { continue };
        if !model.textured.get(i).copied().unwrap_or(false) {
            continue;
        }
        let x = ((uv.x * w as f32) as u32).min(w - 1);
        let y = ((uv.y * h as f32) as u32).min(h - 1);
        let p = texture.get_pixel(x, y);
        sum += Vec3::new(
            srgb_to_linear(p[0]),
            srgb_to_linear(p[1]),
            srgb_to_linear(p[2]),
        );
        n += 1.0;
    }
    if n == 0.0 {
        return Vec3::new(
            srgb_to_linear(219),
            srgb_to_linear(171),
            srgb_to_linear(143),
        );
    }
    sum / n
}

fn srgb_to_linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}
