//! The observer-based master at the controller rate (docs/model.md sec. 10,
//! docs/sensors.md sec. 7): the steady-state Kalman filter M25 of the nominal
//! linear model, the master u = K·x̂ (M28) and the ring of the master's past
//! outputs that the filter needs because the plant sees them τ = d·h late.
//!
//! One call of [`ObserverMaster::step`] is one controller sample k, with the
//! measurements y_k taken at t_k just before the held input changes:
//!
//! ```text
//! v_{k-1} = u_{k-d-1}                                      (the input the plant held over [t_{k-1}, t_k))
//! x̂_k     = x̂⁻_k + L·(y_k − C·x̂⁻_k − D·v_{k-1})             (M25)
//! u_k     = K·x̂_k                                           (M28, returned; acts over [t_{k+d}, t_{k+d+1}))
//! v_k     = u_{k-d}                                         (held over [t_k, t_{k+1}); u_k itself if d = 0)
//! x̂⁻_{k+1} = Ad·x̂_k + Bd·v_k                                (M25)
//! ```
//!
//! Before the first sample the ring is zero (the master is silent before the
//! start), as in `python/suspension/analysis/sampled.py`. The matrices are the
//! Python filter's (`analysis.kalman_estimator`): nothing is designed here.
//! Storage is fixed-size (5 states, at most 5 sensors) except the ring, which
//! is allocated once; `step` allocates nothing.

// Index loops read as the equations' sums (and fix their order: bit-identical runs).
#![allow(clippy::needless_range_loop)]
use crate::arith::Arith;
use crate::error::{CoreError, CoreResult};
use crate::limits::MAX_DELAY_STEPS;

/// States of the linear master model x1..x5 (docs/model.md M7).
pub const N_STATES: usize = 5;
/// Most sensors a controller reads (the five signals of docs/model.md M18–M22).
pub const MAX_SENSORS: usize = 5;

/// The matrices of the filter and the master, row-major, as given by Python.
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverSpec<'a> {
    /// (5, 5) Ad = e^{A h} (M23).
    pub ad: &'a [f64],
    /// (5,) Bd = ∫₀ʰ e^{A s} ds·B (M23).
    pub bd: &'a [f64],
    /// (m, 5) measurement rows C_y (M18–M22).
    pub c: &'a [f64],
    /// (m,) feedthrough D_y (M22; zero for the other signals).
    pub d: &'a [f64],
    /// (5, m) filter gain L (M26).
    pub l: &'a [f64],
    /// (5,) master gain K.
    pub k: &'a [f64],
    /// Delay τ/h in whole controller samples.
    pub delay_samples: usize,
    /// (5,) the a-priori estimate x̂⁻_0 of the first sample (and of every reset).
    pub x_pred0: &'a [f64],
}

/// The filter's and the master's matrices (M25, M28), for up to five sensors.
#[derive(Clone, Debug, PartialEq)]
pub struct ObserverMats {
    ad: [[f64; N_STATES]; N_STATES],
    bd: [f64; N_STATES],
    c: [[f64; N_STATES]; MAX_SENSORS],
    d: [f64; MAX_SENSORS],
    l: [[f64; MAX_SENSORS]; N_STATES],
    k: [f64; N_STATES],
    m: usize,
    x_pred0: [f64; N_STATES],
}

/// What one controller sample computes (nothing is committed yet).
#[derive(Clone, Copy, Debug)]
pub struct Sample<S> {
    /// u_k = K·x̂_k (M28).
    pub u: S,
    /// v_k = u_{k-d}: the demand held over [t_k, t_{k+1}).
    pub v: S,
    /// x̂_k (M25).
    pub x_hat: [S; N_STATES],
    /// x̂⁻_{k+1} = Ad·x̂_k + Bd·v_k (M25).
    pub x_pred: [S; N_STATES],
    /// The innovation y_k − C·x̂⁻_k − D·v_{k-1} (M25), which the fault monitor tests (M39).
    pub innov: [S; MAX_SENSORS],
}

impl ObserverMats {
    /// Validate `spec` (shapes for m = `spec.d.len()` sensors, finite values, the
    /// delay's bound) and keep its matrices; nothing is allocated.
    pub fn new(spec: &ObserverSpec<'_>) -> CoreResult<Self> {
        let m = spec.d.len();
        if m == 0 || m > MAX_SENSORS {
            return Err(CoreError::invalid("d", format!("{m} sensors"), format!("must have 1 to {MAX_SENSORS} rows")));
        }
        check_len("ad", spec.ad, N_STATES * N_STATES, "(5, 5)")?;
        check_len("bd", spec.bd, N_STATES, "(5,)")?;
        check_len("c", spec.c, m * N_STATES, &format!("({m}, 5) for {m} sensors"))?;
        check_len("d", spec.d, m, &format!("({m},)"))?;
        check_len("l", spec.l, N_STATES * m, &format!("(5, {m}) for {m} sensors"))?;
        check_len("k", spec.k, N_STATES, "(5,)")?;
        check_len("x_pred0", spec.x_pred0, N_STATES, "(5,)")?;
        if spec.delay_samples > MAX_DELAY_STEPS {
            return Err(CoreError::invalid(
                "delay_samples",
                spec.delay_samples,
                format!("must be at most {MAX_DELAY_STEPS}"),
            ));
        }
        let mut o = ObserverMats {
            ad: [[0.0; N_STATES]; N_STATES],
            bd: [0.0; N_STATES],
            c: [[0.0; N_STATES]; MAX_SENSORS],
            d: [0.0; MAX_SENSORS],
            l: [[0.0; MAX_SENSORS]; N_STATES],
            k: [0.0; N_STATES],
            m,
            x_pred0: [0.0; N_STATES],
        };
        for i in 0..N_STATES {
            o.ad[i].copy_from_slice(&spec.ad[i * N_STATES..(i + 1) * N_STATES]);
            o.l[i][..m].copy_from_slice(&spec.l[i * m..(i + 1) * m]);
        }
        for j in 0..m {
            o.c[j].copy_from_slice(&spec.c[j * N_STATES..(j + 1) * N_STATES]);
        }
        o.bd.copy_from_slice(spec.bd);
        o.d[..m].copy_from_slice(spec.d);
        o.k.copy_from_slice(spec.k);
        o.x_pred0.copy_from_slice(spec.x_pred0);
        Ok(o)
    }

    /// Number of sensors m.
    pub fn sensors(&self) -> usize {
        self.m
    }

    /// x̂⁻_0, the a-priori estimate of the first sample.
    pub fn x_pred0(&self) -> [f64; N_STATES] {
        self.x_pred0
    }

    /// One sample's arithmetic (module docs), written once over [`Arith`] so that
    /// the rig's controller (f64), the single run (f64) and the lane kernel (one
    /// filter per lane, the matrices splatted) share its bits. `v_prev` = v_{k-1}
    /// (the oldest entry of the ring), `v_next` = u_{k-d} (the entry after it), or
    /// None when d = 0 (then v_k = u_k). With `range` = (lo, hi), v_k is clipped
    /// to it (M35: the flow the valve can deliver, so that the filter predicts
    /// with the demand the slave will realise, not one it cannot). The sums run
    /// in index order.
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs): `S`'s instructions run on this CPU.
    #[inline(always)]
    pub unsafe fn sample<S: Arith>(
        &self,
        x_pred: &[S; N_STATES],
        v_prev: S,
        v_next: Option<S>,
        range: Option<(S, S)>,
        y: &[S; MAX_SENSORS],
    ) -> Sample<S> {
        let m = self.m;
        let z = S::splat(0.0);
        // innovation y − C x̂⁻ − D v_{k-1} (M25)
        let mut innov = [z; MAX_SENSORS];
        for j in 0..m {
            let mut s = z;
            for i in 0..N_STATES {
                s = s.add(S::splat(self.c[j][i]).mul(x_pred[i]));
            }
            innov[j] = y[j].sub(s).sub(S::splat(self.d[j]).mul(v_prev));
        }
        let mut x_hat = [z; N_STATES];
        let mut u = z;
        for i in 0..N_STATES {
            let mut s = z;
            for j in 0..m {
                s = s.add(S::splat(self.l[i][j]).mul(innov[j]));
            }
            x_hat[i] = x_pred[i].add(s);
            u = u.add(S::splat(self.k[i]).mul(x_hat[i]));
        }
        let v = v_next.unwrap_or(u);
        let v = match range {
            Some((lo, hi)) => v.lt_sel(lo, lo, v.gt_sel(hi, hi, v)),
            None => v,
        };
        let mut xp = [z; N_STATES];
        for i in 0..N_STATES {
            let mut s = z;
            for j in 0..N_STATES {
                s = s.add(S::splat(self.ad[i][j]).mul(x_hat[j]));
            }
            xp[i] = s.add(S::splat(self.bd[i]).mul(v));
        }
        Sample { u, v, x_hat, x_pred: xp, innov }
    }
}

impl ObserverMats {
    /// x̂⁻_k predicted with the flow v̄ the valve delivered over the last period
    /// instead of the held demand v_{k-1} it was predicted with (docs/model.md
    /// M36): x̂⁻_k + Bd·(v̄ − v_{k-1}). The slave measures x6 and P_L, so v̄ =
    /// mean x6·w0 is known at t_k; with it the filter's input is the plant's, also
    /// when the valve saturates or sits on the w0 floor, and the estimate cannot
    /// leave the plant for lack of authority (docs/sensors.md sec. 9).
    ///
    /// # Safety
    /// The `Arith` contract (rust/arith.rs).
    #[inline(always)]
    pub unsafe fn corrected<S: Arith>(&self, x_pred: &[S; N_STATES], held: S, delivered: S) -> [S; N_STATES] {
        let dv = delivered.sub(held);
        std::array::from_fn(|i| S::splat(self.bd[i]).mul_add(dv, x_pred[i]))
    }
}

/// The steady-state Kalman filter, the master gain and its delay ring.
#[derive(Clone, Debug)]
pub struct ObserverMaster {
    mats: ObserverMats,
    x_pred: [f64; N_STATES],
    x_hat: [f64; N_STATES],
    held: f64,
    /// u_{k-1} … u_{k-d-1} (d + 1 entries); `head` is the oldest, u_{k-d-1} = v_{k-1}.
    ring: Vec<f64>,
    head: usize,
    samples: u64,
    /// The innovation of the last sample (M25), zero before the first.
    innov: [f64; MAX_SENSORS],
}

fn check_len(name: &str, a: &[f64], n: usize, shape: &str) -> CoreResult<()> {
    if a.len() != n {
        return Err(CoreError::invalid(name, format!("{} values", a.len()), format!("must have shape {shape}")));
    }
    if let Some(i) = a.iter().position(|x| !x.is_finite()) {
        return Err(CoreError::invalid(format!("{name}[{i}]"), a[i], "must be finite"));
    }
    Ok(())
}

impl ObserverMaster {
    /// Validate the matrices (shapes for m = `spec.d.len()` sensors, finite values)
    /// and build the controller at its initial state.
    pub fn new(spec: &ObserverSpec<'_>) -> CoreResult<Self> {
        let mats = ObserverMats::new(spec)?;
        let mut o = ObserverMaster {
            x_pred: mats.x_pred0,
            mats,
            x_hat: [0.0; N_STATES],
            held: 0.0,
            ring: vec![0.0; spec.delay_samples + 1],
            head: 0,
            samples: 0,
            innov: [0.0; MAX_SENSORS],
        };
        o.reset();
        Ok(o)
    }

    /// The innovation y_k − C x̂⁻_k − D v of the last sample (M25; m values,
    /// zero before the first): what the fault monitor tests (M39).
    pub fn innovation(&self) -> &[f64] {
        &self.innov[..self.mats.m]
    }

    /// Back to the initial state: x̂⁻ = x̂⁻_0, x̂ = 0, the ring of past outputs zero.
    pub fn reset(&mut self) {
        self.x_pred = self.mats.x_pred0;
        self.x_hat = [0.0; N_STATES];
        self.held = 0.0;
        self.innov = [0.0; MAX_SENSORS];
        self.ring.iter_mut().for_each(|u| *u = 0.0);
        self.head = 0;
        self.samples = 0;
    }

    /// Number of sensors m.
    pub fn sensors(&self) -> usize {
        self.mats.m
    }

    /// Take `other`'s state (a controller of the same definition), allocating nothing:
    /// the snapshot a host returns to when it re-evaluates a sample (rust/fmu.rs).
    pub fn restore(&mut self, other: &ObserverMaster) {
        debug_assert_eq!(self.ring.len(), other.ring.len());
        self.x_pred = other.x_pred;
        self.x_hat = other.x_hat;
        self.held = other.held;
        self.ring.copy_from_slice(&other.ring);
        self.head = other.head;
        self.samples = other.samples;
        self.innov = other.innov;
    }

    /// The delay d in controller samples.
    pub fn delay_samples(&self) -> usize {
        self.ring.len() - 1
    }

    /// Samples taken since the start or the last reset.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// x̂_k of the last sample (zero before the first).
    pub fn x_hat(&self) -> [f64; N_STATES] {
        self.x_hat
    }

    /// x̂⁻ of the next sample: Ad x̂_k + Bd v_k (x̂⁻_0 before the first).
    pub fn x_pred(&self) -> [f64; N_STATES] {
        self.x_pred
    }

    /// v_k = u_{k-d} of the last sample: the input the filter takes the plant to
    /// hold over [t_k, t_{k+1}) (zero before the first sample).
    pub fn held(&self) -> f64 {
        self.held
    }

    /// v_{k+1} = u_{k-d+1}, the demand the filter takes the plant to hold over the
    /// next period (known now when d >= 1; v_k when d = 0): with [`held`](Self::held),
    /// the two ends of the slave's reference ramp (docs/model.md M33).
    pub fn held_next(&self) -> f64 {
        let nb = self.ring.len();
        if nb == 1 {
            self.held
        } else {
            self.ring[if self.head + 1 == nb { 0 } else { self.head + 1 }]
        }
    }

    /// One controller sample: the measurements y_k (the m signals in the order of
    /// C, SI units) in, the master's demand u_k = K·x̂_k out [m·√Pa]. u_k acts on
    /// the plant τ = d·h later, over [t_{k+d}, t_{k+d+1}) (M28); the value held now
    /// is [`held`](Self::held). On an error (wrong length, a non-finite y, or a
    /// non-finite result) the state is left unchanged.
    #[inline]
    pub fn step(&mut self, y: &[f64]) -> CoreResult<f64> {
        self.step_in(y, None, None)
    }

    /// [`step`](Self::step) with the valve's deliverable flow range (lo, hi) at
    /// t_k [m·√Pa] (M14a): the held demand v_k is clipped to it (M35), as the
    /// compiled loop with the authority-aware slave does. lo <= hi, both finite.
    /// With `delivered` = v̄, the mean flow x6·w0 [m·√Pa] the valve delivered
    /// over [t_{k-1}, t_k), the prediction uses it in place of the held demand
    /// (M36, [`ObserverMats::corrected`]).
    pub fn step_in(&mut self, y: &[f64], range: Option<(f64, f64)>, delivered: Option<f64>) -> CoreResult<f64> {
        if let Some(v) = delivered {
            if !v.is_finite() {
                return Err(CoreError::invalid("delivered", v, "must be finite"));
            }
        }
        if let Some((lo, hi)) = range {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(CoreError::invalid("flow_range", format!("({lo}, {hi})"), "must be finite with lo <= hi"));
            }
        }
        let m = self.mats.m;
        if y.len() != m {
            return Err(CoreError::invalid(
                "y",
                format!("{} values", y.len()),
                format!("must have {m} (one per sensor)"),
            ));
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(CoreError::invalid(format!("y[{i}]"), y[i], "must be finite"));
        }
        let mut yy = [0.0; MAX_SENSORS];
        yy[..m].copy_from_slice(y);
        let nb = self.ring.len();
        // v_k = u_{k-d}: the entry after the oldest; for d = 0 the ring has one entry and v_k = u_k.
        let next = if self.head + 1 == nb { 0 } else { self.head + 1 };
        let v_next = if nb == 1 { None } else { Some(self.ring[next]) };
        // SAFETY: f64 arithmetic.
        let (x_pred, v_prev) = match delivered {
            // SAFETY: f64 arithmetic.
            Some(v) => (unsafe { self.mats.corrected(&self.x_pred, self.held, v) }, v),
            None => (self.x_pred, self.ring[self.head]),
        };
        // SAFETY: f64 arithmetic.
        let o = unsafe { self.mats.sample::<f64>(&x_pred, v_prev, v_next, range, &yy) };
        if !(o.u.is_finite() && o.x_pred.iter().all(|x| x.is_finite())) {
            return Err(CoreError::invalid("y", format!("{y:?}"), "makes the estimate non-finite (overflow)"));
        }
        self.ring[self.head] = o.u;
        self.head = next;
        self.x_hat = o.x_hat;
        self.x_pred = o.x_pred;
        self.held = o.v;
        self.innov = o.innov;
        self.samples += 1;
        Ok(o.u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-computed case: Ad = 0.5 I, Bd = e5, one deflection-like sensor
    /// C = e1ᵀ with D = 0.25, L = (0.5, 0, 0, 0, 0)ᵀ, K = (2, 0, 0, 0, 1), d = 1.
    fn hand() -> ObserverMaster {
        let mut ad = [0.0; 25];
        for i in 0..5 {
            ad[i * 5 + i] = 0.5;
        }
        let spec = ObserverSpec {
            ad: &ad,
            bd: &[0.0, 0.0, 0.0, 0.0, 1.0],
            c: &[1.0, 0.0, 0.0, 0.0, 0.0],
            d: &[0.25],
            l: &[0.5, 0.0, 0.0, 0.0, 0.0],
            k: &[2.0, 0.0, 0.0, 0.0, 1.0],
            delay_samples: 1,
            x_pred0: &[0.0; 5],
        };
        ObserverMaster::new(&spec).unwrap()
    }

    #[test]
    fn hand_computed_sequence() {
        let mut o = hand();
        // k = 0: v_{-1} = 0, x̂⁻ = 0; innov = 1; x̂ = (0.5, 0, 0, 0, 0); u0 = 1; v0 = u_{-1} = 0;
        //        x̂⁻_1 = (0.25, 0, 0, 0, 0).
        assert_eq!(o.step(&[1.0]).unwrap(), 1.0);
        assert_eq!(o.x_hat(), [0.5, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(o.held(), 0.0);
        assert_eq!(o.x_pred(), [0.25, 0.0, 0.0, 0.0, 0.0]);
        // k = 1: v_0 = 0; innov = 2 − 0.25 = 1.75; x̂1 = 0.25 + 0.875 = 1.125; u1 = 2.25; v1 = u0 = 1;
        //        x̂⁻_2 = (0.5625, 0, 0, 0, 1).
        assert_eq!(o.step(&[2.0]).unwrap(), 2.25);
        assert_eq!(o.held(), 1.0);
        assert_eq!(o.x_pred(), [0.5625, 0.0, 0.0, 0.0, 1.0]);
        // k = 2: v_1 = 1; innov = 0 − 0.5625 − 0.25 = −0.8125; x̂ = (0.15625, 0, 0, 0, 1);
        //        u2 = 0.3125 + 1 = 1.3125; v2 = u1 = 2.25; x̂⁻_3 = (0.078125, 0, 0, 0, 2.75).
        assert_eq!(o.step(&[0.0]).unwrap(), 1.3125);
        assert_eq!(o.x_hat(), [0.15625, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(o.held(), 2.25);
        assert_eq!(o.x_pred(), [0.078125, 0.0, 0.0, 0.0, 2.75]);
        assert_eq!(o.samples(), 3);
        o.reset();
        assert_eq!(o.samples(), 0);
        assert_eq!(o.step(&[1.0]).unwrap(), 1.0);
    }

    #[test]
    fn zero_delay_holds_the_current_output() {
        let mut ad = [0.0; 25];
        ad[0] = 1.0;
        let spec = ObserverSpec {
            ad: &ad,
            bd: &[1.0, 0.0, 0.0, 0.0, 0.0],
            c: &[1.0, 0.0, 0.0, 0.0, 0.0],
            d: &[0.0],
            l: &[1.0, 0.0, 0.0, 0.0, 0.0],
            k: &[-0.5, 0.0, 0.0, 0.0, 0.0],
            delay_samples: 0,
            x_pred0: &[0.0; 5],
        };
        let mut o = ObserverMaster::new(&spec).unwrap();
        // x̂ = y = 4, u = −2 = v, x̂⁻ = 4 − 2 = 2.
        assert_eq!(o.step(&[4.0]).unwrap(), -2.0);
        assert_eq!(o.held(), -2.0);
        assert_eq!(o.x_pred()[0], 2.0);
    }

    #[test]
    fn the_delay_ring_returns_the_output_d_samples_ago() {
        // Ad = 0, L = e1 with C = e1ᵀ: x̂1 = y, so u_k = K1 y_k; the held v_k must be u_{k-d}.
        for d in 0..6usize {
            let spec = ObserverSpec {
                ad: &[0.0; 25],
                bd: &[0.0; 5],
                c: &[1.0, 0.0, 0.0, 0.0, 0.0],
                d: &[0.0],
                l: &[1.0, 0.0, 0.0, 0.0, 0.0],
                k: &[1.0, 0.0, 0.0, 0.0, 0.0],
                delay_samples: d,
                x_pred0: &[0.0; 5],
            };
            let mut o = ObserverMaster::new(&spec).unwrap();
            for k in 0..20usize {
                assert_eq!(o.step(&[k as f64 + 1.0]).unwrap(), k as f64 + 1.0);
                let want = if k >= d { (k - d) as f64 + 1.0 } else { 0.0 };
                assert_eq!(o.held(), want, "d = {d}, k = {k}");
            }
        }
    }

    #[test]
    fn bad_inputs_are_errors_that_name_them() {
        let mut o = hand();
        let e = o.step(&[1.0, 2.0]).unwrap_err().to_string();
        assert!(e.contains("y ") && e.contains("must have 1"), "{e}");
        let e = o.step(&[f64::NAN]).unwrap_err().to_string();
        assert!(e.contains("y[0]"), "{e}");
        assert_eq!(o.samples(), 0);
        let ad = [0.0; 25];
        let good = ObserverSpec {
            ad: &ad,
            bd: &[0.0; 5],
            c: &[0.0; 10],
            d: &[0.0; 2],
            l: &[0.0; 10],
            k: &[0.0; 5],
            delay_samples: 0,
            x_pred0: &[0.0; 5],
        };
        assert!(ObserverMaster::new(&good).is_ok());
        let e = ObserverMaster::new(&ObserverSpec { l: &[0.0; 5], ..good.clone() }).unwrap_err().to_string();
        assert!(e.starts_with("l ") && e.contains("(5, 2)"), "{e}");
        let e = ObserverMaster::new(&ObserverSpec { d: &[0.0; 6], ..good.clone() }).unwrap_err().to_string();
        assert!(e.starts_with("d "), "{e}");
        let mut k = [0.0; 5];
        k[3] = f64::INFINITY;
        let e = ObserverMaster::new(&ObserverSpec { k: &k, ..good.clone() }).unwrap_err().to_string();
        assert!(e.starts_with("k[3]"), "{e}");
        let e = ObserverMaster::new(&ObserverSpec { delay_samples: MAX_DELAY_STEPS + 1, ..good }).unwrap_err();
        assert!(e.to_string().starts_with("delay_samples"));
    }

    #[test]
    fn an_overflow_is_an_error_and_leaves_the_state() {
        let mut o = hand();
        // x̂1 = 0.5 MAX and u0 ≈ MAX are finite; the next x̂1 = 0.625 MAX gives u1 = 1.25 MAX = inf.
        o.step(&[f64::MAX]).unwrap();
        let before = (o.x_pred(), o.x_hat(), o.samples());
        assert!(o.step(&[f64::MAX]).is_err());
        assert_eq!((o.x_pred(), o.x_hat(), o.samples()), before);
    }
}
