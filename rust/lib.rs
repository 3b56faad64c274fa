//! Compiled core of `suspension`: the hydraulic quarter car of the seed paper
//! (X. Su, "Master-Slave Control for Active Suspension Systems With Hydraulic
//! Actuator Dynamics"), its input delay, the adaptive backstepping slave law,
//! fixed-step RK4, roads, online metrics and parallel batches.
//!
//! Pure Rust: nothing here knows Python except `python.rs`, compiled only with
//! the cargo feature `python`. Equations are numbered as in `docs/model.md`;
//! `docs/architecture.md` has the module map.
//!
//! * `params` — car, actuator and slave parameters, the state and gain types;
//! * `road`, `iso8608` — bump, sine, sampled and streamed profiles (read in blocks
//!   by `RoadFeed`); ISO 8608 random roads;
//! * `delay`, `slave` — the master's input-delay line; the adaptive backstepping law;
//! * `arith`, `step` — the closed-loop RK4 step, written once over f64 and SIMD lanes;
//! * `metrics`, `iso2631` — online metrics of a run; the ISO 2631-1 Wk filter;
//! * `sim`, `lanes`, `batch` — one run; many runs in SIMD lanes; batches on rayon;
//! * `estimator`, `sensors`, `sensing` — the observer-based master at the controller rate
//!   (a test rig's controller); seeded sensor noise; both inside the closed loop;
//! * `error` — the one error type; `limits` — the bounds every entry point enforces;
//!   `cancel` — the flag that stops a long call (Ctrl-C).

pub mod arith;
#[cfg(feature = "batch")]
pub mod batch;
#[cfg(feature = "sim")]
pub mod cancel;
pub mod capi;
#[cfg(feature = "sim")]
pub mod delay;
pub mod envelope;
pub mod error;
pub mod estimator;
#[cfg(feature = "sim")]
pub mod faults;
pub mod fmi2;
pub mod fmu;
#[cfg(feature = "sim")]
pub mod iso2631;
#[cfg(feature = "sim")]
pub mod iso8608;
#[cfg(feature = "batch")]
pub mod lanes;
pub mod limits;
#[cfg(feature = "sim")]
pub mod metrics;
#[cfg(feature = "sim")]
pub mod monitor;
pub mod params;
pub mod plant;
#[cfg(feature = "sim")]
pub mod preview;
pub mod rig;
#[cfg(feature = "sim")]
pub mod road;
#[cfg(feature = "sim")]
pub mod sensing;
#[cfg(feature = "sim")]
pub mod sensors;
#[cfg(feature = "sim")]
pub mod sim;
pub mod slave;
pub mod step;
pub mod valve_loop;

#[cfg(all(test, feature = "sim"))]
mod reference;

#[cfg(feature = "python")]
mod python;

#[cfg(feature = "sim")]
pub use cancel::Cancel;
pub use error::CoreError;
pub use params::{Actuator, Car, Gain, SlaveParams, State};
