//! Criterion bench of `simulate_batch` (figures in benches/README.md,
//! "Monte Carlo"). The target is 10,000 bump runs of 3 s at dt = 1e-4; to keep
//! a criterion sample short each iteration runs a documented sample of
//! `RUNS` of them (rows 0..RUNS of the 10k sweep) and the README scales the
//! per-run time up by 10,000 / RUNS. Run with
//! `cargo bench --bench batch` (set `BATCH_RUNS` to change the sample). Both the
//! default lane kernel (`Lanes::Auto`) and the scalar path are measured.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;
use suspension::batch::{simulate_batch_with, BatchConfig, BatchRow, CtrlKind, Lanes, RoadSpec};
use suspension::params::SlaveParams;

/// Row i of a 10,000-run mass / time-constant / delay sweep on the seed's bump.
fn row(i: usize, n: usize) -> BatchRow {
    let f = (i as f64 + 0.5) / n as f64;
    BatchRow {
        ms: 778.0 + 390.0 * f,
        mu: 89.0 + 50.0 * ((i * 7919) % n) as f64 / n as f64,
        tau: 1.0 / 30.0 * (0.8 + 0.4 * ((i * 104_729) % n) as f64 / n as f64),
        delay: (i % 3) as f64 * 1e-3,
        road: RoadSpec::Bump { height: 0.06, freq: 8.0, t0: 0.0 },
        ctrl: CtrlKind::MasterSlave,
        slave: SlaveParams::with_gain(suspension::params::SEED_K),
        run_index: i as u64,
    }
}

fn batch(c: &mut Criterion) {
    let runs: usize = std::env::var("BATCH_RUNS").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let rows: Vec<BatchRow> = (0..runs).map(|i| row(i, 10_000)).collect();
    let cfg = BatchConfig { n_steps: 30_000, dt: 1e-4, ..Default::default() };
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.throughput(Throughput::Elements(runs as u64));
    for (name, lanes) in [("lanes", Lanes::Auto), ("scalar", Lanes::Scalar)] {
        for threads in [1usize, 2] {
            g.bench_function(format!("bump_3s_dt1e-4_{runs}runs_{name}_threads{threads}"), |b| {
                b.iter(|| simulate_batch_with(black_box(&rows), &cfg, &[], Some(threads), lanes).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, batch);
criterion_main!(benches);
