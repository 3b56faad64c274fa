//! Road inputs (docs/model.md sec. 4). The plant needs the road velocity xr'
//! at each RK4 stage (start, midpoint, end of step k) and the height xr for
//! the outputs; both come from here, never held over the step.

use crate::error::{finite, nonnegative, positive, CoreError, CoreResult};
use std::f64::consts::PI;

/// A road, as seen by the wheel in time.
#[derive(Clone, Debug, PartialEq)]
pub enum Road {
    /// Flat road.
    Flat,
    /// Isolated bump (M15): xr = (h/2)(1 - cos 2 pi f (t - t0)) for t0 <= t <= t0 + 1/f.
    Bump { height: f64, freq: f64, t0: f64 },
    /// Sine: xr = a sin(2 pi f t + phase).
    Sine { amplitude: f64, freq: f64, phase: f64 },
    /// Heights sampled at the step dt, linear between samples (M16): on step k
    /// xr' is the constant slope (h[k+1] - h[k]) / dt, so integrating xr'
    /// reproduces the profile exactly.
    Profile { heights: Vec<f64> },
}

impl Road {
    pub fn bump(height: f64, freq: f64, t0: f64) -> CoreResult<Road> {
        finite("bump height", height)?;
        positive("bump frequency", freq)?;
        nonnegative("bump start", t0)?;
        Ok(Road::Bump { height, freq, t0 })
    }

    pub fn sine(amplitude: f64, freq: f64, phase: f64) -> CoreResult<Road> {
        finite("sine amplitude", amplitude)?;
        positive("sine frequency", freq)?;
        finite("sine phase", phase)?;
        Ok(Road::Sine { amplitude, freq, phase })
    }

    pub fn profile(heights: Vec<f64>) -> CoreResult<Road> {
        if heights.len() < 2 {
            return Err(CoreError::invalid("profile length", heights.len(), "must be >= 2 samples"));
        }
        if let Some(i) = heights.iter().position(|h| !h.is_finite()) {
            return Err(CoreError::invalid(format!("profile[{i}]"), heights[i], "must be finite"));
        }
        Ok(Road::Profile { heights })
    }

    /// A profile must cover every step of the run: n_steps + 1 samples.
    pub fn check_covers(&self, n_steps: usize) -> CoreResult<()> {
        if let Road::Profile { heights } = self {
            if heights.len() < n_steps + 1 {
                return Err(CoreError::invalid(
                    "profile length",
                    heights.len(),
                    format!("is shorter than the run, which needs n_steps + 1 = {} samples", n_steps + 1),
                ));
            }
        }
        Ok(())
    }

    /// The road over step k as RK4 needs it: [xr, xr'] at the step start and xr'
    /// at its midpoint and end, each exactly as `at` gives it; one dispatch, and
    /// a bump is skipped with one test on the steps it does not touch.
    #[inline(always)]
    pub fn step(&self, k: usize, dt: f64) -> [f64; 4] {
        if let Road::Bump { freq, t0, .. } = self {
            // (k + frac) dt - t0 is monotone in frac, so every stage is outside
            // [0, 1/f] when the first is past it or the last is before it.
            let (first, last) = (k as f64 * dt - t0, (k as f64 + 1.0) * dt - t0);
            if last < 0.0 || first * freq > 1.0 {
                return [0.0; 4];
            }
        }
        if let Road::Flat = self {
            return [0.0; 4];
        }
        let (xr, v0) = self.at(k, 0.0, dt);
        [xr, v0, self.at(k, 0.5, dt).1, self.at(k, 1.0, dt).1]
    }

    /// (xr, xr') at time t = (k + frac) dt, frac in {0, 0.5, 1}.
    #[inline(always)]
    pub fn at(&self, k: usize, frac: f64, dt: f64) -> (f64, f64) {
        match self {
            Road::Flat => (0.0, 0.0),
            Road::Bump { height, freq, t0 } => {
                let t = (k as f64 + frac) * dt - t0;
                if t < 0.0 || t * freq > 1.0 {
                    (0.0, 0.0)
                } else {
                    let w = 2.0 * PI * freq;
                    let (s, c) = (w * t).sin_cos();
                    (0.5 * height * (1.0 - c), 0.5 * height * w * s)
                }
            }
            Road::Sine { amplitude, freq, phase } => {
                let w = 2.0 * PI * freq;
                let (s, c) = (w * (k as f64 + frac) * dt + phase).sin_cos();
                (amplitude * s, amplitude * w * c)
            }
            Road::Profile { heights } => {
                // The end-of-step stage belongs to step k's segment (slope k).
                let h0 = heights[k];
                let h1 = heights[k + 1];
                (h0 + frac * (h1 - h0), (h1 - h0) / dt)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bump_shape_and_slope() {
        let r = Road::bump(0.06, 8.0, 0.0).unwrap();
        let dt = 1e-4;
        // Peak at t = 1/(2f) = 0.0625 s = step 625.
        let (h, v) = r.at(625, 0.0, dt);
        assert!((h - 0.06).abs() < 1e-12 && v.abs() < 1e-9);
        assert_eq!(r.at(1251, 0.0, dt), (0.0, 0.0));
        // Slope against a central difference of the height.
        let (a, _) = r.at(300, 0.0, dt);
        let (b, _) = r.at(301, 0.0, dt);
        let (_, vm) = r.at(300, 0.5, dt);
        // Central difference error is h w^3 dt^2 / 24 ~ 2e-6 here.
        assert!(((b - a) / dt - vm).abs() < 1e-5 && vm.abs() > 1.0);
    }

    /// `step` is `at` at the three stage times, on and around a bump and for every road kind.
    #[test]
    fn step_is_at_at_the_stage_times() {
        let dt = 1e-4;
        let roads = [
            Road::Flat,
            Road::bump(0.06, 8.0, 0.0).unwrap(),
            Road::bump(0.05, 7.0, 0.0123).unwrap(),
            Road::sine(0.01, 2.0, 0.3).unwrap(),
            Road::profile((0..3000).map(|i| (i as f64 * 0.01).sin()).collect()).unwrap(),
        ];
        for r in &roads {
            for k in 0..2998 {
                let (xr, v0) = r.at(k, 0.0, dt);
                let want = [xr, v0, r.at(k, 0.5, dt).1, r.at(k, 1.0, dt).1];
                assert_eq!(r.step(k, dt).map(f64::to_bits), want.map(f64::to_bits), "{r:?} k {k}");
            }
        }
    }

    #[test]
    fn profile_is_linear_between_samples() {
        let r = Road::profile(vec![0.0, 1.0, 3.0]).unwrap();
        assert_eq!(r.at(1, 0.5, 0.5), (2.0, 4.0));
        assert_eq!(r.at(1, 1.0, 0.5), (3.0, 4.0));
        assert!(r.check_covers(2).is_ok());
        assert!(r.check_covers(3).is_err());
        assert!(Road::profile(vec![0.0, f64::NAN]).is_err());
    }
}
