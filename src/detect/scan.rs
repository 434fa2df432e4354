//! The multi-scale window scan of `detectMultiScale`, evaluated as OpenCV evaluates it.
//!
//! For every scale `s = 1.1^k` (windows between the minimum and maximum size) the image is
//! resized to `round(W/s)×round(H/s)`, its integral images are built, and the training
//! window is moved over it in steps of 2 pixels (1 from `s ≥ 2` on). A window whose first
//! stage already fails skips the next position. Each window is variance-normalised:
//! feature values are divided by `sqrt(A·Σv² − (Σv)²)` over the window less a 1-pixel
//! border (`A` its area), and windows of almost no contrast are rejected outright.

use image::GrayImage;

use super::cascade::{Cascade, FeatureType, WinRect};
use super::integral::IntegralImage;
use super::resize::resize_linear;
use super::Rect;

/// Offsets of a rectangle's four corners in a table with row length `stride`.
fn corner_offsets(r: &WinRect, stride: i32) -> [i32; 4] {
    [
        r.x + stride * r.y,
        r.x + r.w + stride * r.y,
        r.x + stride * (r.y + r.h),
        r.x + r.w + stride * (r.y + r.h),
    ]
}

/// The same for a rectangle rotated by 45° in the tilted table.
fn tilted_offsets(r: &WinRect, stride: i32) -> [i32; 4] {
    [
        r.x + stride * r.y,
        r.x - r.h + stride * (r.y + r.h),
        r.x + r.w + stride * (r.y + r.w),
        r.x + r.w - r.h + stride * (r.y + r.w + r.h),
    ]
}

#[inline(always)]
fn sum4(t: &[i32], base: usize, o: &[i32; 4]) -> i32 {
    // Offsets are validated against the window, and windows lie inside the table.
    let at = |k: usize| t[(base as i64 + o[k] as i64) as usize];
    at(0)
        .wrapping_sub(at(1))
        .wrapping_sub(at(2))
        .wrapping_add(at(3))
}

/// A Haar feature compiled for one table stride.
#[derive(Clone, Copy)]
struct HaarOpt {
    ofs: [[i32; 4]; 3],
    weight: [f32; 3],
    tilted: bool,
}

impl HaarOpt {
    #[inline(always)]
    fn value(&self, ii: &IntegralImage, base: usize) -> f32 {
        let t = if self.tilted { &ii.tilted } else { &ii.sum };
        let mut v = self.weight[0] * sum4(t, base, &self.ofs[0]) as f32
            + self.weight[1] * sum4(t, base, &self.ofs[1]) as f32;
        if self.weight[2] != 0.0 {
            v += self.weight[2] * sum4(t, base, &self.ofs[2]) as f32;
        }
        v
    }
}

/// A weak classifier with one split, the common case, laid out for the hot loop.
#[derive(Clone, Copy)]
struct HaarStump {
    f: HaarOpt,
    threshold: f32,
    left: f32,
    right: f32,
}

#[derive(Clone, Copy)]
struct LbpStump {
    ofs: [i32; 16],
    subset: [i32; 8],
    left: f32,
    right: f32,
}

impl LbpStump {
    #[inline(always)]
    fn code(&self, t: &[i32], base: usize) -> usize {
        let o = &self.ofs;
        let s = |a: usize, b: usize, c: usize, d: usize| sum4(t, base, &[o[a], o[b], o[c], o[d]]);
        let c = s(5, 6, 9, 10);
        ((s(0, 1, 4, 5) >= c) as usize) << 7
            | ((s(1, 2, 5, 6) >= c) as usize) << 6
            | ((s(2, 3, 6, 7) >= c) as usize) << 5
            | ((s(6, 7, 10, 11) >= c) as usize) << 4
            | ((s(10, 11, 14, 15) >= c) as usize) << 3
            | ((s(9, 10, 13, 14) >= c) as usize) << 2
            | ((s(8, 9, 12, 13) >= c) as usize) << 1
            | (s(4, 5, 8, 9) >= c) as usize
    }
}

enum Compiled {
    HaarStumps(Vec<HaarStump>),
    HaarTrees(Vec<HaarOpt>),
    LbpStumps(Vec<LbpStump>),
}

/// A cascade bound to one table stride.
struct Bound<'c> {
    cascade: &'c Cascade,
    compiled: Compiled,
    norm: [i32; 4],
    norm_area: f64,
}

impl<'c> Bound<'c> {
    fn new(cascade: &'c Cascade, stride: i32) -> Self {
        let (w, h) = (cascade.window.0 as i32, cascade.window.1 as i32);
        let norm_rect = WinRect {
            x: 1,
            y: 1,
            w: w - 2,
            h: h - 2,
        };
        let haar = |fi: u32| {
            let f = &cascade.haar_features[fi as usize];
            let off = if f.tilted {
                tilted_offsets
            } else {
                corner_offsets
            };
            HaarOpt {
                ofs: [
                    off(&f.rects[0].0, stride),
                    off(&f.rects[1].0, stride),
                    off(&f.rects[2].0, stride),
                ],
                weight: [f.rects[0].1, f.rects[1].1, f.rects[2].1],
                tilted: f.tilted,
            }
        };
        let stumps = cascade.max_tree_nodes() == 1;
        let compiled = match (cascade.feature_type, stumps) {
            (FeatureType::Haar, true) => Compiled::HaarStumps(
                cascade
                    .trees
                    .iter()
                    .map(|t| {
                        let n = cascade.nodes[t.first_node as usize];
                        HaarStump {
                            f: haar(n.feature),
                            threshold: n.threshold,
                            left: cascade.leaves[t.first_leaf as usize],
                            right: cascade.leaves[t.first_leaf as usize + 1],
                        }
                    })
                    .collect(),
            ),
            (FeatureType::Haar, false) => {
                Compiled::HaarTrees((0..cascade.haar_features.len() as u32).map(haar).collect())
            }
            (FeatureType::Lbp, _) => Compiled::LbpStumps(
                cascade
                    .trees
                    .iter()
                    .map(|t| {
                        let ni = t.first_node as usize;
                        let n = cascade.nodes[ni];
                        let r = cascade.lbp_features[n.feature as usize];
                        let mut ofs = [0i32; 16];
                        let mut place = |r: WinRect, k: [usize; 4]| {
                            let c = corner_offsets(&r, stride);
                            for (i, &kk) in k.iter().enumerate() {
                                ofs[kk] = c[i];
                            }
                        };
                        place(r, [0, 1, 4, 5]);
                        place(
                            WinRect {
                                x: r.x + 2 * r.w,
                                ..r
                            },
                            [2, 3, 6, 7],
                        );
                        place(
                            WinRect {
                                x: r.x + 2 * r.w,
                                y: r.y + 2 * r.h,
                                ..r
                            },
                            [10, 11, 14, 15],
                        );
                        place(
                            WinRect {
                                y: r.y + 2 * r.h,
                                ..r
                            },
                            [8, 9, 12, 13],
                        );
                        let mut subset = [0i32; 8];
                        subset.copy_from_slice(&cascade.subsets[ni * 8..ni * 8 + 8]);
                        LbpStump {
                            ofs,
                            subset,
                            left: cascade.leaves[t.first_leaf as usize],
                            right: cascade.leaves[t.first_leaf as usize + 1],
                        }
                    })
                    .collect(),
            ),
        };
        Bound {
            cascade,
            compiled,
            norm: corner_offsets(&norm_rect, stride),
            norm_area: (norm_rect.w * norm_rect.h) as f64,
        }
    }

    /// OpenCV's `runAt`: 1 accepted, `-k` rejected at stage `k` (0: the first stage),
    /// -1 also for a window of too little contrast.
    #[inline]
    fn run_at(&self, ii: &IntegralImage, base: usize) -> i32 {
        let c = self.cascade;
        match &self.compiled {
            Compiled::LbpStumps(stumps) => {
                let mut first = 0usize;
                for (si, st) in c.stages.iter().enumerate() {
                    let n = st.tree_count as usize;
                    let mut sum = 0f64;
                    for s in &stumps[first..first + n] {
                        let code = s.code(&ii.sum, base);
                        let bit = s.subset[code >> 5] & (1 << (code & 31));
                        sum += if bit != 0 { s.left } else { s.right } as f64;
                    }
                    if sum < st.threshold as f64 {
                        return -(si as i32);
                    }
                    first += n;
                }
                1
            }
            haar => {
                let valsum = sum4(&ii.sum, base, &self.norm);
                let valsq = sum4(&ii.sq_sum, base, &self.norm) as u32;
                let nf = self.norm_area * valsq as f64 - valsum as f64 * valsum as f64;
                if nf <= 0.0 {
                    return -1;
                }
                let inv = (1.0 / nf.sqrt()) as f32;
                if self.norm_area * inv as f64 >= 0.1 {
                    return -1;
                }
                match haar {
                    Compiled::HaarStumps(stumps) => {
                        let mut first = 0usize;
                        for (si, st) in c.stages.iter().enumerate() {
                            let n = st.tree_count as usize;
                            let mut sum = 0f64;
                            for s in &stumps[first..first + n] {
                                let v = s.f.value(ii, base) * inv;
                                sum += if v < s.threshold { s.left } else { s.right } as f64;
                            }
                            if sum < st.threshold as f64 {
                                return -(si as i32);
                            }
                            first += n;
                        }
                        1
                    }
                    Compiled::HaarTrees(features) => {
                        for (si, st) in c.stages.iter().enumerate() {
                            let mut sum = 0f64;
                            for t in &c.trees
                                [st.first_tree as usize..(st.first_tree + st.tree_count) as usize]
                            {
                                let mut idx = 0i32;
                                loop {
                                    let n = &c.nodes[(t.first_node as i32 + idx) as usize];
                                    let v = features[n.feature as usize].value(ii, base) * inv;
                                    idx = if v < n.threshold { n.left } else { n.right };
                                    if idx <= 0 {
                                        break;
                                    }
                                }
                                sum += c.leaves[(t.first_leaf as i32 - idx) as usize] as f64;
                            }
                            if sum < st.threshold as f64 {
                                return -(si as i32);
                            }
                        }
                        1
                    }
                    Compiled::LbpStumps(_) => unreachable!("handled above"),
                }
            }
        }
    }
}

/// One pyramid level of the scan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleLevel {
    pub scale: f32,
    /// Size of the resized image.
    pub width: u32,
    pub height: u32,
    pub step: u32,
    /// Detected window size in original pixels.
    pub window: (u32, u32),
}

/// The levels `detectMultiScale` visits for an image of `width`×`height`.
pub fn scale_levels(
    cascade: &Cascade,
    width: u32,
    height: u32,
    scale_factor: f64,
    min: (u32, u32),
    max: Option<(u32, u32)>,
) -> Vec<ScaleLevel> {
    let (ow, oh) = (cascade.window.0 as f64, cascade.window.1 as f64);
    let max = max
        .filter(|m| m.0 > 0 && m.1 > 0)
        .unwrap_or((width, height));
    let mut levels = Vec::new();
    let mut factor = 1.0f64;
    loop {
        let win = (
            (ow * factor).round_ties_even() as i64,
            (oh * factor).round_ties_even() as i64,
        );
        if win.0 > max.0 as i64
            || win.1 > max.1 as i64
            || win.0 > width as i64
            || win.1 > height as i64
        {
            break;
        }
        if win.0 >= min.0 as i64 && win.1 >= min.1 as i64 {
            let s = factor as f32;
            let sw = (width as f32 / s).round_ties_even() as u32;
            let sh = (height as f32 / s).round_ties_even() as u32;
            let window = (
                (cascade.window.0 as f32 * s).round_ties_even() as u32,
                (cascade.window.1 as f32 * s).round_ties_even() as u32,
            );
            levels.push(ScaleLevel {
                scale: s,
                width: sw,
                height: sh,
                step: if s >= 2.0 { 1 } else { 2 },
                window,
            });
        }
        factor *= scale_factor;
        if levels.len() > 10_000 {
            break;
        }
    }
    levels
}

/// Every accepted window of one level, in original image pixels.
pub fn scan_level(cascade: &Cascade, gray: &GrayImage, level: &ScaleLevel) -> Vec<Rect> {
    let img = resize_linear(gray, level.width, level.height);
    let ii = IntegralImage::new(&img, cascade.has_tilted_features());
    let bound = Bound::new(cascade, ii.stride as i32);
    let (ow, oh) = (cascade.window.0 as usize, cascade.window.1 as usize);
    // Window origins run over [0, W + 1 − w) × [0, H + 1 − h) of the (W+1)×(H+1) tables.
    let xs = (ii.width + 1).saturating_sub(ow);
    let ys = (ii.height + 1).saturating_sub(oh);
    let step = level.step as usize;
    let mut out = Vec::new();
    for y in (0..ys).step_by(step) {
        let mut x = 0;
        while x < xs {
            // Within these bounds OpenCV's own window check (`setWindow`) always passes.
            let r = bound.run_at(&ii, y * ii.stride + x);
            if r > 0 {
                out.push(Rect {
                    x: (x as f32 * level.scale).round_ties_even() as i32,
                    y: (y as f32 * level.scale).round_ties_even() as i32,
                    w: level.window.0 as i32,
                    h: level.window.1 as i32,
                });
            }
            if r == 0 {
                x += step;
            }
            x += step;
        }
    }
    out
}
