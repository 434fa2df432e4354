//! Training the Active Shape Model: the shape model and the reference frame from the
//! annotated faces, the map from detector boxes to first shapes, then each stage's ridge
//! update learned from many perturbed starts per face (mirrored and warped copies
//! included).

use rayon::prelude::*;

use super::descriptor::{ImagePyramid, DESCRIPTOR_LEN};
use super::draws::Draws;
use super::landmarks::mirror_shape;
use super::model::{
    compose, mean, start_in, update_basis, width_of, AsmModel, AsmSettings, BoxMap, CascadeMap,
    Stage, TrainSample,
};
use super::pca::{to_points, ShapeModel};
use super::procrustes::{align, generalised_procrustes, residual_in_frame, Similarity};
use super::ridge::Ridge;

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
            cnn: None,
            photo_cnn: None,
            blend_ridge: false,
            symmetric: false,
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
