//! The bounds every entry point enforces, in one place. The Python layer
//! reads them from `suspension._core` instead of copying them.

/// Most steps one run may take: a guard against absurd `t_end / dt`, not a
/// practical limit.
pub const MAX_STEPS: usize = 10_000_000_000;

/// Most samples a recorded trajectory may keep (about 5 GB); longer runs must
/// decimate. Without it a huge request would abort the process in the allocator.
pub const MAX_RECORDED: usize = 50_000_000;

/// Most steps one batch run may take: the same guard as [`MAX_STEPS`]. It
/// was 2e7 while every run in flight held its road as O(n_steps) tables; roads
/// now stream (rust/road.rs, `RoadFeed`) and metrics are online, so a batch run
/// holds O(delay + lanes) memory and its length costs only time (and a long
/// batch stops on Ctrl-C). Kept as its own constant for the Python layer.
pub const MAX_BATCH_STEPS: usize = MAX_STEPS;

/// Most steps of input delay (the delay line holds two f64 per step).
pub const MAX_DELAY_STEPS: usize = 100_000_000;

/// A state is out of bounds once it is non-finite or absurd (|x_i| > 1e6 in SI
/// units, e.g. a 1 km deflection): the run is recorded as diverged.
pub const DIVERGENCE_BOUND: f64 = 1e6;
