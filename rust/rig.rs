//! A rig controller file (`suspension-rig`, written by `RigController.save` in
//! python/suspension/rig.py) read without Python: the checked envelope
//! (rust/envelope.rs), then the observer-based master of rust/estimator.rs with the
//! file's gain, filter and delay (docs/sensors.md sec. 7).

use crate::envelope::{open, Fields};
use crate::error::{CoreError, CoreResult};
use crate::estimator::{ObserverMaster, ObserverSpec};

/// The format name and the newest version read (Python's `rig.FORMAT`, `rig.FORMAT_VERSION`).
pub const RIG_FORMAT: &str = "suspension-rig";
pub const RIG_FORMAT_VERSION: u64 = 1;

/// The signal names of `suspension.sensors.SIGNALS` (the codes of `sensing::Signal::from_code`).
pub const SIGNAL_NAMES: [&str; 5] = ["deflection", "body_acc", "wheel_acc", "pressure", "spool"];

/// A rig controller read from its file.
#[derive(Clone, Debug)]
pub struct RigFile {
    /// The controller at its initial state.
    pub master: ObserverMaster,
    /// The names of the measured signals (as in `SIGNAL_NAMES`), in the order of y.
    pub names: Vec<String>,
    /// The controller rate [Hz] and the delay [s].
    pub rate: f64,
    pub delay: f64,
    /// The filter predicts with the delivered flow (M36).
    pub valve_flow: bool,
    /// The slave measures the piston velocity (M34).
    pub piston_velocity: bool,
    /// The file's checksum (SHA-256 of its content).
    pub sha256: String,
}

impl RigFile {
    /// Read and check the JSON text of a rig controller file; `source` names it in errors.
    pub fn parse(text: &str, source: &str) -> CoreResult<RigFile> {
        let env = open(text, RIG_FORMAT, RIG_FORMAT_VERSION, "rig", source)?;
        let f = Fields::new(&env.content, "rig");
        let s = f.object("sensors")?;
        let names = s.strs("signals")?;
        for n in &names {
            if !SIGNAL_NAMES.contains(n) {
                return Err(CoreError::invalid("rig.sensors.signals", n, format!("must be one of {SIGNAL_NAMES:?}")));
            }
        }
        let est = f.object("estimator")?;
        let (ad, bd, c, d, l) =
            (est.floats("Ad")?, est.floats("Bd")?, est.floats("C")?, est.floats("D")?, est.floats("L")?);
        let (k, x_pred0) = (f.floats("K")?, f.floats("x_pred0")?);
        let spec = ObserverSpec {
            ad: &ad,
            bd: &bd,
            c: &c,
            d: &d,
            l: &l,
            k: &k,
            delay_samples: f.usize("delay_samples")?,
            x_pred0: &x_pred0,
        };
        let master = ObserverMaster::new(&spec)?;
        if master.sensors() != names.len() {
            return Err(CoreError::invalid(
                "rig.estimator.D",
                master.sensors(),
                format!("must have one row per signal ({})", names.len()),
            ));
        }
        let rate = f.f64("rate")?;
        if rate <= 0.0 {
            return Err(CoreError::invalid("rig.rate", rate, "must be > 0"));
        }
        Ok(RigFile {
            master,
            names: names.iter().map(|n| n.to_string()).collect(),
            rate,
            delay: f.f64("delay")?,
            valve_flow: if s.has("valve_flow") { s.bool("valve_flow")? } else { false },
            piston_velocity: if s.has("piston_velocity") { s.bool("piston_velocity")? } else { true },
            sha256: env.sha256,
        })
    }
}
