//! Criterion bench of the test rig's controller (figures and commands: benches/README.md).
//!
//! `rig/step`: one controller sample of `estimator::ObserverMaster` with the four default
//! sensors (deflection, body and wheel acceleration, load pressure), the steady-state
//! Kalman filter of `analysis.kalman_estimator(Sensors())` at 1 kHz and the shipped
//! comfort design's K, delay 5 ms (5 samples). The matrices below are those values,
//! printed by Python (benches/README.md). The measurements cycle through 1024 samples of
//! the default sensor noise, so the filter never settles on a constant input; with no
//! plant closing the loop the controller's own recursion is not stable, so it is reset
//! every 1024 samples (one `reset` per 1024 steps is inside the figure).
//! `rig/noise`: one sample vector of `sensors::SensorNoise` (4 signals).
//! `rig/capi_step`: the same sample through the C library's `susp_rig_step` (rust/capi.rs:
//! the pointer checks, the panic guard and the error slot around `rig/step`), for the
//! target of docs/fmi.md sec. 7 (within 1.2x of `rig/step`).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;
use suspension::capi;
use suspension::estimator::{ObserverMaster, ObserverSpec};
use suspension::sensors::SensorNoise;

const AD: [f64; 25] = [
    0.9997923153146443,
    0.0004400142908079291,
    0.0009863768452773813,
    -0.0009861662578799547,
    1.6280693729057323e-05,
    0.00018590130547707789,
    0.9995596269247445,
    1.21942973129358e-05,
    0.0009875949833616346,
    -1.457306401203628e-05,
    -0.043307316372301875,
    -0.0012672419042112067,
    0.9962853298759312,
    0.0037141283624981783,
    0.003394348312399348,
    0.369552829268699,
    -0.8759707609001027,
    0.031700411374655506,
    0.9677327340873076,
    -0.028964873987723478,
    0.31402332310155606,
    -0.6653102484610376,
    -1.4911694599460013,
    1.490851029022115,
    0.974383771858522,
];
const BD: [f64; 5] =
    [8.407079750930993e-07, -7.525320106791057e-07, 0.0002638287912797507, -0.002251538389859605, 0.15315150220554294];
const C: [f64; 20] = [
    1.0,
    0.0,
    0.0,
    0.0,
    0.0,
    -43.9054470709147,
    0.0,
    -1.1253854059609456,
    1.1253854059609456,
    3.442959917780062,
    374.7368421052632,
    -886.9736842105264,
    9.605263157894736,
    -9.733333333333333,
    -29.385964912280706,
    0.0,
    0.0,
    0.0,
    0.0,
    10000000.0,
];
const L: [f64; 20] = [
    1.0405477613232868e-05,
    -1.2104197401673044e-06,
    -6.734780758883899e-08,
    -4.624536232552201e-11,
    0.000472900645155747,
    -7.119542249647124e-05,
    -0.0011361859194153516,
    -2.648600425074936e-09,
    -0.022663864759382785,
    3.602073815791942e-05,
    -5.34672117632104e-06,
    4.29418422999537e-10,
    -0.02744564687789528,
    0.0008661935059732206,
    0.0005400101125631381,
    2.7474776124563422e-08,
    -0.012366854586257572,
    0.001825379762258644,
    0.00010243414668780101,
    6.987317338788219e-08,
];
const K: [f64; 5] =
    [-6.128309519049472, 36.55792737084006, 5.7446601881156845, -9.255745197688528, -1.1262783293920546];
const RMS: [f64; 4] = [1e-4, 0.02, 0.02, 5171.0];

fn rig(c: &mut Criterion) {
    let spec =
        ObserverSpec { ad: &AD, bd: &BD, c: &C, d: &[0.0; 4], l: &L, k: &K, delay_samples: 5, x_pred0: &[0.0; 5] };
    let mut ctrl = ObserverMaster::new(&spec).unwrap();
    let ys = SensorNoise::new(&RMS, &[0.0; 4], 0, 0).unwrap().fill(1024);
    let mut g = c.benchmark_group("rig");
    g.throughput(Throughput::Elements(1));
    g.sample_size(30).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    let mut i = 0usize;
    g.bench_function("step", |b| {
        b.iter(|| {
            let y = &ys[4 * i..4 * i + 4];
            i = (i + 1) & 1023;
            if i == 0 {
                ctrl.reset(); // the controller alone (no plant) is not a stable system
            }
            black_box(ctrl.step(black_box(y)).unwrap())
        })
    });
    let mut h: *mut capi::SuspRig = std::ptr::null_mut();
    let x0 = [0.0; 5];
    // SAFETY: the arrays have the lengths susp_rig_new reads (m = 4).
    let rc = unsafe {
        capi::susp_rig_new(
            AD.as_ptr(),
            BD.as_ptr(),
            C.as_ptr(),
            [0.0; 4].as_ptr(),
            L.as_ptr(),
            K.as_ptr(),
            x0.as_ptr(),
            4,
            5,
            &mut h,
        )
    };
    assert_eq!(rc, 0);
    let mut j = 0usize;
    let mut u = 0.0;
    g.bench_function("capi_step", |b| {
        b.iter(|| {
            let y = &ys[4 * j..4 * j + 4];
            j = (j + 1) & 1023;
            // SAFETY: h is the controller made above; y has 4 values.
            unsafe {
                if j == 0 {
                    capi::susp_rig_reset(h);
                }
                capi::susp_rig_step(h, black_box(y.as_ptr()), 4, std::ptr::null(), std::ptr::null(), &mut u);
            }
            black_box(u)
        })
    });
    // SAFETY: made above, freed once.
    unsafe { capi::susp_rig_free(h) };
    let mut noise = SensorNoise::new(&RMS, &[0.0; 4], 0, 0).unwrap();
    let mut out = [0.0; 4];
    g.bench_function("noise", |b| {
        b.iter(|| {
            noise.next_into(&mut out);
            black_box(out[0])
        })
    });
    g.finish();
}

criterion_group!(benches, rig);
criterion_main!(benches);
