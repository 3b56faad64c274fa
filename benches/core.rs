//! Criterion benches of the compiled core (figures and commands: benches/README.md).
//!
//! Every group reports throughput in elements = integration steps (single runs)
//! or trajectory-steps (batches), so criterion's "thrpt" is steps per second and
//! time / elements is ns per (trajectory-)step.
//!
//! Kept short on purpose (shared 2-core machine): small sample sizes and
//! measurement times; override on the command line (`-- --measurement-time 10`).
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;
use suspension::cancel::Cancel;
use suspension::delay::DelayLine;
use suspension::lanes::{simulate_lanes_using, Kernel, LaneJob};
use suspension::params::SlaveParams;
use suspension::params::{Actuator, Car};
use suspension::road::Road;
use suspension::sim::{simulate, simulate_cancellable, Controller, SimConfig};
use suspension::slave::{adapt, law};
use suspension::step::{advance, dot5, start, Coef};

use suspension::params::SEED_K;

#[path = "support/workload.rs"]
mod workload;
use workload::seed_cfg;

fn slave_params(k: [f64; 5]) -> SlaveParams {
    // The Python defaults: MasterSlave(SEED_K, h1=200, gamma_tau=0.05).
    SlaveParams::with_gain(k)
}

/// The step of `sim::run`, compiled with FMA as `sim::run` is on this CPU.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn one_step(
    coef: &Coef<f64>,
    delay: &mut DelayLine,
    road: &Road,
    x: [f64; 6],
    k: usize,
    tau_hat: f64,
) -> ([f64; 6], f64) {
    let dt = coef.h[1];
    let st = start::<f64, false>(coef, &x, road.at(k, 0.0, dt).1);
    let (ud, ud_dot) = delay.push((dot5(&coef.k, &x), dot5(&coef.k, &st.k1)));
    let o = law::<f64, false>(coef, &x, &st, ud, ud_dot, tau_hat);
    let (xn, _) = advance::<f64, false>(coef, &x, &st, o.du, road.at(k, 0.5, dt).1, road.at(k, 1.0, dt).1);
    (xn, adapt(coef, tau_hat, o.tau_hat_dot))
}

/// One closed-loop step as `sim::run` does it (stage 1 and the slave law at the
/// step start, delay line, the rest of RK4 with the road at the stage times),
/// without the metrics.
fn rk4_step(c: &mut Criterion) {
    let car = Car::default();
    let act = Actuator::default();
    let p = slave_params(SEED_K);
    let road = Road::bump(0.06, 8.0, 0.0).unwrap();
    let dt = 1e-4;
    let coef = Coef::new(&car, &act, Some(&p), false, dt);
    let mut g = c.benchmark_group("step");
    g.throughput(Throughput::Elements(1));
    g.sample_size(20).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    g.bench_function("closed_loop_rk4_step_scalar", |b| {
        let x0 = [0.01, -0.001, 0.2, -0.1, 0.02, 1e-5];
        let mut delay = DelayLine::new(20);
        b.iter(|| {
            // The same state each time (on the bump, step 300: the road's sin/cos is evaluated).
            let x = black_box(x0);
            let k = black_box(300usize);
            let tau_hat = black_box(p.tau_hat0);
            // SAFETY: the bench machine has FMA (x86-64-v3 or later).
            unsafe { one_step(&coef, &mut delay, &road, x, k, tau_hat) }
        })
    });
    g.finish();
}

/// The step chain alone: 30,000 speculative steps (start, slave law, RK4) with
/// the road from a table and no delay line, metrics or exact fallback. Its time
/// is the latency bound of one trajectory (benches/README.md, "The limit").
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn chain(coef: &Coef<f64>, tab: &[f64], n: usize, tau_hat0: f64) -> [f64; 6] {
    let mut x = [0.0; 6];
    let mut tau_hat = tau_hat0;
    for k in 0..n {
        let st = start::<f64, true>(coef, &x, tab[2 * k]);
        let o = law::<f64, false>(coef, &x, &st, 0.0, 0.0, tau_hat);
        x = advance::<f64, true>(coef, &x, &st, o.du, tab[2 * k + 1], tab[2 * k + 2]).0;
        tau_hat = adapt(coef, tau_hat, o.tau_hat_dot);
    }
    x
}

fn trajectory(c: &mut Criterion) {
    let car = Car::default();
    let act = Actuator::default();
    let road = Road::bump(0.06, 8.0, 0.0).unwrap();
    let ctrl = Controller::MasterSlave(slave_params(SEED_K));
    let cfg = seed_cfg();
    let mut g = c.benchmark_group("trajectory");
    g.throughput(Throughput::Elements(cfg.n_steps as u64));
    g.sample_size(20).measurement_time(Duration::from_secs(3)).warm_up_time(Duration::from_secs(1));
    g.bench_function("bump_3s_dt1e-4_master_slave_scalar", |b| {
        b.iter(|| simulate(black_box(&car), &act, &ctrl, &road, &cfg).unwrap())
    });
    // Exactly the path of `suspension.simulate(..., decimate=1000)` (issue 23): the trajectory
    // recorded every 1000th step, through the cancellable entry point the binding calls with
    // a fresh flag. A regression of the single-trajectory path shows here.
    let rec = SimConfig { record: true, decimate: 1000, ..seed_cfg() };
    g.bench_function("bump_3s_dt1e-4_master_slave_simulate_decimate1000", |b| {
        b.iter(|| {
            let cancel = Cancel::new();
            simulate_cancellable(black_box(&car), &act, &ctrl, &road, &rec, &cancel).unwrap()
        })
    });
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("fma") {
        let p = slave_params(SEED_K);
        let coef = Coef::new(&car, &act, Some(&p), false, 1e-4);
        let n = cfg.n_steps;
        let tab: Vec<f64> =
            (0..=2 * n + 2).map(|s| road.at(s / 2, if s % 2 == 1 { 0.5 } else { 0.0 }, 1e-4).1).collect();
        g.bench_function("bump_3s_dt1e-4_step_chain_only_scalar", |b| {
            // SAFETY: the CPU has FMA (checked above).
            b.iter(|| unsafe { chain(black_box(&coef), &tab, n, p.tau_hat0) })
        });
    }
    // One trajectory through the lane kernel (one 4-lane AVX2 group, 3 lanes padding).
    let job = [LaneJob { car: &car, act: &act, ctrl: &ctrl, road: &road, cfg: &cfg }];
    let k = if Kernel::Avx2.available() { Kernel::Avx2 } else { Kernel::Portable };
    g.bench_function(format!("bump_3s_dt1e-4_master_slave_lanes_{k:?}_x4"), |b| {
        b.iter(|| simulate_lanes_using(black_box(&job), k, 4).unwrap())
    });
    g.finish();
}

/// 1,024 runs of the seed bump with per-run masses, valve time constant and gain
/// (a Monte-Carlo-like spread), one thread.
fn batch(c: &mut Criterion) {
    const N: usize = 1024;
    let (cars, acts, ctrls) = workload::batch_rows(N);
    let road = Road::bump(0.06, 8.0, 0.0).unwrap();
    let cfg = seed_cfg();
    let jobs: Vec<LaneJob<'_>> =
        (0..N).map(|i| LaneJob { car: &cars[i], act: &acts[i], ctrl: &ctrls[i], road: &road, cfg: &cfg }).collect();

    let mut g = c.benchmark_group("batch1024");
    g.throughput(Throughput::Elements((N * cfg.n_steps) as u64));
    g.sample_size(10).measurement_time(Duration::from_secs(4)).warm_up_time(Duration::from_secs(1));
    for (kernel, lanes) in [
        (Kernel::Portable, 4),
        (Kernel::Avx2, 4),
        (Kernel::Avx2, 8),
        (Kernel::Avx2, 16),
        (Kernel::Avx512, 8),
        (Kernel::Avx512, 16),
        (Kernel::Avx512, 32),
    ] {
        if !kernel.available() {
            continue;
        }
        g.bench_with_input(BenchmarkId::new("lanes_1thread", format!("{kernel:?}_x{lanes}")), &lanes, |b, &l| {
            b.iter(|| simulate_lanes_using(black_box(&jobs), kernel, l).unwrap())
        });
    }
    g.bench_function("scalar_1thread", |b| {
        b.iter(|| {
            jobs.iter().map(|j| simulate(j.car, j.act, j.ctrl, j.road, j.cfg).unwrap().metrics).collect::<Vec<_>>()
        })
    });
    g.finish();
}

criterion_group!(benches, rk4_step, trajectory, batch);
criterion_main!(benches);
