//! The readable reference model: the derivative of the 6-state hydraulic
//! quarter car written out as in docs/model.md (M1-M6; seed eq. 6 with the
//! sign errors of its row 3 corrected, as its matrix A in eq. 7 has it) and
//! textbook classical RK4. Test-only: the hot path is `step.rs`, which a test
//! there compares with `rk4_finish(Plant::derivative)`; nothing here is
//! optimised or used by a run.

use nalgebra::SVector;

use crate::arith::sgn;
use crate::params::{Actuator, Car, State};

/// The car and actuator with the constants of the derivative.
#[derive(Clone, Copy, Debug)]
pub struct Plant {
    pub car: Car,
    pub act: Actuator,
    /// With no actuator at all (a conventional suspension): x5, x6 stay 0.
    pub passive: bool,
    inv_ms: f64,
    inv_mu: f64,
    s_over_eta: f64,
    eta_alpha_s: f64,
    eta_sigma: f64,
    inv_eta: f64,
    inv_tau: f64,
    floor2: f64,
}

impl Plant {
    pub fn new(car: Car, act: Actuator, passive: bool) -> Self {
        Plant {
            car,
            act,
            passive,
            inv_ms: 1.0 / car.ms,
            inv_mu: 1.0 / car.mu,
            s_over_eta: act.area / act.eta,
            eta_alpha_s: act.eta * act.alpha * act.area,
            eta_sigma: act.eta * act.sigma,
            inv_eta: 1.0 / act.eta,
            inv_tau: 1.0 / act.tau,
            floor2: act.w0_floor * act.w0_floor,
        }
    }

    /// w0 = sqrt(Ps - sgn(x6) x5 / eta) (M5), floored where the argument drops
    /// below floor^2 (no flow; docs/model.md sec. 3), and whether it was floored.
    pub fn w0(&self, x: &State) -> (f64, bool) {
        // SAFETY: f64 arithmetic.
        let arg = self.act.ps - unsafe { sgn(x[5]) } * x[4] * self.inv_eta;
        (arg.max(self.floor2).sqrt(), arg < self.floor2)
    }

    /// Derivative of x1..x4 and x5 (M1-M5). These do not depend on the valve
    /// input u, which is why the delayed derivative K x'(t - tau) is available
    /// before u is chosen (docs/model.md sec. 5).
    pub fn derivative(&self, x: &State, u: f64, xr_dot: f64) -> State {
        let c = &self.car;
        let rel_v = x[2] - x[3];
        let fs = c.ks * x[0] + c.cs * rel_v; // passive suspension force on the body, downwards
        let fa = self.s_over_eta * x[4]; // actuator force S P_L
        let (dx5, dx6) = if self.passive {
            (0.0, 0.0)
        } else {
            let (w0, _) = self.w0(x);
            (-self.act.beta * x[4] - self.eta_alpha_s * rel_v + self.eta_sigma * x[5] * w0, (u - x[5]) * self.inv_tau)
        };
        State::new(
            rel_v,
            x[3] - xr_dot,
            (-fs + fa) * self.inv_ms,
            (fs - c.kt * x[1] - c.ct * (x[3] - xr_dot) - fa) * self.inv_mu,
            dx5,
            dx6,
        )
    }

    /// Body acceleration xs'' (row 3 of seed eq. 7's A: z1 of eq. 8 with D1 = 0).
    pub fn body_acc(&self, x: &State) -> f64 {
        let c = &self.car;
        (-c.ks * x[0] - c.cs * (x[2] - x[3]) + self.s_over_eta * x[4]) * self.inv_ms
    }
}

/// One RK4 step of x' = f(stage, x), where `stage` is the fraction of the step
/// (0, 0.5 or 1) at which f is evaluated.
pub fn rk4_step<const N: usize, F>(f: F, x: &SVector<f64, N>, dt: f64) -> SVector<f64, N>
where
    F: Fn(usize, &SVector<f64, N>) -> SVector<f64, N>,
{
    let k1 = f(0, x);
    rk4_finish(f, x, k1, dt)
}

/// The rest of an RK4 step when the first stage k1 = f(0, x) is already known
/// (the closed loop computes it anyway for the delayed derivative).
/// Stage index: 0 = start, 1 = midpoint, 2 = end.
pub fn rk4_finish<const N: usize, F>(f: F, x: &SVector<f64, N>, k1: SVector<f64, N>, dt: f64) -> SVector<f64, N>
where
    F: Fn(usize, &SVector<f64, N>) -> SVector<f64, N>,
{
    let h2 = 0.5 * dt;
    let k2 = f(1, &(x + k1 * h2));
    let k3 = f(1, &(x + k2 * h2));
    let k4 = f(2, &(x + k3 * dt));
    x + (k1 + (k2 + k3) * 2.0 + k4) * (dt / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The linear part must be the seed's eq. (7) matrix A (rows 1-5), written out
    /// independently here, with the valve flow x6 w0 as the input through eta*varsigma.
    #[test]
    fn derivative_matches_seed_matrix_a() {
        let car = Car::default();
        let act = Actuator::default();
        let p = Plant::new(car, act, false);
        let x = State::new(0.01, -0.002, 0.3, -0.1, 0.05, 1e-4);
        let xr_dot = 0.2;
        let d = p.derivative(&x, 0.0, xr_dot);
        let (ms, mu, ks, kt, cs, ct) = (car.ms, car.mu, car.ks, car.kt, car.cs, car.ct);
        let (s, eta, al, be) = (act.area, act.eta, act.alpha, act.beta);
        let a = [
            [0.0, 0.0, 1.0, -1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [-ks / ms, 0.0, -cs / ms, cs / ms, s / (ms * eta)],
            [ks / mu, -kt / mu, cs / mu, -(cs + ct) / mu, -s / (mu * eta)],
            [0.0, 0.0, -eta * al * s, eta * al * s, -be],
        ];
        let b1 = [0.0, -1.0, 0.0, ct / mu, 0.0];
        let w0 = (act.ps - x[4] / eta).sqrt();
        let v = x[5] * w0;
        for i in 0..5 {
            let mut r = b1[i] * xr_dot;
            for j in 0..5 {
                r += a[i][j] * x[j];
            }
            if i == 4 {
                r += eta * act.sigma * v;
            }
            assert!((d[i] - r).abs() <= 1e-12 * r.abs().max(1.0), "row {i}: {} vs {}", d[i], r);
        }
        assert!((d[5] - (0.0 - x[5]) / act.tau).abs() < 1e-15);
        assert!((p.body_acc(&x) - d[2]).abs() < 1e-12);
    }

    #[test]
    fn w0_floor_and_sign() {
        let act = Actuator::default();
        let p = Plant::new(Car::default(), act, false);
        // x6 = 0: sgn = 0, w0 = sqrt(Ps).
        let x = State::new(0.0, 0.0, 0.0, 0.0, 0.9, 0.0);
        assert_eq!(p.w0(&x), (act.ps.sqrt(), false));
        // P_L = 1.6 Ps with x6 > 0: no flow, floored.
        let x = State::new(0.0, 0.0, 0.0, 0.0, 1.6 * act.ps * act.eta, 1e-3);
        assert_eq!(p.w0(&x), (act.w0_floor, true));
        // Same pressure with x6 < 0: Ps + P_L.
        let x = State::new(0.0, 0.0, 0.0, 0.0, 1.6 * act.ps * act.eta, -1e-3);
        let (w, f) = p.w0(&x);
        assert!(!f && (w - (2.6 * act.ps).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn rest_is_equilibrium() {
        let p = Plant::new(Car::default(), Actuator::default(), false);
        let d = p.derivative(&State::zeros(), 0.0, 0.0);
        assert_eq!(d, State::zeros());
    }

    use nalgebra::SMatrix;

    /// RK4 on x' = A x against the matrix exponential, and its 4th order.
    #[test]
    fn linear_system_vs_matrix_exponential() {
        let a = SMatrix::<f64, 3, 3>::new(-0.5, 2.0, 0.0, -2.0, -0.5, 0.3, 0.1, 0.0, -1.0);
        let x0 = SVector::<f64, 3>::new(1.0, -0.5, 0.25);
        let t_end = 2.0;
        let exact = (a * t_end).exp() * x0;
        let run = |n: usize| {
            let dt = t_end / n as f64;
            let mut x = x0;
            for _ in 0..n {
                x = rk4_step(|_, y| a * y, &x, dt);
            }
            (x - exact).norm()
        };
        let e1 = run(50);
        let e2 = run(100);
        assert!(e2 < 1e-7, "error {e2}");
        let ratio = e1 / e2;
        assert!((ratio - 16.0).abs() < 1.0, "order ratio {ratio}");
    }
}
