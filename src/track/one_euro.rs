//! The One-Euro filter (Casiez, Roussel, Vogel 2012): a low-pass filter whose cutoff rises
//! with speed, so a still signal is smoothed hard and a moving one follows without lag.
//!
//! For a sample `x` after `dt` seconds: the derivative `ẋ` is low-passed at `d_cutoff`;
//! the cutoff is `f = min_cutoff + beta·|ẋ|`; then `x̂ ← x̂ + α(x − x̂)` with
//! `α = 1 / (1 + 1/(2π f dt))`.

/// Filter settings (Hz, and Hz per unit of speed for `beta`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OneEuroSettings {
    pub min_cutoff: f64,
    pub beta: f64,
    pub d_cutoff: f64,
}

impl Default for OneEuroSettings {
    fn default() -> Self {
        OneEuroSettings {
            min_cutoff: 1.0,
            beta: 12.0,
            d_cutoff: 1.0,
        }
    }
}

impl OneEuroSettings {
    /// The tracker's landmark smoothing, speeds in eye-corner distances per second:
    /// a still face's points are held (1 Hz), a face moving 2 px a frame is followed
    /// within about a pixel.
    pub fn landmarks() -> Self {
        OneEuroSettings {
            min_cutoff: 1.0,
            beta: 20.0,
            d_cutoff: 1.0,
        }
    }
}

/// One filter per component of a vector signal.
#[derive(Debug, Clone, PartialEq)]
pub struct OneEuroFilter {
    pub settings: OneEuroSettings,
    state: Option<(Vec<f64>, Vec<f64>)>,
}

fn alpha(cutoff: f64, dt: f64) -> f64 {
    let tau = 1.0 / (std::f64::consts::TAU * cutoff.max(1e-6));
    1.0 / (1.0 + tau / dt)
}

impl OneEuroFilter {
    pub fn new(settings: OneEuroSettings) -> Self {
        OneEuroFilter {
            settings,
            state: None,
        }
    }

    /// Forgets the past (the next sample passes through unchanged).
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// Filters one sample taken `dt` seconds after the previous one. `scale` divides the
    /// speed of component `i` before `beta` applies, so that components in different
    /// units (radians, pixels) share one setting.
    pub fn filter(&mut self, x: &[f64], dt: f64, scale: &[f64]) -> Vec<f64> {
        let dt = dt.max(1e-4);
        let s = self.settings;
        match &mut self.state {
            Some((prev, dprev)) if prev.len() == x.len() => {
                let ad = alpha(s.d_cutoff, dt);
                for i in 0..x.len() {
                    let dx = (x[i] - prev[i]) / dt;
                    dprev[i] += ad * (dx - dprev[i]);
                    let speed = dprev[i].abs() / scale.get(i).copied().unwrap_or(1.0).max(1e-12);
                    let a = alpha(s.min_cutoff + s.beta * speed, dt);
                    prev[i] += a * (x[i] - prev[i]);
                }
                prev.clone()
            }
            _ => {
                self.state = Some((x.to_vec(), vec![0.0; x.len()]));
                x.to_vec()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_noisy_signal_is_smoothed_and_a_ramp_is_followed() {
        let mut f = OneEuroFilter::new(OneEuroSettings {
            min_cutoff: 1.5,
            beta: 0.5,
            d_cutoff: 1.0,
        });
        let mut s = 1u64;
        let mut noise = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((s >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        let (mut raw_jitter, mut out_jitter, mut last) = (0.0, 0.0, 0.0);
        let mut last_raw = 0.0;
        for i in 0..300 {
            let x = noise();
            let y = f.filter(&[x], 1.0 / 30.0, &[1.0])[0];
            if i > 0 {
                raw_jitter += (x - last_raw).abs();
                out_jitter += (y - last).abs();
            }
            last = y;
            last_raw = x;
        }
        assert!(
            out_jitter < 0.3 * raw_jitter,
            "{out_jitter} vs {raw_jitter}"
        );
        // A fast ramp (10 units/s) is followed within a small lag.
        f.reset();
        let mut y = 0.0;
        for i in 0..60 {
            y = f.filter(&[10.0 * i as f64 / 30.0], 1.0 / 30.0, &[1.0])[0];
        }
        let x = 10.0 * 59.0 / 30.0;
        assert!((x - y).abs() < 0.5, "lag {}", x - y);
    }
}
