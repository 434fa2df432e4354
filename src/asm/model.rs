//! The trained Active Shape Model: the PCA shape model, a cascade of learned descriptor
//! updates, the map from a detector box to the first shape, and the search (training is in
//! `train`).
//!
//! Search works in the face's reference frame: the mean shape scaled to
//! [`AsmSettings::face_width`] pixels. At each stage, coarse to fine, every landmark's
//! gradient-histogram descriptor is sampled around its current position (the grid turned
//! and scaled with the face, its spacing the stage's step), a ridge regressor learned on
//! the training faces maps all of them to the move of every point toward its true
//! position, restricted to the span of the shape model and the similarity moves; then the
//! shape model is fitted to the moved points with its parameters limited to
//! ±[`AsmSettings::shape_limit`] σ. Coarse steps see much of the face and catch a rough
//! start; fine steps place the points on their edges.

use nalgebra::{DMatrix, DVector};

use super::cnn::{LandmarkCnn, CNN_PASSES, TRACK_CNN_PASSES};
use super::descriptor::{describe, ImagePyramid, DESCRIPTOR_LEN};
use super::landmarks::{mirror_shape, MIRROR};
use super::pca::{to_points, to_vector, ShapeModel};
use super::procrustes::{align, align_weighted, move_in_frame, Similarity};
use super::ridge::Ridge;

/// Training settings, stored in the model file.
#[derive(Debug, Clone, PartialEq)]
pub struct AsmSettings {
    /// Descriptor grid spacing per stage, reference-frame pixels, coarse to fine.
    pub steps: Vec<f64>,
    /// Width of the mean shape in the reference frame, pixels.
    pub face_width: f64,
    /// Share of shape variance the PCA keeps, and at most this many modes.
    pub variance_share: f64,
    pub max_modes: usize,
    /// Shape parameters are limited to ±this many standard deviations.
    pub shape_limit: f64,
    /// Ridge strength relative to the features' mean energy.
    pub ridge: f64,
    /// Train on mirrored copies too (points re-indexed).
    pub mirror: bool,
    /// Starting shapes per training face: the detector's, the rest drawn from the spread
    /// of the detector's starts over the whole training set.
    pub starts_per_face: usize,
    /// Kept in the model file for files that carry it; nothing reads it now: the tracker
    /// runs every stage from the previous shape's similarity (see
    /// [`AsmModel::start_from_shape`]).
    pub track_stages: usize,
    /// Seed of the training draws.
    pub seed: u64,
}

impl Default for AsmSettings {
    fn default() -> Self {
        AsmSettings {
            steps: vec![2.5, 2.0, 1.5, 1.2, 1.0],
            face_width: 100.0,
            variance_share: 0.98,
            max_modes: 40,
            shape_limit: 3.0,
            ridge: 0.3,
            mirror: true,
            starts_per_face: 10,
            track_stages: 3,
            seed: 1,
        }
    }
}

/// Where the mean shape sits relative to a detector box `[x, y, w, h]`: its centre at
/// `(x + w·cx, y + h·cy)`, its similarity scale `w·scale`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxMap {
    pub cx: f64,
    pub cy: f64,
    pub scale: f64,
}

/// A detector's box `[x, y, w, h]` and which cascade of the chain found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceBox {
    pub rect: [f64; 4],
    pub cascade: usize,
}

/// A cascade of the detector chain the model was trained with, and where the mean shape
/// sits in its boxes.
#[derive(Debug, Clone, PartialEq)]
pub struct CascadeMap {
    pub name: String,
    pub map: BoxMap,
    /// Training faces whose box came from this cascade.
    pub faces: u32,
}

/// One training face: its image, its 68 points, and the detector's box if one was found.
pub struct TrainSample {
    pub gray: image::GrayImage,
    pub points: Vec<[f64; 2]>,
    pub face_box: Option<FaceBox>,
}

/// One stage of the cascade.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    /// Descriptor grid spacing, reference-frame pixels.
    pub step: f64,
    /// Descriptors of all points → coordinates of the move in [`AsmModel::basis`].
    pub update: Ridge,
}

/// The model.
#[derive(Debug, Clone, PartialEq)]
pub struct AsmModel {
    pub settings: AsmSettings,
    pub shape: ShapeModel,
    /// The mean shape in the reference frame (`face_width` wide, centred).
    pub reference: Vec<[f64; 2]>,
    /// Orthonormal columns (`2n × k`): the similarity moves of the reference shape, then
    /// the shape modes; updates live in their span.
    pub basis: DMatrix<f64>,
    pub stages: Vec<Stage>,
    /// One per cascade of the chain, in chain order.
    pub cascades: Vec<CascadeMap>,
    /// Mean descriptor of each point at its true position, at the last stage's step.
    pub point_means: Vec<Vec<f32>>,
    /// Mean descriptor agreement of training faces at the end of search (good) and with
    /// the shape moved half a face away (bad); confidence maps this range onto 0…1.
    pub agreement_good: f64,
    pub agreement_bad: f64,
    /// Training faces used, and how many had a detector box.
    pub trained_faces: u32,
    pub trained_boxes: u32,
    /// The convolutional network that places the points in place of the ridge stages,
    /// when one is attached (its own file: [`LandmarkCnn::load`]); the descriptors
    /// still give the confidence.
    pub cnn: Option<LandmarkCnn>,
    /// A larger network for photos ([`Self::photo_search`]), where a tracked frame's cost
    /// bar does not apply; `None`: [`Self::cnn`] there too. The tracker runs [`Self::cnn`]
    /// alone: its re-detections with another network than its tracked frames would make
    /// the points jump between the two networks' conventions.
    pub photo_cnn: Option<LandmarkCnn>,
    /// With a network: also run the ridge stages from the network's points and give the
    /// mean of the two.
    pub blend_ridge: bool,
    /// Also search the mirror image of the frame from the mirror image of the start and
    /// give the mean of the two (points re-indexed): the points of a mirrored frame are
    /// then the mirror image of these, at twice the cost. A run-time choice, not saved.
    pub symmetric: bool,
}

/// Result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct AsmFit {
    /// Points in image pixels (0-based).
    pub points: Vec<[f64; 2]>,
    /// Per point, in [0, 1]: how much its final descriptor looks like its training mean.
    pub quality: Vec<f64>,
    /// Overall confidence in [0, 1]; low when the search went wrong.
    pub confidence: f64,
    pub stages: usize,
}

impl AsmFit {
    /// The mean of two fits of one face: points, per-point quality and confidence.
    pub fn mean_with(&self, other: &AsmFit) -> AsmFit {
        let half = |a: f64, b: f64| 0.5 * (a + b);
        AsmFit {
            points: (self.points.iter().zip(&other.points))
                .map(|(p, q)| [half(p[0], q[0]), half(p[1], q[1])])
                .collect(),
            quality: (self.quality.iter().zip(&other.quality))
                .map(|(&a, &b)| half(a, b))
                .collect(),
            confidence: half(self.confidence, other.confidence),
            stages: self.stages,
        }
    }
}

/// A fit made on the mirror image of a frame `width` pixels wide, as it lies in the frame
/// itself: points mirrored and both re-indexed, so point `i` is again the face's point `i`.
fn mirrored_back(fit: AsmFit, width: f64) -> AsmFit {
    AsmFit {
        points: mirror_shape(&fit.points, width),
        quality: (0..fit.quality.len())
            .map(|i| fit.quality[MIRROR[i]])
            .collect(),
        ..fit
    }
}

/// `a ∘ b`: first `b`, then `a`.
pub(super) fn compose(a: &Similarity, b: &Similarity) -> Similarity {
    Similarity {
        a: a.a * b.a - a.b * b.b,
        b: a.a * b.b + a.b * b.a,
        t: a.apply(b.t),
    }
}

pub(super) fn width_of(shape: &[[f64; 2]]) -> f64 {
    let (lo, hi) = shape.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p[0]), hi.max(p[0]))
    });
    (hi - lo).max(1e-9)
}

/// Orthonormal basis of the similarity moves of `reference` followed by `modes`
/// (Gram–Schmidt; directions already spanned are dropped).
pub(super) fn update_basis(reference: &[[f64; 2]], modes: &DMatrix<f64>) -> DMatrix<f64> {
    let n = reference.len() * 2;
    let mut cols: Vec<DVector<f64>> = vec![
        to_vector(reference),
        DVector::from_iterator(n, reference.iter().flat_map(|p| [-p[1], p[0]])),
        DVector::from_iterator(n, (0..n).map(|i| ((i % 2) == 0) as u8 as f64)),
        DVector::from_iterator(n, (0..n).map(|i| ((i % 2) == 1) as u8 as f64)),
    ];
    cols.extend(modes.column_iter().map(|c| c.into_owned()));
    let mut out: Vec<DVector<f64>> = Vec::new();
    for mut v in cols {
        for u in &out {
            let d = u.dot(&v);
            v -= u * d;
        }
        let len = v.norm();
        if len > 1e-6 {
            out.push(v / len);
        }
    }
    DMatrix::from_columns(&out)
}

impl AsmModel {
    /// Similarity from the reference frame to the image for `shape`, and the descriptors
    /// of all its points at grid spacing `step`.
    pub(super) fn features(
        &self,
        pyr: &ImagePyramid,
        shape: &[[f64; 2]],
        step: f64,
    ) -> (Similarity, Vec<f32>) {
        let t = align(&self.reference, shape);
        let axis = [t.a * step, t.b * step];
        let mut out = vec![0f32; shape.len() * DESCRIPTOR_LEN];
        for (p, d) in shape.iter().zip(out.chunks_exact_mut(DESCRIPTOR_LEN)) {
            describe(pyr, *p, axis, d);
        }
        (t, out)
    }

    pub(super) fn apply_stage(
        &self,
        pyr: &ImagePyramid,
        stage: &Stage,
        shape: &[[f64; 2]],
    ) -> Vec<[f64; 2]> {
        self.apply_stage_with_features(pyr, stage, shape).0
    }

    /// [`Self::apply_stage`], also handing back the descriptors it read (at `shape`).
    fn apply_stage_with_features(
        &self,
        pyr: &ImagePyramid,
        stage: &Stage,
        shape: &[[f64; 2]],
    ) -> (Vec<[f64; 2]>, Vec<f32>) {
        let (t, feats) = self.features(pyr, shape, stage.step);
        let mut y = vec![0f32; self.basis.ncols()];
        stage.update.predict(&feats, &mut y);
        let d = &self.basis * DVector::from_iterator(y.len(), y.iter().map(|&v| v as f64));
        let moved = move_in_frame(&t, shape, &d);
        let mut b = DVector::zeros(self.shape.n_modes());
        let fit = self.fit_shape(&moved, &mut b);
        (self.shape_points(&fit, &b), feats)
    }

    /// Cosine similarity of each point's descriptor with its training mean.
    pub(super) fn point_agreement(&self, pyr: &ImagePyramid, shape: &[[f64; 2]]) -> Vec<f64> {
        let last = *self.settings.steps.last().unwrap_or(&1.0);
        let (_, feats) = self.features(pyr, shape, last);
        self.agreement_of(&feats)
    }

    /// [`Self::point_agreement`] from descriptors already read at the last step.
    fn agreement_of(&self, feats: &[f32]) -> Vec<f64> {
        feats
            .chunks_exact(DESCRIPTOR_LEN)
            .zip(&self.point_means)
            .map(|(d, m)| d.iter().zip(m).map(|(a, b)| (a * b) as f64).sum())
            .collect()
    }

    /// The first shape for a box `[x, y, w, h]` found by cascade `cascade` of the chain.
    pub fn start_from_box(&self, rect: [f64; 4], cascade: usize) -> Vec<[f64; 2]> {
        start_in(&self.cascades, &FaceBox { rect, cascade }).apply_all(&self.reference)
    }

    /// The mean shape placed where `shape` is, by its similarity alone: a start that keeps
    /// a previous frame's position, size and roll but none of its shape, so a search from
    /// it is a fresh search (no error carried from frame to frame), started from a box
    /// that is better than a detector's.
    pub fn start_from_shape(&self, shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
        align(&self.reference, shape).apply_all(&self.reference)
    }

    /// The model shape `x̄ + P·b` moved by `t` (`t` maps Procrustes units to pixels).
    pub fn shape_points(&self, t: &Similarity, b: &DVector<f64>) -> Vec<[f64; 2]> {
        t.apply_all(&to_points(&self.shape.reconstruct(b)))
    }

    /// Fits pose and shape parameters to target points (Cootes' iterative scheme), the
    /// parameters limited to ±`shape_limit` standard deviations.
    pub fn fit_shape(&self, target: &[[f64; 2]], b: &mut DVector<f64>) -> Similarity {
        let w = vec![1.0; target.len()];
        let mut t = Similarity::IDENTITY;
        for _ in 0..4 {
            let model = to_points(&self.shape.reconstruct(b));
            t = align_weighted(&model, target, &w);
            let yv = to_vector(&t.inverse().apply_all(target));
            let dot = yv.dot(&self.shape.mean).max(1e-9);
            *b = self.shape.project(&(yv / dot));
            self.shape.clamp(b, self.settings.shape_limit);
        }
        t
    }

    /// Searches from a box found by cascade `cascade` of the chain.
    pub fn search_box(&self, gray: &image::GrayImage, rect: [f64; 4], cascade: usize) -> AsmFit {
        let pyr = ImagePyramid::new(gray);
        self.search(&pyr, &self.start_from_box(rect, cascade), 0)
    }

    /// Runs ridge stages `first..end` from `start`; also hands back the descriptors the
    /// last of them read if it ran at the last step.
    pub(super) fn run_ridge(
        &self,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        first: usize,
        end: usize,
    ) -> (Vec<[f64; 2]>, Option<Vec<f32>>) {
        let mut shape = start.to_vec();
        let last_step = *self.settings.steps.last().unwrap_or(&1.0);
        let mut last_feats = None;
        let end = end.min(self.stages.len());
        for stage in &self.stages[first.min(end)..end] {
            let (next, feats) = self.apply_stage_with_features(pyr, stage, &shape);
            last_feats = (stage.step == last_step).then_some(feats);
            shape = next;
        }
        (shape, last_feats)
    }

    /// Runs the stages from `first` on, starting at `start`. Confidence is read from the
    /// descriptors the last stage sampled when it runs at the last step (they lie within
    /// its final move, a fraction of a pixel, of the result), which saves a descriptor
    /// pass per search.
    pub fn search(&self, pyr: &ImagePyramid, start: &[[f64; 2]], first: usize) -> AsmFit {
        self.search_with(self.cnn.as_ref(), CNN_PASSES, true, pyr, start, first)
    }

    /// [`Self::search`] for a photo: with [`Self::photo_cnn`] where there is one.
    pub fn photo_search(&self, pyr: &ImagePyramid, start: &[[f64; 2]], first: usize) -> AsmFit {
        let net = self.photo_cnn.as_ref().or(self.cnn.as_ref());
        self.search_with(net, CNN_PASSES, true, pyr, start, first)
    }

    /// The search with network `cnn` run `passes` times, both ways where
    /// [`Self::symmetric`] is set ([`Self::search_passes`]).
    fn search_with(
        &self,
        cnn: Option<&LandmarkCnn>,
        passes: usize,
        confidence_at_blend: bool,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        first: usize,
    ) -> AsmFit {
        self.both_ways(pyr, start, |pyr, start| {
            self.search_passes(cnn, pyr, start, first, passes, confidence_at_blend)
        })
    }

    /// [`Self::search`] as the tracker runs it every frame: from the last frame's face,
    /// whose similarity is already close, the network runs once, and the confidence is
    /// read from the descriptors the last ridge stage sampled rather than by a descriptor
    /// pass at the blended points (a sixth of the frame's descriptors; on the clips and
    /// moving sequences of `eval-track` the same figures to ±0.0002).
    pub fn track_search(&self, pyr: &ImagePyramid, start: &[[f64; 2]], first: usize) -> AsmFit {
        self.search_with(
            self.cnn.as_ref(),
            TRACK_CNN_PASSES,
            false,
            pyr,
            start,
            first,
        )
    }

    /// [`Self::track_search`] on the mirror image of the frame from the mirror image of
    /// `start`, mirrored back (points and per-point quality re-indexed). A mirrored
    /// frame's result is exactly the mirror image of `track_search`'s on the frame itself,
    /// so a tracker that alternates the two from frame to frame and gives the mean of the
    /// last two sees both sides alike at the cost of one search a frame.
    pub fn track_search_mirrored(
        &self,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        first: usize,
    ) -> AsmFit {
        if self.symmetric {
            return self.track_search(pyr, start, first);
        }
        let w = pyr.levels[0].width as f64;
        let other = self.search_passes(
            self.cnn.as_ref(),
            pyr.mirrored(),
            &mirror_shape(start, w),
            first,
            TRACK_CNN_PASSES,
            false,
        );
        mirrored_back(other, w)
    }

    /// `search(pyr, start)`, and where [`Self::symmetric`] is set its mean with the same
    /// search on the mirrored pyramid from the mirrored start, mirrored back: for the
    /// mirror image `M` of a frame, `½(f(I) + M f(M I))` is exactly the mirror image of
    /// what `M I` gives, as long as the pyramid mirrors exactly (every level's width even,
    /// [`ImagePyramid::mirrored`]).
    fn both_ways(
        &self,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        search: impl Fn(&ImagePyramid, &[[f64; 2]]) -> AsmFit,
    ) -> AsmFit {
        let fit = search(pyr, start);
        if !self.symmetric {
            return fit;
        }
        let w = pyr.levels[0].width as f64;
        let other = mirrored_back(search(pyr.mirrored(), &mirror_shape(start, w)), w);
        fit.mean_with(&other)
    }

    fn search_passes(
        &self,
        cnn: Option<&LandmarkCnn>,
        pyr: &ImagePyramid,
        start: &[[f64; 2]],
        first: usize,
        passes: usize,
        confidence_at_blend: bool,
    ) -> AsmFit {
        let end = self.stages.len();
        let unseen = || AsmFit {
            quality: vec![0.0; start.len()],
            points: start.to_vec(),
            confidence: 0.0,
            stages: 0,
        };
        let (shape, last_feats) = match cnn {
            Some(net) if self.blend_ridge => {
                // The network's points and the ridge stages' from the network's similarity
                // err in different ways: their mean is better than either.
                // A photo's confidence is read at the mean itself: from the descriptors the
                // last ridge stage read, as the ridge stages alone do, 0.5 % more
                // faces68/val faces fail (a false box's fit accepted).
                let Some(from_net) = net.search(pyr, start, passes) else {
                    // The network saw no face there: as for a search lost to infinity.
                    return unseen();
                };
                let (ridge, last) = self.run_ridge(pyr, &self.start_from_shape(&from_net), 0, end);
                let blend = from_net
                    .iter()
                    .zip(&ridge)
                    .map(|(a, b)| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])])
                    .collect();
                (blend, last.filter(|_| !confidence_at_blend))
            }
            Some(net) => match net.search(pyr, start, passes) {
                Some(shape) => (shape, None),
                None => return unseen(),
            },
            None => self.run_ridge(pyr, start, first, end),
        };
        let agreement = match last_feats {
            Some(f) => self.agreement_of(&f),
            None => self.point_agreement(pyr, &shape),
        };

        if !shape.iter().flatten().all(|v| v.is_finite()) {
            // A search that ran off to infinity (absurd model numbers): no points to trust.
            return unseen();
        }
        let span = (self.agreement_good - self.agreement_bad).max(1e-6);
        let quality: Vec<f64> = agreement
            .iter()
            .map(|&a| ((a - self.agreement_bad) / span).clamp(0.0, 1.0))
            .collect();
        let confidence = ((mean(&agreement) - self.agreement_bad) / span).clamp(0.0, 1.0);
        AsmFit {
            points: shape,
            quality,
            confidence,
            stages: match cnn {
                Some(_) => passes,
                None => self.stages.len() - first.min(self.stages.len()),
            },
        }
    }
}

/// The similarity placing the reference shape in a box, by its cascade's map (the first
/// map when the cascade is unknown).
pub(super) fn start_in(maps: &[CascadeMap], b: &FaceBox) -> Similarity {
    let m = maps
        .get(b.cascade)
        .or(maps.first())
        .map(|m| m.map)
        .unwrap_or(BoxMap {
            cx: 0.5,
            cy: 0.55,
            scale: 1.0,
        });
    Similarity {
        a: m.scale * b.rect[2],
        b: 0.0,
        t: [b.rect[0] + b.rect[2] * m.cx, b.rect[1] + b.rect[3] * m.cy],
    }
}

pub(super) fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}
