//! The trained Active Shape Model: the PCA shape model, a cascade of learned descriptor
//! updates, the map from a detector box to the first shape; training and search.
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
use rayon::prelude::*;

use super::descriptor::{describe, ImagePyramid, DESCRIPTOR_LEN};
use super::draws::Draws;
use super::landmarks::mirror_shape;
use super::pca::{to_points, to_vector, ShapeModel};
use super::procrustes::{
    align, align_weighted, generalised_procrustes, move_in_frame, residual_in_frame, Similarity,
};
use super::ridge::Ridge;
use super::trees::{RefineSample, TreeRefiner, TreeSettings};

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
    /// How many of the last stages [`AsmModel::search_from_shape`] runs (the tracker runs
    /// every stage from the previous shape's similarity instead: see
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
            starts_per_face: 6,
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
    /// Regression-tree levels run after the ridge stages, if trained.
    pub refiner: Option<TreeRefiner>,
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

/// `a ∘ b`: first `b`, then `a`.
fn compose(a: &Similarity, b: &Similarity) -> Similarity {
    Similarity {
        a: a.a * b.a - a.b * b.b,
        b: a.a * b.b + a.b * b.a,
        t: a.apply(b.t),
    }
}

fn width_of(shape: &[[f64; 2]]) -> f64 {
    let (lo, hi) = shape.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p[0]), hi.max(p[0]))
    });
    (hi - lo).max(1e-9)
}

/// Orthonormal basis of the similarity moves of `reference` followed by `modes`
/// (Gram–Schmidt; directions already spanned are dropped).
fn update_basis(reference: &[[f64; 2]], modes: &DMatrix<f64>) -> DMatrix<f64> {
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

/// Each training face, then `copies − 1` copies of it turned (±25°) and scaled (±15 %)
/// about the face's centre and relit (gain 0.7–1.3, offset ±20 grey levels) at random: new
/// pixels for the same face, so that what is learned is less tied to the photos. Copies
/// have no detector box (their starts are drawn).
fn warped_copies(samples: &[TrainSample], copies: usize, draws: &mut Draws) -> Vec<TrainSample> {
    let mut out = Vec::with_capacity(samples.len() * copies.max(1));
    for s in samples {
        out.push(TrainSample {
            gray: s.gray.clone(),
            points: s.points.clone(),
            face_box: s.face_box,
        });
        for _ in 1..copies.max(1) {
            let angle = draws.within(-25.0, 25.0).to_radians();
            let scale = draws.within(0.85, 1.15);
            let (gain, offset) = (draws.within(0.7, 1.3), draws.within(-20.0, 20.0));
            let c = super::procrustes::centroid(&s.points);
            // Output pixel q shows the photo at c + R(θ)(q − c)/s.
            let (a, b) = (angle.cos() / scale, angle.sin() / scale);
            let to_src = Similarity {
                a,
                b,
                t: [c[0] - (a * c[0] - b * c[1]), c[1] - (b * c[0] + a * c[1])],
            };
            let src = super::descriptor::FloatImage::from_gray(&s.gray);
            let gray = image::GrayImage::from_fn(s.gray.width(), s.gray.height(), |x, y| {
                let p = to_src.apply([x as f64, y as f64]);
                let v = src.sample(p[0], p[1]) as f64 * gain + offset;
                image::Luma([v.round().clamp(0.0, 255.0) as u8])
            });
            out.push(TrainSample {
                gray,
                points: to_src.inverse().apply_all(&s.points),
                face_box: None,
            });
        }
    }
    out
}

/// A training face as searched: image (possibly mirrored), truth, starting shapes.
struct Variant<'a> {
    sample: &'a TrainSample,
    mirrored: bool,
    truth: Vec<[f64; 2]>,
    shapes: Vec<Vec<[f64; 2]>>,
}

impl Variant<'_> {
    fn gray(&self) -> std::borrow::Cow<'_, image::GrayImage> {
        if self.mirrored {
            std::borrow::Cow::Owned(image::imageops::flip_horizontal(&self.sample.gray))
        } else {
            std::borrow::Cow::Borrowed(&self.sample.gray)
        }
    }
}

impl AsmModel {
    /// Trains on `samples`, whose boxes come from the detector chain `cascades` (names);
    /// deterministic for a given input order and settings. `progress(done, total)` is
    /// called as the work advances.
    pub fn train(
        samples: &[TrainSample],
        cascades: &[&str],
        settings: AsmSettings,
        progress: impl Fn(usize, usize) + Sync,
    ) -> AsmModel {
        let aligned = aligned_shapes(samples, settings.mirror);
        let shape = ShapeModel::fit(&aligned, settings.variance_share, settings.max_modes);
        let mean_shape = to_points(&shape.mean);
        let r = settings.face_width / width_of(&mean_shape);
        let reference: Vec<[f64; 2]> = mean_shape.iter().map(|p| [p[0] * r, p[1] * r]).collect();
        let basis = update_basis(&reference, &shape.modes);

        // Box maps per cascade, and the spread of box starts around the truth (as
        // reference-frame moves).
        let median = |mut v: Vec<f64>, fallback: f64| -> f64 {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(fallback)
        };
        let mut maps: Vec<CascadeMap> = Vec::new();
        for (ci, name) in cascades.iter().enumerate() {
            let fits: Vec<(f64, f64, f64)> = samples
                .iter()
                .filter_map(|s| s.face_box.filter(|b| b.cascade == ci).map(|b| (s, b.rect)))
                .map(|(s, b)| {
                    let t = align(&reference, &s.points);
                    (
                        (t.t[0] - b[0]) / b[2],
                        (t.t[1] - b[1]) / b[3],
                        t.scale() / b[2],
                    )
                })
                .collect();
            // A cascade that found no training face borrows the first one's map.
            let fallback = maps.first().map(|m| m.map).unwrap_or(BoxMap {
                cx: 0.5,
                cy: 0.55,
                scale: 0.9 / settings.face_width,
            });
            maps.push(CascadeMap {
                name: name.to_string(),
                map: BoxMap {
                    cx: median(fits.iter().map(|m| m.0).collect(), fallback.cx),
                    cy: median(fits.iter().map(|m| m.1).collect(), fallback.cy),
                    scale: median(fits.iter().map(|m| m.2).collect(), fallback.scale),
                },
                faces: fits.len() as u32,
            });
        }
        let residuals = start_residuals(samples, &maps, &reference);
        let mut draws = Draws(settings.seed);
        let mut variants = make_variants(
            samples,
            settings.mirror,
            &maps,
            &reference,
            &residuals,
            settings.starts_per_face,
            &mut draws,
        );

        let n_points = reference.len();
        let features = n_points * DESCRIPTOR_LEN;
        let rows: usize = variants.iter().map(|v| v.shapes.len()).sum();
        let total = variants.len() * (settings.steps.len() + 1);
        let done = std::sync::atomic::AtomicUsize::new(0);
        let tick = || {
            let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(d, total);
        };
        let mut model = AsmModel {
            settings: settings.clone(),
            shape,
            reference,
            basis,
            stages: Vec::new(),
            cascades: maps.clone(),
            point_means: vec![vec![0.0; DESCRIPTOR_LEN]; n_points],
            agreement_good: 1.0,
            agreement_bad: 0.0,
            trained_faces: samples.len() as u32,
            trained_boxes: maps.iter().map(|m| m.faces).sum(),
            refiner: None,
        };
        for &step in &settings.steps {
            // Features and targets of every start, in a fixed order.
            let per_variant: Vec<(Vec<f32>, Vec<f32>)> = variants
                .par_iter()
                .map(|v| {
                    let pyr = ImagePyramid::new(&v.gray());
                    let mut x = Vec::with_capacity(v.shapes.len() * features);
                    let mut y = Vec::with_capacity(v.shapes.len() * model.basis.ncols());
                    for s in &v.shapes {
                        let (t, feats) = model.features(&pyr, s, step);
                        x.extend_from_slice(&feats);
                        let d = residual_in_frame(&t, s, &v.truth);
                        y.extend((model.basis.transpose() * d).iter().map(|&v| v as f32));
                    }
                    tick();
                    (x, y)
                })
                .collect();
            let mut x = Vec::with_capacity(rows * features);
            let mut y = Vec::new();
            for (xv, yv) in per_variant {
                x.extend_from_slice(&xv);
                y.extend_from_slice(&yv);
            }
            let update = Ridge::fit(&x, &y, features, model.basis.ncols(), settings.ridge);
            drop(x);
            let stage = Stage { step, update };
            variants.par_iter_mut().for_each(|v| {
                let pyr = ImagePyramid::new(&v.gray());
                for s in v.shapes.iter_mut() {
                    *s = model.apply_stage(&pyr, &stage, s);
                }
            });
            model.stages.push(stage);
        }

        // Point means at the truth, and the agreement of good and bad shapes.
        let last = *settings.steps.last().unwrap_or(&1.0);
        let at_truth: Vec<Vec<f32>> = variants
            .par_iter()
            .map(|v| {
                let pyr = ImagePyramid::new(&v.gray());
                tick();
                model.features(&pyr, &v.truth, last).1
            })
            .collect();
        let mut sums = vec![0f64; features];
        for f in &at_truth {
            for (s, &v) in sums.iter_mut().zip(f) {
                *s += v as f64;
            }
        }
        for (i, pm) in model.point_means.iter_mut().enumerate() {
            let sl = &sums[i * DESCRIPTOR_LEN..(i + 1) * DESCRIPTOR_LEN];
            let norm = sl.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            *pm = sl.iter().map(|&v| (v / norm) as f32).collect();
        }
        let ag: Vec<(f64, f64)> = variants
            .par_iter()
            .map(|v| {
                let pyr = ImagePyramid::new(&v.gray());
                let t = align(&model.reference, &v.truth);
                let off = t.scale() * model.settings.face_width * 0.5;
                let moved: Vec<[f64; 2]> = v.truth.iter().map(|p| [p[0] + off, p[1]]).collect();
                (
                    mean(&model.point_agreement(&pyr, &v.shapes[0])),
                    mean(&model.point_agreement(&pyr, &moved)),
                )
            })
            .collect();
        model.agreement_good = median(ag.iter().map(|a| a.0).collect(), 1.0);
        model.agreement_bad = median(ag.iter().map(|a| a.1).collect(), 0.0);
        model
    }

    /// Trains the regression-tree levels that refine the ridge stages' result (replacing
    /// any the model has), on the same faces: each start (drawn as in [`Self::train`]) is
    /// searched by the ridge stages, and the trees learn what is left. Deterministic;
    /// `progress(done, total)` counts trees.
    pub fn train_refiner(
        &mut self,
        samples: &[TrainSample],
        settings: TreeSettings,
        progress: impl Fn(usize, usize) + Sync,
    ) {
        let aligned = aligned_shapes(samples, self.settings.mirror);
        let fine = ShapeModel::fit(&aligned, settings.variance_share, 2 * self.reference.len());
        let basis = update_basis(&self.reference, &fine.modes);
        let residuals = start_residuals(samples, &self.cascades, &self.reference);
        let mut draws = Draws(settings.seed);
        let copies = warped_copies(samples, settings.warps, &mut draws);
        let variants = make_variants(
            &copies,
            self.settings.mirror,
            &self.cascades,
            &self.reference,
            &residuals,
            settings.starts_per_face,
            &mut draws,
        );
        self.refiner = None;
        let searched: Vec<Vec<Vec<[f64; 2]>>> = variants
            .par_iter()
            .map(|v| {
                let pyr = ImagePyramid::new(&v.gray());
                v.shapes
                    .iter()
                    .map(|s| self.run_ridge(&pyr, s, 0, settings.ridge_stages).0)
                    .collect()
            })
            .collect();
        let mut train: Vec<RefineSample> = variants
            .iter()
            .zip(searched)
            .enumerate()
            .flat_map(|(i, (v, shapes))| {
                shapes.into_iter().map(move |shape| RefineSample {
                    image: i,
                    truth: &v.truth,
                    shape,
                })
            })
            .collect();
        let refiner = TreeRefiner::train(
            &mut train,
            variants.len(),
            |i| ImagePyramid::new(&variants[i].gray()),
            &self.reference,
            basis,
            settings,
            progress,
        );
        self.refiner = Some(refiner);
    }

    /// Similarity from the reference frame to the image for `shape`, and the descriptors
    /// of all its points at grid spacing `step`.
    fn features(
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

    fn apply_stage(&self, pyr: &ImagePyramid, stage: &Stage, shape: &[[f64; 2]]) -> Vec<[f64; 2]> {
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
    fn point_agreement(&self, pyr: &ImagePyramid, shape: &[[f64; 2]]) -> Vec<f64> {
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

    /// Searches from a previous shape (as the tracker does every frame): only the last
    /// [`AsmSettings::track_stages`] stages run.
    pub fn search_from_shape(&self, gray: &image::GrayImage, shape: &[[f64; 2]]) -> AsmFit {
        let pyr = ImagePyramid::new(gray);
        let first = self.stages.len().saturating_sub(self.settings.track_stages);
        self.search(&pyr, shape, first)
    }

    /// Runs ridge stages `first..end` from `start`; also hands back the descriptors the
    /// last of them read if it ran at the last step.
    fn run_ridge(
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
        let end = self
            .refiner
            .as_ref()
            .map_or(self.stages.len(), |r| r.settings.ridge_stages);
        let (mut shape, mut last_feats) = self.run_ridge(pyr, start, first, end);
        if let Some(r) = &self.refiner {
            shape = r.refine(pyr, &self.reference, &shape);
            last_feats = None;
        }
        let agreement = match last_feats {
            Some(f) => self.agreement_of(&f),
            None => self.point_agreement(pyr, &shape),
        };

        if !shape.iter().flatten().all(|v| v.is_finite()) {
            // A search that ran off to infinity (absurd model numbers): no points to trust.
            return AsmFit {
                quality: vec![0.0; start.len()],
                points: start.to_vec(),
                confidence: 0.0,
                stages: 0,
            };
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
            stages: self.stages.len() - first.min(self.stages.len()),
        }
    }
}

/// The training shapes (and their mirror images) after generalised Procrustes alignment.
fn aligned_shapes(samples: &[TrainSample], mirror: bool) -> Vec<Vec<[f64; 2]>> {
    let mut shapes: Vec<Vec<[f64; 2]>> = Vec::new();
    for s in samples {
        shapes.push(s.points.clone());
        if mirror {
            shapes.push(mirror_shape(&s.points, s.gray.width() as f64));
        }
    }
    generalised_procrustes(&shapes, 1e-9, 50).1
}

/// How far each training face's detector start is from its truth: `truth⁻¹ ∘ start`, a
/// similarity of the reference frame. Drawn from to make more starts.
fn start_residuals(
    samples: &[TrainSample],
    maps: &[CascadeMap],
    reference: &[[f64; 2]],
) -> Vec<Similarity> {
    let mut residuals = Vec::new();
    for s in samples {
        if let Some(b) = &s.face_box {
            let truth = align(reference, &s.points);
            residuals.push(compose(&truth.inverse(), &start_in(maps, b)));
        }
    }
    if residuals.is_empty() {
        residuals.push(Similarity {
            a: 1.05,
            b: 0.03,
            t: [3.0, 4.0],
        });
    }
    residuals
}

/// Every training face (and its mirror image) with `starts` starting shapes: the
/// detector's, then truths moved by drawn start residuals.
fn make_variants<'a>(
    samples: &'a [TrainSample],
    mirror: bool,
    maps: &[CascadeMap],
    reference: &[[f64; 2]],
    residuals: &[Similarity],
    starts: usize,
    draws: &mut Draws,
) -> Vec<Variant<'a>> {
    let mut variants = Vec::new();
    for s in samples {
        let w = s.gray.width() as f64;
        for mirrored in [false, true] {
            if mirrored && !mirror {
                continue;
            }
            let truth = if mirrored {
                mirror_shape(&s.points, w)
            } else {
                s.points.clone()
            };
            let at_truth = align(reference, &truth);
            let mut shapes = Vec::new();
            if let Some(mut b) = s.face_box {
                if mirrored {
                    b.rect[0] = w - b.rect[0] - b.rect[2];
                }
                shapes.push(start_in(maps, &b).apply_all(reference));
            }
            while shapes.len() < starts.max(1) {
                let mut res = residuals[draws.below(residuals.len())];
                if mirrored {
                    // A mirrored face's start error is the mirror of a real one's.
                    res.b = -res.b;
                    res.t[0] = -res.t[0];
                }
                shapes.push(compose(&at_truth, &res).apply_all(reference));
            }
            variants.push(Variant {
                sample: s,
                mirrored,
                truth,
                shapes,
            });
        }
    }
    variants
}

/// The similarity placing the reference shape in a box, by its cascade's map (the first
/// map when the cascade is unknown).
fn start_in(maps: &[CascadeMap], b: &FaceBox) -> Similarity {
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

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}
