//! Ensembles of regression trees on pixel differences (Kazemi & Sullivan, 2014): the fine
//! levels that refine the shape after the ridge stages.
//!
//! Each level reads `pool` pixels at points tied to the current shape: pool point `j` lies
//! at landmark `aⱼ` plus an offset `oⱼ` given in the reference frame and turned and scaled
//! with the face, `xⱼ = S[aⱼ] + R·oⱼ` where `R` is the linear part of the similarity from
//! the reference shape to `S`. The values are standardised over the pool, so that light
//! and contrast drop out, and every tree splits on `I_u − I_v > τ`. The trees of a level
//! are fitted by gradient boosting to the residual `truth − shape`, taken in the reference
//! frame and written in the refiner's orthonormal `basis` (the similarity moves and the
//! finer shape modes): a leaf holds `ν` times the mean residual of the training samples
//! that reach it. All trees of a level read the same pixels; between levels the shape
//! moves and the pixels are read again. A split compares two pixels and a leaf is added,
//! so a level costs `pool` samples, `trees · depth` comparisons and `trees · k` additions.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::descriptor::ImagePyramid;
use super::draws::Draws;
use super::procrustes::{align, move_in_frame, residual_in_frame, Similarity};

/// How the trees are grown.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeSettings {
    /// Levels of the cascade (pixels are read again before each).
    pub levels: usize,
    /// Trees per level.
    pub trees: usize,
    /// Splits from root to leaf.
    pub depth: usize,
    /// Pixels read per level.
    pub pool: usize,
    /// Random splits tried at each node.
    pub candidates: usize,
    /// Share `ν` of each leaf's mean residual that the leaf applies.
    pub shrinkage: f64,
    /// Pairs of pool points further apart than this many reference pixels are drawn less
    /// often (with probability `exp(−d/locality)`): near pixels give local edges.
    pub locality: f64,
    /// Starting shapes per training face and copy.
    pub starts_per_face: usize,
    /// Copies of each training face (the first the photo itself, the others turned,
    /// scaled and relit at random).
    pub warps: usize,
    /// Share of shape variance the refiner's basis keeps.
    pub variance_share: f64,
    /// How many of the model's ridge stages run before the trees (the rest are skipped).
    pub ridge_stages: usize,
    pub seed: u64,
}

impl Default for TreeSettings {
    fn default() -> Self {
        TreeSettings {
            levels: 10,
            trees: 300,
            depth: 4,
            pool: 400,
            candidates: 20,
            shrinkage: 0.3,
            locality: 10.0,
            starts_per_face: 3,
            warps: 3,
            variance_share: 0.995,
            ridge_stages: 5,
            seed: 7,
        }
    }
}

/// `I_u − I_v > threshold` sends a sample right.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Split {
    pub u: u16,
    pub v: u16,
    pub threshold: f32,
}

/// A complete binary tree: `2ᵈ − 1` splits in breadth-first order, `2ᵈ` leaves of
/// `k` values each, stored as `i8` times `scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub splits: Vec<Split>,
    pub leaves: Vec<i8>,
    pub scale: f32,
}

impl Tree {
    /// The leaf a sample's pixels reach.
    #[inline]
    pub fn leaf(&self, px: &[f32]) -> usize {
        let mut node = 0;
        while node < self.splits.len() {
            let s = self.splits[node];
            let right = px[s.u as usize] - px[s.v as usize] > s.threshold;
            node = 2 * node + 1 + right as usize;
        }
        node - self.splits.len()
    }
}

/// One level: where its pixels are read, and its trees.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeLevel {
    /// Landmark each pool point is tied to.
    pub anchors: Vec<u8>,
    /// Offsets from the anchor in the reference frame.
    pub offsets: Vec<[f32; 2]>,
    pub trees: Vec<Tree>,
}

impl TreeLevel {
    /// The pool's pixels for `shape` (its similarity from the reference `t`), standardised.
    pub fn read_pixels(
        &self,
        pyr: &ImagePyramid,
        t: &Similarity,
        shape: &[[f64; 2]],
        out: &mut [f32],
    ) {
        // Read at the pyramid level where a reference pixel is one to two level pixels, so
        // that a large face is not read through its noise.
        let scale = t.scale().max(1e-9);
        let level = (scale.log2().floor().max(0.0) as usize).min(pyr.levels.len() - 1);
        let img = &pyr.levels[level];
        let f = 1.0 / (1u64 << level) as f64;
        for ((o, &a), v) in self.offsets.iter().zip(&self.anchors).zip(out.iter_mut()) {
            let p = shape[a as usize];
            let (ox, oy) = (o[0] as f64, o[1] as f64);
            let x = p[0] + t.a * ox - t.b * oy;
            let y = p[1] + t.b * ox + t.a * oy;
            *v = img.sample((x + 0.5) * f - 0.5, (y + 0.5) * f - 0.5);
        }
        standardise(out);
    }
}

fn standardise(v: &mut [f32]) {
    let n = v.len().max(1) as f32;
    let mean = v.iter().sum::<f32>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / n;
    let inv = 1.0 / var.sqrt().max(1.0);
    for x in v.iter_mut() {
        *x = (*x - mean) * inv;
    }
}

/// The trained refiner.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeRefiner {
    pub settings: TreeSettings,
    /// Orthonormal columns (`2n × k`) in which residuals and leaves are written.
    pub basis: DMatrix<f64>,
    pub levels: Vec<TreeLevel>,
}

/// A training sample: one starting shape of one face.
pub struct RefineSample<'a> {
    /// Which image (index into the pyramids the caller builds with `pyramid`).
    pub image: usize,
    pub truth: &'a [[f64; 2]],
    pub shape: Vec<[f64; 2]>,
}

impl TreeRefiner {
    /// Refines `shape` (image pixels) through every level.
    pub fn refine(
        &self,
        pyr: &ImagePyramid,
        reference: &[[f64; 2]],
        shape: &[[f64; 2]],
    ) -> Vec<[f64; 2]> {
        let k = self.basis.ncols();
        let mut s = shape.to_vec();
        let mut px = vec![0f32; self.settings.pool];
        let mut y = vec![0f32; k];
        for level in &self.levels {
            let t = align(reference, &s);
            level.read_pixels(pyr, &t, &s, &mut px);
            y.fill(0.0);
            for tree in &level.trees {
                let leaf = tree.leaf(&px);
                for (a, &q) in y.iter_mut().zip(&tree.leaves[leaf * k..(leaf + 1) * k]) {
                    *a += q as f32 * tree.scale;
                }
            }
            let d = &self.basis * DVector::from_iterator(k, y.iter().map(|&v| v as f64));
            s = move_in_frame(&t, &s, &d);
        }
        s
    }

    /// Grows the refiner on `samples`; `pyramid(i)` builds image `i`'s pyramid (called once
    /// per image and level, so the images need not all be held at once). `progress(done,
    /// total)` counts trees.
    pub fn train(
        samples: &mut [RefineSample<'_>],
        images: usize,
        pyramid: impl Fn(usize) -> ImagePyramid + Sync,
        reference: &[[f64; 2]],
        basis: DMatrix<f64>,
        settings: TreeSettings,
        progress: impl Fn(usize, usize) + Sync,
    ) -> TreeRefiner {
        let k = basis.ncols();
        let p = settings.pool;
        let n = samples.len();
        let total = settings.levels * settings.trees;
        let mut draws = Draws(settings.seed);
        let mut levels = Vec::with_capacity(settings.levels);
        // Samples grouped by image, so each pyramid is built once per level.
        let mut by_image: Vec<Vec<usize>> = vec![Vec::new(); images];
        for (i, s) in samples.iter().enumerate() {
            by_image[s.image].push(i);
        }
        let (lo, hi) = super::landmarks::bounds(reference);
        let pad = [(hi[0] - lo[0]) * 0.1, (hi[1] - lo[1]) * 0.1];
        for li in 0..settings.levels {
            // The pool: points in the padded box of the reference shape, each tied to its
            // nearest landmark.
            let mut anchors = Vec::with_capacity(p);
            let mut offsets = Vec::with_capacity(p);
            let mut at = Vec::with_capacity(p);
            for _ in 0..p {
                let x = lo[0] - pad[0] + draws.within(0.0, 1.0) * (hi[0] - lo[0] + 2.0 * pad[0]);
                let y = lo[1] - pad[1] + draws.within(0.0, 1.0) * (hi[1] - lo[1] + 2.0 * pad[1]);
                let a = reference
                    .iter()
                    .enumerate()
                    .map(|(i, q)| (i, (q[0] - x).hypot(q[1] - y)))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .map_or(0, |(i, _)| i);
                anchors.push(a as u8);
                offsets.push([(x - reference[a][0]) as f32, (y - reference[a][1]) as f32]);
                at.push([x, y]);
            }
            let mut level = TreeLevel {
                anchors,
                offsets,
                trees: Vec::with_capacity(settings.trees),
            };
            // Pixels and residuals of every sample.
            let mut px = vec![0f32; n * p];
            let mut res = vec![0f32; n * k];
            let mut sims = vec![Similarity::IDENTITY; n];
            {
                let rows: Vec<(usize, Vec<f32>, Vec<f32>, Similarity)> = by_image
                    .par_iter()
                    .enumerate()
                    .flat_map_iter(|(img, idx)| {
                        let pyr = (!idx.is_empty()).then(|| pyramid(img));
                        let level = &level;
                        let samples = &*samples;
                        let basis = &basis;
                        idx.iter().map(move |&i| {
                            let s = &samples[i];
                            let t = align(reference, &s.shape);
                            let mut v = vec![0f32; p];
                            level.read_pixels(pyr.as_ref().expect("built"), &t, &s.shape, &mut v);
                            let d = residual_in_frame(&t, &s.shape, s.truth);
                            let r: Vec<f32> =
                                (basis.transpose() * d).iter().map(|&v| v as f32).collect();
                            (i, v, r, t)
                        })
                    })
                    .collect();
                for (i, v, r, t) in rows {
                    px[i * p..(i + 1) * p].copy_from_slice(&v);
                    res[i * k..(i + 1) * k].copy_from_slice(&r);
                    sims[i] = t;
                }
            }
            let mut delta = vec![0f32; n * k];
            let mut order: Vec<u32> = (0..n as u32).collect();
            for ti in 0..settings.trees {
                let tree = grow_tree(
                    &px, &mut res, &mut delta, &mut order, &at, k, &settings, &mut draws,
                );
                level.trees.push(tree);
                progress(li * settings.trees + ti + 1, total);
            }
            samples.par_iter_mut().enumerate().for_each(|(i, s)| {
                let y =
                    DVector::from_iterator(k, delta[i * k..(i + 1) * k].iter().map(|&v| v as f64));
                s.shape = move_in_frame(&sims[i], &s.shape, &(&basis * y));
            });
            levels.push(level);
        }
        TreeRefiner {
            settings,
            basis,
            levels,
        }
    }
}

/// Samples per chunk when split statistics are gathered in parallel (fixed, so the sums
/// and thus the model do not depend on the thread count).
const CHUNK: usize = 2048;

/// Grows one tree on the residuals `res` (`n × k`), subtracts its leaves from them and adds
/// them to `delta`. `order` holds the sample indices, partitioned node by node.
#[allow(clippy::too_many_arguments)]
fn grow_tree(
    px: &[f32],
    res: &mut [f32],
    delta: &mut [f32],
    order: &mut [u32],
    at: &[[f64; 2]],
    k: usize,
    s: &TreeSettings,
    draws: &mut Draws,
) -> Tree {
    let p = s.pool;
    let n_splits = (1usize << s.depth) - 1;
    let mut splits = Vec::with_capacity(n_splits);
    // Node `i` holds order[ranges[i].0 .. ranges[i].1].
    let mut ranges = vec![(0usize, order.len())];
    for node in 0..n_splits {
        let (lo, hi) = ranges[node];
        let idx = &order[lo..hi];
        let cands: Vec<Split> = (0..s.candidates)
            .map(|_| {
                let (u, v) = loop {
                    let (u, v) = (draws.below(p), draws.below(p));
                    let d = (at[u][0] - at[v][0]).hypot(at[u][1] - at[v][1]);
                    if u != v && draws.within(0.0, 1.0) < (-d / s.locality).exp() {
                        break (u, v);
                    }
                };
                // The threshold is the difference one sample of the node sees, so the
                // split is never empty on one side by construction of τ alone.
                let threshold = if idx.is_empty() {
                    0.0
                } else {
                    let j = idx[draws.below(idx.len())] as usize;
                    px[j * p + u] - px[j * p + v]
                };
                Split {
                    u: u as u16,
                    v: v as u16,
                    threshold,
                }
            })
            .collect();
        let c = cands.len();
        // Per candidate: the residual sum and count of the samples sent right.
        let partial: Vec<(Vec<f64>, Vec<u32>, Vec<f64>)> = idx
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut right = vec![0f64; c * k];
                let mut count = vec![0u32; c];
                let mut all = vec![0f64; k];
                for &i in chunk {
                    let i = i as usize;
                    let row = &px[i * p..(i + 1) * p];
                    let r = &res[i * k..(i + 1) * k];
                    for (a, &b) in all.iter_mut().zip(r) {
                        *a += b as f64;
                    }
                    for (ci, sp) in cands.iter().enumerate() {
                        if row[sp.u as usize] - row[sp.v as usize] > sp.threshold {
                            count[ci] += 1;
                            for (a, &b) in right[ci * k..(ci + 1) * k].iter_mut().zip(r) {
                                *a += b as f64;
                            }
                        }
                    }
                }
                (right, count, all)
            })
            .collect();
        let mut right = vec![0f64; c * k];
        let mut count = vec![0u32; c];
        let mut all = vec![0f64; k];
        for (r, n, a) in partial {
            right.iter_mut().zip(&r).for_each(|(x, y)| *x += y);
            count.iter_mut().zip(&n).for_each(|(x, y)| *x += y);
            all.iter_mut().zip(&a).for_each(|(x, y)| *x += y);
        }
        let total = idx.len() as f64;
        let best = (0..c)
            .map(|ci| {
                let nr = count[ci] as f64;
                let nl = total - nr;
                let r = &right[ci * k..(ci + 1) * k];
                let sr: f64 = r.iter().map(|v| v * v).sum();
                let sl: f64 = r.iter().zip(&all).map(|(v, a)| (a - v) * (a - v)).sum();
                let score =
                    if nr > 0.0 { sr / nr } else { 0.0 } + if nl > 0.0 { sl / nl } else { 0.0 };
                (ci, score)
            })
            .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)))
            .map_or(0, |b| b.0);
        let split = cands.get(best).copied().unwrap_or(Split {
            u: 0,
            v: 1,
            threshold: 0.0,
        });
        // Partition: left first, then right, each keeping its order.
        let seg = &mut order[lo..hi];
        let goes_right = |i: u32| {
            let row = &px[i as usize * p..(i as usize + 1) * p];
            row[split.u as usize] - row[split.v as usize] > split.threshold
        };
        let (l, r): (Vec<u32>, Vec<u32>) = seg.iter().partition(|&&i| !goes_right(i));
        let mid = lo + l.len();
        seg[..l.len()].copy_from_slice(&l);
        seg[l.len()..].copy_from_slice(&r);
        ranges.push((lo, mid));
        ranges.push((mid, hi));
        splits.push(split);
    }
    // Leaves: ν times the mean residual, quantised; the residuals lose what was applied.
    let n_leaves = n_splits + 1;
    let mut values = vec![0f64; n_leaves * k];
    for leaf in 0..n_leaves {
        let (lo, hi) = ranges[n_splits + leaf];
        if hi == lo {
            continue;
        }
        let v = &mut values[leaf * k..(leaf + 1) * k];
        for &i in &order[lo..hi] {
            for (a, &b) in v.iter_mut().zip(&res[i as usize * k..(i as usize + 1) * k]) {
                *a += b as f64;
            }
        }
        let f = s.shrinkage / (hi - lo) as f64;
        v.iter_mut().for_each(|x| *x *= f);
    }
    let max = values.iter().fold(0f64, |m, v| m.max(v.abs()));
    let scale = (max / 127.0).max(1e-12) as f32;
    let leaves: Vec<i8> = values
        .iter()
        .map(|&v| (v / scale as f64).round().clamp(-127.0, 127.0) as i8)
        .collect();
    for leaf in 0..n_leaves {
        let (lo, hi) = ranges[n_splits + leaf];
        let q = &leaves[leaf * k..(leaf + 1) * k];
        for &i in &order[lo..hi] {
            let i = i as usize;
            for j in 0..k {
                let v = q[j] as f32 * scale;
                res[i * k + j] -= v;
                delta[i * k + j] += v;
            }
        }
    }
    Tree {
        splits,
        leaves,
        scale,
    }
}
