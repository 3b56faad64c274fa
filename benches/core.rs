//! Criterion benches of the compiled core (docs: benches/README.md).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use suspension::params::{Actuator, Car};
use suspension::plant::Gain;
use suspension::road::Road;
use suspension::sim::{simulate, Controller, SimConfig};
use suspension::slave::SlaveParams;

fn seed_controller() -> Controller {
    Controller::MasterSlave(SlaveParams {
        k: Gain::new(19.2347, 66.7809, 2.2915, -4.8484, -2.3538),
        h1: 200.0,
        gamma_tau: 1e-3,
        tau_hat0: 1.0 / 30.0,
        tau_min: 0.01,
        tau_max: 0.1,
    })
}

fn bump_run(c: &mut Criterion) {
    let car = Car::default();
    let act = Actuator::default();
    let road = Road::bump(0.06, 8.0, 0.0).unwrap();
    let ctrl = seed_controller();
    let cfg = SimConfig { n_steps: 30_000, delay_steps: 20, record: false, ..Default::default() };
    let mut g = c.benchmark_group("trajectory");
    g.throughput(Throughput::Elements(cfg.n_steps as u64));
    g.bench_function("bump_3s_dt1e-4_master_slave", |b| {
        b.iter(|| simulate(black_box(&car), &act, &ctrl, &road, &cfg).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bump_run);
criterion_main!(benches);
