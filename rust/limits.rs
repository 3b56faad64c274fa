//! The bounds every entry point enforces, in one place. The Python layer
//! reads them from `suspension._core` instead of copying them.

/// Most steps one run may take: a guard against absurd `t_end / dt`, not a
/// practical limit.
pub const MAX_STEPS: usize = 10_000_000_000;

/// Most samples a recorded trajectory may keep (about 5 GB); longer runs must
/// decimate. Without it a huge request would abort the process in the allocator.
pub const MAX_RECORDED: usize = 50_000_000;

/// Most steps one batch run may take (2e7: 2000 s at dt = 1e-4).
pub const MAX_BATCH_STEPS: usize = 20_000_000;

/// Most steps of input delay (the delay line holds two f64 per step).
pub const MAX_DELAY_STEPS: usize = 100_000_000;

/// A state is out of bounds once it is non-finite or absurd (|x_i| > 1e6 in SI
/// units, e.g. a 1 km deflection): the run is recorded as diverged.
pub const DIVERGENCE_BOUND: f64 = 1e6;
