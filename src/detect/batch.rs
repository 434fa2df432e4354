//! Eight neighbouring windows at once through a Haar cascade's first stages (AVX2), with
//! the one-window evaluator's arithmetic in the same order, so every result is the same.
//!
//! Most windows of a frame pass the first, small stages (on faces68/val `alt`'s first
//! stage passes 87 % of them and its first three 29 %), so those stages cost most of a
//! scan. Eight windows `x, x + step, …, x + 7·step` of one row read each feature corner at
//! eight neighbouring table entries when the tables are split by column modulo the step
//! (`plane[c % step]`, column `c / step`): one unaligned 256-bit load per corner instead
//! of eight. The windows still alive after the batched stages go on one at a time.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

use std::borrow::Cow;

use super::cascade::{Cascade, FeatureType, WinRect};
use super::integral::IntegralImage;

/// Windows evaluated together.
pub const LANES: usize = 8;

/// A rectangle corner: its offset in the split tables from the lane-0 window's origin
/// (plane `p` starts at `p · plane_len`).
type Corner = u32;

#[derive(Clone, Copy)]
struct Feature {
    corners: [[Corner; 4]; 3],
    weight: [f32; 3],
}

// Trees are read in order from one vector, once per batch: boxing the larger variant
// would add a pointer chase per tree for no memory that matters (a few hundred trees).
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy)]
enum Tree {
    Stump {
        f: Feature,
        threshold: f32,
        left: f32,
        right: f32,
    },
    /// A root and one child split (as `alt2`): see `HaarTree2`.
    Two {
        root: Feature,
        root_threshold: f32,
        child: Feature,
        child_threshold: f32,
        child_on_left: bool,
        root_leaf: f32,
        child_left: f32,
        child_right: f32,
    },
}

/// The tables of one level split into `step` planes by column, one after another in one
/// buffer so that a corner is one offset (at step 1, the tables themselves).
pub struct Planes<'a> {
    step: usize,
    /// Row length of every plane.
    pub stride: usize,
    /// Entries in one plane.
    plane_len: usize,
    sum: Cow<'a, [i32]>,
    sq: Cow<'a, [i32]>,
}

impl<'a> Planes<'a> {
    pub fn new(ii: &'a IntegralImage, step: usize) -> Planes<'a> {
        let stride = ii.stride.div_ceil(step);
        let plane_len = stride * (ii.height + 1);
        let split = |t: &'a [i32]| -> Cow<'a, [i32]> {
            if step == 1 {
                return Cow::Borrowed(t);
            }
            let mut out = vec![0i32; plane_len * step];
            for (p, plane) in out.chunks_exact_mut(plane_len).enumerate() {
                for (row, dst) in t
                    .chunks_exact(ii.stride)
                    .zip(plane.chunks_exact_mut(stride))
                {
                    for (d, s) in dst.iter_mut().zip(row.iter().skip(p).step_by(step)) {
                        *d = *s;
                    }
                }
            }
            Cow::Owned(out)
        };
        Planes {
            step,
            stride,
            plane_len,
            sum: split(&ii.sum),
            sq: split(&ii.sq_sum),
        }
    }
}

/// The first stages of a Haar cascade compiled for one level's planes.
pub struct BatchStages {
    trees: Vec<Tree>,
    /// Tree count and threshold of each batched stage.
    stages: Vec<(usize, f32)>,
    norm: [Corner; 4],
    norm_area: f64,
    /// The largest corner offset inside its plane that any batched read uses.
    reach: usize,
    /// The cascade's stage count: a window past them all is a face.
    cascade_stages: usize,
}

/// What the batched stages said of one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Early {
    /// `run_at`'s result: −1 for too little contrast, `−k` rejected at stage `k`.
    Done(i32),
    /// Passed the batched stages, not the whole cascade: the rest run one window at a
    /// time with this normalisation.
    Alive(f32),
}

impl BatchStages {
    /// The cascade's first `n_stages` stages for tables split into `planes`, or `None`
    /// where the batch does not apply (LBP, tilted features, deeper trees, no AVX2).
    pub fn new(cascade: &Cascade, planes: &Planes, n_stages: usize) -> Option<BatchStages> {
        if !Self::may_apply(cascade) {
            return None;
        }
        let (step, stride) = (planes.step, planes.stride);
        let mut reach = 0usize;
        let plane_len = planes.plane_len;
        let mut corner = |dx: i32, dy: i32| -> Corner {
            let (dx, dy) = (dx.max(0) as usize, dy.max(0) as usize);
            let in_plane = dy * stride + dx / step;
            reach = reach.max(in_plane);
            ((dx % step) * plane_len + in_plane) as Corner
        };
        let mut corners = |r: &WinRect| {
            [
                corner(r.x, r.y),
                corner(r.x + r.w, r.y),
                corner(r.x, r.y + r.h),
                corner(r.x + r.w, r.y + r.h),
            ]
        };
        let mut feature = |fi: u32| {
            let f = &cascade.haar_features[fi as usize];
            let mut cs = [[0; 4]; 3];
            for (k, c) in cs.iter_mut().enumerate() {
                // A rectangle of weight 0 reads the window origin, as the one-window code.
                if f.rects[k].1 != 0.0 {
                    *c = corners(&f.rects[k].0);
                }
            }
            Feature {
                corners: cs,
                weight: [f.rects[0].1, f.rects[1].1, f.rects[2].1],
            }
        };
        let n_stages = n_stages.min(cascade.stages.len());
        let mut trees = Vec::new();
        let mut stages = Vec::new();
        for st in &cascade.stages[..n_stages] {
            let first = st.first_tree as usize;
            for t in &cascade.trees[first..first + st.tree_count as usize] {
                let leaf = |i: i32| cascade.leaves[(t.first_leaf as i32 - i) as usize];
                let root = cascade.nodes[t.first_node as usize];
                trees.push(match t.node_count {
                    1 => Tree::Stump {
                        f: feature(root.feature),
                        threshold: root.threshold,
                        left: leaf(root.left),
                        right: leaf(root.right),
                    },
                    2 => {
                        let t = cascade.two_split(t)?;
                        Tree::Two {
                            root: feature(t.root.feature),
                            root_threshold: t.root.threshold,
                            child: feature(t.child.feature),
                            child_threshold: t.child.threshold,
                            child_on_left: t.child_on_left,
                            root_leaf: t.root_leaf,
                            child_left: t.child_left,
                            child_right: t.child_right,
                        }
                    }
                    _ => return None,
                });
            }
            stages.push((st.tree_count as usize, st.threshold));
        }
        let norm_rect = cascade.norm_rect();
        let norm = corners(&norm_rect);
        Some(BatchStages {
            trees,
            stages,
            norm,
            norm_area: (norm_rect.w * norm_rect.h) as f64,
            reach,
            cascade_stages: cascade.stages.len(),
        })
    }

    /// The stages batched.
    pub fn stage_count(&self) -> usize {
        self.stages.len()
    }

    /// Whether this CPU and the cascade's kind allow a batch (its trees may still not).
    pub fn may_apply(cascade: &Cascade) -> bool {
        avx2() && cascade.feature_type == FeatureType::Haar && !cascade.has_tilted_features()
    }

    /// Whether a batch whose lane-0 window has plane index `base` reads inside the planes
    /// (each read stays in its own plane, so inside the buffers).
    pub fn fits(&self, planes: &Planes, base: usize) -> bool {
        base + self.reach + LANES <= planes.plane_len
    }

    /// The eight windows whose lane-0 origin is plane index `base`.
    pub fn run(&self, planes: &Planes, base: usize) -> [Early; LANES] {
        assert!(self.fits(planes, base), "a batch reads outside its level");
        // SAFETY: `new` returned `Some` only where AVX2 is present, and every load reads
        // `LANES` values from `p · plane_len + base + offset` with `offset ≤ reach` and
        // `p < step`: inside plane `p` (asserted above), so inside both buffers.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            self.run_avx2(planes, base)
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("no batch without AVX2")
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2(&self, planes: &Planes, base: usize) -> [Early; LANES] {
        // Variance normalisation, in double precision as `run_at`.
        let sum = planes.sum.as_ptr().add(base);
        let valsum = sum4(sum, &self.norm);
        let valsq = sum4(planes.sq.as_ptr().add(base), &self.norm);
        let area = _mm256_set1_pd(self.norm_area);
        let two32 = _mm256_set1_pd(4294967296.0);
        let zero = _mm256_setzero_pd();
        let mut inv = [0f32; LANES];
        let mut done = [0i32; LANES];
        let mut alive = 0u32;
        for (lane0, s, q) in [
            (
                0,
                _mm256_castsi256_si128(valsum),
                _mm256_castsi256_si128(valsq),
            ),
            (
                4,
                _mm256_extracti128_si256::<1>(valsum),
                _mm256_extracti128_si256::<1>(valsq),
            ),
        ] {
            let s = _mm256_cvtepi32_pd(s);
            let q = _mm256_cvtepi32_pd(q);
            // The squared sum is unsigned.
            let q = _mm256_add_pd(
                q,
                _mm256_and_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(q, zero), two32),
            );
            let nf = _mm256_sub_pd(_mm256_mul_pd(area, q), _mm256_mul_pd(s, s));
            let positive = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(nf, zero)) as u32;
            let r32 = _mm256_cvtpd_ps(_mm256_div_pd(_mm256_set1_pd(1.0), _mm256_sqrt_pd(nf)));
            let contrast = _mm256_mul_pd(area, _mm256_cvtps_pd(r32));
            let enough =
                _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(contrast, _mm256_set1_pd(0.1)))
                    as u32;
            _mm_storeu_ps(inv.as_mut_ptr().add(lane0), r32);
            alive |= (positive & enough) << lane0;
        }
        for (l, d) in done.iter_mut().enumerate() {
            if alive & (1 << l) == 0 {
                *d = -1;
            }
        }
        let inv_v = _mm256_loadu_ps(inv.as_ptr());
        let mut first = 0;
        for (si, &(n, threshold)) in self.stages.iter().enumerate() {
            if alive == 0 {
                break;
            }
            let (mut lo, mut hi) = (_mm256_set1_pd(0.0), _mm256_set1_pd(0.0));
            for t in &self.trees[first..first + n] {
                let leaf = tree_leaf(t, sum, inv_v);
                lo = _mm256_add_pd(lo, _mm256_cvtps_pd(_mm256_castps256_ps128(leaf)));
                hi = _mm256_add_pd(hi, _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(leaf)));
            }
            let thr = _mm256_set1_pd(threshold as f64);
            let fail = (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(lo, thr))
                | _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(hi, thr)) << 4)
                as u32;
            for (l, d) in done.iter_mut().enumerate() {
                if alive & fail & (1 << l) != 0 {
                    *d = -(si as i32);
                }
            }
            alive &= !fail;
            first += n;
        }
        std::array::from_fn(|l| {
            if alive & (1 << l) != 0 {
                if self.stages.len() == self.cascade_stages {
                    Early::Done(1)
                } else {
                    Early::Alive(inv[l])
                }
            } else {
                Early::Done(done[l])
            }
        })
    }
}

/// Eight table entries from `t + c`, `t` the lane-0 window's origin in the buffer.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn load(t: *const i32, c: Corner) -> __m256i {
    // SAFETY: the caller checked `BatchStages::fits` for the batch `t` points at.
    unsafe { _mm256_loadu_si256(t.add(c as usize) as *const __m256i) }
}

/// `p₀ − p₁ − p₂ + p₃` for eight windows.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn sum4(t: *const i32, c: &[Corner; 4]) -> __m256i {
    unsafe {
        let v = _mm256_sub_epi32(load(t, c[0]), load(t, c[1]));
        _mm256_add_epi32(_mm256_sub_epi32(v, load(t, c[2])), load(t, c[3]))
    }
}

/// `(Σ wᵢ·Sᵢ)·inv` in single precision, in `HaarOpt::value`'s order.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn value(f: &Feature, t: *const i32, inv: __m256) -> __m256 {
    unsafe {
        let s0 = _mm256_cvtepi32_ps(sum4(t, &f.corners[0]));
        let s1 = _mm256_cvtepi32_ps(sum4(t, &f.corners[1]));
        let mut v = _mm256_add_ps(
            _mm256_mul_ps(_mm256_set1_ps(f.weight[0]), s0),
            _mm256_mul_ps(_mm256_set1_ps(f.weight[1]), s1),
        );
        if f.weight[2] != 0.0 {
            let s2 = _mm256_cvtepi32_ps(sum4(t, &f.corners[2]));
            v = _mm256_add_ps(v, _mm256_mul_ps(_mm256_set1_ps(f.weight[2]), s2));
        }
        _mm256_mul_ps(v, inv)
    }
}

/// Each window's leaf of one tree.
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn tree_leaf(tree: &Tree, t: *const i32, inv: __m256) -> __m256 {
    let below = |f: &Feature, th: f32| unsafe {
        _mm256_cmp_ps::<_CMP_LT_OQ>(value(f, t, inv), _mm256_set1_ps(th))
    };
    let pick =
        |m: __m256, a: f32, b: f32| _mm256_blendv_ps(_mm256_set1_ps(b), _mm256_set1_ps(a), m);
    match *tree {
        Tree::Stump {
            ref f,
            threshold,
            left,
            right,
        } => pick(below(f, threshold), left, right),
        Tree::Two {
            ref root,
            root_threshold,
            ref child,
            child_threshold,
            child_on_left,
            root_leaf,
            child_left,
            child_right,
        } => {
            let left = below(root, root_threshold);
            let to_child = if child_on_left {
                left
            } else {
                _mm256_xor_ps(left, _mm256_castsi256_ps(_mm256_set1_epi32(-1)))
            };
            let c = pick(below(child, child_threshold), child_left, child_right);
            _mm256_blendv_ps(_mm256_set1_ps(root_leaf), c, to_child)
        }
    }
}

fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
