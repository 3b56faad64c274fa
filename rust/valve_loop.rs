//! The adaptive slave stepped from outside (docs/fmi.md sec. 2): the law M10–M14 at every step
//! of dt, tracking the straight line between the master's held demands (M33) that it latches
//! every N = h/dt steps, with τ̂ and the delivered flow of each period (M36). `plant.rs` runs it
//! on the plant's state ([`SlaveLoop::step_state`], the bits of `sim.rs`); the controller FMU
//! with the slave inside runs it on the measured spool x6, load pressure P_L and piston velocity
//! x3 − x4 ([`SlaveLoop::step`]), for a host whose own plant takes the valve command.
//!
//! A step is pure ([`SlaveLoop::step`] returns the next state and the valve input), so a host
//! that sets an input again at the same point takes the step again from the same state.

use crate::error::{CoreError, CoreResult};
use crate::params::{Actuator, SlaveParams};
use crate::plant::{Drive, PlantSpec};
use crate::slave::{adapt, flow_range, law, Law};
use crate::step::{start, Coef, Start};

/// What the slave measures at the actuator (SI units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SlaveMeasure {
    /// Spool position x6 [m].
    pub spool: f64,
    /// Load pressure P_L [Pa].
    pub pressure: f64,
    /// Piston velocity x3 − x4 [m/s].
    pub piston_velocity: f64,
}

/// The slave's state between steps.
#[derive(Clone, Copy, Debug)]
pub struct SlaveLoop {
    c: Coef<f64>,
    params: SlaveParams,
    eta: f64,
    dt: f64,
    period_steps: usize,
    steps: u64,
    tau_hat: f64,
    base: f64,
    slope: f64,
    since: usize,
    vsum: f64,
    delivered: f64,
}

impl SlaveLoop {
    /// The slave of a plant file whose drive is the slave (its actuator, slave and periods).
    pub fn new(spec: &PlantSpec) -> CoreResult<Self> {
        let Drive::Slave { params, period_steps } = spec.drive else {
            return Err(CoreError::invalid("slave.drive", format!("{:?}", spec.drive), "must be the slave"));
        };
        Ok(SlaveLoop::of(
            Coef::new(&spec.car, &spec.act, Some(&params), false, spec.dt),
            params,
            &spec.act,
            spec.dt,
            period_steps,
        ))
    }

    /// The slave of the step constants `c` (the plant's, with `params`), at rest.
    pub fn of(c: Coef<f64>, params: SlaveParams, act: &Actuator, dt: f64, period_steps: usize) -> Self {
        SlaveLoop {
            c,
            params,
            eta: act.eta,
            dt,
            period_steps,
            steps: 0,
            tau_hat: params.tau_hat0,
            base: 0.0,
            slope: 0.0,
            since: 0,
            vsum: 0.0,
            delivered: 0.0,
        }
    }

    /// The step dt [s] and the master's period in steps N.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn period_steps(&self) -> usize {
        self.period_steps
    }

    /// Whether this step starts a controller sample (the master's demand line is latched).
    pub fn due(&self) -> bool {
        self.steps.is_multiple_of(self.period_steps as u64)
    }

    /// τ̂ [s].
    pub fn tau_hat(&self) -> f64 {
        self.tau_hat
    }

    /// Whether the law is the authority-aware one (M14a–M14d).
    pub fn authority(&self) -> bool {
        self.params.authority
    }

    /// The flow range (lo, hi) the valve can deliver at the measured pressure (M14a).
    pub fn flow_range(&self, m: &SlaveMeasure) -> (f64, f64) {
        // SAFETY: f64 arithmetic.
        unsafe { flow_range(&self.c, m.pressure * self.eta) }
    }

    /// The mean flow x6·w0 of the last full period (M36; 0 before the first).
    pub fn delivered(&self) -> f64 {
        self.delivered
    }

    /// One step on the measurements `m`; `ends` = (v_k, v_{k+1}) on a sample step (M33).
    /// Returns the state after the step and the valve input u [m] held over it.
    pub fn step(&self, m: &SlaveMeasure, ends: Option<(f64, f64)>) -> CoreResult<(SlaveLoop, f64)> {
        for (name, v) in [("spool", m.spool), ("pressure", m.pressure), ("piston_velocity", m.piston_velocity)] {
            if !v.is_finite() {
                return Err(CoreError::invalid(name, v, "must be finite"));
            }
        }
        // The slave's local signals as a state: x3 − x4 = piston velocity, x5 = η P_L, x6.
        let x = [0.0, 0.0, m.piston_velocity, 0.0, m.pressure * self.eta, m.spool];
        // SAFETY: f64 arithmetic.
        let st = unsafe { start::<f64, false>(&self.c, &x, 0.0) };
        let (next, o) = self.step_state(&x, &st, ends);
        if !o.u.is_finite() {
            return Err(CoreError::invalid("valve input", o.u, "is not finite (the measurements overflow the law)"));
        }
        Ok((next, o.u))
    }

    /// One step on a state `x` whose x3 − x4, x5 and x6 the slave reads and its stage-1
    /// values `st` (rust/step.rs `start`): the one sequence of `plant.rs` and of [`step`](Self::step).
    pub fn step_state(&self, x: &[f64; 6], st: &Start<f64>, ends: Option<(f64, f64)>) -> (SlaveLoop, Law<f64>) {
        let mut s = *self;
        if let Some((from, to)) = ends {
            // (M33) a sample: the line from v_k to v_{k+1} over the period, 1/h formed as the
            // core forms it (rust/sensing.rs).
            let inv_h = 1.0 / (s.period_steps as f64 * s.dt);
            (s.base, s.slope, s.since) = (from, (to - from) * inv_h, 0);
        }
        s.vsum = x[5].mul_add(st.stage.w0, s.vsum);
        let ud = s.base + s.slope * (s.since as f64 * s.dt);
        s.since += 1;
        // SAFETY (both): f64 arithmetic.
        let o = unsafe {
            if s.params.authority {
                law::<f64, true>(&s.c, x, st, ud, s.slope, s.tau_hat)
            } else {
                law::<f64, false>(&s.c, x, st, ud, s.slope, s.tau_hat)
            }
        };
        s.tau_hat = unsafe { adapt(&s.c, s.tau_hat, o.tau_hat_dot) };
        s.steps += 1;
        if s.steps.is_multiple_of(s.period_steps as u64) {
            // (M36) the mean flow of the period that ends now, read at its sample.
            s.delivered = s.vsum * (1.0 / s.period_steps as f64);
            s.vsum = 0.0;
        }
        (s, o)
    }
}
