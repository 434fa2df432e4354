//! The per-frame tracker: acquire (whole-frame scans, upright and turned for rolled
//! faces), track (a fresh landmark search every frame from the last face's position,
//! size and roll; an upright re-detection around it when confidence falls and every
//! few frames as a check, which a box on the tracked face passes without searching
//! again), lost (hold the last good pose, ease toward neutral, scan
//! again with back-off).
//!
//! **No drift by construction**: a tracked frame's search starts from the mean shape
//! placed by the previous shape's similarity (position, scale, roll), never from the
//! previous shape itself, so no frame inherits the last one's shape error; the start is
//! a better box than a detector's and the search runs its full cascade of stages.
//!
//! **Smoothing** is one explicit step: a One-Euro filter on the landmarks (cutoff rising
//! with their speed: a still face is held, a moving one followed), the fit then runs on
//! the smoothed points with no pull toward the previous frame, so the parameters are
//! exactly a fresh fit of the points the tracker reports.

use std::time::Instant;

use image::GrayImage;

use super::eye_closure::EyeClosure;
use super::gaze::{
    measure_gaze, raw_turn, set_gaze_units, Gaze, GazeRest, GazeSmoother, TRUSTED_IRIS,
};
use super::landmarker::FaceLandmarker;
use super::one_euro::{OneEuroFilter, OneEuroSettings};
use crate::asm::{align, bounding_box, shape_roll, AsmFit, ImagePyramid, Similarity};
use crate::candide::Params;
use crate::detect::{detect, equalize_hist, DetectParams, Rect, UprightView};
use crate::fit::{CandideFitter, History};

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
    /// Full-frame scans while lost run every frame for the first `scan_every_frame`
    /// lost frames, then every 2, 4 … frames, at most `max_backoff`.
    pub max_backoff: u32,
    pub scan_every_frame: u32,
    /// Rolls (radians) of the turned whole-frame scans, which alternate with upright ones.
    pub scan_rolls: Vec<f64>,
    /// Every this many tracked frames the face is re-detected around its shape as a
    /// check that the shape is still on a face.
    pub verify_every: u32,
    /// The first stage of a tracked frame's search (0: the whole cascade).
    pub track_first_stage: usize,
    /// Smoothing of the landmarks (speeds in eye-corner distances per second).
    pub smoothing: OneEuroSettings,
    pub smooth: bool,
    /// Calibrate the SUs on this many first tracked frames (0: no automatic calibration).
    /// Until calibrated, every frame fits its own SUs.
    pub calibrate_frames: usize,
    /// Search every other tracked frame on the frame's mirror image and mix each frame's
    /// search with the last two (`Tracker::with_other_side`): neither landmark model is
    /// exactly mirror-symmetric, and so the two sides of a face are read alike at one
    /// search a frame (a mirrored video gives the mirrored units).
    pub alternate_mirror: bool,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        TrackerSettings {
            redetect_below: 0.55,
            lost_below: 0.35,
            lost_decay: 0.85,
            max_backoff: 8,
            scan_every_frame: 30,
            scan_rolls: [18.0f64, -18.0, 34.0, -34.0]
                .iter()
                .map(|d| d.to_radians())
                .collect(),
            verify_every: 10,
            track_first_stage: 0,
            smoothing: OneEuroSettings::landmarks(),
            smooth: true,
            calibrate_frames: 0,
            alternate_mirror: true,
        }
    }
}

impl TrackerSettings {
    /// The settings every run uses (the window, `track`, `eval-track`): the defaults with
    /// the run's two choices, smoothing the points and the frames that calibrate the SUs.
    pub fn new(smooth: bool, calibrate_frames: usize) -> Self {
        TrackerSettings {
            smooth,
            calibrate_frames,
            ..TrackerSettings::default()
        }
    }
}

/// Whether two frames' points are too far apart to be one face moving: on average a third
/// of the eye-corner distance or more.
fn is_cut(points: &[[f64; 2]], last: &[[f64; 2]]) -> bool {
    let moved = (points.iter().zip(last))
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / points.len().max(1) as f64;
    moved > crate::asm::eye_corner_distance(points) / 3.0
}

/// A face a search found: the box it was found in (image pixels) and the points.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundFace {
    pub face_box: Rect,
    pub fit: AsmFit,
}

/// What a frame reports, found or held.
struct Reported {
    success: bool,
    confidence: f64,
    points: Vec<[f64; 2]>,
    face_box: Option<Rect>,
    params: Params,
}

/// Milliseconds spent per stage on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub detect: f64,
    pub landmarks: f64,
    pub fit: f64,
    pub gaze: f64,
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
    /// Where the eyes look (`None` without a face, or from [`Tracker::process_landmarks`],
    /// which has no image).
    pub gaze: Option<Gaze>,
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
    /// The person's straight-ahead gaze (from calibration; a typical one until then).
    pub gaze_rest: GazeRest,
    /// Each eye's resting and shut closure (from calibration): the reported closure is
    /// measured from one to the other.
    pub eye_closure: EyeClosure,
    calibration: Option<Calibration>,
    state: TrackState,
    /// The last search's points (unsmoothed): where the next search starts from.
    shape: Option<Vec<[f64; 2]>>,
    /// The last reported (smoothed) points.
    reported: Option<Vec<[f64; 2]>>,
    face_box: Option<Rect>,
    fitted: Option<Params>,
    held: Params,
    filter: OneEuroFilter,
    gaze_smoother: GazeSmoother,
    lost_frames: u32,
    last_time: Option<f64>,
    /// Which whole-frame scan runs next.
    scan_slot: usize,
    since_verify: u32,
    /// Whether the next tracked search runs on the mirrored frame.
    mirror_next: bool,
    /// The last two tracked frames' own searches (the last first), made on alternate sides
    /// of the mirror.
    recent: [Option<AsmFit>; 2],
}

/// Searches from the found shape's similarity after an acquisition: the fixed point a
/// still face settles on within a few frames, reached on its first.
const ACQUIRE_REFINEMENTS: usize = 1;
/// A due check's detector box confirms the tracked face when the model it starts lies
/// within this many face widths of the tracked shape…
const CONFIRM_SHIFT: f64 = 0.2;
/// …and its size within this factor.
const CONFIRM_SCALE: f64 = 1.3;

/// Whether the model placed by `a` lies where `b` places it: centres within
/// [`CONFIRM_SHIFT`] of `b`'s face width (`face_width` model units), sizes within
/// [`CONFIRM_SCALE`] of each other. A detector box's start errs by about a tenth of the
/// face in both; a shape that has slid off its face is further out.
fn same_place(a: &Similarity, b: &Similarity, face_width: f64) -> bool {
    let width = b.scale() * face_width;
    let ratio = a.scale() / b.scale();
    (a.t[0] - b.t[0]).hypot(a.t[1] - b.t[1]) < CONFIRM_SHIFT * width
        && (1.0 / CONFIRM_SCALE..CONFIRM_SCALE).contains(&ratio)
}

/// Frames gathered for an SU calibration.
struct Calibration {
    wanted: usize,
    frames: Vec<Vec<[f64; 2]>>,
    /// Each gathered frame's raw eye turns (yaw, pitch) per eye, where its iris was seen.
    turns: [Vec<(f64, f64)>; 2],
}

/// A frame being processed: its pyramid, and its equalised copy once a detector needs it.
struct FrameImages<'g> {
    gray: &'g GrayImage,
    pyr: ImagePyramid,
    equalised: Option<GrayImage>,
}

impl FrameImages<'_> {
    fn equalised(&mut self) -> &GrayImage {
        self.equalised
            .get_or_insert_with(|| equalize_hist(self.gray))
    }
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
            gaze_rest: GazeRest::default(),
            eye_closure: EyeClosure::default(),
            calibration: (settings.calibrate_frames > 0).then(|| Calibration {
                wanted: settings.calibrate_frames,
                frames: Vec::new(),
                turns: [Vec::new(), Vec::new()],
            }),
            filter: OneEuroFilter::new(settings.smoothing),
            gaze_smoother: GazeSmoother::default(),
            settings,
            state: TrackState::Acquire,
            shape: None,
            reported: None,
            face_box: None,
            fitted: None,
            held: neutral,
            lost_frames: 0,
            last_time: None,
            scan_slot: 0,
            since_verify: 0,
            mirror_next: false,
            recent: [None, None],
        }
    }

    pub fn state(&self) -> TrackState {
        self.state
    }

    /// Changes the landmark smoothing (restarting the filter when the settings differ).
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
            turns: [Vec::new(), Vec::new()],
        });
    }

    /// `(gathered, wanted)` frames while a calibration is under way.
    pub fn calibration_progress(&self) -> Option<(usize, usize)> {
        self.calibration
            .as_ref()
            .map(|c| (c.frames.len(), c.wanted))
    }

    /// Seconds since the last frame (a 30 fps frame's before the first).
    fn since_last(&self, timestamp: f64) -> f64 {
        self.last_time
            .map_or(1.0 / 30.0, |t| (timestamp - t).max(1e-3))
    }

    /// Adds a tracked frame (its reported points and gaze) to the calibration under
    /// way, solving it when complete: the SUs from the points, and the resting gaze — the
    /// median turn of each eye over the frames that saw its iris, taken as straight
    /// ahead (the person looks at the screen while calibrating).
    fn gather_calibration(&mut self, points: &[[f64; 2]], gaze: Option<&Gaze>) {
        let Some(c) = &mut self.calibration else {
            return;
        };
        // A shape is learnt from a neutral face: an open mouth or a blink would be taken
        // for the person's shape and held.
        if !crate::asm::looks_neutral(points) {
            return;
        }
        c.frames.push(points.to_vec());
        for (e, eye) in gaze.map_or([None, None], |g| g.eyes).iter().enumerate() {
            if let Some(g) = eye.filter(|g| g.iris.confidence >= TRUSTED_IRIS) {
                c.turns[e].push(raw_turn(&g, &self.gaze_rest, e));
            }
        }
        if c.frames.len() < c.wanted {
            return;
        }
        let all: Vec<usize> = (0..self.su.len()).collect();
        if let Ok(su) = self.fitter.calibrate(&c.frames, &all) {
            if let Some(e) = EyeClosure::learn(self.fitter, &c.frames, &su) {
                self.eye_closure = e;
            }
            self.su = su;
            self.calibrated = true;
        }
        for (e, turns) in c.turns.iter().enumerate() {
            if turns.len() * 2 >= c.wanted {
                let median = |mut v: Vec<f64>| {
                    v.sort_by(f64::total_cmp);
                    v[v.len() / 2]
                };
                self.gaze_rest.yaw[e] = median(turns.iter().map(|t| t.0).collect());
                self.gaze_rest.pitch[e] = median(turns.iter().map(|t| t.1).collect());
                // Its past turns were measured from the old rest.
                self.gaze_smoother.reset();
            }
        }
        self.calibration = None;
    }

    /// Searches from every box `detect` finds in `view` (boxes in the view's pixels, by
    /// cascade `cascade`), keeping the most confident fit, in image pixels.
    fn search_boxes(
        &self,
        frame: &FrameImages,
        view: Option<&UprightView>,
        boxes: &[Rect],
        cascade: usize,
        ms: &mut StageTimes,
    ) -> Option<FoundFace> {
        let model = &self.landmarker.model;
        let t = Instant::now();
        let mut best: Option<FoundFace> = None;
        // The largest boxes first; at most two are searched.
        let mut boxes = boxes.to_vec();
        boxes.sort_by_key(|r| -r.area());
        for r in boxes.into_iter().take(2) {
            let (start, image_box) = self.landmarker.start_from_box(view, r, cascade);
            let fit = model.search(&frame.pyr, &start, 0);
            if best
                .as_ref()
                .is_none_or(|b| fit.confidence > b.fit.confidence)
            {
                best = Some(FoundFace {
                    face_box: image_box,
                    fit,
                });
            }
        }
        // Once more from the found shape's similarity, as the next frame will search:
        // a detector's box is a rougher start, and a still face should not move
        // between its first frame and its second.
        if let Some(FoundFace {
            face_box: r,
            mut fit,
        }) = best.take()
        {
            for _ in 0..ACQUIRE_REFINEMENTS {
                let again = model.search(&frame.pyr, &model.start_from_shape(&fit.points), 0);
                if again.confidence < 0.9 * fit.confidence {
                    break;
                }
                fit = again;
            }
            best = Some(FoundFace { face_box: r, fit });
        }
        ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
        best
    }

    /// One whole-frame scan, in turn: upright (going through the chain's cascades in
    /// turn; the tracker's first frame runs the chain until a cascade finds a face), then
    /// turned by two rolls of [`TrackerSettings::scan_rolls`] (the pairs in turn) on a
    /// copy reduced to at most 320 pixels across. With the default rolls (±18°, ±34°) a
    /// face rolled up to about ±40° is found within four frames, and no frame pays for
    /// more than about one upright scan.
    fn scan(&mut self, frame: &mut FrameImages, ms: &mut StageTimes) -> Option<FoundFace> {
        let k = self.scan_slot;
        self.scan_slot = self.scan_slot.wrapping_add(1);
        let turned = k % 2 == 1 && !self.settings.scan_rolls.is_empty();
        let chain = &self.landmarker.chain;
        let t = Instant::now();
        let eq = frame.equalised();
        if !turned {
            if k == 0 {
                let found = chain.detect_first(eq);
                ms.detect += t.elapsed().as_secs_f64() * 1e3;
                let d = found?;
                return self.search_boxes(frame, None, &d.faces, d.cascade, ms);
            }
            let cascade = (k / 2) % chain.cascades.len().max(1);
            let faces = detect(&chain.cascades[cascade].1, eq, &chain.params);
            ms.detect += t.elapsed().as_secs_f64() * 1e3;
            return self.search_boxes(frame, None, &faces, cascade, ms);
        }
        let reduction = (eq.width().max(eq.height()) / 320).clamp(1, 4);
        // Two rolls a turned frame, the pairs in turn.
        let rolls = &self.settings.scan_rolls;
        let pairs = rolls.len().div_ceil(2);
        let pair = (k / 2) % pairs.max(1);
        let mut found: Vec<(UprightView, Rect)> = Vec::new();
        for &roll in rolls.iter().skip(2 * pair).take(2) {
            let t = Instant::now();
            let view = UprightView::whole_reduced(frame.equalised(), roll, reduction);
            let params = DetectParams {
                min_size: (chain.params.min_size / reduction).max(20),
                ..chain.params
            };
            let faces = detect(&chain.cascades[0].1, &view.image, &params);
            ms.detect += t.elapsed().as_secs_f64() * 1e3;
            // The largest face of each view is the candidate it offers.
            if let Some(r) = faces.into_iter().max_by_key(|r| r.area()) {
                found.push((view, r));
            }
        }
        let mut best: Option<FoundFace> = None;
        for (view, r) in &found {
            if let Some(f) = self.search_boxes(frame, Some(view), &[*r], 0, ms) {
                if best
                    .as_ref()
                    .is_none_or(|b| f.fit.confidence > b.fit.confidence)
                {
                    best = Some(f);
                }
            }
        }
        best
    }

    /// The upright detector's boxes (view coordinates) around `shape`, in a region
    /// turned upright by its roll.
    fn boxes_near(
        &self,
        frame: &mut FrameImages,
        shape: &[[f64; 2]],
        ms: &mut StageTimes,
    ) -> (UprightView, Vec<Rect>) {
        let model = &self.landmarker.model;
        let t = Instant::now();
        let sim = align(&model.reference, shape);
        let width = sim.scale() * model.settings.face_width;
        let side = (width * 2.2).round().clamp(24.0, 4096.0) as u32;
        let centre = sim.t;
        let roll = shape_roll(shape);
        let view = UprightView::new(frame.equalised(), centre, roll, side, side);
        let chain = &self.landmarker.chain;
        let params = DetectParams {
            min_size: ((width * 0.6) as u32).max(chain.params.min_size.min(width as u32)),
            max_size: Some((width * 1.8).ceil() as u32),
            ..chain.params
        };
        let faces = detect(&chain.cascades[0].1, &view.image, &params);
        ms.detect += t.elapsed().as_secs_f64() * 1e3;
        (view, faces)
    }

    /// Whether the detector's box `r` (in `view`) starts the model where `tracked` (the
    /// tracked shape's similarity) places it.
    fn box_confirms(&self, view: &UprightView, r: Rect, tracked: &Similarity) -> bool {
        let model = &self.landmarker.model;
        let (start, _) = self.landmarker.start_from_box(Some(view), r, 0);
        same_place(
            &align(&model.reference, &start),
            tracked,
            model.settings.face_width,
        )
    }

    /// Processes one grayscale frame taken at `timestamp` seconds.
    pub fn process(&mut self, gray: &GrayImage, frame: u64, timestamp: f64) -> TrackResult {
        let start = Instant::now();
        let mut ms = StageTimes::default();
        let state = self.state;
        let mut images = FrameImages {
            gray,
            pyr: ImagePyramid::new(gray),
            equalised: None,
        };
        let found = match (state, self.shape.clone()) {
            (TrackState::Track, Some(prev)) => self.track(&mut images, &prev, &mut ms),
            (TrackState::Lost, _) => {
                // Back-off: every frame at first, then every 2, 4, … frames.
                let over = self
                    .lost_frames
                    .saturating_sub(self.settings.scan_every_frame);
                let period = (1u32 << (over / 8).min(8)).clamp(1, self.settings.max_backoff.max(1));
                if self.lost_frames < self.settings.scan_every_frame
                    || self.lost_frames.is_multiple_of(period)
                {
                    self.scan(&mut images, &mut ms)
                } else {
                    None
                }
            }
            _ => self.scan(&mut images, &mut ms),
        };
        if let (false, Some(f)) = (state == TrackState::Track, &found) {
            self.restart_sides(&f.fit);
        }
        // Each eye's lids as its own patch reads them (after the mix of searches, which
        // holds the searches' own points).
        let found = found.map(|mut f| {
            let t = Instant::now();
            f.fit.points = self.landmarker.place_lids(gray, &f.fit.points);
            ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
            f
        });
        let dt = self.since_last(timestamp);
        let mut result = self.follow(found, state, frame, timestamp, start, ms);
        if result.success {
            let t = Instant::now();
            // The iris is sought between this frame's own points, not the smoothed ones,
            // which trail a moving eye.
            let points = self.shape.as_deref().unwrap_or(&result.points);
            let mut gaze = measure_gaze(gray, points, &result.params.pose, &self.gaze_rest);
            self.gaze_smoother
                .apply(&mut gaze, &result.params.pose, dt, self.settings.smooth);
            set_gaze_units(&mut result.params.au, &self.fitter.gaze_units, &gaze);
            set_gaze_units(&mut self.held.au, &self.fitter.gaze_units, &gaze);
            self.gather_calibration(&result.points, Some(&gaze));
            result.gaze = Some(gaze);
            result.ms.gaze = t.elapsed().as_secs_f64() * 1e3;
            result.ms.total = start.elapsed().as_secs_f64() * 1e3;
        }
        result
    }

    /// A frame's landmarks from another source (`None`: no face), taken as a search's
    /// result: smoothing, the fit and the state follow as in [`Self::process`].
    pub fn process_landmarks(
        &mut self,
        found: Option<FoundFace>,
        frame: u64,
        timestamp: f64,
    ) -> TrackResult {
        let state = self.state;
        let result = self.follow(
            found,
            state,
            frame,
            timestamp,
            Instant::now(),
            StageTimes::default(),
        );
        if result.success {
            self.gather_calibration(&result.points, None);
        }
        result
    }

    /// The second half of a frame: the landmarks smoothed, the fit, the state.
    fn follow(
        &mut self,
        found: Option<FoundFace>,
        state: TrackState,
        frame: u64,
        timestamp: f64,
        start: Instant,
        mut ms: StageTimes,
    ) -> TrackResult {
        let good = found
            .as_ref()
            .filter(|f| f.fit.confidence >= self.settings.lost_below);
        let dt = self.since_last(timestamp);
        self.last_time = Some(timestamp);
        let reported = match good {
            Some(FoundFace { face_box: r, fit }) => {
                let points = self.smooth(&fit.points, dt);
                let t = Instant::now();
                let free: Vec<usize> = if self.calibrated {
                    Vec::new()
                } else {
                    (0..self.su.len()).collect()
                };
                let result = self.fitter.fit_units(
                    &points,
                    &self.su,
                    &free,
                    History {
                        previous: self.fitted.as_ref(),
                    },
                );
                ms.fit += t.elapsed().as_secs_f64() * 1e3;
                match result {
                    Ok(res) => {
                        self.fitted = Some(res.params.clone());
                        self.shape = Some(fit.points.clone());
                        self.reported = Some(points.clone());
                        self.face_box = Some(*r);
                        self.state = TrackState::Track;
                        self.lost_frames = 0;
                        let mut params = res.params;
                        self.eye_closure.apply(self.fitter, &mut params.au);
                        self.held = params.clone();
                        Reported {
                            success: true,
                            confidence: fit.confidence,
                            points,
                            face_box: Some(*r),
                            params,
                        }
                    }
                    Err(_) => self.lose(fit.confidence),
                }
            }
            None => self.lose(found.as_ref().map_or(0.0, |f| f.fit.confidence)),
        };
        ms.total = start.elapsed().as_secs_f64() * 1e3;
        TrackResult {
            frame,
            timestamp,
            success: reported.success,
            confidence: reported.confidence,
            state,
            points: reported.points,
            params: reported.params,
            face_box: reported.face_box,
            gaze: None,
            ms,
        }
    }

    /// A tracked frame: a fresh search from the previous shape's similarity; when its
    /// confidence falls (or a check is due) an upright re-detection around the face;
    /// when the face is gone, a whole-frame scan at once.
    fn track(
        &mut self,
        frame: &mut FrameImages,
        prev: &[[f64; 2]],
        ms: &mut StageTimes,
    ) -> Option<FoundFace> {
        let model = &self.landmarker.model;
        let t = Instant::now();
        let start = model.start_from_shape(prev);
        let first = self.settings.track_first_stage.min(model.stages.len());
        let fit = if self.settings.alternate_mirror && self.mirror_next {
            model.track_search_mirrored(&frame.pyr, &start, first)
        } else {
            model.track_search(&frame.pyr, &start, first)
        };
        self.mirror_next = !self.mirror_next;
        let fit = self.with_other_side(fit);
        ms.landmarks += t.elapsed().as_secs_f64() * 1e3;
        let mut best = FoundFace {
            face_box: bounding_box(&fit.points),
            fit,
        };
        self.since_verify += 1;
        if best.fit.confidence < self.settings.redetect_below
            || self.since_verify >= self.settings.verify_every.max(1)
        {
            self.since_verify = 0;
            let (view, boxes) = self.boxes_near(frame, prev, ms);
            // A check that finds the confident tracked face where the search put it
            // passes as it is: a search from the box would find that same face, at the
            // cost of a tracked frame's searches three times over.
            let tracked = align(&self.landmarker.model.reference, &best.fit.points);
            let confirmed = best.fit.confidence >= self.settings.redetect_below
                && boxes.iter().any(|&r| self.box_confirms(&view, r, &tracked));
            if !confirmed {
                if let Some(again) = self.search_boxes(frame, Some(&view), &boxes, 0, ms) {
                    if again.fit.confidence > best.fit.confidence {
                        best = again;
                        self.restart_sides(&best.fit);
                    }
                }
            }
        }
        if best.fit.confidence < self.settings.lost_below {
            if let Some(again) = self.scan(frame, ms) {
                if again.fit.confidence > best.fit.confidence {
                    best = again;
                    self.restart_sides(&best.fit);
                    // A new face: its smoothing starts afresh.
                    self.filter.reset();
                    self.gaze_smoother.reset();
                }
            }
        }
        Some(best)
    }

    /// This frame's search `r₀` with the last two, `r₁` and `r₂` (where alternating):
    /// `¾ r₀ + ½ r₁ − ¼ r₂`. The two sides of the mirror weigh ½ each, so neither's own
    /// asymmetry is left, and a face moving at a steady speed is where `r₀` puts it: a
    /// plain mean of the last two lags half a frame behind a moving face. This frame's
    /// own confidence, so that a face gone is seen at once. `r₀` alone after a cut, a new
    /// face or a lost one.
    fn with_other_side(&mut self, fit: AsmFit) -> AsmFit {
        if !self.settings.alternate_mirror || self.landmarker.model.symmetric {
            return fit;
        }
        let [r1, r2] = std::mem::take(&mut self.recent);
        let r1 = r1.filter(|r1| !is_cut(&fit.points, &r1.points));
        let r2 = r2.filter(|r2| {
            r1.as_ref()
                .is_some_and(|r1| !is_cut(&r1.points, &r2.points))
        });
        let paired = match (&r1, &r2) {
            (Some(r1), Some(r2)) => {
                let mix = |a: f64, b: f64, c: f64| 0.75 * a + 0.5 * b - 0.25 * c;
                AsmFit {
                    points: (fit.points.iter().zip(&r1.points).zip(&r2.points))
                        .map(|((p, q), r)| [mix(p[0], q[0], r[0]), mix(p[1], q[1], r[1])])
                        .collect(),
                    quality: fit.mean_with(r1).quality,
                    ..fit.clone()
                }
            }
            // Just after a face is found: no speed known yet.
            (Some(r1), None) => AsmFit {
                confidence: fit.confidence,
                ..fit.mean_with(r1)
            },
            _ => fit.clone(),
        };
        self.recent = [Some(fit), r1];
        paired
    }

    /// A face found afresh by a search from a detector's box (on the frame itself): the
    /// next tracked search runs on the mirror image, to be paired with it.
    fn restart_sides(&mut self, fit: &AsmFit) {
        self.recent = [Some(fit.clone()), None];
        self.mirror_next = true;
    }

    /// A frame without a face: hold the last pose, ease the AUs toward neutral.
    fn lose(&mut self, confidence: f64) -> Reported {
        if self.state == TrackState::Track {
            self.state = TrackState::Lost;
            self.lost_frames = 0;
        } else if self.state == TrackState::Lost {
            self.lost_frames += 1;
        }
        self.fitted = None;
        self.recent = [None, None];
        self.filter.reset();
        self.gaze_smoother.reset();
        for a in self.held.au.iter_mut() {
            *a *= self.settings.lost_decay;
        }
        Reported {
            success: false,
            confidence,
            points: self.reported.clone().unwrap_or_default(),
            face_box: self.face_box,
            params: self.held.clone(),
        }
    }

    /// The One-Euro filter over the points, speeds in eye-corner distances per second.
    fn smooth(&mut self, points: &[[f64; 2]], dt: f64) -> Vec<[f64; 2]> {
        if !self.settings.smooth {
            return points.to_vec();
        }
        let d = crate::asm::eye_corner_distance(points);
        // At a cut (or a new face) the output jumps rather than smearing across.
        if self
            .reported
            .as_ref()
            .is_some_and(|last| is_cut(points, last))
        {
            self.filter.reset();
        }
        let x: Vec<f64> = points.iter().flat_map(|p| [p[0], p[1]]).collect();
        let scale = vec![d; x.len()];
        let y = self.filter.filter(&x, dt, &scale);
        y.chunks_exact(2).map(|c| [c[0], c[1]]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_start_near_the_tracked_face_confirms_it_and_one_off_it_does_not() {
        // Tracked: scale 2, no roll, at (100, 80); a 50-unit face is 100 pixels wide.
        let at = |scale: f64, t: [f64; 2]| Similarity {
            a: scale,
            b: 0.0,
            t,
        };
        let tracked = at(2.0, [100.0, 80.0]);
        for (scale, t, same, what) in [
            (2.0, [100.0, 80.0], true, "the same place"),
            (
                2.2,
                [112.0, 86.0],
                true,
                "a detector's error aside, down and larger",
            ),
            (2.0, [125.0, 80.0], false, "a quarter face aside"),
            (2.0, [100.0, 55.0], false, "a quarter face up"),
            (2.8, [100.0, 80.0], false, "1.4 times the size"),
            (1.4, [100.0, 80.0], false, "0.7 times the size"),
        ] {
            assert_eq!(same_place(&at(scale, t), &tracked, 50.0), same, "{what}");
        }
        // Roll alone does not matter: the same scale turned.
        let turned = Similarity {
            a: 2.0 * 0.3f64.cos(),
            b: 2.0 * 0.3f64.sin(),
            t: [100.0, 80.0],
        };
        assert!(same_place(&turned, &tracked, 50.0));
    }
}
