//! The sensor-fault monitor of the observer-based master (docs/model.md M39;
//! docs/sensors.md sec. 10): four tests on each signal's samples and on the
//! filter's innovation ν = y − C x̂⁻ − D v̄, one call per controller sample. The
//! first test that fails latches an [`Alarm`]; the loop then opens the strut's
//! bypass (M40, rust/sim.rs).
//!
//! * missing: `missing` consecutive samples did not arrive (a dropout);
//! * frozen: `frozen` consecutive samples repeat the previous one bit for bit (a
//!   stuck sensor: a live sensor's noise never repeats a value, hence every
//!   signal's noise RMS must be > 0);
//! * spike: the second difference d_k = ν_{k−1} − (ν_{k−2} + ν_k)/2 beyond
//!   `spike` times its running RMS σ_d: a one-sample outlier, tested one sample
//!   late; a road event moves ν over many samples and hardly moves d;
//! * travel (with `travel_channel`, the deflection x1, when the slave measures the
//!   piston velocity x3 − x4, M34): the deflection's change over the last
//!   `travel_window` against the piston's travel, the integral of that velocity,
//!   beyond `travel` times √2 σ (two samples' noise). The identity ẋ1 = x3 − x4
//!   holds whatever the masses and the road, so this test sees a drift of the
//!   deflection that the filter, which trusts that sensor, takes into its estimate;
//! * drift: the exponential mean of ν over `mean_time` beyond `drift` times the
//!   running RMS σ_ν of ν itself: a fast offset. A constant bias, or a drift much
//!   slower than `scale_time`, is taken into σ_ν and tolerated (the loop holds a
//!   bias of a few bar, docs/sensors.md sec. 9).
//!
//! While the valve has no authority in one direction (the flow range of M14a
//! does not contain 0: P_L at the supply pressure, the w0 floor), the filter's
//! linear model does not hold and its innovation says nothing of the sensors: the
//! spike and drift tests, their scales and the mean pause from such a sample until
//! `BLIND_HOLD` after the last one (the filter's own settling), then start again
//! from fresh differences.
//!
//! The running mean squares average all samples up to `scale_time` and are then
//! exponential with that time constant; each sample enters clipped to its
//! test's threshold (an outlier does not raise its own scale) and the scales
//! never fall below the noise floor (σ_ν ≥ σ, σ_d ≥ √1.5 σ: white noise). The
//! spike and drift tests are armed from `arm_time` on, when the scales have
//! seen the road.

// Index loops read as the equations' sums.
#![allow(clippy::needless_range_loop)]
use crate::error::{positive, CoreError, CoreResult};
use crate::estimator::MAX_SENSORS;

/// How long the spike and drift tests stay paused after the valve regains its
/// authority [s] (module docs).
pub const BLIND_HOLD: f64 = 0.05;

/// The longest travel window [s]: its ring holds one entry per sample (60 s at
/// 1 kHz: 1 MB), so a window is bounded like every other allocation.
pub const MAX_TRAVEL_WINDOW: f64 = 60.0;

/// Which test failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Test {
    Missing,
    Frozen,
    Spike,
    Drift,
    Travel,
}

impl Test {
    /// The name used by Python (`suspension.faults.FaultEvent.test`).
    pub fn name(self) -> &'static str {
        match self {
            Test::Missing => "missing",
            Test::Frozen => "frozen",
            Test::Spike => "spike",
            Test::Drift => "drift",
            Test::Travel => "travel",
        }
    }
}

/// A detected fault: the sample's time [s], the signal's index and the test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alarm {
    pub time: f64,
    pub channel: usize,
    pub test: Test,
}

/// The monitor's settings (module docs), the same for every run of a batch.
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorSpec {
    /// (m,) noise RMS of each signal [its unit], > 0: the scales' floor.
    pub floor: Vec<f64>,
    /// Threshold of the spike test [running RMS of d].
    pub spike: f64,
    /// Threshold of the drift test [running RMS of ν].
    pub drift: f64,
    /// Time constant of the drift test's mean [s].
    pub mean_time: f64,
    /// Time constant of the running mean squares [s].
    pub scale_time: f64,
    /// Repeats that make a sensor stuck.
    pub frozen: usize,
    /// Consecutive missing samples that make a dropout.
    pub missing: usize,
    /// Time from which the spike and drift tests act [s].
    pub arm_time: f64,
    /// The deflection's index in the signals, when the slave's piston travel is
    /// given to [`Monitor::check`]; None: no travel test.
    pub travel_channel: Option<usize>,
    /// Threshold of the travel test [√2 σ of that signal].
    pub travel: f64,
    /// Window of the travel test [s].
    pub travel_window: f64,
}

impl MonitorSpec {
    /// Check the settings for `m` signals; errors name the field.
    pub fn validated(&self, m: usize) -> CoreResult<()> {
        if self.floor.len() != m {
            return Err(CoreError::invalid(
                "monitor.floor",
                format!("{} values", self.floor.len()),
                format!("must have one per signal ({m})"),
            ));
        }
        if let Some(i) = self.floor.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(CoreError::invalid(
                format!("monitor.floor[{i}]"),
                self.floor[i],
                "must be > 0 (the frozen test needs every signal's noise)",
            ));
        }
        positive("monitor.spike", self.spike)?;
        positive("monitor.drift", self.drift)?;
        positive("monitor.mean_time", self.mean_time)?;
        positive("monitor.scale_time", self.scale_time)?;
        positive("monitor.travel", self.travel)?;
        positive("monitor.travel_window", self.travel_window)?;
        if self.travel_window > MAX_TRAVEL_WINDOW {
            return Err(CoreError::invalid(
                "monitor.travel_window",
                self.travel_window,
                format!("must be at most {MAX_TRAVEL_WINDOW} s (its ring holds one entry per sample)"),
            ));
        }
        if let Some(c) = self.travel_channel.filter(|&c| c >= m) {
            return Err(CoreError::invalid("monitor.travel_channel", c, format!("must be below the {m} signals")));
        }
        if !(self.arm_time.is_finite() && self.arm_time >= 0.0) {
            return Err(CoreError::invalid("monitor.arm_time", self.arm_time, "must be finite and >= 0"));
        }
        for (name, n) in [("monitor.frozen", self.frozen), ("monitor.missing", self.missing)] {
            if n == 0 {
                return Err(CoreError::invalid(name, n, "must be >= 1"));
            }
        }
        Ok(())
    }
}

/// The monitor's state over one run.
#[derive(Clone, Debug)]
pub struct Monitor {
    spec: MonitorSpec,
    m: usize,
    /// 1/(samples in scale_time) and h/mean_time.
    a_min: f64,
    b: f64,
    /// Samples taken.
    n: u64,
    last_y: [f64; MAX_SENSORS],
    repeats: [usize; MAX_SENSORS],
    missed: [usize; MAX_SENSORS],
    /// ν_{k−1}, ν_{k−2} and how many of them are real (0..=2).
    nu1: [f64; MAX_SENSORS],
    nu2: [f64; MAX_SENSORS],
    seen: [u8; MAX_SENSORS],
    /// Running mean squares of ν and of d, the mean of ν, samples in each.
    s2: [f64; MAX_SENSORS],
    d2: [f64; MAX_SENSORS],
    mean: [f64; MAX_SENSORS],
    ns: [u64; MAX_SENSORS],
    nd: [u64; MAX_SENSORS],
    /// Samples left in the pause of the innovation tests, and its length.
    blind: usize,
    hold: usize,
    /// The travel test's ring of (deflection sample, cumulative travel) over the
    /// window's samples, oldest at `tr_head`, how many it holds, and the cumulative
    /// travel [m].
    tr_ring: Vec<(f64, f64)>,
    tr_head: usize,
    tr_seen: usize,
    tr_cum: f64,
    alarm: Option<Alarm>,
}

impl Monitor {
    /// At the start of a run, for a controller period `h` [s] (validated spec).
    pub fn new(spec: &MonitorSpec, h: f64) -> Self {
        let m = spec.floor.len();
        let mut s2 = [0.0; MAX_SENSORS];
        let mut d2 = [0.0; MAX_SENSORS];
        for j in 0..m {
            s2[j] = spec.floor[j] * spec.floor[j];
            d2[j] = 1.5 * s2[j];
        }
        Monitor {
            spec: spec.clone(),
            m,
            a_min: (h / spec.scale_time).min(1.0),
            b: (h / spec.mean_time).min(1.0),
            n: 0,
            last_y: [f64::NAN; MAX_SENSORS],
            repeats: [0; MAX_SENSORS],
            missed: [0; MAX_SENSORS],
            nu1: [0.0; MAX_SENSORS],
            nu2: [0.0; MAX_SENSORS],
            seen: [0; MAX_SENSORS],
            s2,
            d2,
            mean: [0.0; MAX_SENSORS],
            ns: [0; MAX_SENSORS],
            nd: [0; MAX_SENSORS],
            blind: 0,
            hold: (BLIND_HOLD / h).ceil() as usize,
            tr_ring: vec![(0.0, 0.0); (spec.travel_window / h).round().max(1.0) as usize],
            tr_head: 0,
            tr_seen: 0,
            tr_cum: 0.0,
            alarm: None,
        }
    }

    /// The latched alarm, if any.
    pub fn alarm(&self) -> Option<Alarm> {
        self.alarm
    }

    /// One sample at time `t` [s]: the samples y (m signals), the innovation ν,
    /// the missing marks, whether the valve lacks authority now (`saturated`,
    /// module docs) and the piston's travel ∫(x3 − x4) dt since the last sample
    /// [m] (read only with `travel_channel`). Returns the alarm the first time a
    /// test fails (and latches it; later calls return None and change nothing).
    #[allow(clippy::too_many_arguments)]
    pub fn check(
        &mut self,
        t: f64,
        y: &[f64; MAX_SENSORS],
        innov: &[f64; MAX_SENSORS],
        missing: &[bool; MAX_SENSORS],
        saturated: bool,
        travel: f64,
    ) -> Option<Alarm> {
        if self.alarm.is_some() {
            return None;
        }
        self.n += 1;
        if saturated {
            self.blind = self.hold + 1;
            self.seen = [0; MAX_SENSORS];
        }
        let listen = self.blind == 0;
        self.blind = self.blind.saturating_sub(1);
        let armed = t >= self.spec.arm_time;
        let mut found: Option<(usize, Test)> = None;
        for j in 0..self.m {
            let test = self.channel(j, y[j], innov[j], missing[j], armed, listen);
            if found.is_none() {
                found = test.map(|tst| (j, tst));
            }
        }
        if let Some(c) = self.spec.travel_channel {
            if self.travel_test(y[c], travel, missing[c]) && found.is_none() {
                found = Some((c, Test::Travel));
            }
        }
        self.alarm = found.map(|(channel, test)| Alarm { time: t, channel, test });
        self.alarm
    }

    /// The travel test on the deflection sample `y1` (module docs): true if it fails.
    fn travel_test(&mut self, y1: f64, travel: f64, missing: bool) -> bool {
        self.tr_cum += travel;
        if missing {
            (self.tr_seen, self.tr_head) = (0, 0); // the ring starts again with the next sample
            return false;
        }
        let n = self.tr_ring.len();
        if self.tr_seen < n {
            self.tr_ring[(self.tr_head + self.tr_seen) % n] = (y1, self.tr_cum);
            self.tr_seen += 1;
            return false;
        }
        // full: the oldest entry is n samples before this one, which takes its place
        let (y0, c0) = self.tr_ring[self.tr_head];
        self.tr_ring[self.tr_head] = (y1, self.tr_cum);
        self.tr_head = (self.tr_head + 1) % n;
        let c = self.spec.travel_channel.expect("a travel test");
        let lim = self.spec.travel * std::f64::consts::SQRT_2 * self.spec.floor[c];
        ((y1 - y0) - (self.tr_cum - c0)).abs() > lim
    }

    /// The four tests on signal j, and its updates; the innovation's two only when
    /// `listen` (the valve has authority).
    fn channel(&mut self, j: usize, y: f64, nu: f64, missing: bool, armed: bool, listen: bool) -> Option<Test> {
        let sp = &self.spec;
        if missing {
            self.missed[j] += 1;
            return (self.missed[j] >= sp.missing).then_some(Test::Missing);
        }
        self.missed[j] = 0;
        self.repeats[j] = if y.to_bits() == self.last_y[j].to_bits() { self.repeats[j] + 1 } else { 0 };
        self.last_y[j] = y;
        let mut fail = (self.repeats[j] >= sp.frozen).then_some(Test::Frozen);
        if !listen {
            return fail;
        }
        let floor2 = sp.floor[j] * sp.floor[j];
        // spike: d_k of ν_{k-1}, against σ_d before this sample enters it.
        if self.seen[j] >= 2 {
            let d = self.nu1[j] - 0.5 * (self.nu2[j] + nu);
            let lim2 = sp.spike * sp.spike * self.d2[j];
            if armed && d * d > lim2 && fail.is_none() {
                fail = Some(Test::Spike);
            }
            self.nd[j] += 1;
            let a = (1.0 / self.nd[j] as f64).max(self.a_min);
            self.d2[j] = (self.d2[j] + a * ((d * d).min(lim2) - self.d2[j])).max(1.5 * floor2);
        }
        // drift: the mean of ν against σ_ν before this sample enters it.
        self.mean[j] += self.b * (nu - self.mean[j]);
        let lim2 = sp.drift * sp.drift * self.s2[j];
        if armed && self.mean[j] * self.mean[j] > lim2 && fail.is_none() {
            fail = Some(Test::Drift);
        }
        self.ns[j] += 1;
        let a = (1.0 / self.ns[j] as f64).max(self.a_min);
        let clip = sp.spike * sp.spike * self.s2[j];
        self.s2[j] = (self.s2[j] + a * ((nu * nu).min(clip) - self.s2[j])).max(floor2);
        self.nu2[j] = self.nu1[j];
        self.nu1[j] = nu;
        self.seen[j] = (self.seen[j] + 1).min(2);
        fail
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_distr::{Distribution, StandardNormal};

    fn spec(m: usize) -> MonitorSpec {
        MonitorSpec {
            floor: vec![1.0; m],
            spike: 8.0,
            drift: 3.0,
            mean_time: 0.02,
            scale_time: 2.0,
            frozen: 3,
            missing: 3,
            arm_time: 1.0,
            travel_channel: None,
            travel: 6.0,
            travel_window: 0.5,
        }
    }

    /// A white unit-RMS innovation and a sample stream that never repeats.
    fn run(
        mon: &mut Monitor,
        n: usize,
        seed: u64,
        mut edit: impl FnMut(usize, &mut [f64; 5], &mut [bool; 5]),
    ) -> Option<(usize, Alarm)> {
        let mut rng = crate::iso8608::rng_from_seed(seed);
        let h = 1e-3;
        for k in 0..n {
            let mut nu = [0.0; MAX_SENSORS];
            for v in nu.iter_mut().take(2) {
                *v = StandardNormal.sample(&mut rng);
            }
            let mut miss = [false; MAX_SENSORS];
            edit(k, &mut nu, &mut miss);
            let y = nu;
            if let Some(a) = mon.check(k as f64 * h, &y, &nu, &miss, false, 0.0) {
                return Some((k, a));
            }
        }
        None
    }

    #[test]
    fn white_innovations_raise_no_alarm() {
        // 10^6 samples of two white signals: P(|d| > 8 σ_d) and P(|mean| > 3 σ_ν) per sample
        // are below 1e-14 and 1e-20 (the mean's RMS is σ_ν·sqrt(b/2) = 0.16 σ_ν)
        let mut mon = Monitor::new(&spec(2), 1e-3);
        assert_eq!(run(&mut mon, 1_000_000, 3, |_, _, _| {}), None);
    }

    #[test]
    fn each_test_finds_its_fault_and_latches() {
        let h = 1e-3;
        // a spike of 20 σ at sample 1500: found at it (d of the sample before has
        // it as a neighbour, half its size) or one sample later
        let mut mon = Monitor::new(&spec(2), h);
        let (k, a) = run(&mut mon, 3000, 5, |k, nu, _| {
            if k == 1500 {
                nu[1] += 20.0
            }
        })
        .unwrap();
        assert!((1500..=1501).contains(&k) && (a.channel, a.test) == (1, Test::Spike), "{k} {a:?}");
        assert_eq!(mon.alarm().unwrap().time, k as f64 * h);
        assert_eq!(mon.check(2.0, &[0.0; 5], &[0.0; 5], &[true; 5], false, 0.0), None, "latched");
        // a step offset of 5 σ at 1500: the mean (20 ms) passes 3 σ_ν after
        // ln(1 - 3/5)/ln(0.95) = 18 samples, a few more as σ_ν takes the offset in
        let mut mon = Monitor::new(&spec(2), h);
        let (k, a) = run(&mut mon, 3000, 5, |k, nu, _| {
            if k >= 1500 {
                nu[0] += 5.0
            }
        })
        .unwrap();
        assert_eq!(a.test, Test::Drift);
        assert!((1518..=1500 + 35).contains(&k), "{k}");
        // the same offset before the tests are armed is taken into the scale: no alarm
        let mut mon = Monitor::new(&spec(2), h);
        assert_eq!(
            run(&mut mon, 3000, 5, |k, nu, _| if k >= 100 {
                nu[0] += 5.0
            }),
            None
        );
        // three missing samples; two are tolerated
        let mut mon = Monitor::new(&spec(2), h);
        let got = run(&mut mon, 3000, 5, |k, _, miss| miss[1] = (100..102).contains(&k) || k >= 200);
        assert_eq!(got.map(|(k, a)| (k, a.test)), Some((202, Test::Missing)));
    }

    #[test]
    fn a_saturated_valve_pauses_the_innovation_tests_only() {
        let h = 1e-3;
        let mut mon = Monitor::new(&spec(2), h);
        // huge innovations while saturated and for BLIND_HOLD after: no alarm
        let mut rng = crate::iso8608::rng_from_seed(1);
        let hold = (BLIND_HOLD / h).ceil() as usize;
        for k in 0..3000 {
            let sat = (1500..1600).contains(&k);
            let e: f64 = StandardNormal.sample(&mut rng);
            let big = if (1500..1600 + hold).contains(&k) { 1e3 * (k as f64).sin() } else { 0.0 };
            let nu = [e + big, e, 0.0, 0.0, 0.0];
            let y = [k as f64, -(k as f64), 0.0, 0.0, 0.0];
            assert_eq!(mon.check(k as f64 * h, &y, &nu, &[false; 5], sat, 0.0), None, "{k}");
        }
        // the frozen test goes on while saturated
        let y = [7.0, 1.0, 0.0, 0.0, 0.0];
        let got: Vec<_> = (0..4)
            .map(|i| mon.check(3.0 + i as f64 * h, &y, &[0.0; 5], &[false; 5], true, 0.0).map(|a| a.test))
            .collect();
        assert_eq!(got, [None, None, None, Some(Test::Frozen)]);
    }

    #[test]
    fn a_deflection_that_leaves_the_piston_travel_is_found() {
        // y1 = 3 cm plus the integral of a velocity plus white noise σ = 1e-4 (four
        // windows of clean samples: no alarm, whatever the start); from sample 2000 a
        // drift of 5 mm/s: the residual's mean passes 6·√2·σ = 0.85 mm after 170 ms,
        // its noise (RMS √2 σ = 0.14 mm) brings that some 60 ms forward or back
        let h = 1e-3;
        let sp = MonitorSpec { floor: vec![1e-4, 1.0], travel_channel: Some(0), ..spec(2) };
        sp.validated(2).unwrap();
        let mut mon = Monitor::new(&sp, h);
        let mut rng = crate::iso8608::rng_from_seed(2);
        let mut found = None;
        for k in 0..4000 {
            let t = k as f64 * h;
            let (x1, travel) = (0.03 + 0.02 * (3.0 * t).sin(), 0.02 * ((3.0 * t).sin() - (3.0 * (t - h)).sin()));
            let e: f64 = StandardNormal.sample(&mut rng);
            let drift = if k >= 2000 { 5e-3 * (t - 2.0) } else { 0.0 };
            let y = [x1 + 1e-4 * e + drift, k as f64, 0.0, 0.0, 0.0];
            let travel = if k == 0 { 0.0 } else { travel };
            if let Some(a) = mon.check(t, &y, &[0.0; 5], &[false; 5], false, travel) {
                found = Some((k, a.test));
                break;
            }
        }
        let (k, test) = found.expect("found");
        assert_eq!(test, Test::Travel);
        assert!((2090..2260).contains(&k), "{k}");
        let e = MonitorSpec { travel_channel: Some(2), ..sp }.validated(2).unwrap_err().to_string();
        assert!(e.starts_with("monitor.travel_channel"), "{e}");
    }

    #[test]
    fn a_repeated_value_is_a_stuck_sensor() {
        let mut mon = Monitor::new(&spec(1), 1e-3);
        let nu = [0.0; MAX_SENSORS];
        let miss = [false; MAX_SENSORS];
        for k in 0..3 {
            assert_eq!(mon.check(k as f64 * 1e-3, &[k as f64, 0.0, 0.0, 0.0, 0.0], &nu, &miss, false, 0.0), None);
        }
        for k in 3..6 {
            let a = mon.check(k as f64 * 1e-3, &[2.0, 0.0, 0.0, 0.0, 0.0], &nu, &miss, false, 0.0);
            assert_eq!(a.map(|a| a.test), if k == 5 { Some(Test::Frozen) } else { None }, "{k}");
        }
    }

    #[test]
    fn bad_settings_name_the_field() {
        let e = MonitorSpec { floor: vec![1.0, 0.0], ..spec(2) }.validated(2).unwrap_err().to_string();
        assert!(e.starts_with("monitor.floor[1]"), "{e}");
        assert!(spec(2).validated(3).unwrap_err().to_string().starts_with("monitor.floor "));
        let e = MonitorSpec { spike: -1.0, ..spec(1) }.validated(1).unwrap_err().to_string();
        assert!(e.starts_with("monitor.spike"), "{e}");
        let e = MonitorSpec { frozen: 0, ..spec(1) }.validated(1).unwrap_err().to_string();
        assert!(e.starts_with("monitor.frozen"), "{e}");
        let e = MonitorSpec { arm_time: f64::NAN, ..spec(1) }.validated(1).unwrap_err().to_string();
        assert!(e.starts_with("monitor.arm_time"), "{e}");
        let e = MonitorSpec { travel_window: 1e6, ..spec(1) }.validated(1).unwrap_err().to_string();
        assert!(e.starts_with("monitor.travel_window") && e.contains("at most 60"), "{e}");
    }
}
