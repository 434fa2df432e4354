//! The live window's drawing quality, picked for the adapter: MSAA, and how often the
//! side panel is repainted (see `panel_layer`).
//!
//! On a CPU adapter (lavapipe, llvmpipe, SwiftShader) 4× MSAA triples the head's cost
//! (`facemirror bench`: 18 ms against 5 ms at 1280×720) and egui's panel costs more
//! than the head, so `auto` starts low there: MSAA off, the panel repainted 4 times a
//! second. It raises MSAA (the medium level) when the frames leave three quarters of
//! the frame interval free, and lowers it again, for good, when they stop leaving 40 %.
//! Repainting the panel every frame (high) is never chosen on a CPU adapter. A GPU
//! draws everything every frame at 4×.
//!
//! The head's smoothing (Loop subdivision steps, `--smooth`) is 2 on a GPU. On a CPU
//! adapter `auto` starts at 1: with the tracker on the same two cores, level 2 took the
//! whole frame interval under Xvfb on lavapipe (render 27–28 fps, latency p50 50 ms,
//! 11–12 % of results dropped), level 1 kept 30 fps. Where the frames at the low level
//! take 90 % of the frame interval or more (no room left for a hiccup), `auto` smooths one
//! step less, down to none, unless `--smooth` fixed the level.

use std::time::Duration;

use crate::candide::MAX_SUBDIVISION;

/// Where `auto` starts the smoothing on a CPU adapter.
const CPU_SUBDIVISION: u32 = 1;

/// What the user asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Quality {
    /// Low on a CPU adapter, raised while the frame budget allows; high on a GPU.
    #[default]
    Auto,
    /// MSAA off, the panel repainted 4×/s.
    Low,
    /// 4× MSAA, the panel repainted every frame.
    High,
}

impl Quality {
    pub fn name(self) -> &'static str {
        match self {
            Quality::Auto => "auto",
            Quality::Low => "low",
            Quality::High => "high",
        }
    }
}

/// The levels the window draws at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// MSAA off, the panel repainted 4×/s.
    Low,
    /// 4× MSAA, the panel repainted 10×/s.
    Medium,
    /// 4× MSAA, the panel repainted every frame.
    High,
}

impl Level {
    pub fn msaa(self) -> u32 {
        match self {
            Level::Low => 1,
            Level::Medium | Level::High => 4,
        }
    }

    pub fn panel_interval(self) -> Duration {
        match self {
            // On lavapipe a repaint costs about a frame; 4 a second instead of 10 took the
            // window's latency p50 from 49–53 to 41–45 ms and its drops from 11 to 5 %.
            Level::Low => Duration::from_millis(250),
            Level::Medium => Duration::from_millis(100),
            Level::High => Duration::ZERO,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Level::Low => "low",
            Level::Medium => "medium",
            Level::High => "high",
        }
    }
}

/// Whether the adapter draws on the CPU.
pub fn is_cpu(adapter: &wgpu::AdapterInfo) -> bool {
    adapter.device_type == wgpu::DeviceType::Cpu
}

/// Frames a level is judged on before `auto` moves.
const WINDOW: usize = 60;

/// The level the window draws at, and why.
#[derive(Debug, Clone)]
pub struct QualityChoice {
    pub quality: Quality,
    pub level: Level,
    /// Loop subdivision steps of the head.
    pub subdivision: u32,
    pub reason: String,
    /// `auto` on a CPU adapter: the level follows the frame times.
    adaptive: bool,
    /// `auto` on a CPU adapter may still try the medium level.
    probing: bool,
    /// The user fixed the smoothing (`--smooth`).
    subdivision_fixed: bool,
    /// Recent draw times (ms) at the current level; a fixed ring.
    draws: [f32; WINDOW],
    filled: usize,
}

impl QualityChoice {
    /// The choice for `adapter`; `subdivision` is the user's `--smooth`, if given.
    pub fn new(quality: Quality, adapter: &wgpu::AdapterInfo, subdivision: Option<u32>) -> Self {
        Self::for_adapter(quality, is_cpu(adapter), &adapter.name, subdivision)
    }

    /// The choice for an adapter named `name` that draws on the CPU or not.
    pub fn for_adapter(quality: Quality, cpu: bool, name: &str, subdivision: Option<u32>) -> Self {
        let (level, reason, probing) = match (quality, cpu) {
            (Quality::Low, _) => (Level::Low, "set to low".to_string(), false),
            (Quality::High, _) => (Level::High, "set to high".to_string(), false),
            (Quality::Auto, true) => (
                Level::Low,
                format!(
                    "CPU adapter ({name}): MSAA off, panel 4×/s while the frames leave no room"
                ),
                true,
            ),
            (Quality::Auto, false) => (Level::High, format!("GPU adapter ({name})"), false),
        };
        QualityChoice {
            quality,
            level,
            subdivision: subdivision.unwrap_or(if probing {
                CPU_SUBDIVISION
            } else {
                MAX_SUBDIVISION
            }),
            reason,
            adaptive: probing,
            probing,
            subdivision_fixed: subdivision.is_some(),
            draws: [0.0; WINDOW],
            filled: 0,
        }
    }

    /// The level and smoothing in words, for the panel and the log.
    pub fn describe(&self) -> String {
        format!(
            "{}, smooth {}: {}",
            self.level.name(),
            self.subdivision,
            self.reason
        )
    }

    /// Takes one drawn frame's time from the tracker's result to the screen, against the
    /// source's frame interval; true when `auto` moved the level or the smoothing.
    pub fn observe(&mut self, draw_ms: f32, frame_interval_ms: f32) -> bool {
        if !self.adaptive
            || !draw_ms.is_finite()
            || frame_interval_ms.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
        {
            return false;
        }
        self.draws[self.filled % WINDOW] = draw_ms;
        self.filled += 1;
        if self.filled < WINDOW {
            return false;
        }
        let mut sorted = self.draws;
        sorted.sort_by(f32::total_cmp);
        let median = sorted[WINDOW / 2];
        self.filled = 0;
        let took = format!("frames took {median:.0} ms of {frame_interval_ms:.0}");
        let over = median > frame_interval_ms * 0.6;
        let full = median >= frame_interval_ms * 0.9;
        match self.level {
            // Room for MSAA: a quarter of the interval is used.
            Level::Low if self.probing && median < frame_interval_ms / 4.0 => {
                self.level = Level::Medium;
                self.reason = format!("raised: {took}");
                true
            }
            Level::Medium if over => {
                self.level = Level::Low;
                self.probing = false;
                self.reason = format!("lowered for good: {took}");
                true
            }
            Level::Low if full && !self.subdivision_fixed && self.subdivision > 0 => {
                self.subdivision -= 1;
                self.probing = false;
                self.reason = format!("smoothed one step less: {took}");
                true
            }
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn choice(quality: Quality, cpu: bool) -> QualityChoice {
        QualityChoice::for_adapter(quality, cpu, "test", None)
    }

    #[test]
    fn auto_starts_low_on_a_cpu_and_high_on_a_gpu() {
        assert_eq!(choice(Quality::Auto, true).level, Level::Low);
        assert_eq!(choice(Quality::Auto, false).level, Level::High);
        assert_eq!(choice(Quality::High, true).level, Level::High);
        assert_eq!(choice(Quality::Low, false).level, Level::Low);
        assert_eq!(choice(Quality::Auto, true).subdivision, CPU_SUBDIVISION);
        assert_eq!(choice(Quality::Auto, false).subdivision, MAX_SUBDIVISION);
        // Only auto on a CPU adapter moves.
        let mut gpu = choice(Quality::Auto, false);
        assert!((0..3 * WINDOW).all(|_| !gpu.observe(30.0, 33.3)));
        assert_eq!(gpu.subdivision, MAX_SUBDIVISION);
    }

    #[test]
    fn auto_rises_with_room_and_falls_back_for_good_without() {
        let mut q = choice(Quality::Auto, true);
        // Frames taking 12 of 33 ms: not enough room, stays low.
        assert!((0..3 * WINDOW).all(|_| !q.observe(12.0, 33.3)));
        // 5 ms: room; raised once a window is seen, to MSAA with the panel still cached.
        let moves = (0..WINDOW).filter(|_| q.observe(5.0, 33.3)).count();
        assert_eq!((moves, q.level), (1, Level::Medium));
        // The medium level takes 25 ms: back to low, and no more tries.
        let moves = (0..WINDOW).filter(|_| q.observe(25.0, 33.3)).count();
        assert_eq!((moves, q.level), (1, Level::Low));
        assert!((0..3 * WINDOW).all(|_| !q.observe(1.0, 33.3)));
        assert_eq!(
            q.subdivision, CPU_SUBDIVISION,
            "the smoothing was never too much"
        );
    }

    #[test]
    fn auto_smooths_less_while_the_low_level_is_too_slow() {
        let mut q = QualityChoice::for_adapter(Quality::Auto, true, "test", None);
        q.subdivision = 2;
        // 31 of 33 ms at the low level: one step less per window, down to none.
        let mut seen = Vec::new();
        for _ in 0..4 * WINDOW {
            if q.observe(31.0, 33.3) {
                seen.push(q.subdivision);
            }
        }
        assert_eq!(seen, vec![1, 0]);
        assert_eq!(q.level, Level::Low);
        // Fixed by the user, or on a GPU, the smoothing stays.
        for mut fixed in [
            QualityChoice::for_adapter(Quality::Auto, true, "test", Some(2)),
            choice(Quality::Auto, false),
        ] {
            (0..4 * WINDOW).for_each(|_| {
                fixed.observe(31.0, 33.3);
            });
            assert_eq!(fixed.subdivision, 2);
        }
        // A frame budget that fits keeps it too.
        let mut fits = choice(Quality::Auto, true);
        (0..4 * WINDOW).for_each(|_| {
            fits.observe(25.0, 33.3);
        });
        assert_eq!(fits.subdivision, CPU_SUBDIVISION);
    }
}
