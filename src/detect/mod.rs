//! Viola–Jones face detection with OpenCV's own trained cascades, giving OpenCV's boxes.
//!
//! The pipeline is `detectMultiScale`'s: grayscale → histogram equalisation (by the
//! caller, see [`prepare`]) → for every pyramid level a window scan with the boosted
//! cascade → grouping of the raw windows → clipping to the image.

mod batch;
mod cascade;
mod chain;
mod group;
mod integral;
mod preprocess;
mod resize;
mod scan;
mod upright;

pub use cascade::{
    Cascade, CascadeError, FeatureType, HaarFeature, Node, Stage, WeakTree, WinRect, NAMED_CASCADES,
};
pub use chain::{ChainDetection, DetectorChain, DEFAULT_CHAIN};
pub use group::group_rectangles;
pub use integral::IntegralImage;
pub use preprocess::{equalize_hist, to_gray};
pub use resize::resize_linear;
pub use scan::{scale_levels, scan_level, ScaleLevel};
pub use upright::UprightView;

use image::GrayImage;
use rayon::prelude::*;

/// A face box `[x, y, w, h]` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Rect {
    pub x: i32,
    pub y: i32,
    pub w: i32,
    pub h: i32,
}

impl Rect {
    pub fn area(&self) -> i64 {
        self.w.max(0) as i64 * self.h.max(0) as i64
    }

    /// Intersection over union.
    pub fn iou(&self, o: &Rect) -> f64 {
        let x0 = self.x.max(o.x);
        let y0 = self.y.max(o.y);
        let x1 = (self.x + self.w).min(o.x + o.w);
        let y1 = (self.y + self.h).min(o.y + o.h);
        let inter = (x1 - x0).max(0) as i64 * (y1 - y0).max(0) as i64;
        let union = self.area() + o.area() - inter;
        if union <= 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }

    pub fn to_array(&self) -> [i32; 4] {
        [self.x, self.y, self.w, self.h]
    }
}

/// Settings of [`detect`], with `detectMultiScale`'s meaning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectParams {
    /// Ratio between pyramid levels (> 1).
    pub scale_factor: f64,
    /// A face needs more than this many raw windows.
    pub min_neighbors: u32,
    /// Smallest window, pixels.
    pub min_size: u32,
    /// Largest window, pixels (`None`: the image).
    pub max_size: Option<u32>,
    /// Scan pyramid levels in parallel (rayon's current pool).
    pub parallel: bool,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams {
            scale_factor: 1.1,
            min_neighbors: 3,
            min_size: 30,
            max_size: None,
            parallel: false,
        }
    }
}

/// Grayscale and equalise an RGB image, as the dissertation's program (and the parity
/// reference) prepare detector input.
pub fn prepare(rgb: &image::RgbImage) -> GrayImage {
    equalize_hist(&to_gray(rgb))
}

/// Every raw window the cascade accepts, before grouping, in scan order.
pub fn detect_raw(cascade: &Cascade, gray: &GrayImage, p: &DetectParams) -> Vec<Rect> {
    if gray.width() == 0 || gray.height() == 0 {
        return Vec::new();
    }
    let levels = scale_levels(
        cascade,
        gray.width(),
        gray.height(),
        p.scale_factor,
        (p.min_size, p.min_size),
        p.max_size.map(|m| (m, m)),
    );
    if p.parallel {
        levels
            .par_iter()
            .map(|l| scan_level(cascade, gray, l))
            .collect::<Vec<_>>()
            .concat()
    } else {
        levels
            .iter()
            .flat_map(|l| scan_level(cascade, gray, l))
            .collect()
    }
}

/// Detects faces in a prepared (gray, equalised) image: OpenCV's `detectMultiScale`.
pub fn detect(cascade: &Cascade, gray: &GrayImage, p: &DetectParams) -> Vec<Rect> {
    let raw = detect_raw(cascade, gray, p);
    let (w, h) = (gray.width() as i32, gray.height() as i32);
    group_rectangles(&raw, p.min_neighbors, 0.2)
        .into_iter()
        .filter_map(|(r, _)| {
            // Clip to the image, dropping boxes with nothing left.
            let x0 = r.x.max(0);
            let y0 = r.y.max(0);
            let x1 = (r.x + r.w).min(w);
            let y1 = (r.y + r.h).min(h);
            (x1 > x0 && y1 > y0).then_some(Rect {
                x: x0,
                y: y0,
                w: x1 - x0,
                h: y1 - y0,
            })
        })
        .collect()
}

/// Detection in a region of interest around a face seen in the previous frame: the box
/// grown by `margin` (a share of its size) on each side, windows between `1/band` and
/// `band` times the previous size. Much cheaper than a full scan.
pub fn detect_roi(
    cascade: &Cascade,
    gray: &GrayImage,
    previous: Rect,
    margin: f64,
    band: f64,
    p: &DetectParams,
) -> Vec<Rect> {
    let (w, h) = (gray.width() as i32, gray.height() as i32);
    let grow_x = (previous.w as f64 * margin).round() as i32;
    let grow_y = (previous.h as f64 * margin).round() as i32;
    let x0 = (previous.x - grow_x).clamp(0, w);
    let y0 = (previous.y - grow_y).clamp(0, h);
    let x1 = (previous.x + previous.w + grow_x).clamp(0, w);
    let y1 = (previous.y + previous.h + grow_y).clamp(0, h);
    if x1 - x0 < cascade.window.0 as i32 || y1 - y0 < cascade.window.1 as i32 {
        return Vec::new();
    }
    let crop = image::imageops::crop_imm(
        gray,
        x0 as u32,
        y0 as u32,
        (x1 - x0) as u32,
        (y1 - y0) as u32,
    )
    .to_image();
    let size = previous.w.max(previous.h) as f64;
    let params = DetectParams {
        min_size: ((size / band) as u32).max(p.min_size.min(size as u32)),
        max_size: Some((size * band).ceil() as u32),
        ..*p
    };
    detect(cascade, &crop, &params)
        .into_iter()
        .map(|r| Rect {
            x: r.x + x0,
            y: r.y + y0,
            ..r
        })
        .collect()
}
