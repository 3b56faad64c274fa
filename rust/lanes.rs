//! Lane kernel (issue 6): L closed-loop runs stepped together, structure of
//! arrays, so that every arithmetic line of the scalar loop in `sim::run`
//! becomes one SIMD instruction across L independent trajectories.
//!
//! * Same semantics and the same floating-point operation order as
//!   `sim::run` (no FMA contraction, no reassociation), so each lane's metrics
//!   are bit-identical to `sim::simulate` of the same job (tested below).
//! * Plain `[f64; L]` arrays written as per-lane loops that LLVM vectorises;
//!   the ISA is chosen at run time (`Kernel::detect`): AVX-512F, AVX2 or the
//!   portable baseline (SSE2), through `#[target_feature]` copies of one
//!   generic body. No global `-C target-cpu`, so the wheel stays portable.
//!   FMA is deliberately not enabled: it would change the rounding.
//! * Branch-free sgn, w0 floor, valve-travel clamp and tau_hat projection
//!   (selects); no allocation per step (tables and the delay ring are
//!   allocated once per call and reused across groups).
//! * Delay ring laid out `[slot][lane]`: one vector store per step, one load
//!   per lane at its own delay (lanes may have different delays).
//! * Every job parameter may differ per lane: car, actuator, controller
//!   (master-slave, passive or valve), road, dt, n_steps, delay, x0.
//!   A lane that ends (n_steps reached or diverged) has its metrics frozen at
//!   that step; the group runs until its last lane ends. A partial last group
//!   is padded with copies of one of its jobs whose results are dropped.
//!
//! Roads: Flat/Bump/Sine are tabulated once per distinct (road, dt, n_steps)
//! at the half-step stage times, by `Road::at` itself (so the values are the
//! scalar path's); a Profile is read directly (its slope is constant over a step).
//! Only metrics are produced (`cfg.record` / `decimate` are ignored).
#![allow(clippy::needless_range_loop)] // per-lane / per-component index loops are the clearest form here

use crate::error::{CoreError, CoreResult};
use crate::iso2631::WkFilter;
use crate::metrics::Metrics;
use crate::params::{Actuator, Car};
use crate::road::Road;
use crate::sim::{validate, Controller, SimConfig};

/// One run for the lane kernel: the same arguments as `sim::simulate`.
#[derive(Clone, Copy, Debug)]
pub struct LaneJob<'a> {
    pub car: &'a Car,
    pub act: &'a Actuator,
    pub ctrl: &'a Controller,
    pub road: &'a Road,
    pub cfg: &'a SimConfig,
}

/// Instruction set of the kernel copy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// The compile target's baseline (SSE2 on x86_64).
    Portable,
    /// 256-bit vectors (AVX2), no FMA.
    Avx2,
    /// 512-bit vectors (AVX-512F), no FMA.
    Avx512,
}

impl Kernel {
    /// The widest kernel this CPU runs.
    pub fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                return Kernel::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") {
                return Kernel::Avx2;
            }
        }
        Kernel::Portable
    }

    pub fn available(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => std::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Default group width (trajectories stepped together) of this kernel:
    /// two or more vector registers per quantity, so that the out-of-order core
    /// overlaps independent dependency chains (one RK4 step is a long serial
    /// chain of sqrt, div and mul latencies).
    pub fn default_lanes(self) -> usize {
        match self {
            Kernel::Portable => 4,
            Kernel::Avx2 => 8,
            Kernel::Avx512 => 16,
        }
    }
}

/// Group widths compiled in.
pub const SUPPORTED_LANES: [usize; 4] = [4, 8, 16, 32];

/// Many runs through the lane kernel, with the widest kernel of this CPU.
/// Results are in job order; an invalid job gets its validation error (as
/// `sim::simulate` would) and does not stop the others.
pub fn simulate_lanes(jobs: &[LaneJob<'_>]) -> Vec<CoreResult<Metrics>> {
    let k = Kernel::detect();
    simulate_lanes_using(jobs, k, k.default_lanes()).expect("detected kernel is available")
}

/// As [`simulate_lanes`] with an explicit kernel and group width (one of
/// [`SUPPORTED_LANES`]); Err if the kernel is not available on this CPU or the
/// width is not compiled in.
pub fn simulate_lanes_using(jobs: &[LaneJob<'_>], kernel: Kernel, lanes: usize) -> CoreResult<Vec<CoreResult<Metrics>>> {
    if !kernel.available() {
        return Err(CoreError::invalid("kernel", format!("{kernel:?}"), "is not supported by this CPU"));
    }
    if !SUPPORTED_LANES.contains(&lanes) {
        return Err(CoreError::invalid("lanes", lanes, format!("must be one of {SUPPORTED_LANES:?}")));
    }
    let mut out: Vec<Option<CoreResult<Metrics>>> = Vec::with_capacity(jobs.len());
    let mut valid = Vec::with_capacity(jobs.len());
    for (i, j) in jobs.iter().enumerate() {
        match validate(j.car, j.act, j.ctrl, j.road, j.cfg) {
            Ok(()) => {
                out.push(None);
                valid.push(i);
            }
            Err(e) => out.push(Some(Err(e))),
        }
    }
    let tables = RoadTables::build(jobs, &valid);
    let max_delay = valid.iter().map(|&i| delay_of(&jobs[i])).max().unwrap_or(0);
    let mut ring = Ring { cap: max_delay + 1, buf: Vec::new() };
    let mut metrics = vec![Metrics::empty(); 32];
    for chunk in valid.chunks(lanes) {
        let g = Group { jobs, idx: chunk, tables: &tables };
        dispatch(kernel, lanes, &g, &mut ring, &mut metrics);
        for (slot, &i) in chunk.iter().enumerate() {
            out[i] = Some(Ok(metrics[slot]));
        }
    }
    Ok(out.into_iter().map(|r| r.expect("every job has a result")).collect())
}

fn delay_of(j: &LaneJob<'_>) -> usize {
    if matches!(j.ctrl, Controller::MasterSlave(_)) {
        j.cfg.delay_steps
    } else {
        0
    }
}

/// xr' at the half-step stage times t = j dt / 2, j = 0..=2 n + 2, by `Road::at`.
struct RoadTables {
    /// Per job index: which table (None: Flat or Profile).
    of_job: Vec<Option<usize>>,
    tables: Vec<Vec<f64>>,
}

impl RoadTables {
    fn build(jobs: &[LaneJob<'_>], valid: &[usize]) -> Self {
        let mut of_job = vec![None; jobs.len()];
        let mut keys: Vec<(usize, u64, usize)> = Vec::new(); // (job index of first use, dt bits, n)
        let mut tables: Vec<Vec<f64>> = Vec::new();
        for &i in valid {
            let j = &jobs[i];
            if matches!(j.road, Road::Flat | Road::Profile { .. }) {
                continue;
            }
            let (dt, n) = (j.cfg.dt, j.cfg.n_steps);
            let found = keys.iter().position(|&(f, d, m)| {
                d == dt.to_bits() && m == n && (std::ptr::eq(jobs[f].road, j.road) || jobs[f].road == j.road)
            });
            let t = match found {
                Some(t) => t,
                None => {
                    let v: Vec<f64> = (0..=2 * n + 2)
                        .map(|s| j.road.at(s / 2, if s % 2 == 1 { 0.5 } else { 0.0 }, dt).1)
                        .collect();
                    keys.push((i, dt.to_bits(), n));
                    tables.push(v);
                    tables.len() - 1
                }
            };
            of_job[i] = Some(t);
        }
        RoadTables { of_job, tables }
    }
}

struct Group<'g, 'a> {
    jobs: &'g [LaneJob<'a>],
    idx: &'g [usize],
    tables: &'g RoadTables,
}

/// Delay ring, `[slot][lane]`, values and derivatives; reused across groups.
struct Ring {
    cap: usize,
    buf: Vec<f64>,
}

macro_rules! kernels {
    ($($l:literal => $p:ident, $a2:ident, $a5:ident);* $(;)?) => {
        $(
            fn $p(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
                run_group::<$l>(g, ring, out)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            unsafe fn $a2(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
                run_group::<$l>(g, ring, out)
            }
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            unsafe fn $a5(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
                run_group::<$l>(g, ring, out)
            }
        )*
        fn dispatch(kernel: Kernel, lanes: usize, g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
            #[allow(unreachable_patterns)] // (Avx2, 4) and (Avx512, 8): the explicit-SIMD copies
            match (kernel, lanes) {
                // SAFETY: `simulate_lanes_using` checked `kernel.available()`.
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx2, 4) => unsafe { avx2_simd4(g, ring, out) },
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx512, 8) => unsafe { avx512_simd8(g, ring, out) },
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx2, 8) => unsafe { avx2_simd8(g, ring, out) },
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx2, 16) => unsafe { avx2_simd16(g, ring, out) },
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx512, 16) => unsafe { avx512_simd16(g, ring, out) },
                #[cfg(target_arch = "x86_64")]
                (Kernel::Avx512, 32) => unsafe { avx512_simd32(g, ring, out) },
                $(
                    (Kernel::Portable, $l) => $p(g, ring, out),
                    // SAFETY: `simulate_lanes_using` checked `kernel.available()`.
                    #[cfg(target_arch = "x86_64")]
                    (Kernel::Avx2, $l) => unsafe { $a2(g, ring, out) },
                    #[cfg(target_arch = "x86_64")]
                    (Kernel::Avx512, $l) => unsafe { $a5(g, ring, out) },
                )*
                _ => unreachable!("lanes checked against SUPPORTED_LANES"),
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2_simd4(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::F4>(g, ring, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_simd8(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::F8>(g, ring, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2_simd8(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::Pair<simd::F4>>(g, ring, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2_simd16(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::Pair<simd::Pair<simd::F4>>>(g, ring, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_simd16(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::Pair<simd::F8>>(g, ring, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512_simd32(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    simd::run_simd::<simd::Pair<simd::Pair<simd::F8>>>(g, ring, out)
}

kernels! {
    4 => portable_4, avx2_4, avx512_4;
    8 => portable_8, avx2_8, avx512_8;
    16 => portable_16, avx2_16, avx512_16;
    32 => portable_32, avx2_32, avx512_32;
}

type V<const L: usize> = [f64; L];

/// Per-lane constants, computed exactly as `Plant::new`, `sim::run`,
/// `slave_law` and `MetricsAcc::new` compute them.
struct Params<const L: usize> {
    ks: V<L>,
    cs: V<L>,
    kt: V<L>,
    ct: V<L>,
    inv_ms: V<L>,
    inv_mu: V<L>,
    s_over_eta: V<L>,
    neg_beta: V<L>,
    eta_alpha_s: V<L>,
    eta_sigma: V<L>,
    inv_eta: V<L>,
    inv_tau: V<L>,
    floor2: V<L>,
    ps: V<L>,
    xv_lo: V<L>,
    xv_hi: V<L>,
    k: [V<L>; 5],
    neg_h1: V<L>,
    neg_gamma: V<L>,
    tau_min: V<L>,
    tau_max: V<L>,
    neg_boe: V<L>,
    alpha_s: V<L>,
    sigma: V<L>,
    dt: V<L>,
    h2: V<L>,
    dt6: V<L>,
    ms: [bool; L],
    passive: [bool; L],
    /// Wk biquads: [section][b0, b1, b2, a1, a2].
    wk: [[V<L>; 5]; 4],
}

/// Plant derivative (plant.rs `Plant::derivative`, same operation order).
#[inline(always)]
fn deriv<const L: usize>(p: &Params<L>, y: &[V<L>; 6], u: &V<L>, xrd: &V<L>) -> [V<L>; 6] {
    let mut d = [[0.0; L]; 6];
    for l in 0..L {
        let rel_v = y[2][l] - y[3][l];
        let fs = p.ks[l] * y[0][l] + p.cs[l] * rel_v;
        let fa = p.s_over_eta[l] * y[4][l];
        let x6 = y[5][l];
        let sg = (if x6 > 0.0 { 1.0 } else { 0.0 }) - (if x6 < 0.0 { 1.0 } else { 0.0 });
        let arg = p.ps[l] - sg * y[4][l] * p.inv_eta[l];
        let w0 = arg.max(p.floor2[l]).sqrt();
        let dx5 = p.neg_beta[l] * y[4][l] - p.eta_alpha_s[l] * rel_v + p.eta_sigma[l] * x6 * w0;
        let dx6 = (u[l] - x6) * p.inv_tau[l];
        d[0][l] = rel_v;
        d[1][l] = y[3][l] - xrd[l];
        d[2][l] = (-fs + fa) * p.inv_ms[l];
        d[3][l] = (fs - p.kt[l] * y[1][l] - p.ct[l] * (y[3][l] - xrd[l]) - fa) * p.inv_mu[l];
        d[4][l] = if p.passive[l] { 0.0 } else { dx5 };
        d[5][l] = if p.passive[l] { 0.0 } else { dx6 };
    }
    d
}

#[inline(always)]
fn axpy<const L: usize>(x: &[V<L>; 6], k: &[V<L>; 6], h: &V<L>) -> [V<L>; 6] {
    let mut y = [[0.0; L]; 6];
    for i in 0..6 {
        for l in 0..L {
            y[i][l] = x[i][l] + k[i][l] * h[l];
        }
    }
    y
}

/// Road source of one lane.
#[derive(Clone, Copy)]
enum LaneRoad<'a> {
    Zero,
    Table(&'a [f64]),
    Profile(&'a [f64]),
}

#[inline(always)]
fn run_group<const L: usize>(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
    let jobs: [&LaneJob<'_>; L] = std::array::from_fn(|l| &g.jobs[g.idx[l.min(g.idx.len() - 1)]]);
    let live = g.idx.len();

    // ---- per-lane constants -------------------------------------------------
    let f = |h: &dyn Fn(&LaneJob<'_>) -> f64| -> V<L> { std::array::from_fn(|l| h(jobs[l])) };
    let slave = |j: &LaneJob<'_>| match j.ctrl {
        Controller::MasterSlave(s) => Some(*s),
        _ => None,
    };
    let mut wk = [[[0.0; L]; 5]; 4];
    let mut wk_ok = [false; L];
    for l in 0..L {
        if let Ok(w) = WkFilter::new(jobs[l].cfg.dt) {
            wk_ok[l] = true;
            for (s, b) in w.sections().iter().enumerate() {
                wk[s][0][l] = b.b0;
                wk[s][1][l] = b.b1;
                wk[s][2][l] = b.b2;
                wk[s][3][l] = b.a1;
                wk[s][4][l] = b.a2;
            }
        }
    }
    let p = Params::<L> {
        ks: f(&|j| j.car.ks),
        cs: f(&|j| j.car.cs),
        kt: f(&|j| j.car.kt),
        ct: f(&|j| j.car.ct),
        inv_ms: f(&|j| 1.0 / j.car.ms),
        inv_mu: f(&|j| 1.0 / j.car.mu),
        s_over_eta: f(&|j| j.act.area / j.act.eta),
        neg_beta: f(&|j| -j.act.beta),
        eta_alpha_s: f(&|j| j.act.eta * j.act.alpha * j.act.area),
        eta_sigma: f(&|j| j.act.eta * j.act.sigma),
        inv_eta: f(&|j| 1.0 / j.act.eta),
        inv_tau: f(&|j| 1.0 / j.act.tau),
        floor2: f(&|j| j.act.w0_floor * j.act.w0_floor),
        ps: f(&|j| j.act.ps),
        xv_lo: f(&|j| -j.act.xv_max),
        xv_hi: f(&|j| j.act.xv_max),
        k: std::array::from_fn(|i| f(&|j| slave(j).map_or(0.0, |s| s.k[i]))),
        neg_h1: f(&|j| slave(j).map_or(0.0, |s| -s.h1)),
        neg_gamma: f(&|j| slave(j).map_or(0.0, |s| -s.gamma_tau)),
        tau_min: f(&|j| slave(j).map_or(1.0, |s| s.tau_min)),
        tau_max: f(&|j| slave(j).map_or(1.0, |s| s.tau_max)),
        neg_boe: f(&|j| -(j.act.beta / j.act.eta)),
        alpha_s: f(&|j| j.act.alpha * j.act.area),
        sigma: f(&|j| j.act.sigma),
        dt: f(&|j| j.cfg.dt),
        h2: f(&|j| 0.5 * j.cfg.dt),
        dt6: f(&|j| j.cfg.dt / 6.0),
        ms: std::array::from_fn(|l| slave(jobs[l]).is_some()),
        passive: std::array::from_fn(|l| matches!(jobs[l].ctrl, Controller::Passive)),
        wk,
    };
    let n: [usize; L] = std::array::from_fn(|l| jobs[l].cfg.n_steps);
    let n_max = n.iter().copied().max().unwrap_or(0);
    let roads: [LaneRoad<'_>; L] = std::array::from_fn(|l| {
        let i = g.idx[l.min(live - 1)];
        match (jobs[l].road, g.tables.of_job[i]) {
            (Road::Profile { heights }, _) => LaneRoad::Profile(heights.as_slice()),
            (_, Some(t)) => LaneRoad::Table(g.tables.tables[t].as_slice()),
            _ => LaneRoad::Zero,
        }
    });
    let valve: [Option<&[f64]>; L] = std::array::from_fn(|l| match jobs[l].ctrl {
        Controller::Valve(u) => Some(u.as_slice()),
        _ => None,
    });
    let any_valve = valve.iter().any(|v| v.is_some());
    let same_n = n.iter().all(|&m| m == n[0]);
    let shared_road: Option<LaneRoad<'_>> = match roads[0] {
        LaneRoad::Zero if roads.iter().all(|r| matches!(r, LaneRoad::Zero)) => Some(LaneRoad::Zero),
        LaneRoad::Table(t0)
            if same_n && roads.iter().all(|r| matches!(r, LaneRoad::Table(t) if std::ptr::eq(t.as_ptr(), t0.as_ptr()))) =>
        {
            Some(LaneRoad::Table(t0))
        }
        _ => None,
    };
    let not_passive: [bool; L] = std::array::from_fn(|l| !p.passive[l]);
    let inv_static_load: V<L> = f(&|j| 1.0 / j.car.static_tire_load());
    let inv_zmax: V<L> = f(&|j| 1.0 / j.cfg.zmax);
    let inv_force_limit: V<L> = f(&|j| 1.0 / j.cfg.force_limit);

    // ---- state ----------------------------------------------------------------
    let mut x: [V<L>; 6] = std::array::from_fn(|i| {
        std::array::from_fn(|l| if p.passive[l] && i >= 4 { 0.0 } else { jobs[l].cfg.x0[i] })
    });
    let mut tau_hat: V<L> = f(&|j| slave(j).map_or(1.0, |s| s.tau_hat0));
    let cap = ring.cap;
    ring.buf.clear();
    ring.buf.resize(2 * L * cap, 0.0);
    let delay: [usize; L] = std::array::from_fn(|l| delay_of(jobs[l]));
    let mut wslot = 0usize;
    let mut rslot: [usize; L] = std::array::from_fn(|l| (cap - delay[l]) % cap);
    let same_delay = delay.iter().all(|&d| d == delay[0]);
    let mut next_end = n.iter().copied().min().unwrap_or(0);

    // Metric accumulators (MetricsAcc), per lane.
    let mut peak_acc = [0.0f64; L];
    let mut sum_acc2 = [0.0; L];
    let mut sum_wk2 = [0.0; L];
    let mut sum_e2 = [0.0; L];
    let mut n_e = [0u64; L];
    let mut floor_steps = [0u64; L];
    let mut max_x1 = [0.0f64; L];
    let mut max_x2 = [0.0f64; L];
    let mut max_x5 = [0.0f64; L];
    let mut max_x6 = [0.0f64; L];
    let mut wks = [[[0.0; L]; 2]; 4];
    let mut active = [true; L];
    let mut n_active = L;

    let zero: V<L> = [0.0; L];
    for k in 0..=n_max {
        // Road xr' at the stage times of step k (the k = n sample is the end of step n - 1).
        let mut r0 = [0.0; L];
        let mut rm = [0.0; L];
        let mut re = [0.0; L];
        match shared_road {
            Some(LaneRoad::Zero) => {}
            Some(LaneRoad::Table(t)) => {
                // Every lane on the same table and the same n_steps: one load, broadcast.
                let kk = k.min(n[0]);
                let (a, b, c) = (t[2 * kk], t[2 * kk + 1], t[2 * kk + 2]);
                r0 = [a; L];
                rm = [b; L];
                re = [c; L];
            }
            _ => {
                for l in 0..L {
                    let kk = k.min(n[l]);
                    match roads[l] {
                        LaneRoad::Zero => {}
                        LaneRoad::Table(t) => {
                            r0[l] = t[2 * kk];
                            rm[l] = t[2 * kk + 1];
                            re[l] = t[2 * kk + 2];
                        }
                        LaneRoad::Profile(h) => {
                            let s = kk.min(n[l] - 1);
                            let v = (h[s + 1] - h[s]) / p.dt[l];
                            r0[l] = v;
                            rm[l] = v;
                            re[l] = v;
                        }
                    }
                }
            }
        }

        // Stage 1 without the valve row, w0 at the step start.
        let mut k1 = deriv(&p, &x, &zero, &r0);
        let mut w0 = [0.0; L];
        let mut floored = [false; L];
        for l in 0..L {
            let x6 = x[5][l];
            let sg = (if x6 > 0.0 { 1.0 } else { 0.0 }) - (if x6 < 0.0 { 1.0 } else { 0.0 });
            let arg = p.ps[l] - sg * x[4][l] * p.inv_eta[l];
            floored[l] = arg < p.floor2[l];
            w0[l] = arg.max(p.floor2[l]).sqrt();
        }

        // Master u_hat = K x and its derivative K x' (nalgebra's dot order: 0 + k0 x0 + ...).
        let mut uh = [0.0; L];
        let mut uhd = [0.0; L];
        for i in 0..5 {
            for l in 0..L {
                uh[l] += p.k[i][l] * x[i][l];
                uhd[l] += p.k[i][l] * k1[i][l];
            }
        }
        // Delay ring: write this step's pair, read each lane's pair of delay[l] steps ago.
        let mut ud = [0.0; L];
        let mut udd = [0.0; L];
        {
            let base = 2 * L * wslot;
            ring.buf[base..base + L].copy_from_slice(&uh);
            ring.buf[base + L..base + 2 * L].copy_from_slice(&uhd);
            if same_delay {
                let b = 2 * L * rslot[0];
                ud.copy_from_slice(&ring.buf[b..b + L]);
                udd.copy_from_slice(&ring.buf[b + L..b + 2 * L]);
                let r = if rslot[0] + 1 == cap { 0 } else { rslot[0] + 1 };
                rslot = [r; L];
            } else {
                for l in 0..L {
                    let b = 2 * L * rslot[l];
                    ud[l] = ring.buf[b + l];
                    udd[l] = ring.buf[b + L + l];
                    rslot[l] = if rslot[l] + 1 == cap { 0 } else { rslot[l] + 1 };
                }
            }
            wslot = if wslot + 1 == cap { 0 } else { wslot + 1 };
        }

        // Slave law (slave.rs `slave_law`), or the valve command / nothing.
        let mut u_ext = [0.0; L];
        if any_valve {
            for l in 0..L {
                if let Some(c) = valve[l] {
                    u_ext[l] = c[k.min(c.len() - 1)];
                }
            }
        }
        let mut u = [0.0; L];
        let mut e = [0.0; L];
        let mut thd = [0.0; L];
        for l in 0..L {
            let v = x[5][l] * w0[l];
            let el = v - ud[l];
            let phi = p.neg_boe[l] * x[4][l] - p.alpha_s[l] * (x[2][l] - x[3][l]) + p.sigma[l] * v;
            let nu = p.neg_h1[l] * el + x[5][l].abs() * phi / (2.0 * w0[l]) + udd[l];
            let ul = x[5][l] + tau_hat[l] / w0[l] * nu;
            u[l] = if p.ms[l] { ul } else { u_ext[l] };
            e[l] = if p.ms[l] { el } else { f64::NAN };
            thd[l] = p.neg_gamma[l] * el * nu;
        }

        // Metrics sample (MetricsAcc::sample); the maxima of |force| and |kt x2 / load|
        // are monotone in |x5| and |x2| and are formed at the end.
        for l in 0..L {
            let a = k1[2][l];
            peak_acc[l] = peak_acc[l].max(a.abs());
            sum_acc2[l] += a * a;
            let mut y = a;
            for s in 0..4 {
                let c = &p.wk[s];
                let yo = c[0][l] * y + wks[s][0][l];
                wks[s][0][l] = c[1][l] * y - c[3][l] * yo + wks[s][1][l];
                wks[s][1][l] = c[2][l] * y - c[4][l] * yo;
                y = yo;
            }
            sum_wk2[l] += y * y;
            max_x1[l] = max_x1[l].max(x[0][l].abs());
            max_x2[l] = max_x2[l].max(x[1][l].abs());
            max_x5[l] = max_x5[l].max(x[4][l].abs());
            max_x6[l] = max_x6[l].max(x[5][l].abs());
            let ok = !e[l].is_nan();
            sum_e2[l] += if ok { e[l] * e[l] } else { 0.0 };
            n_e[l] += ok as u64;
            floor_steps[l] += (floored[l] && not_passive[l]) as u64;
        }

        // Lanes that reach their last sample end here (before their RK4 step).
        if k == next_end {
        for l in 0..L {
            if active[l] && k == n[l] {
                active[l] = false;
                n_active -= 1;
                if l < live {
                    out[l] = finish(
                        jobs[l], k as u64 + 1, peak_acc[l], sum_acc2[l], if wk_ok[l] { sum_wk2[l] } else { f64::NAN },
                        sum_e2[l], n_e[l], max_x1[l], max_x2[l], max_x5[l], max_x6[l], floor_steps[l],
                        if p.ms[l] { tau_hat[l] } else { f64::NAN }, f64::NAN,
                        inv_zmax[l], inv_static_load[l], inv_force_limit[l],
                    );
                }
            }
        }
        next_end = (0..L).filter(|&l| active[l]).map(|l| n[l]).min().unwrap_or(usize::MAX);
        }
        if n_active == 0 {
            break;
        }

        // RK4 (rk4.rs `rk4_finish`) with the input held.
        for l in 0..L {
            k1[5][l] = if p.passive[l] { 0.0 } else { (u[l] - x[5][l]) * p.inv_tau[l] };
        }
        let k2 = deriv(&p, &axpy(&x, &k1, &p.h2), &u, &rm);
        let k3 = deriv(&p, &axpy(&x, &k2, &p.h2), &u, &rm);
        let k4 = deriv(&p, &axpy(&x, &k3, &p.dt), &u, &re);
        for i in 0..6 {
            for l in 0..L {
                x[i][l] += (k1[i][l] + (k2[i][l] + k3[i][l]) * 2.0 + k4[i][l]) * p.dt6[l];
            }
        }
        let mut ok = [true; L];
        for l in 0..L {
            // f64::clamp, NaN-preserving selects.
            let v = x[5][l];
            let v = if v < p.xv_lo[l] { p.xv_lo[l] } else { v };
            x[5][l] = if v > p.xv_hi[l] { p.xv_hi[l] } else { v };
            let t = tau_hat[l] + p.dt[l] * thd[l];
            let t = if t < p.tau_min[l] { p.tau_min[l] } else { t };
            tau_hat[l] = if t > p.tau_max[l] { p.tau_max[l] } else { t };
            let mut all = true;
            for i in 0..6 {
                all &= x[i][l].abs() < 1e6;
            }
            ok[l] = all;
        }
        let mut bad = false;
        for l in 0..L {
            bad |= active[l] & !ok[l];
        }
        if bad {
            for l in 0..L {
                if active[l] && !ok[l] {
                    active[l] = false;
                    n_active -= 1;
                    if l < live {
                        out[l] = finish(
                            jobs[l], k as u64 + 1, peak_acc[l], sum_acc2[l], if wk_ok[l] { sum_wk2[l] } else { f64::NAN },
                            sum_e2[l], n_e[l], max_x1[l], max_x2[l], max_x5[l], max_x6[l], floor_steps[l],
                            if p.ms[l] { tau_hat[l] } else { f64::NAN }, (k + 1) as f64 * p.dt[l],
                            inv_zmax[l], inv_static_load[l], inv_force_limit[l],
                        );
                    }
                    // Park the lane at rest so that it computes harmless numbers.
                    for i in 0..6 {
                        x[i][l] = 0.0;
                    }
                }
            }
            if n_active == 0 {
                break;
            }
        }
    }
}

/// MetricsAcc::finish for one lane.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn finish(
    j: &LaneJob<'_>,
    samples: u64,
    peak_acc: f64,
    sum_acc2: f64,
    sum_wk2: f64,
    sum_e2: f64,
    n_e: u64,
    max_x1: f64,
    max_x2: f64,
    max_x5: f64,
    max_x6: f64,
    floor_steps: u64,
    final_tau_hat: f64,
    diverged_at: f64,
    inv_zmax: f64,
    inv_static_load: f64,
    inv_force_limit: f64,
) -> Metrics {
    let n = samples.max(1) as f64;
    let max_force = j.act.area * max_x5 / j.act.eta;
    Metrics {
        peak_acc,
        rms_acc: (sum_acc2 / n).sqrt(),
        wk_rms: (sum_wk2 / n).sqrt(),
        max_deflection: max_x1,
        max_deflection_ratio: max_x1 * inv_zmax,
        max_tire_ratio: (j.car.kt * max_x2 * inv_static_load).abs(),
        max_force,
        max_force_ratio: max_force * inv_force_limit,
        max_valve: max_x6,
        rms_tracking: if n_e > 0 { (sum_e2 / n_e as f64).sqrt() } else { f64::NAN },
        final_tau_hat,
        w0_floor_steps: floor_steps,
        diverged_at,
        samples,
    }
}

// ---- explicit SIMD (std::arch) ------------------------------------------------
//
// LLVM's SLP vectoriser scalarises the 4/8-lane array body above (the per-lane
// loops are unrolled before the loop vectoriser sees them), so the AVX2 x4 and
// AVX-512 x8 kernels are written once more on a small trait over one register.
// Same operation order, IEEE ops only (no FMA): bit-identical again.

#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::*;

    pub const MAXW: usize = 32;

    /// One register of W f64 lanes. All methods are only called from functions
    /// compiled with the matching target feature.
    pub trait Simd: Copy {
        const W: usize;
        unsafe fn splat(v: f64) -> Self;
        /// a[0..W] (the caller guarantees a.len() >= W).
        unsafe fn load(a: &[f64]) -> Self;
        unsafe fn store(self, a: &mut [f64]);
        unsafe fn add(self, o: Self) -> Self;
        unsafe fn sub(self, o: Self) -> Self;
        unsafe fn mul(self, o: Self) -> Self;
        unsafe fn div(self, o: Self) -> Self;
        unsafe fn sqrt(self) -> Self;
        unsafe fn abs(self) -> Self;
        /// f64::max(o, self) for a non-NaN `o` (maxpd returns its second operand on NaN).
        unsafe fn max_onto(self, o: Self) -> Self;
        /// if self < o { x } else { y } (ordered: false on NaN).
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self;
        /// if self > o { x } else { y }.
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self;
        /// if self != 0 { x } else { y } (mask vectors of 0.0 / 1.0).
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self;
        /// if self is not NaN { x } else { y }.
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self;
        /// Bit l set where self[l] < o[l].
        unsafe fn lt_bits(self, o: Self) -> u32;
    }

    #[derive(Clone, Copy)]
    pub struct F4(__m256d);
    #[derive(Clone, Copy)]
    pub struct F8(__m512d);

    impl Simd for F4 {
        const W: usize = 4;
        #[inline(always)]
        unsafe fn splat(v: f64) -> Self { F4(_mm256_set1_pd(v)) }
        #[inline(always)]
        unsafe fn load(a: &[f64]) -> Self { debug_assert!(a.len() >= 4); F4(_mm256_loadu_pd(a.as_ptr())) }
        #[inline(always)]
        unsafe fn store(self, a: &mut [f64]) { debug_assert!(a.len() >= 4); _mm256_storeu_pd(a.as_mut_ptr(), self.0) }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self { F4(_mm256_add_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self { F4(_mm256_sub_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self { F4(_mm256_mul_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self { F4(_mm256_div_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self { F4(_mm256_sqrt_pd(self.0)) }
        #[inline(always)]
        unsafe fn abs(self) -> Self { F4(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0)) }
        #[inline(always)]
        unsafe fn max_onto(self, o: Self) -> Self { F4(_mm256_max_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_NEQ_UQ>(self.0, _mm256_setzero_pd())))
        }
        #[inline(always)]
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_ORD_Q>(self.0, self.0)))
        }
        #[inline(always)]
        unsafe fn lt_bits(self, o: Self) -> u32 { _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)) as u32 }
    }

    impl Simd for F8 {
        const W: usize = 8;
        #[inline(always)]
        unsafe fn splat(v: f64) -> Self { F8(_mm512_set1_pd(v)) }
        #[inline(always)]
        unsafe fn load(a: &[f64]) -> Self { debug_assert!(a.len() >= 8); F8(_mm512_loadu_pd(a.as_ptr())) }
        #[inline(always)]
        unsafe fn store(self, a: &mut [f64]) { debug_assert!(a.len() >= 8); _mm512_storeu_pd(a.as_mut_ptr(), self.0) }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self { F8(_mm512_add_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self { F8(_mm512_sub_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self { F8(_mm512_mul_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self { F8(_mm512_div_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self { F8(_mm512_sqrt_pd(self.0)) }
        #[inline(always)]
        unsafe fn abs(self) -> Self { F8(_mm512_abs_pd(self.0)) }
        #[inline(always)]
        unsafe fn max_onto(self, o: Self) -> Self { F8(_mm512_max_pd(self.0, o.0)) }
        #[inline(always)]
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(self.0, _mm512_setzero_pd()), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_ORD_Q>(self.0, self.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn lt_bits(self, o: Self) -> u32 { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0) as u32 }
    }

    /// Two registers side by side (W = 2 S::W): independent dependency chains
    /// interleaved instruction by instruction, to hide sqrt/div latency.
    #[derive(Clone, Copy)]
    pub struct Pair<S>(S, S);

    impl<S: Simd> Simd for Pair<S> {
        const W: usize = 2 * S::W;
        #[inline(always)]
        unsafe fn splat(v: f64) -> Self { Pair(S::splat(v), S::splat(v)) }
        #[inline(always)]
        unsafe fn load(a: &[f64]) -> Self { Pair(S::load(a), S::load(&a[S::W..])) }
        #[inline(always)]
        unsafe fn store(self, a: &mut [f64]) { self.0.store(a); self.1.store(&mut a[S::W..]) }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self { Pair(self.0.add(o.0), self.1.add(o.1)) }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self { Pair(self.0.sub(o.0), self.1.sub(o.1)) }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self { Pair(self.0.mul(o.0), self.1.mul(o.1)) }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self { Pair(self.0.div(o.0), self.1.div(o.1)) }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self { Pair(self.0.sqrt(), self.1.sqrt()) }
        #[inline(always)]
        unsafe fn abs(self) -> Self { Pair(self.0.abs(), self.1.abs()) }
        #[inline(always)]
        unsafe fn max_onto(self, o: Self) -> Self { Pair(self.0.max_onto(o.0), self.1.max_onto(o.1)) }
        #[inline(always)]
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
            Pair(self.0.lt_sel(o.0, x.0, y.0), self.1.lt_sel(o.1, x.1, y.1))
        }
        #[inline(always)]
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
            Pair(self.0.gt_sel(o.0, x.0, y.0), self.1.gt_sel(o.1, x.1, y.1))
        }
        #[inline(always)]
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self { Pair(self.0.nz_sel(x.0, y.0), self.1.nz_sel(x.1, y.1)) }
        #[inline(always)]
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self { Pair(self.0.ord_sel(x.0, y.0), self.1.ord_sel(x.1, y.1)) }
        #[inline(always)]
        unsafe fn lt_bits(self, o: Self) -> u32 { self.0.lt_bits(o.0) | (self.1.lt_bits(o.1) << S::W) }
    }

    use super::{delay_of, finish, Controller, Group, LaneJob, LaneRoad, Metrics, Ring};
    use crate::iso2631::WkFilter;
    use crate::road::Road;

    struct P<S> {
        ks: S, cs: S, kt: S, ct: S, inv_ms: S, inv_mu: S, s_over_eta: S, neg_beta: S, eta_alpha_s: S,
        eta_sigma: S, inv_eta: S, inv_tau: S, floor2: S, ps: S, xv_lo: S, xv_hi: S, k: [S; 5], neg_h1: S,
        neg_gamma: S, tau_min: S, tau_max: S, neg_boe: S, alpha_s: S, sigma: S, dt: S, h2: S, dt6: S,
        ms: S, passive: S, not_passive: S, wk: [[S; 5]; 4],
    }

    #[inline(always)]
    unsafe fn sgn<S: Simd>(x: S) -> S {
        let (z, o) = (S::splat(0.0), S::splat(1.0));
        x.gt_sel(z, o, z).sub(x.lt_sel(z, o, z))
    }

    #[inline(always)]
    unsafe fn deriv<S: Simd, const MIXED: bool>(p: &P<S>, y: &[S; 6], u: S, xrd: S) -> [S; 6] {
        let z = S::splat(0.0);
        let rel_v = y[2].sub(y[3]);
        let fs = p.ks.mul(y[0]).add(p.cs.mul(rel_v));
        let fa = p.s_over_eta.mul(y[4]);
        let arg = p.ps.sub(sgn(y[5]).mul(y[4]).mul(p.inv_eta));
        let w0 = arg.max_onto(p.floor2).sqrt();
        let dx5 = p.neg_beta.mul(y[4]).sub(p.eta_alpha_s.mul(rel_v)).add(p.eta_sigma.mul(y[5]).mul(w0));
        let dx6 = u.sub(y[5]).mul(p.inv_tau);
        let wv = y[3].sub(xrd);
        [
            rel_v,
            wv,
            fa.sub(fs).mul(p.inv_ms), // (-fs + fa) exactly
            fs.sub(p.kt.mul(y[1])).sub(p.ct.mul(wv)).sub(fa).mul(p.inv_mu),
            if MIXED { p.passive.nz_sel(z, dx5) } else { dx5 },
            if MIXED { p.passive.nz_sel(z, dx6) } else { dx6 },
        ]
    }

    #[inline(always)]
    unsafe fn axpy<S: Simd>(x: &[S; 6], k: &[S; 6], h: S) -> [S; 6] {
        [x[0].add(k[0].mul(h)), x[1].add(k[1].mul(h)), x[2].add(k[2].mul(h)),
         x[3].add(k[3].mul(h)), x[4].add(k[4].mul(h)), x[5].add(k[5].mul(h))]
    }

    #[inline(always)]
    fn arr(v: [f64; MAXW]) -> [f64; MAXW] {
        v
    }

    /// The kernel; MIXED = the group has passive or valve lanes (else every
    /// lane is master-slave and the per-lane controller selects are skipped).
    #[inline(always)]
    pub(super) unsafe fn run_simd<S: Simd>(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
        let all_ms = g.idx.iter().all(|&i| matches!(g.jobs[i].ctrl, Controller::MasterSlave(_)));
        if all_ms {
            run_simd_k::<S, false>(g, ring, out)
        } else {
            run_simd_k::<S, true>(g, ring, out)
        }
    }

    #[inline(always)]
    unsafe fn run_simd_k<S: Simd, const MIXED: bool>(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) {
        let w = S::W;
        let live = g.idx.len();
        let jobs: [&LaneJob<'_>; MAXW] = std::array::from_fn(|l| &g.jobs[g.idx[l.min(live - 1)]]);
        let f = |h: &dyn Fn(&LaneJob<'_>) -> f64| -> [f64; MAXW] { std::array::from_fn(|l| h(jobs[l])) };
        let v = |a: [f64; MAXW]| S::load(&arr(a)[..]);
        let slave = |j: &LaneJob<'_>| match j.ctrl {
            Controller::MasterSlave(s) => Some(*s),
            _ => None,
        };
        let mut wk = [[[0.0; MAXW]; 5]; 4];
        let mut wk_ok = [false; MAXW];
        for l in 0..w {
            if let Ok(fl) = WkFilter::new(jobs[l].cfg.dt) {
                wk_ok[l] = true;
                for (s, b) in fl.sections().iter().enumerate() {
                    wk[s][0][l] = b.b0;
                    wk[s][1][l] = b.b1;
                    wk[s][2][l] = b.b2;
                    wk[s][3][l] = b.a1;
                    wk[s][4][l] = b.a2;
                }
            }
        }
        let is_ms: [bool; MAXW] = std::array::from_fn(|l| slave(jobs[l]).is_some());
        let is_passive: [bool; MAXW] = std::array::from_fn(|l| matches!(jobs[l].ctrl, Controller::Passive));
        let p = P::<S> {
            ks: v(f(&|j| j.car.ks)),
            cs: v(f(&|j| j.car.cs)),
            kt: v(f(&|j| j.car.kt)),
            ct: v(f(&|j| j.car.ct)),
            inv_ms: v(f(&|j| 1.0 / j.car.ms)),
            inv_mu: v(f(&|j| 1.0 / j.car.mu)),
            s_over_eta: v(f(&|j| j.act.area / j.act.eta)),
            neg_beta: v(f(&|j| -j.act.beta)),
            eta_alpha_s: v(f(&|j| j.act.eta * j.act.alpha * j.act.area)),
            eta_sigma: v(f(&|j| j.act.eta * j.act.sigma)),
            inv_eta: v(f(&|j| 1.0 / j.act.eta)),
            inv_tau: v(f(&|j| 1.0 / j.act.tau)),
            floor2: v(f(&|j| j.act.w0_floor * j.act.w0_floor)),
            ps: v(f(&|j| j.act.ps)),
            xv_lo: v(f(&|j| -j.act.xv_max)),
            xv_hi: v(f(&|j| j.act.xv_max)),
            k: std::array::from_fn(|i| v(f(&|j| slave(j).map_or(0.0, |s| s.k[i])))),
            neg_h1: v(f(&|j| slave(j).map_or(0.0, |s| -s.h1))),
            neg_gamma: v(f(&|j| slave(j).map_or(0.0, |s| -s.gamma_tau))),
            tau_min: v(f(&|j| slave(j).map_or(1.0, |s| s.tau_min))),
            tau_max: v(f(&|j| slave(j).map_or(1.0, |s| s.tau_max))),
            neg_boe: v(f(&|j| -(j.act.beta / j.act.eta))),
            alpha_s: v(f(&|j| j.act.alpha * j.act.area)),
            sigma: v(f(&|j| j.act.sigma)),
            dt: v(f(&|j| j.cfg.dt)),
            h2: v(f(&|j| 0.5 * j.cfg.dt)),
            dt6: v(f(&|j| j.cfg.dt / 6.0)),
            ms: v(std::array::from_fn(|l| if is_ms[l] { 1.0 } else { 0.0 })),
            passive: v(std::array::from_fn(|l| if is_passive[l] { 1.0 } else { 0.0 })),
            not_passive: v(std::array::from_fn(|l| if is_passive[l] { 0.0 } else { 1.0 })),
            wk: std::array::from_fn(|s| std::array::from_fn(|c| v(wk[s][c]))),
        };
        let dt_l = f(&|j| j.cfg.dt);
        let n: [usize; MAXW] = std::array::from_fn(|l| jobs[l].cfg.n_steps);
        let n_max = n[..w].iter().copied().max().unwrap_or(0);
        let roads: [LaneRoad<'_>; MAXW] = std::array::from_fn(|l| {
            let i = g.idx[l.min(live - 1)];
            match (jobs[l].road, g.tables.of_job[i]) {
                (Road::Profile { heights }, _) => LaneRoad::Profile(heights.as_slice()),
                (_, Some(t)) => LaneRoad::Table(g.tables.tables[t].as_slice()),
                _ => LaneRoad::Zero,
            }
        });
        let valve: [Option<&[f64]>; MAXW] = std::array::from_fn(|l| match jobs[l].ctrl {
            Controller::Valve(u) => Some(u.as_slice()),
            _ => None,
        });
        let any_valve = valve[..w].iter().any(|v| v.is_some());
        let same_n = n[..w].iter().all(|&m| m == n[0]);
        let shared_road: Option<LaneRoad<'_>> = match roads[0] {
            LaneRoad::Zero if roads[..w].iter().all(|r| matches!(r, LaneRoad::Zero)) => Some(LaneRoad::Zero),
            LaneRoad::Table(t0)
                if same_n && roads[..w].iter().all(|r| matches!(r, LaneRoad::Table(t) if std::ptr::eq(t.as_ptr(), t0.as_ptr()))) =>
            {
                Some(LaneRoad::Table(t0))
            }
            _ => None,
        };
        let inv_static_load = f(&|j| 1.0 / j.car.static_tire_load());
        let inv_zmax = f(&|j| 1.0 / j.cfg.zmax);
        let inv_force_limit = f(&|j| 1.0 / j.cfg.force_limit);

        let mut x: [S; 6] = std::array::from_fn(|i| {
            v(std::array::from_fn(|l| if is_passive[l] && i >= 4 { 0.0 } else { jobs[l].cfg.x0[i] }))
        });
        let mut tau_hat = v(f(&|j| slave(j).map_or(1.0, |s| s.tau_hat0)));
        let cap = ring.cap;
        ring.buf.clear();
        ring.buf.resize(2 * w * cap, 0.0);
        let delay: [usize; MAXW] = std::array::from_fn(|l| delay_of(jobs[l]));
        let mut wslot = 0usize;
        let mut rslot: [usize; MAXW] = std::array::from_fn(|l| (cap - delay[l]) % cap);
        let same_delay = delay[..w].iter().all(|&d| d == delay[0]);
        let mut next_end = n[..w].iter().copied().min().unwrap_or(0);

        let z = S::splat(0.0);
        let one = S::splat(1.0);
        let two = S::splat(2.0);
        let nan = S::splat(f64::NAN);
        let bound = S::splat(1e6);
        let (mut peak_acc, mut sum_acc2, mut sum_wk2, mut sum_e2, mut n_e, mut floor_steps) = (z, z, z, z, z, z);
        let (mut max_x1, mut max_x2, mut max_x5, mut max_x6) = (z, z, z, z);
        let mut wks = [[z; 2]; 4];
        let full: u32 = if w >= 32 { u32::MAX } else { (1u32 << w) - 1 };
        let mut active: u32 = full;

        // Snapshot of one lane's accumulators into its Metrics.
        macro_rules! end_lane {
            ($l:expr, $k:expr, $div:expr) => {{
                let l = $l;
                if l < live {
                    let mut a = [[0.0; MAXW]; 11];
                    for (d, s) in a.iter_mut().zip([peak_acc, sum_acc2, sum_wk2, sum_e2, n_e, floor_steps,
                                                    max_x1, max_x2, max_x5, max_x6, tau_hat]) {
                        s.store(d);
                    }
                    out[l] = finish(
                        jobs[l], $k as u64 + 1, a[0][l], a[1][l], if wk_ok[l] { a[2][l] } else { f64::NAN },
                        a[3][l], a[4][l] as u64, a[6][l], a[7][l], a[8][l], a[9][l], a[5][l] as u64,
                        if is_ms[l] { a[10][l] } else { f64::NAN }, $div,
                        inv_zmax[l], inv_static_load[l], inv_force_limit[l],
                    );
                }
            }};
        }

        for k in 0..=n_max {
            let (r0, rm, re) = match shared_road {
                Some(LaneRoad::Zero) => (z, z, z),
                Some(LaneRoad::Table(t)) => {
                    let kk = k.min(n[0]);
                    (S::splat(t[2 * kk]), S::splat(t[2 * kk + 1]), S::splat(t[2 * kk + 2]))
                }
                _ => {
                    let (mut a, mut b, mut c) = ([0.0; MAXW], [0.0; MAXW], [0.0; MAXW]);
                    for l in 0..w {
                        let kk = k.min(n[l]);
                        match roads[l] {
                            LaneRoad::Zero => {}
                            LaneRoad::Table(t) => {
                                a[l] = t[2 * kk];
                                b[l] = t[2 * kk + 1];
                                c[l] = t[2 * kk + 2];
                            }
                            LaneRoad::Profile(h) => {
                                let s = kk.min(n[l] - 1);
                                let q = (h[s + 1] - h[s]) / dt_l[l];
                                a[l] = q;
                                b[l] = q;
                                c[l] = q;
                            }
                        }
                    }
                    (S::load(&a), S::load(&b), S::load(&c))
                }
            };

            let mut k1 = deriv::<S, MIXED>(&p, &x, z, r0);
            let arg = p.ps.sub(sgn(x[5]).mul(x[4]).mul(p.inv_eta));
            let w0 = arg.max_onto(p.floor2).sqrt();
            floor_steps = floor_steps.add(arg.lt_sel(p.floor2, p.not_passive, z));

            let mut uh = z;
            let mut uhd = z;
            for i in 0..5 {
                uh = uh.add(p.k[i].mul(x[i]));
                uhd = uhd.add(p.k[i].mul(k1[i]));
            }
            let (ud, udd) = {
                let b = 2 * w * wslot;
                uh.store(&mut ring.buf[b..b + w]);
                uhd.store(&mut ring.buf[b + w..b + 2 * w]);
                wslot = if wslot + 1 == cap { 0 } else { wslot + 1 };
                if same_delay {
                    let b = 2 * w * rslot[0];
                    let r = if rslot[0] + 1 == cap { 0 } else { rslot[0] + 1 };
                    rslot[0] = r;
                    (S::load(&ring.buf[b..b + w]), S::load(&ring.buf[b + w..b + 2 * w]))
                } else {
                    let (mut a, mut c) = ([0.0; MAXW], [0.0; MAXW]);
                    for l in 0..w {
                        let b = 2 * w * rslot[l];
                        a[l] = ring.buf[b + l];
                        c[l] = ring.buf[b + w + l];
                        rslot[l] = if rslot[l] + 1 == cap { 0 } else { rslot[l] + 1 };
                    }
                    (S::load(&a), S::load(&c))
                }
            };

            let u_ext = if any_valve {
                let mut a = [0.0; MAXW];
                for l in 0..w {
                    if let Some(c) = valve[l] {
                        a[l] = c[k.min(c.len() - 1)];
                    }
                }
                S::load(&a)
            } else {
                z
            };
            let vv = x[5].mul(w0);
            let el = vv.sub(ud);
            let phi = p.neg_boe.mul(x[4]).sub(p.alpha_s.mul(x[2].sub(x[3]))).add(p.sigma.mul(vv));
            let nu = p.neg_h1.mul(el).add(x[5].abs().mul(phi).div(two.mul(w0))).add(udd);
            let u_law = x[5].add(tau_hat.div(w0).mul(nu));
            let u = if MIXED { p.ms.nz_sel(u_law, u_ext) } else { u_law };
            let e = if MIXED { p.ms.nz_sel(el, nan) } else { el };
            let thd = p.neg_gamma.mul(el).mul(nu);

            // Metrics sample.
            let a = k1[2];
            peak_acc = a.abs().max_onto(peak_acc);
            sum_acc2 = sum_acc2.add(a.mul(a));
            let mut y = a;
            for s in 0..4 {
                let c = &p.wk[s];
                let yo = c[0].mul(y).add(wks[s][0]);
                wks[s][0] = c[1].mul(y).sub(c[3].mul(yo)).add(wks[s][1]);
                wks[s][1] = c[2].mul(y).sub(c[4].mul(yo));
                y = yo;
            }
            sum_wk2 = sum_wk2.add(y.mul(y));
            max_x1 = x[0].abs().max_onto(max_x1);
            max_x2 = x[1].abs().max_onto(max_x2);
            max_x5 = x[4].abs().max_onto(max_x5);
            max_x6 = x[5].abs().max_onto(max_x6);
            sum_e2 = sum_e2.add(e.ord_sel(e.mul(e), z));
            n_e = n_e.add(e.ord_sel(one, z));

            if k == next_end {
                for l in 0..w {
                    if active & (1 << l) != 0 && k == n[l] {
                        active &= !(1 << l);
                        end_lane!(l, k, f64::NAN);
                    }
                }
                next_end = (0..w).filter(|&l| active & (1 << l) != 0).map(|l| n[l]).min().unwrap_or(usize::MAX);
            }
            if active == 0 {
                break;
            }

            let d6 = u.sub(x[5]).mul(p.inv_tau);
            k1[5] = if MIXED { p.passive.nz_sel(z, d6) } else { d6 };
            let k2 = deriv::<S, MIXED>(&p, &axpy(&x, &k1, p.h2), u, rm);
            let k3 = deriv::<S, MIXED>(&p, &axpy(&x, &k2, p.h2), u, rm);
            let k4 = deriv::<S, MIXED>(&p, &axpy(&x, &k3, p.dt), u, re);
            for i in 0..6 {
                x[i] = x[i].add(k1[i].add(k2[i].add(k3[i]).mul(two)).add(k4[i]).mul(p.dt6));
            }
            let x6 = x[5].lt_sel(p.xv_lo, p.xv_lo, x[5]);
            x[5] = x6.gt_sel(p.xv_hi, p.xv_hi, x6);
            let t = tau_hat.add(p.dt.mul(thd));
            let t = t.lt_sel(p.tau_min, p.tau_min, t);
            tau_hat = t.gt_sel(p.tau_max, p.tau_max, t);
            let mut ok = full;
            for i in 0..6 {
                ok &= x[i].abs().lt_bits(bound);
            }
            let bad = active & !ok & full;
            if bad != 0 {
                let mut xs = [[0.0; MAXW]; 6];
                for i in 0..6 {
                    x[i].store(&mut xs[i]);
                }
                for l in 0..w {
                    if bad & (1 << l) != 0 {
                        active &= !(1 << l);
                        end_lane!(l, k, (k + 1) as f64 * dt_l[l]);
                        for xi in xs.iter_mut() {
                            xi[l] = 0.0;
                        }
                    }
                }
                for i in 0..6 {
                    x[i] = S::load(&xs[i]);
                }
                if active == 0 {
                    break;
                }
            }
        }
    }
}


#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Gain, State};
    use crate::sim::simulate;
    use crate::slave::SlaveParams;

    fn ms(k: [f64; 5], h1: f64, g: f64) -> Controller {
        Controller::MasterSlave(SlaveParams {
            k: Gain::from_column_slice(&k),
            h1,
            gamma_tau: g,
            tau_hat0: 1.0 / 30.0,
            tau_min: 0.01,
            tau_max: 0.1,
        })
    }

    use crate::params::SEED_K;

    struct Case {
        car: Car,
        act: Actuator,
        ctrl: Controller,
        road: Road,
        cfg: SimConfig,
    }

    fn cases() -> Vec<Case> {
        let bump = Road::bump(0.06, 8.0, 0.0).unwrap();
        let mut v = Vec::new();
        for i in 0..11 {
            let fi = i as f64;
            let car = Car { ms: 973.0 * (0.8 + 0.05 * fi), mu: 114.0 * (1.1 - 0.02 * fi), ..Car::default() };
            let act = Actuator { tau: (1.0 / 30.0) * (0.7 + 0.07 * fi), ..Actuator::default() };
            let mut k = SEED_K;
            k[i % 5] *= 1.0 + 0.03 * fi;
            let road = if i % 3 == 2 { Road::bump(0.04 + 0.002 * fi, 6.0 + fi * 0.5, 0.01 * fi).unwrap() } else { bump.clone() };
            let cfg = SimConfig { n_steps: 6000, delay_steps: 5 * i, record: false, ..Default::default() };
            v.push(Case { car, act, ctrl: ms(k, 150.0 + 10.0 * fi, 0.05 * (1.0 + fi)), road, cfg });
        }
        // Valve travel limit and the w0 floor active: big bump, weak limit.
        let act = Actuator { xv_max: 2e-4, ps: 1.5e6, ..Actuator::default() };
        v.push(Case {
            car: Car::default(),
            act,
            ctrl: ms(SEED_K, 200.0, 0.05),
            road: Road::bump(0.12, 10.0, 0.0).unwrap(),
            cfg: SimConfig { n_steps: 5000, delay_steps: 20, record: false, ..Default::default() },
        });
        // Passive and valve lanes, a profile road, a sine road, a different n_steps and dt, x0.
        let prof: Vec<f64> = (0..=7001).map(|k| 0.01 * ((k as f64) * 0.003).sin() + 0.002 * ((k as f64) * 0.07).cos()).collect();
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: Controller::Passive,
            road: Road::profile(prof.clone()).unwrap(),
            cfg: SimConfig { n_steps: 7000, record: false, ..Default::default() },
        });
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: Controller::Valve((0..4000).map(|k| 1e-4 * ((k as f64) * 0.01).sin()).collect()),
            road: Road::sine(0.01, 2.0, 0.3).unwrap(),
            cfg: SimConfig { n_steps: 4000, record: false, ..Default::default() },
        });
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: ms(SEED_K, 200.0, 0.05),
            road: Road::profile(prof).unwrap(),
            cfg: SimConfig {
                n_steps: 3500,
                dt: 2e-4,
                delay_steps: 10,
                record: false,
                x0: State::new(0.01, -0.002, 0.1, 0.0, 0.0, 0.0),
                ..Default::default()
            },
        });
        // Diverges: an absurd gain.
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: ms([1e4, -3e5, 2e3, 1e4, 5e2], 200.0, 0.05),
            road: Road::bump(0.06, 8.0, 0.0).unwrap(),
            cfg: SimConfig { n_steps: 3000, delay_steps: 30, record: false, ..Default::default() },
        });
        v
    }

    fn same(a: &Metrics, b: &Metrics) -> bool {
        let f = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
        f(a.peak_acc, b.peak_acc)
            && f(a.rms_acc, b.rms_acc)
            && f(a.wk_rms, b.wk_rms)
            && f(a.max_deflection, b.max_deflection)
            && f(a.max_deflection_ratio, b.max_deflection_ratio)
            && f(a.max_tire_ratio, b.max_tire_ratio)
            && f(a.max_force, b.max_force)
            && f(a.max_force_ratio, b.max_force_ratio)
            && f(a.max_valve, b.max_valve)
            && f(a.rms_tracking, b.rms_tracking)
            && f(a.final_tau_hat, b.final_tau_hat)
            && a.w0_floor_steps == b.w0_floor_steps
            && f(a.diverged_at, b.diverged_at)
            && a.samples == b.samples
    }

    /// Every lane, every kernel and width, partial last groups included (16 jobs
    /// in groups of 32, 16, 8 and 4 lanes), bit-identical to the scalar path.
    #[test]
    fn lanes_equal_scalar_bitwise() {
        let cs = cases();
        let jobs: Vec<LaneJob<'_>> =
            cs.iter().map(|c| LaneJob { car: &c.car, act: &c.act, ctrl: &c.ctrl, road: &c.road, cfg: &c.cfg }).collect();
        let scalar: Vec<Metrics> =
            cs.iter().map(|c| simulate(&c.car, &c.act, &c.ctrl, &c.road, &c.cfg).unwrap().metrics).collect();
        assert!(scalar.last().unwrap().diverged(), "the divergence case must diverge");
        assert_eq!(scalar[11].max_valve, 2e-4, "the travel-limit case must hit the limit");
        assert!(scalar[11].w0_floor_steps > 0, "the floor case must reach the floor: {:?}", scalar[11]);
        for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
            if !kernel.available() {
                continue;
            }
            for lanes in SUPPORTED_LANES {
                // Also a rotated order, so each job runs in another lane and group.
                for rot in [0, 3] {
                    let mut order: Vec<usize> = (0..jobs.len()).collect();
                    order.rotate_left(rot);
                    let js: Vec<LaneJob<'_>> = order.iter().map(|&i| jobs[i]).collect();
                    let got = simulate_lanes_using(&js, kernel, lanes).unwrap();
                    for (o, &i) in order.iter().enumerate() {
                        let m = got[o].as_ref().unwrap();
                        assert!(same(m, &scalar[i]), "{kernel:?} x{lanes} job {i}:\n{m:?}\n{:?}", scalar[i]);
                    }
                }
            }
        }
        let auto = simulate_lanes(&jobs);
        for (a, s) in auto.iter().zip(&scalar) {
            assert!(same(a.as_ref().unwrap(), s));
        }
    }

    /// Lanes sharing one delay and one road (the vector-load ring path and the
    /// broadcast road path), 20 jobs: partial last groups at every width.
    #[test]
    fn shared_delay_and_road_equal_scalar_bitwise() {
        let road = Road::bump(0.06, 8.0, 0.0).unwrap();
        let cfg = SimConfig { n_steps: 4000, delay_steps: 20, record: false, ..Default::default() };
        let cars: Vec<Car> = (0..20).map(|i| Car { ms: 800.0 + 20.0 * i as f64, ..Car::default() }).collect();
        let act = Actuator::default();
        let ctrl = ms(SEED_K, 200.0, 0.05);
        let jobs: Vec<LaneJob<'_>> = cars.iter().map(|c| LaneJob { car: c, act: &act, ctrl: &ctrl, road: &road, cfg: &cfg }).collect();
        let scalar: Vec<Metrics> = cars.iter().map(|c| simulate(c, &act, &ctrl, &road, &cfg).unwrap().metrics).collect();
        for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Avx512] {
            if !kernel.available() {
                continue;
            }
            for lanes in SUPPORTED_LANES {
                let got = simulate_lanes_using(&jobs, kernel, lanes).unwrap();
                for (i, (g, s)) in got.iter().zip(&scalar).enumerate() {
                    assert!(same(g.as_ref().unwrap(), s), "{kernel:?} x{lanes} job {i}");
                }
            }
        }
    }

    #[test]
    fn invalid_job_is_reported_and_others_run() {
        let cs = cases();
        let bad_cfg = SimConfig { n_steps: 0, ..cs[0].cfg.clone() };
        let mut jobs: Vec<LaneJob<'_>> =
            cs.iter().take(3).map(|c| LaneJob { car: &c.car, act: &c.act, ctrl: &c.ctrl, road: &c.road, cfg: &c.cfg }).collect();
        jobs.insert(1, LaneJob { cfg: &bad_cfg, ..jobs[0] });
        let got = simulate_lanes(&jobs);
        assert!(got[1].is_err());
        let s = simulate(&cs[1].car, &cs[1].act, &cs[1].ctrl, &cs[1].road, &cs[1].cfg).unwrap().metrics;
        assert!(same(got[2].as_ref().unwrap(), &s));
        assert!(simulate_lanes(&[]).is_empty());
        assert!(simulate_lanes_using(&jobs, Kernel::Portable, 5).is_err());
    }
}
