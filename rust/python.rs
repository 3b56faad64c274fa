//! The only file that knows Python: argument conversion, GIL release, and the
//! mapping of core errors (ValueError) and of any panic (RuntimeError, a bug)
//! to Python exceptions. No physics here.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::delay::delay_steps;
use crate::error::CoreError;
use crate::iso2631::WkFilter;
use crate::iso8608::{Iso8608, RoadClass};
use crate::metrics::Metrics;
use crate::params::{Actuator, Car};
use crate::plant::{Gain, State};
use crate::road::Road;
use crate::sim::{simulate as core_simulate, Controller, SimConfig, Trajectory};
use crate::slave::SlaveParams;

fn value_error(e: CoreError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Run `f` without the GIL; a panic inside becomes a RuntimeError, never a PanicException.
fn detached<T: Send, F: FnOnce() -> Result<T, CoreError> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
    let out = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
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

fn to_vec(name: &str, a: &PyReadonlyArray1<'_, f64>) -> PyResult<Vec<f64>> {
    let v = a.as_slice().map(|s| s.to_vec()).unwrap_or_else(|_| a.as_array().to_vec());
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!("{name}[{i}] must be finite, got {}", v[i])));
    }
    Ok(v)
}

fn car_from(c: [f64; 7]) -> Car {
    Car { ms: c[0], mu: c[1], ks: c[2], kt: c[3], cs: c[4], ct: c[5], g: c[6] }
}

fn actuator_from(a: [f64; 9]) -> Actuator {
    Actuator {
        ps: a[0],
        area: a[1],
        eta: a[2],
        alpha: a[3],
        beta: a[4],
        sigma: a[5],
        tau: a[6],
        xv_max: a[7],
        w0_floor: a[8],
    }
}

fn road_from(kind: &str, params: &[f64], profile: Option<Vec<f64>>) -> Result<Road, CoreError> {
    let need = |n: usize| {
        if params.len() == n {
            Ok(())
        } else {
            Err(CoreError::invalid("road_params", format!("{params:?}"), format!("must have {n} values for a {kind} road")))
        }
    };
    match kind {
        "flat" => Ok(Road::Flat),
        "bump" => {
            need(3)?;
            Road::bump(params[0], params[1], params[2])
        }
        "sine" => {
            need(3)?;
            Road::sine(params[0], params[1], params[2])
        }
        "profile" => Road::profile(profile.ok_or_else(|| CoreError::invalid("profile", "None", "is required for a profile road"))?),
        other => Err(CoreError::invalid("road kind", other, "must be one of flat, bump, sine, profile")),
    }
}

fn gain_from(g: &[f64]) -> Result<Gain, CoreError> {
    if g.len() != 5 {
        return Err(CoreError::invalid("K", format!("array of length {}", g.len()), "must have 5 entries (x1..x5)"));
    }
    Ok(Gain::from_column_slice(g))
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
    d.set_item("samples", m.samples)?;
    Ok(d)
}

fn trajectory_dict<'py>(py: Python<'py>, tr: Trajectory, d: &Bound<'py, PyDict>) -> PyResult<()> {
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
    Ok(())
}

/// One closed-loop run; see `suspension.simulate` for the documented API.
#[pyfunction]
#[pyo3(signature = (car, actuator, controller, *, road_kind, road_params, profile=None, valve=None, gain=None,
                    slave=None, dt, n_steps, delay, decimate=1, zmax=0.08, force_limit=1500.0, x0=None, record=true))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    car: [f64; 7],
    actuator: [f64; 9],
    controller: &str,
    road_kind: &str,
    road_params: Vec<f64>,
    profile: Option<PyReadonlyArray1<'py, f64>>,
    valve: Option<PyReadonlyArray1<'py, f64>>,
    gain: Option<PyReadonlyArray1<'py, f64>>,
    slave: Option<[f64; 5]>,
    dt: f64,
    n_steps: usize,
    delay: f64,
    decimate: usize,
    zmax: f64,
    force_limit: f64,
    x0: Option<[f64; 6]>,
    record: bool,
) -> PyResult<Bound<'py, PyDict>> {
    // Copy everything out of Python objects before the GIL is released.
    let profile = profile.map(|a| to_vec("profile", &a)).transpose()?;
    let valve = valve.map(|a| to_vec("valve command", &a)).transpose()?;
    let gain = gain.map(|a| to_vec("K", &a)).transpose()?;
    let controller = controller.to_owned();
    let road_kind = road_kind.to_owned();
    let out = detached(py, move || {
        crate::error::positive("dt", dt)?;
        let road = road_from(&road_kind, &road_params, profile)?;
        let ctrl = match controller.as_str() {
            "passive" => Controller::Passive,
            "valve" => Controller::Valve(valve.ok_or_else(|| CoreError::invalid("valve", "None", "is required"))?),
            "master_slave" => {
                let k = gain_from(&gain.ok_or_else(|| CoreError::invalid("K", "None", "is required"))?)?;
                let s = slave.ok_or_else(|| CoreError::invalid("slave", "None", "is required"))?;
                Controller::MasterSlave(SlaveParams { k, h1: s[0], gamma_tau: s[1], tau_hat0: s[2], tau_min: s[3], tau_max: s[4] })
            }
            other => return Err(CoreError::invalid("controller", other, "must be passive, valve or master_slave")),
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
        };
        core_simulate(&car_from(car), &actuator_from(actuator), &ctrl, &road, &cfg)
    })?;
    let d = metrics_dict(py, &out.metrics)?;
    let res = PyDict::new(py);
    res.set_item("metrics", d)?;
    if let Some(tr) = out.trajectory {
        trajectory_dict(py, tr, &res)?;
    }
    Ok(res)
}

/// ISO 8608 profile heights [m] at t_k = k dt (rust/iso8608.rs).
#[pyfunction]
#[pyo3(signature = (road_class, speed, dt, n, seed, run_index=0, cutoff=0.01))]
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

fn table(name: &str, a: &numpy::PyReadonlyArray2<'_, f64>, n: usize, m: usize) -> PyResult<Vec<f64>> {
    let arr = a.as_array();
    let shape = arr.shape();
    if shape != [n, m] {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n}, {m}), got {shape:?}")));
    }
    Ok(arr.iter().copied().collect())
}

/// Many runs in parallel (rust/batch.rs): one row per run, per-run metrics only.
/// controller: 0 passive, 1 closed valve, 2 master-slave; road_kind: 0 flat,
/// 1 bump (height, freq, t0), 2 sine (amplitude, freq, phase), 3 profile
/// (index into `profiles`), 4 ISO 8608 (class 0..7 = A..H, speed, cutoff),
/// parameters in the columns of road_params; slave columns are
/// (h1, gamma_tau, tau_hat0, tau_min, tau_max). lanes: None = the SIMD lane
/// kernel at its default width, 1 = one run at a time, else the group width.
#[pyfunction]
#[pyo3(signature = (car, actuator, *, ms, mu, tau, delay, controller, gain, slave, road_kind, road_params,
                    road_seed, run_index, profiles=None, dt, n_steps, zmax=0.08, force_limit=1500.0, x0=None,
                    threads=None, lanes=None))]
#[allow(clippy::too_many_arguments)]
fn simulate_batch<'py>(
    py: Python<'py>,
    car: [f64; 7],
    actuator: [f64; 9],
    ms: PyReadonlyArray1<'py, f64>,
    mu: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray1<'py, f64>,
    delay: PyReadonlyArray1<'py, f64>,
    controller: PyReadonlyArray1<'py, i64>,
    gain: numpy::PyReadonlyArray2<'py, f64>,
    slave: numpy::PyReadonlyArray2<'py, f64>,
    road_kind: PyReadonlyArray1<'py, i64>,
    road_params: numpy::PyReadonlyArray2<'py, f64>,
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
) -> PyResult<Bound<'py, PyDict>> {
    use crate::batch::{simulate_batch_with as core_batch, BatchConfig, BatchRow, CtrlKind, Lanes, RoadSpec};
    let n = ms.len()?;
    let ms = column("ms", &ms, n)?;
    let mu = column("mu", &mu, n)?;
    let tau = column("tau", &tau, n)?;
    let delay = column("delay", &delay, n)?;
    let controller = column("controller", &controller, n)?;
    let road_kind = column("road_kind", &road_kind, n)?;
    let road_seed = column("road_seed", &road_seed, n)?;
    let run_index = column("run_index", &run_index, n)?;
    let gain = table("gain", &gain, n, 5)?;
    let slave = table("slave", &slave, n, 5)?;
    let road_params = table("road_params", &road_params, n, 3)?;
    let profiles = profiles
        .unwrap_or_default()
        .iter()
        .enumerate()
        .map(|(j, a)| to_vec(&format!("profiles[{j}]"), a))
        .collect::<PyResult<Vec<_>>>()?;
    let out = detached(py, move || {
        let profiles = profiles.into_iter().map(Road::profile).collect::<Result<Vec<_>, _>>()?;
        let mut rows = Vec::with_capacity(n);
        for i in 0..n {
            let rp = &road_params[3 * i..3 * i + 3];
            let row_err = |e: CoreError| match e {
                CoreError::InvalidParameter { name, value, reason } => {
                    CoreError::InvalidParameter { name: format!("row {i}: {name}"), value, reason }
                }
            };
            let road = match road_kind[i] {
                0 => RoadSpec::Flat,
                1 => RoadSpec::Bump { height: rp[0], freq: rp[1], t0: rp[2] },
                2 => RoadSpec::Sine { amplitude: rp[0], freq: rp[1], phase: rp[2] },
                3 => {
                    if !(rp[0] >= 0.0 && rp[0].fract() == 0.0) {
                        return Err(row_err(CoreError::invalid("profile index", rp[0], "must be a whole number >= 0")));
                    }
                    RoadSpec::Profile(rp[0] as usize)
                }
                4 => {
                    let c = rp[0];
                    if !(c >= 0.0 && c <= 7.0 && c.fract() == 0.0) {
                        return Err(row_err(CoreError::invalid("road class", c, "must be 0..7 (ISO 8608 A..H)")));
                    }
                    RoadSpec::Iso8608 { class: RoadClass::ALL[c as usize], speed: rp[1], cutoff: rp[2], seed: road_seed[i] }
                }
                k => return Err(row_err(CoreError::invalid("road_kind", k, "must be 0 flat, 1 bump, 2 sine, 3 profile or 4 iso8608"))),
            };
            let ctrl = match controller[i] {
                0 => CtrlKind::Passive,
                1 => CtrlKind::ClosedValve,
                2 => CtrlKind::MasterSlave,
                k => return Err(row_err(CoreError::invalid("controller", k, "must be 0 passive, 1 closed valve or 2 master-slave"))),
            };
            let s = &slave[5 * i..5 * i + 5];
            let k = gain_from(&gain[5 * i..5 * i + 5]).map_err(row_err)?;
            rows.push(BatchRow {
                ms: ms[i],
                mu: mu[i],
                tau: tau[i],
                delay: delay[i],
                road,
                ctrl,
                slave: SlaveParams { k, h1: s[0], gamma_tau: s[1], tau_hat0: s[2], tau_min: s[3], tau_max: s[4] },
                run_index: run_index[i],
            });
        }
        let cfg = BatchConfig {
            car: car_from(car),
            actuator: actuator_from(actuator),
            dt,
            n_steps,
            zmax,
            force_limit,
            x0: State::from_column_slice(&x0.unwrap_or([0.0; 6])),
        };
        let lanes = match lanes {
            None => Lanes::Auto,
            Some(1) => Lanes::Scalar,
            Some(w) => Lanes::Width(w),
        };
        core_batch(&rows, &cfg, &profiles, threads, lanes)
    })?;
    let d = PyDict::new(py);
    macro_rules! col {
        ($($f:ident),*) => {$(
            d.set_item(stringify!($f), PyArray1::from_vec(py, out.iter().map(|m| m.$f).collect::<Vec<_>>()))?;
        )*};
    }
    col!(peak_acc, rms_acc, wk_rms, max_deflection, max_deflection_ratio, max_tire_ratio, max_force,
         max_force_ratio, max_valve, rms_tracking, final_tau_hat, w0_floor_steps, diverged_at, samples);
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
    m.add_function(wrap_pyfunction!(_panic_probe, m)?)?;
    m.add_function(wrap_pyfunction!(iso8608_profile, m)?)?;
    m.add_function(wrap_pyfunction!(wk_filter, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_batch, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
