//! Lane kernel: W closed-loop runs stepped together, structure of
//! arrays, so that every arithmetic line of the step becomes one SIMD
//! instruction across W independent trajectories.
//!
//! * The step itself is `step.rs` / `slave.rs`, written once over
//!   [`Arith`]; `sim.rs` runs the same code on one f64. So each lane's metrics
//!   are bit-identical to `sim::simulate` of the same job (tested below), on
//!   every kernel and width.
//! * One generic body (`run_simd`) per instruction set, chosen at run time
//!   (`Kernel::detect`): AVX-512F (F8 registers), AVX2 + FMA (F4), or the
//!   portable baseline (f64 lanes; there `mul_add` is libm's fma: the same
//!   bits, slower). Wider groups are `Pair`s of registers, interleaving
//!   independent dependency chains. No global `-C target-cpu`, so the wheel
//!   stays portable.
//! * Branch-free sgn, w0 floor, valve-travel clamp and tau_hat projection
//!   (selects); no allocation per step (the road blocks and the delay ring
//!   are allocated once per call and reused across groups).
//! * Delay ring laid out `[slot][lane]`: one vector store per step, one load
//!   per lane at its own delay (lanes may have different delays).
//! * Every job parameter may differ per lane: car, actuator, controller
//!   (master-slave, passive or valve), road, dt, n_steps, delay, x0.
//!   A lane that ends (n_steps reached or diverged) has its metrics frozen at
//!   that step; the group runs until its last lane ends. A partial last group
//!   is padded with copies of one of its jobs whose results are dropped.
//!
//! Roads: one `RoadFeed` (rust/road.rs) per distinct (road, dt, n_steps) of a
//! group, read a block of `FEED_BLOCK` steps at a time, the values of
//! `Road::step` itself (so they are the scalar path's) and an ISO 8608 road
//! generated as the group runs: a group holds O(lanes x block) road values,
//! not O(n_steps) (docs/reliability.md, "Limits").
//! Only metrics are produced (`cfg.record` / `decimate` are ignored).
#![allow(clippy::needless_range_loop)] // per-lane / per-component index loops are the clearest form here

use crate::arith::{Arith, Pair};
#[cfg(target_arch = "x86_64")]
use crate::arith::{F4, F8};
use crate::cancel::Cancel;
use crate::error::{CoreError, CoreResult};
use crate::estimator::MAX_SENSORS;
use crate::iso2631::{biquad_step, WkFilter};
use crate::limits::DIVERGENCE_BOUND;
use crate::metrics::{Metrics, Scales, Totals};
use crate::params::{Actuator, Car};
use crate::road::{Road, RoadFeed, FEED_BLOCK};
use crate::sensing::SensedLoop;
use crate::sensors::SensorNoise;
use crate::sim::{validate, Controller, SimConfig};
use crate::slave::{adapt, law};
use crate::step::{advance, dot5, start, Coef};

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
    /// 256-bit vectors (AVX2 with FMA).
    Avx2,
    /// 512-bit vectors (AVX-512F).
    Avx512,
}

impl Kernel {
    /// The widest kernel this CPU runs.
    pub fn detect() -> Kernel {
        #[cfg(target_arch = "x86_64")]
        {
            if Kernel::Avx512.available() {
                return Kernel::Avx512;
            }
            if Kernel::Avx2.available() {
                return Kernel::Avx2;
            }
        }
        Kernel::Portable
    }

    pub fn available(self) -> bool {
        match self {
            Kernel::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx2")
                    && std::is_x86_feature_detected!("fma")
            }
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

/// Group widths accepted. Each kernel runs them with the copies it has ([`compiled_width`]):
/// the runs of a lane are bit-identical at every width, so only the speed depends on it.
pub const SUPPORTED_LANES: [usize; 4] = [4, 8, 16, 32];

/// The width of the kernel copy that runs a requested group width: the widest copy of the
/// kernel not wider than `lanes` (its narrowest if none is). Portable has 4; AVX2 4 and 8;
/// AVX-512 8 and 16. The other widths measured within 3 % of these (benches/README.md,
/// "Build time") and each copy is a large monomorphised body: twelve copies were most of
/// the wheel's compile time.
pub fn compiled_width(kernel: Kernel, lanes: usize) -> usize {
    let copies: &[usize] = match kernel {
        Kernel::Portable => &[4],
        Kernel::Avx2 => &[4, 8],
        Kernel::Avx512 => &[8, 16],
    };
    copies.iter().copied().filter(|&w| w <= lanes).max().unwrap_or(copies[0])
}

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
pub fn simulate_lanes_using(
    jobs: &[LaneJob<'_>],
    kernel: Kernel,
    lanes: usize,
) -> CoreResult<Vec<CoreResult<Metrics>>> {
    simulate_lanes_cancellable(jobs, kernel, lanes, Cancel::never())
}

/// [`simulate_lanes_using`] that stops with `Err(CoreError::Interrupted)`
/// (and nothing else) soon after `cancel` is set: every group polls it once
/// per road block (`road::FEED_BLOCK` steps).
pub fn simulate_lanes_cancellable(
    jobs: &[LaneJob<'_>],
    kernel: Kernel,
    lanes: usize,
    cancel: &Cancel,
) -> CoreResult<Vec<CoreResult<Metrics>>> {
    if !kernel.available() {
        return Err(CoreError::invalid("kernel", format!("{kernel:?}"), "is not supported by this CPU"));
    }
    if !SUPPORTED_LANES.contains(&lanes) {
        return Err(CoreError::invalid("lanes", lanes, format!("must be one of {SUPPORTED_LANES:?}")));
    }
    let mut out: Vec<Option<CoreResult<Metrics>>> = Vec::with_capacity(jobs.len());
    let mut valid = Vec::with_capacity(jobs.len());
    for (i, j) in jobs.iter().enumerate() {
        let scalar = j.cfg.sensing.as_ref().is_some_and(|s| s.sensing.scalar_only());
        let checked = validate(j.car, j.act, j.ctrl, j.road, j.cfg).and_then(|()| {
            if scalar {
                Err(CoreError::invalid(
                    "sensing",
                    "with faults or a monitor",
                    "runs in the scalar loop only (sim::run)",
                ))
            } else {
                Ok(())
            }
        });
        match checked {
            Ok(()) => {
                out.push(None);
                valid.push(i);
            }
            Err(e) => out.push(Some(Err(e))),
        }
    }
    let max_delay = valid.iter().map(|&i| delay_of(&jobs[i])).max().unwrap_or(0);
    let mut ring = Ring { cap: max_delay + 1, buf: Vec::new(), road: Vec::new() };
    let mut metrics = vec![Metrics::empty(); 32];
    let width = compiled_width(kernel, lanes);
    for chunk in by_sensing(jobs, &valid).iter().flat_map(|b| b.chunks(width)) {
        let g = Group { jobs, idx: chunk, cancel };
        if !dispatch(kernel, width, &g, &mut ring, &mut metrics) {
            return Err(CoreError::Interrupted);
        }
        for (slot, &i) in chunk.iter().enumerate() {
            out[i] = Some(Ok(metrics[slot]));
        }
    }
    Ok(out.into_iter().map(|r| r.expect("every job has a result")).collect())
}

/// The valid jobs in buckets that may share a group: no sensing, or the same
/// sensing definition, master gain, dt and slave authority (one filter, sample
/// clock and flow clip for the group);
/// job order within a bucket. Results do not depend on the grouping.
fn by_sensing(jobs: &[LaneJob<'_>], valid: &[usize]) -> Vec<Vec<usize>> {
    let key = |i: usize| {
        let j = &jobs[i];
        match (&j.cfg.sensing, j.ctrl) {
            (Some(s), Controller::MasterSlave(p)) => {
                Some((&s.sensing, p.k, j.cfg.dt.to_bits(), p.authority, p.xv_max.to_bits()))
            }
            _ => None,
        }
    };
    let mut keys: Vec<Option<_>> = Vec::new();
    let mut out: Vec<Vec<usize>> = Vec::new();
    for &i in valid {
        let k = key(i);
        match keys.iter().position(|q| *q == k) {
            Some(b) => out[b].push(i),
            None => {
                keys.push(k);
                out.push(vec![i]);
            }
        }
    }
    out
}

fn delay_of(j: &LaneJob<'_>) -> usize {
    if j.cfg.sensing.is_some() {
        return 0; // the sampled master keeps its own ring (rust/sensing.rs)
    }
    if matches!(j.ctrl, Controller::MasterSlave(_)) {
        crate::sim::ring_len(j.cfg.delay_steps, j.cfg.n_steps)
    } else {
        0
    }
}

/// Whether two lanes read the same road (a profile by identity, not by its samples).
fn same_road(a: &Road, b: &Road) -> bool {
    match (a, b) {
        (Road::Profile { heights: x }, Road::Profile { heights: y }) => std::ptr::eq(x.as_slice(), y.as_slice()),
        _ => std::ptr::eq(a, b) || a == b,
    }
}

struct Group<'g, 'a> {
    jobs: &'g [LaneJob<'a>],
    idx: &'g [usize],
    cancel: &'g Cancel,
}

/// Delay ring, `[slot][lane]`, values and derivatives, and the road blocks
/// (`FEED_BLOCK` steps per distinct road of the group); reused across groups.
struct Ring {
    cap: usize,
    buf: Vec<f64>,
    road: Vec<[f64; 4]>,
}

/// The kernel copies: `run_simd` compiled for one instruction set and width.
macro_rules! copies {
    ($($name:ident: $feat:literal => $s:ty, $u:literal;)*) => {$(
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $feat)]
        unsafe fn $name(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) -> bool {
            run_simd::<$s, $u>(g, ring, out)
        }
    )*};
}

// The splat copy (`uniform_fields`) only where registers are paired: for one
// register it measured slower (Avx512_x8 +9 %), for pairs faster (see
// benches/README.md, "Constants shared by the lanes of a group").
copies! {
    avx2_4: "avx2,fma" => F4, false;
    avx2_8: "avx2,fma" => Pair<F4>, true;
    avx512_8: "avx512f,avx2,fma" => F8, false;
    avx512_16: "avx512f,avx2,fma" => Pair<F8>, true;
}

type P2<S> = Pair<Pair<S>>;

/// False if the group was cancelled (its metrics are then incomplete).
fn dispatch(kernel: Kernel, lanes: usize, g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) -> bool {
    // SAFETY: Portable is plain f64 arithmetic; the others were checked by
    // `simulate_lanes_cancellable` (`kernel.available()`).
    unsafe {
        match (kernel, lanes) {
            (Kernel::Portable, 4) => run_simd::<P2<f64>, false>(g, ring, out),
            #[cfg(target_arch = "x86_64")]
            (Kernel::Avx2, 4) => avx2_4(g, ring, out),
            #[cfg(target_arch = "x86_64")]
            (Kernel::Avx2, 8) => avx2_8(g, ring, out),
            #[cfg(target_arch = "x86_64")]
            (Kernel::Avx512, 8) => avx512_8(g, ring, out),
            #[cfg(target_arch = "x86_64")]
            (Kernel::Avx512, 16) => avx512_16(g, ring, out),
            _ => unreachable!("the width is one of the kernel's copies (compiled_width)"),
        }
    }
}

/// Lanes of one group at most.
const MAXW: usize = 32;

#[inline(always)]
fn arr(v: [f64; MAXW]) -> [f64; MAXW] {
    v
}

/// The per-run constants (`Coef` fields) that are the same in every lane of
/// most batches (the car's springs and dampers, the actuator but for its time
/// constant, dt, the slave's scalar gains): with `UNI` they are splats of
/// lane 0, so a `Pair`'s halves share one register (or one spill slot) for
/// each instead of two.
macro_rules! uniform_fields {
    ($m:ident) => {
        $m!(
            ks, cs, kt, ct, neg_s_over_eta, neg_beta, neg_eta_alpha_s, eta_sigma, neg_inv_eta, floor2, ps, dt6,
            xv_lo, xv_hi, h1, neg_h1, sigma, neg_boe, neg_alpha_s, neg_gamma, tau_min, tau_max;
            h
        )
    };
}

/// Whether every lane has the same bits in each of `uniform_fields` (then the
/// same dt, so the same Wk filter, too).
fn uniform(per_lane: &[Coef<f64>]) -> bool {
    let p = &per_lane[0];
    macro_rules! same {
        ($($f:ident),*; $($a:ident),*) => {
            per_lane.iter().all(|c| {
                $(c.$f.to_bits() == p.$f.to_bits() &&)*
                $(c.$a.iter().zip(&p.$a).all(|(x, y)| x.to_bits() == y.to_bits()) &&)* true
            })
        };
    }
    uniform_fields!(same)
}

fn lane_coefs(g: &Group<'_, '_>, w: usize) -> Vec<Coef<f64>> {
    let live = g.idx.len();
    (0..w)
        .map(|l| {
            let j = &g.jobs[g.idx[l.min(live - 1)]];
            let (slave, passive) = match j.ctrl {
                Controller::MasterSlave(s) => (Some(*s), false),
                c => (None, matches!(c, Controller::Passive)),
            };
            Coef::new(j.car, j.act, slave.as_ref(), passive, j.cfg.dt)
        })
        .collect()
}

/// The kernel; MIXED = the group has passive or valve lanes (else every
/// lane is master-slave and the per-lane controller selects are skipped);
/// AUTH = some lane runs the authority-aware slave (else its clips are not compiled in);
/// with U, an all-master-slave group without authority lanes whose lanes share
/// `uniform_fields` runs the copy (UNI) that holds those as splats.
#[inline(always)]
unsafe fn run_simd<S: Arith, const U: bool>(g: &Group<'_, '_>, ring: &mut Ring, out: &mut [Metrics]) -> bool {
    let all_ms = g.idx.iter().all(|&i| matches!(g.jobs[i].ctrl, Controller::MasterSlave(_)));
    // AUTH: some lane runs the authority-aware slave (docs/model.md sec. 6.4; `Coef::auth` picks the lanes).
    let auth = g.idx.iter().any(|&i| matches!(g.jobs[i].ctrl, Controller::MasterSlave(p) if p.authority));
    let per_lane = lane_coefs(g, S::W);
    // Sensing groups hold only master-slave lanes with one definition (`by_sensing`).
    if g.jobs[g.idx[0]].cfg.sensing.is_some() {
        return if auth {
            run_simd_k::<S, false, true, false, true>(g, &per_lane, ring, out)
        } else {
            run_simd_k::<S, false, false, false, true>(g, &per_lane, ring, out)
        };
    }
    match (all_ms, auth) {
        (true, false) if U && uniform(&per_lane) => run_simd_k::<S, false, false, true, false>(g, &per_lane, ring, out),
        (true, false) => run_simd_k::<S, false, false, false, false>(g, &per_lane, ring, out),
        (false, false) => run_simd_k::<S, true, false, false, false>(g, &per_lane, ring, out),
        (true, true) => run_simd_k::<S, false, true, false, false>(g, &per_lane, ring, out),
        (false, true) => run_simd_k::<S, true, true, false, false>(g, &per_lane, ring, out),
    }
}

#[inline(always)]
unsafe fn run_simd_k<S: Arith, const MIXED: bool, const AUTH: bool, const UNI: bool, const OBS: bool>(
    g: &Group<'_, '_>,
    per_lane: &[Coef<f64>],
    ring: &mut Ring,
    out: &mut [Metrics],
) -> bool {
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
                for (i, v) in b.coefficients().into_iter().enumerate() {
                    wk[s][i][l] = v;
                }
            }
        }
    }
    let is_ms: [bool; MAXW] = std::array::from_fn(|l| slave(jobs[l]).is_some());
    let is_passive: [bool; MAXW] = std::array::from_fn(|l| matches!(jobs[l].ctrl, Controller::Passive));
    let mut c = Coef::<S>::gather(per_lane);
    if UNI {
        let p = &per_lane[0];
        macro_rules! splat {
            ($($f:ident),*; $($a:ident),*) => {
                $(c.$f = S::splat(p.$f);)*
                $(c.$a = p.$a.map(|v| S::splat(v));)*
            };
        }
        uniform_fields!(splat);
    }
    let mask = |b: &[bool; MAXW], on: bool| v(std::array::from_fn(|l| if b[l] == on { 1.0 } else { 0.0 }));
    let ms = mask(&is_ms, true);
    // Without passive lanes the floor count's mask is a constant.
    let not_passive = if MIXED { mask(&is_passive, false) } else { S::splat(1.0) };
    // UNI: one dt, so one Wk filter for every lane.
    let wk: [[S; 5]; 4] =
        std::array::from_fn(|s| std::array::from_fn(|i| if UNI { S::splat(wk[s][i][0]) } else { v(wk[s][i]) }));
    let dt_l = f(&|j| j.cfg.dt);
    let n: [usize; MAXW] = std::array::from_fn(|l| jobs[l].cfg.n_steps);
    let n_max = n[..w].iter().copied().max().unwrap_or(0);
    // One feed per distinct (road, dt, n) of the group; `src[l]` is lane l's.
    let mut feeds: Vec<(RoadFeed<'_>, &Road, u64, usize)> = Vec::new();
    let mut src = [0usize; MAXW];
    for l in 0..w {
        let j = jobs[l];
        let (dt, n) = (j.cfg.dt, j.cfg.n_steps);
        src[l] = match feeds.iter().position(|f| f.2 == dt.to_bits() && f.3 == n && same_road(f.1, j.road)) {
            Some(i) => i,
            None => {
                feeds.push((j.road.feed(dt, n).expect("validated road"), j.road, dt.to_bits(), n));
                feeds.len() - 1
            }
        };
    }
    let shared_road = src[..w].iter().all(|&i| i == 0);
    let blk = &mut ring.road;
    blk.clear();
    blk.resize(feeds.len() * FEED_BLOCK, [0.0; 4]);
    let (mut blk_k0, mut blk_end) = (0usize, 0usize);
    let valve: [Option<&[f64]>; MAXW] = std::array::from_fn(|l| match jobs[l].ctrl {
        Controller::Valve(u) => Some(u.as_slice()),
        Controller::ClosedValve => Some(&[0.0][..]),
        _ => None,
    });
    let any_valve = valve[..w].iter().any(|v| v.is_some());
    let scales: Vec<Scales> =
        (0..w).map(|l| Scales::new(jobs[l].car, jobs[l].act, jobs[l].cfg.zmax, jobs[l].cfg.force_limit)).collect();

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
    // OBS: the sampled observer-based master of rust/sensing.rs, one filter per
    // lane (the group shares its matrices), each lane's noise from its run index.
    let mut sensed: Option<(SensedLoop<S>, Vec<SensorNoise>)> = if OBS {
        let (sr, k) = match (&jobs[0].cfg.sensing, jobs[0].ctrl) {
            (Some(sr), Controller::MasterSlave(p)) => (sr, p.k.as_slice()),
            _ => unreachable!("an OBS group has sensing master-slave lanes"),
        };
        let mats = sr.sensing.validated(k, jobs[0].cfg.delay_steps).expect("validated sensing");
        let noise = (0..w)
            .map(|l| {
                let r = jobs[l].cfg.sensing.as_ref().expect("an OBS lane has sensing");
                r.sensing.noise(r.run_index)
            })
            .collect();
        Some((SensedLoop::new(&sr.sensing, mats, n_max, jobs[0].cfg.dt), noise))
    } else {
        None
    };
    let eta = v(f(&|j| j.act.eta));
    let mut next_end = n[..w].iter().copied().min().unwrap_or(0);

    let z = S::splat(0.0);
    let one = S::splat(1.0);
    let nan = S::splat(f64::NAN);
    let bound = S::splat(DIVERGENCE_BOUND);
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
                for (d, s) in a.iter_mut().zip([
                    peak_acc,
                    sum_acc2,
                    sum_wk2,
                    sum_e2,
                    n_e,
                    floor_steps,
                    max_x1,
                    max_x2,
                    max_x5,
                    max_x6,
                    tau_hat,
                ]) {
                    s.store(d);
                }
                let t = Totals {
                    samples: $k as u64 + 1,
                    peak_acc: a[0][l],
                    sum_acc2: a[1][l],
                    sum_wk2: if wk_ok[l] { a[2][l] } else { f64::NAN },
                    sum_e2: a[3][l],
                    n_e: a[4][l] as u64,
                    floor_steps: a[5][l] as u64,
                    max_x1: a[6][l],
                    max_x2: a[7][l],
                    max_x5: a[8][l],
                    max_x6: a[9][l],
                };
                out[l] = t.metrics(&scales[l], if is_ms[l] { a[10][l] } else { f64::NAN }, $div);
            }
        }};
    }

    for k in 0..=n_max {
        if k == blk_end {
            if g.cancel.is_cancelled() {
                return false;
            }
            for (i, f) in feeds.iter_mut().enumerate() {
                f.0.fill(&mut blk[i * FEED_BLOCK..(i + 1) * FEED_BLOCK]);
            }
            (blk_k0, blk_end) = (k, k + FEED_BLOCK);
        }
        let j = k - blk_k0;
        // xr' at the stage times of step k (RoadFeed: `Road::step`, the scalar path's values).
        let (r0, rm, re) = if shared_road {
            let v = blk[j];
            (S::splat(v[1]), S::splat(v[2]), S::splat(v[3]))
        } else {
            let (mut a, mut b, mut c) = ([0.0; MAXW], [0.0; MAXW], [0.0; MAXW]);
            for l in 0..w {
                let v = &blk[src[l] * FEED_BLOCK + j];
                (a[l], b[l], c[l]) = (v[1], v[2], v[3]);
            }
            (S::load(&a), S::load(&b), S::load(&c))
        };

        let st = start::<S, false>(&c, &x, r0);
        floor_steps = floor_steps.add(st.arg.lt_sel(c.floor2, not_passive, z));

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
        let o = if OBS {
            let (lp, noise) = sensed.as_mut().expect("an OBS group");
            // (M32-M35) as sim.rs; each lane's noise from its own generator.
            let si = lp.step(
                k,
                &c,
                &x,
                &st,
                eta,
                AUTH,
                || {
                    let (mut nz, mut one) = ([[0.0; MAXW]; MAX_SENSORS], [0.0; MAX_SENSORS]);
                    for l in 0..w {
                        noise[l].next_into(&mut one);
                        for i in 0..MAX_SENSORS {
                            nz[i][l] = one[i];
                        }
                    }
                    std::array::from_fn(|i| S::load(&nz[i]))
                },
                |_| {},
            );
            law::<S, AUTH>(&c, &x, &si.st, si.ud, si.ud_dot, tau_hat)
        } else {
            let uh = dot5(&c.k, &x);
            let uhd = dot5(&c.k, &st.k1);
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

            law::<S, AUTH>(&c, &x, &st, ud, udd, tau_hat)
        };
        let du = if MIXED { ms.nz_sel(o.du, u_ext.sub(x[5])) } else { o.du };
        let e = if MIXED { ms.nz_sel(o.e, nan) } else { o.e };

        // Metrics sample.
        let a = st.k1[2];
        peak_acc = a.abs().max_onto(peak_acc);
        sum_acc2 = sum_acc2.add(a.mul(a));
        let mut y = a;
        for s in 0..4 {
            y = biquad_step(&wk[s], &mut wks[s], y);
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

        x = advance::<S, false>(&c, &x, &st, du, rm, re).0;
        tau_hat = adapt(&c, tau_hat, o.tau_hat_dot);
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
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::SlaveParams;
    use crate::params::{Gain, State};
    use crate::sim::simulate;

    #[test]
    fn every_accepted_width_runs_on_a_copy_the_kernel_has() {
        // the widest copy not wider than the request, else the narrowest (dispatch's arms)
        let cases = [(Kernel::Portable, [4, 4, 4, 4]), (Kernel::Avx2, [4, 8, 8, 8]), (Kernel::Avx512, [8, 8, 16, 16])];
        for (k, want) in cases {
            let got: Vec<usize> = SUPPORTED_LANES.iter().map(|&l| compiled_width(k, l)).collect();
            assert_eq!(got, want, "{k:?}");
            assert!(got.iter().all(|&w| w <= MAXW));
        }
        assert_eq!(Kernel::Avx512.default_lanes(), compiled_width(Kernel::Avx512, 16));
        assert_eq!(Kernel::Avx2.default_lanes(), compiled_width(Kernel::Avx2, 8));
        assert_eq!(Kernel::Portable.default_lanes(), compiled_width(Kernel::Portable, 4));
    }

    fn ms(k: [f64; 5], h1: f64, g: f64) -> Controller {
        Controller::MasterSlave(SlaveParams {
            k: Gain::from_column_slice(&k),
            h1,
            gamma_tau: g,
            tau_hat0: 1.0 / 30.0,
            tau_min: 0.01,
            tau_max: 0.1,
            authority: false,
            xv_max: 0.01,
        })
    }

    use crate::params::SEED_K;

    /// `c` with the authority-aware slave on, valve travel xv [m].
    fn auth(c: Controller, xv: f64) -> Controller {
        match c {
            Controller::MasterSlave(p) => Controller::MasterSlave(p.with_authority(xv)),
            other => other,
        }
    }

    /// The seed's law of an authority-aware controller.
    fn seed_law(c: &Controller) -> Controller {
        match c {
            Controller::MasterSlave(p) => Controller::MasterSlave(SlaveParams { authority: false, ..*p }),
            other => other.clone(),
        }
    }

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
            let road = if i % 3 == 2 {
                Road::bump(0.04 + 0.002 * fi, 6.0 + fi * 0.5, 0.01 * fi).unwrap()
            } else {
                bump.clone()
            };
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
        let prof: Vec<f64> =
            (0..=7001).map(|k| 0.01 * ((k as f64) * 0.003).sin() + 0.002 * ((k as f64) * 0.07).cos()).collect();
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
        // The closed valve (no command samples held) on a bump, another n_steps.
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: Controller::ClosedValve,
            road: Road::bump(0.05, 9.0, 0.02).unwrap(),
            cfg: SimConfig { n_steps: 4500, record: false, ..Default::default() },
        });
        // Streamed ISO 8608 roads (class D, two runs of one batch), master-slave and passive.
        let iso = crate::iso8608::Iso8608::new(crate::iso8608::RoadClass::D, 25.0, 0.01).unwrap();
        for (i, ctrl) in [ms(SEED_K, 200.0, 0.05), Controller::Passive].into_iter().enumerate() {
            v.push(Case {
                car: Car::default(),
                act: Actuator::default(),
                ctrl,
                road: Road::iso8608_run(iso, 11, i as u64),
                cfg: SimConfig { n_steps: 2600 + 700 * i, delay_steps: 20, record: false, ..Default::default() },
            });
        }
        // A delay far longer than the run (its ring is cut to n_steps + 1).
        v.push(Case {
            car: Car::default(),
            act: Actuator::default(),
            ctrl: ms(SEED_K, 200.0, 0.05),
            road: Road::bump(0.06, 8.0, 0.0).unwrap(),
            cfg: SimConfig { n_steps: 2500, delay_steps: 10_000_000, record: false, ..Default::default() },
        });
        // The authority-aware slave (docs/model.md sec. 6.4), saturating: a rough
        // road at speed with the 5 ms Wirtinger gain, and a big bump on a weak
        // supply with a short travel (the w0 floor too); one that never clips.
        let wirtinger = [-77.996, 73.812, -15.5066, -7.5846, -0.8079];
        let iso30 = crate::iso8608::Iso8608::new(crate::iso8608::RoadClass::D, 30.0, 0.01).unwrap();
        for (i, (ctrl, act, road, n_steps, delay_steps)) in [
            (auth(ms(wirtinger, 200.0, 0.05), 0.01), Actuator::default(), Road::iso8608_run(iso30, 3, 1), 9000, 50),
            (
                auth(ms(SEED_K, 200.0, 0.05), 2e-3),
                Actuator { ps: 1.5e6, ..Actuator::default() },
                Road::bump(0.12, 10.0, 0.0).unwrap(),
                5000,
                20,
            ),
            (auth(ms(SEED_K, 200.0, 0.05), 0.01), Actuator::default(), Road::sine(0.001, 1.0, 0.0).unwrap(), 3000, 20),
        ]
        .into_iter()
        .enumerate()
        {
            let cfg = SimConfig { n_steps: n_steps + 300 * i, delay_steps, record: false, ..Default::default() };
            v.push(Case { car: Car::default(), act, ctrl, road, cfg });
        }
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
            && f(a.bypass_at, b.bypass_at)
            && a.samples == b.samples
    }

    /// Every lane, every kernel and width, partial last groups included (20 jobs
    /// in groups of 32, 16, 8 and 4 lanes), bit-identical to the scalar path.
    #[test]
    fn lanes_equal_scalar_bitwise() {
        let cs = cases();
        let jobs: Vec<LaneJob<'_>> = cs
            .iter()
            .map(|c| LaneJob { car: &c.car, act: &c.act, ctrl: &c.ctrl, road: &c.road, cfg: &c.cfg })
            .collect();
        let scalar: Vec<Metrics> =
            cs.iter().map(|c| simulate(&c.car, &c.act, &c.ctrl, &c.road, &c.cfg).unwrap().metrics).collect();
        assert!(scalar.last().unwrap().diverged(), "the divergence case must diverge");
        assert_eq!(scalar[11].max_valve, 2e-4, "the travel-limit case must hit the limit");
        assert!(scalar[11].w0_floor_steps > 0, "the floor case must reach the floor: {:?}", scalar[11]);
        // The authority cases: the first two saturate (their metrics differ from
        // the seed law's), the last never clips (the seed law's bits).
        let auth_cases: Vec<usize> =
            (0..cs.len()).filter(|&i| matches!(cs[i].ctrl, Controller::MasterSlave(p) if p.authority)).collect();
        assert_eq!(auth_cases.len(), 3);
        for (n, &i) in auth_cases.iter().enumerate() {
            let c = &cs[i];
            let Controller::MasterSlave(p) = c.ctrl else { unreachable!() };
            let seed = simulate(&c.car, &c.act, &seed_law(&c.ctrl), &c.road, &c.cfg).unwrap().metrics;
            assert!(scalar[i].max_valve <= p.xv_max && !scalar[i].diverged(), "{:?}", scalar[i]);
            assert_eq!(same(&seed, &scalar[i]), n == 2, "authority case {n}:\n{seed:?}\n{:?}", scalar[i]);
        }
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
        // The seed's law, and the authority-aware slave with a short travel (it saturates).
        for ctrl in [ms(SEED_K, 200.0, 0.05), auth(ms(SEED_K, 200.0, 0.05), 1e-3)] {
            let jobs: Vec<LaneJob<'_>> =
                cars.iter().map(|c| LaneJob { car: c, act: &act, ctrl: &ctrl, road: &road, cfg: &cfg }).collect();
            let scalar: Vec<Metrics> =
                cars.iter().map(|c| simulate(c, &act, &ctrl, &road, &cfg).unwrap().metrics).collect();
            if let Controller::MasterSlave(p) = ctrl {
                if p.authority {
                    let seed = simulate(&cars[0], &act, &seed_law(&ctrl), &road, &cfg).unwrap().metrics;
                    assert!(seed.max_valve > 1e-3 && scalar[0].max_valve <= 1e-3, "{seed:?}\n{:?}", scalar[0]);
                }
            }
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
    }

    /// A group takes the splat copy only if every one of `uniform_fields`
    /// agrees in every lane: each field perturbed in one lane breaks it.
    #[test]
    fn uniform_needs_every_field_equal() {
        let p = SlaveParams::with_gain(SEED_K);
        let base = Coef::new(&Car::default(), &Actuator::default(), Some(&p), false, 1e-4);
        let lanes = vec![base; 5];
        assert!(uniform(&lanes));
        let mut n = 0;
        macro_rules! each {
            ($($f:ident),*; $($a:ident),*) => {
                $(
                    let mut v = lanes.clone();
                    v[3].$f = f64::from_bits(v[3].$f.to_bits() ^ 1);
                    assert!(!uniform(&v), "{}", stringify!($f));
                    n += 1;
                )*
                $(
                    for i in 0..base.$a.len() {
                        let mut v = lanes.clone();
                        v[4].$a[i] = f64::from_bits(v[4].$a[i].to_bits() ^ 1);
                        assert!(!uniform(&v), "{}[{i}]", stringify!($a));
                        n += 1;
                    }
                )*
            };
        }
        uniform_fields!(each);
        assert_eq!(n, 24);
        // The batch benchmark's spread (masses, valve time constant, gains) keeps it.
        let mut v = lanes.clone();
        let (car, act) =
            (Car { ms: 900.0, mu: 120.0, ..Car::default() }, Actuator { tau: 0.03, ..Actuator::default() });
        let mut q = p;
        q.k[2] *= 1.01;
        v[1] = Coef::new(&car, &act, Some(&q), false, 1e-4);
        assert!(uniform(&v));
    }

    #[test]
    fn invalid_job_is_reported_and_others_run() {
        let cs = cases();
        let bad_cfg = SimConfig { n_steps: 0, ..cs[0].cfg.clone() };
        let mut jobs: Vec<LaneJob<'_>> = cs
            .iter()
            .take(3)
            .map(|c| LaneJob { car: &c.car, act: &c.act, ctrl: &c.ctrl, road: &c.road, cfg: &c.cfg })
            .collect();
        jobs.insert(1, LaneJob { cfg: &bad_cfg, ..jobs[0] });
        let got = simulate_lanes(&jobs);
        assert!(got[1].is_err());
        let s = simulate(&cs[1].car, &cs[1].act, &cs[1].ctrl, &cs[1].road, &cs[1].cfg).unwrap().metrics;
        assert!(same(got[2].as_ref().unwrap(), &s));
        assert!(simulate_lanes(&[]).is_empty());
        assert!(simulate_lanes_using(&jobs, Kernel::Portable, 5).is_err());
    }
}
