//! The only file that knows Python. It converts the Python parameter objects
//! (the frozen dataclasses `QuarterCar`, `HydraulicActuator`, `MasterSlave`,
//! read by attribute name) into the core's structs, releases the GIL around
//! the work, and maps core errors to `ValueError` and any panic to
//! `RuntimeError` (a bug). No physics here.
//!
//! Ctrl-C (docs/reliability.md, "Interrupts"): Python runs signal handlers only on its main
//! thread, and only when it asks (`check_signals`); rayon's threads never can.
//! So a long `simulate` / `simulate_batch` runs on a worker thread while the
//! calling thread waits with the GIL released and, every `POLL`, takes the GIL
//! back for one `check_signals`. When that raises (KeyboardInterrupt), it sets
//! the core's `Cancel` flag, waits for the work to stop (the core polls the
//! flag every road block, microseconds) and returns the error: nothing partial.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::batch::{simulate_batch_cancellable, BatchConfig, BatchRow, CtrlKind, Lanes, RoadSpec};
use crate::cancel::Cancel;
use crate::delay::delay_steps;
use crate::error::CoreError;
use crate::estimator::MAX_SENSORS;
use crate::faults::{Fault, FaultKind};
use crate::iso2631::WkFilter;
use crate::iso8608::{Iso8608, RoadClass};
use crate::limits;
use crate::metrics::Metrics;
use crate::monitor::{Monitor, MonitorSpec};
use crate::params::{Actuator, Car, Gain, SlaveParams, State};
use crate::preview::Preview;
use crate::road::Road;
use crate::sensing::{Sensing, SensingRun, Signal};
use crate::sim::{simulate_cancellable, Controller, SimConfig, Trajectory};

// ------------------------------------------------------------ parameter structs

/// `suspension.QuarterCar`, by attribute.
#[derive(FromPyObject)]
struct CarArg {
    ms: f64,
    mu: f64,
    ks: f64,
    kt: f64,
    cs: f64,
    ct: f64,
    g: f64,
}

impl From<CarArg> for Car {
    fn from(c: CarArg) -> Car {
        Car { ms: c.ms, mu: c.mu, ks: c.ks, kt: c.kt, cs: c.cs, ct: c.ct, g: c.g }
    }
}

/// `suspension.HydraulicActuator`, by attribute (`xv_max = None`: no travel limit).
#[derive(FromPyObject)]
struct ActuatorArg {
    ps: f64,
    area: f64,
    eta: f64,
    alpha: f64,
    beta: f64,
    sigma: f64,
    tau: f64,
    xv_max: Option<f64>,
    w0_floor: f64,
}

impl From<ActuatorArg> for Actuator {
    fn from(a: ActuatorArg) -> Actuator {
        Actuator {
            ps: a.ps,
            area: a.area,
            eta: a.eta,
            alpha: a.alpha,
            beta: a.beta,
            sigma: a.sigma,
            tau: a.tau,
            xv_max: a.xv_max.unwrap_or(f64::INFINITY),
            w0_floor: a.w0_floor,
        }
    }
}

/// `suspension.MasterSlave`, by attribute: the gain K, the slave's constants and its authority option.
#[derive(FromPyObject)]
struct SlaveArg {
    #[pyo3(attribute("K"))]
    k: Vec<f64>,
    h1: f64,
    gamma_tau: f64,
    tau_hat0: f64,
    tau_bounds: (f64, f64),
    /// The authority-aware slave (docs/model.md sec. 6.4) and its valve travel [m];
    /// an object without them runs the seed's law.
    #[pyo3(default)]
    authority: bool,
    #[pyo3(default = crate::params::DEFAULT_SLAVE_XV_MAX)]
    xv_max: f64,
}

impl SlaveArg {
    fn params(&self) -> Result<SlaveParams, CoreError> {
        Ok(SlaveParams {
            k: gain_from(&self.k)?,
            h1: self.h1,
            gamma_tau: self.gamma_tau,
            tau_hat0: self.tau_hat0,
            tau_min: self.tau_bounds.0,
            tau_max: self.tau_bounds.1,
            authority: self.authority,
            xv_max: self.xv_max,
        })
    }
}

/// `RigController.core_sensing(dt)`, by attribute: the sensors, the filter and the
/// sampling of the sampled observer-based master (rust/sensing.rs).
#[derive(FromPyObject)]
struct SensingArg {
    /// Codes of the signals (the order of `suspension.sensors.SIGNALS`).
    signals: Vec<i64>,
    ad: Vec<f64>,
    bd: Vec<f64>,
    c: Vec<f64>,
    d: Vec<f64>,
    l: Vec<f64>,
    x_pred0: Vec<f64>,
    delay_samples: usize,
    steps_per_sample: usize,
    rms: Vec<f64>,
    bias: Vec<f64>,
    seed: u64,
    #[pyo3(default)]
    piston_velocity: bool,
    #[pyo3(default)]
    valve_flow: bool,
    /// (channel, kind code, at_lo, at_hi, size) per fault (rust/faults.rs).
    #[pyo3(default)]
    faults: Vec<(usize, i64, f64, f64, f64)>,
    #[pyo3(default)]
    monitor: Option<MonitorArg>,
}

/// `FaultMonitor.core_monitor(sensors)`, by attribute (rust/monitor.rs).
#[derive(FromPyObject, Clone)]
struct MonitorArg {
    floor: Vec<f64>,
    spike: f64,
    drift: f64,
    mean_time: f64,
    scale_time: f64,
    frozen: usize,
    missing: usize,
    arm_time: f64,
    travel_channel: Option<usize>,
    travel: f64,
    travel_window: f64,
}

impl MonitorArg {
    fn spec(self) -> MonitorSpec {
        MonitorSpec {
            floor: self.floor,
            spike: self.spike,
            drift: self.drift,
            mean_time: self.mean_time,
            scale_time: self.scale_time,
            frozen: self.frozen,
            missing: self.missing,
            arm_time: self.arm_time,
            travel_channel: self.travel_channel,
            travel: self.travel,
            travel_window: self.travel_window,
        }
    }
}

impl SensingArg {
    fn sensing(self) -> Result<Sensing, CoreError> {
        Ok(Sensing {
            signals: self.signals.into_iter().map(Signal::from_code).collect::<Result<_, _>>()?,
            ad: self.ad,
            bd: self.bd,
            c: self.c,
            d: self.d,
            l: self.l,
            x_pred0: self.x_pred0,
            delay_samples: self.delay_samples,
            steps_per_sample: self.steps_per_sample,
            rms: self.rms,
            bias: self.bias,
            seed: self.seed,
            piston_velocity: self.piston_velocity,
            valve_flow: self.valve_flow,
            faults: self
                .faults
                .into_iter()
                .map(|(channel, kind, lo, hi, size)| {
                    Ok(Fault { channel, kind: FaultKind::from_code(kind)?, at: (lo, hi), size })
                })
                .collect::<Result<_, CoreError>>()?,
            monitor: self.monitor.map(MonitorArg::spec),
        })
    }
}

fn gain_from(g: &[f64]) -> Result<Gain, CoreError> {
    if g.len() != 5 {
        return Err(CoreError::invalid("K", format!("array of length {}", g.len()), "must have 5 entries (x1..x5)"));
    }
    Ok(Gain::from_column_slice(g))
}

/// What drives the valve: one enum for `simulate` and `simulate_batch`.
#[pyclass(eq, eq_int, frozen, from_py_object, module = "suspension._core", rename_all = "SCREAMING_SNAKE_CASE")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ControllerKind {
    /// A conventional suspension: no actuator at all.
    Passive = 0,
    /// u = 0 throughout (the seed's "open-loop" case).
    ClosedValve = 1,
    /// The master-slave law (needs `slave`).
    MasterSlave = 2,
    /// A prescribed valve input, one sample per step (`simulate` only; needs `valve`).
    ValveCommand = 3,
}

impl ControllerKind {
    fn from_code(code: i64) -> Result<ControllerKind, CoreError> {
        Ok(match code {
            0 => ControllerKind::Passive,
            1 => ControllerKind::ClosedValve,
            2 => ControllerKind::MasterSlave,
            3 => ControllerKind::ValveCommand,
            k => return Err(CoreError::invalid("controller kind", k, "must be a ControllerKind value (0..=3)")),
        })
    }
}

/// The road: one enum for `simulate` and `simulate_batch`. Its parameters
/// (`road_params`, three per road) are, by kind: BUMP (height [m], frequency
/// [Hz], start [s]); SINE (amplitude [m], frequency [Hz], phase [rad]);
/// PROFILE (index into `profiles` for a batch row; unused by `simulate`,
/// which takes `profile`); ISO8608 (class 0..7 = A..H, speed [m/s], cut-off
/// [cycles/m]); FLAT (none).
#[pyclass(eq, eq_int, frozen, from_py_object, module = "suspension._core", rename_all = "SCREAMING_SNAKE_CASE")]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RoadKind {
    Flat = 0,
    Bump = 1,
    Sine = 2,
    Profile = 3,
    Iso8608 = 4,
}

impl RoadKind {
    fn from_code(code: i64) -> Result<RoadKind, CoreError> {
        Ok(match code {
            0 => RoadKind::Flat,
            1 => RoadKind::Bump,
            2 => RoadKind::Sine,
            3 => RoadKind::Profile,
            4 => RoadKind::Iso8608,
            k => return Err(CoreError::invalid("road kind", k, "must be a RoadKind value (0..=4)")),
        })
    }
}

fn road_class(c: f64) -> Result<RoadClass, CoreError> {
    if !((0.0..=7.0).contains(&c) && c.fract() == 0.0) {
        return Err(CoreError::invalid("road class", c, "must be 0..7 (ISO 8608 A..H)"));
    }
    Ok(RoadClass::ALL[c as usize])
}

fn need(params: &[f64], n: usize, kind: RoadKind) -> Result<(), CoreError> {
    if params.len() == n {
        Ok(())
    } else {
        Err(CoreError::invalid(
            "road_params",
            format!("{params:?}"),
            format!("must have {n} values for a {kind:?} road"),
        ))
    }
}

// -------------------------------------------------------------------- plumbing

fn value_error(e: CoreError) -> PyErr {
    match e {
        CoreError::Interrupted => PyKeyboardInterrupt::new_err("interrupted"),
        e => PyValueError::new_err(e.to_string()),
    }
}

/// The outcome of the work: its value, its error, or the panic that ended it.
type Outcome<T> = std::thread::Result<Result<T, CoreError>>;

fn outcome<T>(out: Outcome<T>) -> PyResult<T> {
    match out {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(value_error(e)),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!("internal error in the suspension core (please report): {msg}")))
        }
    }
}

/// Run `f` without the GIL; a panic inside becomes a RuntimeError, never a PanicException.
fn detached<T: Send, F: FnOnce() -> Result<T, CoreError> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
    outcome(py.detach(|| catch_unwind(AssertUnwindSafe(f))))
}

/// How often the waiting thread runs Python's signal handlers.
const POLL: Duration = Duration::from_millis(50);

/// Work below this many (trajectory-)steps (a few ms to ~40 ms) runs on the
/// calling thread, uninterruptible: a worker thread would cost more than it.
const INTERRUPTIBLE_STEPS: u64 = 1_000_000;

/// Stack of the worker thread: that of a main thread (the lane kernel's frames
/// hold a few tens of KB of lane arrays; the default 2 MiB would do).
const WORKER_STACK: usize = 8 << 20;

/// [`detached`], interruptible by Ctrl-C (module docs): `f` runs on a worker
/// thread with a `Cancel` flag, and this thread runs `check_signals` every
/// `POLL` with the GIL taken back only for it. A signal handler's exception
/// (KeyboardInterrupt) cancels the work, which is waited for and dropped, and
/// is returned. `steps` (the work's size) below `INTERRUPTIBLE_STEPS`: no thread.
fn interruptible<T: Send, F: FnOnce(&Cancel) -> Result<T, CoreError> + Send>(
    py: Python<'_>,
    steps: u64,
    f: F,
) -> PyResult<T> {
    interruptible_with_progress(py, steps, None, f)
}

/// [`interruptible`], and at every poll `progress(steps_done)` is called (a
/// single run's driver counts its steps in the flag; rust/cancel.rs). An
/// exception it raises stops the work like a Ctrl-C.
fn interruptible_with_progress<T: Send, F: FnOnce(&Cancel) -> Result<T, CoreError> + Send>(
    py: Python<'_>,
    steps: u64,
    progress: Option<&Bound<'_, PyAny>>,
    f: F,
) -> PyResult<T> {
    if steps < INTERRUPTIBLE_STEPS {
        return detached(py, || f(Cancel::never()));
    }
    let cancel = if progress.is_some() { Cancel::tracking() } else { Cancel::new() };
    let (tx, rx) = mpsc::sync_channel::<Outcome<T>>(1);
    std::thread::scope(|s| {
        let c = &cancel;
        let worker = std::thread::Builder::new().name("suspension-core".into()).stack_size(WORKER_STACK);
        // Nothing that fails here can leave the worker running: a failed spawn runs nothing.
        worker
            .spawn_scoped(s, move || {
                let _ = tx.send(catch_unwind(AssertUnwindSafe(|| f(c))));
            })
            .map_err(|e| PyRuntimeError::new_err(format!("could not start the core's worker thread: {e}")))?;
        let mut rx = rx;
        loop {
            // The Receiver goes into the GIL-free closure and comes back (it is Send, not Sync).
            let (back, got) = py.detach(move || {
                let got = rx.recv_timeout(POLL);
                (rx, got)
            });
            rx = back;
            match got {
                Ok(out) => return outcome(out),
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err("the core's worker thread ended without a result"))
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            if let Err(e) = py.check_signals().and_then(|_| match progress {
                Some(cb) => cb.call1((cancel.done(),)).map(|_| ()),
                None => Ok(()),
            }) {
                cancel.cancel();
                // The work stops at its next poll; wait for it without the GIL, drop what it returns.
                let _ = py.detach(move || rx.recv());
                return Err(e);
            }
        }
    })
}

fn to_vec(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vec<f64>> {
    let v = a.as_slice().map(|s| s.to_vec()).unwrap_or_else(|_| a.as_array().to_vec());
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("{name}[{i}] must be finite, got {}", v[i])));
    }
    Ok(v)
}

fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("peak_acc", m.peak_acc)?;
    d.set_item("rms_acc", m.rms_acc)?;
    d.set_item("wk_rms", m.wk_rms)?;
    d.set_item("max_deflection", m.max_deflection)?;
    d.set_item("max_deflection_ratio", m.max_deflection_ratio)?;
    d.set_item("max_tire_ratio", m.max_tire_ratio)?;
    d.set_item("max_force", m.max_force)?;
    d.set_item("max_force_ratio", m.max_force_ratio)?;
    d.set_item("max_valve", m.max_valve)?;
    d.set_item("rms_tracking", m.rms_tracking)?;
    d.set_item("final_tau_hat", m.final_tau_hat)?;
    d.set_item("w0_floor_steps", m.w0_floor_steps)?;
    d.set_item("diverged_at", m.diverged_at)?;
    d.set_item("bypass_at", m.bypass_at)?;
    d.set_item("samples", m.samples)?;
    Ok(d)
}

fn trajectory_dict<'py>(
    py: Python<'py>,
    tr: Trajectory,
    signals: Option<usize>,
    d: &Bound<'py, PyDict>,
) -> PyResult<()> {
    let m = tr.t.len();
    d.set_item("states", PyArray1::from_vec(py, tr.states).reshape([m, 6])?)?;
    d.set_item("t", PyArray1::from_vec(py, tr.t))?;
    d.set_item("u", PyArray1::from_vec(py, tr.u))?;
    d.set_item("u_desired", PyArray1::from_vec(py, tr.u_desired))?;
    d.set_item("force", PyArray1::from_vec(py, tr.force))?;
    d.set_item("tau_hat", PyArray1::from_vec(py, tr.tau_hat))?;
    d.set_item("body_acc", PyArray1::from_vec(py, tr.body_acc))?;
    d.set_item("error", PyArray1::from_vec(py, tr.error))?;
    d.set_item("road", PyArray1::from_vec(py, tr.road))?;
    if let Some(m) = signals {
        let n = tr.u_master.len();
        d.set_item("y", PyArray1::from_vec(py, tr.y).reshape([n, m])?)?;
        d.set_item("u_master", PyArray1::from_vec(py, tr.u_master))?;
        if !tr.flow_range.is_empty() {
            d.set_item("flow_range", PyArray1::from_vec(py, tr.flow_range).reshape([n, 2])?)?;
        }
        if !tr.delivered.is_empty() {
            d.set_item("delivered", PyArray1::from_vec(py, tr.delivered))?;
        }
    }
    Ok(())
}

// ------------------------------------------------------------------- functions

/// The preview of `simulate` and `simulate_batch` from its gains and (period steps, ω_c, noise,
/// offset, shift steps, first lost point); the seed and run index of its noise.
fn preview_of(
    gains: Option<PyReadonlyArray1<'_, f64>>,
    args: Option<(usize, f64, f64, f64, i64, u64)>,
    seed: u64,
    run_index: u64,
) -> PyResult<Option<Preview>> {
    match (gains, args) {
        (Some(g), Some((period_steps, cutoff_rate, noise, offset, shift_steps, lost_point))) => Ok(Some(Preview {
            gains: to_vec("preview gains", &g)?,
            period_steps,
            cutoff_rate,
            noise,
            offset,
            shift_steps,
            lost_point,
            seed,
            run_index,
        })),
        (None, None) => Ok(None),
        _ => Err(PyValueError::new_err("preview_gains and preview go together")),
    }
}

/// One closed-loop run; see `suspension.simulate` for the documented API.
#[pyfunction]
#[pyo3(signature = (car, actuator, controller, *, road, road_params, profile=None, seed=0, run_index=0,
                    slave=None, valve=None, dt, n_steps, delay, decimate=1, zmax=0.08, force_limit=1500.0,
                    x0=None, record=true, progress=None, sensing=None, preview_gains=None, preview=None))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    car: CarArg,
    actuator: ActuatorArg,
    controller: ControllerKind,
    road: RoadKind,
    road_params: Vec<f64>,
    profile: Option<PyReadonlyArray1<'py, f64>>,
    seed: u64,
    run_index: u64,
    slave: Option<SlaveArg>,
    valve: Option<PyReadonlyArray1<'py, f64>>,
    dt: f64,
    n_steps: usize,
    delay: f64,
    decimate: usize,
    zmax: f64,
    force_limit: f64,
    x0: Option<[f64; 6]>,
    record: bool,
    progress: Option<Bound<'py, PyAny>>,
    sensing: Option<SensingArg>,
    preview_gains: Option<PyReadonlyArray1<'py, f64>>,
    preview: Option<(usize, f64, f64, f64, i64, u64)>,
) -> PyResult<Bound<'py, PyDict>> {
    let signals = sensing.as_ref().map(|s| s.signals.len());
    // Copy everything out of Python objects before the GIL is released.
    let profile = profile.map(|a| to_vec("profile", &a)).transpose()?;
    let preview = preview_of(preview_gains, preview, seed, run_index)?;
    let valve = valve.map(|a| to_vec("valve command", &a)).transpose()?;
    let (car, act) = (Car::from(car), Actuator::from(actuator));
    let out = interruptible_with_progress(py, n_steps as u64, progress.as_ref(), move |cancel| {
        crate::error::positive("dt", dt)?;
        let road = match road {
            RoadKind::Flat => Road::Flat,
            RoadKind::Bump => {
                need(&road_params, 3, road)?;
                Road::bump(road_params[0], road_params[1], road_params[2])?
            }
            RoadKind::Sine => {
                need(&road_params, 3, road)?;
                Road::sine(road_params[0], road_params[1], road_params[2])?
            }
            RoadKind::Profile => Road::profile(
                profile.ok_or_else(|| CoreError::invalid("profile", "None", "is required for a profile road"))?,
            )?,
            RoadKind::Iso8608 => {
                need(&road_params, 3, road)?;
                // Streamed as the run goes (O(1) memory); the bits of iso8608_profile's heights.
                let g = Iso8608::new(road_class(road_params[0])?, road_params[1], road_params[2])?;
                Road::iso8608_run(g, seed, run_index)
            }
        };
        let ctrl = match controller {
            ControllerKind::Passive => Controller::Passive,
            ControllerKind::ClosedValve => Controller::ClosedValve,
            ControllerKind::ValveCommand => {
                Controller::Valve(valve.ok_or_else(|| CoreError::invalid("valve", "None", "is required"))?)
            }
            ControllerKind::MasterSlave => Controller::MasterSlave(
                slave.ok_or_else(|| CoreError::invalid("slave", "None", "is required"))?.params()?,
            ),
        };
        let cfg = SimConfig {
            dt,
            n_steps,
            delay_steps: delay_steps(delay, dt)?,
            decimate,
            record,
            zmax,
            force_limit,
            x0: State::from_column_slice(&x0.unwrap_or([0.0; 6])),
            sensing: match sensing {
                Some(s) => Some(SensingRun { sensing: Arc::new(s.sensing()?), run_index }),
                None => None,
            },
            preview,
        };
        simulate_cancellable(&car, &act, &ctrl, &road, &cfg, cancel)
    })?;
    let res = PyDict::new(py);
    res.set_item("metrics", metrics_dict(py, &out.metrics)?)?;
    res.set_item("alarm", out.alarm.map(|a| (a.time, a.channel, a.test.name())))?;
    res.set_item("fault_onsets", out.fault_onsets)?;
    if let Some(tr) = out.trajectory {
        trajectory_dict(py, tr, signals, &res)?;
    }
    Ok(res)
}

/// ISO 8608 profile heights [m] at t_k = k dt (rust/iso8608.rs).
#[pyfunction]
#[pyo3(signature = (road_class, speed, dt, n, seed, run_index=0, cutoff=0.01))]
#[allow(clippy::too_many_arguments)]
fn iso8608_profile<'py>(
    py: Python<'py>,
    road_class: &str,
    speed: f64,
    dt: f64,
    n: usize,
    seed: u64,
    run_index: u64,
    cutoff: f64,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let class = road_class.to_owned();
    let v = detached(py, move || {
        let road = Iso8608::new(RoadClass::from_letter(&class)?, speed, cutoff)?;
        road.generate_run(dt, n, seed, run_index)
    })?;
    Ok(PyArray1::from_vec(py, v))
}

/// One model variable of an FMU (rust/fmu.rs `Var`): name, value reference, type
/// ("Real" or "Boolean"), causality, variability, start (None for outputs), unit, description.
type FmuVar = (String, u32, &'static str, &'static str, &'static str, Option<f64>, &'static str, String);

/// The GUID and the variables of the FMU of this `fmu.json` text and the texts of the files
/// it names (`files`: name to text), all checked as the FMU's binary checks them (rust/fmu.rs).
#[pyfunction]
fn fmu_description(
    py: Python<'_>,
    fmu_json: &str,
    files: std::collections::HashMap<String, String>,
) -> PyResult<(String, Vec<FmuVar>)> {
    let fmu_json = fmu_json.to_owned();
    detached(py, move || {
        let read = |name: &str| {
            files.get(name).cloned().ok_or_else(|| CoreError::invalid("files", name, "is not among the FMU's files"))
        };
        let (cfg, guid) = crate::fmu::Config::from_files(&fmu_json, &read)?;
        let vars = cfg
            .variables()
            .into_iter()
            .map(|v| {
                let ty = if v.ty == crate::fmu::VarType::Real { "Real" } else { "Boolean" };
                (v.name, v.vr, ty, v.causality, v.variability, v.start, v.unit, v.description)
            })
            .collect();
        Ok((guid, vars))
    })
}

/// ISO 2631-1 Wk-weighted acceleration, sample by sample (rust/iso2631.rs).
#[pyfunction]
fn wk_filter<'py>(py: Python<'py>, acc: PyReadonlyArray1<'py, f64>, dt: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let a = to_vec("acc", &acc)?;
    let v = detached(py, move || {
        let mut f = WkFilter::new(dt)?;
        Ok(a.iter().map(|x| f.push(*x)).collect::<Vec<f64>>())
    })?;
    Ok(PyArray1::from_vec(py, v))
}

fn column<T: numpy::Element + Copy>(name: &str, a: &PyReadonlyArray1<'_, T>, n: usize) -> PyResult<Vec<T>> {
    let v = a.as_slice().map(|s| s.to_vec()).unwrap_or_else(|_| a.as_array().to_vec());
    if v.len() != n {
        return Err(PyValueError::new_err(format!("{name} has {} rows, expected {n} (the length of ms)", v.len())));
    }
    Ok(v)
}

fn table(name: &str, a: &PyReadonlyArray2<'_, f64>, n: usize, m: usize) -> PyResult<Vec<f64>> {
    let arr = a.as_array();
    let shape = arr.shape();
    if shape != [n, m] {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n}, {m}), got {shape:?}")));
    }
    Ok(arr.iter().copied().collect())
}

/// The named per-row columns of a batch (one entry per run).
struct Columns {
    ms: Vec<f64>,
    mu: Vec<f64>,
    tau: Vec<f64>,
    delay: Vec<f64>,
    controller: Vec<i64>,
    h1: Vec<f64>,
    gamma_tau: Vec<f64>,
    tau_hat0: Vec<f64>,
    road: Vec<i64>,
    road_params: Vec<f64>,
    road_seed: Vec<u64>,
    run_index: Vec<u64>,
}

fn row_err(i: usize) -> impl Fn(CoreError) -> CoreError {
    move |e| match e {
        CoreError::InvalidParameter { name, value, reason } => {
            CoreError::InvalidParameter { name: format!("row {i}: {name}"), value, reason }
        }
        other => other,
    }
}

fn batch_rows(c: &Columns, base: Option<&SlaveParams>) -> Result<Vec<BatchRow>, CoreError> {
    let n = c.ms.len();
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let err = row_err(i);
        let rp = &c.road_params[3 * i..3 * i + 3];
        let kind = RoadKind::from_code(c.road[i]).map_err(&err)?;
        let road = match kind {
            RoadKind::Flat => RoadSpec::Flat,
            RoadKind::Bump => RoadSpec::Bump { height: rp[0], freq: rp[1], t0: rp[2] },
            RoadKind::Sine => RoadSpec::Sine { amplitude: rp[0], freq: rp[1], phase: rp[2] },
            RoadKind::Profile => {
                if !(rp[0] >= 0.0 && rp[0].fract() == 0.0) {
                    return Err(err(CoreError::invalid("profile index", rp[0], "must be a whole number >= 0")));
                }
                RoadSpec::Profile(rp[0] as usize)
            }
            RoadKind::Iso8608 => RoadSpec::Iso8608 {
                class: road_class(rp[0]).map_err(&err)?,
                speed: rp[1],
                cutoff: rp[2],
                seed: c.road_seed[i],
            },
        };
        let ctrl = match ControllerKind::from_code(c.controller[i]).map_err(&err)? {
            ControllerKind::Passive => CtrlKind::Passive,
            ControllerKind::ClosedValve => CtrlKind::ClosedValve,
            ControllerKind::MasterSlave => CtrlKind::MasterSlave,
            ControllerKind::ValveCommand => {
                return Err(err(CoreError::invalid("controller kind", "VALVE_COMMAND", "is not supported in a batch")))
            }
        };
        let slave = match (ctrl, base) {
            (CtrlKind::MasterSlave, None) => {
                return Err(err(CoreError::invalid("slave", "None", "is required for a master-slave row")))
            }
            (_, Some(p)) => SlaveParams { h1: c.h1[i], gamma_tau: c.gamma_tau[i], tau_hat0: c.tau_hat0[i], ..*p },
            (_, None) => SlaveParams {
                k: Gain::zeros(),
                h1: 1.0,
                gamma_tau: 0.0,
                tau_hat0: 1.0,
                tau_min: 1.0,
                tau_max: 1.0,
                authority: false,
                xv_max: 1.0,
            },
        };
        rows.push(BatchRow {
            ms: c.ms[i],
            mu: c.mu[i],
            tau: c.tau[i],
            delay: c.delay[i],
            road,
            ctrl,
            slave,
            run_index: c.run_index[i],
        });
    }
    Ok(rows)
}

/// Many runs in parallel (rust/batch.rs): one row per run, per-run metrics
/// only. Per-row columns: ms, mu [kg], tau (true valve time constant) [s],
/// delay [s], controller (ControllerKind values), h1, gamma_tau, tau_hat0
/// (the slave's, used on master-slave rows; K and tau_bounds come from
/// `slave`), road (RoadKind values) with `road_params` (n, 3) as documented
/// on RoadKind, road_seed and run_index (the ISO 8608 generator of the row).
/// lanes: None = the SIMD lane kernel at its default width, 1 = one run at a
/// time, else the group width.
#[pyfunction]
#[pyo3(signature = (car, actuator, slave=None, *, ms, mu, tau, delay, controller, h1, gamma_tau, tau_hat0, road,
                    road_params, road_seed, run_index, profiles=None, dt, n_steps, zmax=0.08, force_limit=1500.0,
                    x0=None, threads=None, lanes=None, sensing=None, preview_gains=None, preview=None,
                    preview_seed=0))]
#[allow(clippy::too_many_arguments)]
fn simulate_batch<'py>(
    py: Python<'py>,
    car: CarArg,
    actuator: ActuatorArg,
    slave: Option<SlaveArg>,
    ms: PyReadonlyArray1<'py, f64>,
    mu: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    delay: PyReadonlyArray1<'py, f64>,
    controller: PyReadonlyArray1<'py, i64>,
    h1: PyReadonlyArray1<'py, f64>,
    gamma_tau: PyReadonlyArray1<'py, f64>,
    tau_hat0: PyReadonlyArray1<'py, f64>,
    road: PyReadonlyArray1<'py, i64>,
    road_params: PyReadonlyArray2<'py, f64>,
    road_seed: PyReadonlyArray1<'py, u64>,
    run_index: PyReadonlyArray1<'py, u64>,
    profiles: Option<Vec<PyReadonlyArray1<'py, f64>>>,
    dt: f64,
    n_steps: usize,
    zmax: f64,
    force_limit: f64,
    x0: Option<[f64; 6]>,
    threads: Option<usize>,
    lanes: Option<usize>,
    sensing: Option<SensingArg>,
    preview_gains: Option<PyReadonlyArray1<'py, f64>>,
    preview: Option<(usize, f64, f64, f64, i64, u64)>,
    preview_seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let preview = preview_of(preview_gains, preview, preview_seed, 0)?;
    let n = ms.len()?;
    let cols = Columns {
        ms: column("ms", &ms, n)?,
        mu: column("mu", &mu, n)?,
        tau: column("tau", &tau, n)?,
        delay: column("delay", &delay, n)?,
        controller: column("controller", &controller, n)?,
        h1: column("h1", &h1, n)?,
        gamma_tau: column("gamma_tau", &gamma_tau, n)?,
        tau_hat0: column("tau_hat0", &tau_hat0, n)?,
        road: column("road", &road, n)?,
        road_params: table("road_params", &road_params, n, 3)?,
        road_seed: column("road_seed", &road_seed, n)?,
        run_index: column("run_index", &run_index, n)?,
    };
    let profiles = profiles
        .unwrap_or_default()
        .iter()
        .enumerate()
        .map(|(j, a)| to_vec(&format!("profiles[{j}]"), a))
        .collect::<PyResult<Vec<_>>>()?;
    let base = slave.map(|s| s.params()).transpose().map_err(value_error)?;
    let (car, act) = (Car::from(car), Actuator::from(actuator));
    let work = (n as u64).saturating_mul(n_steps as u64);
    let out = interruptible(py, work, move |cancel| {
        let profiles = profiles.into_iter().map(Road::profile).collect::<Result<Vec<_>, _>>()?;
        let rows = batch_rows(&cols, base.as_ref())?;
        let cfg = BatchConfig {
            car,
            actuator: act,
            dt,
            n_steps,
            zmax,
            force_limit,
            x0: State::from_column_slice(&x0.unwrap_or([0.0; 6])),
            sensing: sensing.map(|s| s.sensing().map(Arc::new)).transpose()?,
            preview,
        };
        let lanes = match lanes {
            None => Lanes::Auto,
            Some(1) => Lanes::Scalar,
            Some(w) => Lanes::Width(w),
        };
        simulate_batch_cancellable(&rows, &cfg, &profiles, threads, lanes, cancel)
    })?;
    let d = PyDict::new(py);
    macro_rules! col {
        ($($f:ident),*) => {$(
            d.set_item(stringify!($f), PyArray1::from_vec(py, out.iter().map(|m| m.$f).collect::<Vec<_>>()))?;
        )*};
    }
    col!(
        peak_acc,
        rms_acc,
        wk_rms,
        max_deflection,
        max_deflection_ratio,
        max_tire_ratio,
        max_force,
        max_force_ratio,
        max_valve,
        rms_tracking,
        final_tau_hat,
        w0_floor_steps,
        diverged_at,
        bypass_at,
        samples
    );
    Ok(d)
}

/// Test hook: provoke a panic inside the core to prove it never crosses as a PanicException.
#[pyfunction]
fn _panic_probe(py: Python<'_>) -> PyResult<()> {
    detached(py, || -> Result<(), CoreError> { panic!("deliberate panic probe") })
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_batch, m)?)?;
    m.add_function(wrap_pyfunction!(iso8608_profile, m)?)?;
    m.add_function(wrap_pyfunction!(wk_filter, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_probe, m)?)?;
    m.add_function(wrap_pyfunction!(fmu_description, m)?)?;
    m.add_class::<ControllerKind>()?;
    m.add_class::<RoadKind>()?;
    m.add("MAX_STEPS", limits::MAX_STEPS)?;
    m.add("MAX_RECORDED", limits::MAX_RECORDED)?;
    m.add("MAX_BATCH_STEPS", limits::MAX_BATCH_STEPS)?;
    m.add("MAX_DELAY_STEPS", limits::MAX_DELAY_STEPS)?;
    m.add("DIVERGENCE_BOUND", limits::DIVERGENCE_BOUND)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    add_rig(m)?;
    Ok(())
}

// ------------------------------------------------------- the test rig's controller

/// A 1-d float array (any contiguity) or a sequence of floats, as a Vec.
fn float_vec(name: &str, a: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    if let Ok(arr) = a.cast::<numpy::PyArray1<f64>>() {
        let r = arr.readonly();
        return Ok(r.as_slice().map(|s| s.to_vec()).unwrap_or_else(|_| r.as_array().to_vec()));
    }
    a.extract::<Vec<f64>>().map_err(|_| {
        PyValueError::new_err(format!(
            "{name} must be a 1-d sequence of floats, got {}",
            a.repr().map(|r| r.to_string()).unwrap_or_default()
        ))
    })
}

/// A 2-d float array, row-major (its shape is checked by the caller).
fn float_table(a: &PyReadonlyArray2<'_, f64>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

/// The observer-based master of a test rig (rust/estimator.rs): the steady-state
/// Kalman filter at the controller rate, the master u = K x̂ and its delay ring.
#[pyclass(module = "suspension._core")]
struct RigController {
    inner: crate::estimator::ObserverMaster,
}

#[pymethods]
impl RigController {
    #[new]
    #[pyo3(signature = (*, ad, bd, c, d, l, k, delay_samples, x_pred0=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        ad: PyReadonlyArray2<'_, f64>,
        bd: PyReadonlyArray1<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        d: PyReadonlyArray1<'_, f64>,
        l: PyReadonlyArray2<'_, f64>,
        k: PyReadonlyArray1<'_, f64>,
        delay_samples: usize,
        x_pred0: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<Self> {
        let shape = |name: &str, a: &PyReadonlyArray2<'_, f64>, r: usize, cols: usize| -> PyResult<()> {
            let s = a.as_array().shape().to_vec();
            if s != [r, cols] {
                return Err(PyValueError::new_err(format!("{name} must have shape ({r}, {cols}), got {s:?}")));
            }
            Ok(())
        };
        let m = d.as_array().len();
        shape("ad", &ad, 5, 5)?;
        shape("c", &c, m, 5)?;
        shape("l", &l, 5, m)?;
        let vec1 = |a: &PyReadonlyArray1<'_, f64>| a.as_array().to_vec();
        let x0 = x_pred0.as_ref().map(vec1).unwrap_or_else(|| vec![0.0; 5]);
        let (ad, c, l) = (float_table(&ad), float_table(&c), float_table(&l));
        let (bd, d, k) = (vec1(&bd), vec1(&d), vec1(&k));
        let spec = crate::estimator::ObserverSpec {
            ad: &ad,
            bd: &bd,
            c: &c,
            d: &d,
            l: &l,
            k: &k,
            delay_samples,
            x_pred0: &x0,
        };
        let inner = crate::estimator::ObserverMaster::new(&spec).map_err(value_error)?;
        Ok(RigController { inner })
    }

    /// One controller sample: y_k in (m floats), u_k = K x̂_k out (acts d samples later);
    /// `flow_range` (lo, hi): the valve's deliverable flow now, which the held demand
    /// the filter predicts with is clipped to (M35); `delivered`: the mean flow x6·w0
    /// the valve delivered over the last period, predicted with instead (M36).
    #[pyo3(signature = (y, flow_range=None, delivered=None))]
    fn step(&mut self, y: &Bound<'_, PyAny>, flow_range: Option<(f64, f64)>, delivered: Option<f64>) -> PyResult<f64> {
        if let Ok(arr) = y.cast::<numpy::PyArray1<f64>>() {
            let r = arr.readonly();
            if let Ok(s) = r.as_slice() {
                return self.inner.step_in(s, flow_range, delivered).map_err(value_error);
            }
        }
        let v = float_vec("y", y)?;
        self.inner.step_in(&v, flow_range, delivered).map_err(value_error)
    }

    /// The innovation of the last sample, y_k − C x̂⁻_k − D v (M25), m floats.
    #[getter]
    fn innovation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.innovation())
    }

    /// v_{k+1} = u_{k-d+1}: the other end of the slave's reference ramp (M33).
    #[getter]
    fn held_next(&self) -> f64 {
        self.inner.held_next()
    }

    /// Back to the initial state (x̂⁻ = x_pred0, the ring of past outputs zero).
    fn reset(&mut self) {
        self.inner.reset();
    }

    #[getter]
    fn x_hat<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.x_hat())
    }

    #[getter]
    fn x_pred<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.x_pred())
    }

    #[getter]
    fn held(&self) -> f64 {
        self.inner.held()
    }

    #[getter]
    fn samples(&self) -> u64 {
        self.inner.samples()
    }

    #[getter]
    fn sensors(&self) -> usize {
        self.inner.sensors()
    }

    #[getter]
    fn delay_samples(&self) -> usize {
        self.inner.delay_samples()
    }
}

/// The sensor-fault monitor of a rig controller (rust/monitor.rs, M39).
#[pyclass(module = "suspension._core")]
struct FaultMonitor {
    inner: Monitor,
    m: usize,
}

#[pymethods]
impl FaultMonitor {
    #[new]
    #[pyo3(signature = (monitor, period))]
    fn new(monitor: MonitorArg, period: f64) -> PyResult<Self> {
        let spec = monitor.spec();
        let m = spec.floor.len();
        spec.validated(m).map_err(value_error)?;
        crate::error::positive("period", period).map_err(value_error)?;
        Ok(FaultMonitor { inner: Monitor::new(&spec, period), m })
    }

    /// One sample at `t` [s]: y, the innovation and the missing marks (m each), and
    /// whether the valve lacks authority (the innovation tests pause), the piston's
    /// travel since the last sample [m] (with a travel test); the alarm (time,
    /// channel, test) the first time a test fails, else None.
    #[pyo3(signature = (t, y, innovation, missing, saturated=false, travel=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn check(
        &mut self,
        t: f64,
        y: Vec<f64>,
        innovation: Vec<f64>,
        missing: Vec<bool>,
        saturated: bool,
        travel: f64,
    ) -> PyResult<Option<(f64, usize, &'static str)>> {
        let m = self.m;
        for (name, n) in [("y", y.len()), ("innovation", innovation.len()), ("missing", missing.len())] {
            if n != m {
                return Err(PyValueError::new_err(format!("{name} must have {m} values (one per signal), got {n}")));
            }
        }
        let (mut yy, mut nu, mut miss) = ([0.0; MAX_SENSORS], [0.0; MAX_SENSORS], [false; MAX_SENSORS]);
        yy[..m].copy_from_slice(&y);
        nu[..m].copy_from_slice(&innovation);
        miss[..m].copy_from_slice(&missing);
        Ok(self.inner.check(t, &yy, &nu, &miss, saturated, travel).map(|a| (a.time, a.channel, a.test.name())))
    }

    /// The latched alarm (time, channel, test), if any.
    #[getter]
    fn alarm(&self) -> Option<(f64, usize, &'static str)> {
        self.inner.alarm().map(|a| (a.time, a.channel, a.test.name()))
    }
}

/// Bias plus white Gaussian sensor noise, seeded per (seed, run index) (rust/sensors.rs).
#[pyclass(module = "suspension._core")]
struct SensorNoise {
    inner: crate::sensors::SensorNoise,
}

#[pymethods]
impl SensorNoise {
    #[new]
    #[pyo3(signature = (rms, bias, seed=0, run_index=0))]
    fn new(rms: &Bound<'_, PyAny>, bias: &Bound<'_, PyAny>, seed: u64, run_index: u64) -> PyResult<Self> {
        let (r, b) = (float_vec("rms", rms)?, float_vec("bias", bias)?);
        let inner = crate::sensors::SensorNoise::new(&r, &b, seed, run_index).map_err(value_error)?;
        Ok(SensorNoise { inner })
    }

    /// The next sample vector (m floats).
    fn next<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let s = self.inner.next_sample();
        PyArray1::from_slice(py, &s[..self.inner.signals()])
    }

    /// The next `n` samples as an (n, m) array.
    fn samples<'py>(&mut self, py: Python<'py>, n: usize) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        if n > limits::MAX_RECORDED {
            return Err(PyValueError::new_err(format!("n must be at most {}, got {n}", limits::MAX_RECORDED)));
        }
        let m = self.inner.signals();
        let v = self.inner.fill(n);
        let arr = PyArray1::from_vec(py, v);
        arr.reshape([n, m])
    }

    /// Back to the first sample of the run.
    fn reset(&mut self) {
        self.inner.reset();
    }

    #[getter]
    fn index(&self) -> u64 {
        self.inner.index()
    }

    #[getter]
    fn signals(&self) -> usize {
        self.inner.signals()
    }
}

/// Register the rig's classes (called from the module init).
fn add_rig(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RigController>()?;
    m.add_class::<SensorNoise>()?;
    m.add_class::<FaultMonitor>()?;
    Ok(())
}
