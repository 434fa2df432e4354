//! Rolled faces: the cascades find faces within about ±12° of upright, so a rolled face
//! is searched for in a copy of the image (or of a region) turned upright.
//!
//! An [`UprightView`] of size `w × h` turned by `θ` about the image point `c` shows, at
//! its pixel `q`, the image at `c + R(θ)(q − m)`, with `m` the view's centre and `R(θ)`
//! the rotation by `θ` in image axes (y down, so positive `θ` turns clockwise on screen).
//! A face rolled by `θ` in the image is upright in the view.
//!
//! ```
//! use facemirror::detect::UprightView;
//! let img = image::GrayImage::from_fn(9, 9, |x, y| image::Luma([(x * 10 + y) as u8]));
//! let v = UprightView::new(&img, [4.0, 4.0], 0.0, 9, 9);
//! assert_eq!(v.image.get_pixel(2, 3)[0], 23);
//! let q = UprightView::new(&img, [4.0, 4.0], std::f64::consts::FRAC_PI_2, 9, 9);
//! // A quarter turn: the view's +x is the image's +y.
//! let p = q.to_image([5.0, 4.0]);
//! assert!((p[0] - 4.0).abs() < 1e-9 && (p[1] - 5.0).abs() < 1e-9);
//! ```

use image::{GrayImage, Luma};

use super::Rect;

/// A turned copy of an image or of a region of it.
#[derive(Debug, Clone)]
pub struct UprightView {
    pub image: GrayImage,
    /// The point at the view's centre, in the pixels of the image the view was sampled
    /// from (the image itself, or its copy reduced `reduction` times).
    pub centre: [f64; 2],
    /// How far the view is turned, radians.
    pub angle: f64,
    /// Image pixels per view pixel (1, or the factor of a reduced copy).
    pub reduction: u32,
}

impl UprightView {
    /// Samples the view (bilinear, the border repeated outside the image).
    pub fn new(gray: &GrayImage, centre: [f64; 2], angle: f64, w: u32, h: u32) -> UprightView {
        let mut view = UprightView {
            image: GrayImage::new(w.max(1), h.max(1)),
            centre,
            angle,
            reduction: 1,
        };
        if gray.width() == 0 || gray.height() == 0 {
            return view;
        }
        let (gw, gh) = (gray.width() as usize, gray.height() as usize);
        let raw = gray.as_raw();
        let at = |x: usize, y: usize| raw[y * gw + x] as f32;
        let (sin, cos) = angle.sin_cos();
        let (mx, my) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
        for (qx, qy, px) in view.image.enumerate_pixels_mut() {
            let (u, v) = (qx as f64 - mx, qy as f64 - my);
            let x = (centre[0] + cos * u - sin * v).clamp(0.0, (gw - 1) as f64);
            let y = (centre[1] + sin * u + cos * v).clamp(0.0, (gh - 1) as f64);
            let (x0, y0) = (x as usize, y as usize);
            let (x1, y1) = ((x0 + 1).min(gw - 1), (y0 + 1).min(gh - 1));
            let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
            let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
            let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
            *px = Luma([(top + (bottom - top) * fy).round() as u8]);
        }
        view
    }

    /// The whole image turned by `angle` about its centre, in a view of the same size.
    pub fn whole(gray: &GrayImage, angle: f64) -> UprightView {
        let centre = [
            (gray.width() as f64 - 1.0) / 2.0,
            (gray.height() as f64 - 1.0) / 2.0,
        ];
        UprightView::new(gray, centre, angle, gray.width(), gray.height())
    }

    /// The whole image reduced `factor` times (means of `factor × factor` blocks, so a
    /// scan of it costs about `1/factor²` and sees no aliasing) and turned by `angle`.
    pub fn whole_reduced(gray: &GrayImage, angle: f64, factor: u32) -> UprightView {
        let f = factor.max(1);
        if f == 1 {
            return UprightView::whole(gray, angle);
        }
        let (w, h) = (gray.width() / f, gray.height() / f);
        let small = GrayImage::from_fn(w.max(1), h.max(1), |x, y| {
            let mut sum = 0u32;
            for dy in 0..f {
                for dx in 0..f {
                    let (sx, sy) = (
                        (x * f + dx).min(gray.width() - 1),
                        (y * f + dy).min(gray.height() - 1),
                    );
                    sum += gray.get_pixel(sx, sy)[0] as u32;
                }
            }
            Luma([((sum + f * f / 2) / (f * f)) as u8])
        });
        let mut view = UprightView::whole(&small, angle);
        view.reduction = f;
        view
    }

    /// The image point shown at view point `q`.
    pub fn to_image(&self, q: [f64; 2]) -> [f64; 2] {
        let (sin, cos) = self.angle.sin_cos();
        let (mx, my) = (
            (self.image.width() as f64 - 1.0) / 2.0,
            (self.image.height() as f64 - 1.0) / 2.0,
        );
        let (u, v) = (q[0] - mx, q[1] - my);
        let p = [
            self.centre[0] + cos * u - sin * v,
            self.centre[1] + sin * u + cos * v,
        ];
        // A reduced copy's pixel centre x is the image's (x + ½)·f − ½.
        let f = self.reduction.max(1) as f64;
        [(p[0] + 0.5) * f - 0.5, (p[1] + 0.5) * f - 0.5]
    }

    /// The image's bounding box of a box of the view.
    pub fn box_to_image(&self, r: Rect) -> Rect {
        let corners = [
            [r.x as f64, r.y as f64],
            [(r.x + r.w) as f64, r.y as f64],
            [r.x as f64, (r.y + r.h) as f64],
            [(r.x + r.w) as f64, (r.y + r.h) as f64],
        ]
        .map(|c| self.to_image(c));
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for c in corners {
            for k in 0..2 {
                lo[k] = lo[k].min(c[k]);
                hi[k] = hi[k].max(c[k]);
            }
        }
        Rect {
            x: lo[0].round() as i32,
            y: lo[1].round() as i32,
            w: (hi[0] - lo[0]).round().max(1.0) as i32,
            h: (hi[1] - lo[1]).round().max(1.0) as i32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn view_pixels_show_the_image_at_their_points() {
        // A linear ramp: bilinear sampling gives its exact value anywhere inside.
        let img = GrayImage::from_fn(60, 40, |x, y| Luma([(x + 2 * y) as u8]));
        let v = UprightView::new(&img, [30.0, 20.0], 0.4, 31, 21);
        for (qx, qy) in [(5u32, 5u32), (15, 10), (25, 17), (0, 20)] {
            let p = v.to_image([qx as f64, qy as f64]);
            let got = v.image.get_pixel(qx, qy)[0] as f64;
            assert!(
                (got - (p[0] + 2.0 * p[1])).abs() <= 0.51,
                "at {qx},{qy}: {got}"
            );
        }
        let c = v.to_image([15.0, 10.0]);
        assert!((c[0] - 30.0).abs() < 1e-9 && (c[1] - 20.0).abs() < 1e-9);
    }

    #[test]
    fn a_turned_view_undoes_a_turn() {
        // A bright bar along the image's diagonal at 30° appears horizontal in the view.
        let a = 30f64.to_radians();
        let img = GrayImage::from_fn(101, 101, |x, y| {
            let (u, v) = (x as f64 - 50.0, y as f64 - 50.0);
            let across = -a.sin() * u + a.cos() * v;
            Luma([if across.abs() < 3.0 { 250 } else { 10 }])
        });
        let v = UprightView::whole(&img, a);
        for x in 20..80 {
            assert!(v.image.get_pixel(x, 50)[0] > 200, "x {x}");
            assert!(v.image.get_pixel(x, 40)[0] < 60, "x {x}");
        }
    }

    #[test]
    fn a_reduced_view_maps_back_to_the_full_image() {
        let img = GrayImage::from_fn(80, 60, |x, y| Luma([(x + 2 * y) as u8]));
        let v = UprightView::whole_reduced(&img, 0.0, 2);
        assert_eq!(v.image.dimensions(), (40, 30));
        // Reduced pixel (10, 5) averages image pixels 20–21 × 10–11, centred on 20.5, 10.5.
        let p = v.to_image([10.0, 5.0]);
        assert!((p[0] - 20.5).abs() < 1e-9 && (p[1] - 10.5).abs() < 1e-9);
        assert_eq!(v.image.get_pixel(10, 5)[0], (20.5f64 + 21.0).round() as u8);
    }

    #[test]
    fn boxes_map_back_around_their_centre() {
        let img = GrayImage::new(200, 100);
        let v = UprightView::whole(&img, 0.3);
        let r = Rect {
            x: 80,
            y: 30,
            w: 40,
            h: 40,
        };
        let b = v.box_to_image(r);
        let c = v.to_image([100.0, 50.0]);
        assert!(((b.x + b.w / 2) as f64 - c[0]).abs() <= 1.0);
        assert!(((b.y + b.h / 2) as f64 - c[1]).abs() <= 1.0);
        assert!(b.w > 40 && b.h > 40);
    }
}
