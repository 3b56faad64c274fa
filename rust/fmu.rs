//! The two co-simulation models behind the FMUs (docs/fmi.md), in plain Rust: their
//! variables (the one table that `fmi2.rs` serves and that Python writes into
//! `modelDescription.xml`), their start values, the GUID that ties an FMU to its
//! design's checksum, and what a communication step does.
//!
//! * **controller**: the rig controller of a `suspension-rig` file (rust/rig.rs,
//!   M25–M28, M35–M36). At a communication point t_k (a multiple of the sample period
//!   h) the outputs are the sample taken at t_k on the inputs set at t_k: a sampled
//!   controller without computation time, the direct feedthrough the co-simulation
//!   master resolves by setting the measurements before it reads the demand. Setting
//!   an input again at the same point takes the sample again from the state before
//!   it. A step of m·h takes the samples t_k … t_k + (m−1)h on the same inputs.
//! * **plant**: the stepped plant of rust/plant.rs, its car and actuator values
//!   parameters (settable until the initialization ends).

use std::path::Path;

use crate::envelope::sha256_hex;
use crate::error::{CoreError, CoreResult};
use crate::estimator::{ObserverMaster, N_STATES};
use crate::plant::{whole_multiple, Drive, Plant, PlantInputs, PlantSpec};
use crate::rig::RigFile;
use crate::valve_loop::{SlaveLoop, SlaveMeasure};

/// The file in `resources/` that says which model an FMU holds.
pub const FMU_FILE: &str = "fmu.json";

/// FMI 2.0 base type of a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Real,
    Boolean,
}

/// One model variable, as `modelDescription.xml` declares it.
#[derive(Clone, Debug, PartialEq)]
pub struct Var {
    pub name: String,
    pub vr: u32,
    pub ty: VarType,
    /// "parameter", "input" or "output".
    pub causality: &'static str,
    /// "fixed", "continuous" or "discrete".
    pub variability: &'static str,
    /// Start value (parameters and inputs; a Boolean as 0/1); None for outputs.
    pub start: Option<f64>,
    pub unit: &'static str,
    pub description: String,
}

fn var(name: &str, vr: u32, causality: &'static str, variability: &'static str, unit: &'static str, desc: &str) -> Var {
    Var {
        name: name.into(),
        vr,
        ty: VarType::Real,
        causality,
        variability,
        start: None,
        unit,
        description: desc.into(),
    }
}

/// The FMU-level settings of `resources/fmu.json`.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one per FMU instance: its size does not matter
pub enum Config {
    Controller { rig: RigFile, clip: bool, slave: Option<PlantSpec> },
    Plant { spec: PlantSpec },
}

/// Signal units and descriptions (`suspension.sensors.SIGNALS`).
fn signal_meta(name: &str) -> (&'static str, &'static str) {
    match name {
        "deflection" => ("m", "suspension deflection x1 = xs - xw"),
        "body_acc" => ("m/s2", "body acceleration d2xs/dt2"),
        "wheel_acc" => ("m/s2", "wheel acceleration d2xw/dt2"),
        "pressure" => ("Pa", "load pressure P_L = x5 / eta"),
        _ => ("m", "valve spool position x6"),
    }
}

// Value references of the controller (unique over all types).
const C_FLOW_LO: u32 = 100;
const C_FLOW_HI: u32 = 101;
const C_DELIVERED: u32 = 102;
const C_DEMAND: u32 = 200;
const C_DEMAND_NEXT: u32 = 201;
const C_U_MASTER: u32 = 202;
const C_X_HAT: u32 = 203;
const C_CLIP: u32 = 300;
const C_SLAVE_SPOOL: u32 = 110;
const C_SLAVE_PRESSURE: u32 = 111;
const C_SLAVE_PV: u32 = 112;
const C_VALVE: u32 = 210;
const C_TAU_HAT: u32 = 211;

// Plant parameters: (name, unit, description), value references 0.. in this order.
const CAR: [(&str, &str, &str); 7] = [
    ("ms", "kg", "sprung (1/4 body) mass"),
    ("mu", "kg", "unsprung mass"),
    ("ks", "N/m", "suspension stiffness"),
    ("kt", "N/m", "tire stiffness"),
    ("cs", "N.s/m", "suspension damping"),
    ("ct", "N.s/m", "tire damping"),
    ("g", "m/s2", "gravity (tire-load ratio only)"),
];
const ACT: [(&str, &str, &str); 8] = [
    ("ps", "Pa", "supply pressure Ps"),
    ("area", "m2", "piston area S"),
    ("eta", "1", "pressure scaling x5 = eta P_L"),
    ("alpha", "N/m5", "4 beta_e / V_t"),
    ("beta", "1/s", "leakage alpha C_tp"),
    ("sigma", "sqrt(Pa)/(m.s)", "valve gain varsigma"),
    ("tau", "s", "valve time constant"),
    ("w0_floor", "sqrt(Pa)", "floor of w0 = sqrt(Ps - sgn(x6) P_L)"),
];
const SLAVE: [(&str, &str, &str); 6] = [
    ("h1", "1/s", "slave tracking gain h1 (M12)"),
    ("gamma_tau", "s/(m2.Pa)", "adaptation gain of tau_hat (M14)"),
    ("tau_hat0", "s", "initial tau_hat"),
    ("tau_min", "s", "lower bound of tau_hat"),
    ("tau_max", "s", "upper bound of tau_hat"),
    ("slave_xv_max", "m", "valve travel of the authority-aware slave (M14c)"),
];
const P_DT: u32 = 30;
const P_XV_MAX: u32 = 31;
const P_PERIOD: u32 = 32;
const P_AUTHORITY: u32 = 33;
const P_ROAD_HEIGHT: u32 = 100;
const P_ROAD_VELOCITY: u32 = 101;
const P_VALVE: u32 = 102;
const P_DEMAND: u32 = 103;
const P_DEMAND_NEXT: u32 = 104;
const P_OUT: u32 = 200;
const PLANT_OUTPUTS: [(&str, &str, &str); 20] = [
    ("x1", "m", "suspension deflection xs - xw"),
    ("x2", "m", "tire deflection xw - xr"),
    ("x3", "m/s", "body velocity"),
    ("x4", "m/s", "wheel velocity"),
    ("x5", "Pa", "scaled load pressure eta P_L"),
    ("x6", "m", "valve spool position"),
    ("deflection", "m", "suspension deflection x1"),
    ("body_acc", "m/s2", "body acceleration"),
    ("wheel_acc", "m/s2", "wheel acceleration"),
    ("tire_load_ratio", "1", "dynamic tire load over the static load, abs(kt x2) / ((ms + mu) g)"),
    ("pressure", "Pa", "load pressure P_L = x5 / eta"),
    ("force", "N", "actuator force S x5 / eta"),
    ("spool", "m", "valve spool position x6"),
    ("piston_velocity", "m/s", "piston velocity x3 - x4"),
    ("valve_input", "m", "valve input u of the last internal step"),
    ("tau_hat", "s", "the slave's estimate of the valve time constant (NaN without the slave)"),
    ("flow_lo", "m.sqrt(Pa)", "lowest flow x6 w0 the valve can deliver now (M14a)"),
    ("flow_hi", "m.sqrt(Pa)", "highest flow x6 w0 the valve can deliver now (M14a)"),
    ("delivered_flow", "m.sqrt(Pa)", "mean flow x6 w0 of the last full controller period (M36)"),
    ("time_steps", "1", "internal steps taken since the start"),
];

impl Config {
    /// Read `resources/fmu.json` and the files it names, all checked; with the GUID.
    pub fn load(resources: &Path) -> CoreResult<(Config, String)> {
        let read = |name: &str| {
            let p = resources.join(name);
            std::fs::read_to_string(&p)
                .map_err(|e| CoreError::invalid("resources", p.display(), format!("cannot be read ({e})")))
        };
        Config::from_files(&read(FMU_FILE)?, &read)
    }

    /// A file name of `fmu.json` (a plain name in `resources/`).
    fn file_name(f: &crate::envelope::Fields<'_>, key: &str) -> CoreResult<String> {
        let name = f.str(key)?;
        if name.is_empty() || name.contains('/') || name.contains('\\') || name.starts_with('.') {
            return Err(CoreError::invalid(format!("fmu.{key}"), name, "must be a file name in resources/"));
        }
        Ok(name.to_string())
    }

    /// The model of the text of `fmu.json`, reading the files it names with `read`; with the GUID.
    pub fn from_files(fmu_text: &str, read: &dyn Fn(&str) -> CoreResult<String>) -> CoreResult<(Config, String)> {
        let v: serde_json::Value = serde_json::from_str(fmu_text)
            .map_err(|e| CoreError::invalid(FMU_FILE, "the file", format!("is not JSON ({e})")))?;
        let m = v.as_object().ok_or_else(|| CoreError::invalid(FMU_FILE, "the file", "is not an object"))?;
        let f = crate::envelope::Fields::new(m, "fmu");
        for k in m.keys() {
            if !["kind", "model", "clip_to_flow_range", "slave"].contains(&k.as_str()) {
                return Err(CoreError::invalid("fmu", k, "is not a known entry"));
            }
        }
        let model = Config::file_name(&f, "model")?;
        let text = read(&model)?;
        let cfg = match f.str("kind")? {
            "controller" => {
                let rig = RigFile::parse(&text, &model)?;
                if !rig.piston_velocity {
                    return Err(CoreError::invalid(
                        "rig.sensors.piston_velocity",
                        false,
                        "must be true: the slave measures the piston velocity (docs/fmi.md)",
                    ));
                }
                let slave = if f.has("slave") {
                    let name = Config::file_name(&f, "slave")?;
                    let spec = PlantSpec::parse(&read(&name)?, &name)?;
                    let period = 1.0 / rig.rate;
                    match spec.drive {
                        Drive::Slave { period_steps, .. }
                            if (period_steps as f64 * spec.dt - period).abs() <= 1e-9 * period => {}
                        _ => {
                            return Err(CoreError::invalid(
                                "slave.period",
                                format!("{:?}", spec.drive),
                                format!("must be the slave at the controller's period {period} s"),
                            ))
                        }
                    }
                    Some(spec)
                } else {
                    None
                };
                Config::Controller { rig, clip: f.bool("clip_to_flow_range")?, slave }
            }
            "plant" => Config::Plant { spec: PlantSpec::parse(&text, &model)? },
            other => return Err(CoreError::invalid("fmu.kind", other, "must be \"controller\" or \"plant\"")),
        };
        let guid = guid(&cfg.sha256(), fmu_text.as_bytes());
        Ok((cfg, guid))
    }

    /// The checksums of the model files, one per line.
    pub fn sha256(&self) -> String {
        match self {
            Config::Controller { rig, slave: None, .. } => rig.sha256.clone(),
            Config::Controller { rig, slave: Some(s), .. } => format!("{}\n{}", rig.sha256, s.sha256),
            Config::Plant { spec } => spec.sha256.clone(),
        }
    }

    /// The model's variables, in the order of `modelDescription.xml`.
    pub fn variables(&self) -> Vec<Var> {
        match self {
            Config::Controller { rig, clip, slave } => controller_vars(rig, *clip, slave.is_some()),
            Config::Plant { spec } => plant_vars(spec),
        }
    }

    /// The model at its start, with the variables' start values.
    pub fn instantiate(&self) -> CoreResult<Model> {
        Ok(match self {
            Config::Controller { rig, clip, slave } => Model::Controller(Controller::new(rig, *clip, slave.as_ref())?),
            Config::Plant { spec } => Model::Plant(PlantModel::new(spec)?),
        })
    }
}

/// The GUID of an FMU: the first 128 bits of SHA-256 over the model file's checksum
/// and the bytes of `fmu.json`, as {8-4-4-4-12} hex.
pub fn guid(model_sha256: &str, fmu_json: &[u8]) -> String {
    let mut text = model_sha256.as_bytes().to_vec();
    text.push(b'\n');
    text.extend_from_slice(fmu_json);
    let h = sha256_hex(&text);
    format!("{{{}-{}-{}-{}-{}}}", &h[..8], &h[8..12], &h[12..16], &h[16..20], &h[20..32])
}

fn controller_vars(rig: &RigFile, clip: bool, slave: bool) -> Vec<Var> {
    let mut v = Vec::new();
    let mut input = |name: &str, vr: u32, unit: &'static str, desc: &str, start: f64| {
        let mut x = var(name, vr, "input", "continuous", unit, desc);
        x.start = Some(start);
        v.push(x);
    };
    for (i, name) in rig.names.iter().enumerate() {
        let (unit, desc) = signal_meta(name);
        input(name, i as u32, unit, &format!("measured {desc}"), 0.0);
    }
    if slave {
        // the slave's own signals at the actuator (noise-free, every step); flow range and
        // delivered flow are the slave's (M14a, M36)
        input("slave_spool", C_SLAVE_SPOOL, "m", "spool position x6 at the valve (the slave's)", 0.0);
        input("slave_pressure", C_SLAVE_PRESSURE, "Pa", "load pressure P_L at the actuator (the slave's)", 0.0);
        input("slave_piston_velocity", C_SLAVE_PV, "m/s", "piston velocity x3 - x4 (the slave's)", 0.0);
    } else {
        let lo = "lowest flow the valve can deliver now (M14a; read with clip_to_flow_range)";
        input("flow_lo", C_FLOW_LO, "m.sqrt(Pa)", lo, -1e300);
        let hi = "highest flow the valve can deliver now (M14a; read with clip_to_flow_range)";
        input("flow_hi", C_FLOW_HI, "m.sqrt(Pa)", hi, 1e300);
        if rig.valve_flow {
            input("delivered_flow", C_DELIVERED, "m.sqrt(Pa)", "mean flow x6 w0 of the last period (M36)", 0.0);
        }
    }
    if slave {
        v.push(var(
            "valve_command",
            C_VALVE,
            "output",
            "discrete",
            "m",
            "the slave's valve input u (M13), held over the step",
        ));
        v.push(var(
            "tau_hat",
            C_TAU_HAT,
            "output",
            "discrete",
            "s",
            "the slave's estimate of the valve time constant (M14)",
        ));
    }
    v.push(var(
        "demand",
        C_DEMAND,
        "output",
        "discrete",
        "m.sqrt(Pa)",
        "start of the line the slave tracks over the period (M33)",
    ));
    v.push(var(
        "demand_next",
        C_DEMAND_NEXT,
        "output",
        "discrete",
        "m.sqrt(Pa)",
        "end of that line, one period later (M33)",
    ));
    v.push(var(
        "u_master",
        C_U_MASTER,
        "output",
        "discrete",
        "m.sqrt(Pa)",
        "the master's output u_k = K x_hat_k, before the delay (M28)",
    ));
    let units: [&'static str; N_STATES] = ["m", "m", "m/s", "m/s", "Pa"];
    for (i, unit) in units.into_iter().enumerate() {
        let desc = format!("filter estimate of x{} (M25)", i + 1);
        v.push(var(&format!("x_hat{}", i + 1), C_X_HAT + i as u32, "output", "discrete", unit, &desc));
    }
    let mut c =
        var("clip_to_flow_range", C_CLIP, "parameter", "fixed", "", "clip the held demand to [flow_lo, flow_hi] (M35)");
    c.ty = VarType::Boolean;
    c.start = Some(if clip { 1.0 } else { 0.0 });
    v.push(c);
    v
}

fn plant_vars(spec: &PlantSpec) -> Vec<Var> {
    let (car, act) = (spec.car, spec.act);
    let car_v = [car.ms, car.mu, car.ks, car.kt, car.cs, car.ct, car.g];
    let act_v = [act.ps, act.area, act.eta, act.alpha, act.beta, act.sigma, act.tau, act.w0_floor];
    let mut v = Vec::new();
    let mut param = |name: &str, vr: u32, unit: &'static str, desc: &str, start: f64| {
        let mut x = var(name, vr, "parameter", "fixed", unit, desc);
        x.start = Some(start);
        v.push(x);
    };
    for (i, (n, u, d)) in CAR.iter().enumerate() {
        param(n, i as u32, u, d, car_v[i]);
    }
    for (i, (n, u, d)) in ACT.iter().enumerate() {
        param(n, (CAR.len() + i) as u32, u, d, act_v[i]);
    }
    param("dt", P_DT, "s", "internal RK4 step", spec.dt);
    if act.xv_max.is_finite() {
        param("xv_max", P_XV_MAX, "m", "valve travel limit", act.xv_max);
    }
    if let Drive::Slave { params, period_steps } = spec.drive {
        let sv = [params.h1, params.gamma_tau, params.tau_hat0, params.tau_min, params.tau_max, params.xv_max];
        for (i, (n, u, d)) in SLAVE.iter().enumerate() {
            param(n, (CAR.len() + ACT.len() + i) as u32, u, d, sv[i]);
        }
        param(
            "demand_period",
            P_PERIOD,
            "s",
            "the master's sample period h: the slave latches demand, demand_next every h (M33)",
            period_steps as f64 * spec.dt,
        );
        let mut a = var("authority", P_AUTHORITY, "parameter", "fixed", "", "the authority-aware slave (M14a-M14d)");
        a.ty = VarType::Boolean;
        a.start = Some(if params.authority { 1.0 } else { 0.0 });
        v.push(a);
    }
    let mut input = |name: &str, vr: u32, unit: &'static str, desc: &str| {
        let mut x = var(name, vr, "input", "continuous", unit, desc);
        x.start = Some(0.0);
        v.push(x);
    };
    input("road_height", P_ROAD_HEIGHT, "m", "road height xr under the wheel (reported only)");
    input("road_velocity", P_ROAD_VELOCITY, "m/s", "road velocity xr', held over each internal step");
    match spec.drive {
        Drive::Valve => input("valve_command", P_VALVE, "m", "valve input u"),
        Drive::Slave { .. } => {
            input("demand", P_DEMAND, "m.sqrt(Pa)", "the master's demand at its last sample (M33)");
            input("demand_next", P_DEMAND_NEXT, "m.sqrt(Pa)", "the master's demand one period later (M33)");
        }
        Drive::Passive => {}
    }
    for (i, (n, u, d)) in PLANT_OUTPUTS.iter().enumerate() {
        let mut x = var(n, P_OUT + i as u32, "output", "continuous", u, d);
        if *n == "time_steps" {
            x.variability = "discrete";
        }
        v.push(x);
    }
    v
}

/// A model's state behind the FMI calls.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)] // one per FMU instance
pub enum Model {
    Controller(Controller),
    Plant(PlantModel),
}

/// Why a call failed: the FMI status it maps to and the message.
pub type StepResult<T> = Result<T, String>;

impl Model {
    pub fn set_real(&mut self, vr: u32, v: f64, initializing: bool) -> StepResult<()> {
        match self {
            Model::Controller(c) => c.set_real(vr, v),
            Model::Plant(p) => p.set_real(vr, v, initializing),
        }
    }

    pub fn get_real(&mut self, vr: u32) -> StepResult<f64> {
        match self {
            Model::Controller(c) => c.get_real(vr),
            Model::Plant(p) => p.get_real(vr),
        }
    }

    pub fn set_boolean(&mut self, vr: u32, v: bool, initializing: bool) -> StepResult<()> {
        match self {
            Model::Controller(c) if vr == C_CLIP => {
                if !initializing {
                    return Err(
                        "clip_to_flow_range is a fixed parameter: set it before fmi2ExitInitializationMode".into()
                    );
                }
                c.clip = v;
                c.invalidate();
                Ok(())
            }
            Model::Plant(p) if vr == P_AUTHORITY && p.has_slave() => {
                if !initializing {
                    return Err("authority is a fixed parameter: set it before fmi2ExitInitializationMode".into());
                }
                p.authority = v;
                p.plant = None;
                Ok(())
            }
            _ => Err(format!("no Boolean variable with value reference {vr}")),
        }
    }

    pub fn get_boolean(&self, vr: u32) -> StepResult<bool> {
        match self {
            Model::Controller(c) if vr == C_CLIP => Ok(c.clip),
            Model::Plant(p) if vr == P_AUTHORITY && p.has_slave() => Ok(p.authority),
            _ => Err(format!("no Boolean variable with value reference {vr}")),
        }
    }

    /// At the end of the initialization: the model as its parameters define it.
    pub fn exit_initialization(&mut self) -> StepResult<()> {
        match self {
            Model::Controller(_) => Ok(()),
            Model::Plant(p) => p.plant_mut().map(|_| ()),
        }
    }

    /// One communication step of `h` seconds from the current point.
    pub fn do_step(&mut self, h: f64) -> StepResult<()> {
        match self {
            Model::Controller(c) => c.do_step(h),
            Model::Plant(p) => p.do_step(h),
        }
    }
}

/// The controller FMU's state.
#[derive(Debug)]
pub struct Controller {
    master: ObserverMaster,
    /// The state before the sample of the current point (taken again on a new input).
    before: ObserverMaster,
    evaluated: bool,
    /// Whether the evaluation of the current point took a master sample.
    sampled: bool,
    y: Vec<f64>,
    lo: f64,
    hi: f64,
    delivered: Option<f64>,
    valve_flow: bool,
    clip: bool,
    rate: f64,
    demand: f64,
    demand_next: f64,
    u: f64,
    /// With the slave inside (rust/valve_loop.rs): its state, measurements, the state after
    /// the evaluated step and the valve input of it.
    slave: Option<SlaveLoop>,
    meas: SlaveMeasure,
    next: Option<SlaveLoop>,
    valve: f64,
}

impl Controller {
    fn new(rig: &RigFile, clip: bool, slave: Option<&PlantSpec>) -> CoreResult<Self> {
        Ok(Controller {
            master: rig.master.clone(),
            before: rig.master.clone(),
            evaluated: false,
            sampled: false,
            y: vec![0.0; rig.names.len()],
            lo: -1e300,
            hi: 1e300,
            delivered: (rig.valve_flow && slave.is_none()).then_some(0.0),
            valve_flow: rig.valve_flow,
            clip,
            rate: rig.rate,
            demand: 0.0,
            demand_next: 0.0,
            u: 0.0,
            slave: slave.map(SlaveLoop::new).transpose()?,
            meas: SlaveMeasure::default(),
            next: None,
            valve: 0.0,
        })
    }

    /// Forget the evaluation of the current point (an input changed): back to the state before it.
    fn invalidate(&mut self) {
        if self.evaluated {
            if self.sampled {
                self.master.restore(&self.before);
            }
            self.evaluated = false;
        }
    }

    fn set_real(&mut self, vr: u32, v: f64) -> StepResult<()> {
        if !v.is_finite() {
            return Err(format!("input {} must be finite, got {v}", self.name(vr)));
        }
        let m = self.y.len() as u32;
        let slave = self.slave.is_some();
        match vr {
            _ if vr < m => self.y[vr as usize] = v,
            C_FLOW_LO if !slave => self.lo = v,
            C_FLOW_HI if !slave => self.hi = v,
            C_DELIVERED if self.delivered.is_some() => self.delivered = Some(v),
            C_SLAVE_SPOOL if slave => self.meas.spool = v,
            C_SLAVE_PRESSURE if slave => self.meas.pressure = v,
            C_SLAVE_PV if slave => self.meas.piston_velocity = v,
            _ => return Err(format!("no Real input with value reference {vr}")),
        }
        self.invalidate();
        Ok(())
    }

    fn name(&self, vr: u32) -> String {
        match vr {
            C_FLOW_LO => "flow_lo".into(),
            C_FLOW_HI => "flow_hi".into(),
            C_DELIVERED => "delivered_flow".into(),
            C_SLAVE_SPOOL => "slave_spool".into(),
            C_SLAVE_PRESSURE => "slave_pressure".into(),
            C_SLAVE_PV => "slave_piston_velocity".into(),
            _ => format!("with value reference {vr}"),
        }
    }

    /// The master's sample on the current inputs, with the flow range and delivered flow.
    fn sample(&mut self, range: Option<(f64, f64)>, delivered: Option<f64>) -> StepResult<()> {
        if let Some((lo, hi)) = range {
            if lo > hi {
                return Err(format!("flow_lo = {lo} is above flow_hi = {hi}"));
            }
        }
        self.before.restore(&self.master);
        let prev = self.master.held();
        let u = self.master.step_in(&self.y, range, delivered).map_err(|e| e.to_string())?;
        // (M33) the ends of the slave's line: v_k to v_{k+1} (d >= 1), v_{k-1} to v_k (d = 0).
        (self.demand, self.demand_next) = if self.master.delay_samples() == 0 {
            (prev, self.master.held())
        } else {
            (self.master.held(), self.master.held_next())
        };
        self.u = u;
        self.sampled = true;
        Ok(())
    }

    /// What the current point computes, on the current inputs (once): the master's sample
    /// (at every point without the slave; every N-th step with it) and the slave's step.
    fn evaluate(&mut self) -> StepResult<()> {
        if self.evaluated {
            return Ok(());
        }
        self.sampled = false;
        match self.slave {
            None => self.sample(self.clip.then_some((self.lo, self.hi)), self.delivered)?,
            Some(sl) => {
                let mut ends = None;
                if sl.due() {
                    let range = self.clip.then(|| sl.flow_range(&self.meas));
                    self.sample(range, self.valve_flow.then(|| sl.delivered()))?;
                    ends = Some((self.demand, self.demand_next));
                }
                let (next, u) = sl.step(&self.meas, ends).map_err(|e| {
                    if self.sampled {
                        self.master.restore(&self.before);
                    }
                    e.to_string()
                })?;
                (self.next, self.valve) = (Some(next), u);
            }
        }
        self.evaluated = true;
        Ok(())
    }

    fn get_real(&mut self, vr: u32) -> StepResult<f64> {
        let m = self.y.len() as u32;
        let slave = self.slave.is_some();
        Ok(match vr {
            _ if vr < m => self.y[vr as usize],
            C_FLOW_LO if !slave => self.lo,
            C_FLOW_HI if !slave => self.hi,
            C_DELIVERED if self.delivered.is_some() => self.delivered.unwrap_or(0.0),
            C_SLAVE_SPOOL if slave => self.meas.spool,
            C_SLAVE_PRESSURE if slave => self.meas.pressure,
            C_SLAVE_PV if slave => self.meas.piston_velocity,
            C_DEMAND | C_DEMAND_NEXT | C_U_MASTER | C_VALVE => {
                self.evaluate()?;
                match vr {
                    C_DEMAND => self.demand,
                    C_DEMAND_NEXT => self.demand_next,
                    C_U_MASTER => self.u,
                    _ if slave => self.valve,
                    _ => return Err(format!("no Real variable with value reference {vr}")),
                }
            }
            C_TAU_HAT if slave => self.slave.map_or(f64::NAN, |s| s.tau_hat()),
            _ if (C_X_HAT..C_X_HAT + N_STATES as u32).contains(&vr) => {
                self.evaluate()?;
                self.master.x_hat()[(vr - C_X_HAT) as usize]
            }
            _ => return Err(format!("no Real variable with value reference {vr}")),
        })
    }

    fn do_step(&mut self, h: f64) -> StepResult<()> {
        let (period, what) = match &self.slave {
            Some(s) => (s.dt(), "the slave's step dt"),
            None => (1.0 / self.rate, "the controller's sample period"),
        };
        let Some(m) = whole_multiple(h, period) else {
            return Err(format!("the communication step {h} s is not a whole multiple of {what} {period} s"));
        };
        for _ in 0..m {
            self.evaluate()?;
            if self.slave.is_some() {
                self.slave = self.next.take();
            }
            self.evaluated = false;
        }
        Ok(())
    }
}

/// The plant FMU's state: its parameters until the initialization ends, then the plant.
#[derive(Debug)]
pub struct PlantModel {
    spec: PlantSpec,
    /// Parameter values by value reference (0.. of CAR, ACT, SLAVE; dt, xv_max, period).
    params: Vec<f64>,
    authority: bool,
    inputs: PlantInputs,
    plant: Option<Plant>,
}

impl PlantModel {
    fn new(spec: &PlantSpec) -> CoreResult<Self> {
        let mut params = vec![f64::NAN; 34];
        for v in plant_vars(spec) {
            if v.causality == "parameter" && v.ty == VarType::Real {
                params[v.vr as usize] = v.start.unwrap_or(f64::NAN);
            }
        }
        let authority = matches!(spec.drive, Drive::Slave { params, .. } if params.authority);
        let mut m = PlantModel { spec: spec.clone(), params, authority, inputs: PlantInputs::default(), plant: None };
        m.plant_mut().map_err(|e| CoreError::invalid("plant", "the file", e))?;
        Ok(m)
    }

    fn has_slave(&self) -> bool {
        matches!(self.spec.drive, Drive::Slave { .. })
    }

    fn is_param(&self, vr: u32) -> bool {
        let n_base = (CAR.len() + ACT.len()) as u32;
        vr < n_base
            || vr == P_DT
            || (vr == P_XV_MAX && self.spec.act.xv_max.is_finite())
            || (self.has_slave() && ((n_base..n_base + SLAVE.len() as u32).contains(&vr) || vr == P_PERIOD))
    }

    /// The plant of the current parameters (built again after a parameter changed).
    fn plant_mut(&mut self) -> StepResult<&mut Plant> {
        if self.plant.is_none() {
            let p = &self.params;
            let car = crate::params::Car { ms: p[0], mu: p[1], ks: p[2], kt: p[3], cs: p[4], ct: p[5], g: p[6] };
            let act = crate::params::Actuator {
                ps: p[7],
                area: p[8],
                eta: p[9],
                alpha: p[10],
                beta: p[11],
                sigma: p[12],
                tau: p[13],
                w0_floor: p[14],
                xv_max: if self.spec.act.xv_max.is_finite() { p[P_XV_MAX as usize] } else { f64::INFINITY },
            };
            let dt = p[P_DT as usize];
            let drive = match self.spec.drive {
                Drive::Slave { params, .. } => {
                    let s = crate::params::SlaveParams {
                        h1: p[15],
                        gamma_tau: p[16],
                        tau_hat0: p[17],
                        tau_min: p[18],
                        tau_max: p[19],
                        xv_max: p[20],
                        authority: self.authority,
                        ..params
                    };
                    let n = crate::plant::whole_steps("demand_period", p[P_PERIOD as usize], dt)
                        .map_err(|e| e.to_string())?;
                    Drive::Slave { params: s, period_steps: n }
                }
                d => d,
            };
            let mut plant = Plant::new(&car, &act, drive, dt, [0.0; 6]).map_err(|e| e.to_string())?;
            plant.set_inputs(self.inputs).map_err(|e| e.to_string())?;
            self.plant = Some(plant);
        }
        Ok(self.plant.as_mut().expect("built above"))
    }

    fn set_real(&mut self, vr: u32, v: f64, initializing: bool) -> StepResult<()> {
        if !v.is_finite() {
            return Err(format!("value reference {vr} must be finite, got {v}"));
        }
        if self.is_param(vr) {
            if !initializing {
                return Err(format!(
                    "value reference {vr} is a fixed parameter: set it before fmi2ExitInitializationMode"
                ));
            }
            self.params[vr as usize] = v;
            self.plant = None;
            return Ok(());
        }
        let mut inputs = self.inputs;
        match vr {
            P_ROAD_HEIGHT => inputs.road_height = v,
            P_ROAD_VELOCITY => inputs.road_velocity = v,
            P_VALVE if self.spec.drive == Drive::Valve => inputs.valve_command = v,
            P_DEMAND if self.has_slave() => inputs.demand = v,
            P_DEMAND_NEXT if self.has_slave() => inputs.demand_next = v,
            _ => return Err(format!("no settable Real variable with value reference {vr}")),
        }
        self.inputs = inputs;
        if let Some(p) = self.plant.as_mut() {
            p.set_inputs(inputs).map_err(|e| e.to_string())?;
        }
        Ok(())
    }

    fn get_real(&mut self, vr: u32) -> StepResult<f64> {
        if self.is_param(vr) {
            return Ok(self.params[vr as usize]);
        }
        let i = self.inputs;
        match vr {
            P_ROAD_HEIGHT => return Ok(i.road_height),
            P_ROAD_VELOCITY => return Ok(i.road_velocity),
            P_VALVE if self.spec.drive == Drive::Valve => return Ok(i.valve_command),
            P_DEMAND if self.has_slave() => return Ok(i.demand),
            P_DEMAND_NEXT if self.has_slave() => return Ok(i.demand_next),
            _ => {}
        }
        let plant = self.plant_mut()?;
        let o = plant.outputs();
        let k = vr.wrapping_sub(P_OUT) as usize;
        Ok(match k {
            0..=5 => o.x[k],
            6 => o.x[0],
            7 => o.body_acc,
            8 => o.wheel_acc,
            9 => o.tire_load_ratio,
            10 => o.load_pressure,
            11 => o.force,
            12 => o.x[5],
            13 => o.x[2] - o.x[3],
            14 => o.valve_input,
            15 => o.tau_hat,
            16 => o.flow_lo,
            17 => o.flow_hi,
            18 => o.delivered_flow,
            19 => plant.steps() as f64,
            _ => return Err(format!("no Real variable with value reference {vr}")),
        })
    }

    fn do_step(&mut self, h: f64) -> StepResult<()> {
        let plant = self.plant_mut()?;
        let n = plant.steps_in(h).ok_or_else(|| {
            format!(
                "the communication step {h} s is not a whole multiple (>= 1) of the internal step dt = {} s",
                plant.dt()
            )
        })?;
        plant.advance(n).map_err(|e| e.to_string())
    }
}
