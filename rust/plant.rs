//! The plant stepped from outside, one communication step at a time (docs/fmi.md,
//! docs/model.md sec. 7): the quarter car with the hydraulic actuator (M1–M6) and,
//! optionally, the adaptive slave at the actuator (M10–M14), advanced by the core's
//! RK4 at a fixed internal step dt while a host (a C program, an FMI importer, a
//! test rig's simulator) sets the inputs between calls.
//!
//! It runs exactly the sequence of `sim.rs` for one step: the stage-1 values at the
//! step start, the slave's law (or the valve command), RK4, the adaptation. The road
//! velocity is held over each internal step, as a profile sampled at dt is in the core
//! (M16): driven at dt by the profile's slopes, it gives `simulate`'s bits.
//!
//! With the slave, the master's demand comes as the two ends of the straight line the
//! slave tracks over one controller period h = N·dt (M33): `demand` at the sample and
//! `demand_next` one period later, latched at every N-th internal step (t = j·h from the
//! start). The slave measures its own x6, P_L and piston velocity x3 − x4 (a velocity
//! transducer at the actuator, `Sensors(piston_velocity=True)`). It also keeps the
//! mean flow x6·w0 of the last full period (M36) and gives the valve's flow range
//! (M14a), which the observer-based master reads (rust/estimator.rs).

use std::cell::Cell;

use crate::envelope::{open, Fields};
use crate::error::{positive, CoreError, CoreResult};
use crate::limits::DIVERGENCE_BOUND;
use crate::params::{Actuator, Car, SlaveParams};
use crate::slave::flow_range;
use crate::step::{advance, start, Coef, Start};
use crate::valve_loop::SlaveLoop;

/// What drives the valve of a [`Plant`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drive {
    /// No actuator force (x5 = x6 = 0): the passive car.
    Passive,
    /// The valve input u [m] is the host's `valve_command`.
    Valve,
    /// The adaptive slave tracks the master's demand (M10–M14); `period_steps` N is
    /// the controller period h in internal steps (M33).
    Slave { params: SlaveParams, period_steps: usize },
}

/// The inputs a host sets between steps (SI units); `SuspPlantInputs` in C.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlantInputs {
    /// Road height xr [m] (only reported: the plant is driven by its velocity).
    pub road_height: f64,
    /// Road velocity xr' [m/s], held over each internal step (M16).
    pub road_velocity: f64,
    /// The valve input u [m] (`Drive::Valve`).
    pub valve_command: f64,
    /// The master's demand at the last sample, v_k [m·√Pa] (`Drive::Slave`, M33).
    pub demand: f64,
    /// The demand one period later, v_{k+1} [m·√Pa] (= `demand` for a held demand).
    pub demand_next: f64,
}

/// What the plant gives at the current time, for the current inputs; `SuspPlantOutputs` in C.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantOutputs {
    /// x1..x6 (docs/model.md M1–M6).
    pub x: [f64; 6],
    /// Body and wheel accelerations [m/s²] at the current road velocity.
    pub body_acc: f64,
    pub wheel_acc: f64,
    /// Dynamic tire load over the static load, |kt x2| / ((ms + mu) g) (seed eq. 8).
    pub tire_load_ratio: f64,
    /// Load pressure P_L = x5/η [Pa] and the actuator force S·x5/η [N].
    pub load_pressure: f64,
    pub force: f64,
    /// The valve input of the last internal step [m] (0 before the first).
    pub valve_input: f64,
    /// τ̂ of the slave [s] (NaN without it).
    pub tau_hat: f64,
    /// The flow range (lo, hi) the valve can deliver now [m·√Pa] (M14a).
    pub flow_lo: f64,
    pub flow_hi: f64,
    /// The mean flow x6·w0 of the last full controller period [m·√Pa] (M36; 0 before
    /// the first and without the slave).
    pub delivered_flow: f64,
}

/// The stepped plant (see the module's documentation).
#[derive(Clone, Debug)]
pub struct Plant {
    car: Car,
    act: Actuator,
    drive: Drive,
    dt: f64,
    c: Coef<f64>,
    x: [f64; 6],
    x0: [f64; 6],
    /// Internal steps since the start, and the time t = steps·dt [s].
    steps: u64,
    inputs: PlantInputs,
    u_last: f64,
    /// The slave (rust/valve_loop.rs: its line, τ̂ and delivered flow), at its start for reset.
    slave: Option<SlaveLoop>,
    slave0: Option<SlaveLoop>,
    /// The outputs of the current state and inputs, once computed: an FMU host reads them one
    /// value reference at a time (rust/fmu.rs), each a read of this.
    outputs: Cell<Option<PlantOutputs>>,
}

impl Plant {
    /// A plant at rest (or at `x0`) at t = 0. Errors name the parameter.
    pub fn new(car: &Car, act: &Actuator, drive: Drive, dt: f64, x0: [f64; 6]) -> CoreResult<Self> {
        let car = car.validated()?;
        let act = act.validated()?;
        positive("dt", dt)?;
        if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::invalid(format!("x0[{i}]"), x0[i], "must be finite"));
        }
        let slave = match drive {
            Drive::Slave { params, period_steps } => {
                if period_steps == 0 {
                    return Err(CoreError::invalid("period_steps", 0, "must be >= 1"));
                }
                Some((params.validated()?, period_steps))
            }
            _ => None,
        };
        let passive = matches!(drive, Drive::Passive);
        let mut x0 = x0;
        if passive {
            x0[4] = 0.0;
            x0[5] = 0.0;
        }
        let c = Coef::new(&car, &act, slave.as_ref().map(|s| &s.0), passive, dt);
        let slave0 = slave.map(|(params, n)| SlaveLoop::of(c, params, &act, dt, n));
        let mut p = Plant {
            car,
            act,
            drive,
            dt,
            c,
            x: x0,
            x0,
            steps: 0,
            inputs: PlantInputs::default(),
            u_last: 0.0,
            slave: slave0,
            slave0,
            outputs: Cell::new(None),
        };
        p.reset();
        Ok(p)
    }

    /// Back to the initial state at t = 0 (the inputs are kept).
    pub fn reset(&mut self) {
        self.x = self.x0;
        self.slave = self.slave0;
        self.outputs.set(None);
        self.steps = 0;
        self.u_last = 0.0;
    }

    /// The internal step dt [s].
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The time of the current state [s] (internal steps × dt).
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    /// Internal steps taken since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The current inputs.
    pub fn inputs(&self) -> PlantInputs {
        self.inputs
    }

    /// Set the inputs for the next steps; each must be finite (the state is unchanged on
    /// an error).
    pub fn set_inputs(&mut self, inputs: PlantInputs) -> CoreResult<()> {
        let named = [
            ("road_height", inputs.road_height),
            ("road_velocity", inputs.road_velocity),
            ("valve_command", inputs.valve_command),
            ("demand", inputs.demand),
            ("demand_next", inputs.demand_next),
        ];
        for (name, v) in named {
            if !v.is_finite() {
                return Err(CoreError::invalid(name, v, "must be finite"));
            }
        }
        self.inputs = inputs;
        self.outputs.set(None);
        Ok(())
    }

    /// The outputs at the current state and inputs.
    pub fn outputs(&self) -> PlantOutputs {
        if let Some(o) = self.outputs.get() {
            return o;
        }
        let x = self.x;
        // SAFETY: f64 arithmetic.
        let st: Start<f64> = unsafe { start::<f64, false>(&self.c, &x, self.inputs.road_velocity) };
        // SAFETY: f64 arithmetic.
        let (lo, hi) = unsafe { flow_range(&self.c, x[4]) };
        let o = PlantOutputs {
            x,
            body_acc: st.k1[2],
            wheel_acc: st.k1[3],
            tire_load_ratio: (self.car.kt * x[1] / self.car.static_tire_load()).abs(),
            load_pressure: x[4] / self.act.eta,
            force: self.act.force(x[4]),
            valve_input: self.u_last,
            tau_hat: self.slave.map_or(f64::NAN, |s| s.tau_hat()),
            flow_lo: lo,
            flow_hi: hi,
            delivered_flow: self.slave.map_or(0.0, |s| s.delivered()),
        };
        self.outputs.set(Some(o));
        o
    }

    /// Advance `n` internal steps with the inputs held. On a divergence (a state beyond
    /// `limits::DIVERGENCE_BOUND`) it stops there and returns the error; the state is
    /// the last finite one.
    pub fn advance(&mut self, n: u64) -> CoreResult<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// The number of internal steps in `h` seconds, if `h` is a whole number >= 1 of them
    /// ([`whole_multiple`]).
    pub fn steps_in(&self, h: f64) -> Option<u64> {
        whole_multiple(h, self.dt)
    }

    /// One internal step: the sequence of `sim.rs` `steps` for one k.
    fn step(&mut self) -> CoreResult<()> {
        let (c, x, xrd) = (&self.c, self.x, self.inputs.road_velocity);
        // SAFETY (both): f64 arithmetic.
        let st = unsafe { start::<f64, false>(c, &x, xrd) };
        let mut next = None;
        let (u, du) = match (self.drive, &self.slave) {
            (Drive::Slave { .. }, Some(sl)) => {
                let ends = sl.due().then_some((self.inputs.demand, self.inputs.demand_next));
                let (s, o) = sl.step_state(&x, &st, ends);
                next = Some(s);
                (o.u, o.du)
            }
            (Drive::Valve, _) => (self.inputs.valve_command, self.inputs.valve_command - x[5]),
            _ => (0.0, 0.0 - x[5]),
        };
        let (xn, _) = unsafe { advance::<f64, false>(c, &x, &st, du, xrd, xrd) };
        if !xn.iter().all(|v| v.abs() < DIVERGENCE_BOUND) {
            return Err(CoreError::invalid(
                "state",
                format!("{xn:?}"),
                format!("diverged at t = {} s (beyond {DIVERGENCE_BOUND:e})", (self.steps + 1) as f64 * self.dt),
            ));
        }
        self.x = xn;
        if next.is_some() {
            self.slave = next;
        }
        self.u_last = u;
        self.steps += 1;
        self.outputs.set(None);
        Ok(())
    }
}

/// The format name and newest version of a plant file (python/suspension/fmi/files.py).
pub const PLANT_FORMAT: &str = "suspension-plant";
pub const PLANT_FORMAT_VERSION: u64 = 1;

/// A plant read from its file: the car, the actuator, what drives the valve and dt.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantSpec {
    pub car: Car,
    pub act: Actuator,
    pub drive: Drive,
    pub dt: f64,
    /// The file's checksum (SHA-256 of its content).
    pub sha256: String,
}

/// The number n >= 1 of `period`s in `h`, if h is one (|h − n·period| within 1e-9 of the
/// larger of the two): the one test of a communication step, a controller period or a
/// delay against the step it must be a multiple of.
pub fn whole_multiple(h: f64, period: f64) -> Option<u64> {
    if !(h.is_finite() && period.is_finite() && h > 0.0 && period > 0.0) {
        return None;
    }
    let n = (h / period).round();
    ((1.0..1e15).contains(&n) && (h - n * period).abs() <= 1e-9 * h.max(period)).then_some(n as u64)
}

/// The number of steps of `dt` in `period`, if it is a whole number >= 1 of them.
pub fn whole_steps(name: &str, period: f64, dt: f64) -> CoreResult<usize> {
    positive(name, period)?;
    match whole_multiple(period, dt) {
        Some(n) if n <= 1_000_000_000 => Ok(n as usize),
        _ => Err(CoreError::invalid(name, period, format!("must be a whole number >= 1 of dt = {dt} s"))),
    }
}

impl PlantSpec {
    /// Read and check the JSON text of a plant file; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> CoreResult<PlantSpec> {
        let env = open(text, PLANT_FORMAT, PLANT_FORMAT_VERSION, "plant", source)?;
        let f = Fields::new(&env.content, "plant");
        let (c, a) = (f.object("car")?, f.object("actuator")?);
        let car = Car {
            ms: c.f64("ms")?,
            mu: c.f64("mu")?,
            ks: c.f64("ks")?,
            kt: c.f64("kt")?,
            cs: c.f64("cs")?,
            ct: c.f64("ct")?,
            g: c.f64("g")?,
        }
        .validated()?;
        let act = Actuator {
            ps: a.f64("ps")?,
            area: a.f64("area")?,
            eta: a.f64("eta")?,
            alpha: a.f64("alpha")?,
            beta: a.f64("beta")?,
            sigma: a.f64("sigma")?,
            tau: a.f64("tau")?,
            xv_max: if a.has("xv_max") { a.f64("xv_max")? } else { f64::INFINITY },
            w0_floor: a.f64("w0_floor")?,
        }
        .validated()?;
        let dt = positive("plant.dt", f.f64("dt")?)?;
        let drive = match f.str("drive")? {
            "passive" => Drive::Passive,
            "valve" => Drive::Valve,
            "slave" => {
                let s = f.object("slave")?;
                let params = SlaveParams {
                    h1: s.f64("h1")?,
                    gamma_tau: s.f64("gamma_tau")?,
                    tau_hat0: s.f64("tau_hat0")?,
                    tau_min: s.f64("tau_min")?,
                    tau_max: s.f64("tau_max")?,
                    authority: s.bool("authority")?,
                    xv_max: s.f64("xv_max")?,
                    ..SlaveParams::with_gain([0.0; 5])
                }
                .validated()?;
                Drive::Slave { params, period_steps: whole_steps("plant.period", f.f64("period")?, dt)? }
            }
            other => {
                return Err(CoreError::invalid("plant.drive", other, "must be \"passive\", \"valve\" or \"slave\""))
            }
        };
        Ok(PlantSpec { car, act, drive, dt, sha256: env.sha256 })
    }

    /// The plant at rest at t = 0.
    pub fn build(&self) -> CoreResult<Plant> {
        Plant::new(&self.car, &self.act, self.drive, self.dt, [0.0; 6])
    }
}

#[cfg(all(test, feature = "sim"))]
mod tests {
    use super::*;
    use crate::estimator::{ObserverMaster, ObserverSpec};
    use crate::road::Road;
    use crate::sensing::{Sensing, SensingRun, Signal};
    use crate::sim::{simulate, Controller, SimConfig};

    fn profile(n: usize, dt: f64) -> Vec<f64> {
        (0..=n).map(|k| 0.02 * (1.0 - (k as f64 * dt * 7.0).cos()) * (k as f64 * dt * 3.1).sin()).collect()
    }

    /// Driven at dt by a profile's slopes, the stepped plant is `simulate` bit for bit.
    #[test]
    fn valve_command_replays_simulate() {
        let (car, act, dt, n) = (Car::default(), Actuator::default(), 1e-4, 3000);
        let heights = profile(n, dt);
        let cmd: Vec<f64> = (0..n).map(|k| 1e-4 * (k as f64 * dt * 11.0).sin()).collect();
        let cfg = SimConfig { dt, n_steps: n, ..SimConfig::default() };
        let road = Road::profile(heights.clone()).unwrap();
        let out = simulate(&car, &act, &Controller::Valve(cmd.clone()), &road, &cfg).unwrap();
        let tr = out.trajectory.unwrap();
        let mut p = Plant::new(&car, &act, Drive::Valve, dt, [0.0; 6]).unwrap();
        for k in 0..n {
            let v = (heights[k + 1] - heights[k]) / dt;
            let inputs =
                PlantInputs { road_height: heights[k], road_velocity: v, valve_command: cmd[k], ..Default::default() };
            p.set_inputs(inputs).unwrap();
            assert_eq!(p.outputs().x.as_slice(), &tr.states[6 * k..6 * k + 6], "step {k}");
            assert_eq!(p.outputs().body_acc, tr.body_acc[k]);
            p.advance(1).unwrap();
        }
        assert_eq!(p.outputs().x.as_slice(), &tr.states[6 * n..6 * n + 6]);
    }

    #[test]
    fn passive_replays_simulate() {
        let (car, act, dt, n) = (Car { ms: 800.0, ..Car::default() }, Actuator::default(), 2e-4, 1500);
        let heights = profile(n, dt);
        let cfg = SimConfig { dt, n_steps: n, ..SimConfig::default() };
        let out = simulate(&car, &act, &Controller::Passive, &Road::profile(heights.clone()).unwrap(), &cfg).unwrap();
        let tr = out.trajectory.unwrap();
        let mut p = Plant::new(&car, &act, Drive::Passive, dt, [0.0; 6]).unwrap();
        for k in 0..n {
            let v = (heights[k + 1] - heights[k]) / dt;
            p.set_inputs(PlantInputs { road_velocity: v, ..Default::default() }).unwrap();
            p.advance(1).unwrap();
        }
        assert_eq!(p.outputs().x.as_slice(), &tr.states[6 * n..6 * n + 6]);
    }

    /// The observer-based loop of `simulate` (zero noise, the slave measuring its piston
    /// velocity, the filter reading the delivered flow and the flow range) is this plant
    /// with the slave, driven by the rig controller at every N-th step, bit for bit.
    #[test]
    fn the_sensing_loop_is_this_plant_and_the_rig_controller() {
        for (d, auth) in [(0usize, false), (3, true), (5, true)] {
            sensing_loop_replay(d, auth);
        }
    }

    fn sensing_loop_replay(d: usize, auth: bool) {
        let (car, act, dt, every, n) = (Car::default(), Actuator::default(), 1e-4, 10usize, 4000usize);
        // A weak gain on a crude filter: a stable loop whose bits are what is compared.
        let k = [0.5, 1.0, 0.05, -0.1, -0.05];
        let mut params = SlaveParams::with_gain(k);
        if auth {
            params = params.with_authority(1e-3);
        }
        let mut ad = vec![0.0; 25];
        for i in 0..5 {
            ad[i * 5 + i] = 0.95;
        }
        let sensing = Sensing {
            signals: vec![Signal::Deflection, Signal::BodyAcc, Signal::WheelAcc, Signal::Pressure],
            ad,
            bd: vec![0.0, 0.0, 0.0, 0.0, 1e-9],
            c: (0..20).map(|i| if i % 6 == 0 { 1.0 } else { 0.0 }).collect(),
            d: vec![0.0; 4],
            l: (0..20).map(|i| if i % 4 == 3 { 1e-9 } else { 0.01 * (i % 4) as f64 }).collect(),
            x_pred0: vec![0.0; 5],
            delay_samples: d,
            steps_per_sample: every,
            rms: vec![0.0; 4],
            bias: vec![0.0; 4],
            seed: 0,
            piston_velocity: true,
            valve_flow: true,
            faults: Vec::new(),
            monitor: None,
        };
        let heights = profile(n, dt);
        let cfg = SimConfig {
            dt,
            n_steps: n,
            delay_steps: d * every,
            sensing: Some(SensingRun { sensing: std::sync::Arc::new(sensing.clone()), run_index: 0 }),
            ..SimConfig::default()
        };
        let road = Road::profile(heights.clone()).unwrap();
        let tr = simulate(&car, &act, &Controller::MasterSlave(params), &road, &cfg).unwrap().trajectory.unwrap();
        let spec = ObserverSpec {
            ad: &sensing.ad,
            bd: &sensing.bd,
            c: &sensing.c,
            d: &sensing.d,
            l: &sensing.l,
            k: &k,
            delay_samples: d,
            x_pred0: &sensing.x_pred0,
        };
        let mut rig = ObserverMaster::new(&spec).unwrap();
        let mut p = Plant::new(&car, &act, Drive::Slave { params, period_steps: every }, dt, [0.0; 6]).unwrap();
        let mut inputs = PlantInputs::default();
        for step in 0..n {
            inputs.road_height = heights[step];
            inputs.road_velocity = (heights[step + 1] - heights[step]) / dt;
            p.set_inputs(inputs).unwrap();
            if step % every == 0 {
                let o = p.outputs();
                let y = [o.x[0], o.body_acc, o.wheel_acc, o.load_pressure];
                let range = auth.then_some((o.flow_lo, o.flow_hi));
                let prev = rig.held();
                let u = rig.step_in(&y, range, Some(o.delivered_flow)).unwrap();
                let j = step / every;
                assert_eq!(u.to_bits(), tr.u_master[j].to_bits(), "d {d} sample {j}");
                assert_eq!(tr.delivered[j].to_bits(), o.delivered_flow.to_bits(), "d {d} sample {j}");
                (inputs.demand, inputs.demand_next) =
                    if d == 0 { (prev, rig.held()) } else { (rig.held(), rig.held_next()) };
                p.set_inputs(inputs).unwrap();
            }
            p.advance(1).unwrap();
        }
        for (a, b) in p.outputs().x.iter().zip(&tr.states[6 * n..6 * n + 6]) {
            assert_eq!(a.to_bits(), b.to_bits(), "d {d}: {:?} vs {:?}", p.outputs().x, &tr.states[6 * n..]);
        }
        assert!(tr.states[6 * n].abs() > 1e-6, "the road moved the car");
    }

    #[test]
    fn bad_inputs_name_the_field_and_keep_the_state() {
        let mut p = Plant::new(&Car::default(), &Actuator::default(), Drive::Valve, 1e-4, [0.0; 6]).unwrap();
        let e = p.set_inputs(PlantInputs { road_velocity: f64::NAN, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("road_velocity"), "{e}");
        assert_eq!(p.inputs(), PlantInputs::default());
        let e = Plant::new(&Car::default(), &Actuator::default(), Drive::Valve, -1.0, [0.0; 6]).unwrap_err();
        assert!(e.to_string().contains("dt"), "{e}");
        let drive = Drive::Slave { params: SlaveParams::with_gain([0.0; 5]), period_steps: 0 };
        let e = Plant::new(&Car::default(), &Actuator::default(), drive, 1e-4, [0.0; 6]).unwrap_err();
        assert!(e.to_string().contains("period_steps"), "{e}");
        assert_eq!(p.steps_in(1e-3), Some(10));
        assert_eq!(p.steps_in(0.0), None);
        assert_eq!(p.steps_in(1.5e-4), None);
        assert_eq!(p.steps_in(f64::NAN), None);
    }

    #[test]
    fn a_runaway_command_is_an_error_not_a_panic() {
        let mut p = Plant::new(&Car::default(), &Actuator::default(), Drive::Valve, 1e-3, [0.0; 6]).unwrap();
        p.set_inputs(PlantInputs { valve_command: 1e300, ..Default::default() }).unwrap();
        let e = p.advance(10).unwrap_err();
        assert!(e.to_string().contains("diverged"), "{e}");
        assert!(p.outputs().x.iter().all(|v| v.is_finite()));
    }
}
