//! The FMI 2.0 co-simulation interface (docs/fmi.md): the C functions an importer
//! calls, over the models of rust/fmu.rs. One binary serves both FMUs; which model an
//! instance runs is read from its `resources/fmu.json`, and `fmi2Instantiate` refuses
//! a GUID that is not the one of those files (a changed design, or a description of
//! another FMU).
//!
//! Every entry point checks its pointers and the FMI state machine (Instantiated →
//! InitializationMode → StepComplete → Terminated; Error after a failed call, left by
//! fmi2Reset), logs the reason of every non-OK status through the importer's logger,
//! and catches panics: none crosses the C ABI (a panic is fmi2Fatal).
#![allow(clippy::missing_safety_doc)] // the FMI 2.0 standard's contract for each call

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use crate::fmu::{Config, Model};

pub type Fmi2Status = c_int;
pub const OK: Fmi2Status = 0;
pub const WARNING: Fmi2Status = 1;
pub const DISCARD: Fmi2Status = 2;
pub const ERROR: Fmi2Status = 3;
pub const FATAL: Fmi2Status = 4;

type Logger = unsafe extern "C" fn(*mut c_void, *const c_char, Fmi2Status, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct CallbackFunctions {
    pub logger: Option<Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, Fmi2Status)>,
    pub component_environment: *mut c_void,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    StepComplete,
    Terminated,
    Error,
}

struct Instance {
    name: CString,
    logger: Option<Logger>,
    env: *mut c_void,
    logging: bool,
    mode: Mode,
    config: Config,
    model: Model,
    time: f64,
}

impl Instance {
    fn log(&self, status: Fmi2Status, category: &str, msg: &str) {
        if status == OK && !self.logging {
            return;
        }
        log_to(self.logger, self.env, &self.name, status, category, msg);
    }

    /// Log `msg` with `status` and return it; an error leaves the instance in Error.
    fn fail(&mut self, status: Fmi2Status, msg: &str) -> Fmi2Status {
        self.log(status, if status >= ERROR { "logStatusError" } else { "logStatusWarning" }, msg);
        if status >= ERROR {
            self.mode = Mode::Error;
        }
        status
    }

    /// Whether a call named `what` is allowed in the current mode.
    fn allowed(&mut self, what: &str, modes: &[Mode]) -> Result<(), Fmi2Status> {
        if modes.contains(&self.mode) {
            return Ok(());
        }
        let msg = format!("{what} is not allowed in state {:?} (allowed in {modes:?})", self.mode);
        // A call out of order is an error of the importer; the instance's state is unchanged.
        self.log(ERROR, "logStatusError", &msg);
        Err(ERROR)
    }
}

fn log_to(logger: Option<Logger>, env: *mut c_void, name: &CStr, status: Fmi2Status, category: &str, msg: &str) {
    if let Some(f) = logger {
        let cat = CString::new(category).unwrap_or_default();
        // The message is the format itself, its '%' doubled: importers that do not format it
        // (FMPy prints the format string) show the text, those that do show the same.
        let m = CString::new(msg.replace('\0', " ").replace('%', "%%")).unwrap_or_default();
        // SAFETY: the importer's logger, called as the standard says (printf-style message).
        unsafe { f(env, name.as_ptr(), status, cat.as_ptr(), m.as_ptr()) };
    }
}

/// Run `f` on the instance behind `c`, with the panic guard; `default` for a null `c`.
unsafe fn with<F: FnOnce(&mut Instance) -> Fmi2Status>(c: *mut c_void, f: F) -> Fmi2Status {
    if c.is_null() {
        return ERROR;
    }
    // SAFETY: a non-null component is one fmi2Instantiate returned (the standard's contract).
    let inst = unsafe { &mut *(c as *mut Instance) };
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(s) => s,
        Err(_) => {
            inst.mode = Mode::Error;
            inst.log(FATAL, "logStatusFatal", "internal error (a panic in the FMU, caught): please report it");
            FATAL
        }
    }
}

fn cstr<'a>(p: *const c_char) -> Option<&'a str> {
    // SAFETY: a non-null string of the importer, NUL-terminated by the standard.
    (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_str().ok()).flatten()
}

/// The directory of a `file:` URI (percent-decoded), or a plain path.
fn resource_dir(uri: &str) -> Option<PathBuf> {
    let path = if let Some(rest) = uri.strip_prefix("file://") {
        // file:///abs/path or file://localhost/abs/path
        rest.strip_prefix("localhost").unwrap_or(rest).to_string()
    } else if let Some(rest) = uri.strip_prefix("file:") {
        rest.to_string()
    } else {
        uri.to_string()
    };
    let bytes = path.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = bytes.get(i + 1..i + 3)?;
            let hex = std::str::from_utf8(hex).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(PathBuf::from(String::from_utf8(out).ok()?))
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> *mut c_void {
    let r = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the importer's callback struct, if given.
        let (logger, env) = match unsafe { functions.as_ref() } {
            Some(f) => (f.logger, f.component_environment),
            None => (None, std::ptr::null_mut()),
        };
        let name = CString::new(cstr(instance_name).unwrap_or("suspension")).unwrap_or_default();
        let fail = |msg: &str| {
            log_to(logger, env, &name, ERROR, "logStatusError", msg);
            std::ptr::null_mut()
        };
        if fmu_type != 1 {
            return fail("this FMU supports co-simulation only (fmuType must be fmi2CoSimulation)");
        }
        let Some(uri) = cstr(resource_location) else {
            return fail("fmuResourceLocation is null or not UTF-8");
        };
        let Some(dir) = resource_dir(uri) else {
            return fail(&format!("fmuResourceLocation {uri:?} is not a file URI"));
        };
        let (config, want) = match Config::load(&dir) {
            Ok(c) => c,
            Err(e) => return fail(&format!("cannot load the model from {}: {e}", dir.display())),
        };
        match cstr(guid) {
            Some(g) if g == want => {}
            g => {
                return fail(&format!(
                    "GUID {g:?} is not this FMU's {want:?}: its resources were changed after export, or the description belongs to another FMU"
                ))
            }
        }
        let model = match config.instantiate() {
            Ok(m) => m,
            Err(e) => return fail(&format!("cannot instantiate: {e}")),
        };
        let inst = Instance {
            name,
            logger,
            env,
            logging: logging_on != 0,
            mode: Mode::Instantiated,
            config,
            model,
            time: 0.0,
        };
        Box::into_raw(Box::new(inst)) as *mut c_void
    }));
    r.unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: *mut c_void) {
    if !c.is_null() {
        // SAFETY: the pointer fmi2Instantiate returned, freed once (the standard's contract).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(c as *mut Instance) })));
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: *mut c_void,
    on: c_int,
    _n: usize,
    _cats: *const *const c_char,
) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            i.logging = on != 0;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: *mut c_void,
    _tol_defined: c_int,
    _tol: f64,
    start: f64,
    _stop_defined: c_int,
    _stop: f64,
) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2SetupExperiment", &[Mode::Instantiated]) {
                return s;
            }
            if !start.is_finite() {
                return i.fail(ERROR, &format!("startTime must be finite, got {start}"));
            }
            i.time = start;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2EnterInitializationMode", &[Mode::Instantiated]) {
                return s;
            }
            i.mode = Mode::Initialization;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2ExitInitializationMode", &[Mode::Initialization]) {
                return s;
            }
            if let Err(e) = i.model.exit_initialization() {
                return i.fail(ERROR, &format!("the parameters do not define a plant: {e}"));
            }
            i.mode = Mode::StepComplete;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2Terminate", &[Mode::StepComplete]) {
                return s;
            }
            i.mode = Mode::Terminated;
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: *mut c_void) -> Fmi2Status {
    unsafe {
        with(c, |i| match i.config.instantiate() {
            Ok(m) => {
                i.model = m;
                i.mode = Mode::Instantiated;
                i.time = 0.0;
                OK
            }
            Err(e) => i.fail(ERROR, &format!("cannot reset: {e}")),
        })
    }
}

const READABLE: [Mode; 4] = [Mode::Initialization, Mode::StepComplete, Mode::Terminated, Mode::Error];
const WRITABLE: [Mode; 3] = [Mode::Instantiated, Mode::Initialization, Mode::StepComplete];

/// The arrays of a get/set call, checked: null pointers with n > 0 are an error.
unsafe fn arrays<'a, B>(vr: *const u32, n: usize, v: *mut B) -> Option<(&'a [u32], &'a mut [B])> {
    if n == 0 {
        return Some((&[], &mut []));
    }
    if vr.is_null() || v.is_null() {
        return None;
    }
    // SAFETY: the importer's arrays of n entries (the standard's contract).
    Some(unsafe { (std::slice::from_raw_parts(vr, n), std::slice::from_raw_parts_mut(v, n)) })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(c: *mut c_void, vr: *const u32, n: usize, value: *mut f64) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2GetReal", &READABLE) {
                return s;
            }
            let Some((vr, out)) = arrays::<f64>(vr, n, value) else {
                return i.fail(ERROR, "fmi2GetReal: vr or value is null");
            };
            for (r, o) in vr.iter().zip(out.iter_mut()) {
                match i.model.get_real(*r) {
                    Ok(v) => *o = v,
                    Err(e) => return i.fail(ERROR, &format!("fmi2GetReal: {e}")),
                }
            }
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(c: *mut c_void, vr: *const u32, n: usize, value: *const f64) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2SetReal", &WRITABLE) {
                return s;
            }
            let Some((vr, vals)) = arrays::<f64>(vr, n, value as *mut f64) else {
                return i.fail(ERROR, "fmi2SetReal: vr or value is null");
            };
            let init = matches!(i.mode, Mode::Instantiated | Mode::Initialization);
            for (r, v) in vr.iter().zip(vals.iter()) {
                if let Err(e) = i.model.set_real(*r, *v, init) {
                    // a bad value is refused and the state kept: the importer may go on
                    i.log(ERROR, "logStatusError", &format!("fmi2SetReal: {e}"));
                    return ERROR;
                }
            }
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(c: *mut c_void, vr: *const u32, n: usize, value: *mut c_int) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2GetBoolean", &READABLE) {
                return s;
            }
            let Some((vr, out)) = arrays::<c_int>(vr, n, value) else {
                return i.fail(ERROR, "fmi2GetBoolean: vr or value is null");
            };
            for (r, o) in vr.iter().zip(out.iter_mut()) {
                match i.model.get_boolean(*r) {
                    Ok(v) => *o = v as c_int,
                    Err(e) => return i.fail(ERROR, &format!("fmi2GetBoolean: {e}")),
                }
            }
            OK
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(c: *mut c_void, vr: *const u32, n: usize, value: *const c_int) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2SetBoolean", &WRITABLE) {
                return s;
            }
            let Some((vr, vals)) = arrays::<c_int>(vr, n, value as *mut c_int) else {
                return i.fail(ERROR, "fmi2SetBoolean: vr or value is null");
            };
            let init = matches!(i.mode, Mode::Instantiated | Mode::Initialization);
            for (r, v) in vr.iter().zip(vals.iter()) {
                if let Err(e) = i.model.set_boolean(*r, *v != 0, init) {
                    i.log(ERROR, "logStatusError", &format!("fmi2SetBoolean: {e}"));
                    return ERROR;
                }
            }
            OK
        })
    }
}

/// Integer and String variables: the FMUs have none.
unsafe fn no_vars(c: *mut c_void, what: &str, n: usize) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if n == 0 {
                return OK;
            }
            i.log(ERROR, "logStatusError", &format!("{what}: this FMU has no variables of that type"));
            ERROR
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(c: *mut c_void, _vr: *const u32, n: usize, _v: *mut c_int) -> Fmi2Status {
    unsafe { no_vars(c, "fmi2GetInteger", n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(c: *mut c_void, _vr: *const u32, n: usize, _v: *const c_int) -> Fmi2Status {
    unsafe { no_vars(c, "fmi2SetInteger", n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *mut *const c_char,
) -> Fmi2Status {
    unsafe { no_vars(c, "fmi2GetString", n) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: *mut c_void,
    _vr: *const u32,
    n: usize,
    _v: *const *const c_char,
) -> Fmi2Status {
    unsafe { no_vars(c, "fmi2SetString", n) }
}

/// The optional capabilities the description says are absent.
unsafe fn unsupported(c: *mut c_void, what: &str) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            i.log(ERROR, "logStatusError", &format!("{what} is not supported (see modelDescription.xml)"));
            ERROR
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: *mut c_void, _s: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: *mut c_void, _s: *mut *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2FreeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(c: *mut c_void, _s: *mut c_void, _n: *mut usize) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializedFMUstateSize") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: *mut c_void,
    _s: *mut c_void,
    _b: *mut c_char,
    _n: usize,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SerializeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: *mut c_void,
    _b: *const c_char,
    _n: usize,
    _s: *mut *mut c_void,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2DeSerializeFMUstate") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: *mut c_void,
    _u: *const u32,
    _nu: usize,
    _k: *const u32,
    _nk: usize,
    _dk: *const f64,
    _du: *mut f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetDirectionalDerivative") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _o: *const c_int,
    _v: *const f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2SetRealInputDerivatives") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: *mut c_void,
    _vr: *const u32,
    _n: usize,
    _o: *const c_int,
    _v: *mut f64,
) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetRealOutputDerivatives") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(c: *mut c_void, t: f64, h: f64, _no_prior: c_int) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            if let Err(s) = i.allowed("fmi2DoStep", &[Mode::StepComplete]) {
                return s;
            }
            if !(t.is_finite() && h.is_finite() && h > 0.0) {
                return i.fail(ERROR, &format!("fmi2DoStep: currentCommunicationPoint {t} and communicationStepSize {h} must be finite, the step > 0"));
            }
            if (t - i.time).abs() > 1e-9 * (1.0 + i.time.abs()) {
                return i.fail(
                    ERROR,
                    &format!("fmi2DoStep: currentCommunicationPoint {t} s is not the FMU's time {} s", i.time),
                );
            }
            match i.model.do_step(h) {
                Ok(()) => {
                    i.time += h;
                    OK
                }
                Err(e) => i.fail(ERROR, &format!("fmi2DoStep at t = {t} s: {e}")),
            }
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: *mut c_void) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2CancelStep (doStep never returns fmi2Pending)") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: *mut c_void, _k: c_int, _v: *mut c_int) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetStatus (doStep never returns fmi2Pending)") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: *mut c_void, k: c_int, v: *mut f64) -> Fmi2Status {
    unsafe {
        with(c, |i| {
            // fmi2LastSuccessfulTime (2): the time of the last completed step.
            if k == 2 && !v.is_null() {
                *v = i.time;
                return OK;
            }
            i.log(DISCARD, "logStatusWarning", "fmi2GetRealStatus: only fmi2LastSuccessfulTime is available");
            DISCARD
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: *mut c_void, _k: c_int, _v: *mut c_int) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetIntegerStatus") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: *mut c_void, _k: c_int, _v: *mut c_int) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetBooleanStatus") }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(c: *mut c_void, _k: c_int, _v: *mut *const c_char) -> Fmi2Status {
    unsafe { unsupported(c, "fmi2GetStringStatus") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resource_uris() {
        assert_eq!(resource_dir("file:///tmp/a%20b/resources").unwrap(), PathBuf::from("/tmp/a b/resources"));
        assert_eq!(resource_dir("file:/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("file://localhost/tmp/x").unwrap(), PathBuf::from("/tmp/x"));
        assert_eq!(resource_dir("/plain/path").unwrap(), PathBuf::from("/plain/path"));
        assert!(resource_dir("file:///bad%zz").is_none());
    }

    #[test]
    fn null_components_are_errors_not_crashes() {
        unsafe {
            assert_eq!(fmi2DoStep(std::ptr::null_mut(), 0.0, 1e-3, 1), ERROR);
            assert_eq!(fmi2GetReal(std::ptr::null_mut(), std::ptr::null(), 1, std::ptr::null_mut()), ERROR);
            fmi2FreeInstance(std::ptr::null_mut());
            let p = fmi2Instantiate(std::ptr::null(), 1, std::ptr::null(), std::ptr::null(), std::ptr::null(), 0, 0);
            assert!(p.is_null());
        }
    }
}
