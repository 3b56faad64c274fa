//! The sensors and the observer-based master inside the closed loop
//! (docs/model.md sec. 10, M32–M35; docs/sensors.md sec. 8).
//!
//! Every `steps_per_sample` RK4 steps (the controller period h = N·dt), at the
//! start of the step, the chosen signals are read off the plant (M32: x1, the
//! body and wheel accelerations of the stage-1 derivative, P_L = x5/η, x6), bias
//! and white noise are added (rust/sensors.rs, seeded per run), and the filter
//! and master of rust/estimator.rs take one sample. The slave then runs at every
//! step on the straight line between consecutive held demands v_j = u_{j-d} and
//! v_{j+1} (M33), with x̂3 − x̂4 of the last sample in place of the relative
//! velocity it does not measure (M34). The slave's own signals, x6 and P_L, are
//! its local ones. With the authority-aware slave the filter clips its held
//! demand to the flow the valve can deliver (M35, anti-windup).
//!
//! The arithmetic is written once over [`Arith`]: the single run uses it on f64,
//! the lane kernel on one filter per lane with the matrices splatted, with the
//! same bits.

// Index loops read as the equations' sums.
#![allow(clippy::needless_range_loop)]
use crate::arith::Arith;
use crate::error::{CoreError, CoreResult};
use crate::estimator::{ObserverMats, ObserverSpec, MAX_SENSORS, N_STATES};
use crate::faults::{Fault, FaultInjector};
use crate::monitor::{Monitor, MonitorSpec};
use crate::sensors::SensorNoise;
use crate::slave::flow_range;
use crate::step::{Coef, Start};

/// A measured signal (docs/model.md M18–M22, M32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Signal {
    /// Suspension deflection x1 [m].
    Deflection,
    /// Body acceleration ẍs [m/s²].
    BodyAcc,
    /// Wheel acceleration ẍw [m/s²].
    WheelAcc,
    /// Load pressure P_L = x5/η [Pa].
    Pressure,
    /// Spool position x6 [m].
    Spool,
}

impl Signal {
    /// The signal of a code 0..=4 (the order of `suspension.sensors.SIGNALS`).
    pub fn from_code(code: i64) -> CoreResult<Signal> {
        Ok(match code {
            0 => Signal::Deflection,
            1 => Signal::BodyAcc,
            2 => Signal::WheelAcc,
            3 => Signal::Pressure,
            4 => Signal::Spool,
            _ => return Err(CoreError::invalid("signal code", code, "must be 0..=4")),
        })
    }
}

/// The definition of a run's sensors, filter and sampling: the same for every
/// run of a batch (the filter is designed at the nominal masses). The master
/// gain is the slave's `SlaveParams::k`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensing {
    /// The measured signals, in the order of the rows of `c`.
    pub signals: Vec<Signal>,
    /// (5, 5) Ad, row-major (M23).
    pub ad: Vec<f64>,
    /// (5,) Bd (M23).
    pub bd: Vec<f64>,
    /// (m, 5) C_y, row-major (M18–M22).
    pub c: Vec<f64>,
    /// (m,) D_y.
    pub d: Vec<f64>,
    /// (5, m) filter gain L, row-major (M26).
    pub l: Vec<f64>,
    /// (5,) x̂⁻_0.
    pub x_pred0: Vec<f64>,
    /// τ/h in whole controller periods.
    pub delay_samples: usize,
    /// h/dt in whole steps.
    pub steps_per_sample: usize,
    /// (m,) noise RMS [signal units].
    pub rms: Vec<f64>,
    /// (m,) bias [signal units].
    pub bias: Vec<f64>,
    /// Seed of the noise; run i draws from (seed, i) (rust/sensors.rs).
    pub seed: u64,
    /// The slave measures the piston velocity x3 − x4 (a velocity transducer on
    /// the actuator) instead of taking it from the filter (M34).
    pub piston_velocity: bool,
    /// The filter predicts with the flow the valve delivered, the mean of x6·w0
    /// over the period (the slave's own x6 and P_L), not the held demand (M36).
    pub valve_flow: bool,
    /// Faults injected into the samples (M38, rust/faults.rs); onsets drawn per run.
    pub faults: Vec<Fault>,
    /// The fault monitor (M39, rust/monitor.rs) and the bypass it opens (M40).
    pub monitor: Option<MonitorSpec>,
}

impl Sensing {
    /// Check the definition against the run (gain `k` (5,), its delay in steps) and
    /// return the matrices. Errors name the field.
    pub fn validated(&self, k: &[f64], delay_steps: usize) -> CoreResult<ObserverMats> {
        let m = self.signals.len();
        for (i, s) in self.signals.iter().enumerate() {
            if self.signals[..i].contains(s) {
                return Err(CoreError::invalid("sensing.signals", format!("{:?}", self.signals), "repeats a signal"));
            }
        }
        if self.d.len() != m {
            return Err(CoreError::invalid(
                "sensing.d",
                format!("{} values", self.d.len()),
                format!("must have one per signal ({m})"),
            ));
        }
        if self.steps_per_sample == 0 {
            return Err(CoreError::invalid("sensing.steps_per_sample", 0, "must be >= 1"));
        }
        if self.delay_samples.checked_mul(self.steps_per_sample) != Some(delay_steps) {
            return Err(CoreError::invalid(
                "sensing.delay_samples",
                self.delay_samples,
                format!(
                    "times steps_per_sample = {} must be the run's delay of {delay_steps} steps",
                    self.steps_per_sample
                ),
            ));
        }
        SensorNoise::new(&self.rms, &self.bias, self.seed, 0)?;
        for (i, f) in self.faults.iter().enumerate() {
            f.validated(i, m)?;
        }
        if let Some(mon) = &self.monitor {
            mon.validated(m)?;
        }
        ObserverMats::new(&ObserverSpec {
            ad: &self.ad,
            bd: &self.bd,
            c: &self.c,
            d: &self.d,
            l: &self.l,
            k,
            delay_samples: self.delay_samples,
            x_pred0: &self.x_pred0,
        })
    }

    /// The noise generator of run `run_index`.
    pub fn noise(&self, run_index: u64) -> SensorNoise {
        SensorNoise::new(&self.rms, &self.bias, self.seed, run_index).expect("validated sensing")
    }

    /// The faults of run `run_index` (M38).
    pub fn faults(&self, run_index: u64) -> FaultInjector {
        FaultInjector::new(&self.faults, self.seed, run_index)
    }

    /// The monitor of a run, if any (M39).
    pub fn monitor(&self, dt: f64) -> Option<Monitor> {
        self.monitor.as_ref().map(|m| Monitor::new(m, self.steps_per_sample as f64 * dt))
    }

    /// Whether a run needs the scalar loop: faults and the monitor's bypass change
    /// one run's controller in the middle of the run (rust/sim.rs).
    pub fn scalar_only(&self) -> bool {
        !self.faults.is_empty() || self.monitor.is_some()
    }

    /// Controller samples of a run of `n_steps` steps (k = 0, N, 2N, … ≤ n_steps).
    pub fn samples_of(&self, n_steps: usize) -> usize {
        n_steps / self.steps_per_sample + 1
    }
}

/// The sensing of one run: the shared definition and the run's index (its noise stream).
#[derive(Clone, Debug, PartialEq)]
pub struct SensingRun {
    pub sensing: std::sync::Arc<Sensing>,
    pub run_index: u64,
}

/// What the slave reads at one step of the sampled loop, and the sample taken there.
#[derive(Clone, Copy)]
pub struct SlaveInput<S> {
    /// The reference û_d and its derivative (M33).
    pub ud: S,
    pub ud_dot: S,
    /// The stage-1 values with the slave's relative velocity (M34).
    pub st: Start<S>,
    /// On a sample step: u_k, y_k and the flow range of the clip (M35), if any.
    pub sample: Option<Taken<S>>,
}

/// u_k, y_k, the flow range (lo, hi) of a sample (None without the clip), the
/// delivered flow v̄ the filter predicted with (None without `valve_flow`, M36)
/// and the innovation (M25).
pub type Taken<S> = (S, [S; MAX_SENSORS], Option<(S, S)>, Option<S>, [S; MAX_SENSORS]);

/// The sampled master's state of one run (S = f64) or of a lane group.
#[derive(Clone, Debug)]
pub struct SensedLoop<S> {
    mats: ObserverMats,
    signals: [Signal; MAX_SENSORS],
    m: usize,
    x_pred: [S; N_STATES],
    /// u_{k-1} … u_{k-L-1}; `head` is the oldest (rust/estimator.rs), L = min(d, samples).
    ring: Vec<S>,
    head: usize,
    held: S,
    /// Where the slave's reference starts at the last sample, and its slope (M33).
    base: S,
    slope: S,
    /// Steps since the last sample, and dt [s].
    since: usize,
    dt: f64,
    inv_h: S,
    rel: S,
    /// (x̂⁻3 − x̂⁻4 of the next sample − rel)/h: rel's ramp over the period (M34).
    rel_slope: S,
    next_k: usize,
    every: usize,
    piston_velocity: bool,
    valve_flow: bool,
    /// Σ x6·w0 over the steps since the last sample, and 1/N (M36).
    vsum: S,
    inv_n: S,
}

impl<S: Arith> SensedLoop<S> {
    /// At the start of a run of `n_steps` steps. A delay longer than the run keeps
    /// only `samples_of(n_steps)` + 1 entries: u_{k-d} is then always the zero
    /// history, as with the full ring (memory O(min(d, samples))).
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    pub unsafe fn new(s: &Sensing, mats: ObserverMats, n_steps: usize, dt: f64) -> Self {
        let mut signals = [Signal::Deflection; MAX_SENSORS];
        signals[..s.signals.len()].copy_from_slice(&s.signals);
        let len = s.delay_samples.min(s.samples_of(n_steps)) + 1;
        let x0 = mats.x_pred0();
        SensedLoop {
            mats,
            signals,
            m: s.signals.len(),
            x_pred: std::array::from_fn(|i| S::splat(x0[i])),
            ring: vec![S::splat(0.0); len],
            head: 0,
            held: S::splat(0.0),
            base: S::splat(0.0),
            slope: S::splat(0.0),
            since: 0,
            dt,
            inv_h: S::splat(1.0 / (s.steps_per_sample as f64 * dt)),
            rel: S::splat(0.0),
            rel_slope: S::splat(0.0),
            next_k: 0,
            every: s.steps_per_sample,
            piston_velocity: s.piston_velocity,
            valve_flow: s.valve_flow,
            vsum: S::splat(0.0),
            inv_n: S::splat(1.0 / s.steps_per_sample as f64),
        }
    }

    /// Number of signals m.
    pub fn signals(&self) -> usize {
        self.m
    }

    /// Whether the slave measures x3 − x4 itself (M34).
    #[inline(always)]
    pub fn piston_velocity(&self) -> bool {
        self.piston_velocity
    }

    /// Whether step `k` starts a controller sample.
    #[inline(always)]
    pub fn due(&self, k: usize) -> bool {
        k == self.next_k
    }

    /// v_k = u_{k-d}, the demand held since the last sample (M33).
    #[inline(always)]
    pub fn held(&self) -> S {
        self.held
    }

    /// The slave's reference at the start of this step and its derivative (M33):
    /// the held demands joined by straight lines, v_k + (t − t_k)(v_{k+1} − v_k)/h
    /// on [t_k, t_{k+1}) (v_{k+1} = u_{k-d+1} is known at t_k when d ≥ 1), so that
    /// u_j reaches the slave at t_j + τ exactly; with d = 0 the line from v_{k-1}
    /// to v_k = u_k (u_k then reaches the slave one period late). Call once per
    /// step, after the step's `sample` if it has one.
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    #[inline(always)]
    pub unsafe fn reference(&mut self) -> (S, S) {
        let r = self.base.add(self.slope.mul(S::splat(self.since as f64 * self.dt)));
        self.since += 1;
        (r, self.slope)
    }

    /// The slave's relative velocity at this step (M34): x̂3 − x̂4 of the last
    /// sample joined by a straight line to the filter's prediction x̂⁻3 − x̂⁻4 of the
    /// next one. Call after [`reference`](Self::reference) (which counts the step).
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    #[inline(always)]
    pub unsafe fn rel(&self) -> S {
        let j = self.since.saturating_sub(1) as f64 * self.dt;
        self.rel.add(self.rel_slope.mul(S::splat(j)))
    }

    /// The sampled master's share of step `k` (M32–M35), the one sequence that
    /// the single run and the lane kernel run: on a sample step the sample (the
    /// noise from `noise`, the faults of `fault` applied to y after it (M38), with
    /// `auth` the flow range of M14a for the clip), then the slave's reference and
    /// its relative velocity.
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn step(
        &mut self,
        k: usize,
        c: &Coef<S>,
        x: &[S; 6],
        st: &Start<S>,
        eta: S,
        auth: bool,
        noise: impl FnOnce() -> [S; MAX_SENSORS],
        fault: impl FnOnce(&mut [S; MAX_SENSORS]),
    ) -> SlaveInput<S> {
        let sample = if self.due(k) {
            let range = if auth { Some(flow_range(c, x[4])) } else { None };
            // (M36) the mean flow of the period that ends now (zero before the first).
            let delivered = if self.valve_flow { Some(self.vsum.mul(self.inv_n)) } else { None };
            self.vsum = S::splat(0.0);
            let (u, y, innov) = self.sample(x, [st.k1[2], st.k1[3]], eta, &noise(), fault, range, delivered);
            Some((u, y, range, delivered, innov))
        } else {
            None
        };
        if self.valve_flow {
            // x6·w0 at the step start: the flow M5 integrates, as the slave sees it.
            self.vsum = x[5].mul_add(st.stage.w0, self.vsum);
        }
        let (ud, ud_dot) = self.reference();
        let mut stl = *st;
        if !self.piston_velocity {
            stl.stage.rel = self.rel();
        }
        SlaveInput { ud, ud_dot, st: stl, sample }
    }

    /// One controller sample at the start of a step: the plant state `x`, the
    /// stage-1 body and wheel accelerations `acc`, η, the sample's noise (bias
    /// included) and, with the authority-aware slave, the valve's flow range
    /// (M35) and the delivered flow v̄ of the last period (M36) in, `fault` applied
    /// to the noisy samples (M38); u_k out, with the measurements y_k the filter saw
    /// and its innovation.
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn sample(
        &mut self,
        x: &[S; 6],
        acc: [S; 2],
        eta: S,
        noise: &[S; MAX_SENSORS],
        fault: impl FnOnce(&mut [S; MAX_SENSORS]),
        range: Option<(S, S)>,
        delivered: Option<S>,
    ) -> (S, [S; MAX_SENSORS], [S; MAX_SENSORS]) {
        let mut y = [S::splat(0.0); MAX_SENSORS];
        for j in 0..self.m {
            // (M32) the signal itself, then bias and noise.
            let clean = match self.signals[j] {
                Signal::Deflection => x[0],
                Signal::BodyAcc => acc[0],
                Signal::WheelAcc => acc[1],
                Signal::Pressure => x[4].div(eta),
                Signal::Spool => x[5],
            };
            y[j] = clean.add(noise[j]);
        }
        fault(&mut y);
        let nb = self.ring.len();
        let next = if self.head + 1 == nb { 0 } else { self.head + 1 };
        let v_next = if nb == 1 { None } else { Some(self.ring[next]) };
        let (x_pred, v_prev) = match delivered {
            Some(v) => (self.mats.corrected(&self.x_pred, self.held, v), v),
            None => (self.x_pred, self.ring[self.head]),
        };
        let o = self.mats.sample::<S>(&x_pred, v_prev, v_next, range, &y);
        self.ring[self.head] = o.u;
        self.head = next;
        self.x_pred = o.x_pred;
        // (M33) from v_k towards v_{k+1} = u_{k-d+1}, the entry after the new oldest
        // (d >= 1); with d = 0 from v_{k-1} towards v_k.
        let (from, to) =
            if nb == 1 { (self.held, o.v) } else { (o.v, self.ring[if next + 1 == nb { 0 } else { next + 1 }]) };
        self.held = o.v;
        self.base = from;
        self.slope = to.sub(from).mul(self.inv_h);
        self.since = 0;
        self.rel = o.x_hat[2].sub(o.x_hat[3]);
        self.rel_slope = o.x_pred[2].sub(o.x_pred[3]).sub(self.rel).mul(self.inv_h);
        self.next_k += self.every;
        (o.u, y, o.innov)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::ObserverMaster;

    fn sensing(d: usize, every: usize) -> Sensing {
        let mut ad = vec![0.0; 25];
        for i in 0..5 {
            ad[i * 5 + i] = 0.9;
        }
        Sensing {
            signals: vec![Signal::Deflection, Signal::Pressure],
            ad,
            bd: vec![0.0, 0.0, 0.0, 0.0, 0.1],
            c: vec![1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
            d: vec![0.0, 0.0],
            l: vec![0.5, 0.0, 0.1, 0.2, 0.3, 0.1, 0.0, 0.2, 0.1, 0.4],
            x_pred0: vec![0.0; 5],
            delay_samples: d,
            steps_per_sample: every,
            rms: vec![1e-4, 1e3],
            bias: vec![0.0, 0.0],
            seed: 3,
            piston_velocity: false,
            valve_flow: false,
            faults: Vec::new(),
            monitor: None,
        }
    }

    /// The loop's sample is the rig controller's step on the same y, bit for bit,
    /// with a delay longer than the run held as the zero history.
    #[test]
    fn the_loop_is_the_rig_controller() {
        let k = [1.0, -2.0, 3.0, 0.5, -0.25];
        for (d, n_steps) in [(0, 100), (3, 100), (500, 40)] {
            let s = sensing(d, 4);
            let mats = s.validated(&k, 4 * d).unwrap();
            let spec = ObserverSpec {
                ad: &s.ad,
                bd: &s.bd,
                c: &s.c,
                d: &s.d,
                l: &s.l,
                k: &k,
                delay_samples: d,
                x_pred0: &s.x_pred0,
            };
            let mut rig = ObserverMaster::new(&spec).unwrap();
            let mut lp = unsafe { SensedLoop::<f64>::new(&s, mats, n_steps, 1e-4) };
            let eta = 2.0;
            for step in 0..=n_steps {
                if !lp.due(step) {
                    assert_ne!(step % 4, 0);
                    continue;
                }
                let t = step as f64;
                let x = [t.sin(), 0.0, 0.1, -0.2, eta * t.cos(), 0.0];
                let noise = [0.01 * t, -0.5, 0.0, 0.0, 0.0];
                let vbar = (d % 2 == 1).then(|| 0.3 * t.cos());
                let (u, y, _) = unsafe { lp.sample(&x, [0.0, 0.0], eta, &noise, |_| {}, None, vbar) };
                assert_eq!(y[0], x[0] + noise[0]);
                assert_eq!(y[1], x[4] / eta + noise[1]);
                assert_eq!(u.to_bits(), rig.step_in(&y[..2], None, vbar).unwrap().to_bits());
                assert_eq!(lp.held().to_bits(), rig.held().to_bits());
                let xh = rig.x_hat();
                unsafe {
                    lp.reference();
                    assert_eq!(lp.rel().to_bits(), (xh[2] - xh[3]).to_bits());
                }
            }
        }
    }

    /// The sampled master in the lane kernel (every kernel and width, groups
    /// mixed with full-state lanes) and in batches is the single run, bit for bit,
    /// and a recorded run has the metrics of an unrecorded one.
    #[cfg(feature = "batch")]
    #[test]
    fn lanes_and_batches_equal_the_single_run() {
        lanes_and_batches(false);
    }

    /// The same with the filter predicting with the delivered flow (M36).
    #[cfg(feature = "batch")]
    #[test]
    fn lanes_and_batches_equal_the_single_run_with_valve_flow() {
        lanes_and_batches(true);
    }

    #[cfg(feature = "batch")]
    fn lanes_and_batches(valve_flow: bool) {
        use crate::batch::{simulate_batch_with, BatchConfig, BatchRow, CtrlKind, Lanes, RoadSpec};
        use crate::iso8608::{Iso8608, RoadClass};
        use crate::lanes::{simulate_lanes_using, Kernel, LaneJob, SUPPORTED_LANES};
        use crate::params::{Actuator, Car, SlaveParams, SEED_K};
        use crate::road::Road;
        use crate::sim::{simulate, Controller, SimConfig};
        use std::sync::Arc;
        let k: [f64; 5] = std::array::from_fn(|i| 0.2 * SEED_K[i]);
        let s = Arc::new(Sensing {
            signals: vec![Signal::Deflection, Signal::BodyAcc, Signal::WheelAcc, Signal::Pressure],
            c: vec![0.0; 20],
            d: vec![0.0; 4],
            // x̂1 follows the deflection sensor; the rest decays (a toy filter, bounded runs)
            l: (0..20).map(|i| if i == 0 { 0.5 } else { 0.0 }).collect(),
            rms: vec![1e-4, 0.02, 0.02, 5e3],
            bias: vec![0.0, 0.01, 0.0, 0.0],
            valve_flow,
            ..sensing(5, 10)
        });
        let iso = Iso8608::new(RoadClass::C, 20.0, 0.01).unwrap();
        let (car, act) = (Car::default(), Actuator::default());
        let slave = SlaveParams::with_gain(k);
        let auth = Controller::MasterSlave(slave.with_authority(0.01));
        let plain = Controller::MasterSlave(slave);
        let roads: Vec<Road> = (0..19).map(|i| Road::iso8608_run(iso, 4, i)).collect();
        let cfgs: Vec<SimConfig> = (0..19usize)
            .map(|i| SimConfig {
                n_steps: 2000 + 37 * i,
                delay_steps: 50,
                record: false,
                sensing: (i % 5 != 4).then(|| SensingRun { sensing: Arc::clone(&s), run_index: i as u64 }),
                ..Default::default()
            })
            .collect();
        for ctrl in [&plain, &auth] {
            let jobs: Vec<LaneJob<'_>> =
                (0..19).map(|i| LaneJob { car: &car, act: &act, ctrl, road: &roads[i], cfg: &cfgs[i] }).collect();
            let single: Vec<String> = jobs
                .iter()
                .map(|j| format!("{:?}", simulate(j.car, j.act, j.ctrl, j.road, j.cfg).unwrap().metrics))
                .collect();
            let rec = simulate(&car, &act, ctrl, &roads[0], &SimConfig { record: true, ..cfgs[0].clone() }).unwrap();
            assert_eq!(format!("{:?}", rec.metrics), single[0]);
            assert!(rec.metrics.diverged_at.is_nan() && rec.metrics.max_force > 10.0, "{:?}", rec.metrics);
            let tr = rec.trajectory.unwrap();
            assert_eq!((tr.u_master.len(), tr.y.len()), (201, 4 * 201));
            for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
                if !kernel.available() {
                    continue;
                }
                for w in SUPPORTED_LANES {
                    let got = simulate_lanes_using(&jobs, kernel, w).unwrap();
                    for (i, m) in got.iter().enumerate() {
                        assert_eq!(format!("{:?}", m.as_ref().unwrap()), single[i], "{kernel:?} x{w}, job {i}");
                    }
                }
            }
        }
        let rows: Vec<BatchRow> = (0..11u64)
            .map(|i| BatchRow {
                ms: 900.0 + 30.0 * i as f64,
                mu: 100.0,
                tau: 1.0 / 30.0,
                delay: 0.005,
                road: RoadSpec::Iso8608 { class: RoadClass::C, speed: 20.0, cutoff: 0.01, seed: 4 },
                ctrl: CtrlKind::MasterSlave,
                slave,
                run_index: i,
            })
            .collect();
        let cfg = BatchConfig { n_steps: 1500, sensing: Some(Arc::clone(&s)), ..Default::default() };
        let scalar = simulate_batch_with(&rows, &cfg, &[], Some(1), Lanes::Scalar).unwrap();
        let lanes = simulate_batch_with(&rows, &cfg, &[], Some(2), Lanes::Auto).unwrap();
        assert_eq!(format!("{scalar:?}"), format!("{lanes:?}"));
        let full =
            simulate_batch_with(&rows, &BatchConfig { sensing: None, ..cfg }, &[], Some(1), Lanes::Auto).unwrap();
        assert_ne!(format!("{scalar:?}"), format!("{full:?}"));
    }

    #[test]
    fn bad_definitions_name_the_field() {
        let k = [0.0; 5];
        let e = sensing(2, 4).validated(&k, 7).unwrap_err().to_string();
        assert!(e.starts_with("sensing.delay_samples") && e.contains("7 steps"), "{e}");
        let e = Sensing { steps_per_sample: 0, ..sensing(0, 4) }.validated(&k, 0).unwrap_err().to_string();
        assert!(e.starts_with("sensing.steps_per_sample"), "{e}");
        let mut s = sensing(0, 1);
        s.signals[1] = Signal::Deflection;
        assert!(s.validated(&k, 0).unwrap_err().to_string().contains("repeats"));
        let e = Sensing { rms: vec![-1.0, 0.0], ..sensing(0, 1) }.validated(&k, 0).unwrap_err().to_string();
        assert!(e.starts_with("rms[0]"), "{e}");
        let e = Sensing { l: vec![0.0; 3], ..sensing(0, 1) }.validated(&k, 0).unwrap_err().to_string();
        assert!(e.starts_with("l "), "{e}");
        assert!(Signal::from_code(5).is_err() && Signal::from_code(3) == Ok(Signal::Pressure));
    }
}
