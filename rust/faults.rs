//! Sensor faults, seeded like the noise (docs/model.md M38; docs/sensors.md sec. 10).
//!
//! A fault acts on one signal of a sensor set from its onset t0 on, after the
//! bias and the noise of rust/sensors.rs:
//!
//! * stuck: the sensor repeats the value of its last sample before t0 (its first
//!   sample if t0 is at or before it);
//! * dropout: no sample arrives; the receiver keeps the last value it got, and
//!   marks the sample missing (a real ECU sees a frame time out);
//! * spike: the first sample at or after t0 is off by `size`;
//! * drift: an offset `size`·(t − t0) grows from t0.
//!
//! The onset is drawn uniformly in [at_lo, at_hi] from the run's own stream:
//! `Xoshiro256PlusPlus::seed_from_u64(run_seed(seed, run_index))`, `long_jump()`ed
//! twice (the noise of rust/sensors.rs is one jump ahead of the road, the faults
//! two): the same on any thread and independent of the road and the noise. One
//! uniform is drawn per fault, in the order given, also when at_lo = at_hi.

// Index loops read as the equations' sums.
#![allow(clippy::needless_range_loop)]
use rand_distr::{Distribution, StandardUniform};

use crate::error::{CoreError, CoreResult};
use crate::estimator::MAX_SENSORS;
use crate::iso8608::{rng_from_seed, run_seed};

/// What goes wrong with a sensor (module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    Stuck,
    Dropout,
    Spike,
    Drift,
}

impl FaultKind {
    /// The kind of a code 0..=3 (the order of `suspension.faults.FAULT_KINDS`).
    pub fn from_code(code: i64) -> CoreResult<FaultKind> {
        Ok(match code {
            0 => FaultKind::Stuck,
            1 => FaultKind::Dropout,
            2 => FaultKind::Spike,
            3 => FaultKind::Drift,
            _ => return Err(CoreError::invalid("fault kind code", code, "must be 0..=3")),
        })
    }
}

/// One fault of one signal: `channel` indexes the sensor set's signals; the onset
/// is drawn in [at.0, at.1] [s]; `size` is the spike [signal unit] or the drift
/// rate [signal unit/s] (unused by stuck and dropout).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fault {
    pub channel: usize,
    pub kind: FaultKind,
    pub at: (f64, f64),
    pub size: f64,
}

impl Fault {
    /// Check the fault against a set of `m` signals; errors name the field.
    pub fn validated(&self, i: usize, m: usize) -> CoreResult<()> {
        if self.channel >= m {
            return Err(CoreError::invalid(
                format!("faults[{i}].channel"),
                self.channel,
                format!("must be below the {m} signals"),
            ));
        }
        let (lo, hi) = self.at;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
            return Err(CoreError::invalid(
                format!("faults[{i}].at"),
                format!("({lo}, {hi})"),
                "must be 0 <= lo <= hi",
            ));
        }
        if !self.size.is_finite() {
            return Err(CoreError::invalid(format!("faults[{i}].size"), self.size, "must be finite"));
        }
        Ok(())
    }
}

/// The faults of one run: their drawn onsets and what they remember.
#[derive(Clone, Debug)]
pub struct FaultInjector {
    faults: Vec<Fault>,
    onsets: Vec<f64>,
    /// Whether a spike was applied.
    spent: Vec<bool>,
    /// The last value each signal delivered (before any stuck or dropout).
    last: [f64; MAX_SENSORS],
    started: bool,
}

impl FaultInjector {
    /// The faults of run `run_index` of a batch seeded `seed` (validated faults).
    pub fn new(faults: &[Fault], seed: u64, run_index: u64) -> Self {
        let mut rng = rng_from_seed(run_seed(seed, run_index));
        rng.long_jump();
        rng.long_jump();
        let onsets = faults
            .iter()
            .map(|f| {
                let u: f64 = StandardUniform.sample(&mut rng);
                f.at.0 + u * (f.at.1 - f.at.0)
            })
            .collect();
        FaultInjector {
            faults: faults.to_vec(),
            onsets,
            spent: vec![false; faults.len()],
            last: [0.0; MAX_SENSORS],
            started: false,
        }
    }

    /// The onset of each fault [s], in the order given.
    pub fn onsets(&self) -> &[f64] {
        &self.onsets
    }

    /// The sample at time `t` [s] with its faults: `y` (m signals with noise and
    /// bias) is changed in place; the signals that delivered no sample are marked.
    pub fn apply(&mut self, t: f64, y: &mut [f64; MAX_SENSORS]) -> [bool; MAX_SENSORS] {
        let mut missing = [false; MAX_SENSORS];
        let mut held = [false; MAX_SENSORS];
        if !self.started {
            self.last = *y;
            self.started = true;
        }
        for (i, f) in self.faults.iter().enumerate() {
            let (j, t0) = (f.channel, self.onsets[i]);
            if t < t0 {
                continue;
            }
            match f.kind {
                FaultKind::Stuck => held[j] = true,
                FaultKind::Dropout => {
                    held[j] = true;
                    missing[j] = true;
                }
                FaultKind::Spike => {
                    if !self.spent[i] {
                        y[j] += f.size;
                        self.spent[i] = true;
                    }
                }
                FaultKind::Drift => y[j] += f.size * (t - t0),
            }
        }
        for j in 0..MAX_SENSORS {
            if held[j] {
                y[j] = self.last[j];
            } else {
                self.last[j] = y[j];
            }
        }
        missing
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fault(channel: usize, kind: FaultKind, at: f64, size: f64) -> Fault {
        Fault { channel, kind, at: (at, at), size }
    }

    #[test]
    fn each_kind_acts_from_its_onset() {
        let faults = [
            fault(0, FaultKind::Stuck, 0.25, 0.0),
            fault(1, FaultKind::Dropout, 0.5, 0.0),
            fault(2, FaultKind::Spike, 0.3, 7.0),
            fault(3, FaultKind::Drift, 0.2, 2.0),
        ];
        let mut inj = FaultInjector::new(&faults, 1, 0);
        assert_eq!(inj.onsets(), &[0.25, 0.5, 0.3, 0.2]);
        let h = 0.1;
        let mut seen = Vec::new();
        for k in 0..8 {
            let t = k as f64 * h;
            let v = k as f64;
            let mut y = [v, 10.0 + v, 20.0 + v, 30.0 + v, 0.0];
            let miss = inj.apply(t, &mut y);
            seen.push((y, miss));
        }
        for (k, (y, miss)) in seen.iter().enumerate() {
            let (v, t) = (k as f64, k as f64 * h);
            // stuck at the sample before 0.25 s (k = 2)
            assert_eq!(y[0], if t >= 0.25 { 2.0 } else { v }, "k {k}");
            // dropout from 0.5 s: the last value received (k = 4), marked missing
            assert_eq!((y[1], miss[1]), if t >= 0.5 { (14.0, true) } else { (10.0 + v, false) }, "k {k}");
            // one spike, at the first sample from 0.3 s (k = 3; 0.1·3 rounds above 0.3)
            let spike = if k == 4 && 3.0 * h < 0.3 || k == 3 && 3.0 * h >= 0.3 { 7.0 } else { 0.0 };
            assert_eq!(y[2], 20.0 + v + spike, "k {k}");
            // drift of 2 per second from 0.2 s
            let d = if t >= 0.2 { 2.0 * (t - 0.2) } else { 0.0 };
            assert_eq!(y[3], 30.0 + v + d, "k {k}");
            assert!(!miss[0] && !miss[2] && !miss[3]);
        }
    }

    #[test]
    fn a_fault_from_the_start_holds_the_first_sample() {
        let mut inj = FaultInjector::new(&[fault(0, FaultKind::Stuck, 0.0, 0.0)], 0, 0);
        for k in 0..5 {
            let mut y = [3.0 + k as f64, 0.0, 0.0, 0.0, 0.0];
            inj.apply(k as f64, &mut y);
            assert_eq!(y[0], 3.0);
        }
    }

    #[test]
    fn onsets_are_seeded_per_run_and_uniform() {
        let f = [Fault { channel: 0, kind: FaultKind::Spike, at: (2.0, 6.0), size: 1.0 }; 2];
        let a = FaultInjector::new(&f, 9, 3);
        assert_eq!(a.onsets(), FaultInjector::new(&f, 9, 3).onsets());
        assert_ne!(a.onsets(), FaultInjector::new(&f, 9, 4).onsets());
        assert_ne!(a.onsets()[0], a.onsets()[1]);
        // mean and spread of U(2, 6) over many runs: 4 and 4/sqrt(12)
        let n = 20_000;
        let on: Vec<f64> = (0..n).map(|i| FaultInjector::new(&f[..1], 9, i).onsets()[0]).collect();
        assert!(on.iter().all(|t| (2.0..=6.0).contains(t)));
        let mean = on.iter().sum::<f64>() / n as f64;
        let sd = (on.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((mean - 4.0).abs() < 5.0 * 1.1547 / (n as f64).sqrt(), "{mean}");
        assert!((sd / 1.1547 - 1.0).abs() < 0.02, "{sd}");
    }

    #[test]
    fn bad_faults_name_the_field() {
        let e = fault(4, FaultKind::Stuck, 1.0, 0.0).validated(0, 4).unwrap_err().to_string();
        assert!(e.starts_with("faults[0].channel"), "{e}");
        let e = Fault { at: (2.0, 1.0), ..fault(0, FaultKind::Stuck, 1.0, 0.0) }.validated(1, 4).unwrap_err();
        assert!(e.to_string().starts_with("faults[1].at"), "{e}");
        let e = fault(0, FaultKind::Spike, -1.0, 0.0).validated(0, 4).unwrap_err().to_string();
        assert!(e.starts_with("faults[0].at"), "{e}");
        let e = fault(0, FaultKind::Drift, 1.0, f64::NAN).validated(0, 4).unwrap_err().to_string();
        assert!(e.starts_with("faults[0].size"), "{e}");
        assert!(FaultKind::from_code(4).is_err() && FaultKind::from_code(3) == Ok(FaultKind::Drift));
    }
}
