//! One closed-loop run (docs/model.md sec. 7): at the start of each step the
//! controller is evaluated and held, the delay line advances, metrics and the
//! (optional, decimated) trajectory are sampled, then RK4 advances the plant.

use crate::cancel::Cancel;
use crate::delay::DelayLine;
use crate::error::{positive, CoreError, CoreResult};
use crate::estimator::MAX_SENSORS;
use crate::faults::FaultInjector;
use crate::limits::{DIVERGENCE_BOUND, MAX_RECORDED, MAX_STEPS};
use crate::metrics::{Metrics, MetricsAcc, Scales};
use crate::monitor::{Alarm, Monitor};
use crate::params::SlaveParams;
use crate::params::State;
use crate::params::{Actuator, Car};
use crate::preview::{Preview, PreviewRun};
use crate::road::{Road, RoadFeed, FEED_BLOCK};
use crate::sensing::{SensedLoop, SensingRun};
use crate::sensors::SensorNoise;
use crate::slave::{adapt, law};
use crate::step::{advance, dot5, start, start_exact, Coef, Start};

/// What drives the valve.
#[derive(Clone, Debug, PartialEq)]
pub enum Controller {
    /// A conventional suspension: no actuator force at all (x5 = x6 = 0).
    Passive,
    /// A prescribed valve input u_k, one sample per step.
    Valve(Vec<f64>),
    /// u = 0 throughout: the closed valve, the seed's "open-loop" case (the
    /// bits of `Valve(vec![0.0; n_steps])`, without holding n_steps samples).
    ClosedValve,
    /// The master-slave law (docs/model.md sec. 6).
    MasterSlave(SlaveParams),
}

/// Run settings.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    pub dt: f64,
    pub n_steps: usize,
    /// Input delay in steps (see `delay::delay_steps`).
    pub delay_steps: usize,
    /// Keep every `decimate`-th sample of the trajectory.
    pub decimate: usize,
    /// Whether to store the trajectory (single runs) or only metrics (batches).
    pub record: bool,
    /// zmax [m] of the deflection ratio (seed eq. 8).
    pub zmax: f64,
    /// Force scale [N] of the force ratio.
    pub force_limit: f64,
    pub x0: State,
    /// The sensors, filter and sampled master (rust/sensing.rs), in place of the
    /// full-state master; only with `Controller::MasterSlave`, whose `k` it uses.
    pub sensing: Option<SensingRun>,
    /// The road preview's feedforward on the full-state master (rust/preview.rs, M41).
    pub preview: Option<Preview>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt: 1e-4,
            n_steps: 30_000,
            delay_steps: 0,
            decimate: 1,
            record: true,
            zmax: 0.08,
            force_limit: 1500.0,
            x0: State::zeros(),
            sensing: None,
            preview: None,
        }
    }
}

/// Recorded samples, at t_k = k dt for k = 0, d, 2d, ... (d = decimate).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    pub t: Vec<f64>,
    /// Row-major, 6 per sample.
    pub states: Vec<f64>,
    /// Valve input held over the step that starts at t.
    pub u: Vec<f64>,
    /// Delayed master output u_hat_d = K x(t - tau) [m sqrt(Pa)].
    pub u_desired: Vec<f64>,
    /// Actuator force S x5 / eta [N].
    pub force: Vec<f64>,
    pub tau_hat: Vec<f64>,
    pub body_acc: Vec<f64>,
    /// Tracking error e = x6 w0 - u_hat_d.
    pub error: Vec<f64>,
    /// Road height xr [m].
    pub road: Vec<f64>,
    /// With sensing: the measurements y_k of every controller sample (not
    /// decimated), row-major, m per sample, bias and noise included.
    pub y: Vec<f64>,
    /// With sensing: the master's output u_k = K x̂_k of every sample (M28).
    pub u_master: Vec<f64>,
    /// With sensing and the authority-aware slave: the valve's flow range
    /// (lo, hi) at every sample (M14a), the filter's clip (M35); row-major.
    pub flow_range: Vec<f64>,
    /// With sensing and `valve_flow`: the mean flow x6·w0 of the period before
    /// every sample, which the filter predicted with (M36) [m·√Pa].
    pub delivered: Vec<f64>,
}

impl Trajectory {
    fn with_capacity(n: usize) -> Self {
        Trajectory {
            t: Vec::with_capacity(n),
            states: Vec::with_capacity(6 * n),
            u: Vec::with_capacity(n),
            u_desired: Vec::with_capacity(n),
            force: Vec::with_capacity(n),
            tau_hat: Vec::with_capacity(n),
            body_acc: Vec::with_capacity(n),
            error: Vec::with_capacity(n),
            road: Vec::with_capacity(n),
            y: Vec::new(),
            u_master: Vec::new(),
            flow_range: Vec::new(),
            delivered: Vec::new(),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct SimOutput {
    pub trajectory: Option<Trajectory>,
    pub metrics: Metrics,
    /// With a fault monitor: the fault it found, if any; the strut's bypass opened
    /// at the end of that sample's step (M40).
    pub alarm: Option<Alarm>,
    /// The onsets of the sensing's faults in this run [s] (M38), in their order.
    pub fault_onsets: Vec<f64>,
}

pub fn validate(car: &Car, act: &Actuator, ctrl: &Controller, road: &Road, cfg: &SimConfig) -> CoreResult<()> {
    car.validated()?;
    act.validated()?;
    positive("dt", cfg.dt)?;
    if cfg.n_steps == 0 || cfg.n_steps > MAX_STEPS {
        return Err(CoreError::invalid("n_steps", cfg.n_steps, format!("must be in 1..={MAX_STEPS}")));
    }
    if cfg.decimate == 0 {
        return Err(CoreError::invalid("decimate", cfg.decimate, "must be >= 1"));
    }
    if cfg.record && cfg.n_steps / cfg.decimate + 1 > MAX_RECORDED {
        return Err(CoreError::invalid(
            "n_steps",
            cfg.n_steps,
            format!("with decimate = {} would record more than {MAX_RECORDED} samples; raise decimate", cfg.decimate),
        ));
    }
    positive("zmax", cfg.zmax)?;
    positive("force_limit", cfg.force_limit)?;
    for i in 0..6 {
        crate::error::finite(&format!("x0[{i}]"), cfg.x0[i])?;
    }
    road.check_run(cfg.n_steps, cfg.dt)?;
    match ctrl {
        Controller::Passive | Controller::ClosedValve => {}
        Controller::Valve(u) => {
            if u.len() < cfg.n_steps {
                return Err(CoreError::invalid(
                    "valve command length",
                    u.len(),
                    format!("is shorter than the run's n_steps = {}", cfg.n_steps),
                ));
            }
            if let Some(i) = u.iter().position(|v| !v.is_finite()) {
                return Err(CoreError::invalid(format!("valve command[{i}]"), u[i], "must be finite"));
            }
        }
        Controller::MasterSlave(p) => {
            p.validated()?;
        }
    }
    if let Some(pv) = &cfg.preview {
        if !matches!(ctrl, Controller::MasterSlave(_)) || cfg.sensing.is_some() {
            return Err(CoreError::invalid("preview", "given", "needs the full-state master-slave controller"));
        }
        pv.check_road(road, cfg.n_steps)?; // the gains, and a road that covers the window
    }
    if let Some(sr) = &cfg.sensing {
        let Controller::MasterSlave(p) = ctrl else {
            return Err(CoreError::invalid("sensing", "given", "needs the master-slave controller"));
        };
        let mats = sr.sensing.validated(p.k.as_slice(), cfg.delay_steps)?;
        let n = sr.sensing.samples_of(cfg.n_steps);
        if cfg.record && n.saturating_mul(mats.sensors() + 1) > MAX_RECORDED {
            return Err(CoreError::invalid(
                "n_steps",
                cfg.n_steps,
                format!("would record more than {MAX_RECORDED} controller samples and measurements"),
            ));
        }
    }
    Ok(())
}

/// One run. Inputs are validated first; the loop itself cannot fail, and a
/// run whose state blows up ends early with `metrics.diverged_at` set.
pub fn simulate(car: &Car, act: &Actuator, ctrl: &Controller, road: &Road, cfg: &SimConfig) -> CoreResult<SimOutput> {
    simulate_cancellable(car, act, ctrl, road, cfg, Cancel::never())
}

/// [`simulate`] that stops with `CoreError::Interrupted` (and nothing else)
/// soon after `cancel` is set: it is polled every `road::FEED_BLOCK` steps.
pub fn simulate_cancellable(
    car: &Car,
    act: &Actuator,
    ctrl: &Controller,
    road: &Road,
    cfg: &SimConfig,
    cancel: &Cancel,
) -> CoreResult<SimOutput> {
    validate(car, act, ctrl, road, cfg)?;
    run(car, act, ctrl, road, cfg, cancel).ok_or(CoreError::Interrupted)
}

/// One validated run; None if `cancel` was set before it ended.
pub(crate) fn run(
    car: &Car,
    act: &Actuator,
    ctrl: &Controller,
    road: &Road,
    cfg: &SimConfig,
    cancel: &Cancel,
) -> Option<SimOutput> {
    let passive = matches!(ctrl, Controller::Passive);
    let slave = match ctrl {
        Controller::MasterSlave(p) => Some(*p),
        _ => None,
    };
    let mut x: [f64; 6] = std::array::from_fn(|i| cfg.x0[i]);
    if passive {
        x[4] = 0.0;
        x[5] = 0.0;
    }
    let mut r = Run {
        c: Coef::new(car, act, slave.as_ref(), passive, cfg.dt),
        act,
        ctrl,
        feed: road.feed(cfg.dt, cfg.n_steps).expect("validated road"),
        cfg,
        x,
        tau_hat: slave.map_or(f64::NAN, |p| p.tau_hat0),
        delay: DelayLine::new(if slave.is_some() { ring_len(cfg.delay_steps, cfg.n_steps) } else { 0 }),
        acc: MetricsAcc::new(cfg.dt, Scales::new(car, act, cfg.zmax, cfg.force_limit)),
        traj: if cfg.record { Some(Trajectory::with_capacity(cfg.n_steps / cfg.decimate + 1)) } else { None },
        diverged_at: f64::NAN,
        sensed: sensed_loop(ctrl, cfg),
        eta: act.eta,
        injector: cfg.sensing.as_ref().filter(|s| !s.sensing.faults.is_empty()).map(|s| s.sensing.faults(s.run_index)),
        monitor: cfg.sensing.as_ref().and_then(|s| s.sensing.monitor(cfg.dt)),
        bypass: Coef::new(car, act, slave.as_ref(), true, cfg.dt),
        trip: false,
        bypassed: false,
        travel: 0.0,
        preview: cfg
            .preview
            .as_ref()
            .map(|p| PreviewRun::new(p, road, cfg.dt, cfg.n_steps).expect("validated preview")),
    };
    let isa = Isa::detect();
    let n = cfg.n_steps;
    // The road comes in blocks of FEED_BLOCK steps (road.rs, RoadFeed): O(block)
    // memory whatever the run's length. Within a block the loop runs speculative
    // steps (step.rs, SPEC) until a guess fails, then that step is finished
    // exactly and the loop resumes. The exact code lives outside the hot loop,
    // which keeps it small enough for the registers. The cancellation flag is
    // polled once a block (a relaxed load every FEED_BLOCK steps: free).
    let mut k = 0;
    'run: while k <= n {
        if cancel.is_cancelled() {
            return None;
        }
        cancel.progress(k);
        // The last block holds the last two samples (RoadFeed::next_window).
        let k1 = if k + FEED_BLOCK >= n { n + 1 } else { k + FEED_BLOCK };
        r.feed.next_window(k, k1);
        while k < k1 {
            // SAFETY (the calls): `Isa::detect` picked copies this CPU runs.
            match unsafe { (isa.hot)(&mut r, k, k1) } {
                Stop::End => break 'run,
                Stop::Continue => k = k1,
                Stop::Switch(kk) => k = kk,
                Stop::Restart(kk) => match unsafe { (isa.exact)(&mut r, kk) } {
                    Stop::Continue | Stop::Switch(_) => k = kk + 1,
                    _ => break 'run,
                },
                Stop::Pending(kk, p) => {
                    if unsafe { (isa.finish)(&mut r, kk, p) } {
                        break 'run;
                    }
                    k = kk + 1;
                }
            }
        }
    }
    cancel.progress(n);
    let alarm = r.monitor.as_ref().and_then(Monitor::alarm);
    let fault_onsets = r.injector.as_ref().map_or_else(Vec::new, |i| i.onsets().to_vec());
    let mut metrics = r.acc.finish(r.tau_hat, r.diverged_at);
    metrics.bypass_at = alarm.map_or(f64::NAN, |a| a.time);
    Some(SimOutput { trajectory: r.traj, metrics, alarm, fault_onsets })
}

/// The sampled master and the noise of a run with sensing (validated).
fn sensed_loop(ctrl: &Controller, cfg: &SimConfig) -> Option<(SensedLoop<f64>, SensorNoise)> {
    let (Some(sr), Controller::MasterSlave(p)) = (&cfg.sensing, ctrl) else { return None };
    let mats = sr.sensing.validated(p.k.as_slice(), cfg.delay_steps).expect("validated sensing");
    // SAFETY: f64 arithmetic.
    let lp = unsafe { SensedLoop::new(&sr.sensing, mats, cfg.n_steps, cfg.dt) };
    Some((lp, sr.sensing.noise(sr.run_index)))
}

/// Entries of a run's delay line: the delay, but at most n_steps + 1. A longer
/// delay only ever returns the zero history (M17: the master's output reaches
/// the slave after the run has ended), which a line of n_steps + 1 entries also
/// does, with the same bits: memory O(min(delay, steps)).
pub(crate) fn ring_len(delay_steps: usize, n_steps: usize) -> usize {
    delay_steps.min(n_steps.saturating_add(1))
}

/// A run's state between steps, and what it needs.
struct Run<'a> {
    c: Coef<f64>,
    act: &'a Actuator,
    ctrl: &'a Controller,
    /// The road, a block at a time (`RoadFeed::window`: the road itself, or a
    /// streamed road's heights of the block).
    feed: RoadFeed<'a>,
    cfg: &'a SimConfig,
    x: [f64; 6],
    tau_hat: f64,
    delay: DelayLine,
    acc: MetricsAcc,
    traj: Option<Trajectory>,
    diverged_at: f64,
    /// With sensing: the sampled master and the run's noise.
    sensed: Option<(SensedLoop<f64>, SensorNoise)>,
    eta: f64,
    /// With sensing: the run's faults (M38) and the fault monitor (M39).
    injector: Option<FaultInjector>,
    monitor: Option<Monitor>,
    /// The coefficients of the car with the strut's bypass open (M40: the passive
    /// car's), whether the monitor has just found a fault (the bypass opens at the
    /// end of the step), and whether it is open.
    bypass: Coef<f64>,
    trip: bool,
    bypassed: bool,
    /// ∫(x3 − x4) dt since the last sample, for the monitor's travel test (M39).
    travel: f64,
    /// The road preview's feedforward (M41), with the full-state master only.
    preview: Option<PreviewRun<'a>>,
}

/// Why `steps` returned.
enum Stop {
    /// The run is over (n_steps reached or diverged).
    End,
    /// k_end reached (the end of a road block, or the one exact step), the run goes on.
    Continue,
    /// The bypass opened at the end of the step before this one (M40): the run
    /// goes on from it with the passive car's loop.
    Switch(usize),
    /// Step k's start guessed the w0 floor wrong; nothing of step k was done.
    Restart(usize),
    /// Step k's RK4 guessed wrong; step k is done up to its `advance`.
    Pending(usize, Pending),
}

/// What finishing a step needs after its controller and samples are done.
struct Pending {
    st: Start<f64>,
    du: f64,
    rd_mid: f64,
    rd_end: f64,
    tau_hat_dot: f64,
}

/// The copies of the loop for one instruction set.
struct Isa {
    hot: unsafe fn(&mut Run<'_>, usize, usize) -> Stop,
    exact: unsafe fn(&mut Run<'_>, usize) -> Stop,
    finish: unsafe fn(&mut Run<'_>, usize, Pending) -> bool,
}

/// `steps` monomorphised on the controller kind and on recording, so that the
/// hot loop carries no per-step dispatch on either.
macro_rules! by_kind {
    ($r:expr, $spec:literal, $k0:expr, $k1:expr) => {
        match ($r.ctrl, $r.traj.is_some()) {
            (_, false) if $r.bypassed => steps::<$spec, PASSIVE, false>($r, $k0, $k1),
            (_, true) if $r.bypassed => steps::<$spec, PASSIVE, true>($r, $k0, $k1),
            (Controller::MasterSlave(p), false) if $r.sensed.is_some() && p.authority => {
                steps::<$spec, OBS_AUTH, false>($r, $k0, $k1)
            }
            (Controller::MasterSlave(p), true) if $r.sensed.is_some() && p.authority => {
                steps::<$spec, OBS_AUTH, true>($r, $k0, $k1)
            }
            (Controller::MasterSlave(_), false) if $r.sensed.is_some() => steps::<$spec, OBS, false>($r, $k0, $k1),
            (Controller::MasterSlave(_), true) if $r.sensed.is_some() => steps::<$spec, OBS, true>($r, $k0, $k1),
            (Controller::MasterSlave(p), false) if p.authority => steps::<$spec, MS_AUTH, false>($r, $k0, $k1),
            (Controller::MasterSlave(p), true) if p.authority => steps::<$spec, MS_AUTH, true>($r, $k0, $k1),
            (Controller::MasterSlave(_), false) => steps::<$spec, MS, false>($r, $k0, $k1),
            (Controller::MasterSlave(_), true) => steps::<$spec, MS, true>($r, $k0, $k1),
            (Controller::Valve(_) | Controller::ClosedValve, false) => steps::<$spec, VALVE, false>($r, $k0, $k1),
            (Controller::Valve(_) | Controller::ClosedValve, true) => steps::<$spec, VALVE, true>($r, $k0, $k1),
            (Controller::Passive, false) => steps::<$spec, PASSIVE, false>($r, $k0, $k1),
            (Controller::Passive, true) => steps::<$spec, PASSIVE, true>($r, $k0, $k1),
        }
    };
}

const PASSIVE: u8 = 0;
const VALVE: u8 = 1;
const MS: u8 = 2;
/// The authority-aware slave (docs/model.md sec. 6.4). Speculation stays on: the
/// law reads only the stage-1 values, which a step uses only once `start_exact`
/// has confirmed them (else the step restarts exactly), and a failed RK4 guess
/// finishes the step with the same held u (`Pending`), clipped or not.
const MS_AUTH: u8 = 3;
/// The sampled observer-based master (rust/sensing.rs), with the seed's slave or
/// the authority-aware one. Speculation stays on: a sample is taken once step
/// k's start is confirmed, and neither a restart (before it) nor a pending
/// finish (after it) repeats it.
const OBS: u8 = 4;
const OBS_AUTH: u8 = 5;

macro_rules! isa_copies {
    ($hot:ident, $exact:ident, $finish:ident $(, $feat:literal)?) => {
        $(#[cfg(target_arch = "x86_64")] #[target_feature(enable = $feat)])?
        unsafe fn $hot(r: &mut Run<'_>, k: usize, k_end: usize) -> Stop {
            by_kind!(r, true, k, k_end)
        }
        $(#[cfg(target_arch = "x86_64")] #[target_feature(enable = $feat)])?
        unsafe fn $exact(r: &mut Run<'_>, k: usize) -> Stop {
            by_kind!(r, false, k, k + 1)
        }
        $(#[cfg(target_arch = "x86_64")] #[target_feature(enable = $feat)])?
        unsafe fn $finish(r: &mut Run<'_>, k: usize, p: Pending) -> bool {
            let xn = advance::<f64, false>(&r.c, &r.x, &p.st, p.du, p.rd_mid, p.rd_end).0;
            let (mut x, mut tau_hat, mut diverged_at) = (r.x, r.tau_hat, r.diverged_at);
            let end = commit(r, &mut x, &mut tau_hat, &mut diverged_at, xn, p.tau_hat_dot, k);
            open_bypass(&mut r.trip, &mut r.bypassed, &mut r.c, &r.bypass, &mut x);
            (r.x, r.tau_hat, r.diverged_at) = (x, tau_hat, diverged_at);
            end
        }
    };
}

// Elsewhere `f64::mul_add` is still one rounding (libm's fma): same bits, slower.
isa_copies!(hot_plain, exact_plain, finish_plain);
// With hardware FMA (the wheel's baseline is plain x86-64).
isa_copies!(hot_fma, exact_fma, finish_fma, "fma");

impl Isa {
    fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("fma") {
            return Isa { hot: hot_fma, exact: exact_fma, finish: finish_fma };
        }
        Isa { hot: hot_plain, exact: exact_plain, finish: finish_plain }
    }
}

/// At the end of a step whose sample found a fault (M39): the bypass joins the
/// chambers (M40), P_L = 0 from now on, the spool is idle, and the car is the
/// passive car (ks, cs), with the same arithmetic. Takes the run's fields apart
/// so that it can run while the road's block is borrowed.
#[inline(always)]
fn open_bypass(trip: &mut bool, bypassed: &mut bool, c: &mut Coef<f64>, bypass: &Coef<f64>, x: &mut [f64; 6]) {
    if *trip {
        *trip = false;
        *bypassed = true;
        *c = *bypass;
        x[4] = 0.0;
        x[5] = 0.0;
    }
}

/// x <- xn, the adaptation step and the divergence check at the end of step k;
/// true when the run is over.
#[inline(always)]
fn commit(
    r: &Run<'_>,
    x: &mut [f64; 6],
    tau_hat: &mut f64,
    diverged_at: &mut f64,
    xn: [f64; 6],
    tau_hat_dot: f64,
    k: usize,
) -> bool {
    *x = xn;
    if matches!(r.ctrl, Controller::MasterSlave(_)) {
        // SAFETY: f64 arithmetic.
        *tau_hat = unsafe { adapt(&r.c, *tau_hat, tau_hat_dot) };
    }
    if !x.iter().all(|v| v.abs() < DIVERGENCE_BOUND) {
        *diverged_at = (k + 1) as f64 * r.cfg.dt;
        return true;
    }
    false
}

/// Steps k0.. until k_end (exclusive; within the road's block), the
/// run's end, or (SPEC) a wrong guess. The state is held in locals inside the
/// loop and written back on return.
#[inline(always)]
fn steps<const SPEC: bool, const KIND: u8, const REC: bool>(r: &mut Run<'_>, k0: usize, k_end: usize) -> Stop {
    let (c, act, ctrl, cfg) = (r.c, r.act, r.ctrl, r.cfg);
    let (road, base) = r.feed.window();
    let (dt, n) = (cfg.dt, cfg.n_steps);
    let (mut x, mut tau_hat, mut diverged_at) = (r.x, r.tau_hat, r.diverged_at);
    macro_rules! ret {
        ($s:expr) => {{
            (r.x, r.tau_hat, r.diverged_at) = (x, tau_hat, diverged_at);
            return $s;
        }};
    }
    // SAFETY (every `unsafe` below): `Arith` for f64 is plain f64 arithmetic.
    for k in k0..k_end {
        // Road at the three stage times of step k; the last sample (k = n) is the
        // end of step n - 1 (a profile has no segment n). `base`: RoadFeed::window.
        let [xr, xrd0, rd_mid, rd_end] = if k < n {
            road.step(k - base, dt)
        } else {
            let (xr, v) = road.at(n - 1 - base, 1.0, dt);
            [xr, v, 0.0, 0.0]
        };
        let st = unsafe { start::<f64, SPEC>(&c, &x, xrd0) };
        if SPEC && !unsafe { start_exact(&c, &st) } {
            ret!(Stop::Restart(k));
        }
        if st.arg < c.floor2 && KIND != PASSIVE {
            r.acc.floor_step();
        }

        let (u, du, ud, e, tau_hat_dot) = match (KIND, ctrl) {
            (PASSIVE, _) => (0.0, 0.0 - x[5], 0.0, f64::NAN, 0.0),
            (VALVE, Controller::Valve(_) | Controller::ClosedValve) => {
                let u = match ctrl {
                    Controller::Valve(cmd) => cmd[k.min(cmd.len() - 1)],
                    _ => 0.0,
                };
                (u, u - x[5], 0.0, f64::NAN, 0.0)
            }
            (OBS | OBS_AUTH, _) => unsafe {
                let (lp, noise) = r.sensed.as_mut().expect("a run with sensing");
                let (t, inj) = (k as f64 * dt, &mut r.injector);
                let mut missing = [false; MAX_SENSORS];
                let noisy = || {
                    let mut nz = [0.0; MAX_SENSORS];
                    noise.next_into(&mut nz);
                    nz
                };
                let si = lp.step(k, &c, &x, &st, r.eta, KIND == OBS_AUTH, noisy, |y| {
                    if let Some(inj) = inj.as_mut() {
                        missing = inj.apply(t, y);
                    }
                });
                if let (Some(mon), Some((_, y, range, _, innov))) = (r.monitor.as_mut(), si.sample) {
                    // (M39) a fault found: the bypass opens at the end of this step (M40).
                    let saturated = range.is_some_and(|(lo, hi)| lo >= 0.0 || hi <= 0.0);
                    r.trip = mon.check(t, &y, &innov, &missing, saturated, r.travel).is_some();
                    r.travel = 0.0;
                }
                if r.monitor.is_some() {
                    // the piston's travel, the integral of the velocity the slave measures (M34, M39)
                    r.travel += st.stage.rel * dt;
                }
                if let (true, Some(tr), Some((uk, y, range, vbar, _))) = (REC, r.traj.as_mut(), si.sample) {
                    tr.y.extend_from_slice(&y[..lp.signals()]);
                    tr.u_master.push(uk);
                    if let Some((lo, hi)) = range {
                        tr.flow_range.extend_from_slice(&[lo, hi]);
                    }
                    if let Some(v) = vbar {
                        tr.delivered.push(v);
                    }
                }
                let o = if KIND == OBS_AUTH {
                    law::<f64, true>(&c, &x, &si.st, si.ud, si.ud_dot, tau_hat)
                } else {
                    law::<f64, false>(&c, &x, &si.st, si.ud, si.ud_dot, tau_hat)
                };
                (o.u, o.du, si.ud, o.e, o.tau_hat_dot)
            },
            _ => unsafe {
                // Master on x1..x5 and its exact derivative (x1'..x5' do not depend on u), plus
                // the preview's feedforward, held over its period (M41: no derivative between samples).
                let uh = dot5(&c.k, &x) + r.preview.as_mut().map_or(0.0, |p| p.demand(k));
                let uh_dot = dot5(&c.k, &st.k1);
                let (ud, ud_dot) = r.delay.push((uh, uh_dot));
                let o = if KIND == MS_AUTH {
                    law::<f64, true>(&c, &x, &st, ud, ud_dot, tau_hat)
                } else {
                    law::<f64, false>(&c, &x, &st, ud, ud_dot, tau_hat)
                };
                (o.u, o.du, ud, o.e, o.tau_hat_dot)
            },
        };

        r.acc.sample(st.k1[2], &x, e);
        if let (true, Some(tr)) = (REC, r.traj.as_mut()) {
            if k % cfg.decimate == 0 {
                let force = act.force(x[4]);
                tr.t.push(k as f64 * dt);
                tr.states.extend_from_slice(&x);
                tr.u.push(u);
                tr.u_desired.push(ud);
                tr.force.push(force);
                tr.tau_hat.push(tau_hat);
                tr.body_acc.push(st.k1[2]);
                tr.error.push(e);
                tr.road.push(xr);
            }
        }
        if k == n {
            ret!(Stop::End);
        }

        let (xn, ok) = unsafe { advance::<f64, SPEC>(&c, &x, &st, du, rd_mid, rd_end) };
        if SPEC && !ok {
            ret!(Stop::Pending(k, Pending { st, du, rd_mid, rd_end, tau_hat_dot }));
        }
        if commit(r, &mut x, &mut tau_hat, &mut diverged_at, xn, tau_hat_dot, k) {
            ret!(Stop::End);
        }
        // Only the sampled master has a monitor: the other kinds' loops carry no check.
        if KIND == OBS || KIND == OBS_AUTH {
            open_bypass(&mut r.trip, &mut r.bypassed, &mut r.c, &r.bypass, &mut x);
            if r.bypassed {
                ret!(Stop::Switch(k + 1));
            }
        }
    }
    ret!(Stop::Continue)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Gain;

    #[test]
    fn rest_stays_at_rest() {
        let p = SlaveParams {
            k: Gain::from_column_slice(&crate::params::SEED_K),
            h1: 200.0,
            gamma_tau: 1e-3,
            tau_hat0: 1.0 / 30.0,
            tau_min: 0.01,
            tau_max: 0.1,
            authority: false,
            xv_max: 0.01,
        };
        let cfg = SimConfig { n_steps: 1000, delay_steps: 50, ..Default::default() };
        let out =
            simulate(&Car::default(), &Actuator::default(), &Controller::MasterSlave(p), &Road::Flat, &cfg).unwrap();
        let tr = out.trajectory.unwrap();
        assert!(tr.states.iter().all(|v| *v == 0.0));
        assert_eq!(out.metrics.samples, 1001);
    }

    /// A streamed ISO 8608 road is its sampled profile, bit for bit, trajectory
    /// included, for run lengths around the road's block size.
    #[test]
    fn streamed_iso_road_is_its_profile() {
        use crate::iso8608::{Iso8608, RoadClass};
        use crate::road::FEED_BLOCK;
        let iso = Iso8608::new(RoadClass::D, 20.0, 0.01).unwrap();
        let p = SlaveParams::with_gain([-77.996, 73.812, -15.5066, -7.5846, -0.8079]);
        let b = FEED_BLOCK;
        for n in [1, 2, 5, b - 1, b, b + 1, 3 * b - 1, 3 * b, 3 * b + 1, 7919] {
            let heights = iso.generate_run(1e-4, n + 1, 5, 2).unwrap();
            let profile = Road::profile(heights).unwrap();
            let streamed = Road::iso8608_run(iso, 5, 2);
            for ctrl in [Controller::Passive, Controller::MasterSlave(p)] {
                let cfg = SimConfig { n_steps: n, delay_steps: 50, ..Default::default() };
                let a = simulate(&Car::default(), &Actuator::default(), &ctrl, &profile, &cfg).unwrap();
                let s = simulate(&Car::default(), &Actuator::default(), &ctrl, &streamed, &cfg).unwrap();
                assert_eq!(format!("{a:?}"), format!("{s:?}"), "n {n}");
            }
        }
    }

    /// A delay longer than the run is the silent master (K = 0), bit for bit, and
    /// allocates no line of its length (1e8 steps would be 1.6 GB).
    #[test]
    fn delay_longer_than_the_run_is_a_silent_master() {
        let road = Road::bump(0.06, 8.0, 0.0).unwrap();
        let p = SlaveParams::with_gain(crate::params::SEED_K);
        let long = SimConfig { n_steps: 2000, delay_steps: crate::limits::MAX_DELAY_STEPS, ..Default::default() };
        let a = simulate(&Car::default(), &Actuator::default(), &Controller::MasterSlave(p), &road, &long).unwrap();
        let silent = Controller::MasterSlave(SlaveParams { k: Gain::zeros(), ..p });
        let b = simulate(&Car::default(), &Actuator::default(), &silent, &road, &SimConfig { delay_steps: 0, ..long })
            .unwrap();
        assert!(a.metrics.max_force > 100.0);
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }

    /// The closed valve is the zero valve command, bit for bit, recorded and not.
    #[test]
    fn closed_valve_is_the_zero_command() {
        let road = Road::bump(0.06, 8.0, 0.0).unwrap();
        for record in [true, false] {
            let cfg = SimConfig { n_steps: 3000, record, ..Default::default() };
            let a = simulate(&Car::default(), &Actuator::default(), &Controller::ClosedValve, &road, &cfg).unwrap();
            let zeros = Controller::Valve(vec![0.0; 3000]);
            let b = simulate(&Car::default(), &Actuator::default(), &zeros, &road, &cfg).unwrap();
            assert!(a.metrics.max_force > 1000.0);
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn short_profile_is_an_error() {
        let cfg = SimConfig { n_steps: 10, ..Default::default() };
        let road = Road::profile(vec![0.0; 5]).unwrap();
        let err = simulate(&Car::default(), &Actuator::default(), &Controller::Passive, &road, &cfg).unwrap_err();
        assert!(err.to_string().contains("profile length"));
    }
}
