//! The C library (`include/suspension.h`, docs/fmi.md sec. 5): the rig controller
//! and the stepped plant for a C or C++ host, without Python. Objects are opaque
//! pointers made by `*_from_json` (the checked files Python writes) or
//! `susp_rig_new` (the matrices), and freed by `*_free`. Every function returns 0 on
//! success and -1 on an error, whose message `susp_last_error` gives (per thread);
//! null pointers and non-finite numbers are errors, and no panic crosses the ABI.
#![allow(clippy::missing_safety_doc)] // each function's contract is in the header

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::estimator::{ObserverMaster, ObserverSpec, N_STATES};
use crate::plant::{Plant, PlantInputs, PlantOutputs, PlantSpec};
use crate::rig::RigFile;

/// The rig controller of the C library.
pub struct SuspRig {
    master: ObserverMaster,
}

/// The stepped plant of the C library.
pub struct SuspPlant {
    plant: Plant,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(msg: &str) {
    LAST_ERROR.with(|e| *e.borrow_mut() = CString::new(msg.replace('\0', " ")).unwrap_or_default());
}

/// Run `f` with the panic guard: 0 on Ok, -1 with the message on Err or a panic.
fn guard<F: FnOnce() -> Result<(), String>>(f: F) -> c_int {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => 0,
        Ok(Err(msg)) => {
            set_error(&msg);
            -1
        }
        Err(_) => {
            set_error("internal error (a panic in the library, caught): please report it");
            -1
        }
    }
}

/// The message of the last failed call on this thread ("" if none); valid until the next call.
#[no_mangle]
pub extern "C" fn susp_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// A test of the panic guard: panics inside it and returns −1 with the "internal error"
/// message, as any entry point would (tests/test_fmi.py); the process goes on.
#[no_mangle]
pub extern "C" fn susp_panic_probe() -> c_int {
    guard(|| panic!("suspension: the panic probe of the C library"))
}

/// The library's version, "MAJOR.MINOR.PATCH".
#[no_mangle]
pub extern "C" fn susp_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr() as *const c_char
}

unsafe fn text<'a>(p: *const c_char, len: usize, what: &str) -> Result<&'a str, String> {
    if p.is_null() {
        return Err(format!("{what} is null"));
    }
    // SAFETY: len bytes at p (the header's contract).
    let b = unsafe { std::slice::from_raw_parts(p as *const u8, len) };
    std::str::from_utf8(b).map_err(|e| format!("{what} is not UTF-8 ({e})"))
}

unsafe fn slice<'a>(p: *const f64, n: usize, what: &str) -> Result<&'a [f64], String> {
    if p.is_null() {
        return Err(format!("{what} is null"));
    }
    // SAFETY: n values at p (the header's contract).
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

unsafe fn out<T>(p: *mut *mut T, v: T) -> Result<(), String> {
    if p.is_null() {
        return Err("the output pointer is null".into());
    }
    // SAFETY: a writable pointer of the caller.
    unsafe { *p = Box::into_raw(Box::new(v)) };
    Ok(())
}

/// A rig controller from the text (`len` bytes, UTF-8) of a rig controller file; its
/// checksum is checked. On success `*rig` is the new controller.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_from_json(json: *const c_char, len: usize, rig: *mut *mut SuspRig) -> c_int {
    guard(|| {
        let t = unsafe { text(json, len, "json") }?;
        let f = RigFile::parse(t, "rig controller file").map_err(|e| e.to_string())?;
        unsafe { out(rig, SuspRig { master: f.master }) }
    })
}

/// A rig controller from its matrices, row-major (docs/sensors.md sec. 7): Ad (5x5), Bd (5),
/// C (m x 5), D (m), L (5 x m), K (5), x_pred0 (5, or null for zero) for m sensors (1..5)
/// and a delay of `delay_samples` controller periods.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_new(
    ad: *const f64,
    bd: *const f64,
    c: *const f64,
    d: *const f64,
    l: *const f64,
    k: *const f64,
    x_pred0: *const f64,
    m: usize,
    delay_samples: usize,
    rig: *mut *mut SuspRig,
) -> c_int {
    guard(|| {
        if m == 0 || m > 5 {
            return Err(format!("m must be 1 to 5 sensors, got {m}"));
        }
        let zero = [0.0; N_STATES];
        let spec = unsafe {
            ObserverSpec {
                ad: slice(ad, 25, "Ad")?,
                bd: slice(bd, 5, "Bd")?,
                c: slice(c, 5 * m, "C")?,
                d: slice(d, m, "D")?,
                l: slice(l, 5 * m, "L")?,
                k: slice(k, 5, "K")?,
                delay_samples,
                x_pred0: if x_pred0.is_null() { &zero } else { slice(x_pred0, 5, "x_pred0")? },
            }
        };
        let master = ObserverMaster::new(&spec).map_err(|e| e.to_string())?;
        unsafe { out(rig, SuspRig { master }) }
    })
}

/// One controller sample: the `n` measurements y (the sensors' order, SI units) in,
/// u_k = K x_hat_k out in `*u`. `flow_range` is null or (lo, hi) (M35); `delivered` is
/// null or the mean delivered flow of the last period (M36). On an error the state is
/// unchanged.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_step(
    rig: *mut SuspRig,
    y: *const f64,
    n: usize,
    flow_range: *const f64,
    delivered: *const f64,
    u: *mut f64,
) -> c_int {
    guard(|| {
        // SAFETY: the caller's pointers (the header's contract).
        let r = unsafe { rig.as_mut() }.ok_or("rig is null")?;
        if u.is_null() {
            return Err("u is null".into());
        }
        let y = unsafe { slice(y, n, "y") }?;
        let range = if flow_range.is_null() {
            None
        } else {
            let fr = unsafe { slice(flow_range, 2, "flow_range") }?;
            Some((fr[0], fr[1]))
        };
        // SAFETY: null or one value.
        let delivered = unsafe { delivered.as_ref() }.copied();
        let v = r.master.step_in(y, range, delivered).map_err(|e| e.to_string())?;
        unsafe { *u = v };
        Ok(())
    })
}

/// The held demand v_k and the next one v_{k+1} (docs/model.md M33) after the last sample.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_held(rig: *const SuspRig, v: *mut f64, v_next: *mut f64) -> c_int {
    guard(|| {
        let r = unsafe { rig.as_ref() }.ok_or("rig is null")?;
        if v.is_null() || v_next.is_null() {
            return Err("v or v_next is null".into());
        }
        unsafe { (*v, *v_next) = (r.master.held(), r.master.held_next()) };
        Ok(())
    })
}

/// The number of sensors m the controller reads.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_sensors(rig: *const SuspRig) -> usize {
    unsafe { rig.as_ref() }.map_or(0, |r| r.master.sensors())
}

/// Back to the initial state.
#[no_mangle]
pub unsafe extern "C" fn susp_rig_reset(rig: *mut SuspRig) -> c_int {
    guard(|| {
        unsafe { rig.as_mut() }.ok_or("rig is null")?.master.reset();
        Ok(())
    })
}

/// Free a controller (null is ignored).
#[no_mangle]
pub unsafe extern "C" fn susp_rig_free(rig: *mut SuspRig) {
    if !rig.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(rig) })));
    }
}

/// A plant from the text (`len` bytes) of a plant file; its checksum is checked.
#[no_mangle]
pub unsafe extern "C" fn susp_plant_from_json(json: *const c_char, len: usize, plant: *mut *mut SuspPlant) -> c_int {
    guard(|| {
        let t = unsafe { text(json, len, "json") }?;
        let spec = PlantSpec::parse(t, "plant file").map_err(|e| e.to_string())?;
        let p = spec.build().map_err(|e| e.to_string())?;
        unsafe { out(plant, SuspPlant { plant: p }) }
    })
}

/// Set the inputs held over the next steps (each finite; on an error nothing changes).
#[no_mangle]
pub unsafe extern "C" fn susp_plant_set_inputs(plant: *mut SuspPlant, inputs: *const PlantInputs) -> c_int {
    guard(|| {
        let p = unsafe { plant.as_mut() }.ok_or("plant is null")?;
        let i = unsafe { inputs.as_ref() }.ok_or("inputs is null")?;
        p.plant.set_inputs(*i).map_err(|e| e.to_string())
    })
}

/// Advance `steps` internal steps of dt. A divergence is an error (the state is the last finite one).
#[no_mangle]
pub unsafe extern "C" fn susp_plant_advance(plant: *mut SuspPlant, steps: u64) -> c_int {
    guard(|| unsafe { plant.as_mut() }.ok_or("plant is null")?.plant.advance(steps).map_err(|e| e.to_string()))
}

/// The outputs at the current state and inputs.
#[no_mangle]
pub unsafe extern "C" fn susp_plant_outputs(plant: *const SuspPlant, outputs: *mut PlantOutputs) -> c_int {
    guard(|| {
        let p = unsafe { plant.as_ref() }.ok_or("plant is null")?;
        let o = unsafe { outputs.as_mut() }.ok_or("outputs is null")?;
        *o = p.plant.outputs();
        Ok(())
    })
}

/// The internal step dt [s] (0 for a null plant).
#[no_mangle]
pub unsafe extern "C" fn susp_plant_dt(plant: *const SuspPlant) -> f64 {
    unsafe { plant.as_ref() }.map_or(0.0, |p| p.plant.dt())
}

/// Back to rest at t = 0 (the inputs are kept).
#[no_mangle]
pub unsafe extern "C" fn susp_plant_reset(plant: *mut SuspPlant) -> c_int {
    guard(|| {
        unsafe { plant.as_mut() }.ok_or("plant is null")?.plant.reset();
        Ok(())
    })
}

/// Free a plant (null is ignored).
#[no_mangle]
pub unsafe extern "C" fn susp_plant_free(plant: *mut SuspPlant) {
    if !plant.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(plant) })));
    }
}
