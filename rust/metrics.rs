//! Online metrics of one run (docs/model.md sec. 8): updated sample by sample,
//! so a batch never stores trajectories (memory O(runs), not O(runs x steps)).

use crate::iso2631::WkFilter;
use crate::params::{Actuator, Car};

/// Per-run figures. NaN marks "not applicable" (e.g. tracking error without a slave).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    /// max |xs''| [m/s^2].
    pub peak_acc: f64,
    /// RMS of xs'' over the samples [m/s^2].
    pub rms_acc: f64,
    /// ISO 2631-1 Wk-weighted RMS of xs'' [m/s^2].
    pub wk_rms: f64,
    /// max |x1| [m].
    pub max_deflection: f64,
    /// max |x1| / zmax (first z2 term, seed eq. 8).
    pub max_deflection_ratio: f64,
    /// max |kt x2| / ((ms + mu) g) (second z2 term, seed eq. 8).
    pub max_tire_ratio: f64,
    /// max |S x5 / eta| [N].
    pub max_force: f64,
    /// max |force| / force_limit.
    pub max_force_ratio: f64,
    /// max |x6| [m].
    pub max_valve: f64,
    /// RMS of e = x6 w0 - u_hat_d [m sqrt(Pa)].
    pub rms_tracking: f64,
    /// tau_hat at the end [s].
    pub final_tau_hat: f64,
    /// Steps that started with w0 on its floor (no-flow region).
    pub w0_floor_steps: u64,
    /// Time at which the state stopped being finite or bounded; NaN if never.
    pub diverged_at: f64,
    /// Time of the sample whose fault the monitor found, after which the strut's
    /// bypass opened (docs/model.md M39–M40) [s]; NaN if never (or no monitor).
    pub bypass_at: f64,
    /// Samples accumulated.
    pub samples: u64,
}

impl Metrics {
    /// The figures before the first sample (maxima 0, "not applicable" NaN).
    pub fn empty() -> Self {
        Metrics {
            peak_acc: 0.0,
            rms_acc: 0.0,
            wk_rms: f64::NAN,
            max_deflection: 0.0,
            max_deflection_ratio: 0.0,
            max_tire_ratio: 0.0,
            max_force: 0.0,
            max_force_ratio: 0.0,
            max_valve: 0.0,
            rms_tracking: f64::NAN,
            final_tau_hat: f64::NAN,
            w0_floor_steps: 0,
            diverged_at: f64::NAN,
            bypass_at: f64::NAN,
            samples: 0,
        }
    }

    pub fn diverged(&self) -> bool {
        !self.diverged_at.is_nan()
    }
}

/// The running sums and maxima behind [`Metrics`] for one run (the lane
/// kernel keeps them per lane and hands one over when its lane ends).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Totals {
    pub samples: u64,
    pub peak_acc: f64,
    pub sum_acc2: f64,
    /// Sum of squares of the Wk-weighted acceleration (NaN: no Wk filter at this dt).
    pub sum_wk2: f64,
    pub sum_e2: f64,
    pub n_e: u64,
    /// max |x1|, |x2|, |x5|, |x6|: |kt x2| and |S x5 / eta| are monotone in
    /// them, so their maxima are formed once, in `Totals::metrics`.
    pub max_x1: f64,
    pub max_x2: f64,
    pub max_x5: f64,
    pub max_x6: f64,
    pub floor_steps: u64,
}

/// The constants that turn [`Totals`] into [`Metrics`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scales {
    pub kt: f64,
    pub area: f64,
    pub eta: f64,
    pub inv_zmax: f64,
    pub inv_static_load: f64,
    pub inv_force_limit: f64,
}

impl Scales {
    pub fn new(car: &Car, act: &Actuator, zmax: f64, force_limit: f64) -> Self {
        Scales {
            kt: car.kt,
            area: act.area,
            eta: act.eta,
            inv_zmax: 1.0 / zmax,
            inv_static_load: 1.0 / car.static_tire_load(),
            inv_force_limit: 1.0 / force_limit,
        }
    }
}

/// `if v > m { v } else { m }`: a running maximum that keeps m when v is NaN
/// (the lane kernel's `max_onto`, so both paths agree bit for bit).
#[inline(always)]
pub fn max_onto(v: f64, m: f64) -> f64 {
    if v > m {
        v
    } else {
        m
    }
}

impl Totals {
    pub fn metrics(&self, s: &Scales, final_tau_hat: f64, diverged_at: f64) -> Metrics {
        let n = self.samples.max(1) as f64;
        let max_force = s.area * self.max_x5 / s.eta; // Actuator::force
        Metrics {
            peak_acc: self.peak_acc,
            rms_acc: (self.sum_acc2 / n).sqrt(),
            wk_rms: (self.sum_wk2 / n).sqrt(),
            max_deflection: self.max_x1,
            max_deflection_ratio: self.max_x1 * s.inv_zmax,
            max_tire_ratio: (s.kt * self.max_x2 * s.inv_static_load).abs(),
            max_force,
            max_force_ratio: max_force * s.inv_force_limit,
            max_valve: self.max_x6,
            rms_tracking: if self.n_e > 0 { (self.sum_e2 / self.n_e as f64).sqrt() } else { f64::NAN },
            final_tau_hat,
            w0_floor_steps: self.floor_steps,
            diverged_at,
            bypass_at: f64::NAN,
            samples: self.samples,
        }
    }
}

/// [`Totals`] updated sample by sample, with the Wk filter.
#[derive(Clone, Debug)]
pub struct MetricsAcc {
    t: Totals,
    wk: Option<WkFilter>,
    scales: Scales,
}

impl MetricsAcc {
    /// `wk` is None when dt is too coarse for the Wk filter (its 100 Hz band edge
    /// must lie below Nyquist); wk_rms is then NaN.
    pub fn new(dt: f64, scales: Scales) -> Self {
        let wk = WkFilter::new(dt).ok();
        let t = Totals { sum_wk2: if wk.is_some() { 0.0 } else { f64::NAN }, ..Totals::default() };
        MetricsAcc { t, wk, scales }
    }

    /// One sample at a step start: body acceleration and the state. `e` is NaN
    /// when there is no slave.
    #[inline(always)]
    pub fn sample(&mut self, acc: f64, x: &[f64; 6], e: f64) {
        let t = &mut self.t;
        t.samples += 1;
        t.peak_acc = max_onto(acc.abs(), t.peak_acc);
        t.sum_acc2 += acc * acc;
        if let Some(wk) = self.wk.as_mut() {
            let a = wk.push(acc);
            t.sum_wk2 += a * a;
        }
        t.max_x1 = max_onto(x[0].abs(), t.max_x1);
        t.max_x2 = max_onto(x[1].abs(), t.max_x2);
        t.max_x5 = max_onto(x[4].abs(), t.max_x5);
        t.max_x6 = max_onto(x[5].abs(), t.max_x6);
        if !e.is_nan() {
            t.sum_e2 += e * e;
            t.n_e += 1;
        }
    }

    #[inline(always)]
    pub fn floor_step(&mut self) {
        self.t.floor_steps += 1;
    }

    pub fn finish(self, final_tau_hat: f64, diverged_at: f64) -> Metrics {
        self.t.metrics(&self.scales, final_tau_hat, diverged_at)
    }
}
