//! Compiled core of `suspension`: the hydraulic quarter car of the seed paper
//! (X. Su, "Master-Slave Control for Active Suspension Systems With Hydraulic
//! Actuator Dynamics"), its input delay, the adaptive backstepping slave law,
//! fixed-step RK4, roads, online metrics and parallel batches.
//!
//! Pure Rust: nothing here knows Python except `python.rs`, compiled only with
//! the cargo feature `python`. Equations are numbered as in `docs/model.md`.

pub mod error;
pub mod params;
pub mod plant;
pub mod delay;
pub mod slave;
pub mod rk4;
pub mod arith;
pub mod step;
pub mod road;
pub mod iso8608;
pub mod iso2631;
pub mod metrics;
pub mod sim;
pub mod batch;
pub mod lanes;

#[cfg(feature = "python")]
mod python;

pub use error::CoreError;
pub use params::{Actuator, Car};
pub use plant::{State, Gain};
