//! Cooperative cancellation (docs/reliability.md, "Interrupts"): a flag the caller sets and the
//! stepping loops poll once per road block (`road::FEED_BLOCK` steps of a run
//! or of a lane group), so that a long run stops within microseconds of it,
//! returning `CoreError::Interrupted` and nothing partial.
//!
//! A flag made with [`Cancel::tracking`] also counts the steps done, which the
//! single-run driver stores at the same poll, so that a caller waiting on
//! another thread can draw a progress bar (rust/python.rs); other flags skip
//! the store, so batch threads sharing `Cancel::never()` never write to it.
//!
//! The flag is a relaxed atomic: the loops only need to see it eventually
//! (the results of a cancelled call are dropped, so no other memory is ordered
//! by it), and a relaxed load is a plain load. The Python binding sets it
//! when `check_signals` reports a Ctrl-C (rust/python.rs); Rust callers may
//! set it from any thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::error::{CoreError, CoreResult};

/// A cancellation flag, shared by reference with the work it can stop.
#[derive(Debug, Default)]
pub struct Cancel {
    flag: AtomicBool,
    /// Steps done so far (written only when `track`).
    done: AtomicU64,
    track: bool,
}

static NEVER: Cancel = Cancel::new();

impl Cancel {
    pub const fn new() -> Self {
        Cancel { flag: AtomicBool::new(false), done: AtomicU64::new(0), track: false }
    }

    /// A flag that also counts the steps done by the run polling it.
    pub const fn tracking() -> Self {
        Cancel { flag: AtomicBool::new(false), done: AtomicU64::new(0), track: true }
    }

    /// A flag nobody sets (the entry points without a `cancel` argument).
    pub fn never() -> &'static Cancel {
        &NEVER
    }

    /// Ask the work to stop; it returns `CoreError::Interrupted` at its next poll.
    pub fn cancel(&self) {
        self.flag.store(true, Ordering::Relaxed)
    }

    #[inline(always)]
    pub fn is_cancelled(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Record that `steps` steps are done (a relaxed store, once per poll; nothing if not tracking).
    #[inline(always)]
    pub fn progress(&self, steps: usize) {
        if self.track {
            self.done.store(steps as u64, Ordering::Relaxed)
        }
    }

    /// Steps done as last recorded by [`Cancel::progress`] (0 if not tracking).
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// `Err(CoreError::Interrupted)` once cancelled.
    #[inline]
    pub fn check(&self) -> CoreResult<()> {
        if self.is_cancelled() {
            Err(CoreError::Interrupted)
        } else {
            Ok(())
        }
    }
}

#[cfg(all(test, feature = "batch"))]
mod tests {
    use super::*;
    use crate::batch::{simulate_batch_cancellable, BatchConfig, BatchRow, CtrlKind, Lanes, RoadSpec};
    use crate::iso8608::RoadClass;
    use crate::lanes::{simulate_lanes_cancellable, Kernel, LaneJob};
    use crate::limits::MAX_STEPS;
    use crate::params::{Actuator, Car, SlaveParams, SEED_K};
    use crate::road::Road;
    use crate::sim::{simulate_cancellable, Controller, SimConfig};

    #[test]
    fn flag() {
        let c = Cancel::new();
        assert!(c.check().is_ok());
        c.cancel();
        assert_eq!(c.check(), Err(CoreError::Interrupted));
        assert!(!Cancel::never().is_cancelled());
        c.progress(7);
        assert_eq!(c.done(), 0, "an untracked flag counts nothing");
        let t = Cancel::tracking();
        t.progress(7);
        assert_eq!(t.done(), 7);
    }

    /// A tracked single run reports its steps as it goes, and all of them at the end.
    #[test]
    fn single_run_reports_progress() {
        let (car, act) = (Car::default(), Actuator::default());
        let ctrl = Controller::MasterSlave(SlaveParams::with_gain(SEED_K));
        let road = Road::bump(0.06, 8.0, 0.0).unwrap();
        let cfg = SimConfig { n_steps: 30_000, record: false, ..Default::default() };
        let t = Cancel::tracking();
        simulate_cancellable(&car, &act, &ctrl, &road, &cfg, &t).unwrap();
        assert_eq!(t.done(), 30_000);
        let seen = std::sync::Mutex::new(Vec::new());
        let long = SimConfig { n_steps: 2_000_000, ..cfg };
        let t = Cancel::tracking();
        std::thread::scope(|s| {
            let h = s.spawn(|| simulate_cancellable(&car, &act, &ctrl, &road, &long, &t).unwrap());
            while !h.is_finished() {
                seen.lock().unwrap().push(t.done());
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
        });
        let seen = seen.into_inner().unwrap();
        assert!(seen.windows(2).all(|w| w[0] <= w[1]), "progress never goes back");
        assert!(seen.iter().any(|&d| d > 0 && d < 2_000_000), "progress seen mid-run: {seen:?}");
        assert_eq!(t.done(), 2_000_000);
    }

    /// Run `f` with a flag that another thread sets 30 ms in. The runs below
    /// are MAX_STEPS long (minutes to hours), so only a working poll returns.
    fn cancelled_later<T>(f: impl FnOnce(&Cancel) -> T + Send) -> T
    where
        T: Send,
    {
        let c = Cancel::new();
        std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(std::time::Duration::from_millis(30));
                c.cancel();
            });
            f(&c)
        })
    }

    fn rows(n: usize) -> Vec<BatchRow> {
        (0..n)
            .map(|i| BatchRow {
                ms: 973.0,
                mu: 114.0,
                tau: 1.0 / 30.0,
                delay: 0.002,
                road: RoadSpec::Iso8608 { class: RoadClass::C, speed: 20.0, cutoff: 0.01, seed: 3 },
                ctrl: if i % 2 == 0 { CtrlKind::MasterSlave } else { CtrlKind::Passive },
                slave: SlaveParams::with_gain(SEED_K),
                run_index: i as u64,
            })
            .collect()
    }

    #[test]
    fn long_single_run_stops_when_cancelled() {
        let (car, act) = (Car::default(), Actuator::default());
        let ctrl = Controller::MasterSlave(SlaveParams::with_gain(SEED_K));
        let road = Road::bump(0.06, 8.0, 0.0).unwrap();
        for record in [false, true] {
            let cfg = SimConfig { n_steps: MAX_STEPS, delay_steps: 20, record, decimate: 1000, ..Default::default() };
            let set = Cancel::new();
            set.cancel();
            assert_eq!(simulate_cancellable(&car, &act, &ctrl, &road, &cfg, &set).unwrap_err(), CoreError::Interrupted);
            let r = cancelled_later(|c| simulate_cancellable(&car, &act, &ctrl, &road, &cfg, c));
            assert_eq!(r.unwrap_err(), CoreError::Interrupted);
        }
    }

    #[test]
    fn long_lanes_and_batches_stop_when_cancelled() {
        let (car, act) = (Car::default(), Actuator::default());
        let ctrl = Controller::MasterSlave(SlaveParams::with_gain(SEED_K));
        let road = Road::iso8608_run(crate::iso8608::Iso8608::new(RoadClass::C, 20.0, 0.01).unwrap(), 1, 0);
        let cfg = SimConfig { n_steps: MAX_STEPS, record: false, ..Default::default() };
        let jobs = vec![LaneJob { car: &car, act: &act, ctrl: &ctrl, road: &road, cfg: &cfg }; 20];
        let r = cancelled_later(|c| simulate_lanes_cancellable(&jobs, Kernel::Portable, 4, c));
        assert_eq!(r.unwrap_err(), CoreError::Interrupted);
        let k = Kernel::detect();
        let r = cancelled_later(|c| simulate_lanes_cancellable(&jobs, k, k.default_lanes(), c));
        assert_eq!(r.unwrap_err(), CoreError::Interrupted);
        let bc = BatchConfig { n_steps: MAX_STEPS, ..Default::default() };
        for lanes in [Lanes::Auto, Lanes::Scalar] {
            for threads in [Some(1), Some(2), None] {
                let r = cancelled_later(|c| simulate_batch_cancellable(&rows(40), &bc, &[], threads, lanes, c));
                assert_eq!(r.unwrap_err(), CoreError::Interrupted, "{lanes:?} {threads:?}");
            }
        }
        // Bad input is still reported as such.
        let set = Cancel::new();
        set.cancel();
        let mut bad = rows(3);
        bad[1].ms = -1.0;
        let e = simulate_batch_cancellable(&bad, &bc, &[], Some(1), Lanes::Auto, &set).unwrap_err();
        assert!(e.to_string().contains("row 1: ms"), "{e}");
    }
}
