//! Where the live window's time goes: rates, latency quantiles and drop counts over a
//! run, kept in fixed-size histograms (an hour-long run costs what a second does), and
//! their JSON for `live --stats FILE`.
//!
//! A quantile from a histogram of bins of width `w` is exact to within `w`: the
//! `q`-quantile is the upper edge of the first bin whose running count reaches `q · n`.
//!
//! ```
//! use facemirror::app::Histogram;
//! let mut h = Histogram::new(1.0, 100);
//! for v in [3.2, 7.9, 5.5, 250.0] {
//!     h.add(v);
//! }
//! assert_eq!(h.quantile(0.5), 6.0); // 5.5 lies in the bin [5, 6)
//! assert_eq!(h.max(), 250.0); // past the last bin, still counted and its maximum kept
//! ```

use std::time::{Duration, Instant};

use serde_json::{json, Value};

/// Counts of values in bins `[k·w, (k+1)·w)`, one overflow bin past the last.
#[derive(Debug, Clone)]
pub struct Histogram {
    width: f64,
    bins: Vec<u64>,
    count: u64,
    max: f64,
}

impl Histogram {
    pub fn new(width: f64, bins: usize) -> Self {
        Histogram {
            width,
            bins: vec![0; bins + 1],
            count: 0,
            max: f64::NAN,
        }
    }

    pub fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        let last = self.bins.len() - 1;
        let k = ((v.max(0.0) / self.width) as usize).min(last);
        self.bins[k] += 1;
        self.count += 1;
        self.max = if self.max.is_nan() {
            v
        } else {
            self.max.max(v)
        };
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest value added (NaN when none was).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The `q`-quantile to within one bin (NaN when empty); in the overflow bin, the max.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return f64::NAN;
        }
        let need = (q.clamp(0.0, 1.0) * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        let last = self.bins.len() - 1;
        for (k, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= need {
                return if k == last {
                    self.max
                } else {
                    (k + 1) as f64 * self.width
                };
            }
        }
        self.max
    }
}

/// One drawn tracker result's way from the camera to the screen.
#[derive(Debug, Clone, Copy)]
pub struct FrameTimes {
    pub captured: Instant,
    /// The tracker's result was ready.
    pub tracked: Instant,
    /// The frame with it was submitted to the GPU.
    pub submitted: Instant,
    /// The frame was handed to the window system.
    pub presented: Instant,
}

/// The live window's numbers over a run.
#[derive(Debug, Clone)]
pub struct LiveStats {
    started: Instant,
    /// The current second's start and the frames presented in it.
    second: (Instant, u32),
    /// Frames presented in each whole second.
    render_fps: Histogram,
    /// The tracker's own rate, as each drawn result reports it.
    track_fps: Histogram,
    latency_ms: Histogram,
    track_ms: Histogram,
    draw_ms: Histogram,
    /// The last frame's stages in ms: capture → tracked, → submitted, → presented.
    pub last: [f32; 3],
    /// Frames presented, with or without a new result.
    frames: u64,
}

impl Default for LiveStats {
    fn default() -> Self {
        Self::new()
    }
}

impl LiveStats {
    pub fn new() -> Self {
        let now = Instant::now();
        LiveStats {
            started: now,
            second: (now, 0),
            render_fps: Histogram::new(1.0, 500),
            track_fps: Histogram::new(1.0, 500),
            latency_ms: Histogram::new(1.0, 2000),
            track_ms: Histogram::new(0.5, 2000),
            draw_ms: Histogram::new(0.5, 2000),
            last: [0.0; 3],
            frames: 0,
        }
    }

    fn roll_second(&mut self, now: Instant) {
        let (since, frames) = self.second;
        if now.duration_since(since) >= Duration::from_secs(1) {
            let secs = now.duration_since(since).as_secs_f64();
            self.render_fps.add(frames as f64 / secs);
            self.second = (now, 0);
        }
    }

    /// A frame was presented; `result` when it showed a new tracker result, with the
    /// tracker's rate then.
    pub fn presented(&mut self, result: Option<(FrameTimes, f32)>) {
        let now = Instant::now();
        self.roll_second(now);
        self.second.1 += 1;
        self.frames += 1;
        if let Some((t, track_fps)) = result {
            self.track_fps.add(track_fps as f64);
            let ms = |a: Instant, b: Instant| b.saturating_duration_since(a).as_secs_f64() * 1e3;
            self.latency_ms.add(ms(t.captured, t.presented));
            self.track_ms.add(ms(t.captured, t.tracked));
            self.draw_ms.add(ms(t.tracked, t.presented));
            self.last = [
                ms(t.captured, t.tracked) as f32,
                ms(t.tracked, t.submitted) as f32,
                ms(t.submitted, t.presented) as f32,
            ];
        }
    }

    /// Latency p50 over the run so far.
    pub fn latency_p50(&self) -> f64 {
        self.latency_ms.quantile(0.5)
    }

    /// The run's JSON; `extra` (adapter, quality, drop counts) is merged in.
    pub fn to_json(&self, extra: Value) -> Value {
        let q = |h: &Histogram| json!({"p50": h.quantile(0.5), "p95": h.quantile(0.95), "max": h.max()});
        let mut v = json!({
            "seconds": self.started.elapsed().as_secs_f64(),
            "render_fps": {"median": self.render_fps.quantile(0.5), "p5": self.render_fps.quantile(0.05), "seconds": self.render_fps.count()},
            "track_fps": {"median": self.track_fps.quantile(0.5)},
            "latency_ms": q(&self.latency_ms),
            "capture_to_tracked_ms": q(&self.track_ms),
            "tracked_to_presented_ms": q(&self.draw_ms),
            "results_drawn": self.latency_ms.count(),
            "frames_presented": self.frames,
        });
        if let (Some(o), Value::Object(e)) = (v.as_object_mut(), extra) {
            o.extend(e);
        }
        v
    }
}
