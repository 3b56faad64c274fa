//! ISO 2631-1 Wk frequency weighting as an online filter, and the weighted
//! RMS acceleration (docs/model.md, section "Comfort metric"; full
//! derivation in docs/roads_and_comfort.md).
//!
//! # Definition (ISO 2631-1:1997 Annex A, same constants in ISO 8041)
//! `Wk(s) = H_h(s) · H_l(s) · H_t(s) · H_s(s)`, `ωi = 2π fi`:
//!
//! ```text
//! band-limiting high-pass  H_h = s² / (s² + ω1 s/Q1 + ω1²)             f1 = 0.4 Hz,  Q1 = 1/√2
//! band-limiting low-pass   H_l = ω2² / (s² + ω2 s/Q2 + ω2²)            f2 = 100 Hz,  Q2 = 1/√2
//! a–v transition           H_t = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²)  f3 = f4 = 12.5 Hz, Q4 = 0.63
//! upward step              H_s = (ω5/ω6)² (1 + s/(Q5 ω5) + s²/ω5²)
//!                                      / (1 + s/(Q6 ω6) + s²/ω6²)       f5 = 2.37 Hz, Q5 = 0.91,
//!                                                                       f6 = 3.35 Hz, Q6 = 0.91
//! ```
//!
//! (gain K = 1). [`wk_magnitude`] evaluates `|Wk(j2πf)|` exactly; it agrees
//! with the standard's Table 3 weighting factors to the table's rounding.
//!
//! # Discretisation rule
//! Each of the four second-order sections is mapped to a digital biquad by
//! the bilinear transform with frequency pre-warping at the section's pole
//! (natural) frequency `ω_p`:
//!
//! ```text
//! s = K (1 − z⁻¹)/(1 + z⁻¹),   K = ω_p / tan(ω_p dt / 2),
//! ω_p = ω1 (high-pass), ω2 (low-pass), ω4 (a–v transition), ω6 (upward step),
//! ```
//!
//! so each section's digital response equals the analog one exactly at
//! `ω_p` and the poles stay stable for every `dt`. The cascade low-pass →
//! high-pass → a–v transition → upward step runs in Direct Form II
//! transposed, f64, two states per section, no allocation. `dt` must put
//! f2 = 100 Hz below the Nyquist frequency (`dt < 5 ms`). Digital vs analog
//! magnitude (relative error, unit tests): dt = 1e-4 s: ≤ 1.4e-4 up to
//! 80 Hz, 3.3e-4 at 100 Hz; dt = 1e-3 s: ≤ 2.3e-3 up to 31.5 Hz, 1.4e-2 at
//! 80 Hz, 3.3e-2 at 100 Hz (frequency warping of the sections away from
//! their pre-warp frequencies). Use dt ≤ 1e-3 s for comfort metrics.
//!
//! # Weighted RMS
//! [`WeightedRms`] runs the filter on the body acceleration and keeps
//! `a_w = √(Σ a_wk² / N)` over all samples pushed (ISO 2631-1 eq. (1), the
//! basic evaluation method; the filter starts at rest, so include a lead-in
//! if the start-up transient matters).

use crate::arith::Arith;
use crate::error::{CoreError, CoreResult};
use std::f64::consts::PI;

/// Band-limiting high-pass corner f1 [Hz].
pub const F1: f64 = 0.4;
/// Band-limiting low-pass corner f2 [Hz].
pub const F2: f64 = 100.0;
/// Quality factor of both band-limiting Butterworth sections.
pub const Q1: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// Quality factor of the low-pass band limit.
pub const Q2: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// a–v transition zero f3 [Hz].
pub const F3: f64 = 12.5;
/// a–v transition pole f4 [Hz].
pub const F4: f64 = 12.5;
/// a–v transition quality factor Q4.
pub const Q4: f64 = 0.63;
/// Upward-step zero frequency f5 [Hz].
pub const F5: f64 = 2.37;
/// Upward-step zero quality factor Q5.
pub const Q5: f64 = 0.91;
/// Upward-step pole frequency f6 [Hz].
pub const F6: f64 = 3.35;
/// Upward-step pole quality factor Q6.
pub const Q6: f64 = 0.91;

/// An analog second-order section `(n2 s² + n1 s + n0) / (d2 s² + d1 s + d0)`
/// and the frequency it is pre-warped at.
#[derive(Debug, Clone, Copy)]
struct AnalogSection {
    n: [f64; 3], // [n0, n1, n2]
    d: [f64; 3], // [d0, d1, d2]
    warp: f64,   // rad/s
}

impl AnalogSection {
    fn magnitude(&self, w: f64) -> f64 {
        let w2 = w * w;
        let num = (self.n[0] - self.n[2] * w2).hypot(self.n[1] * w);
        let den = (self.d[0] - self.d[2] * w2).hypot(self.d[1] * w);
        num / den
    }
}

fn w(f: f64) -> f64 {
    2.0 * PI * f
}

/// The four Wk sections, in cascade order.
fn wk_sections() -> [AnalogSection; 4] {
    let (w1, w2, w3, w4, w5, w6) = (w(F1), w(F2), w(F3), w(F4), w(F5), w(F6));
    let g = (w5 / w6) * (w5 / w6);
    [
        // low-pass  ω2² / (s² + ω2/Q2 s + ω2²)  ≡ 1 / (1 + s/(Q2 ω2) + s²/ω2²)
        AnalogSection { n: [1.0, 0.0, 0.0], d: [1.0, 1.0 / (Q2 * w2), 1.0 / (w2 * w2)], warp: w2 },
        // high-pass s² / (s² + ω1/Q1 s + ω1²) ≡ (s²/ω1²) / (1 + s/(Q1 ω1) + s²/ω1²)
        AnalogSection { n: [0.0, 0.0, 1.0 / (w1 * w1)], d: [1.0, 1.0 / (Q1 * w1), 1.0 / (w1 * w1)], warp: w1 },
        // a–v transition
        AnalogSection { n: [1.0, 1.0 / w3, 0.0], d: [1.0, 1.0 / (Q4 * w4), 1.0 / (w4 * w4)], warp: w4 },
        // upward step
        AnalogSection { n: [g, g / (Q5 * w5), g / (w5 * w5)], d: [1.0, 1.0 / (Q6 * w6), 1.0 / (w6 * w6)], warp: w6 },
    ]
}

/// The analog ISO 2631-1 weighting `|Wk(j2πf)|` (dimensionless), `f` in Hz.
/// Even in `f`; 0 at `f = 0`; NaN for NaN.
pub fn wk_magnitude(f_hz: f64) -> f64 {
    let om = w(f_hz);
    wk_sections().iter().map(|s| s.magnitude(om)).product()
}

/// One digital biquad `(b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²)`,
/// Direct Form II transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Biquad {
    pub b0: f64,
    pub b1: f64,
    pub b2: f64,
    pub a1: f64,
    pub a2: f64,
    s1: f64,
    s2: f64,
}

impl Biquad {
    fn bilinear(sec: &AnalogSection, dt: f64) -> Biquad {
        let k = sec.warp / (0.5 * sec.warp * dt).tan();
        let k2 = k * k;
        let [n0, n1, n2] = sec.n;
        let [d0, d1, d2] = sec.d;
        let a0 = d2 * k2 + d1 * k + d0;
        Biquad {
            b0: (n2 * k2 + n1 * k + n0) / a0,
            b1: 2.0 * (n0 - n2 * k2) / a0,
            b2: (n2 * k2 - n1 * k + n0) / a0,
            a1: 2.0 * (d0 - d2 * k2) / a0,
            a2: (d2 * k2 - d1 * k + d0) / a0,
            s1: 0.0,
            s2: 0.0,
        }
    }

    /// [b0, b1, b2, -a1, -a2], the form `biquad_step` takes.
    pub fn coefficients(&self) -> [f64; 5] {
        [self.b0, self.b1, self.b2, -self.a1, -self.a2]
    }

    #[inline]
    fn push(&mut self, x: f64) -> f64 {
        let mut st = [self.s1, self.s2];
        // SAFETY: f64 arithmetic.
        let y = unsafe { biquad_step(&self.coefficients(), &mut st, x) };
        [self.s1, self.s2] = st;
        y
    }

    fn reset(&mut self) {
        self.s1 = 0.0;
        self.s2 = 0.0;
    }

    /// `|H(e^{jωdt})|`.
    fn magnitude(&self, om_dt: f64) -> f64 {
        let (c1, s1) = (om_dt.cos(), om_dt.sin());
        let (c2, s2) = ((2.0 * om_dt).cos(), (2.0 * om_dt).sin());
        let num = (self.b0 + self.b1 * c1 + self.b2 * c2).hypot(self.b1 * s1 + self.b2 * s2);
        let den = (1.0 + self.a1 * c1 + self.a2 * c2).hypot(self.a1 * s1 + self.a2 * s2);
        num / den
    }
}

fn check_dt(dt: f64) -> CoreResult<f64> {
    crate::error::positive("dt", dt)?;
    if 0.5 / dt <= F2 {
        return Err(CoreError::invalid(
            "dt",
            dt,
            "must put the Wk band limit 100 Hz below the Nyquist frequency 1/(2 dt), i.e. dt < 0.005 s",
        ));
    }
    Ok(dt)
}

/// One sample through a biquad in transposed direct form II, `c` = [b0, b1,
/// b2, -a1, -a2], `st` its two states; written once over [`Arith`] so that the
/// scalar path and the lane kernel filter identically (fused multiply-adds).
///
/// # Safety
///
/// The `Arith` contract (rust/arith.rs): S's target features are enabled.
#[inline(always)]
pub unsafe fn biquad_step<S: Arith>(c: &[S; 5], st: &mut [S; 2], x: S) -> S {
    let y = c[0].mul_add(x, st[0]);
    st[0] = c[1].mul_add(x, c[3].mul_add(y, st[1]));
    st[1] = c[2].mul_add(x, c[4].mul(y));
    y
}

/// Online ISO 2631-1 Wk weighting filter at a fixed step `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct WkFilter {
    dt: f64,
    sections: [Biquad; 4],
}

impl WkFilter {
    /// `dt` [s] finite, > 0 and < 0.005 (100 Hz below Nyquist).
    pub fn new(dt: f64) -> CoreResult<Self> {
        let dt = check_dt(dt)?;
        let an = wk_sections();
        let sections = [
            Biquad::bilinear(&an[0], dt),
            Biquad::bilinear(&an[1], dt),
            Biquad::bilinear(&an[2], dt),
            Biquad::bilinear(&an[3], dt),
        ];
        Ok(WkFilter { dt, sections })
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The four biquads, in cascade order (low-pass, high-pass, a–v
    /// transition, upward step).
    pub fn sections(&self) -> &[Biquad; 4] {
        &self.sections
    }

    /// Filter one acceleration sample [m/s²]; returns the weighted sample.
    #[inline]
    pub fn push(&mut self, a: f64) -> f64 {
        let mut y = a;
        for s in self.sections.iter_mut() {
            y = s.push(y);
        }
        y
    }

    /// Back to rest (all states 0).
    pub fn reset(&mut self) {
        for s in self.sections.iter_mut() {
            s.reset();
        }
    }

    /// Magnitude of this digital filter at `f_hz` [Hz].
    pub fn magnitude(&self, f_hz: f64) -> f64 {
        let om_dt = w(f_hz) * self.dt;
        self.sections.iter().map(|s| s.magnitude(om_dt)).product()
    }
}

/// Magnitude of the digital Wk filter built for step `dt` at `f_hz` [Hz].
pub fn digital_magnitude(dt: f64, f_hz: f64) -> CoreResult<f64> {
    Ok(WkFilter::new(dt)?.magnitude(f_hz))
}

/// Wk-weighted RMS acceleration accumulated online:
/// `a_w = √(Σ a_wk² / N)`.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightedRms {
    filter: WkFilter,
    sum_sq: f64,
    count: u64,
}

impl WeightedRms {
    pub fn new(dt: f64) -> CoreResult<Self> {
        Ok(WeightedRms { filter: WkFilter::new(dt)?, sum_sq: 0.0, count: 0 })
    }

    /// Weight one acceleration sample, add it to the sum; returns it weighted.
    #[inline]
    pub fn push(&mut self, a: f64) -> f64 {
        let y = self.filter.push(a);
        self.sum_sq += y * y;
        self.count += 1;
        y
    }

    /// `√(Σ a_wk² / N)`; 0 before any sample.
    pub fn rms(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn sum_of_squares(&self) -> f64 {
        self.sum_sq
    }

    /// Back to rest and empty.
    pub fn reset(&mut self) {
        self.filter.reset();
        self.sum_sq = 0.0;
        self.count = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::SQRT_2;

    /// ISO 2631-1:1997 Table 3, Wk weighting factors × 1000 (one-third-octave
    /// band centres 0.5 … 80 Hz, the principal range, plus 0.1–0.4 and 100 Hz).
    const TABLE3_WK: [(f64, f64); 31] = [
        (0.1, 31.2),
        (0.125, 48.6),
        (0.16, 79.0),
        (0.2, 121.0),
        (0.25, 182.0),
        (0.315, 263.0),
        (0.4, 352.0),
        (0.5, 418.0),
        (0.63, 459.0),
        (0.8, 477.0),
        (1.0, 482.0),
        (1.25, 484.0),
        (1.6, 494.0),
        (2.0, 531.0),
        (2.5, 631.0),
        (3.15, 804.0),
        (4.0, 967.0),
        (5.0, 1039.0),
        (6.3, 1054.0),
        (8.0, 1036.0),
        (10.0, 988.0),
        (12.5, 902.0),
        (16.0, 768.0),
        (20.0, 636.0),
        (25.0, 513.0),
        (31.5, 405.0),
        (40.0, 314.0),
        (50.0, 246.0),
        (63.0, 186.0),
        (80.0, 132.0),
        (100.0, 88.7),
    ];

    /// Steady-state gain of the filter for a unit sine at `f`, by a least-
    /// squares fit of `c·sin + d·cos` after a settling time.
    fn sine_gain(dt: f64, f: f64) -> f64 {
        let mut filt = WkFilter::new(dt).unwrap();
        let settle = (10.0 / dt) as usize; // slowest pole: 0.4 Hz, τ ≈ 0.56 s
        let periods = (2.0f64).max((4.0 * f).ceil());
        let n = (periods / f / dt).round() as usize;
        let (mut ss, mut cc, mut sc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for k in 0..settle + n {
            let ph = w(f) * k as f64 * dt;
            let (s, c) = ph.sin_cos();
            let y = filt.push(s);
            if k >= settle {
                ss += s * s;
                cc += c * c;
                sc += s * c;
                ys += y * s;
                yc += y * c;
            }
        }
        let det = ss * cc - sc * sc;
        let a = (ys * cc - yc * sc) / det;
        let b = (yc * ss - ys * sc) / det;
        a.hypot(b)
    }

    #[test]
    fn iso2631_analog_matches_table3() {
        let mut worst: f64 = 0.0;
        for &(f, tab) in TABLE3_WK.iter() {
            let m = 1000.0 * wk_magnitude(f);
            let rel = m / tab - 1.0;
            worst = worst.max(rel.abs());
            assert!(rel.abs() < 0.01, "{f} Hz: {m} vs table {tab}");
        }
        eprintln!("analog |Wk| vs ISO 2631-1 Table 3: worst relative error {worst:.2e}");
        assert_eq!(wk_magnitude(0.0), 0.0);
        assert_eq!(wk_magnitude(-4.0), wk_magnitude(4.0));
        assert!(wk_magnitude(f64::NAN).is_nan());
    }

    #[test]
    fn iso2631_digital_magnitude_matches_analog() {
        let mut worst = [0.0f64; 2];
        for (i, dt) in [1e-4, 1e-3].into_iter().enumerate() {
            for &(f, _) in TABLE3_WK.iter() {
                let d = digital_magnitude(dt, f).unwrap();
                let rel = d / wk_magnitude(f) - 1.0;
                worst[i] = worst[i].max(rel.abs());
                if dt == 1e-4 {
                    assert!(rel.abs() < 1e-3, "dt {dt}, {f} Hz: {rel}");
                } else if f <= 80.0 {
                    assert!(rel.abs() < 0.02, "dt {dt}, {f} Hz: {rel}");
                }
            }
        }
        eprintln!(
            "digital vs analog: worst |rel| {:.2e} at dt = 1e-4 (0.1–100 Hz), {:.2e} at dt = 1e-3",
            worst[0], worst[1]
        );
        // pre-warping: each section is exact at its own pole frequency
        let filt = WkFilter::new(1e-3).unwrap();
        let an = wk_sections();
        for (sec, bq) in an.iter().zip(filt.sections()) {
            let rel = bq.magnitude(sec.warp * 1e-3) / sec.magnitude(sec.warp) - 1.0;
            assert!(rel.abs() < 1e-9, "section warp {}: {rel}", sec.warp);
        }
    }

    #[test]
    fn iso2631_sine_steady_state_matches_analog_and_table() {
        let dt = 1e-4;
        let freqs = [0.5, 1.0, 2.0, 4.0, 6.3, 8.0, 12.5, 20.0, 40.0, 80.0];
        for f in freqs {
            let g = sine_gain(dt, f);
            let an = wk_magnitude(f);
            let tab = TABLE3_WK.iter().find(|(ft, _)| *ft == f).unwrap().1 / 1000.0;
            assert!((g / an - 1.0).abs() < 0.01, "{f} Hz: sine gain {g} vs analog {an}");
            assert!((g / tab - 1.0).abs() < 0.02, "{f} Hz: sine gain {g} vs table {tab}");
            eprintln!("{f:>5} Hz: sine gain {g:.5}, analog {an:.5}, table {tab:.3}");
        }
    }

    #[test]
    fn iso2631_weighted_rms_of_sine() {
        let dt = 1e-4;
        let f = 4.0;
        let amp = 2.5;
        let expect = amp * wk_magnitude(f) / SQRT_2;
        let sig = |k: usize| amp * (w(f) * k as f64 * dt).sin();
        let lead = 100_000; // 10 s lead-in
        let n_meas = 250_000; // 100 periods at 4 Hz
                              // the accumulator over the whole record includes the start-up transient
        let mut rms = WeightedRms::new(dt).unwrap();
        assert_eq!(rms.rms(), 0.0);
        let mut steady_sum = 0.0;
        for k in 0..lead + n_meas {
            let y = rms.push(sig(k));
            if k >= lead {
                steady_sum += y * y;
            }
        }
        let steady = (steady_sum / n_meas as f64).sqrt();
        assert!((steady / expect - 1.0).abs() < 1e-3, "{steady} vs {expect}");
        assert_eq!(rms.count(), (lead + n_meas) as u64);
        assert!((rms.rms() / expect - 1.0).abs() < 0.02, "{} vs {expect}", rms.rms());
        assert_eq!((rms.sum_of_squares() / rms.count() as f64).sqrt(), rms.rms());
        // reset empties it and restarts the filter from rest
        let first = rms.clone();
        rms.reset();
        assert_eq!((rms.count(), rms.rms()), (0, 0.0));
        for k in 0..lead + n_meas {
            rms.push(sig(k));
        }
        assert_eq!(rms, first);
    }

    #[test]
    fn iso2631_reset_and_determinism() {
        let mut a = WkFilter::new(1e-3).unwrap();
        let x: Vec<f64> = (0..2000).map(|k| ((k * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
        let y1: Vec<f64> = x.iter().map(|&v| a.push(v)).collect();
        a.reset();
        let y2: Vec<f64> = x.iter().map(|&v| a.push(v)).collect();
        assert!(y1.iter().zip(&y2).all(|(p, q)| p.to_bits() == q.to_bits()));
        assert_eq!(a.clone().push(0.0).to_bits(), a.clone().push(0.0).to_bits());
        // DC is rejected (high-pass)
        let mut b = WkFilter::new(1e-3).unwrap();
        let mut last = 0.0;
        for _ in 0..100_000 {
            last = b.push(1.0);
        }
        assert!(last.abs() < 1e-9, "{last}");
        // NaN input poisons the state but never panics; reset recovers
        b.push(f64::NAN);
        assert!(b.push(0.0).is_nan());
        b.reset();
        assert_eq!(b.push(0.0), 0.0);
    }

    #[test]
    fn iso2631_bad_inputs() {
        for dt in [0.0, -1e-3, f64::NAN, f64::INFINITY, 0.005, 0.01, 1.0] {
            let e = WkFilter::new(dt).unwrap_err().to_string();
            assert!(e.contains("dt"), "{e}");
            assert!(WeightedRms::new(dt).is_err());
            assert!(digital_magnitude(dt, 1.0).is_err());
        }
        assert!(WkFilter::new(0.0049).is_ok());
        assert!(WkFilter::new(1e-7).is_ok());
    }
}
