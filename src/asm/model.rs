//! The trained Active Shape Model: shape model, multi-resolution profile models and the
//! mapping from a detector box to the initial shape; training, search and its file.
//!
//! All profile work happens in a normalised frame: the image is resized so that the face
//! is [`AsmSettings::face_width`] pixels wide, then halved for each coarser level.

use nalgebra::DVector;

use super::landmarks::{mirror_shape, normals};
use super::pca::{to_points, to_vector, ShapeModel};
use super::procrustes::{align, align_weighted, generalised_procrustes, Similarity};
use super::profile::{profile, profile_len, FloatImage, ProfileModel};

/// Training settings, stored in the model file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AsmSettings {
    pub levels: usize,
    /// Profiles have `2k + 1` samples along the normal…
    pub profile_half: usize,
    /// …on `2j + 1` lines along the tangent (0: 1-D profiles).
    pub profile_half_width: usize,
    /// Candidate offsets `−m … m` along the normal, per level.
    pub search_half: usize,
    /// Face width (mean-shape width) of the normalised frame, pixels.
    pub face_width: f64,
    /// Share of shape variance the PCA keeps.
    pub variance_share: f64,
    pub max_modes: usize,
    /// Shape parameters are limited to ±this many standard deviations.
    pub shape_limit: f64,
    pub ridge: f64,
    /// Train on mirrored copies too.
    pub mirror: bool,
    /// Gaussian σ (pixels) applied to every pyramid level before sampling.
    pub smoothing: f64,
    /// Weight of the pull of shape parameters toward the mean (in units of `1/λᵢ`).
    pub shape_prior: f64,
}

impl Default for AsmSettings {
    fn default() -> Self {
        AsmSettings {
            levels: 4,
            profile_half: 4,
            profile_half_width: 0,
            search_half: 2,
            face_width: 160.0,
            variance_share: 0.98,
            max_modes: 40,
            shape_limit: 3.0,
            ridge: 0.05,
            mirror: true,
            smoothing: 1.0,
            shape_prior: 1e-4,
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

/// One training face: its image, its 68 points, and the detector's box if one was found.
pub struct TrainSample {
    pub gray: image::GrayImage,
    pub points: Vec<[f64; 2]>,
    pub face_box: Option<[f64; 4]>,
}

/// The model.
#[derive(Debug, Clone, PartialEq)]
pub struct AsmModel {
    pub settings: AsmSettings,
    pub shape: ShapeModel,
    /// `profiles[level][point]`.
    pub profiles: Vec<Vec<ProfileModel>>,
    pub box_map: BoxMap,
    /// Width of the mean shape in model units.
    pub mean_width: f64,
    /// Training faces used, and how many had a detector box.
    pub trained_faces: u32,
    pub trained_boxes: u32,
}

/// Result of a search.
#[derive(Debug, Clone, PartialEq)]
pub struct AsmFit {
    /// Points in image pixels (0-based).
    pub points: Vec<[f64; 2]>,
    /// Per point, in [0, 1]: how well the final profile matched.
    pub quality: Vec<f64>,
    /// Overall confidence in [0, 1]; low when the search went wrong.
    pub confidence: f64,
    pub iterations: usize,
}

fn width_of(shape: &[[f64; 2]]) -> f64 {
    let (lo, hi) = shape.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
        (lo.min(p[0]), hi.max(p[0]))
    });
    (hi - lo).max(1e-9)
}

fn scale_points(shape: &[[f64; 2]], s: f64) -> Vec<[f64; 2]> {
    shape.iter().map(|p| [p[0] * s, p[1] * s]).collect()
}

/// The normalised image pyramid for a face whose model-to-image scale is `scale`.
fn pyramid(
    gray: &image::GrayImage,
    scale: f64,
    settings: &AsmSettings,
    mean_width: f64,
) -> (f64, Vec<FloatImage>) {
    let r = settings.face_width / (scale * mean_width);
    let w = ((gray.width() as f64 * r).round() as u32).clamp(8, 4096);
    let h = ((gray.height() as f64 * r).round() as u32).clamp(8, 4096);
    let r = w as f64 / gray.width() as f64;
    let mut level = image::imageops::resize(gray, w, h, image::imageops::FilterType::Triangle);
    let smooth = |img: &image::GrayImage| {
        FloatImage::from_gray(&image::imageops::blur(img, settings.smoothing as f32))
    };
    let mut out = vec![smooth(&level)];
    for _ in 1..settings.levels {
        let (w, h) = ((level.width() / 2).max(4), (level.height() / 2).max(4));
        level = image::imageops::resize(&level, w, h, image::imageops::FilterType::Triangle);
        out.push(smooth(&level));
    }
    (r, out)
}

impl AsmModel {
    /// Trains on `samples` (deterministic for a given input order).
    pub fn train(
        samples: &[TrainSample],
        settings: AsmSettings,
        mut progress: impl FnMut(usize, usize),
    ) -> AsmModel {
        // Shapes, with mirrored copies.
        let mut shapes: Vec<Vec<[f64; 2]>> = Vec::new();
        for s in samples {
            shapes.push(s.points.clone());
            if settings.mirror {
                shapes.push(mirror_shape(&s.points, s.gray.width() as f64));
            }
        }
        let (_, aligned) = generalised_procrustes(&shapes, 1e-9, 50);
        let shape = ShapeModel::fit(&aligned, settings.variance_share, settings.max_modes);
        let mean = to_points(&shape.mean);
        let mean_width = width_of(&mean);
        let k = profile_len(settings.profile_half, settings.profile_half_width);
        let mut collected: Vec<Vec<Vec<Vec<f32>>>> =
            vec![vec![Vec::new(); mean.len()]; settings.levels];
        let mut maps = Vec::new();
        let total = samples.len();
        for (si, s) in samples.iter().enumerate() {
            let variants: Vec<(image::GrayImage, Vec<[f64; 2]>)> = if settings.mirror {
                vec![
                    (s.gray.clone(), s.points.clone()),
                    (
                        image::imageops::flip_horizontal(&s.gray),
                        mirror_shape(&s.points, s.gray.width() as f64),
                    ),
                ]
            } else {
                vec![(s.gray.clone(), s.points.clone())]
            };
            for (img, pts) in &variants {
                let t = align(&mean, pts);
                let (r, levels) = pyramid(img, t.scale(), &settings, mean_width);
                for (l, level) in levels.iter().enumerate() {
                    let f = r / (1u64 << l) as f64;
                    let p = scale_points(pts, f);
                    let n = normals(&p);
                    for i in 0..p.len() {
                        let mut prof = vec![0f32; k];
                        profile(
                            level,
                            p[i],
                            n[i],
                            settings.profile_half,
                            settings.profile_half_width,
                            &mut prof,
                        );
                        collected[l][i].push(prof);
                    }
                }
            }
            if let Some(b) = s.face_box {
                let t = align(&mean, &s.points);
                maps.push((
                    (t.t[0] - b[0]) / b[2],
                    (t.t[1] - b[1]) / b[3],
                    t.scale() / b[2],
                ));
            }
            progress(si + 1, total);
        }
        let profiles = collected
            .iter()
            .map(|lv| {
                lv.iter()
                    .map(|samples| ProfileModel::fit(samples, settings.ridge))
                    .collect()
            })
            .collect();
        let median = |mut v: Vec<f64>| -> f64 {
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                f64::NAN
            } else {
                v[v.len() / 2]
            }
        };
        let box_map = if maps.is_empty() {
            BoxMap {
                cx: 0.5,
                cy: 0.55,
                scale: 0.9 / mean_width,
            }
        } else {
            BoxMap {
                cx: median(maps.iter().map(|m| m.0).collect()),
                cy: median(maps.iter().map(|m| m.1).collect()),
                scale: median(maps.iter().map(|m| m.2).collect()),
            }
        };
        AsmModel {
            settings,
            shape,
            profiles,
            box_map,
            mean_width,
            trained_faces: samples.len() as u32,
            trained_boxes: maps.len() as u32,
        }
    }

    /// The model-to-image similarity that puts the mean shape into a detector box.
    pub fn init_from_box(&self, b: [f64; 4]) -> Similarity {
        let s = self.box_map.scale * b[2];
        Similarity {
            a: s,
            b: 0.0,
            t: [b[0] + b[2] * self.box_map.cx, b[1] + b[3] * self.box_map.cy],
        }
    }

    /// The model shape `x̄ + P·b` moved by `t`.
    pub fn shape_points(&self, t: &Similarity, b: &DVector<f64>) -> Vec<[f64; 2]> {
        t.apply_all(&to_points(&self.shape.reconstruct(b)))
    }

    /// Fits pose and shape parameters to target points (Cootes' iterative scheme), the
    /// parameters limited to ±`shape_limit` standard deviations.
    pub fn fit_shape(&self, target: &[[f64; 2]], b: &mut DVector<f64>) -> Similarity {
        self.fit_shape_weighted(target, &vec![1.0; target.len()], b)
    }

    /// [`Self::fit_shape`] with a weight per point: pose by weighted Procrustes, shape
    /// parameters by weighted least squares `b = (Pᵀ W P + λΛ⁻¹)⁻¹ Pᵀ W (y − x̄)` with a
    /// small prior toward the mean shape, then limited.
    pub fn fit_shape_weighted(
        &self,
        target: &[[f64; 2]],
        w: &[f64],
        b: &mut DVector<f64>,
    ) -> Similarity {
        let mut t = Similarity::IDENTITY;
        let p = &self.shape.modes;
        let n = p.nrows();
        let wv = DVector::from_iterator(n, w.iter().flat_map(|&x| [x, x]));
        let mean_w = w.iter().sum::<f64>() / w.len().max(1) as f64;
        let mut ptw = p.transpose();
        for (mut col, &wi) in ptw.column_iter_mut().zip(wv.iter()) {
            col *= wi;
        }
        let mut normal = &ptw * p;
        for (i, v) in self.shape.variances.iter().enumerate() {
            normal[(i, i)] += self.settings.shape_prior * mean_w / v.max(1e-12);
        }
        let solver = normal.cholesky();
        for _ in 0..6 {
            let model = to_points(&self.shape.reconstruct(b));
            t = align_weighted(&model, target, w);
            let y = t.inverse().apply_all(target);
            let yv = to_vector(&y);
            let dot = yv.dot(&self.shape.mean).max(1e-9);
            let d = yv / dot - &self.shape.mean;
            *b = match &solver {
                Some(c) => c.solve(&(&ptw * d)),
                None => self.shape.modes.transpose() * d,
            };
            self.shape.clamp(b, self.settings.shape_limit);
        }
        t
    }

    /// Searches from a face box.
    pub fn search_box(&self, gray: &image::GrayImage, b: [f64; 4]) -> AsmFit {
        let init = self.init_from_box(b);
        self.search(gray, init, DVector::zeros(self.shape.n_modes()))
    }

    /// Searches from a previous shape (as the tracker does every frame).
    pub fn search_from_shape(&self, gray: &image::GrayImage, shape: &[[f64; 2]]) -> AsmFit {
        let mut b = DVector::zeros(self.shape.n_modes());
        let t = self.fit_shape(shape, &mut b);
        self.search(gray, t, b)
    }

    /// Multi-resolution search: at each level, coarse to fine, every point moves along
    /// its normal to the best profile match, then the shape model is fitted to the moved
    /// points, until few points move; then the next level.
    pub fn search(&self, gray: &image::GrayImage, init: Similarity, mut b: DVector<f64>) -> AsmFit {
        let st = &self.settings;
        let (r, levels) = pyramid(gray, init.scale(), st, self.mean_width);
        // Work in level-0 normalised pixels.
        let mut t = Similarity {
            a: init.a * r,
            b: init.b * r,
            t: [init.t[0] * r, init.t[1] * r],
        };
        let k = profile_len(st.profile_half, st.profile_half_width);
        let m = st.search_half as isize;
        let mut prof = vec![0f32; k];
        let mut iterations = 0;
        let mut best_d = vec![0f32; self.shape.mean.len() / 2];
        for l in (0..levels.len()).rev() {
            let f = 1.0 / (1u64 << l) as f64;
            let img = &levels[l];
            for _ in 0..8 {
                iterations += 1;
                let pts = scale_points(&self.shape_points(&t, &b), f);
                let n = normals(&pts);
                let mut target = Vec::with_capacity(pts.len());
                let mut close = 0;
                for i in 0..pts.len() {
                    let mut best = (f32::INFINITY, 0isize);
                    for off in -m..=m {
                        let p = [
                            pts[i][0] + off as f64 * n[i][0],
                            pts[i][1] + off as f64 * n[i][1],
                        ];
                        profile(
                            img,
                            p,
                            n[i],
                            st.profile_half,
                            st.profile_half_width,
                            &mut prof,
                        );
                        let d = self.profiles[l][i].distance(&prof);
                        if d < best.0 {
                            best = (d, off);
                        }
                    }
                    best_d[i] = best.0;
                    if best.1.abs() <= 1 {
                        close += 1;
                    }
                    let p = [
                        pts[i][0] + best.1 as f64 * n[i][0],
                        pts[i][1] + best.1 as f64 * n[i][1],
                    ];
                    target.push([p[0] / f, p[1] / f]);
                }
                // Points whose best match is poor count less in the fit.
                let mut sorted = best_d.clone();
                sorted.sort_by(f32::total_cmp);
                let med = sorted[sorted.len() / 2].max(1e-6) as f64;
                let w: Vec<f64> = best_d
                    .iter()
                    .map(|&d| 1.0 / (1.0 + (d as f64 / med).powi(2)))
                    .collect();
                t = self.fit_shape_weighted(&target, &w, &mut b);
                if close as f64 >= 0.9 * pts.len() as f64 {
                    break;
                }
            }
        }
        let pts = self.shape_points(&t, &b);
        let points = pts.iter().map(|p| [p[0] / r, p[1] / r]).collect();
        // A profile's Mahalanobis distance is about its length when it fits.
        let quality: Vec<f64> = best_d
            .iter()
            .map(|&d| (-(d as f64) / (2.0 * k as f64)).exp())
            .collect();
        let confidence = quality.iter().sum::<f64>() / quality.len().max(1) as f64;
        AsmFit {
            points,
            quality,
            confidence,
            iterations,
        }
    }
}
