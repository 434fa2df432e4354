//! The per-frame tracker: acquire (full-frame detection), track (landmarks from the last
//! shape, a region-of-interest re-detection when confidence falls), lost (hold the last
//! good pose, ease toward neutral, re-detect with back-off).

use std::time::Instant;

use image::GrayImage;

use super::landmarker::{rect_f64, FaceLandmarker};
use super::one_euro::{OneEuroFilter, OneEuroSettings};
use crate::asm::{AsmFit, ImagePyramid};
use crate::candide::Params;
use crate::detect::{detect_roi, equalize_hist, Rect};
use crate::fit::CandideFitter;

/// Where the tracker stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackState {
    Acquire,
    Track,
    Lost,
}

impl TrackState {
    pub fn name(self) -> &'static str {
        match self {
            TrackState::Acquire => "acquire",
            TrackState::Track => "track",
            TrackState::Lost => "lost",
        }
    }
}

/// Tracker settings.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerSettings {
    /// Below this landmark confidence a tracked face is re-detected around its box.
    pub redetect_below: f64,
    /// Below this (after re-detection) the face counts as lost.
    pub lost_below: f64,
    /// Each lost frame multiplies the held AUs by this (easing toward neutral).
    pub lost_decay: f32,
    /// Full-frame detection while lost runs every 1, 2, 4 … frames, at most this many.
    pub max_backoff: u32,
    /// Output smoothing of the parameters.
    pub smoothing: OneEuroSettings,
    pub smooth: bool,
    /// Calibrate the SUs on this many first tracked frames (0: no automatic calibration).
    /// Until calibrated, every frame fits its own SUs.
    pub calibrate_frames: usize,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            redetect_below: 0.55,
            lost_below: 0.35,
            lost_decay: 0.85,
            max_backoff: 8,
            smoothing: OneEuroSettings::default(),
            smooth: true,
            calibrate_frames: 0,
        }
    }
}

/// Milliseconds spent per stage on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub detect: f64,
    pub landmarks: f64,
    pub fit: f64,
    pub total: f64,
}

/// One frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackResult {
    pub frame: u64,
    pub timestamp: f64,
    pub success: bool,
    pub confidence: f64,
    /// The state the frame was processed in.
    pub state: TrackState,
    /// Landmarks in the frame's pixels (empty when no face was ever found).
    pub points: Vec<[f64; 2]>,
    /// Smoothed parameters (neutral before the first face).
    pub params: Params,
    pub face_box: Option<Rect>,
    pub ms: StageTimes,
}

/// The tracker for one video stream.
pub struct Tracker<'a> {
    pub landmarker: &'a FaceLandmarker,
    pub fitter: &'a CandideFitter,
    pub settings: TrackerSettings,
    /// The person's SUs (from calibration), held while tracking once `calibrated`.
    pub su: Vec<f32>,
    /// Whether `su` holds the person's shape; until then each frame fits its own SUs.
    pub calibrated: bool,
    calibration: Option<Calibration>,
    state: TrackState,
    shape: Option<Vec<[f64; 2]>>,
    face_box: Option<Rect>,
    fitted: Option<Params>,
    before: Option<Params>,
    held: Params,
    filter: OneEuroFilter,
    lost_frames: u32,
    last_time: Option<f64>,
}

/// Frames gathered for an SU calibration.
struct Calibration {
    wanted: usize,
    frames: Vec<Vec<[f64; 2]>>,
}

impl<'a> Tracker<'a> {
    pub fn new(
        landmarker: &'a FaceLandmarker,
        fitter: &'a CandideFitter,
        neutral: Params,
        settings: TrackerSettings,
    ) -> Tracker<'a> {
        Tracker {
            landmarker,
            fitter,
            su: neutral.su.clone(),
            calibrated: false,
            calibration: (settings.calibrate_frames > 0).then(|| Calibration {
                wanted: settings.calibrate_frames,
                frames: Vec::new(),
            }),
            filter: OneEuroFilter::new(settings.smoothing),
            settings,
            state: TrackState::Acquire,
            shape: None,
            face_box: None,
            fitted: None,
            before: None,
            held: neutral,
            lost_frames: 0,
            last_time: None,
        }
    }

    pub fn state(&self) -> TrackState {
        self.state
    }

    /// Changes the output smoothing (restarting the filter when the settings differ).
    pub fn set_smoothing(&mut self, settings: OneEuroSettings) {
        if settings != self.settings.smoothing {
            self.settings.smoothing = settings;
            self.filter = OneEuroFilter::new(settings);
        }
    }

    /// Starts an SU calibration on the next `frames` tracked frames (a neutral face
    /// looking at the camera); the SUs then stay fixed. Replaces one under way.
    pub fn calibrate_next(&mut self, frames: usize) {
        self.calibration = (frames > 0).then(|| Calibration {
            wanted: frames,
            frames: Vec::new(),
        });
    }

    /// `(gathered, wanted)` frames while a calibration is under way.
    pub fn calibration_progress(&self) -> Option<(usize, usize)> {
        self.calibration
            .as_ref()
            .map(|c| (c.frames.len(), c.wanted))
    }

    /// Adds a tracked frame to the calibration under way, solving it when complete.
    fn gather_calibration(&mut self, points: &[[f64; 2]]) {
        let Some(c) = &mut self.calibration else {
            return;
        };
        c.frames.push(points.to_vec());
        if c.frames.len() < c.wanted {
            return;
        }
        let all: Vec<usize> = (0..self.su.len()).collect();
        if let Ok(su) = self.fitter.calibrate(&c.frames, &all) {
            self.su = su;
            self.calibrated = true;
        }
        self.calibration = None;
    }

    /// Full-frame detection and a search from the largest face's box.
    fn acquire(
        &self,
        gray: &GrayImage,
        pyr: &ImagePyramid,
        ms: &mut StageTimes,
    ) -> Option<(Rect, AsmFit)> {
        let t = Instant::now();
        let found = self.landmarker.chain.detect_first(&equalize_hist(gray));
        ms.detect += t.elapsed().as_secs_f64() * 1e3;
        let d = found?;
        let r = *d.faces.iter().max_by_key(|r| r.area())?;
        let t = Instant::now();
        let start = self.landmarker.model.start_from_box(rect_f64(r), d.cascade);
        let fit = self.landmarker.model.search(pyr, &start, 0);
        ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
        Some((r, fit))
    }

    /// Processes one grayscale frame taken at `timestamp` seconds.
    pub fn process(&mut self, gray: &GrayImage, frame: u64, timestamp: f64) -> TrackResult {
        let start = Instant::now();
        let mut ms = StageTimes::default();
        let state = self.state;
        let pyr = ImagePyramid::new(gray);
        let model = &self.landmarker.model;
        let mut found: Option<(Rect, AsmFit)> = None;
        match state {
            TrackState::Track => {
                let prev = self.shape.clone().expect("tracking has a shape");
                let t = Instant::now();
                let first = model
                    .stages
                    .len()
                    .saturating_sub(model.settings.track_stages);
                let fit = model.search(&pyr, &prev, first);
                ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
                let bbox = bounding_box(&fit.points);
                if fit.confidence >= self.settings.redetect_below {
                    found = Some((bbox, fit));
                } else {
                    // Re-detect around the last box and search again from there.
                    let t = Instant::now();
                    let cascade = &self.landmarker.chain.cascades[0].1;
                    let roi = detect_roi(
                        cascade,
                        &equalize_hist(gray),
                        self.face_box.unwrap_or(bbox),
                        0.4,
                        1.4,
                        &self.landmarker.chain.params,
                    );
                    ms.detect += t.elapsed().as_secs_f64() * 1e3;
                    let mut best = fit;
                    let mut best_box = bbox;
                    if let Some(r) = roi.into_iter().max_by_key(|r| r.area()) {
                        let t = Instant::now();
                        let again = model.search(&pyr, &model.start_from_box(rect_f64(r), 0), 0);
                        ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
                        if again.confidence > best.confidence {
                            best = again;
                            best_box = r;
                        }
                    }
                    found = Some((best_box, best));
                }
            }
            TrackState::Acquire => found = self.acquire(gray, &pyr, &mut ms),
            TrackState::Lost => {
                // Back-off: detect on frames 1, 2, 4, … after losing the face.
                let period = (1u32 << (self.lost_frames / 4).min(8)).min(self.settings.max_backoff);
                if self.lost_frames.is_multiple_of(period.max(1)) {
                    found = self.acquire(gray, &pyr, &mut ms);
                }
            }
        }
        let good = found
            .as_ref()
            .filter(|(_, f)| f.confidence >= self.settings.lost_below);
        let dt = self
            .last_time
            .map_or(1.0 / 30.0, |t| (timestamp - t).max(1e-3));
        self.last_time = Some(timestamp);
        let (success, confidence, points, face_box, raw) = match good {
            Some((r, fit)) => {
                let t = Instant::now();
                let warm = self.fitted.clone();
                let free: Vec<usize> = if self.calibrated {
                    Vec::new()
                } else {
                    (0..self.su.len()).collect()
                };
                let result = self.fitter.fit_units(
                    &fit.points,
                    &self.su,
                    &free,
                    warm.as_ref(),
                    self.before.as_ref(),
                );
                ms.fit += t.elapsed().as_secs_f64() * 1e3;
                match result {
                    Ok(res) => {
                        self.before = self.fitted.take();
                        self.fitted = Some(res.params.clone());
                        self.shape = Some(fit.points.clone());
                        self.face_box = Some(*r);
                        self.state = TrackState::Track;
                        self.lost_frames = 0;
                        self.held = res.params.clone();
                        self.gather_calibration(&fit.points);
                        (
                            true,
                            fit.confidence,
                            fit.points.clone(),
                            Some(*r),
                            res.params,
                        )
                    }
                    Err(_) => self.lose(found.as_ref().map_or(0.0, |f| f.1.confidence)),
                }
            }
            None => self.lose(found.as_ref().map_or(0.0, |f| f.1.confidence)),
        };
        let params = self.smooth(&raw, dt);
        ms.total = start.elapsed().as_secs_f64() * 1e3;
        TrackResult {
            frame,
            timestamp,
            success,
            confidence,
            state,
            points,
            params,
            face_box,
            ms,
        }
    }

    /// A frame without a face: hold the last pose, ease the AUs toward neutral.
    fn lose(&mut self, confidence: f64) -> (bool, f64, Vec<[f64; 2]>, Option<Rect>, Params) {
        if self.state == TrackState::Track {
            self.state = TrackState::Lost;
            self.lost_frames = 0;
        } else if self.state == TrackState::Lost {
            self.lost_frames += 1;
        }
        self.fitted = None;
        self.before = None;
        for a in self.held.au.iter_mut() {
            *a *= self.settings.lost_decay;
        }
        let points = self.shape.clone().unwrap_or_default();
        (false, confidence, points, self.face_box, self.held.clone())
    }

    fn smooth(&mut self, p: &Params, dt: f64) -> Params {
        if !self.settings.smooth {
            return p.clone();
        }
        let s = p.pose.scale.max(1.0) as f64;
        let mut x = vec![
            p.pose.rotation.x as f64,
            p.pose.rotation.y as f64,
            p.pose.rotation.z as f64,
            p.pose.scale as f64,
            p.pose.translation.x as f64,
            p.pose.translation.y as f64,
        ];
        // Speeds in natural units: radians, face scale, face widths.
        let mut scale = vec![1.0, 1.0, 1.0, s, s, s];
        x.extend(p.au.iter().map(|&a| a as f64));
        scale.extend(p.au.iter().map(|_| 1.0));
        let y = self.filter.filter(&x, dt, &scale);
        let mut out = p.clone();
        out.pose.rotation = glam::Vec3::new(y[0] as f32, y[1] as f32, y[2] as f32);
        out.pose.scale = y[3] as f32;
        out.pose.translation = glam::Vec3::new(y[4] as f32, y[5] as f32, 0.0);
        for (a, v) in out.au.iter_mut().zip(&y[6..]) {
            *a = *v as f32;
        }
        out
    }
}

/// The bounding box of a shape.
pub fn bounding_box(points: &[[f64; 2]]) -> Rect {
    let (lo, hi) = crate::asm::bounds(points);
    Rect {
        x: lo[0].round() as i32,
        y: lo[1].round() as i32,
        w: (hi[0] - lo[0]).round().max(1.0) as i32,
        h: (hi[1] - lo[1]).round().max(1.0) as i32,
    }
}
