//! The multi-scale window scan of `detectMultiScale`, evaluated as OpenCV evaluates it.
//!
//! For every scale `s = 1.1^k` (windows between the minimum and maximum size) the image is
//! resized to `round(W/s)×round(H/s)`, its integral images are built, and the training
//! window is moved over it in steps of 2 pixels (1 from `s ≥ 2` on). A window whose first
//! stage already fails skips the next position. Each window is variance-normalised:
//! feature values are divided by `sqrt(A·Σv² − (Σv)²)` over the window less a 1-pixel
//! border (`A` its area), and windows of almost no contrast are rejected outright.
//! Where the CPU has AVX2, a Haar cascade's first stages run on eight windows of a row
//! at once ([`super::batch`]), with the same results.

use image::GrayImage;

use super::batch::{BatchStages, Early, Planes, LANES};
use super::cascade::{Cascade, FeatureType, WinRect};
use super::integral::IntegralImage;
use super::resize::resize_linear;

/// Stages run eight windows at a time (`None`: one window at a time throughout). Ten
/// measured best on faces68/val for `alt`, `alt2` and `default` (of 4–20 and all; six
/// before a corner became one offset into one buffer).
const BATCH_STAGES: Option<usize> = Some(10);
use super::Rect;

/// Offsets of a rectangle's four corners from the window origin in a table with row
/// length `stride`. The loader checked that every rectangle lies in the window, so no
/// offset is negative.
fn corner_offsets(r: &WinRect, stride: i32) -> [u32; 4] {
    [
        r.x + stride * r.y,
        r.x + r.w + stride * r.y,
        r.x + stride * (r.y + r.h),
        r.x + r.w + stride * (r.y + r.h),
    ]
    .map(|o| o.max(0) as u32)
}

/// The same for a rectangle rotated by 45° in the tilted table.
fn tilted_offsets(r: &WinRect, stride: i32) -> [u32; 4] {
    [
        r.x + stride * r.y,
        r.x - r.h + stride * (r.y + r.h),
        r.x + r.w + stride * (r.y + r.w),
        r.x + r.w - r.h + stride * (r.y + r.w + r.h),
    ]
    .map(|o| o.max(0) as u32)
}

/// `p₀ − p₁ − p₂ + p₃` over a window's slice of a table.
#[inline(always)]
fn sum4(win: &[i32], o: &[u32; 4]) -> i32 {
    let at = |k: usize| at(win, o[k]);
    at(0)
        .wrapping_sub(at(1))
        .wrapping_sub(at(2))
        .wrapping_add(at(3))
}

/// One table entry at a corner offset, without a bounds check in release builds.
#[inline(always)]
fn at(win: &[i32], o: u32) -> i32 {
    debug_assert!((o as usize) < win.len());
    // SAFETY: `Cascade::validate` keeps every rectangle (upright or tilted) inside the
    // training window, so a corner offset is at most `w + stride·h` from the window
    // origin, and `scan_level` only visits origins whose window ends inside the
    // (W+1)×(H+1) table: origin + offset ≤ H·stride + W < table length = win.len() + origin.
    unsafe { *win.get_unchecked(o as usize) }
}

/// A window's slices of the upright and tilted sum tables.
struct Window<'a> {
    sum: &'a [i32],
    tilted: &'a [i32],
}

/// A Haar feature compiled for one table stride.
#[derive(Clone, Copy)]
struct HaarOpt {
    ofs: [[u32; 4]; 3],
    weight: [f32; 3],
    tilted: bool,
}

impl HaarOpt {
    /// `Σ wᵢ·Sᵢ` in single precision, in OpenCV's order of operations.
    #[inline(always)]
    fn value(&self, w: &Window) -> f32 {
        let t = if self.tilted { w.tilted } else { w.sum };
        let mut v = self.weight[0] * sum4(t, &self.ofs[0]) as f32
            + self.weight[1] * sum4(t, &self.ofs[1]) as f32;
        if self.weight[2] != 0.0 {
            v += self.weight[2] * sum4(t, &self.ofs[2]) as f32;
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

/// A split of a weak tree with its feature inlined.
#[derive(Clone, Copy)]
struct HaarTreeNode {
    f: HaarOpt,
    threshold: f32,
    left: i32,
    right: i32,
}

#[derive(Clone, Copy)]
struct LbpStump {
    ofs: [u32; 16],
    subset: [i32; 8],
    left: f32,
    right: f32,
}

impl LbpStump {
    /// The leaf for pattern `code`: left when the code is in the split's category set.
    #[inline(always)]
    fn leaf(&self, code: usize) -> f32 {
        if self.subset[(code >> 5) & 7] & (1 << (code & 31)) != 0 {
            self.left
        } else {
            self.right
        }
    }

    /// The 8-bit local binary pattern of the 3×3 block grid: each outer block's sum
    /// compared with the centre block's, clockwise from the top left.
    #[inline(always)]
    fn code(&self, win: &[i32]) -> usize {
        // The grid's 4×4 corner values, read once.
        let v: [i32; 16] = std::array::from_fn(|k| at(win, self.ofs[k]));
        let s = |a: usize, b: usize, c: usize, d: usize| {
            v[a].wrapping_sub(v[b])
                .wrapping_sub(v[c])
                .wrapping_add(v[d])
        };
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

/// A two-split tree (as in `alt2`): the root and one child, leaves inlined.
#[derive(Clone, Copy)]
struct HaarTree2 {
    root: HaarOpt,
    root_threshold: f32,
    child: HaarOpt,
    child_threshold: f32,
    /// Which way from the root leads to the child.
    child_on_left: bool,
    root_leaf: f32,
    child_left: f32,
    child_right: f32,
}

impl HaarTree2 {
    #[inline(always)]
    fn leaf(&self, w: &Window, inv: f32) -> f32 {
        let left = self.root.value(w) * inv < self.root_threshold;
        if left != self.child_on_left {
            return self.root_leaf;
        }
        if self.child.value(w) * inv < self.child_threshold {
            self.child_left
        } else {
            self.child_right
        }
    }
}

enum Compiled {
    HaarStumps(Vec<HaarStump>),
    HaarTrees2(Vec<HaarTree2>),
    /// Nodes in cascade order (each tree's nodes contiguous) with features inlined.
    HaarTrees(Vec<HaarTreeNode>),
    LbpStumps(Vec<LbpStump>),
}

/// A cascade bound to one table stride.
struct Bound<'c> {
    cascade: &'c Cascade,
    compiled: Compiled,
    norm: [u32; 4],
    norm_area: f64,
    /// The largest corner offset any feature (or the normalisation) reads from a window
    /// origin, in the upright and (when a feature reads it) the tilted table.
    reach: u32,
    tilted_reach: Option<u32>,
}

impl HaarOpt {
    /// The largest offset it reads.
    fn reach(&self) -> u32 {
        self.ofs.iter().flatten().copied().max().unwrap_or(0)
    }
}

impl Compiled {
    /// The largest offset read from the upright table (`tilted` false) or the tilted one;
    /// `None` when no feature reads that table.
    fn reach(&self, tilted: bool) -> Option<u32> {
        let haar = |f: &HaarOpt| (f.tilted == tilted).then(|| f.reach());
        match self {
            Compiled::HaarStumps(v) => v.iter().filter_map(|s| haar(&s.f)).max(),
            Compiled::HaarTrees2(v) => v
                .iter()
                .flat_map(|t| [haar(&t.root), haar(&t.child)])
                .flatten()
                .max(),
            Compiled::HaarTrees(v) => v.iter().filter_map(|n| haar(&n.f)).max(),
            Compiled::LbpStumps(v) if !tilted => v.iter().flat_map(|s| s.ofs).max(),
            Compiled::LbpStumps(_) => None,
        }
    }
}

impl<'c> Bound<'c> {
    fn new(cascade: &'c Cascade, stride: i32) -> Self {
        let norm_rect = cascade.norm_rect();
        let haar = |fi: u32| {
            let f = &cascade.haar_features[fi as usize];
            let off = if f.tilted {
                tilted_offsets
            } else {
                corner_offsets
            };
            // A rectangle of weight 0 adds nothing: it reads the window origin.
            let ofs = |k: usize| {
                if f.rects[k].1 == 0.0 {
                    [0; 4]
                } else {
                    off(&f.rects[k].0, stride)
                }
            };
            HaarOpt {
                ofs: [ofs(0), ofs(1), ofs(2)],
                weight: [f.rects[0].1, f.rects[1].1, f.rects[2].1],
                tilted: f.tilted,
            }
        };
        let stumps = cascade.max_tree_nodes() == 1;
        let compiled = match (cascade.feature_type, stumps) {
            (FeatureType::Haar, false) if let Some(trees) = two_split_trees(cascade, &haar) => {
                Compiled::HaarTrees2(trees)
            }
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
            (FeatureType::Haar, false) => Compiled::HaarTrees(
                cascade
                    .nodes
                    .iter()
                    .map(|n| HaarTreeNode {
                        f: haar(n.feature),
                        threshold: n.threshold,
                        left: n.left,
                        right: n.right,
                    })
                    .collect(),
            ),
            (FeatureType::Lbp, _) => Compiled::LbpStumps(
                cascade
                    .trees
                    .iter()
                    .map(|t| {
                        let ni = t.first_node as usize;
                        let n = cascade.nodes[ni];
                        let r = cascade.lbp_features[n.feature as usize];
                        let mut ofs = [0u32; 16];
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
        let norm = corner_offsets(&norm_rect, stride);
        Bound {
            cascade,
            reach: compiled.reach(false).unwrap_or(0).max(norm[3]),
            tilted_reach: compiled.reach(true),
            compiled,
            norm,
            norm_area: (norm_rect.w * norm_rect.h) as f64,
        }
    }

    /// OpenCV's `runAt`: 1 accepted, `-k` rejected at stage `k` (0: the first stage),
    /// -1 also for a window of too little contrast.
    #[inline]
    fn run_at(&self, ii: &IntegralImage, base: usize) -> i32 {
        let c = self.cascade;
        if let Compiled::LbpStumps(stumps) = &self.compiled {
            let win = &ii.sum[base..];
            return run_stages(c, stumps, 0, |s| s.leaf(s.code(win)));
        }
        // Variance normalisation over the window less its border.
        let valsum = sum4(&ii.sum[base..], &self.norm);
        let valsq = sum4(&ii.sq_sum[base..], &self.norm) as u32;
        let nf = self.norm_area * valsq as f64 - valsum as f64 * valsum as f64;
        if nf <= 0.0 {
            return -1;
        }
        let inv = (1.0 / nf.sqrt()) as f32;
        if self.norm_area * inv as f64 >= 0.1 {
            return -1;
        }
        self.run_from(ii, base, 0, inv)
    }

    /// The stages from `from` on for a Haar cascade's window with normalisation `inv`.
    #[inline]
    fn run_from(&self, ii: &IntegralImage, base: usize, from: usize, inv: f32) -> i32 {
        let c = self.cascade;
        let win = Window {
            sum: &ii.sum[base..],
            tilted: ii.tilted.get(base..).unwrap_or(&[]),
        };
        match &self.compiled {
            Compiled::HaarStumps(stumps) => run_stages(c, stumps, from, |s| {
                if s.f.value(&win) * inv < s.threshold {
                    s.left
                } else {
                    s.right
                }
            }),
            Compiled::HaarTrees2(trees) => run_stages(c, trees, from, |t| t.leaf(&win, inv)),
            Compiled::HaarTrees(nodes) => run_stages(c, &c.trees, from, |t| {
                let tree = &nodes[t.first_node as usize..(t.first_node + t.node_count) as usize];
                let mut idx = 0i32;
                loop {
                    let n = &tree[idx as usize];
                    idx = if n.f.value(&win) * inv < n.threshold {
                        n.left
                    } else {
                        n.right
                    };
                    if idx <= 0 {
                        break;
                    }
                }
                c.leaves[(t.first_leaf as i32 - idx) as usize]
            }),
            Compiled::LbpStumps(_) => unreachable!("LBP windows need no normalisation"),
        }
    }
}

/// Runs the boosted stages from stage `from` on over `trees` (one entry per weak
/// classifier, in cascade order), `leaf` giving each one's leaf value for the window:
/// 1 accepted, `-k` rejected at stage `k`. OpenCV sums the leaves in double precision.
#[inline(always)]
fn run_stages<T>(c: &Cascade, trees: &[T], from: usize, leaf: impl Fn(&T) -> f32) -> i32 {
    for (si, st) in c.stages.iter().enumerate().skip(from) {
        let first = st.first_tree as usize;
        let stage = &trees[first..first + st.tree_count as usize];
        let sum: f64 = stage.iter().map(|t| leaf(t) as f64).sum();
        if sum < st.threshold as f64 {
            return -(si as i32);
        }
    }
    1
}

/// The cascade's trees as [`HaarTree2`] when every tree is a root with one child split.
fn two_split_trees(cascade: &Cascade, haar: &dyn Fn(u32) -> HaarOpt) -> Option<Vec<HaarTree2>> {
    if cascade.feature_type != FeatureType::Haar {
        return None;
    }
    cascade
        .trees
        .iter()
        .map(|t| {
            let t = cascade.two_split(t)?;
            Some(HaarTree2 {
                root: haar(t.root.feature),
                root_threshold: t.root.threshold,
                child: haar(t.child.feature),
                child_threshold: t.child.threshold,
                child_on_left: t.child_on_left,
                root_leaf: t.root_leaf,
                child_left: t.child_left,
                child_right: t.child_right,
            })
        })
        .collect()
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
    if xs == 0 || ys == 0 {
        return out;
    }
    // What makes the unchecked reads in `at` sound, checked once per level: the last
    // window origin plus the farthest offset any feature reads stays inside every table.
    let last = (ys - 1) * ii.stride + (xs - 1);
    let inside = |reach: u32, len: usize| last + (reach as usize) < len;
    let tilted_ok = bound
        .tilted_reach
        .is_none_or(|reach| inside(reach, ii.tilted.len()));
    if !(inside(bound.reach, ii.sum.len()) && inside(bound.reach, ii.sq_sum.len()) && tilted_ok) {
        debug_assert!(
            false,
            "a validated cascade reads outside the integral image"
        );
        return out;
    }
    // The first stages eight windows at a time where they apply.
    let batch = BATCH_STAGES
        .filter(|_| BatchStages::may_apply(cascade))
        .and_then(|n| {
            let planes = Planes::new(&ii, step);
            BatchStages::new(cascade, &planes, n).map(|b| (planes, b))
        });
    for y in (0..ys).step_by(step) {
        let mut x = 0;
        let mut early = [Early::Done(0); LANES];
        let mut early_from = usize::MAX;
        while x < xs {
            let at = y * ii.stride + x;
            let r = match &batch {
                Some((planes, b)) => {
                    let in_batch = |from: usize| x >= from && x < from + LANES * step;
                    if !in_batch(early_from) && x + (LANES - 1) * step < xs {
                        early = b.run(planes, y * planes.stride + x / step);
                        early_from = x;
                    }
                    if in_batch(early_from) {
                        match early[(x - early_from) / step] {
                            Early::Done(r) => r,
                            Early::Alive(inv) => bound.run_from(&ii, at, b.stage_count(), inv),
                        }
                    } else {
                        bound.run_at(&ii, at)
                    }
                }
                // Within these bounds OpenCV's own window check (`setWindow`) always passes.
                None => bound.run_at(&ii, at),
            };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::DataDirs;

    /// Every lane of every batch, whatever the number of batched stages (none rejected
    /// by them, some, all of the cascade), says what the one-window evaluator says of
    /// that window, on every level of real photos for the three Haar cascades.
    #[test]
    fn batched_windows_get_the_one_window_results() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 here: the batch never runs");
            return;
        }
        let data = DataDirs::new(None);
        let mut checked = [0usize; 3];
        for photo in [
            "faces68/val/afw_1602308_1.jpg",
            "faces68/val/helen_train_2170250827_1.jpg",
        ] {
            let path = data.find(photo, "").expect("faces68/val in ../shared/data");
            let gray = super::super::prepare(&crate::imageio::load_rgb(&path).unwrap());
            for name in ["alt", "alt2", "default"] {
                let cascade = Cascade::load(name).unwrap();
                let levels =
                    scale_levels(&cascade, gray.width(), gray.height(), 1.1, (30, 30), None);
                for level in levels.iter().step_by(3) {
                    let img = resize_linear(&gray, level.width, level.height);
                    let ii = IntegralImage::new(&img, false);
                    let bound = Bound::new(&cascade, ii.stride as i32);
                    let step = level.step as usize;
                    let planes = Planes::new(&ii, step);
                    let (ow, oh) = (cascade.window.0 as usize, cascade.window.1 as usize);
                    let xs = (ii.width + 1).saturating_sub(ow);
                    let ys = (ii.height + 1).saturating_sub(oh);
                    for n in [1, 6, BATCH_STAGES.unwrap_or(10), cascade.stages.len()] {
                        let b = BatchStages::new(&cascade, &planes, n).unwrap();
                        for y in (0..ys).step_by(step) {
                            for x in (0..xs.saturating_sub((LANES - 1) * step)).step_by(step * 3) {
                                let early = b.run(&planes, y * planes.stride + x / step);
                                for (l, e) in early.iter().enumerate() {
                                    let at = y * ii.stride + x + l * step;
                                    let want = bound.run_at(&ii, at);
                                    let got = match *e {
                                        Early::Done(r) => {
                                            checked[(r == 1) as usize] += 1;
                                            r
                                        }
                                        Early::Alive(inv) => {
                                            checked[2] += 1;
                                            bound.run_from(&ii, at, n, inv)
                                        }
                                    };
                                    assert_eq!(got, want, "{name}, {n} stages batched, window ({x} + {l}·{step}, {y}) of level {level:?}");
                                }
                            }
                        }
                    }
                }
            }
        }
        // Each way out of a batch was taken: rejected in it, accepted by it, passed on.
        assert!(checked.iter().all(|&c| c > 0), "{checked:?}");
    }
}
