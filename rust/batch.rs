//! Many runs in parallel: N parameter rows, one closed-loop run
//! each, per-run [`Metrics`] only (no trajectories; memory O(N) for the
//! results and O(delay + lanes) per run in flight, whatever n_steps).
//!
//! * Every row is validated before any run starts; an error names the row
//!   and the parameter (`row 17: ms must be > 0, got -3`).
//! * Runs are independent: each one builds its own car, actuator, controller
//!   and road from its row, and an ISO 8608 road is streamed (generated as the
//!   run goes, O(1) memory: rust/road.rs) from
//!   `run_seed(row.seed, row.run_index)` — the *global* run index carried by
//!   the row, never a position inside a chunk. The result of a row therefore
//!   does not depend on the thread count, on the chunking, or on which other
//!   rows share the batch: bit-identical, and identical to [`crate::sim::simulate`]
//!   with the same inputs (the batch calls the same inner loop).
//! * A run that diverges (non-finite or absurd state) ends early with
//!   `diverged_at` set; the other runs are unaffected.
//! * Stepping: by default the lane kernel (rust/lanes.rs) steps groups of
//!   runs together in SIMD registers, bit-identical per lane to the scalar
//!   loop; `Lanes::Scalar` runs `sim::run` one row at a time.
//! * Parallelism: rayon, one task per group of rows (work stealing balances
//!   groups that end early). `threads = Some(n)` runs in a local pool of n threads (the
//!   benches compare 1 and 2), `None` in rayon's global pool.

use std::sync::Arc;

use rayon::prelude::*;

use crate::cancel::Cancel;
use crate::delay::delay_steps;
use crate::error::{CoreError, CoreResult};
use crate::iso8608::{Iso8608, RoadClass};
use crate::lanes::{simulate_lanes_cancellable, Kernel, LaneJob, SUPPORTED_LANES};
use crate::limits::MAX_BATCH_STEPS;
use crate::metrics::Metrics;
use crate::params::SlaveParams;
use crate::params::State;
use crate::params::{Actuator, Car};
use crate::preview::Preview;
use crate::road::Road;
use crate::sensing::{Sensing, SensingRun};
use crate::sim::{run, validate, Controller, SimConfig};

/// The road of one row.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadSpec {
    Flat,
    Bump {
        height: f64,
        freq: f64,
        t0: f64,
    },
    Sine {
        amplitude: f64,
        freq: f64,
        phase: f64,
    },
    /// Index into the batch's shared list of sampled profiles.
    Profile(usize),
    /// ISO 8608 random road of `class` at `speed` [m/s], low cut-off `cutoff`
    /// [cycles/m], generated from `run_seed(seed, run_index)` of the row.
    Iso8608 {
        class: RoadClass,
        speed: f64,
        cutoff: f64,
        seed: u64,
    },
}

/// What drives the valve in one row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CtrlKind {
    Passive,
    /// u = 0 throughout (the seed's "open-loop" case).
    ClosedValve,
    MasterSlave,
}

/// One run's parameters. Everything not here comes from the batch's base
/// car and actuator.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchRow {
    pub ms: f64,
    pub mu: f64,
    /// True valve time constant tau-bar [s].
    pub tau: f64,
    /// Input delay [s], a whole multiple of dt.
    pub delay: f64,
    pub road: RoadSpec,
    pub ctrl: CtrlKind,
    /// Used when `ctrl` is `MasterSlave`.
    pub slave: SlaveParams,
    /// Global index of the run (seeds its random road).
    pub run_index: u64,
}

/// Settings shared by every run of a batch.
#[derive(Clone, Debug, PartialEq)]
pub struct BatchConfig {
    pub car: Car,
    pub actuator: Actuator,
    pub dt: f64,
    pub n_steps: usize,
    pub zmax: f64,
    pub force_limit: f64,
    pub x0: State,
    /// The sensors, filter and sampled master of every master-slave row (the
    /// other rows ignore it); run i's noise is seeded by its `run_index`.
    pub sensing: Option<Arc<Sensing>>,
    /// The road preview of every master-slave row (rust/preview.rs, M41): its `seed` is the
    /// batch's, its `run_index` each row's. Such a batch runs one run at a time.
    pub preview: Option<Preview>,
}

impl Default for BatchConfig {
    fn default() -> Self {
        let s = SimConfig::default();
        BatchConfig {
            car: Car::default(),
            actuator: Actuator::default(),
            dt: s.dt,
            n_steps: s.n_steps,
            zmax: s.zmax,
            force_limit: s.force_limit,
            x0: s.x0,
            sensing: None,
            preview: None,
        }
    }
}

/// Prefix an error with the row it came from.
fn in_row(i: usize, e: CoreError) -> CoreError {
    match e {
        CoreError::InvalidParameter { name, value, reason } => {
            CoreError::InvalidParameter { name: format!("row {i}: {name}"), value, reason }
        }
        other => other,
    }
}

/// What a row becomes once checked: everything the inner loop needs except
/// the per-run road samples.
struct Prepared {
    car: Car,
    act: Actuator,
    delay_steps: usize,
}

fn prepare(row: &BatchRow, cfg: &BatchConfig, profiles: &[Road]) -> CoreResult<Prepared> {
    let car = Car { ms: row.ms, mu: row.mu, ..cfg.car };
    let act = Actuator { tau: row.tau, ..cfg.actuator };
    let steps = delay_steps(row.delay, cfg.dt)?;
    let sim = sim_config(cfg, steps, row);
    let ctrl = match row.ctrl {
        CtrlKind::Passive => Controller::Passive,
        CtrlKind::ClosedValve => Controller::ClosedValve,
        CtrlKind::MasterSlave => Controller::MasterSlave(row.slave),
    };
    let road = match &row.road {
        RoadSpec::Flat => Road::Flat,
        RoadSpec::Bump { height, freq, t0 } => Road::bump(*height, *freq, *t0)?,
        RoadSpec::Sine { amplitude, freq, phase } => Road::sine(*amplitude, *freq, *phase)?,
        RoadSpec::Profile(p) => {
            let r = profiles.get(*p).ok_or_else(|| {
                CoreError::invalid("profile index", p, format!("must be < the number of profiles ({})", profiles.len()))
            })?;
            r.check_covers(cfg.n_steps)?;
            if let Some(pv) = &sim.preview {
                pv.check_road(r, cfg.n_steps)?; // and the window read ahead of the run
            }
            Road::Flat
        }
        RoadSpec::Iso8608 { class, speed, cutoff, .. } => {
            let r = Iso8608::new(*class, *speed, *cutoff)?;
            r.ar_coefficients(cfg.dt)?;
            Road::Flat
        }
    };
    validate(&car, &act, &ctrl, &road, &sim)?;
    Ok(Prepared { car, act, delay_steps: steps })
}

fn sim_config(cfg: &BatchConfig, delay_steps: usize, row: &BatchRow) -> SimConfig {
    let sensing = match (&cfg.sensing, row.ctrl) {
        (Some(s), CtrlKind::MasterSlave) => Some(SensingRun { sensing: Arc::clone(s), run_index: row.run_index }),
        _ => None,
    };
    SimConfig {
        dt: cfg.dt,
        n_steps: cfg.n_steps,
        delay_steps,
        decimate: 1,
        record: false,
        zmax: cfg.zmax,
        force_limit: cfg.force_limit,
        x0: cfg.x0,
        sensing,
        preview: match row.ctrl {
            CtrlKind::MasterSlave => cfg.preview.as_ref().map(|p| Preview { run_index: row.run_index, ..p.clone() }),
            _ => None,
        },
    }
}

/// Validate the whole batch (shared settings, profiles, then every row).
pub fn validate_batch(rows: &[BatchRow], cfg: &BatchConfig, profiles: &[Road]) -> CoreResult<()> {
    prepare_all(rows, cfg, profiles).map(|_| ())
}

fn prepare_all(rows: &[BatchRow], cfg: &BatchConfig, profiles: &[Road]) -> CoreResult<Vec<Prepared>> {
    crate::error::positive("dt", cfg.dt)?;
    if cfg.n_steps == 0 {
        return Err(CoreError::invalid("n_steps", cfg.n_steps, "must be >= 1"));
    }
    // A guard against absurd t_end / dt (limits.rs): a run in flight holds
    // O(delay + lanes) memory whatever its length (the roads stream).
    if cfg.n_steps > MAX_BATCH_STEPS {
        return Err(CoreError::invalid(
            "n_steps",
            cfg.n_steps,
            format!("must be <= {MAX_BATCH_STEPS} per batch run (t_end / dt); split long runs"),
        ));
    }
    for (j, p) in profiles.iter().enumerate() {
        if !matches!(p, Road::Profile { .. }) {
            return Err(CoreError::invalid(format!("profiles[{j}]"), "not a profile", "must be a sampled profile"));
        }
    }
    rows.iter().enumerate().map(|(i, r)| prepare(r, cfg, profiles).map_err(|e| in_row(i, e))).collect()
}

/// One row, already validated; None if cancelled.
fn run_row(row: &BatchRow, p: &Prepared, cfg: &BatchConfig, profiles: &[Road], cancel: &Cancel) -> Option<Metrics> {
    let sim = sim_config(cfg, p.delay_steps, row);
    let slave;
    let ctrl = match row.ctrl {
        CtrlKind::Passive => &Controller::Passive,
        CtrlKind::ClosedValve => &Controller::ClosedValve,
        CtrlKind::MasterSlave => {
            slave = Controller::MasterSlave(row.slave);
            &slave
        }
    };
    let owned;
    let road = match &row.road {
        RoadSpec::Flat => &Road::Flat,
        RoadSpec::Bump { height, freq, t0 } => {
            owned = Road::Bump { height: *height, freq: *freq, t0: *t0 };
            &owned
        }
        RoadSpec::Sine { amplitude, freq, phase } => {
            owned = Road::Sine { amplitude: *amplitude, freq: *freq, phase: *phase };
            &owned
        }
        RoadSpec::Profile(j) => &profiles[*j],
        RoadSpec::Iso8608 { .. } => {
            owned = iso_road(row);
            &owned
        }
    };
    run(&p.car, &p.act, ctrl, road, &sim, cancel).map(|o| o.metrics)
}

/// The streamed ISO 8608 road of a validated row (`prepare` checked it):
/// `Road::iso8608_run`, the heights `generate_run(dt, n + 1, seed, run_index)`
/// generated as the run goes, O(1) memory per run.
fn iso_road(row: &BatchRow) -> Road {
    match row.road {
        RoadSpec::Iso8608 { class, speed, cutoff, seed } => {
            Road::iso8608_run(Iso8608::new(class, speed, cutoff).expect("validated ISO 8608 road"), seed, row.run_index)
        }
        _ => unreachable!("iso_road of a row that is not ISO 8608"),
    }
}

/// How the runs of a batch are stepped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lanes {
    /// The lane kernel (rust/lanes.rs) with the widest instruction set of this
    /// CPU and its default group width.
    Auto,
    /// One run at a time through `sim::run` (the scalar reference path).
    Scalar,
    /// The lane kernel with this group width (one of `lanes::SUPPORTED_LANES`).
    Width(usize),
}

/// Groups of this many lane-widths go to one rayon task.
const GROUPS_PER_TASK: usize = 2;

/// Run every row; `out[i]` is the metrics of `rows[i]`. Nothing runs unless
/// every row is valid. `threads`: `Some(n)` uses a local pool of n threads,
/// `None` rayon's global pool. Uses the lane kernel (`Lanes::Auto`).
pub fn simulate_batch(
    rows: &[BatchRow],
    cfg: &BatchConfig,
    profiles: &[Road],
    threads: Option<usize>,
) -> CoreResult<Vec<Metrics>> {
    simulate_batch_with(rows, cfg, profiles, threads, Lanes::Auto)
}

/// [`simulate_batch`] with an explicit stepping mode. Every mode gives
/// bit-identical metrics (the lane kernel and the scalar loop run one step, `step.rs`).
pub fn simulate_batch_with(
    rows: &[BatchRow],
    cfg: &BatchConfig,
    profiles: &[Road],
    threads: Option<usize>,
    lanes: Lanes,
) -> CoreResult<Vec<Metrics>> {
    simulate_batch_cancellable(rows, cfg, profiles, threads, lanes, Cancel::never())
}

/// [`simulate_batch_with`] that stops with `Err(CoreError::Interrupted)`
/// (and no metrics) soon after `cancel` is set: every run or lane group in
/// flight polls it once per road block (`road::FEED_BLOCK` steps), and a
/// task that has not started returns at once.
pub fn simulate_batch_cancellable(
    rows: &[BatchRow],
    cfg: &BatchConfig,
    profiles: &[Road],
    threads: Option<usize>,
    lanes: Lanes,
    cancel: &Cancel,
) -> CoreResult<Vec<Metrics>> {
    let prepared = prepare_all(rows, cfg, profiles)?;
    if threads == Some(0) {
        return Err(CoreError::invalid("threads", 0, "must be >= 1 (or None for all cores)"));
    }
    let kernel = Kernel::detect();
    let width = match lanes {
        // Faults and the monitor's bypass change a run's loop mid-run, and the lane kernel
        // carries no preview: scalar only.
        _ if cfg.sensing.as_ref().is_some_and(|s| s.scalar_only()) || cfg.preview.is_some() => 1,
        Lanes::Auto => kernel.default_lanes(),
        Lanes::Scalar => 1,
        Lanes::Width(w) => {
            if !SUPPORTED_LANES.contains(&w) {
                return Err(CoreError::invalid("lanes", w, format!("must be one of {SUPPORTED_LANES:?}")));
            }
            w
        }
    };
    // A task returns None once cancelled (rayon then stops handing out the rest).
    let work = || -> Option<Vec<Metrics>> {
        if width == 1 {
            rows.par_iter()
                .zip(prepared.par_iter())
                .with_max_len(1)
                .map(|(r, p)| if cancel.is_cancelled() { None } else { run_row(r, p, cfg, profiles, cancel) })
                .collect()
        } else {
            let task = width * GROUPS_PER_TASK;
            let parts: Vec<Vec<Metrics>> = rows
                .par_chunks(task)
                .zip(prepared.par_chunks(task))
                .with_max_len(1)
                .map(|(r, p)| run_lanes(r, p, cfg, profiles, kernel, width, cancel))
                .collect::<Option<_>>()?;
            Some(parts.into_iter().flatten().collect())
        }
    };
    let out = match threads {
        None => work(),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| CoreError::invalid("threads", n, format!("could not start a thread pool: {e}")))?;
            pool.install(work)
        }
    };
    out.ok_or(CoreError::Interrupted)
}

/// A few rows, already validated, through the lane kernel; None if cancelled.
fn run_lanes(
    rows: &[BatchRow],
    prep: &[Prepared],
    cfg: &BatchConfig,
    profiles: &[Road],
    kernel: Kernel,
    width: usize,
    cancel: &Cancel,
) -> Option<Vec<Metrics>> {
    if cancel.is_cancelled() {
        return None;
    }
    let sims: Vec<SimConfig> = prep.iter().zip(rows).map(|(p, r)| sim_config(cfg, p.delay_steps, r)).collect();
    let ctrls: Vec<Controller> = rows
        .iter()
        .map(|r| match r.ctrl {
            CtrlKind::MasterSlave => Controller::MasterSlave(r.slave),
            CtrlKind::ClosedValve => Controller::ClosedValve,
            CtrlKind::Passive => Controller::Passive,
        })
        .collect();
    let roads: Vec<Option<Road>> = rows
        .iter()
        .map(|r| match &r.road {
            RoadSpec::Flat => Some(Road::Flat),
            RoadSpec::Bump { height, freq, t0 } => Some(Road::Bump { height: *height, freq: *freq, t0: *t0 }),
            RoadSpec::Sine { amplitude, freq, phase } => {
                Some(Road::Sine { amplitude: *amplitude, freq: *freq, phase: *phase })
            }
            RoadSpec::Profile(_) => None,
            RoadSpec::Iso8608 { .. } => Some(iso_road(r)),
        })
        .collect();
    let jobs: Vec<LaneJob<'_>> = (0..rows.len())
        .map(|i| LaneJob {
            car: &prep[i].car,
            act: &prep[i].act,
            ctrl: &ctrls[i],
            road: match &rows[i].road {
                RoadSpec::Profile(j) => &profiles[*j],
                _ => roads[i].as_ref().expect("built above"),
            },
            cfg: &sims[i],
        })
        .collect();
    match simulate_lanes_cancellable(&jobs, kernel, width, cancel) {
        Err(CoreError::Interrupted) => None,
        r => Some(
            r.expect("detected kernel and a supported width")
                .into_iter()
                .map(|m| m.expect("rows are validated before any run"))
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Gain;
    use crate::sim::simulate;

    fn slave() -> SlaveParams {
        SlaveParams::with_gain(crate::params::SEED_K)
    }

    fn rows(n: usize) -> Vec<BatchRow> {
        (0..n)
            .map(|i| {
                let f = i as f64 / n as f64;
                BatchRow {
                    ms: 800.0 + 300.0 * f,
                    mu: 100.0 + 20.0 * f,
                    tau: 0.02 + 0.03 * f,
                    delay: (i % 3) as f64 * 1e-3,
                    road: match i % 4 {
                        0 => RoadSpec::Bump { height: 0.06, freq: 8.0, t0: 0.0 },
                        1 => RoadSpec::Iso8608 { class: RoadClass::C, speed: 20.0, cutoff: 0.01, seed: 7 },
                        2 => RoadSpec::Sine { amplitude: 0.01, freq: 1.5, phase: 0.0 },
                        _ => RoadSpec::Profile(0),
                    },
                    ctrl: match i % 3 {
                        0 => CtrlKind::MasterSlave,
                        1 => CtrlKind::ClosedValve,
                        _ => CtrlKind::Passive,
                    },
                    // Every sixth row the authority-aware slave, with a short travel (it clips).
                    slave: if i % 6 == 0 { slave().with_authority(2e-3) } else { slave() },
                    run_index: 100 + i as u64,
                }
            })
            .collect()
    }

    fn cfg() -> BatchConfig {
        BatchConfig { n_steps: 3000, ..Default::default() }
    }

    fn profiles(n_steps: usize) -> Vec<Road> {
        let h = (0..=n_steps).map(|k| 0.01 * ((k as f64) * 1e-3).sin()).collect();
        vec![Road::profile(h).unwrap()]
    }

    fn bits(m: &[Metrics]) -> Vec<[u64; 15]> {
        m.iter()
            .map(|m| {
                [
                    m.peak_acc.to_bits(),
                    m.rms_acc.to_bits(),
                    m.wk_rms.to_bits(),
                    m.max_deflection.to_bits(),
                    m.max_deflection_ratio.to_bits(),
                    m.max_tire_ratio.to_bits(),
                    m.max_force.to_bits(),
                    m.max_force_ratio.to_bits(),
                    m.max_valve.to_bits(),
                    m.rms_tracking.to_bits(),
                    m.final_tau_hat.to_bits(),
                    m.w0_floor_steps,
                    m.diverged_at.to_bits(),
                    m.bypass_at.to_bits(),
                    m.samples,
                ]
            })
            .collect()
    }

    #[test]
    fn identical_across_threads_and_chunks() {
        let c = cfg();
        let p = profiles(c.n_steps);
        let r = rows(12);
        let one = simulate_batch(&r, &c, &p, Some(1)).unwrap();
        let two = simulate_batch(&r, &c, &p, Some(2)).unwrap();
        let glob = simulate_batch(&r, &c, &p, None).unwrap();
        assert_eq!(bits(&one), bits(&two));
        assert_eq!(bits(&one), bits(&glob));
        for lanes in [Lanes::Scalar, Lanes::Width(4), Lanes::Width(8), Lanes::Width(16), Lanes::Width(32)] {
            let m = simulate_batch_with(&r, &c, &p, Some(2), lanes).unwrap();
            assert_eq!(bits(&one), bits(&m), "{lanes:?}");
        }
        let mut chunked = Vec::new();
        for ch in r.chunks(5) {
            chunked.extend(simulate_batch(ch, &c, &p, Some(2)).unwrap());
        }
        assert_eq!(bits(&one), bits(&chunked));
    }

    #[test]
    fn row_equals_single_run() {
        let c = cfg();
        let p = profiles(c.n_steps);
        let r = rows(8);
        let out = simulate_batch(&r, &c, &p, Some(2)).unwrap();
        let scalar = simulate_batch_with(&r, &c, &p, Some(1), Lanes::Scalar).unwrap();
        assert_eq!(bits(&out), bits(&scalar));
        for (row, m) in r.iter().zip(&out) {
            let car = Car { ms: row.ms, mu: row.mu, ..c.car };
            let act = Actuator { tau: row.tau, ..c.actuator };
            let ctrl = match row.ctrl {
                CtrlKind::Passive => Controller::Passive,
                CtrlKind::ClosedValve => Controller::Valve(vec![0.0; c.n_steps]),
                CtrlKind::MasterSlave => Controller::MasterSlave(row.slave),
            };
            let road = match &row.road {
                RoadSpec::Bump { height, freq, t0 } => Road::bump(*height, *freq, *t0).unwrap(),
                RoadSpec::Sine { amplitude, freq, phase } => Road::sine(*amplitude, *freq, *phase).unwrap(),
                RoadSpec::Profile(j) => p[*j].clone(),
                RoadSpec::Iso8608 { class, speed, cutoff, seed } => Road::profile(
                    Iso8608::new(*class, *speed, *cutoff)
                        .unwrap()
                        .generate_run(c.dt, c.n_steps + 1, *seed, row.run_index)
                        .unwrap(),
                )
                .unwrap(),
                RoadSpec::Flat => Road::Flat,
            };
            let s = SimConfig {
                dt: c.dt,
                n_steps: c.n_steps,
                delay_steps: delay_steps(row.delay, c.dt).unwrap(),
                record: false,
                ..Default::default()
            };
            let single = simulate(&car, &act, &ctrl, &road, &s).unwrap().metrics;
            assert_eq!(bits(&[single]), bits(&[*m]));
        }
    }

    #[test]
    fn errors_name_row_and_parameter() {
        let c = cfg();
        let p = profiles(c.n_steps);
        let mut r = rows(6);
        r[4].ms = -1.0;
        let e = simulate_batch(&r, &c, &p, Some(1)).unwrap_err().to_string();
        assert!(e.contains("row 4") && e.contains("ms"), "{e}");
        let mut r = rows(6);
        r[2].delay = 1.5e-4;
        let e = simulate_batch(&r, &c, &p, Some(1)).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("delay"), "{e}");
        let mut r = rows(6);
        r[3].road = RoadSpec::Profile(5);
        let e = simulate_batch(&r, &c, &p, Some(1)).unwrap_err().to_string();
        assert!(e.contains("row 3") && e.contains("profile"), "{e}");
        let short = vec![Road::profile(vec![0.0; 10]).unwrap()];
        let e = simulate_batch(&rows(4), &c, &short, Some(1)).unwrap_err().to_string();
        assert!(e.contains("row 3") && e.contains("profile length"), "{e}");
        let mut r = rows(6);
        r[0].slave.tau_hat0 = 1.0;
        let e = simulate_batch(&r, &c, &p, Some(1)).unwrap_err().to_string();
        assert!(e.contains("row 0") && e.contains("tau_hat0"), "{e}");
    }

    /// The step limit is a guard against absurd t_end / dt, an error before anything is allocated.
    #[test]
    fn absurd_length_is_an_error() {
        let c = BatchConfig { n_steps: MAX_BATCH_STEPS + 1, ..cfg() };
        let e = simulate_batch(&rows(4), &c, &[], Some(1)).unwrap_err().to_string();
        assert!(e.contains("n_steps") && e.contains(&MAX_BATCH_STEPS.to_string()), "{e}");
    }

    #[test]
    fn a_diverging_run_does_not_affect_the_others() {
        let c = cfg();
        let p = profiles(c.n_steps);
        let mut r = rows(6);
        let base = simulate_batch(&r, &c, &p, Some(2)).unwrap();
        // An absurd gain makes the master-slave loop blow up.
        r[3].ctrl = CtrlKind::MasterSlave;
        r[3].slave.k = Gain::new(1e9, 1e9, 1e9, 1e9, 1e9);
        let out = simulate_batch(&r, &c, &p, Some(2)).unwrap();
        assert!(out[3].diverged(), "{:?}", out[3]);
        assert!(out[3].diverged_at > 0.0 && out[3].diverged_at <= c.dt * c.n_steps as f64);
        for i in [0, 1, 2, 4, 5] {
            assert_eq!(bits(&[base[i]]), bits(&[out[i]]));
        }
    }
}
