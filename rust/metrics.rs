//! Online metrics of one run (docs/model.md sec. 8): updated sample by sample,
//! so a batch never stores trajectories (memory O(runs), not O(runs x steps)).

use crate::iso2631::WkFilter;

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
            samples: 0,
        }
    }

    pub fn diverged(&self) -> bool {
        !self.diverged_at.is_nan()
    }
}

/// Accumulator behind [`Metrics`].
#[derive(Clone, Debug)]
pub struct MetricsAcc {
    m: Metrics,
    sum_acc2: f64,
    sum_wk2: f64,
    sum_e2: f64,
    n_e: u64,
    wk: Option<WkFilter>,
    inv_zmax: f64,
    inv_static_load: f64,
    inv_force_limit: f64,
}

impl MetricsAcc {
    /// `wk` is None when dt is too coarse for the Wk filter (its 100 Hz band edge
    /// must lie below Nyquist); wk_rms is then NaN.
    pub fn new(dt: f64, zmax: f64, static_load: f64, force_limit: f64) -> Self {
        MetricsAcc {
            m: Metrics::empty(),
            sum_acc2: 0.0,
            sum_wk2: 0.0,
            sum_e2: 0.0,
            n_e: 0,
            wk: WkFilter::new(dt).ok(),
            inv_zmax: 1.0 / zmax,
            inv_static_load: 1.0 / static_load,
            inv_force_limit: 1.0 / force_limit,
        }
    }

    /// One sample at a step start. `e` is NaN when there is no slave.
    #[inline(always)]
    pub fn sample(&mut self, acc: f64, x1: f64, x2_kt: f64, force: f64, x6: f64, e: f64) {
        let m = &mut self.m;
        m.samples += 1;
        m.peak_acc = m.peak_acc.max(acc.abs());
        self.sum_acc2 += acc * acc;
        if let Some(wk) = self.wk.as_mut() {
            let a = wk.push(acc);
            self.sum_wk2 += a * a;
        }
        m.max_deflection = m.max_deflection.max(x1.abs());
        m.max_tire_ratio = m.max_tire_ratio.max((x2_kt * self.inv_static_load).abs());
        m.max_force = m.max_force.max(force.abs());
        m.max_valve = m.max_valve.max(x6.abs());
        if !e.is_nan() {
            self.sum_e2 += e * e;
            self.n_e += 1;
        }
    }

    #[inline(always)]
    pub fn floor_step(&mut self) {
        self.m.w0_floor_steps += 1;
    }

    pub fn finish(mut self, final_tau_hat: f64, diverged_at: f64) -> Metrics {
        let n = self.m.samples.max(1) as f64;
        self.m.rms_acc = (self.sum_acc2 / n).sqrt();
        if self.wk.is_some() {
            self.m.wk_rms = (self.sum_wk2 / n).sqrt();
        }
        if self.n_e > 0 {
            self.m.rms_tracking = (self.sum_e2 / self.n_e as f64).sqrt();
        }
        self.m.max_deflection_ratio = self.m.max_deflection * self.inv_zmax;
        self.m.max_force_ratio = self.m.max_force * self.inv_force_limit;
        self.m.final_tau_hat = final_tau_hat;
        self.m.diverged_at = diverged_at;
        self.m
    }
}
