//! The 6-state hydraulic quarter car (docs/model.md eqs. M1-M6; seed eq. 6
//! with the sign errors of its row 3 corrected, as its matrix A in eq. 7 has it).

use nalgebra::SVector;

use crate::params::{Actuator, Car};

/// x = [xs - xw, xw - xr, xs', xw', eta P_L, x_v]   (seed eq. 5).
pub type State = SVector<f64, 6>;
/// State-feedback gain of the master on x1..x5 (seed eq. 30).
pub type Gain = SVector<f64, 5>;

/// Signum with sgn(0) = 0, as in the seed's w0 (eq. 3).
#[inline(always)]
pub fn sgn(x: f64) -> f64 {
    // Branch-free: (x > 0) - (x < 0).
    ((x > 0.0) as i32 - (x < 0.0) as i32) as f64
}

/// Precomputed coefficients of the derivative (one division-free hot path).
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

/// Pressure-flow term of the valve: w0 = sqrt(Ps - sgn(x6) x5/eta) (M5),
/// floored where the argument drops below floor^2 (no flow; docs/model.md sec. 3).
#[inline(always)]
pub fn w0_of(ps: f64, inv_eta: f64, floor2: f64, x5: f64, x6: f64) -> (f64, bool) {
    let arg = ps - sgn(x6) * x5 * inv_eta;
    let floored = arg < floor2;
    (arg.max(floor2).sqrt(), floored)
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

    #[inline(always)]
    pub fn w0(&self, x: &State) -> (f64, bool) {
        w0_of(self.act.ps, self.inv_eta, self.floor2, x[4], x[5])
    }

    /// Derivative of x1..x4 and x5 (M1-M5). These do not depend on the valve
    /// input u, which is why the delayed derivative K x'(t - tau) is available
    /// before u is chosen (docs/model.md sec. 5).
    #[inline(always)]
    pub fn derivative(&self, x: &State, u: f64, xr_dot: f64) -> State {
        let c = &self.car;
        let rel_v = x[2] - x[3];
        let fs = c.ks * x[0] + c.cs * rel_v; // passive suspension force on the body, downwards
        let fa = self.s_over_eta * x[4]; // actuator force S P_L
        let (dx5, dx6) = if self.passive {
            (0.0, 0.0)
        } else {
            let (w0, _) = self.w0(x);
            (
                -self.act.beta * x[4] - self.eta_alpha_s * rel_v + self.eta_sigma * x[5] * w0,
                (u - x[5]) * self.inv_tau,
            )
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
    #[inline(always)]
    pub fn body_acc(&self, x: &State) -> f64 {
        let c = &self.car;
        (-c.ks * x[0] - c.cs * (x[2] - x[3]) + self.s_over_eta * x[4]) * self.inv_ms
    }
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
}
